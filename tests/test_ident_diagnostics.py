"""Residual diagnostics against brute-force and statsmodels computations.

Oracles: statsmodels ``acorr_ljungbox`` on each experiment's residuals (the Bonferroni
adjustment written out), and the pooled cross-correlation recomputed with explicit loops.
"""

from __future__ import annotations

import numpy as np
import pytest
from statsmodels.stats.diagnostic import acorr_ljungbox

from conftest import random_model, shared_experiments
from gtawid.core.experiment import Experiment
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


def direct_arx_kstep_prediction(model, exp, y, s: int, j: int) -> float:
    """The ARX prediction of y(s) made at the origin t = s - j, written out by hand:
    y(r) = b0 + sum_i a_i y(r - i) + sum_c sum_m b_m (u_c(r - d_c - m) - u0_c) for
    r = t + 1 .. s, with the measured y where r - i <= t and the predictions after it
    (an input before the record at the operating point)."""
    t = s - j
    icpt = model.intercept
    b0 = icpt[exp.name] if isinstance(icpt, dict) else icpt
    pred = {}
    for r in range(t + 1, s + 1):
        v = b0
        for i, a in enumerate(model.ar, 1):
            v += a * (y[r - i] if r - i <= t else pred[r - i])
        for c, name in enumerate(exp.input_names):
            ch = model.channels[name]
            for m, coef in enumerate(ch.coefficients, 1):
                if r - ch.delay - m >= 0:
                    v += coef * (exp.inputs[c, r - ch.delay - m] - exp.operating_point[name])
        pred[r] = v
    return pred[s]


def test_kstep_error_of_an_arx_model_equals_a_direct_recursion_and_grows_with_the_horizon():
    """An ARX output (a = 1.2, -0.5, one intercept per weld) on two welds simulated here
    from its difference equation: kstep_errors' RMS at every horizon 1..5 is that of the
    hand recursion above, on the samples the docstring names (the outputs s - 5 - 2 + 1
    .. s - 1 all measured: one width sample not measured, its stored value garbage, drops
    the 6 targets after it), and it differs by horizon (it grows: the equation error
    passes through 1/A). Same seeded draw every run."""
    from gtawid.core.model import Channel, OutputModel

    model = OutputModel({"current": Channel(1, 2, (0.4, -0.2)),
                         "arc_length": Channel(0, 1, (-6.0,))},
                        intercept={"1": 40.0, "2": 45.0}, ar=(1.2, -0.5))
    op = {"current": 120.0, "arc_length": 3.0}
    rng = np.random.default_rng(11)
    exps, rows, n, horizons = [], {}, 160, 5
    for name in ("1", "2"):
        u = np.vstack([120.0 + 10.0 * rng.choice([-1.0, 1.0], n),
                       3.0 + 0.5 * rng.choice([-1.0, 1.0], n)])
        y = np.zeros((2, n))
        y[1, :2] = model.intercept[name] / 0.3                  # b0 / A(1)
        y[0] = rng.normal(size=n)                               # another output
        for k in range(2, n):
            y[1, k] = (model.intercept[name] + 1.2 * y[1, k - 1] - 0.5 * y[1, k - 2]
                       + 0.4 * (u[0, k - 2] - 120.0) - 0.2 * (u[0, k - 3] - 120.0)
                       - 6.0 * (u[1, k - 1] - 3.0) + 0.5 * rng.normal())
        measured = np.ones((2, n), bool)
        if name == "1":
            measured[1, 100], y[1, 100] = False, 1e6
        exps.append(Experiment(name, 0.5, u, y, measured, 0.5 * np.arange(n),
                               operating_point=op))
        rows[name] = np.setdiff1d(np.arange(40, n), [100])
    v = kstep_errors(model, exps, "width", rows, horizons=horizons)
    keep = {e.name: [s for s in rows[e.name]
                     if e.measured[1, s - horizons - 2 + 1:s].all()] for e in exps}
    assert len(keep["1"]) == len(rows["1"]) - 6 and keep["2"] == list(rows["2"])
    assert v["horizons"] == list(range(1, horizons + 1))
    assert v["n_samples"] == len(keep["1"]) + len(keep["2"])
    want = []
    for j in range(1, horizons + 1):
        err = [e.outputs[1, s] - direct_arx_kstep_prediction(model, e, e.outputs[1], s, j)
               for e in exps for s in keep[e.name]]
        want.append(np.sqrt(np.mean(np.square(err))))
    np.testing.assert_allclose(v["rms"], want, rtol=1e-10)
    # the k-step error is e filtered by 1/A's first k taps 1, 1.2, 0.94, 0.53, 0.16: its
    # RMS 0.5 sqrt(1 + 1.44 + ...) = 0.50, 0.78, 0.88, 0.92, 0.93 in theory (an MA's
    # would be one number at every horizon)
    assert np.all(np.diff(v["rms"]) > 0) and v["rms"][-1] > 1.5 * v["rms"][0], v["rms"]
