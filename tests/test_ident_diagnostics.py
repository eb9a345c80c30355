"""Residual diagnostics against brute-force and statsmodels computations.

Oracles: statsmodels ``acorr_ljungbox`` on each experiment's residuals (the Bonferroni
adjustment written out), and the pooled cross-correlation recomputed with explicit loops.
"""

from __future__ import annotations

import numpy as np
import pytest
from statsmodels.stats.diagnostic import acorr_ljungbox

from conftest import random_model, shared_experiments
from gtawid.ident.diagnostics import kstep_errors, residual_diagnostics
from gtawid.ident.fit import fit_output


@pytest.fixture(scope="module")
def case():
    model = random_model(np.random.default_rng(5), max_delay=4, max_order=3)
    exps = shared_experiments(model, count=3, n=120, seed=5, sigma=0.5, unmeasured=10)
    structure = {i: (c.delay, c.order) for i, c in model.outputs["width"].channels.items()}
    return model, exps, fit_output(exps, "width", structure, max_lag=7)


def test_ljung_box_is_the_bonferroni_adjusted_smallest_per_experiment(case):
    _, exps, fit = case
    pvals = []
    for e in exps:
        res = fit.residuals[fit.experiment_of_row == e.name]
        pvals.append(float(acorr_ljungbox(res, lags=[10])["lb_pvalue"].iloc[0]))
    d = residual_diagnostics(fit, exps)
    assert d.ljung_box_lags == 10
    assert d.ljung_box_pvalue == pytest.approx(min(1.0, 3 * min(pvals)), rel=1e-12)


def test_pooled_cross_correlation_equals_a_loop(case):
    _, exps, fit = case
    d = residual_diagnostics(fit, exps, max_lag=5)
    for c, inp in enumerate(fit.model.inputs):
        best = 0.0
        for m in range(6):
            num = uu = ee = 0.0
            for e in exps:
                sel = fit.experiment_of_row == e.name
                res, ks = fit.residuals[sel], fit.sample_index[sel]
                u = e.input_deviations()[c]
                u = u - u.mean()
                res = res - res.mean()
                for r, k in zip(res, ks):
                    if k - m >= 0:
                        num += r * u[k - m]
                        uu += u[k - m] ** 2
                        ee += r * r
            best = max(best, abs(num) / np.sqrt(uu * ee))
        assert d.xcorr_max[inp] == pytest.approx(best, rel=1e-10)
    assert d.xcorr_bound == pytest.approx(1.96 / np.sqrt(fit.n_samples))


def test_an_omitted_lag_shows_in_the_cross_correlation(case):
    model, exps, _ = case
    ch = model.outputs["width"].channels
    short = {i: (c.delay, c.order) for i, c in ch.items()}
    first = max(short, key=lambda i: abs(ch[i].coefficients[-1]))
    d0, m0 = short[first]
    # leave the true last lag out (or move a single lag one sample later)
    short[first] = (d0, m0 - 1) if m0 > 1 else (d0 + 1, 1)
    fit = fit_output(exps, "width", short, max_lag=7)
    d = residual_diagnostics(fit, exps)
    assert d.xcorr_max[first] > d.xcorr_bound


def direct_kstep_prediction(model, exp, k: int, j: int) -> float:
    """The prediction of y(k) made at the origin t = k - j, written out by hand.

    At the origin the outputs y(..t) are known and the inputs are known throughout (the
    past measured, the future planned). The MA model's prediction is
    b0 + sum_c sum_m c_m (u_c(k - d_c - m) - u0_c): it takes no output, so the origin,
    and hence j, does not enter. An input before the record is at the operating point.
    """
    t = k - j
    assert t >= 0
    icpt = model.intercept
    b0 = icpt[exp.name] if isinstance(icpt, dict) else icpt
    pred = b0
    for c, name in enumerate(exp.input_names):
        ch = model.channels[name]
        for m, coef in enumerate(ch.coefficients, 1):
            s = k - ch.delay - m
            if s >= 0:
                pred += coef * (exp.inputs[c, s] - exp.operating_point[name])
    return pred


def test_kstep_error_of_an_ma_model_equals_a_direct_computation_at_every_horizon(case):
    _, exps, fit = case
    rows = {e.name: np.arange(80, 120) for e in exps}
    v = kstep_errors(fit.model, exps, "width", rows, horizons=6)
    assert v["horizons"] == list(range(1, 7)) and v["n_samples"] == 3 * 40
    for j in range(1, 7):
        err = [e.outputs[1, k] - direct_kstep_prediction(fit.model, e, k, j)
               for e in exps for k in rows[e.name]]
        assert v["rms"][j - 1] == pytest.approx(np.sqrt(np.mean(np.square(err))), rel=1e-12)


def test_a_predictor_that_uses_past_outputs_does_depend_on_the_horizon(case):
    # The claim "the same at every k" holds only because the MA predictor takes no output:
    # add the last known residual, weighted by its lag-j autocorrelation (a predictor that
    # does use y(..t)), and the error changes with j.
    _, exps, fit = case
    rows = {e.name: np.arange(80, 120) for e in exps}
    rms = []
    for j in (1, 5):
        err = []
        for e in exps:
            res = e.outputs[1] - np.array([direct_kstep_prediction(fit.model, e, k, 0)
                                           for k in range(e.n)])
            for k in rows[e.name]:
                err.append(res[k] - 0.5 ** j * res[k - j])
        rms.append(np.sqrt(np.mean(np.square(err))))
    assert rms[0] != pytest.approx(rms[1], rel=1e-6)
