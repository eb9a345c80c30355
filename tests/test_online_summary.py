"""Tests of gtawid.online.summary, many welds identified on-line and their RMS prediction
errors per horizon (``gtawid online``'s summary, whose command is tests/test_cli_online.py's).

Oracles: numpy on each run's own prediction errors (the RMS per horizon over the measured
targets of one weld, and over the targets of every weld stacked for the pooled row, not
the mean of the welds' RMS); the noise sigma each weld records, and a pooled floor only
when every weld records one; the last measured sample of a weld counted by hand for the
horizon refused; the horizons shown (1, 5, 10, ... and K) written out by hand.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import synthetic_experiment

from gtawid.core.model import Channel, MAModel, OutputModel
from gtawid.errors import OnlineError
from gtawid.online.realtime import EVENTS, OnlineSettings
from gtawid.online.summary import NOISE, identify_online, shown_horizons

MODEL = MAModel({"y": OutputModel({"u": Channel(1, 2, (2.0, 0.5))}, intercept=1.0)})
SETTINGS = OnlineSettings("rls", horizon=6)


@pytest.fixture(scope="module")
def result():
    """Two welds of 60 and 90 samples (the first 3 unmeasured); only the first records
    its noise sigma."""
    a = synthetic_experiment("a", MODEL, n=60, seed=1, sigma=0.1, unmeasured=3)
    b = synthetic_experiment("b", MODEL, n=90, seed=2, sigma=0.1, unmeasured=3)
    a = replace(a, attrs={"noise_sigma": {"y": 0.1}})
    return identify_online([a, b], MODEL, {"u": 1.0}, SETTINGS, model_name="m",
                           methods=("rls",))


def _rms(errors: np.ndarray) -> np.ndarray:
    e = np.asarray(errors)
    return np.array([np.sqrt(np.mean(col[~np.isnan(col)] ** 2)) for col in e.T])


def test_shown_horizons_are_one_every_fifth_and_the_last():
    assert shown_horizons(12) == [1, 5, 10, 12]
    assert shown_horizons(15) == [1, 5, 10, 15]
    assert shown_horizons(3) == [1, 3] and shown_horizons(1) == [1]


def test_each_welds_rms_and_the_pooled_rms_are_those_of_its_errors(result):
    errors = {n: run.tracks["y"].errors for n, run in result.runs.items()}
    assert list(result.runs) == ["a", "b"] and errors["a"].shape[1] == 6
    for n in ("a", "b"):
        np.testing.assert_allclose(result.rms[(n, "y", "rls")], _rms(errors[n]), rtol=1e-12)
    pooled = _rms(np.vstack([errors["a"], errors["b"]]))
    np.testing.assert_allclose(result.rms[("all", "y", "rls")], pooled, rtol=1e-12)
    mean_of_two = (result.rms[("a", "y", "rls")] + result.rms[("b", "y", "rls")]) / 2
    assert not np.allclose(pooled, mean_of_two, rtol=1e-9)      # weighted by targets


def test_the_noise_floor_is_each_welds_sigma_and_pooled_only_when_all_know_it(result):
    np.testing.assert_array_equal(result.rms[("a", "y", NOISE)], np.full(6, 0.1))
    assert ("b", "y", NOISE) not in result.rms and ("all", "y", NOISE) not in result.rms
    assert set(result.rms) == {("a", "y", "rls"), ("b", "y", "rls"), ("all", "y", "rls"),
                               ("a", "y", NOISE)}


def test_the_frame_shows_the_chosen_horizons_and_the_dict_every_one(result):
    frame = result.to_frame()
    assert [c for c in frame.columns if c.startswith("m=")] == ["m=1", "m=5", "m=6"]
    row = frame[(frame.experiment == "all") & (frame.method == "rls")].iloc[0]
    np.testing.assert_allclose([row["m=1"], row["m=5"], row["m=6"]],
                               result.rms[("all", "y", "rls")][[0, 4, 5]], rtol=1e-12)
    doc = result.to_dict()
    assert doc["model"] == "m" and len(doc["rms"]) == 4
    assert all(len(r["rms"]) == 6 for r in doc["rms"])
    want = {k: sum(int(run.tracks["y"].events[k]) for run in result.runs.values())
            for k in EVENTS}
    assert doc["events"] == {"y": want}


def test_a_horizon_beyond_the_last_measured_sample_is_refused():
    e = synthetic_experiment("short", MODEL, n=8, seed=3)        # measured 0..7: last 7
    with pytest.raises(OnlineError, match=r"experiment 'short' .*last is sample 7\); give "
                                          r"at most 7"):
        identify_online([e], MODEL, {"u": 1.0}, OnlineSettings("rls", horizon=8),
                        methods=("rls",))
    at_most = identify_online([e], MODEL, {"u": 1.0}, OnlineSettings("rls", horizon=7),
                              methods=("rls",))
    assert at_most.rms[("short", "y", "rls")].shape == (7,)
