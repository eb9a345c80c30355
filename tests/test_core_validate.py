"""Tests of gtawid.core.validate: one message form for every scalar check."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gtawid.core.validate import (check_choice, check_fraction, check_int, check_real,
                                  is_int, is_real)
from gtawid.errors import DataFileError, GtawidError, SearchError


@pytest.mark.parametrize("x, want", [(3, True), (np.int64(3), True), (True, False),
                                     (np.bool_(True), False), (3.0, False), ("3", False)])
def test_is_int(x, want):
    assert is_int(x) is want


@pytest.mark.parametrize("x, want", [(0.5, True), (np.float32(2), True), (3, True),
                                     (math.nan, False), (math.inf, False), (False, False),
                                     (None, False), ("1", False)])
def test_is_real(x, want):
    assert is_real(x) is want


@pytest.mark.parametrize("call, name, value, expected", [
    (lambda: check_int(0, "max_order", 1), "max_order", 0, "an int >= 1"),
    (lambda: check_int(2.5, "max_order", 1, whole=True), "max_order", 2.5, "an int >= 1"),
    (lambda: check_int(101, "max_lag", 0, 100), "max_lag", 101, "an int in 0..100"),
    (lambda: check_real(-1.0, "sigma", 0), "sigma", -1.0, "a number >= 0"),
    (lambda: check_real(0.0, "period", 0, low_open=True, unit="s"), "period", 0.0,
     "a number > 0 (s)"),
    (lambda: check_real(math.nan, "x"), "x", math.nan, "a finite number"),
    (lambda: check_fraction(1.0, "alpha"), "alpha", 1.0, "a number in (0, 1)"),
    (lambda: check_choice("r2", "criterion", ("bic", "aic")), "criterion", "r2",
     "one of bic, aic"),
])
def test_messages_name_the_argument_the_value_and_the_need(call, name, value, expected):
    with pytest.raises(GtawidError) as err:
        call()
    assert str(err.value) == f"{name} must be {expected}, got {value!r}"


def test_values_are_returned_converted_and_the_error_class_is_the_callers():
    assert check_int(np.int64(4), "n", 1) == 4 and type(check_int(3.0, "n", whole=True)) is int
    assert check_real(np.float32(0.5), "a", 0, 1) == 0.5
    with pytest.raises(SearchError):
        check_int(-1, "max_delay", 0, error=SearchError)
    with pytest.raises(DataFileError):
        check_real("x", "f.json: sigma", error=DataFileError)
    with pytest.raises(ValueError):
        check_int(-1, "delay", 0, error=ValueError)
