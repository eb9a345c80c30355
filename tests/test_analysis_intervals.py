"""Tests of gtawid.analysis.intervals: window-pad, BIC model averaging, Buckland's SE.

Oracles: statsmodels OLS on hand-built lag columns (the widened window, each averaged
structure, the brute-force BIC of every structure of a small grid); a hand computation of
Buckland's standard error on three structures; the identity "one structure holds all the
weight, so the average is that structure's fit" (against gtawid.ident.fit.fit_lagged).
"""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
import statsmodels.api as sm

from gtawid.analysis.intervals import (AVERAGES, DEFAULT_METHOD, bic_weights, buckland,
                                       gram_gains, mixture_bounds, model_average,
                                       pad_structure, posterior, structure_gains,
                                       window_pad)
from gtawid.core.experiment import Experiment
from gtawid.core.regressors import stack
from gtawid.errors import AnalysisError
from gtawid.ident.fit import fit_lagged
from gtawid.ident.search import Grid, rss_table

GRID = Grid(6, 5)                      # lags 1..11
N = 260
# y(k) = 2 + sum_j b_j u1(k-j) + sum_j c_j u2(k-j) + e: current lags 3..6, arc lag 2
B = {3: 0.05, 4: 0.4, 5: 0.3, 6: 0.02}
C = {2: -0.8}


