"""Held-out validation with the initial state estimated (``fit --validate FILE
--initial-state estimate``, :mod:`gtawid.ident.validation`).

Oracles: a noise-free ARX(2) simulated by a plain Python loop from nonzero initial
outputs (the free run from the fitted state must reproduce it: fit 100 % to 1e-9, the
offset-only free run must not); the fitted initial state and offset against
``numpy.linalg.lstsq`` on a regression built by brute force (one loop simulation per
unit initial vector, one for a unit offset, one of the inputs alone); an unstable
(integrating) model scored and chosen only with the estimate.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import OPERATING_POINT
from helpers import run

from gtawid.core.experiment import Experiment
from gtawid.core.model import Channel, MAModel, OutputModel
from gtawid.core.seeds import stream
from gtawid.errors import SearchError
from gtawid.ident.validation import choose_class, validate
from gtawid.io.models import load_models
from gtawid.io.store import write_experiments

AR = (1.5, -0.7)                                 # poles 0.75 +- 0.37i: stable, slow
CHANNELS = {"current": Channel(0, 2, (0.05, 0.02)), "arc_length": Channel(1, 1, (-0.3,))}
N = 120


def _loop(ar, channels, u, b0, start, y_init):
    """``y(t) = b0 + sum_i ar_i y(t-i) + sum_c B_c u_c(t)`` for ``t >= start``, the
    outputs before ``start`` given (``y_init[i-1] = y(start-i)``), written out."""
    n = u.shape[1]
    y = np.full(n, np.nan)
    past = {start - i: v for i, v in enumerate(y_init, 1)}
    for t in range(start, n):
        v = b0
        for i, a in enumerate(ar, 1):
            v += a * (y[t - i] if t - i >= start else past[t - i])
        for row, ch in zip(u, channels.values()):
            for j, c in enumerate(ch.coefficients, ch.delay + 1):
                v += c * row[t - j] if t - j >= 0 else 0.0
        y[t] = v
    return y


def _experiment(y, u, name="h"):
    op = dict(OPERATING_POINT)
    out = np.vstack([y])
    return Experiment(name=name, period=0.5, inputs=u + np.array(list(op.values()))[:, None],
                      outputs=out, measured=np.isfinite(out), t=np.arange(y.size) * 0.5,
                      input_names=tuple(op), output_names=("depression",),
                      operating_point=op)


def _inputs(seed=0):
    return stream(seed, 0, 19).uniform(-1, 1, size=(2, N)) * np.array([[10.0], [1.5]])


def _model(ar=AR, b0=0.0):
    return MAModel({"depression": OutputModel(CHANNELS, b0, ar=ar)}, model_class="arx")


def test_an_arx_from_nonzero_initial_outputs_is_reproduced_only_with_the_estimate():
    u = _inputs()
    skip = _model().outputs["depression"].max_lag           # 2: the first scored sample
    y = np.r_[np.full(skip, np.nan), _loop(AR, CHANNELS, u, 0.4, skip, (9.0, -6.0))[skip:]]
    y[:skip] = (-6.0, 9.0)                     # y(t0-2), y(t0-1): measured, not scored
    exp = _experiment(y, u)
    est = validate({"m": _model(b0=3.0)}, [exp], OPERATING_POINT,
                   initial_state="estimate")
    off = validate({"m": _model(b0=3.0)}, [exp], OPERATING_POINT, initial_state="offset")
    row, plain = est.rows[0], off.rows[0]
    assert row["fit_free"] == pytest.approx(100.0, abs=1e-9)
    assert row["offset"] == pytest.approx(0.4, abs=1e-9)
    assert row["initial_state"] == pytest.approx([9.0, -6.0], abs=1e-8)
    assert plain["fit_free"] < 90.0 and "initial_state" not in plain
    assert est.to_dict()["initial_state"] == "estimate"
    assert "initial_state" not in off.to_dict()             # the default's file as before
    # k-step predictors use the measured outputs: exact too, with the fitted b0
    assert row["fit_k1"] == pytest.approx(100.0, abs=1e-9)


def _brute_force(om, u, y, t0):
    """``(b0, x..)`` by ``numpy.linalg.lstsq`` on the regression built by brute force
    (a loop simulation per unknown), and the fit % of the free run it gives."""
    zero_u, ar, na = np.zeros_like(u), om.ar, om.na
    unit = np.eye(na)
    cols = [_loop(ar, om.channels, zero_u, 1.0, t0, np.zeros(na))]
    cols += [_loop(ar, om.channels, zero_u, 0.0, t0, unit[i]) for i in range(na)]
    design = np.column_stack(cols)[t0:]
    forced = _loop(ar, om.channels, u, 0.0, t0, np.zeros(na))[t0:]
    theta = np.linalg.lstsq(design, y[t0:] - forced, rcond=None)[0]
    yhat, yy = forced + design @ theta, y[t0:]
    return theta, 100 * (1 - np.linalg.norm(yy - yhat) / np.linalg.norm(yy - yy.mean()))


def test_the_initial_state_and_offset_are_the_least_squares_of_a_brute_force_regression():
    u = _inputs(1)
    noise = stream(1, 1, 19).normal(0, 0.05, N)
    y = _loop(AR, CHANNELS, u, 0.2, 0, (1.0, 2.0)) + noise  # the truth is not the model
    model = _model(ar=(1.4, -0.6))
    row = validate({"m": model}, [_experiment(y, u)], OPERATING_POINT,
                   initial_state="estimate").rows[0]
    om = model.outputs["depression"]
    theta, fit = _brute_force(om, u, y, om.max_lag)
    assert row["offset"] == pytest.approx(theta[0], rel=1e-9)
    assert row["initial_state"] == pytest.approx(theta[1:], rel=1e-9)
    assert row["fit_free"] == pytest.approx(fit, abs=1e-9)


def test_fit_validate_initial_state_estimate_end_to_end(tmp_path):
    """The CLI's models.json: the option recorded, each row's fit % and state the brute
    force's for the written ARX model."""
    u, uh = _inputs(4), _inputs(5)
    train = write_experiments(tmp_path / "t.h5", [_experiment(
        _loop((0.8,), CHANNELS, u, 0.3, 0, (0.0,)) + stream(4, 1, 19).normal(0, 0.01, N),
        u, "1")])
    yh = _loop((0.8,), CHANNELS, uh, 0.5, 0, (4.0,)) + stream(5, 1, 19).normal(0, 0.01, N)
    held = write_experiments(tmp_path / "h.h5", [_experiment(yh, uh, "h")])
    out = tmp_path / "m.json"
    r = run("fit", train, "--out", out, "--model-class", "arx", "--max-delay", "2",
            "--max-order", "2", "--max-na", "2", "--jobs", "1", "--no-general",
            "--validate", held, "--initial-state", "estimate")
    assert r.exit_code == 0, r.output
    assert "offsets estimated with the initial state" in r.output
    doc = json.loads(out.read_text())
    assert doc["validation"]["initial_state"] == "estimate"
    om = load_models(out).models["1"].outputs["depression"]
    assert om.na >= 1
    row = doc["validation"]["rows"][0]
    theta, fit = _brute_force(om, uh, yh, om.max_lag)
    assert row["fit_free"] == pytest.approx(fit, abs=1e-8) and fit > 95
    assert row["initial_state"] == pytest.approx(theta[1:], rel=1e-7)


