"""Tests of gtawid.core.experiment: a weld's input deviations need its whole operating point.

Oracle: the deviations u - u0 by hand; the error names the weld and the missing input.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from gtawid.core.regressors import stack


def test_a_missing_operating_point_is_an_error_not_zero():
    from gtawid.core.experiment import Experiment
    from gtawid.errors import GtawidError

    u = np.ones((2, 10))
    exp = Experiment("weld7", 0.5, u, np.zeros((2, 10)), np.ones((2, 10), bool),
                     np.arange(10) * 0.5, operating_point={"current": 120.0})
    with pytest.raises(GtawidError) as err:
        exp.input_deviations()
    assert "'weld7'" in str(err.value) and "'arc_length'" in str(err.value)
    with pytest.raises(GtawidError, match="'weld7'"):
        stack([exp], "depression", 3)
    ok = Experiment("w", 0.5, u, np.zeros((2, 10)), np.ones((2, 10), bool),
                    np.arange(10) * 0.5, operating_point={"current": 1.0, "arc_length": 0.5})
    assert_array_equal(ok.input_deviations(), np.vstack([np.zeros(10), np.full(10, 0.5)]))
