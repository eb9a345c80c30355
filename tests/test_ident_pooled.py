"""Tests of gtawid.ident.pooled: the general model streamed weld by weld equals the one fitted
on the stacked welds.

Oracles: gtawid's search and fit on the stacked rows (the same structure, RSS, parameters,
standard errors and covariance) and statsmodels OLS on them (degrees of freedom, intervals,
p-values).
"""

from __future__ import annotations

from functools import reduce

import numpy as np
import pytest
from statsmodels.regression.linear_model import OLS

from conftest import random_model, shared_experiments
from gtawid.core.regressors import stack
from gtawid.ident.fit import fit_lagged
from gtawid.ident.pooled import accumulate, fit_pooled, pooled_search
from gtawid.ident.search import Grid, search_output

GRID = Grid(5, 3)


@pytest.fixture(scope="module")
def welds() -> list:
    model = random_model(np.random.default_rng(11), max_delay=4, max_order=3)
    return shared_experiments(model, count=7, n=120, sigma=0.2, unmeasured=5)


@pytest.mark.parametrize("offsets", ["joint", "individual"])
def test_streamed_general_model_equals_the_stacked_one(welds, offsets):
    for o in welds[0].output_names:
        data = stack(welds, o, GRID.max_lag)
        base = None
        if offsets == "individual":
            base = {e.name: fit_lagged(stack([e], o, GRID.max_lag),
                                       search_output(stack([e], o, GRID.max_lag), GRID)
                                       .structure).model.intercept_for(None) for e in welds}
        stacked = search_output(data, GRID, offsets=offsets, base=base)
        parts = [accumulate(e, o, GRID.max_lag, offsets, None if base is None else base[e.name])
                 for e in welds]
        pooled = reduce(lambda a, b: a + b, [g for g, _ in parts])
        streamed = pooled_search(pooled, GRID)
        assert streamed.structure == stacked.structure
        assert streamed.n_samples == stacked.n_samples and pooled.n_offsets == stacked.n_offsets
        np.testing.assert_allclose(streamed.rss, stacked.rss, rtol=1e-10)
        ref = fit_lagged(data, stacked.structure, offsets=offsets, base=base)
        fit = fit_pooled(pooled, [m for _, m in parts], streamed.structure, base=base)
        k = len(welds) if offsets == "joint" else 0
        np.testing.assert_allclose(fit.params, ref.params[k:], rtol=0, atol=1e-10)
        np.testing.assert_allclose(fit.bse, ref.bse[k:], rtol=1e-9)
        np.testing.assert_allclose(fit.cov_params(), ref.cov_params()[k:, k:], atol=1e-12)
        ols = OLS(ref.y, ref.design).fit()          # statsmodels on the stacked rows
        assert fit.df_resid == int(ols.df_resid)
        np.testing.assert_allclose(fit.conf_int(0.1), ols.conf_int(0.1)[k:], atol=1e-9)
        np.testing.assert_allclose(fit.pvalues, ols.pvalues[k:], rtol=1e-6, atol=1e-12)
        assert fit.summary().startswith(f"{fit.output}: ")
        assert list(fit.to_frame().index) == list(fit.param_names)
        assert fit.sigma == pytest.approx(ref.sigma, rel=1e-10)
        assert fit.rss == pytest.approx(ref.rss, rel=1e-9)
        b0 = ref.model.intercept
        assert list(fit.offsets) == [e.name for e in welds]
        np.testing.assert_allclose(list(fit.offsets.values()), list(b0.values()), atol=1e-10)
        if offsets == "joint":
            np.testing.assert_allclose(list(fit.offsets_bse.values()),
                                       ref.bse[:k], rtol=1e-9)
