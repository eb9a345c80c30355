"""Tests of gtawid.ident.average, the model average's core that ``gtawid fit`` records:
the criterion weights of a grid of structures, the gains of many structures from one Gram
matrix, Buckland's average and SE, the mixture's bounds, the record and its normal quantile.

Oracles: statsmodels OLS on hand-built lag columns (each structure's gains and covariance,
the brute-force BIC/AIC/HQ/AICc of every structure of a small grid, what fit records
weighted and averaged by hand); Python's sorted() for the ranking of tied weights; a hand
computation of Buckland's standard error on three structures; scipy's brentq on the
mixture's CDF; statistics.NormalDist and scipy's ndtri for the quantile.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import statsmodels.api as sm

from gtawid.errors import AnalysisError
from gtawid.ident.average import (AVERAGES, DEFAULT_METHOD, bic_weights, buckland,
                                  criterion_weights, gram_gains, mixture_bounds)
from gtawid.ident.search import Grid, rss_table
from helpers import (assert_each_ols, intervals_columns as columns,
                     intervals_lagged as lagged, intervals_simulate as simulate)


@pytest.fixture(scope="module")
def case():
    u, y = simulate()
    return u, y, lagged(u, y)


@pytest.mark.parametrize("chunk", [1, 4, 10_000])
def test_gram_gains_factored_in_chunks_are_the_same_bits_and_each_ols(case, monkeypatch,
                                                                       chunk):
    """The window groups are gathered and factored GAINS_CHUNK at a time: 1, 4 (several
    chunks, the last one short) and one chunk give the same bits, and every structure
    still equals its own OLS (statsmodels)."""
    import gtawid.ident.average as average

    u, y, data = case
    grid = Grid(3, 3)                                   # 48 groups of (d1, M1, d2)
    every = np.array(list(itertools.product(range(4), (1, 2, 3), range(4), (1, 2, 3))))
    structures = np.concatenate([every[::-1], every[[7, 0, 7, 100]]])
    gram = average.output_gram(data, max_lag=grid.max_lag)
    args = (gram, structures, 2, data.n, 1)
    monkeypatch.setattr(average, "GAINS_CHUNK", 10_000)
    one = average.gram_gains(*args)
    monkeypatch.setattr(average, "GAINS_CHUNK", chunk)
    gains, covs = average.gram_gains(*args)
    assert np.array_equal(gains, one[0]) and np.array_equal(covs, one[1])
    assert_each_ols(u, y, structures[::9], gains[::9], covs[::9])


def test_criterion_weights_of_a_hand_made_criterion():
    """Any criterion table (one input, delays 0-1, orders 1-2): weights exp(-c/2) by
    hand, heaviest first, orders counted from 1; a tail that leaves the lightest out."""
    crit = np.array([[2.0, 0.0], [100.0, 4.0]])           # (d, M-1)
    s, w, kept = criterion_weights(crit.copy(), tail=0.0)
    assert s.tolist() == [[0, 2], [0, 1], [1, 2], [1, 1]]
    ref = np.exp(-np.array([0.0, 1.0, 2.0, 50.0]))
    np.testing.assert_allclose(w, ref / ref.sum(), rtol=1e-14)
    assert kept == pytest.approx(1.0)
    s, w, kept = criterion_weights(crit.copy(), tail=1e-6)        # exp(-50) is < 1e-6
    assert s.tolist() == [[0, 2], [0, 1], [1, 2]]
    np.testing.assert_allclose(w, ref[:3] / ref[:3].sum(), rtol=1e-14)
    assert kept == pytest.approx(ref[:3].sum() / ref.sum(), rel=1e-14)


def test_bic_weights_rank_tied_structures_in_index_order():
    """Structures of equal RSS (and so equal weight) ranked as a stable sort ranks them:
    best first, ties in their flat index order. Oracle: Python's sorted() by (-weight,
    index) over the brute-force weights exp(-(bic - min)/2) of every structure; a table
    without ties by the same oracle."""
    grid, n = Grid(2, 2), 50
    shape = (3, 2, 3, 2)
    rng = np.random.default_rng(3)
    tied = rng.choice([4.0, 4.5, 5.0, 9.0], size=shape)            # many equal values
    distinct = rng.uniform(4.0, 9.0, size=shape)
    for table in (tied, distinct):
        s, w, _ = bic_weights(table, grid, n, 1, tail=0.0)
        p = 1 + np.array([m1 + m2 for _, m1, _, m2 in np.ndindex(*shape)]) + 2
        bic = n * np.log(table.ravel() / n) + np.log(n) * p
        ref = np.exp(-(bic - bic.min()) / 2)
        want = sorted(range(ref.size), key=lambda i: (-ref[i], i))
        got = [int(np.ravel_multi_index(tuple(r - np.array([0, 1, 0, 1])), shape))
               for r in s]
        assert got == want[:len(got)] and len(got) == ref.size
        np.testing.assert_allclose(w, ref[want] / ref.sum(), rtol=1e-12)


def test_gram_gains_refuse_collinear_lag_columns():
    """Two inputs with the same samples: the structure whose windows coincide has the
    singular Gram block [[4, 4], [4, 4]] (by hand: x = 1 four times), a one-line
    AnalysisError, not numpy's LinAlgError, though the bordered factor goes on."""
    x, y = np.ones((4, 1)), np.arange(4.0)
    a = np.hstack([x, x, y[:, None]])
    with pytest.raises(AnalysisError, match="collinear"):
        gram_gains(a.T @ a, np.array([[0, 1, 0, 1]]), 2, 4, 0)


