"""The real-time model of Eq. 10 (:mod:`gtawid.online.realtime`) against independent oracles.

Oracles: :meth:`gtawid.core.model.OutputModel.predict` (a convolution) evaluated on an
input sequence cut at u(k-1) and held afterwards, for the k-step predictions; batch least
squares (``numpy.linalg.lstsq``) of y on ``[1, h'(k)]`` and on the full lagged regressor
built here with an explicit loop, for the recursive estimates; the noise-free plant's
outputs for the horizons that need no future input.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from helpers import OP, simulate, true_model

from gtawid.core.model import Channel, MAModel, OutputModel
from gtawid.errors import GtawidError
from gtawid.online.realtime import (METHODS, OnlineSettings, OnlineStream, held_regressors,
                                    history, run_online)

FLAT = dict(p0=1e8, gain_bounds=None)


def weld(seed: int = 0, n: int = 150, noise: float = 1.0):
    return simulate("w", n, np.random.default_rng(seed), noise=noise)


def deviations(e):
    return e.inputs - np.array([[OP[i]] for i in e.input_names])


def held_inputs(u: np.ndarray, k: int, m: int) -> np.ndarray:
    """u(0..k-1) as applied, then u(k-1) held up to sample k+m (0 before the start)."""
    last = u[:, k - 1] if k >= 1 else np.zeros(u.shape[0])
    out = np.repeat(last[:, None], k + m + 1, axis=1)
    out[:, :k] = u[:, :k]
    return out


@pytest.mark.parametrize("method", ["directional", "rls", "window", "general", "full"])
def test_k_step_predictions_equal_direct_evaluation_of_the_model(method):
    e = weld(1)
    model = true_model()
    run = run_online(e, model, OP, method, OnlineSettings(method if method != "general"
                                                          else "rls", horizon=12))
    u = deviations(e)
    for o, om in model.outputs.items():
        tr = run.tracks[o]
        for k in (0, 1, 7, 40, 99):
            theta = tr.params[k]
            for m in (1, 2, om.channels["current"].delay + 1, 12):
                uh = held_inputs(u, k, m)
                if method == "full":
                    coefs = iter(theta[1:])
                    chans = {name: Channel(ch.delay, ch.order,
                                           tuple(next(coefs) for _ in range(ch.order)))
                             for name, ch in om.channels.items()}
                    want = OutputModel(chans).predict(uh, intercept=theta[0])[k + m]
                else:
                    want = theta[0] + theta[1] * om.predict(uh, intercept=0.0)[k + m]
                assert tr.predictions[k, m - 1] == pytest.approx(want, abs=1e-10)
        # the errors are y(k+m) - prediction made at k
        y = e.outputs[e.output_names.index(o)]
        np.testing.assert_allclose(tr.errors[:-3, 2], y[3:] - tr.predictions[:-3, 2])
        assert np.isnan(tr.errors[-3:, 2]).all()


def test_horizons_up_to_the_smallest_delay_need_no_future_input():
    e = weld(2, noise=0.0)
    model = true_model()
    run = run_online(e, model, OP, "general", OnlineSettings(horizon=8))
    truth = model.predict(deviations(e))
    for i, (o, tr) in enumerate(run.tracks.items()):
        d = tr.exact
        assert d == min(ch.delay for ch in model.outputs[o].channels.values())
        for m in range(1, 9):
            err = truth[i, m:] - tr.predictions[:-m, m - 1]
            if m <= d:
                np.testing.assert_allclose(err, 0.0, atol=1e-10)
            else:  # a held input: wrong wherever the input moved
                assert np.abs(err).max() > 1e-3


def test_real_time_model_rls_is_batch_least_squares_on_1_and_h_prime():
    e = weld(3)
    u = deviations(e)
    lam = {"depression": 1.3, "width": 0.8}
    base = true_model()
    y = np.vstack([9.0 + lam[o] * om.predict(u, intercept=0.0)
                   + 0.2 * np.random.default_rng(9).normal(size=e.n)
                   for o, om in base.outputs.items()])
    e = replace(e, outputs=np.where(e.measured, y, np.nan))
    run = run_online(e, base, OP, "rls", OnlineSettings("rls", forgetting=1.0, **FLAT))
    for i, (o, om) in enumerate(base.outputs.items()):
        ok = e.measured[i]
        X = np.column_stack([np.ones(e.n), om.predict(u, intercept=0.0)])[ok]
        ref = np.linalg.lstsq(X, y[i, ok], rcond=None)[0]
        np.testing.assert_allclose(run.tracks[o].params[-1], ref, atol=1e-9)
        assert ref[1] == pytest.approx(lam[o], abs=0.05)


def test_full_parameter_rls_is_batch_least_squares_on_the_lagged_inputs():
    e = weld(4)
    u = deviations(e)
    model = true_model()
    run = run_online(e, model, OP, "full", OnlineSettings("full", forgetting=1.0, **FLAT))
    for i, (o, om) in enumerate(model.outputs.items()):
        cols = [np.ones(e.n)]
        for c, ch in enumerate(om.channels.values()):
            for lag in ch.lags:
                col = np.zeros(e.n)
                for k in range(lag, e.n):
                    col[k] = u[c, k - lag]
                cols.append(col)
        X = np.column_stack(cols)[e.measured[i]]
        ref = np.linalg.lstsq(X, e.outputs[i, e.measured[i]], rcond=None)[0]
        np.testing.assert_allclose(run.tracks[o].params[-1], ref, atol=1e-8)


def test_no_update_where_the_output_is_not_measured():
    e = weld(5, n=80)
    y = e.outputs.copy()
    y[0, 30:35] = np.nan
    e = replace(e, outputs=y, measured=np.isfinite(y))
    model = true_model()
    run = run_online(e, model, OP, "directional")
    tr = run.tracks["depression"]
    first = int(np.argmax(e.measured[0]))
    assert first == 6
    np.testing.assert_array_equal(tr.params[:first], np.tile([9.0, 1.0], (first, 1)))
    assert np.isnan(tr.bse[:first]).all()
    np.testing.assert_array_equal(tr.params[29:35], np.tile(tr.params[29], (6, 1)))
    assert not np.array_equal(tr.params[35], tr.params[34])


@pytest.mark.parametrize("method", METHODS)
def test_stream_equals_the_batch_run(method):
    e = weld(6, n=60)
    model = true_model()
    settings = OnlineSettings("window" if method == "general" else method, horizon=6)
    run = run_online(e, model, OP, method, settings)
    stream = OnlineStream(model, OP, method, settings, experiment="w")
    for k in range(e.n):
        step = stream.step(e.inputs[:, k], e.outputs[:, k])
        for o, tr in run.tracks.items():
            np.testing.assert_allclose(step.params[o], tr.params[k], rtol=0, atol=1e-12)
            np.testing.assert_allclose(step.predictions[o], tr.predictions[k], atol=1e-12)


def test_held_regressors_index_the_history():
    om = OutputModel({"a": Channel(1, 2, (1.0, 1.0)), "b": Channel(0, 1, (1.0,))})
    u = np.array([[1.0, 2.0, 3.0, 4.0], [10.0, 20.0, 30.0, 40.0]])
    X = held_regressors(om, history(u, om.max_lag), horizon=2)
    # at k = 3 the past inputs are u(2), u(1), u(0); columns a(k+m-2), a(k+m-3), b(k+m-1)
    np.testing.assert_array_equal(X[3], [[1, 2, 1, 30],      # m = 0: y(3)
                                         [1, 3, 2, 30],      # m = 1: y(4), b(3) held
                                         [1, 3, 3, 30]])     # m = 2: a(3) held too


def test_missing_output_or_unknown_method_is_a_user_error():
    e = weld(7, n=40)
    model = true_model()
    other = MAModel({"height": replace(model.outputs["depression"])})
    with pytest.raises(GtawidError, match="experiment 'w' has no output 'height'"):
        run_online(e, other, OP, "rls")
    with pytest.raises(GtawidError, match="method must be one of"):
        run_online(e, model, OP, "kalman")
    with pytest.raises(GtawidError, match=r"forgetting must be in \(0, 1\], got 1.5"):
        OnlineSettings("rls", forgetting=1.5)
    with pytest.raises(GtawidError, match="horizon must be an int >= 1"):
        OnlineSettings(horizon=0)
