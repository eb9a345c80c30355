"""Tests of gtawid.core.regressors: lagged regressors per experiment, stacked.

Oracles: a hand-written double loop for :func:`lag_matrix`; experiments with distinct
constant inputs, whose every lag must carry its own experiment's constant (a lag that
crossed a boundary would carry the other's); masks set by hand.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_array_equal

from gtawid.errors import SearchError
from gtawid.core.regressors import lag_matrix, scored_rows, stack
from gtawid.core.experiment import Experiment

from conftest import OPERATING_POINT, random_model, synthetic_experiment


def constant_experiment(name: str, current: float, arc: float, n: int = 12) -> Experiment:
    """Inputs held at one value each; outputs 0..n-1 (so rows can be traced)."""
    inputs = np.vstack([np.full(n, current), np.full(n, arc)])
    outputs = np.vstack([np.arange(n, dtype=float), -np.arange(n, dtype=float)])
    return Experiment(name, 0.5, inputs, outputs, np.ones((2, n), bool), np.arange(n) * 0.5,
                      operating_point=OPERATING_POINT)


@settings(max_examples=40, deadline=None)
@given(st.integers(5, 40), st.lists(st.integers(0, 4), min_size=1, max_size=5),
       st.integers(0, 2 ** 31 - 1))
def test_lag_matrix_matches_loop(n, lags, seed):
    rng = np.random.default_rng(seed)
    x = rng.standard_normal(n)
    rows = np.sort(rng.choice(np.arange(4, n), size=min(6, n - 4), replace=False))
    want = np.empty((rows.size, len(lags)))
    for r, k in enumerate(rows):
        for j, lag in enumerate(lags):
            want[r, j] = x[k - lag]
    assert_array_equal(lag_matrix(x, lags, rows), want)


def test_lag_matrix_refuses_a_lag_before_the_first_sample():
    with pytest.raises(ValueError, match="before the first sample"):
        lag_matrix(np.arange(5.0), [3], np.array([2, 4]))


def test_stack_layout_matches_loop():
    model = random_model(np.random.default_rng(3))
    exp = synthetic_experiment("a", model, n=30, seed=3)
    data = stack([exp], "width", 6)
    dev = exp.inputs - np.array([120.0, 3.0])[:, None]
    assert_array_equal(data.rows, np.arange(6, 30))
    assert_array_equal(data.y, exp.outputs[1, 6:])
    for r, k in enumerate(data.rows):
        for c in range(2):
            for m in range(1, 7):
                assert data.lags[r, c, m - 1] == dev[c, k - m]


def test_stack_never_lets_a_lag_cross_an_experiment_boundary():
    a = constant_experiment("a", 130.0, 4.0)
    b = constant_experiment("b", 110.0, 1.5, n=9)
    data = stack([a, b], "depression", 3)
    assert data.experiments == ("a", "b")
    assert_array_equal(data.group, [0] * 9 + [1] * 6)
    assert_array_equal(data.rows, list(range(3, 12)) + list(range(3, 9)))
    # deviations: a is (+10 A, +1 mm), b is (-10 A, -1.5 mm), at every lag of every row
    assert_array_equal(data.lags[data.group == 0], np.broadcast_to([[10.0], [1.0]], (9, 2, 3)))
    assert_array_equal(data.lags[data.group == 1], np.broadcast_to([[-10.0], [-1.5]], (6, 2, 3)))
    assert_array_equal(data.y, np.r_[np.arange(3, 12), np.arange(3, 9)])
    assert_array_equal(data.offset_matrix(), np.c_[data.group == 0, data.group == 1].astype(float))


def test_stack_excludes_masked_and_nan_outputs():
    exp = constant_experiment("a", 125.0, 3.5)
    measured = exp.measured.copy()
    measured[0, [4, 7]] = False
    outputs = exp.outputs.copy()
    outputs[0, 9] = np.nan                      # NaN although marked measured
    outputs[0, [4, 7]] = np.nan
    exp = dataclasses.replace(exp, measured=measured, outputs=outputs)
    assert_array_equal(scored_rows(exp, "depression", 3), [3, 5, 6, 8, 10, 11])
    data = stack([exp], "depression", 3)
    assert_array_equal(data.rows, [3, 5, 6, 8, 10, 11])
    assert_array_equal(data.y, [3, 5, 6, 8, 10, 11])
    assert stack([exp], "width", 3).n == 9     # the other output keeps its samples


def test_columns_select_the_window_of_each_channel():
    data = stack([synthetic_experiment("a", random_model(np.random.default_rng(1)), 40)],
                 "depression", 7)
    x = data.columns({"current": (2, 3), "arc_length": (0, 1)})
    assert_array_equal(x, np.hstack([data.lags[:, 0, 2:5], data.lags[:, 1, 0:1]]))
    with pytest.raises(SearchError, match=r"current: delay 5 \+ order 3 exceeds .* 7"):
        data.columns({"current": (5, 3), "arc_length": (0, 1)})


def test_stack_errors_name_the_problem():
    a = constant_experiment("a", 125.0, 3.5)
    other = dataclasses.replace(constant_experiment("b", 125.0, 3.5),
                                input_names=("current", "speed"))
    with pytest.raises(SearchError, match="no experiments"):
        stack([], "depression", 2)
    with pytest.raises(SearchError, match=r"'b' has inputs \['current', 'speed'\]"):
        stack([a, other], "depression", 2)
    with pytest.raises(SearchError, match="'a' has no output 'penetration'"):
        stack([a], "penetration", 2)
    bad = a.inputs.copy()
    bad[1, 0] = np.nan
    with pytest.raises(SearchError, match="'a': inputs contain NaN"):
        stack([dataclasses.replace(a, inputs=bad)], "depression", 2)
