"""Tests of gtawid.analysis.arx: why an MA model, the ARX model of the same orders fitted on
the same data and both scored k steps ahead.

Oracles: the ARX orders counted by hand from the channels; the k-step ARX predictor against
a plain Python loop and on noise-free ARX data (where every horizon must predict exactly);
the MA error against the model simulated with :meth:`gtawid.core.model.OutputModel.predict`
and against a direct k-step computation (test_ident_diagnostics.direct_kstep_prediction);
the ARX fit on noisy data against statsmodels OLS on the ARX regression rebuilt by hand
(:func:`_arx_ols`), and its one-step RMS against that fit's one-step predictions.
"""

from __future__ import annotations

import math

import numpy as np
import statsmodels.api as sm
import pytest
from numpy.testing import assert_allclose
from helpers import one_output, simulated_case

from gtawid import OUTPUTS
from gtawid.analysis.arx import HORIZONS, arx_kstep, arx_orders, compare_predictions
from gtawid.io.models import load_models
from gtawid.errors import AnalysisError
from gtawid.core.model import Channel, MAModel, OutputModel
from gtawid.core.experiment import Experiment


def test_arx_orders_match_the_parameter_count():
    m = one_output(current=Channel(9, 13, (1.0,) * 13), arc_length=Channel(16, 1, (1.0,)))
    na, nb = arx_orders(m, "depression")
    assert (na, nb) == (6, {"current": 7, "arc_length": 1})
    assert na + sum(nb.values()) == 13 + 1
    m1 = one_output(current=Channel(0, 1, (1.0,)), arc_length=Channel(0, 1, (1.0,)))
    assert arx_orders(m1, "depression") == (1, {"current": 1, "arc_length": 1})


def test_arx_kstep_matches_a_plain_loop():
    rng = np.random.default_rng(0)
    y, known = rng.normal(size=60), rng.normal(size=60)
    a = np.array([0.5, -0.2, 0.1])
    targets = np.arange(30, 60)
    for k in (1, 2, 7):
        want = []
        for s in targets:
            hist = list(y[:s - k + 1])             # measured up to the origin s - k
            for t in range(s - k + 1, s + 1):
                hist.append(known[t] + sum(a[i] * hist[t - 1 - i] for i in range(3)))
            want.append(hist[s])
        assert_allclose(arx_kstep(y, known, a, targets, k), want, rtol=1e-12)


def _experiment(name, u, y, unmeasured=5):
    measured = np.ones(y.shape, dtype=bool)
    measured[:, :unmeasured] = False
    y = np.where(measured, y, np.nan)
    return Experiment(name, 0.5, u, y, measured, np.arange(u.shape[1]) * 0.5,
                      operating_point={"current": 0.0, "arc_length": 0.0})


def test_noise_free_arx_data_is_predicted_exactly_at_every_horizon():
    # y(k) = 2 + 0.6 y(k-1) + 0.3 i(k-3) - 0.1 i(k-4) + 0.8 l(k-2), noise free.
    # The MA model to compare has orders (3, 1) -> ARX na = 1, nb = (2, 1), delays (2, 1).
    rng = np.random.default_rng(1)
    n = 160
    u = rng.choice([-1.0, 1.0], size=(2, n))
    y = np.zeros(n)
    for k in range(n):
        y[k] = 2 + (0.6 * y[k - 1] if k >= 1 else 0)
        y[k] += (0.3 * u[0, k - 3] if k >= 3 else 0) - (0.1 * u[0, k - 4] if k >= 4 else 0)
        y[k] += 0.8 * u[1, k - 2] if k >= 2 else 0
    ys = np.vstack([y, y])
    ma = MAModel({o: OutputModel({"current": Channel(2, 3, (0.3, 0.1, 0.05)),
                                  "arc_length": Channel(1, 1, (0.8,))}, intercept=5.0)
                  for o in OUTPUTS}, experiments=("a",))
    res = compare_predictions(ma, "a", [_experiment("a", u, ys)], horizons=8)["depression"]
    assert (res.na, dict(res.nb)) == (1, {"current": 2, "arc_length": 1})
    assert_allclose(res.rms_arx, 0, atol=1e-9)
    # the MA error: measured minus the model's simulation at the scored targets
    sim = ma.outputs["depression"].predict(u)
    # targets: the 8 + na = 9 outputs s-8..s measured (s - 8 >= 5) and every ARX input
    # lag available from the earliest origin (s >= lag 4 + 8 - 1): s = 13 .. 159
    tgt = np.arange(13, n)
    assert res.n_targets == tgt.size
    assert_allclose(res.rms_ma, np.sqrt(np.mean((y[tgt] - sim[tgt]) ** 2)))


