"""Tests of gtawid.analysis.intervals: window-pad, the gains of many structures, BIC model
averaging over a grid and its coverage, the recorded intervals read back (the averages'
core, gtawid.ident.average, is tests/test_ident_average.py's).

Oracles: statsmodels OLS on hand-built lag columns (the widened window and its normal
interval with scipy's norm.ppf, each structure, OLS on the true structure for the
coverage); the identity "one structure holds all the weight, so the average is that
structure's fit" (against gtawid.ident.fit.fit_lagged); the posterior method against the
dense Gaussian posterior (n x n, numpy) with the kernels written out by hand.
"""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
import statsmodels.api as sm

from gtawid.analysis.intervals import (AVERAGES, DEFAULT_METHOD, model_average,
                                       pad_structure, posterior, structure_gains,
                                       window_pad)
from gtawid.errors import AnalysisError
from gtawid.ident.fit import fit_lagged
from gtawid.ident.search import Grid, rss_table
from helpers import (INTERVALS_B as B, INTERVALS_C as C, INTERVALS_GRID as GRID,
                     assert_each_ols, intervals_columns as columns,
                     intervals_lagged as lagged, intervals_simulate as simulate)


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
    """window-pad widens (d 3, M 2) and (d 2, M 1) by 2 lags each side to lags 2..7 and
    1..5 (lag 0 clipped); its gains, covariance and 95 % normal interval equal
    statsmodels OLS on those hand-built columns (a' params, a' Cov a', and
    a' params -+ norm.ppf(0.975) sqrt(diag(a Cov a'))), to 1e-9."""
    u, y, data = case
    g = window_pad(data, {"current": (3, 2), "arc_length": (2, 1)}, GRID, 2)
    assert g.info["structure"] == {"current": [1, 6], "arc_length": [0, 5]}
    x = columns(u, {0: range(2, 8), 1: range(1, 6)}, GRID.max_lag)
    ols = sm.OLS(y[GRID.max_lag:], sm.add_constant(x)).fit()
    a = np.zeros((2, 12))
    a[0, 1:7], a[1, 7:] = 1, 1
    np.testing.assert_allclose(g.static_gain, a @ ols.params, rtol=1e-10)
    np.testing.assert_allclose(g.cov_params(), a @ ols.cov_params() @ a.T, rtol=1e-9)
    # window-pad's interval is the normal one (from_fit without df): gain +- z se with
    # z = scipy's norm.ppf(0.975) at level 0.95, from statsmodels' params and covariance
    from scipy import stats

    assert g.level == 0.95
    gain, se = a @ ols.params, np.sqrt(np.diag(a @ ols.cov_params() @ a.T))
    z = stats.norm.ppf(1 - 0.05 / 2)
    np.testing.assert_allclose(g.conf_int(), np.column_stack([gain - z * se, gain + z * se]),
                               rtol=1e-9)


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


def _hand_kernel(kind: str, m: int, lam: float, rho: float) -> np.ndarray:
    """The unit-scale prior of taps i, j = 1..m written out from the kernels' definitions
    (Chen, Ohlsson and Ljung 2012; Pillonetto and De Nicolao 2010): tc lambda^max(i, j),
    dc lambda^((i+j)/2) rho^|i-j|, ss lambda^(i+j+max)/2 - lambda^(3 max)/6."""
    i, j = np.meshgrid(np.arange(1, m + 1), np.arange(1, m + 1), indexing="ij")
    mx = np.maximum(i, j)
    if kind == "tc":
        return lam ** mx
    if kind == "dc":
        return lam ** ((i + j) / 2) * rho ** np.abs(i - j)
    return lam ** (i + j + mx) / 2 - lam ** (3 * mx) / 6


@pytest.mark.parametrize("kernel", ["tc", "dc", "ss"])
def test_posterior_gains_equal_the_dense_gaussian_posterior(case, kernel):
    """The posterior method's gains, standard errors and interval against the Gaussian
    posterior formed densely in the test at the fit's own hyperparameters and delays
    (kernel_fit with the same arguments, whose delays and sigma posterior() reports):
    Phi the hand-built lag columns d_c+1 .. L of each input (helpers.intervals_columns)
    and y, both centred (one experiment, joint offsets: a flat prior on the intercept);
    P block diagonal, scale_c times the kernel written out by hand (_hand_kernel);
    S = Phi P Phi' + sigma^2 I (n x n), mean P Phi' S^-1 y and covariance
    P - P Phi' S^-1 Phi P (the form without P^-1: the kernels' tails make P numerically
    singular). Each channel's gain is the sum of its taps (a' mean, a' C a); the interval
    is gain +- norm.ppf(0.975) se at level 0.95. Tolerance 1e-8 relative (the code
    solves the p x p system, the test the n x n one; they agree to about 2e-11)."""
    from scipy import stats

    from gtawid.ident.kernel import kernel_fit

    u, y, data = case
    start = {"current": 3, "arc_length": 1}
    g = posterior(data, GRID, kernel, start=start)
    kf = kernel_fit(data, GRID, kernel, start=start)
    assert g.method == "posterior" and g.level == 0.95 and g.info["kernel"] == kernel
    assert g.info["delays"] == kf.delays and g.info["sigma"] == kf.sigma
    L = GRID.max_lag
    delays = [kf.delays[i] for i in data.inputs]
    phi = columns(u, {c: range(d + 1, L + 1) for c, d in enumerate(delays)}, L)
    phi = phi - phi.mean(axis=0)
    yc = y[L:] - y[L:].mean()
    sizes = [L - d for d in delays]
    prior, a = np.zeros((sum(sizes),) * 2), np.zeros((len(sizes), sum(sizes)))
    at = 0
    for c, (name, m) in enumerate(zip(data.inputs, sizes)):
        h = kf.hyperparameters[name]
        prior[at:at + m, at:at + m] = h["scale"] * _hand_kernel(kernel, m, h["lambda"],
                                                                h.get("rho", 0.0))
        a[c, at:at + m] = 1.0
        at += m
    s = phi @ prior @ phi.T + kf.sigma ** 2 * np.eye(len(yc))
    mean = prior @ phi.T @ np.linalg.solve(s, yc)
    cov = prior - prior @ phi.T @ np.linalg.solve(s, phi @ prior)
    gain, se = a @ mean, np.sqrt(np.diag(a @ cov @ a.T))
    z = stats.norm.ppf(0.975)
    np.testing.assert_allclose(g.static_gain, gain, rtol=1e-8)
    np.testing.assert_allclose(g.cov_params(), a @ cov @ a.T, rtol=1e-8)
    np.testing.assert_allclose(g.bse, se, rtol=1e-8)
    np.testing.assert_allclose(g.conf_int(), np.column_stack([gain - z * se, gain + z * se]),
                               rtol=1e-8)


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