def simulate(seed: int = 0, sigma: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    u = np.sign(rng.normal(size=(2, N)))
    y = np.full(N, 2.0) + sigma * rng.normal(size=N)
    for j, b in B.items():
        y[j:] += b * u[0, :-j]
    for j, c in C.items():
        y[j:] += c * u[1, :-j]
    return u, y


def lagged(u: np.ndarray, y: np.ndarray, grid: Grid = GRID):
    exp = Experiment("a", 0.5, u, np.vstack([y, y]), np.ones((2, N), bool),
                     np.arange(N) * 0.5, operating_point={"current": 0.0, "arc_length": 0.0})
    return stack([exp], "depression", grid.max_lag)


def columns(u: np.ndarray, lags: dict[int, range], start: int) -> np.ndarray:
    """Hand-built lag columns u_c(k - j), rows k = start .. N-1."""
    return np.column_stack([u[c, start - j:N - j] for c, js in lags.items() for j in js])


@pytest.fixture(scope="module")
def case():
    u, y = simulate()
    return u, y, lagged(u, y)


def test_pad_structure_clips_and_flags():
    s, edge = pad_structure({"current": (2, 4), "arc_length": (1, 1)}, GRID, 2)
    assert s == {"current": (0, 8), "arc_length": (0, 4)}       # lags 1..8 and 1..4
    assert edge == {"current": False, "arc_length": True}        # lag 0 would be needed
    s, edge = pad_structure({"current": (6, 5)}, GRID, 1)
    assert s == {"current": (5, 6)} and edge == {"current": True}   # lags 6..11, 12 cut
    assert pad_structure({"current": (3, 2)}, GRID, 0)[0] == {"current": (3, 2)}
    with pytest.raises(AnalysisError, match="--pad must be an int >= 0, got -1"):
        pad_structure({"current": (3, 2)}, GRID, -1)


def test_window_pad_equals_statsmodels_ols_on_the_widened_window(case):
    u, y, data = case
    g = window_pad(data, {"current": (3, 2), "arc_length": (2, 1)}, GRID, 2)
    assert g.info["structure"] == {"current": [1, 6], "arc_length": [0, 5]}
    x = columns(u, {0: range(2, 8), 1: range(1, 6)}, GRID.max_lag)
    ols = sm.OLS(y[GRID.max_lag:], sm.add_constant(x)).fit()
    a = np.zeros((2, 12))
    a[0, 1:7], a[1, 7:] = 1, 1
    np.testing.assert_allclose(g.static_gain, a @ ols.params, rtol=1e-10)
    np.testing.assert_allclose(g.cov_params(), a @ ols.cov_params() @ a.T, rtol=1e-9)
    ci = np.asarray(sm.OLS(y[GRID.max_lag:], sm.add_constant(x)).fit().t_test(a)
                    .conf_int(alpha=0.05))               # t quantiles: a little wider
    half = (g.conf_int()[:, 1] - g.conf_int()[:, 0]) / 2
    np.testing.assert_allclose(half, (ci[:, 1] - ci[:, 0]) / 2, rtol=0.02)
    np.testing.assert_allclose(g.conf_int().mean(axis=1), ci.mean(axis=1), rtol=1e-9)


def test_structure_gains_match_one_fit_per_structure(case):
    u, y, data = case
    structures = np.array([[2, 4, 1, 1], [0, 5, 4, 3], [3, 2, 1, 1], [5, 5, 0, 2]])
    gains, covs = structure_gains(data, structures)
    for s, g, c in zip(structures, gains, covs):
        f = fit_lagged(data, {"current": (s[0], s[1]), "arc_length": (s[2], s[3])})
        x = columns(u, {0: range(s[0] + 1, s[0] + s[1] + 1),
                        1: range(s[2] + 1, s[2] + s[3] + 1)}, GRID.max_lag)
        ols = sm.OLS(y[GRID.max_lag:], sm.add_constant(x)).fit()
        a = np.zeros((2, x.shape[1] + 1))
        a[0, 1:1 + s[1]], a[1, 1 + s[1]:] = 1, 1
        np.testing.assert_allclose(g, a @ ols.params, rtol=1e-9)
        np.testing.assert_allclose(c, a @ ols.cov_params() @ a.T, rtol=1e-8)
        assert g[0] == pytest.approx(f.model.channels["current"].static_gain, rel=1e-9)


def test_structure_gains_of_a_whole_grid_match_one_ols_per_structure(case):
    """Every structure of a small grid, shuffled with repeats: the structures that differ
    only in the last order share one factor (gram_gains), each still equals its own OLS."""
    u, y, data = case
    grid = Grid(2, 3)
    every = np.array(list(itertools.product(range(3), (1, 2, 3), range(3), (1, 2, 3))))
    structures = np.concatenate([every[::-1], every[[5, 0, 5, 17]]])
    gains, covs = structure_gains(data, structures, max_lag=grid.max_lag)
    assert_each_ols(u, y, structures, gains, covs)


def assert_each_ols(u, y, structures, gains, covs) -> None:
    """Each structure's gains and their covariance equal its own statsmodels OLS."""
    for (d1, m1, d2, m2), g, c in zip(structures, gains, covs):
        x = columns(u, {0: range(d1 + 1, d1 + m1 + 1), 1: range(d2 + 1, d2 + m2 + 1)},
                    GRID.max_lag)
        ols = sm.OLS(y[GRID.max_lag:], sm.add_constant(x)).fit()
        a = np.zeros((2, m1 + m2 + 1))
        a[0, 1:1 + m1], a[1, 1 + m1:] = 1, 1
        np.testing.assert_allclose(g, a @ ols.params, rtol=1e-9)
        np.testing.assert_allclose(c, a @ ols.cov_params() @ a.T, rtol=1e-8, atol=1e-14)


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


def test_average_with_one_dominant_structure_is_that_structures_fit(case):
    _, _, data = case
    table = rss_table(data, GRID).copy()
    table[2, 3, 1, 0] *= 1e-4                       # (d 2, M 4) and (d 1, M 1): the truth
    g = model_average(data, table, GRID)
    assert g.info["top_weight"] > 1 - 1e-12
    f = fit_lagged(data, {"current": (2, 4), "arc_length": (1, 1)})
    a = np.zeros((2, 6))
    a[0, 1:5], a[1, 5] = 1, 1
    np.testing.assert_allclose(g.static_gain, a @ f.params, rtol=1e-9)
    np.testing.assert_allclose(g.bse, np.sqrt(np.diag(a @ f.cov_params() @ a.T)), rtol=1e-6)


def test_every_method_gives_the_same_bytes_twice(case):
    _, _, data = case
    table = rss_table(data, GRID)
    s = {"current": (3, 2), "arc_length": (1, 1)}
    make = [lambda: window_pad(data, s, GRID, 1), lambda: model_average(data, table, GRID),
            lambda: posterior(data, GRID, "tc", start={"current": 3, "arc_length": 1})]
    for f in make:
        assert json.dumps(f().to_dict()) == json.dumps(f().to_dict())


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


def test_default_average_covers_the_true_gain_as_ols_on_the_true_structure_does():
    """A small coverage check against an independent oracle: over 60 simulations of this
    module's case (true gains 0.77 and -0.8 known), the default method's 95 % intervals
    (search over the whole grid, then model averaging) and statsmodels OLS on the true
    structure (t intervals of the sums of the true taps) each cover 120 gains. Both
    coverages must lie within 3 binomial SE (2 %) of 95 %, and the averaged gain's RMSE
    within 1.5x of the oracle's (the measured ratio is in docs/intervals.md)."""
    truth = np.array([sum(B.values()), sum(C.values())])
    weights, shape = AVERAGES[DEFAULT_METHOD]
    hit_avg, hit_ols, err_avg, err_ols = [], [], [], []
    a = np.zeros((2, 6))
    a[0, 1:5], a[1, 5] = 1, 1
    for seed in range(60):
        u, y = simulate(seed, sigma=0.6)
        data = lagged(u, y)
        g = model_average(data, rss_table(data, GRID), GRID, weights=weights, shape=shape)
        ci = g.conf_int()
        hit_avg += list((ci[:, 0] <= truth) & (truth <= ci[:, 1]))
        err_avg += list(g.static_gain - truth)
        x = columns(u, {0: range(3, 7), 1: range(2, 3)}, GRID.max_lag)
        ols = sm.OLS(y[GRID.max_lag:], sm.add_constant(x)).fit()
        t = np.asarray(ols.t_test(a).conf_int(alpha=0.05))
        hit_ols += list((t[:, 0] <= truth) & (truth <= t[:, 1]))
        err_ols += list(a @ ols.params - truth)
    band = 3 * np.sqrt(0.95 * 0.05 / 120)
    assert abs(np.mean(hit_ols) - 0.95) <= band, np.mean(hit_ols)
    assert abs(np.mean(hit_avg) - 0.95) <= band, np.mean(hit_avg)
    ratio = np.sqrt(np.mean(np.square(err_avg)) / np.mean(np.square(err_ols)))
    assert ratio < 1.5, ratio


@pytest.mark.parametrize("shape", ["wald", "mixture"])
def test_a_recorded_entry_reads_back_as_the_computed_gains(case, shape):
    """from_record of what fit records (the JSON round trip) gives the same interval; a
    Wald one rescales to another level as a refit does, a mixture one refuses it."""
    from gtawid.analysis.intervals import from_record
    from gtawid.io.models import recorded_intervals

    _, _, data = case
    table = rss_table(data, GRID)
    g = model_average(data, table, GRID, weights="aic", shape=shape)
    entry = json.loads(json.dumps({**g.to_dict(), "covariance": g.cov_params().tolist()}))
    doc = {"models": {"m": {"outputs": {"depression": {"gain_intervals": entry}}}}}
    back = from_record(recorded_intervals(doc)["m"]["depression"], data.inputs)
    np.testing.assert_allclose(back.conf_int(), g.conf_int(), rtol=1e-12)
    np.testing.assert_allclose(back.static_gain, g.static_gain, rtol=1e-12)
    rec = recorded_intervals(doc)["m"]["depression"]
    if shape == "wald":
        at = model_average(data, table, GRID, weights="aic", level=0.8)
        np.testing.assert_allclose(from_record(rec, data.inputs, 0.8).conf_int(),
                                   at.conf_int(), rtol=1e-12)
    else:
        with pytest.raises(AnalysisError, match="at level 0.95, not 0.8; give STORE"):
            from_record(rec, data.inputs, 0.8)


def test_the_recorded_default_equals_statsmodels_fits_weighted_by_hand(case):
    """What gtawid fit records (record(), the default method) against an independent
    path over a small grid: one statsmodels OLS per structure (gain = the t_test of the
    sum of its taps, with its variance), the default's weights from statsmodels'
    criterion of each fit (eval_measures.aicc with k = p + 1, or -2 llf + penalty p),
    normalised by numpy over the structures record() kept, then Buckland's average
    and SE sum_s w_s sqrt(Var_s + (g_s - g)^2) and the Wald interval by hand."""
    from scipy import stats
    from statsmodels.tools.eval_measures import aicc

    from gtawid.ident.average import output_gram, record
    from gtawid.ident.search import search_output

    u, y, _ = case
    grid = Grid(2, 3)
    data = lagged(u, y, grid)
    res = search_output(data, grid)
    rec = record(output_gram(data, "joint", None, grid.max_lag), res)
    weights, shape = AVERAGES[DEFAULT_METHOD]
    assert rec["method"] == DEFAULT_METHOD and shape == "wald"
    n_kept = rec["info"]["n_averaged"]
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
    order = sorted(ic, key=ic.get)[:n_kept]              # the best n_kept structures
    w = np.exp(-(np.array([ic[k] for k in order]) - ic[order[0]]) / 2)
    w /= w.sum()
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
    assert rec["info"]["weight_kept"] >= 0.999 and 1 < n_kept < len(ic)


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
