"""Tests of gtawid.analysis.gains: the static gain, the relative gain array, the pairing and the
Niederlinski index of a gain matrix.

Oracles: 3x3 relative gains from cofactors (numpy determinants of the minors) and from
np.linalg.inv; the RGA's row and column sums and its scale invariance (hypothesis); the
Niederlinski index against the former sign-times-product formula and a 2x2 by hand; every
assignment of a 3x3 considered; static gains as sums of the known coefficients.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from helpers import true_model
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from gtawid.errors import AnalysisError
from gtawid.analysis.uncertainty import bootstrap_intervals
from gtawid.analysis.gains import (gain_unit, niederlinski_index, normalized_gain, pairing,
                                   relative_gain_array, static_gain)

from gtawid.io.paper import load_paper
from gtawid.analysis.rga import input_half_ranges


def test_3x3_against_cofactors_and_numpy_inverse():
    rng = np.random.default_rng(3)
    phi = rng.normal(size=(3, 3)) + 3 * np.eye(3)
    det = np.linalg.det(phi)
    cof = np.array([[(-1) ** (i + j) * np.linalg.det(np.delete(np.delete(phi, i, 0), j, 1))
                     for j in range(3)] for i in range(3)])
    lam = relative_gain_array(phi)
    assert_allclose(lam, phi * cof / det, rtol=1e-10)
    assert_allclose(lam, phi * np.linalg.inv(phi).T, rtol=1e-12)


well_conditioned = st.integers(2, 4).flatmap(lambda n: st.lists(
    st.floats(-3, 3, allow_nan=False), min_size=n * n, max_size=n * n).map(
    lambda v: np.array(v).reshape(n, n) + 4 * n * np.eye(n)))   # diagonally dominant


@settings(max_examples=40, deadline=None)
@given(well_conditioned)
def test_rows_and_columns_sum_to_one_and_scaling_does_not_matter(phi):
    lam = relative_gain_array(phi)
    assert_allclose(lam.sum(axis=0), 1.0, atol=1e-9)
    assert_allclose(lam.sum(axis=1), 1.0, atol=1e-9)
    d_out, d_in = np.linspace(0.5, 3.0, phi.shape[0]), np.linspace(2.0, 0.1, phi.shape[1])
    assert_allclose(relative_gain_array(normalized_gain(phi, d_in, 1 / d_out)), lam,
                    atol=1e-8)


def test_singular_phi_is_an_analysis_error():
    with pytest.raises(AnalysisError, match=r"static gain matrix is singular \(cond = "):
        relative_gain_array([[1.0, 2.0], [2.0, 4.0]])


def test_static_gain_and_normalized_gain():
    m = true_model()
    assert_allclose(static_gain(m), [[0.12, -0.3], [0.3, 4.0]])
    # paper: 105-135 A and 1-5 mm -> half ranges 15 A and 2 mm
    assert input_half_ranges(load_paper()) == {"current": 15.0, "arc_length": 2.0}
    assert_allclose(normalized_gain(static_gain(m), [15.0, 2.0], [0.3, 2.0]),
                    [[0.12 * 15 / 0.3, -0.3 * 2 / 0.3], [0.3 * 15 / 2.0, 4.0 * 2 / 2.0]])


def old_niederlinski(phi, assignment):
    """Permutation sign times det(phi) over the paired product (the old code, the oracle)."""
    cols = [j for _, j in sorted(assignment)]
    sign, seen = 1, list(cols)
    for i in range(len(seen)):
        while seen[i] != i:
            j = seen[i]
            seen[i], seen[j] = seen[j], seen[i]
            sign = -sign
    return sign * np.linalg.det(phi) / np.prod([phi[i, j] for i, j in assignment])


@pytest.mark.parametrize("n", [2, 3, 4])
def test_niederlinski_equals_the_old_sign_times_product(n):
    import itertools

    phi = np.random.default_rng(n).normal(size=(n, n))
    for cols in itertools.permutations(range(n)):
        assignment = list(zip(range(n), cols))
        assert niederlinski_index(phi, assignment) == pytest.approx(
            old_niederlinski(phi, assignment), rel=1e-10)
    # a hand case: 2x2 off-diagonal pairing, NI = det / (phi12 phi21) with det's sign
    m = np.array([[1.0, 2.0], [3.0, 4.0]])
    assert niederlinski_index(m, [(0, 1), (1, 0)]) == pytest.approx((4 - 6) / -6)


def test_bootstrap_pairing_probability_is_uncertain_near_one_half():
    # lambda11 = 0.5 exactly when a d = -b c: both pairings are equally good; the
    # bootstrap must choose each a fair share of the time.
    phi = np.array([[1.0, -1.0], [1.0, 1.0]])
    assert_allclose(relative_gain_array(phi), 0.5)
    rng = np.random.default_rng(0)
    reps = phi + 0.05 * rng.normal(size=(400, 2, 2))
    boot = bootstrap_intervals(reps, pairing(relative_gain_array(phi)))
    assert 0.3 < boot.pairing_probability < 0.7


def test_every_assignment_is_considered():
    # A 3x3 RGA whose best pairing is not the identity and not a single swap.
    lam = np.full((3, 3), 0.0)
    for i, j in [(0, 1), (1, 2), (2, 0)]:
        lam[i, j] = 1.0
    assert pairing(lam).assignment == ((0, 1), (1, 2), (2, 0))


def test_dimensionless_gain_units():
    assert gain_unit("1", "1") == "1"
    assert gain_unit("", "kW") == "1/kW"
    assert gain_unit("degC", "-") == "degC"
    assert gain_unit("pixel_y", "A") == "pixel_y/A"            # as before