@pytest.mark.parametrize("kind", ["bic", "aic", "hq", "aicc"])
def test_bic_weights_equal_a_brute_force_over_a_small_grid(case, kind):
    """aicc's oracle is statsmodels' own eval_measures.aicc of each OLS fit, with the noise
    variance counted among the k = p + 1 parameters (Hurvich and Tsai 1989)."""
    from statsmodels.tools.eval_measures import aicc

    u, y, _ = case
    grid = Grid(2, 2)
    data = lagged(u, y, grid)
    s, w, kept = bic_weights(rss_table(data, grid), grid, data.n, 1, tail=0.0, kind=kind)
    assert kept == pytest.approx(1.0) and len(w) <= (3 * 2) ** 2
    brute = {}
    for d1, m1, d2, m2 in itertools.product(range(3), (1, 2), range(3), (1, 2)):
        x = columns(u, {0: range(d1 + 1, d1 + m1 + 1), 1: range(d2 + 1, d2 + m2 + 1)},
                    grid.max_lag)
        ols = sm.OLS(y[grid.max_lag:], sm.add_constant(x)).fit()
        n = ols.nobs                 # -2 llf = n ln(RSS/n) + a constant of n only
        penalty = {"bic": np.log(n), "aic": 2.0, "hq": 2 * np.log(np.log(n)),
                   "aicc": None}[kind]
        brute[(d1, m1, d2, m2)] = (aicc(ols.llf, n, m1 + m2 + 2) if kind == "aicc" else
                                   -2 * ols.llf + (m1 + m2 + 1) * penalty)
    bic = np.array(list(brute.values()))
    ref = np.exp(-(bic - bic.min()) / 2)
    ref = dict(zip(brute, ref / ref.sum()))
    for row, wt in zip(s, w):
        assert wt == pytest.approx(ref[tuple(int(v) for v in row)], rel=1e-8, abs=1e-15)
    # the structures left out (the cumulative weight rounds to 1 first) hold < 1e-12
    assert sum(ref[tuple(int(v) for v in row)] for row in s) > 1 - 1e-12
    assert np.all(np.diff(w) <= 0)                                  # best first


