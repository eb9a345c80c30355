"""Tests of gtawid.core.persistence: the persistence-of-excitation order, the cross-correlation
of two inputs and the run lengths of a signal.

Oracles: statsmodels' ccf and a brute-force sum (and the former hand-written version); the
order of a constant, of sums of sinusoids (twice their number), of a repeated m-sequence (its
period) and of an input beside its delayed copy, known from theory; the bisection against a
linear scan of the ranks; run lengths counted by hand.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from statsmodels.tsa.stattools import ccf

from gtawid.sim.excitation import prbs_bits
from gtawid.core.persistence import cross_correlation, persistence_order, run_lengths


def test_cross_correlation_matches_statsmodels_and_brute_force():
    rng = np.random.default_rng(11)
    x, y = rng.normal(size=80), rng.normal(size=80) + 0.5 * rng.normal(size=80)
    lags, r = cross_correlation(x, y, 7)
    assert lags.tolist() == list(range(-7, 8))
    np.testing.assert_allclose(r[7:], ccf(x, y, adjusted=False, fft=False)[:8], atol=1e-12)
    np.testing.assert_allclose(r[7::-1], ccf(y, x, adjusted=False, fft=False)[:8],
                               atol=1e-12)
    xd, yd, n = x - x.mean(), y - y.mean(), x.size
    brute = [sum(xd[t + k] * yd[t] for t in range(n) if 0 <= t + k < n)
             / (n * x.std() * y.std()) for k in lags]
    np.testing.assert_allclose(r, brute, atol=1e-12)


def old_cross_correlation(x, y, max_lag):
    """gtawid's hand-written version before scipy.signal.correlate (the oracle)."""
    n, lags = x.shape[0], np.arange(-max_lag, max_lag + 1)
    xd, yd = x - x.mean(), y - y.mean()
    full = np.correlate(xd, yd, "full")
    return lags, np.clip(full[lags + n - 1] / (n * x.std() * y.std()), -1.0, 1.0)


@pytest.mark.parametrize("n, max_lag", [(200, 20), (31, 30), (64, 5)])
def test_cross_correlation_equals_the_old_implementation(n, max_lag):
    rng = np.random.default_rng(n)
    x, y = rng.normal(size=n), rng.normal(size=n).cumsum()
    lags, r = cross_correlation(x, y, max_lag)
    old_lags, old = old_cross_correlation(x, y, max_lag)
    np.testing.assert_array_equal(lags, old_lags)
    np.testing.assert_array_equal(r, old)         # bit for bit: results/ keep their bytes


def test_cross_correlation_of_a_constant_is_nan():
    _, r = cross_correlation(np.ones(30), np.arange(30.0), 3)
    assert np.isnan(r).all()


def mls(degree: int) -> np.ndarray:
    """One period of the m-sequence of this degree, as +-1."""
    bits = prbs_bits(degree, 1, 2 ** degree - 1)
    return 2.0 * bits - 1.0


def test_pe_order_of_a_constant():
    assert persistence_order(np.full(50, 3.0), centered=False) == 1
    assert persistence_order(np.full(50, 3.0)) == 0


@pytest.mark.parametrize("m", [1, 2, 3])
def test_pe_order_of_sinusoids_is_twice_their_number(m):
    k = np.arange(300)
    u = sum(np.sin(w * k + w) for w in (0.3, 0.9, 1.7)[:m])
    assert persistence_order(u, 40, centered=False) == 2 * m


@pytest.mark.parametrize("degree", [3, 4, 5])
def test_pe_order_of_a_repeated_m_sequence_is_its_period(degree):
    n_period = 2 ** degree - 1
    u = np.tile(mls(degree), 8)
    assert persistence_order(u, 3 * n_period, centered=False) == n_period
    assert persistence_order(u, 3 * n_period) == n_period - 1


def test_joint_pe_order_of_an_input_and_its_delayed_copy():
    w = np.random.default_rng(3).normal(size=400)
    u = np.vstack([w[3:], w[:-3]])  # u2(k) = u1(k-3): lags 4.. of u2 repeat u1's
    assert persistence_order(u, 30) == 3
    assert persistence_order(np.vstack([w, 2 * w])) == 0
    assert persistence_order(w, 30) == 30  # white noise: every order checked


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(0, 2), min_size=20, max_size=40), st.booleans())
def test_pe_bisection_matches_a_linear_rank_scan(values, centered):
    u = np.array(values, dtype=float)
    got = persistence_order(u, 8, centered=centered)
    if centered:
        u = u - u.mean()
    rms = np.sqrt(np.mean(u ** 2))
    expected = 0
    for order in range(1, 9):
        if rms == 0 or order > (u.size - 1) // 2:
            break
        x = np.array([u[k - order:k] for k in range(order, u.size)]) / rms
        x = x - x.mean(axis=0) if centered else x
        s = np.linalg.svd(x, compute_uv=False)
        if s[-1] <= 1e-5 * s[0]:  # PE_TOL = 1e-10 on eigenvalues = 1e-5 on singular values
            break
        expected = order
    assert got == expected


def test_run_lengths():
    assert run_lengths(np.array([1, 1, 2, 2, 2, 1.0])).tolist() == [2, 3, 1]
    assert run_lengths(np.array([4.0])).tolist() == [1]
