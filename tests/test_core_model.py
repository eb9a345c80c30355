"""Tests of gtawid.core.model: channels, the FIR simulation, static gains and models.json.

Oracles: a case worked by hand (below, sample by sample), the explicit loop over samples
and lags of ``conftest.ma_loop`` (the paper's Eqs. 6-7 written out), ``math.fsum`` and
hand sums for the static gains, and JSON round trips checked field by field (hypothesis).
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
from conftest import ma_loop, random_model, step_inputs
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from gtawid import INPUTS, OUTPUTS
from gtawid.errors import DataFileError, GtawidError
from gtawid.core.model import MODELS_FORMAT, Channel, MAModel, ModelSet, OutputModel
from gtawid.io.models import load_models, write_models

# --------------------------------------------------------------------------- Channel


@pytest.mark.parametrize("kwargs, fragment", [
    # -1 is a same-sample channel (fit --min-lag 0): the first lag is 0
    ({"delay": -2, "order": 1, "coefficients": (1.0,)}, "delay must be an int >= -1, got -2"),
    ({"delay": 1.5, "order": 1, "coefficients": (1.0,)}, "delay must be an int >= -1, got 1.5"),
    ({"delay": 0, "order": 0, "coefficients": ()}, "order must be an int >= 1, got 0"),
    ({"delay": 0, "order": 2, "coefficients": (1.0,)},
     "a channel of order 2 needs 2 coefficients, got 1"),
    ({"delay": 0, "order": 1, "coefficients": (1.0, 2.0)},
     "a channel of order 1 needs 1 coefficients, got 2"),
])
def test_channel_validation(kwargs, fragment):
    with pytest.raises(ValueError, match=re.escape(fragment)):
        Channel(**kwargs)


def test_channel_normalises_types_lags_and_kernel():
    ch = Channel(2.0, 3, [1, 2, 3])
    assert (type(ch.delay), type(ch.order), ch.coefficients) == (int, int, (1.0, 2.0, 3.0))
    assert list(ch.lags) == [3, 4, 5]                    # d+1 .. d+M
    assert_array_equal(ch.impulse_response(), [0, 0, 0, 1, 2, 3])   # weight of u(k-m)


def test_static_gain_is_the_exact_sum():
    assert Channel(0, 3, (0.1, 0.2, 0.3)).static_gain == pytest.approx(0.6, abs=1e-15)
    # fsum: a naive left-to-right sum of (1e16, 1, -1e16) gives 0.
    assert Channel(4, 3, (1e16, 1.0, -1e16)).static_gain == 1.0


# --------------------------------------------------------------------------- predict

def test_predict_hand_computed_case():
    # y(k) = 5 + 2 u(k-2) - u(k-3) + 10 v(k-1), zero input before k = 0:
    #   k=0: 5;  k=1: 5;  k=2: 5 + 2*1 + 10*1 = 17;  k=3: 5 - 1 = 4;  k=4: 5;
    #   k=5: 5 + 2*u(3) = 11 (u(3) = 3 acts two samples later).
    m = OutputModel({"current": Channel(1, 2, (2.0, -1.0)),
                     "arc_length": Channel(0, 1, (10.0,))}, intercept=5.0)
    u = np.array([[1.0, 0, 0, 3, 0, 0], [0, 1, 0, 0, 0, 0]])
    assert_allclose(m.predict(u), [5, 5, 17, 4, 5, 11], atol=1e-12)
    assert_allclose(m.predict(u, intercept=0.0), [0, 0, 12, -1, 0, 6], atol=1e-12)
    assert m.structure == {"current": (1, 2), "arc_length": (0, 1)}     # (d, M) by hand


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 60))
def test_predict_matches_the_explicit_loop(seed, n):
    rng = np.random.default_rng(seed)
    model = random_model(rng, max_delay=6, max_order=4, intercept=3.5)
    u = step_inputs(rng, n, hold=1)
    y = model.predict(u)
    assert y.shape == (len(OUTPUTS), n)
    for row, om in zip(y, model.outputs.values()):
        struct = {k: (c.delay, c.order) for k, c in om.channels.items()}
        coefs = {k: c.coefficients for k, c in om.channels.items()}
        assert_allclose(row, 3.5 + ma_loop(u, struct, coefs, model.inputs),
                        rtol=1e-12, atol=1e-12)


def test_predict_rejects_wrong_input_shape():
    m = OutputModel({"current": Channel(0, 1, (1.0,)), "arc_length": Channel(0, 1, (1.0,))})
    with pytest.raises(ValueError, match=r"inputs must have shape \(2, n\); got \(3, 4\)"):
        m.predict(np.zeros((3, 4)))


def test_pooled_intercepts_per_experiment():
    om = OutputModel({"current": Channel(0, 1, (1.0,))}, intercept={"1": 8.0, "2": 9.5})
    model = MAModel({"depression": om}, experiments=["1", "2"])
    assert model.experiments == ("1", "2")
    assert_allclose(model.predict(np.array([[1.0, 0.0]]), "2"), [[9.5, 10.5]])
    with pytest.raises(GtawidError, match="no intercept for experiment '3'"):
        om.intercept_for("3")


# --------------------------------------------------------------------------- MAModel

def small_model() -> MAModel:
    """Phi = [[0.04+0.06+0.02, -0.3], [0.2+0.1, 4.0]] = [[0.12, -0.3], [0.3, 4.0]]."""
    return MAModel({
        "depression": OutputModel({"current": Channel(3, 3, (0.04, 0.06, 0.02)),
                                   "arc_length": Channel(4, 1, (-0.3,))}, 9.0, sigma=0.3,
                                  n_samples=150, criterion="bic"),
        "width": OutputModel({"current": Channel(2, 2, (0.2, 0.1)),
                              "arc_length": Channel(3, 1, (4.0,))}, 140.0, sigma=2.0)},
        experiments=("1",))


def test_mamodel_static_gain_matrix():
    m = small_model()
    assert m.inputs == INPUTS and m.output_names == OUTPUTS
    assert_allclose(m.static_gain(), [[0.12, -0.3], [0.3, 4.0]], rtol=1e-14)


def test_mamodel_needs_outputs_with_the_same_inputs():
    a = OutputModel({"current": Channel(0, 1, (1.0,))})
    b = OutputModel({"arc_length": Channel(0, 1, (1.0,))})
    with pytest.raises(ValueError, match="all outputs must have the same inputs"):
        MAModel({"depression": a, "width": b})
    with pytest.raises(ValueError, match="at least one output"):
        MAModel({})


# --------------------------------------------------------------------------- round trip

finite = st.floats(allow_nan=False, allow_infinity=False)


@st.composite
def channels(draw):
    order = draw(st.integers(1, 5))
    return Channel(draw(st.integers(0, 30)), order,
                   tuple(draw(st.lists(finite, min_size=order, max_size=order))))


@st.composite
def output_models(draw, experiments):
    intercept = draw(st.one_of(finite, st.fixed_dictionaries(
        {e: finite for e in experiments})))
    return OutputModel({i: draw(channels()) for i in INPUTS}, intercept=intercept,
                       sigma=draw(st.none() | st.floats(1e-6, 1e6)),
                       n_samples=draw(st.none() | st.integers(1, 10_000)),
                       criterion=draw(st.sampled_from([None, "bic", "aic", "ftest", "paper"])))


@st.composite
def model_sets(draw):
    names = draw(st.lists(st.sampled_from(["1", "2", "3", "general"]), min_size=1,
                          max_size=4, unique=True))
    exps = tuple(draw(st.lists(st.sampled_from(["1", "2", "3"]), max_size=3, unique=True)))
    models = {n: MAModel({o: draw(output_models(exps)) for o in OUTPUTS}, exps)
              for n in names}
    return ModelSet(models, operating_point={"current": draw(finite),
                                             "arc_length": draw(finite)},
                    extra=draw(st.sampled_from([{}, {"search": {"max_delay": 25}}])))


@settings(max_examples=40, deadline=None)
@given(ms=model_sets())
def test_to_dict_from_dict_round_trip(ms):
    d = ms.to_dict()
    assert d["format"] == MODELS_FORMAT
    back = ModelSet.from_dict(json.loads(json.dumps(d, allow_nan=False)))
    assert back == ms
    assert back.to_dict() == d


def test_save_load_and_refuse_overwrite(tmp_path):
    ms = ModelSet({"1": small_model()}, {"current": 120.0, "arc_length": 3.0})
    path = write_models(tmp_path / "models.json", ms.to_dict())
    assert load_models(path) == ms
    before = path.read_bytes()
    other = ModelSet({"2": small_model()}, {"current": 110.0, "arc_length": 3.0})
    with pytest.raises(GtawidError, match="exists; use --force"):
        write_models(path, other.to_dict())
    assert path.read_bytes() == before
    write_models(path, other.to_dict(), force=True)
    assert load_models(path) == other


# --------------------------------------------------------------------------- load errors

def good_dict() -> dict:
    return ModelSet({"1": small_model()}, {"current": 120.0, "arc_length": 3.0}).to_dict()


def broken(change) -> dict:
    d = good_dict()
    change(d)
    return d


CH = ("models", "1", "outputs", "depression", "channels", "current")


def _set(d: dict, keys: tuple, value) -> None:
    for k in keys[:-1]:
        d = d[k]
    d[keys[-1]] = value


@pytest.mark.parametrize("content, fragments", [
    ("{not json", ["not valid JSON"]),
    (broken(lambda d: d.update(format="gtawid.models/2")),
     ["format is 'gtawid.models/2', expected 'gtawid.models/1'"]),
    (broken(lambda d: d.pop("format")), ["missing key 'format'"]),
    (broken(lambda d: d.pop("models")), ["missing key 'models'"]),
    (broken(lambda d: d.update(models={})), [".models: expected a non-empty object"]),
    (broken(lambda d: _set(d, CH + ("coefficients",), [0.04])),
     ["models.1.outputs.depression.channels.current",
      "a channel of order 3 needs 3 coefficients, got 1"]),
    (broken(lambda d: _set(d, ("models", "1", "outputs", "width", "sigma"), "big")),
     ["models.1.outputs.width.sigma", "sigma must be a number >= 0, got 'big'"]),
    (broken(lambda d: _set(d, ("models", "1", "outputs", "width", "sigma"), -1.0)),
     ["models.1.outputs.width.sigma", "sigma must be a number >= 0, got -1.0"]),
    (broken(lambda d: _set(d, ("models", "1", "outputs", "width", "n_samples"), 3.5)),
     ["models.1.outputs.width.n_samples", "n_samples must be an int >= 0, got 3.5"]),
    (broken(lambda d: _set(d, ("models", "1", "experiments"), 5)),
     ["models.1.experiments", "expected a list of names, got 5"]),
    (broken(lambda d: _set(d, CH + ("delay",), True)),
     ["models.1.outputs.depression.channels.current", "delay must be an int >= -1, got True"]),
    (broken(lambda d: _set(d, CH + ("coefficients",), [0.04, "x", 0.02])),
     ["models.1.outputs.depression.channels.current.coefficients", "'x'"]),
    (broken(lambda d: _set(d, CH + ("delay",), -2)),
     ["models.1.outputs.depression.channels.current", "delay must be an int >= -1, got -2"]),
    (broken(lambda d: _set(d, ("operating_point", "current"), None)),
     ["operating_point.current", "current must be a finite number, got None"]),
    ("[1, 2]", ["expected an object, got list"]),
])
def test_load_errors_name_the_file_and_the_key(tmp_path, content, fragments):
    path = tmp_path / "models.json"
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    with pytest.raises(DataFileError) as err:
        load_models(path)
    msg = str(err.value)
    assert "\n" not in msg
    for f in [str(path)] + fragments:
        assert f in msg, msg


def test_load_missing_file(tmp_path):
    path = tmp_path / "nope.json"
    with pytest.raises(DataFileError, match=f"^{re.escape(str(path))}: no such file$"):
        load_models(path)
    with pytest.raises(DataFileError, match="is a directory, expected a file"):
        load_models(tmp_path)          # a directory is not a models file


def test_nan_in_the_file_is_refused(tmp_path):
    # json.loads accepts the NaN token; a model coefficient must still be finite.
    path = tmp_path / "models.json"
    path.write_text(json.dumps(good_dict()).replace("0.06", "NaN"))
    with pytest.raises(DataFileError, match="must be a finite number, got nan"):
        load_models(path)
    assert math.isnan(json.loads(path.read_text())["models"]["1"]["outputs"]["depression"]
                      ["channels"]["current"]["coefficients"][1])


def test_an_integrator_has_no_steady_state_and_says_so():
    # y(k) = y(k-1) + 0.5 u(k-1): A(q) = 1 - q^-1, A(1) = 0; a pole just inside is fine
    m = OutputModel({"current": Channel(0, 1, (0.5,))}, intercept=0.0, ar=(1.0,))
    for call in (lambda: m.gain("current"), lambda: m.level_for(),
                 lambda: m.predict(np.zeros((1, 5)))):
        with pytest.raises(GtawidError, match="pole at z = 1"):
            call()
    near = OutputModel({"current": Channel(0, 1, (0.5,))}, intercept=1.0, ar=(0.5,))
    assert near.gain("current") == pytest.approx(0.5 / 0.5)          # B(1) / A(1) by hand
    assert_allclose(near.predict(np.zeros((1, 3))), [2.0, 2.0, 2.0])  # b0 / A(1)


@pytest.mark.parametrize("ar", [(1.0,), (0.3, 0.7), (0.1, 0.2, 0.7)])
def test_a_pole_at_one_up_to_rounding_is_an_integrator(ar):
    # 1 - 0.3 - 0.7 is 5.6e-17 in floating point, not 0: still A(1) = 0
    m = OutputModel({"current": Channel(0, 1, (0.5,))}, intercept=1.0, ar=ar)
    assert abs(np.roots(m.denominator)).max() == pytest.approx(1.0)
    for call in (lambda: m.gain("current"), m.as_fir):
        with pytest.raises(GtawidError, match="pole at z = 1"):
            call()
