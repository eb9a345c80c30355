"""Tests of gtawid.ident.criteria: the F test of a nested pair and the criteria's fit term.

Oracles: statsmodels' compare_f_test on two OLS fits; the fit term's formula n ln(RSS / n)
evaluated by numpy, to the bit. (The F test on the search's own designs and the information
criteria against statsmodels are tested with the search, test_ident_search.py, whose
module-scoped experiments they share.)
"""

from __future__ import annotations

import numpy as np
import pytest
from statsmodels.regression.linear_model import OLS
from statsmodels.tools import add_constant

from gtawid.ident.search import f_test


def test_f_test_equals_statsmodels_compare_f_test():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(60, 4))
    y = x @ [0.5, 0.0, 0.2, 0.1] + rng.normal(size=60)
    small = OLS(y, add_constant(x[:, :2])).fit()
    large = OLS(y, add_constant(x)).fit()
    f_ref, p_ref, _ = large.compare_f_test(small)
    f, p = f_test(small.ssr, large.ssr, 3, 5, 60)
    assert f == pytest.approx(f_ref, rel=1e-10) and p == pytest.approx(p_ref, rel=1e-9)


def test_fit_term_in_one_array_has_the_bits_of_the_formula():
    from gtawid.ident.criteria import fit_term

    rss = np.random.default_rng(4).uniform(1e-6, 10.0, size=(5, 3, 4))
    assert np.array_equal(fit_term(rss, 37), 37 * np.log(rss / 37))
    assert fit_term(2.5, 37) == 37 * np.log(2.5 / 37)