def test_a_moving_average_has_the_offset_alone():
    u = _inputs(2)
    ma = MAModel({"depression": OutputModel(CHANNELS, 0.0)})
    y = ma.outputs["depression"].predict(u, 1.0) + stream(2, 1, 19).normal(0, 0.1, N)
    exp = _experiment(y, u)
    # no output lags, no state: estimate is offset, and is recorded so (the rows as
    # before, no initial_state column); beside a model with lags it is the offset alone
    va = validate({"m": ma}, [exp], OPERATING_POINT, initial_state="estimate")
    vb = validate({"m": ma}, [exp], OPERATING_POINT, initial_state="offset")
    assert va.initial_state == "offset" and va.rows == vb.rows
    both = validate({"m": ma, "x": _model()}, [exp], OPERATING_POINT,
                    initial_state="estimate")
    a = next(r for r in both.rows if r["model"] == "m")
    assert both.initial_state == "estimate" and a["initial_state"] == []
    assert {k: v for k, v in a.items() if k != "initial_state"} == vb.rows[0]


@pytest.mark.parametrize("ar", [(1.001,), (1.0,)])
def test_an_integrating_model_is_chosen_only_with_the_estimate(ar):
    """A pole just outside 1, and exactly at 1 (A(1) = 0, no steady state: the default
    choice cannot score it from rest, where it stopped with "the model has a pole at
    z = 1"): the default keeps the moving average; with the estimate the ARX's free run
    from the fitted state reproduces the integrating record (oracle: the plain loop)."""
    u = _inputs(3)
    y = _loop(ar, CHANNELS, u, 0.0, 0, (50.0,)) + stream(3, 1, 19).normal(0, 0.01, N)
    exp = _experiment(y, u)
    ma = MAModel({"depression": OutputModel(CHANNELS, 0.0)})
    cands = {"ma": {"m": ma}, "arx": {"m": _model(ar=ar)}}
    plain = choose_class(cands, [exp], OPERATING_POINT, reference="m",
                         initial_state="offset")
    est = choose_class(cands, [exp], OPERATING_POINT, reference="m",
                       initial_state="estimate")
    assert _model(ar=ar).outputs["depression"].integrates() == (ar == (1.0,))
    assert plain.choice.chosen == {"depression": "ma"}
    assert next(s for s in plain.choice.scores if s["model_class"] == "arx")["fit_free"] is None
    assert est.choice.chosen == {"depression": "arx"}
    arx = next(s for s in est.choice.scores if s["model_class"] == "arx")
    assert arx["unstable"] and arx["fit_free"] > 99.0
    said = "\n".join(est.choice.lines())
    assert "is unstable" in said and "initial state" in est.choice.rule