def test_buckland_by_hand_on_three_structures():
    gains = np.array([[1.0], [1.2], [0.7]])
    covs = np.array([[[0.01]], [[0.04]], [[0.09]]])
    w = np.array([0.5, 0.3, 0.2])
    g, cov = buckland(gains, covs, w)
    # g = 0.5 + 0.36 + 0.14 = 1.0; deviations 0, 0.2, -0.3
    # SE = 0.5 sqrt(0.01) + 0.3 sqrt(0.04 + 0.04) + 0.2 sqrt(0.09 + 0.09)
    se = 0.5 * 0.1 + 0.3 * np.sqrt(0.08) + 0.2 * np.sqrt(0.18)
    assert g[0] == pytest.approx(1.0)
    assert np.sqrt(cov[0, 0]) == pytest.approx(se) == pytest.approx(0.2197056, abs=1e-7)


def test_mixture_bounds_solve_the_mixture_cdf_by_brentq():
    """Oracle: scipy's root finder on sum_s w_s Phi((b - g_s)/se_s) = q, per gain and
    bound; one structure holding all the weight gives the normal interval g +- z se."""
    from scipy import optimize, stats

    rng = np.random.default_rng(4)
    gains = rng.normal(size=(5, 2))
    covs = np.stack([np.diag(rng.uniform(0.01, 0.3, 2)) for _ in range(5)])
    w = rng.dirichlet(np.ones(5))
    b = mixture_bounds(gains, covs, w, 0.9)
    se = np.sqrt(np.diagonal(covs, axis1=1, axis2=2))
    for c in range(2):
        cdf = lambda x: w @ stats.norm.cdf((x - gains[:, c]) / se[:, c])
        for k, q in enumerate((0.05, 0.95)):
            assert b[c, k] == pytest.approx(optimize.brentq(lambda x: cdf(x) - q, -20, 20,
                                                            xtol=1e-14), abs=1e-10)
    one = mixture_bounds(gains[:1], covs[:1], np.ones(1), 0.95)
    z = stats.norm.ppf(0.975)
    np.testing.assert_allclose(one, np.column_stack([gains[0] - z * se[0],
                                                     gains[0] + z * se[0]]), atol=1e-10)


