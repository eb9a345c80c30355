"""Tests of :func:`gtawid.ident.diagnostics.ljung_box` and the chi-square tail.

Oracles: statsmodels' ``acorr_ljungbox`` (the routine gtawid used before; it is not
imported by gtawid any more, to keep `gtawid fit` quick to start), ``scipy.stats.chi2.sf``
for :func:`gtawid.ident.diagnostics.chi2_sf`, and hand computations (in the doctests). The
F test is tested in test_ident_criteria.py.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy import stats
from statsmodels.stats.diagnostic import acorr_ljungbox

from gtawid.ident.diagnostics import chi2_sf, ljung_box


@given(n=st.integers(8, 300), lags=st.integers(1, 20), seed=st.integers(0, 2 ** 32 - 1),
       ar=st.floats(-0.9, 0.9), level=st.floats(-200, 200))
def test_ljung_box_equals_statsmodels(n, lags, seed, ar, level):
    lags = min(lags, n - 1)
    rng = np.random.default_rng(seed)
    w = rng.normal(size=n)
    e = np.empty(n)
    e[0] = w[0]
    for k in range(1, n):                        # AR(1): p-values far from uniform too
        e[k] = ar * e[k - 1] + w[k]
    e += level
    q, p = ljung_box(e, lags)
    ref = acorr_ljungbox(e, lags=[lags])
    # the same operations in the same order: equal to the last bits or so
    assert q == pytest.approx(float(ref["lb_stat"].iloc[0]), rel=1e-14, abs=1e-300)
    assert p == pytest.approx(float(ref["lb_pvalue"].iloc[0]), rel=1e-11, abs=1e-290)


@given(df=st.integers(1, 60), x=st.floats(0, 3000, allow_nan=False))
def test_chi2_sf_equals_scipy(df, x):
    ref = float(stats.chi2.sf(x, df))
    assert chi2_sf(x, df) == pytest.approx(ref, rel=1e-11, abs=1e-290)


def test_chi2_sf_edges():
    assert chi2_sf(0.0, 3) == 1.0 and chi2_sf(-1.0, 2) == 1.0
    assert chi2_sf(1e6, 10) == 0.0 and chi2_sf(1e300, 1) == 0.0
    assert chi2_sf(2.0, 2) == pytest.approx(np.exp(-1.0), rel=1e-15)   # df 2: exp(-x/2)


def test_a_constant_series_is_white():
    assert ljung_box(np.full(30, 4.2), 5) == (0.0, 1.0)