def test_a_bad_initial_state_is_refused():
    exp = _experiment(np.zeros(N), _inputs())
    with pytest.raises(SearchError, match="initial_state must be one of"):
        validate({"m": _model()}, [exp], OPERATING_POINT, initial_state="zero")
    with pytest.raises(SearchError, match="needs offset 'estimated'"):
        validate({"m": _model()}, [exp], OPERATING_POINT, offset="model",
                 initial_state="estimate")


@pytest.mark.parametrize("args, fragment", [
    (("--initial-state", "zero"), "Invalid value for '--initial-state'"),
    (("--initial-state", "estimate"), "--initial-state does nothing without --validate FILE"),
])
def test_a_bad_option_is_one_line_and_exit_2(tmp_path, args, fragment):
    r = run("fit", tmp_path / "none.h5", "--out", tmp_path / "m.json", *args)
    assert r.exit_code == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], r.output


def test_a_model_that_diverges_over_a_long_record_scores_nan_and_is_not_chosen():
    # pole 1.5 over 3,000 samples: 1.5^3000 overflows; the scores are NaN (no LAPACK
    # failure, no hang), models.json's rows null, and the stable class is chosen
    rng = stream(0, 0, 23)
    n = 3000
    u = rng.uniform(-1, 1, size=(2, n)) * np.array([[10.0], [1.5]])
    exp = _experiment(rng.normal(0.0, 1.0, n), u)
    v = validate({"m": _model(ar=(1.5,))}, [exp], OPERATING_POINT, initial_state="estimate")
    assert np.isnan(v.rows[0]["fit_free"]) and np.isnan(v.rows[0]["offset"])
    row = json.loads(json.dumps(v.to_dict(), allow_nan=False))["rows"][0]
    assert row["fit_free"] is None and row["initial_state"] == [None]
    ma = MAModel({"depression": OutputModel(CHANNELS, 0.0)})
    c = choose_class({"ma": {"m": ma}, "arx": {"m": _model(ar=(1.5,))}}, [exp],
                     OPERATING_POINT, reference="m", initial_state="estimate")
    assert c.choice.chosen == {"depression": "ma"}


def test_too_few_scored_samples_for_the_state_are_refused():
    # an ARX(2) has 3 parameters to fit on the held-out record: 5 scored samples are few
    u = _inputs()[:, :7]
    exp = _experiment(_loop(AR, CHANNELS, u, 0.4, 0, (0.0, 0.0)), u)
    with pytest.raises(SearchError, match="too few to estimate an initial state"):
        validate({"m": _model()}, [exp], OPERATING_POINT, initial_state="estimate")
    assert validate({"m": _model()}, [exp], OPERATING_POINT,
                    initial_state="offset").rows[0]["n_samples"] == 5


def test_the_default_choice_says_the_estimate_would_score_an_unstable_candidate():
    ar = (1.802, -0.8)                         # poles 1.009 and 0.793: a slow drift
    u = _inputs(5)
    y = _loop(ar, CHANNELS, u, 0.0, 0, (20.0, 19.5)) + stream(5, 1, 19).normal(0, 0.01, N)
    cands = {"ma": {"m": MAModel({"depression": OutputModel(CHANNELS, 0.0)})},
             "arx": {"m": _model(ar=ar)}}
    plain, est = (choose_class(cands, [_experiment(y, u)], OPERATING_POINT, reference="m",
                               initial_state=s) for s in ("offset", "estimate"))
    hint = "with --initial-state estimate it is scored"
    assert plain.choice.chosen == {"depression": "ma"}
    assert "arx unstable, not scored" in "\n".join(plain.choice.lines())
    assert hint in "\n".join(plain.choice.lines())
    # what the hint promises: the same candidate from its fitted state is the truth
    assert est.choice.chosen == {"depression": "arx"}
    assert next(s["fit_free"] for s in est.choice.scores if s["model_class"] == "arx") > 99
    assert hint not in "\n".join(est.choice.lines())