def test_the_recorded_default_equals_statsmodels_fits_weighted_by_hand():
    """What gtawid fit records (record(), the default method) against an independent
    path over a small grid: one statsmodels OLS per structure (gain = the t_test of the
    sum of its taps, with its variance), the default's weights exp(-criterion/2) from
    statsmodels' criterion of each fit (eval_measures.aicc with k = p + 1, or -2 llf +
    penalty p) over ALL 81 structures, then the truncation of docs/intervals.md by hand:
    the k best structures, k the smallest whose cumulative share of the whole weight
    reaches 1 - 0.1 %; record() must keep exactly k (n_averaged) and report that share
    (weight_kept, to 1e-9). The k weights are renormalised by numpy, then Buckland's
    average and SE sum_s w_s sqrt(Var_s + (g_s - g)^2) and the Wald interval by hand.

    The data (seed 1, noise sigma 2) spread the weight so that the rule is exercised:
    the tails 1e-2, 1e-3 and 1e-4 keep different numbers of structures, and the cut
    lies more than 1e-4 of the weight from either neighbour (checked below), far above
    the rounding of the criteria."""
    from scipy import stats
    from statsmodels.tools.eval_measures import aicc

    from gtawid.ident.average import AVERAGE_TAIL, output_gram, record
    from gtawid.ident.search import search_output

    tail = 1e-3                      # docs/intervals.md: "all but 0.1 % of the weight"
    assert AVERAGE_TAIL == tail
    u, y = simulate(1, sigma=2.0)
    grid = Grid(2, 3)
    data = lagged(u, y, grid)
    res = search_output(data, grid)
    rec = record(output_gram(data, "joint", None, grid.max_lag), res)
    weights, shape = AVERAGES[DEFAULT_METHOD]
    assert rec["method"] == DEFAULT_METHOD and shape == "wald"
    ic, g, v = {}, {}, {}
    for d1, m1, d2, m2 in itertools.product(range(3), (1, 2, 3), range(3), (1, 2, 3)):
        x = columns(u, {0: range(d1 + 1, d1 + m1 + 1), 1: range(d2 + 1, d2 + m2 + 1)},
                    grid.max_lag)
        ols = sm.OLS(y[grid.max_lag:], sm.add_constant(x)).fit()
        a = np.zeros((2, m1 + m2 + 1))
        a[0, 1:1 + m1], a[1, 1 + m1:] = 1, 1
        t = ols.t_test(a)
        key = (d1, m1, d2, m2)
        g[key], v[key] = np.ravel(t.effect), np.ravel(t.sd) ** 2
        p = m1 + m2 + 1
        ic[key] = {"aicc": aicc(ols.llf, ols.nobs, p + 1), "aic": -2 * ols.llf + 2 * p,
                   "bic": -2 * ols.llf + np.log(ols.nobs) * p,
                   "hq": -2 * ols.llf + 2 * np.log(np.log(ols.nobs)) * p}[weights]
    ranked = sorted(ic, key=ic.get)                       # best first, all 81
    w_all = np.exp(-(np.array([ic[k] for k in ranked]) - ic[ranked[0]]) / 2)
    share = np.cumsum(w_all) / w_all.sum()
    cut = {t: next(i + 1 for i, c in enumerate(share) if c >= 1 - t)
           for t in (1e-2, 1e-3, 1e-4)}
    n_kept = cut[tail]
    assert len(set(cut.values())) == 3 and 1 < n_kept < len(ic)    # the rule matters
    assert share[n_kept - 2] < 1 - tail - 1e-4 and share[n_kept - 1] > 1 - tail + 1e-4
    assert rec["info"]["n_averaged"] == n_kept
    assert rec["info"]["weight_kept"] == pytest.approx(share[n_kept - 1], rel=1e-9)
    order = ranked[:n_kept]
    w = w_all[:n_kept] / w_all[:n_kept].sum()
    assert rec["info"]["top_weight"] == pytest.approx(w[0], rel=1e-9)
    gs, vs = np.array([g[k] for k in order]), np.array([v[k] for k in order])
    avg = w @ gs
    se = w @ np.sqrt(vs + (gs - avg) ** 2)
    z = stats.norm.ppf(0.975)
    inputs = list(data.inputs)
    np.testing.assert_allclose([rec["static_gain"][i] for i in inputs], avg, rtol=1e-9)
    np.testing.assert_allclose([rec["bse"][i] for i in inputs], se, rtol=1e-8)
    np.testing.assert_allclose([rec["static_gain_low"][i] for i in inputs], avg - z * se,
                               rtol=1e-8)
    np.testing.assert_allclose([rec["static_gain_high"][i] for i in inputs], avg + z * se,
                               rtol=1e-8)


def test_normal_quantile_is_statistics_and_scipy():
    """The recorded intervals' z: the same floats as NormalDist().inv_cdf, its error
    outside (0, 1), and scipy's ndtri to 1e-15."""
    from statistics import NormalDist, StatisticsError

    from scipy.special import ndtri

    from gtawid.ident.average import normal_quantile

    ps = [1e-300, 1e-10, 0.025, 0.05, 0.3, 0.5, 0.8, 0.95, 0.975, 0.995, 1 - 1e-12]
    assert [normal_quantile(p) for p in ps] == [NormalDist().inv_cdf(p) for p in ps]
    assert normal_quantile(0.5 + 0.95 / 2) == NormalDist().inv_cdf(0.5 + 0.95 / 2)
    np.testing.assert_allclose([normal_quantile(p) for p in ps[1:-1]], ndtri(ps[1:-1]),
                               rtol=1e-15, atol=1e-15)
    for p in (0.0, 1.0, -0.5, 2.0):
        with pytest.raises(StatisticsError):
            normal_quantile(p)
