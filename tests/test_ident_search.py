"""Tests of gtawid.ident.search: the RSS table, the criteria and the structure choice.

Oracles:
- brute force: every structure of a small grid fitted by statsmodels ``OLS`` on the
  common sample (rows ``k >= max_delay + max_order``), design written out by
  ``conftest.brute_design``; its ``ssr``, ``aic``, ``bic`` and ``compare_f_test``;
- hand formulas (``n ln(RSS/n) + p ln n``) and hand-built RSS tables for the F-test
  procedure, whose every decision is worked out in the test;
- ground truth: data simulated from random structures with clear coefficients.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
from statsmodels.regression.linear_model import OLS
from numpy.testing import assert_allclose
from scipy import stats

from gtawid.errors import GtawidWarning, SearchError
from gtawid.core.regressors import stack
from gtawid.ident.criteria import choose, f_test, ftest_select, information_criterion
from gtawid.ident.search import (RANKED, Grid, _cut, rss_table, search_output,
                                 smallest)

from conftest import (brute_design, random_model, shared_experiments, step_inputs,
                      synthetic_experiment)

INPUTS3 = ("current", "arc_length", "speed")


def windows(grid: Grid):
    return list(itertools.product(range(grid.max_delay + 1), range(1, grid.max_order + 1)))


def ols_fit(y, x, offsets="joint"):
    """statsmodels ``OLS(y, x).fit()``, told whether the design has a constant (``joint``:
    its intercept column or one dummy per experiment, which sum to one) instead of
    finding it by three rank computations per fit (16-26 % of the oracle's CPU): the
    same ``k_constant``, ``df_model``, ``ssr``, ``aic`` and ``bic`` as it finds."""
    return OLS(y, x, hasconst=offsets == "joint").fit()


def brute_force(experiments, output, grid, offsets="joint", base=None):
    """``{flat structure: statsmodels OLS result}`` for every structure of ``grid``."""
    names = experiments[0].input_names
    out = {}
    for combo in itertools.product(windows(grid), repeat=len(names)):
        structure = dict(zip(names, combo))
        y, x = brute_design(experiments, output, structure, grid.max_lag, offsets, base)
        out[sum(combo, ())] = ols_fit(y, x, offsets)
    return out


def at(table, flat):
    """``table[d1, M1-1, d2, M2-1, ...]`` for a flat structure ``(d1, M1, d2, M2, ...)``."""
    return table[tuple(v - 1 if i % 2 else v for i, v in enumerate(flat))]


def structure_of(model, output):
    return {k: (c.delay, c.order) for k, c in model.outputs[output].channels.items()}


GRID = Grid(max_delay=4, max_order=3)


@pytest.fixture(scope="module")
def exps():
    model = random_model(np.random.default_rng(5), max_delay=4, max_order=3)
    return shared_experiments(model, count=3, n=70, seed=5, sigma=0.5, unmeasured=9)


@pytest.mark.parametrize("offsets, count", [("joint", 1), ("joint", 3), ("individual", 3),
                                            ("none", 2)])
def test_rss_table_equals_brute_force_ols(exps, offsets, count):
    sel = exps[:count]
    base = {"1": 7.9, "2": 9.6, "3": 11.2} if offsets == "individual" else None
    data = stack(sel, "depression", GRID.max_lag)
    table = rss_table(data, GRID, offsets=offsets, base=base)
    assert table.shape == (5, 3, 5, 3)
    brute = brute_force(sel, "depression", GRID, offsets, base)
    assert len(brute) == table.size == 225
    for flat, ols in brute.items():
        assert ols.nobs == data.n
        assert_allclose(at(table, flat), ols.ssr, rtol=1e-9, err_msg=str(flat))


def test_rss_table_three_inputs_equals_brute_force():
    rng = np.random.default_rng(8)
    model = random_model(rng, inputs=INPUTS3, max_delay=1, max_order=2)
    exp = synthetic_experiment("a", model, n=60, seed=8, sigma=0.3)
    grid = Grid(max_delay=1, max_order=2)
    table = rss_table(stack([exp], "width", grid.max_lag), grid)
    assert table.shape == (2, 2) * 3
    for flat, ols in brute_force([exp], "width", grid).items():
        assert_allclose(at(table, flat), ols.ssr, rtol=1e-9, err_msg=str(flat))


def test_search_on_data_built_for_longer_lags_scores_their_rows(exps):
    res = search_output(stack(exps, "width", 12), GRID)
    assert res.n_samples == 3 * (70 - 12)
    names = exps[0].input_names
    for combo in itertools.product(windows(GRID), repeat=2):
        fit = ols_fit(*brute_design(exps, "width", dict(zip(names, combo)), 12))
        assert_allclose(at(res.rss, sum(combo, ())), fit.ssr, rtol=1e-9)


@pytest.mark.parametrize("small, large", [({"current": (2, 2), "arc_length": (0, 1)},
                                           {"current": (1, 3), "arc_length": (0, 1)}),
                                          ({"current": (2, 1), "arc_length": (1, 1)},
                                           {"current": (0, 4), "arc_length": (0, 3)})])
def test_f_test_equals_statsmodels_compare_f_test(exps, small, large):
    fits = [OLS(*brute_design(exps, "width", s, 7)).fit() for s in (small, large)]
    f_sm, p_sm, _ = fits[1].compare_f_test(fits[0])
    f, p = f_test(fits[0].ssr, fits[1].ssr, fits[0].params.size, fits[1].params.size,
                  int(fits[0].nobs))
    assert_allclose([f, p], [f_sm, p_sm], rtol=1e-9)
    with pytest.raises(ValueError, match="not a nested pair"):
        f_test(1.0, 1.0, 3, 3, 100)


def test_information_criterion_hand_formula_and_statsmodels(exps):
    rss, p = np.array([10.0, 20.0]), np.array([3, 5])
    assert_allclose(information_criterion(rss, p, 100, "bic"),
                    [100 * np.log(0.1) + 3 * np.log(100), 100 * np.log(0.2) + 5 * np.log(100)],
                    rtol=1e-14)
    assert_allclose(information_criterion(rss, p, 100, "aic"),
                    [100 * np.log(0.1) + 6, 100 * np.log(0.2) + 10], rtol=1e-14)
    # statsmodels' -2 log L differs from n ln(RSS/n) by the constant n (1 + ln 2 pi)
    res = search_output(stack(exps[:1], "depression", 7), GRID)
    shift = res.n_samples * (1 + np.log(2 * np.pi))
    for flat, ols in brute_force(exps[:1], "depression", GRID).items():
        for kind in ("aic", "bic"):
            assert_allclose(at(res.criterion_values(kind), flat) + shift, getattr(ols, kind),
                            rtol=1e-9)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_bic_choice_equals_brute_force_bic(seed):
    model = random_model(np.random.default_rng(seed), max_delay=4, max_order=3)
    sel = shared_experiments(model, count=2, n=60, seed=seed, sigma=2.0)
    for output in ("depression", "width"):
        brute = brute_force(sel, output, GRID)
        best = min(brute, key=lambda s: brute[s].bic)
        res = search_output(stack(sel, output, 7), GRID, criterion="bic")
        assert sum(res.structure.values(), ()) == best


@pytest.mark.parametrize("seed", [21, 22, 23, 24])
@pytest.mark.parametrize("criterion", ["bic", "ftest"])
def test_search_recovers_true_structures(seed, criterion):
    model = random_model(np.random.default_rng(seed), max_delay=6, max_order=4)
    exp = synthetic_experiment("a", model, n=300, seed=seed, sigma=0.05, unmeasured=20)
    grid = Grid(max_delay=6, max_order=4)
    for output in ("depression", "width"):
        res = search_output(stack([exp], output, grid.max_lag), grid, criterion=criterion)
        assert res.structure == structure_of(model, output), output


# --------------------------------------------------------------- the F-test procedure

def lag_table(grid: Grid, effects: dict[int, float], total: float = 100.0,
              drift: float = 0.01) -> np.ndarray:
    """A one-input RSS table: ``total - sum(effects of the lags in the window) - drift*M``."""
    t = np.empty((grid.max_delay + 1, grid.max_order))
    for d, m in windows(grid):
        t[d, m - 1] = total - sum(effects.get(lag, 0.0) for lag in range(d + 1, d + m + 1)) \
            - drift * m
    return t


def test_ftest_select_grows_when_a_lag_is_significant():
    grid = Grid(3, 3)
    table = lag_table(grid, {2: 50.0, 3: 30.0})
    s, tests = ftest_select(table, grid, n=100, n_off=1, start=(1, 1))
    # from lag 2: adding lag 3 (d 1, M 2) cuts RSS 30 %, adding lag 1 (d 0, M 2) nothing;
    # then (1, 3) or (0, 3) add nothing, and removing lag 2 or 3 is significant: stop
    assert s == (1, 2)
    assert [(t["from"], t["to"], t["move"]) for t in tests] == [((1, 1), (1, 2), "grow")]
    assert tests[0]["p_value"] == pytest.approx(f_test(at(table, (1, 1)), at(table, (1, 2)),
                                                       2, 3, 100)[1], rel=1e-12)


def test_ftest_select_shrinks_when_a_lag_is_not_significant():
    grid = Grid(3, 3)
    table = lag_table(grid, {2: 50.0})
    s, tests = ftest_select(table, grid, n=100, n_off=1, start=(0, 3))
    # (0,3) cannot grow; dropping lag 1 or lag 3 costs nothing -> (1, 2) (ties: the later);
    # (1,2): growing adds nothing, dropping lag 3 is free -> (1, 1); (1,1) stops
    assert s == (1, 1)
    assert [t["to"] for t in tests] == [(1, 2), (1, 1)]
    assert all(t["move"] == "shrink" and t["p_value"] >= 0.05 for t in tests)


@pytest.mark.parametrize("alpha", [0.001, 0.01, 0.05, 0.2])
def test_ftest_select_grow_threshold_is_bonferroni_over_the_edges(alpha):
    grid, n = Grid(3, 3), 100
    table = lag_table(grid, {2: 50.0, 3: 2.5})
    r0, r1 = at(table, (1, 1)), at(table, (1, 2))
    pv = stats.f.sf((r0 - r1) / r1 * (n - 3), 1, n - 3)     # lag 3 added to lag 2
    assert 0.001 < pv / 2 < 0.2                              # the test is a close call
    s, _ = ftest_select(table, grid, n=n, n_off=1, alpha=alpha, start=(1, 1))
    assert (s == (1, 1)) == (pv >= alpha / 2)                # two growths were tried


def test_ftest_select_starts_from_the_bic_optimum_and_can_leave_it():
    grid, n = Grid(3, 3), 1000
    table = lag_table(grid, {2: 50.0, 3: 0.3})
    # lag 3 gives F = 0.3 / 49.69 * 997 = 6.0 (p 0.014 < 0.05 / 2) but n ln(RSS ratio)
    # = 6.0 < ln(1000) = 6.9: BIC keeps (1, 1), the F-test then adds lag 3
    bic = information_criterion(table, np.arange(1, 4)[None, :] + 1, n, "bic")
    assert np.unravel_index(np.argmin(bic), bic.shape) == (1, 0)
    s, tests = ftest_select(table, grid, n, 1)
    assert s == (1, 2)
    assert [(t["from"], t["to"]) for t in tests] == [((1, 1), (1, 2))]


# ----------------------------------------------------------------- errors and results

def short_experiment(n: int = 60, unmeasured: int = 0):
    """White inputs (hold 1), so that even a grid one sample from the limit is regular."""
    return synthetic_experiment("a", random_model(np.random.default_rng(4)), n, seed=4,
                                unmeasured=unmeasured, hold=1)


@pytest.mark.parametrize("grid, hint", [
    (Grid(20, 20), "the largest feasible grid is max_order <= 12 (with max_delay 20)"),
    (Grid(15, 15), "max_order <= 14 (with max_delay 15) or max_delay <= 13 "
                   "(with max_order 15)")])
def test_grid_too_large_names_a_feasible_grid(grid, hint):
    exp = short_experiment()
    with pytest.raises(SearchError, match="grid too large for the data") as err:
        rss_table(stack([exp], "width", grid.max_lag), grid)
    assert hint in str(err.value)
    # the hint is the boundary: what it names runs, one step beyond does not
    fine = [Grid(20, 12)] if grid.max_delay == 20 else [Grid(15, 14), Grid(13, 15)]
    beyond = [Grid(20, 13)] if grid.max_delay == 20 else [Grid(14, 15)]
    for g in fine:          # it runs, and says that its largest candidates overfit
        with pytest.warns(GtawidWarning, match="few residual degrees of freedom"):
            assert rss_table(stack([exp], "width", g.max_lag), g).size == g.n_structures(2)
    for g in beyond:
        with pytest.raises(SearchError, match="grid too large"):
            rss_table(stack([exp], "width", g.max_lag), g)


def test_grid_too_large_hint_counts_unmeasured_samples():
    exp = short_experiment(60, unmeasured=40)        # 20 scored samples for any lag <= 40
    with pytest.raises(SearchError) as err:
        rss_table(stack([exp], "width", 15), Grid(5, 10))
    assert "max_order <= 9 (with max_delay 5)" in str(err.value)


def test_grid_with_no_feasible_smaller_grid_says_so():
    exp = short_experiment(20)
    with pytest.raises(SearchError, match="none: the record is too short"):
        rss_table(stack([exp], "width", 40), Grid(25, 15))


def test_constant_input_names_the_channel():
    exp = short_experiment()
    flat = exp.inputs.copy()
    flat[0] = 125.0
    with pytest.raises(SearchError, match="input 'current' does not excite output 'width'"):
        search_output(stack([dataclasses.replace(exp, inputs=flat)], "width", 7), GRID)


def test_collinear_inputs_name_the_channels():
    exp = short_experiment()
    dev = exp.input_deviations()
    same = np.vstack([exp.inputs[0], 3.0 - dev[0] / 8.0])
    with pytest.raises(SearchError, match="input 'arc_length' is collinear with 'current'"):
        search_output(stack([dataclasses.replace(exp, inputs=same)], "depression", 7), GRID)


def test_bad_grid_criterion_alpha_offsets():
    with pytest.raises(SearchError, match="max_delay must be an int >= 0, got -1"):
        Grid(-1, 3)
    with pytest.raises(SearchError, match="max_order must be an int >= 1, got 0"):
        Grid(2, 0)
    with pytest.raises(SearchError, match="max_order must be an int >= 1, got 2.5"):
        Grid(2, 2.5)
    table = np.ones((2, 2, 2, 2))
    with pytest.raises(SearchError, match="criterion must be one of bic, aic, ftest, got 'r2'"):
        choose(table, Grid(1, 2), 50, 1, "r2")
    with pytest.raises(SearchError, match=r"alpha must be a number in \(0, 1\), got 1.5"):
        choose(table, Grid(1, 2), 50, 1, "ftest", alpha=1.5)
    with pytest.raises(SearchError, match="offsets must be one of"):
        rss_table(stack([short_experiment()], "width", 7), GRID, offsets="pooled")


@pytest.mark.parametrize("seed", range(4))
def test_smallest_of_a_large_table_is_the_full_stable_argsort(seed):
    """smallest() cuts at the k-th of a sample of the table (every s-th value, s > 1 for
    tables above 1024 k values); oracle: np.argsort(kind="stable") of the whole table,
    with ties, NaN (sometimes most of the table, so that the sample has fewer than k
    numbers) and infinities."""
    rng = np.random.default_rng(seed)
    for _ in range(8):
        n, k = int(rng.integers(20_000, 200_000)), int(rng.integers(1, 30))
        v = np.round(rng.normal(size=n), int(rng.integers(1, 4)))          # many ties
        kind = rng.integers(5)
        if kind == 1:
            v[rng.random(n) < 0.3] = np.nan
        elif kind == 2:                 # a few numbers at random places: the sample may
            v[:] = np.nan               # hold fewer than k of them
            v[rng.choice(n, size=k + 5, replace=False)] = rng.normal(size=k + 5)
        elif kind == 3:
            v[rng.random(n) < 0.999] = np.inf
        elif kind == 4:                 # fewer numbers than k in the whole table
            v[:] = np.nan
            v[rng.choice(n, size=k // 2, replace=False)] = -np.inf
        assert np.array_equal(smallest(v, k), np.argsort(v, kind="stable")[:k])
    assert smallest(v, 0).size == 0 and smallest(v, -1).size == 0


def test_smallest_does_not_sample_along_one_axis_of_the_table():
    """A table whose last axis (one input's orders) has a length the sample's step could
    be a multiple of: every value with the last order 1 is poor. The step is prime, so
    the sample meets every order and the cut is near the k-th smallest: few values are
    ranked. Oracle: the stable argsort."""
    rng = np.random.default_rng(3)
    t = rng.normal(size=(8, 20, 8, 20, 8, 16))           # 16: 25-input-like orders
    t[..., 0] += 100.0                                   # the order-1 slice is poor
    v = t.ravel()
    k = 25
    assert np.array_equal(smallest(v, k), np.argsort(v, kind="stable")[:k])
    step = max(1, v.size // (1024 * k))
    assert step % 16 == 0                        # a plain step would run along one order
    assert v[::step].min() > 50                  # ... and sample the poor slice alone
    ranked = np.count_nonzero(v <= _cut(v, k))
    assert k <= ranked < v.size // 1000, ranked


@pytest.mark.parametrize("criterion", ["bic", "aic"])
def test_top_rows_ranked_at_the_choice_equal_a_fresh_ranking(exps, criterion):
    """search_table ranks RANKED structures as it chooses; top_rows of up to that many
    by its criterion reads them, of more (or by the other criterion) ranks afresh.
    Oracle: a stable argsort of criterion_values."""
    res = search_output(stack(exps, "width", 7), GRID, criterion=criterion)
    other = "aic" if criterion == "bic" else "bic"
    for kind, k in ((criterion, 5), (criterion, RANKED), (criterion, RANKED + 7),
                    (other, 12)):
        want = np.argsort(res.criterion_values(kind).ravel(), kind="stable")[:k]
        got = [np.ravel_multi_index(
            tuple(v for i in res.inputs for v in (r[f"d_{i}"], r[f"M_{i}"] - 1)),
            res.rss.shape) for r in res.top_rows(k, kind)]
        assert got == list(want), (kind, k)


@pytest.mark.parametrize("criterion", ["bic", "aic", "ftest"])
def test_top_ranking_is_consistent_with_criterion_values(exps, criterion):
    res = search_output(stack(exps, "width", 7), GRID, criterion=criterion)
    kind = "bic" if criterion == "ftest" else criterion
    vals = res.criterion_values(kind)
    top = res.top(20)
    assert list(top["rank"]) == list(range(1, 21))
    assert_allclose(top[kind], np.sort(vals.ravel())[:20], rtol=1e-12)
    for _, row in top.iterrows():
        flat = (row["d_current"], row["M_current"], row["d_arc_length"], row["M_arc_length"])
        assert row["rss"] == at(res.rss, flat)
        assert row["p"] == 3 + row["M_current"] + row["M_arc_length"]
        assert row["sigma"] == pytest.approx(np.sqrt(row["rss"] / (res.n_samples - row["p"])))
        assert row["chosen"] == (flat == sum(res.structure.values(), ()))
    if criterion != "ftest":
        assert top["chosen"].iloc[0] and top["chosen"].sum() == 1
    d = res.to_dict(k=5)
    assert len(d["top"]) == 5 and d["n_structures"] == 225
    assert d["structure"] == {k: {"delay": v[0], "order": v[1]}
                              for k, v in res.structure.items()}


def test_exact_fit_scores_at_the_floor_not_below_zero():
    model = random_model(np.random.default_rng(9), max_delay=4, max_order=3)
    exp = synthetic_experiment("a", model, n=50, seed=9, sigma=0.0)
    res = search_output(stack([exp], "width", 7), GRID)
    assert np.all(res.rss > 0)
    assert res.structure == structure_of(model, "width")


def test_search_recovers_the_structure_with_white_inputs():
    rng = np.random.default_rng(31)
    model = random_model(rng, max_delay=4, max_order=3)
    exp = synthetic_experiment("a", model, 200, 31, sigma=0.05, u=step_inputs(rng, 200, hold=1))
    res = search_output(stack([exp], "depression", 7), GRID)
    assert res.structure == structure_of(model, "depression")


# ------------------------------------------------ the kernel against the plain reference

def _reference_module():
    """benchmarks/reference_search.py, the plain nested-Cholesky search (no package)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "benchmarks" / "reference_search.py"
    spec = importlib.util.spec_from_file_location("reference_search", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("seed, grid, count, unmeasured", [
    (11, Grid(25, 15), 1, 0),          # the default grid, one weld
    (12, Grid(6, 5), 3, 4),            # pooled experiments, unmeasured starts
    (13, Grid(9, 7), 2, 0),
    (14, Grid(0, 3), 1, 0)])           # one delay
def test_kernel_equals_the_plain_reference_search(seed, grid, count, unmeasured):
    ref = _reference_module()
    rng = np.random.default_rng(seed)
    model = random_model(rng, max_delay=min(grid.max_delay, 6), max_order=3)
    exps = shared_experiments(model, count=count, n=200, seed=seed, sigma=0.4,
                              unmeasured=unmeasured)
    for output in model.output_names:
        data = stack(exps, output, grid.max_lag)
        res = search_output(data, grid)
        choice, table = ref.reference_choice(data, grid.max_delay, grid.max_order)
        assert_allclose(res.rss, table, rtol=1e-10)
        assert sum(res.structure.values(), ()) == choice


@pytest.mark.parametrize("shuffled", [False, True])
def test_joint_centring_removes_each_experiments_means(exps, shuffled):
    """search.centred with joint offsets (the pooled rows as stacked, centred by slices, and
    shuffled, by masks) against least squares on the experiments' dummies."""
    from gtawid.ident.search import centred

    data = stack(exps, "width", GRID.max_lag)
    if shuffled:
        order = np.random.default_rng(3).permutation(data.n)
        data = dataclasses.replace(data, y=data.y[order], lags=data.lags[order],
                                   group=data.group[order], rows=data.rows[order])
    x, y = centred(data, "joint", None)
    raw = np.column_stack([data.lags.reshape(data.n, -1), data.y])
    dummies = (data.group[:, None] == np.arange(len(exps))).astype(float)
    residual = raw - dummies @ np.linalg.lstsq(dummies, raw, rcond=None)[0]
    assert_allclose(np.column_stack([x, y]), residual, atol=1e-10)


def test_outputs_sharing_lag_columns_reuse_the_sweep_bit_for_bit(exps):
    """The second output of a recording reuses the first one's downdate sweep
    (search._sweep, kept in search._LOCAL): its table is the same, to the bit, as when
    searched alone, and equals the brute force."""
    from gtawid.ident import search

    other = stack([short_experiment()], "width", GRID.max_lag)
    depression = stack(exps, "depression", GRID.max_lag)
    width = stack(exps, "width", GRID.max_lag)
    rss_table(other, GRID)                                  # evicts any sweep of exps
    alone = rss_table(width, GRID)
    rss_table(other, GRID)
    rss_table(depression, GRID)
    swept = search._LOCAL.kept[1]
    after = rss_table(width, GRID)                          # the depression sweep, reused
    assert search._LOCAL.kept[1] is swept
    assert np.array_equal(alone, after)
    for flat, ols in brute_force(exps, "width", GRID).items():
        assert_allclose(at(after, flat), ols.ssr, rtol=1e-9)


def test_batched_forward_substitution_equals_scipy_solve_triangular():
    """search._lower_solve (the kernel's stacked triangular solves) against scipy, one
    system at a time."""
    from scipy.linalg import solve_triangular

    from gtawid.ident.search import _lower_solve

    rng = np.random.default_rng(3)
    a = rng.normal(size=(4, 6, 6))
    C = np.linalg.cholesky(a @ a.transpose(0, 2, 1) + 6 * np.eye(6))
    b = rng.normal(size=(4, 6, 3))
    got = _lower_solve(C, b)
    for c, rhs, x in zip(C, b, got):
        assert_allclose(x, solve_triangular(c, rhs, lower=True), rtol=1e-12, atol=1e-14)


def test_searches_in_threads_give_the_tables_searched_one_by_one(exps):
    """The sweep's scratch arrays are per thread: two threads searching at once give the
    tables of a serial search."""
    from concurrent.futures import ThreadPoolExecutor

    datas = [stack(exps[:c], o, GRID.max_lag) for c in (1, 3) for o in ("depression", "width")]
    serial = [rss_table(d, GRID) for d in datas]
    with ThreadPoolExecutor(2) as pool:
        threaded = list(pool.map(lambda d: rss_table(d, GRID), datas * 3))
    for i, table in enumerate(threaded):
        assert_allclose(table, serial[i % len(datas)], rtol=1e-12)


@pytest.mark.parametrize("offsets, count", [("joint", 1), ("joint", 3), ("individual", 3)])
def test_search_keeps_the_gram_of_the_data_it_scored(exps, offsets, count):
    """SearchResult.gram (what the recorded intervals and a batch's pooled term are
    computed from instead of building it again) against [X | y]'[X | y] built by hand
    from the lag columns and target, less each experiment's means (joint) or its b0
    (individual); the search's RSS of every single-lag structure from it by lstsq."""
    sel = exps[:count]
    base = {e.name: 0.3 * i for i, e in enumerate(sel)} if offsets == "individual" else None
    data = stack(sel, "width", GRID.max_lag)
    res = search_output(data, GRID, offsets=offsets, base=base)
    raw = np.column_stack([data.lags.reshape(data.n, -1), data.y])
    if offsets == "joint":
        for g in range(count):
            raw[data.group == g] -= raw[data.group == g].mean(axis=0)
    else:
        raw[:, -1] -= np.array([base[e.name] for e in sel])[data.group]
    assert_allclose(res.gram, raw.T @ raw, rtol=1e-12, atol=1e-9)
    x, y = raw[:, :-1], raw[:, -1]
    L = GRID.max_lag
    for d1, d2 in itertools.product(range(GRID.max_delay + 1), repeat=2):
        cols = x[:, [d1, L + d2]]
        rss = np.sum((y - cols @ np.linalg.lstsq(cols, y, rcond=None)[0]) ** 2)
        assert_allclose(res.rss[d1, 0, d2, 0], rss, rtol=1e-9)
    import pickle
    assert pickle.loads(pickle.dumps(res)).gram is None     # a cache: not pickled