def _arx_rows(exps, output, na, delays, nb, start):
    """The ARX regression of one output written out by hand, per experiment ``g``: rows
    ``k >= start`` with ``y(k-na) .. y(k)`` measured; columns one indicator per
    experiment, ``y(k-1) .. y(k-na)``, then per input ``u_c(k-d_c-j)``, ``j = 1..nb_c``
    (``u`` the inputs minus the operating point). Returns ``[(k, X, y), ...]``."""
    out = []
    for g, e in enumerate(exps):
        j = e.output_names.index(output)
        y = np.where(e.measured[j], e.outputs[j], np.nan)
        u = e.inputs - np.array([[e.operating_point[i]] for i in e.input_names])
        ks = [k for k in range(start, e.inputs.shape[1])
              if np.all(np.isfinite(y[k - na:k + 1]))]
        x = [[1.0 * (h == g) for h in range(len(exps))]
             + [y[k - i] for i in range(1, na + 1)]
             + [u[c, k - d - jj] for c, (d, m) in enumerate(zip(delays, nb))
                for jj in range(1, m + 1)] for k in ks]
        out.append((np.array(ks), np.array(x), y[ks]))
    return out


def test_ma_error_is_flat_and_arx_is_fitted_on_the_same_data(tmp_path):
    """On noisy data of the MA plant (helpers.simulated_case): the MA error at k = 1, 7,
    20 against a direct k-step computation; the ARX model against statsmodels OLS on its
    regression rebuilt by hand (_arx_rows: orders nb_c = ceil(M_c / 2), na = max(1,
    sum M - sum nb) counted from the channels, the delays the MA model's, rows k >=
    lag_arx = max(d_c + nb_c) with y(k-na..k) measured, one intercept per experiment):
    fit_arx's intercepts and coefficients equal the OLS params to 1e-9; the scored targets
    are recomputed by hand (the H + na outputs up to s measured, s >= max(MA max lag,
    lag_arx + H - 1), H = HORIZONS), and rms_arx[0] equals the RMS of y(s) minus the OLS
    one-step prediction x(s)'beta over them (measured y lags), to 1e-9."""
    from gtawid.analysis.arx import fit_arx

    store, models, exps = simulated_case(tmp_path, n=200)
    m = load_models(models).models["general"]
    res = compare_predictions(m, "general", exps)
    for o in OUTPUTS:
        p = res[o]
        om = m.outputs[o]
        ins = list(om.channels)
        delays = [om.channels[u].delay for u in ins]
        nb = [math.ceil(om.channels[u].order / 2) for u in ins]
        na = max(1, sum(om.channels[u].order for u in ins) - sum(nb))
        assert (p.na, [p.nb[u] for u in ins]) == (na, nb)
        lag_arx = max(d + b for d, b in zip(delays, nb))
        rows = _arx_rows(exps, o, na, delays, nb, max(lag_arx, na))
        ols = sm.OLS(np.concatenate([r[2] for r in rows]),
                     np.vstack([r[1] for r in rows])).fit()
        intercepts, a, b = fit_arx(exps, o, ins, na, delays, nb, lag_arx)
        assert_allclose(np.concatenate([intercepts, a, *b]), ols.params, rtol=1e-9,
                        atol=1e-12)
        err, first = [], max(om.max_lag, lag_arx + HORIZONS - 1)
        for (ks, x, y), e in zip(rows, exps):
            raw = np.where(e.measured[e.output_names.index(o)],
                           e.outputs[e.output_names.index(o)], np.nan)
            want = [s for s in range(max(first, HORIZONS + na - 1), raw.size)
                    if np.all(np.isfinite(raw[s - HORIZONS - na + 1:s + 1]))]
            assert p.targets[e.name].tolist() == want
            pick = np.isin(ks, want)                  # every target is a fitted row
            assert pick.sum() == len(want)
            err.append(y[pick] - x[pick] @ ols.params)
        assert p.rms_arx[0] == pytest.approx(np.sqrt(np.mean(np.concatenate(err) ** 2)),
                                             rel=1e-9)
        assert p.horizons.tolist() == list(range(1, HORIZONS + 1))
        assert p.n_targets == sum(t.size for t in p.targets.values()) > 0
        # the MA error at every k from a direct computation on the scored targets
        # (tests/test_ident_diagnostics.py: direct_kstep_prediction, by hand)
        from test_ident_diagnostics import direct_kstep_prediction

        j_out = exps[0].output_names.index(o)
        for k_ahead in (1, 7, HORIZONS):
            err = [e.outputs[j_out, s] - direct_kstep_prediction(om, e, s, k_ahead)
                   for e in exps for s in p.targets[e.name]]
            assert p.rms_ma[k_ahead - 1] == pytest.approx(np.sqrt(np.mean(np.square(err))),
                                                          rel=1e-12)
        assert p.rms_arx[0] != pytest.approx(p.rms_arx[-1], rel=1e-6)   # ARX uses y
        # data from an MA plant: the MA model is at least as good as the ARX at k = 20
        assert p.rms_ma[0] <= p.rms_arx[-1]
        assert p.n_params_arx in (p.n_params_ma, p.n_params_ma + 1)


def test_prediction_needs_the_model_experiments_and_enough_data(tmp_path):
    store, models, exps = simulated_case(tmp_path, n=60)
    m = load_models(models).models["general"]
    with pytest.raises(AnalysisError, match=r"experiment\(s\) \['2'\]"):
        compare_predictions(m, "general", exps[:1])
    with pytest.raises(AnalysisError, match="cannot score predictions"):
        compare_predictions(m, "general", exps, horizons=58)
