"""Tests of gtawid.analysis.arx: why an MA model, the ARX model of the same orders fitted on
the same data and both scored k steps ahead.

Oracles: the ARX orders counted by hand from the channels; the k-step ARX predictor against
a plain Python loop and on noise-free ARX data (where every horizon must predict exactly);
the MA error against the model simulated with :meth:`gtawid.core.model.OutputModel.predict`
and against a direct k-step computation (test_ident_diagnostics.direct_kstep_prediction).
"""

from __future__ import annotations


import numpy as np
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


def test_ma_error_is_flat_and_arx_is_fitted_on_the_same_data(tmp_path):
    store, models, exps = simulated_case(tmp_path, n=200)
    m = load_models(models).models["general"]
    res = compare_predictions(m, "general", exps)
    for o in OUTPUTS:
        p = res[o]
        assert p.horizons.tolist() == list(range(1, HORIZONS + 1))
        assert p.n_targets == sum(t.size for t in p.targets.values()) > 0
        # the MA error at every k from a direct computation on the scored targets
        # (tests/test_ident_diagnostics.py: direct_kstep_prediction, by hand)
        from test_ident_diagnostics import direct_kstep_prediction

        om = m.outputs[o]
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
