"""Tests of gtawid.ident.kernel: kernel-regularized FIR with marginal-likelihood delays.

Oracles: scipy.stats.multivariate_normal.logpdf of Y ~ N(0, Phi P Phi' + sigma^2 I) formed
densely (n x n); the kernels' formulas evaluated element by element; least squares
(numpy lstsq and statsmodels OLS) on the same window as the prior scale grows without
bound; central differences of the marginal likelihood for its gradient.
"""

from __future__ import annotations

import numpy as np
import pytest
from statsmodels.regression.linear_model import OLS
from statsmodels.tools import add_constant
from scipy import stats
from scipy.linalg import block_diag
from scipy.optimize import approx_fprime

from gtawid.core.experiment import Experiment
from gtawid.core.regressors import stack
from gtawid.errors import SearchError
from gtawid.ident import kernel as K
from gtawid.ident.search import Grid, centred

GRID = Grid(6, 6)                                  # taps up to lag 12
N = 240


@pytest.fixture(scope="module")
def case():
    rng = np.random.default_rng(3)
    u = np.sign(rng.normal(size=(2, N)))
    y = 1.5 + 0.3 * rng.normal(size=N)
    for j, b in {5: 0.3, 6: 0.25, 7: 0.15, 8: 0.08, 9: 0.04}.items():  # current: delay 4
        y[j:] += b * u[0, :-j]
    y[3:] += -0.6 * u[1, :-3]                                          # arc: delay 2
    exp = Experiment("a", 0.5, u, np.vstack([y, y]), np.ones((2, N), bool),
                     np.arange(N) * 0.5, operating_point={"current": 0.0, "arc_length": 0.0})
    return u, y, stack([exp], "depression", GRID.max_lag)


@pytest.mark.parametrize("kind", K.KERNELS)
def test_kernel_matrices_element_by_element(kind):
    lam, rho = 0.7, 0.4
    k = K.kernel_matrix(kind, 5, lam, rho)
    for i in range(1, 6):
        for j in range(1, 6):
            ref = {"tc": lam ** max(i, j),
                   "dc": lam ** ((i + j) / 2) * rho ** abs(i - j),
                   "ss": lam ** (i + j + max(i, j)) / 2 - lam ** (3 * max(i, j)) / 6}[kind]
            assert k[i - 1, j - 1] == pytest.approx(ref, rel=1e-12)
    assert np.all(np.linalg.eigvalsh(k) > 0)


@pytest.mark.parametrize("kind", K.KERNELS)
def test_marginal_likelihood_equals_dense_logpdf(case, kind):
    _, _, data = case
    x, y = centred(data, "joint", None)
    phi = x[:, :12]                                   # the current channel, lags 1..12
    prior = 0.02 * K.kernel_matrix(kind, 12, 0.8, 0.5)
    s2 = 0.11
    nll, _ = K.neg_log_marginal(phi.T @ phi, phi.T @ y, float(y @ y), data.n, prior, s2)
    dense = phi @ prior @ phi.T + s2 * np.eye(data.n)
    ref = stats.multivariate_normal(np.zeros(data.n), dense).logpdf(y)
    assert -nll == pytest.approx(ref, rel=1e-10)
    # profiled: P = sigma^2 P~ with the sigma^2 it returns
    nll_p, s2_hat = K.neg_log_marginal(phi.T @ phi, phi.T @ y, float(y @ y), data.n, prior)
    ref = stats.multivariate_normal(np.zeros(data.n),
                                    s2_hat * (phi @ prior @ phi.T + np.eye(data.n))).logpdf(y)
    assert -nll_p == pytest.approx(ref, rel=1e-10)


def block_prior(kind, sizes, hyper):
    """The dense block-diagonal prior: channel block scale x kernel matrix."""
    return block_diag(*(s * K.kernel_matrix(kind, m, lam, rho)
                        for m, (s, lam, rho) in zip(sizes, hyper)))


@pytest.mark.parametrize("kind", K.KERNELS)
def test_factored_block_prior_gives_the_dense_logpdf(case, kind):
    """The fit's own path (each block's factor F, tc's applied by cumulative sums, one
    Cholesky of I + F'GF) against the n x n density of Y ~ N(0, s2 (Phi P~ Phi' + I)),
    with a near-singular tail (lambda 0.3: P~'s last entries ~1e-6 of its first)."""
    _, _, data = case
    x, y = centred(data, "joint", None)
    idx = K._index([4, 2], GRID.max_lag)
    phi = x[:, idx]
    hyper = [(0.4, 0.3, 0.6), (2.0, 0.85, -0.3)]
    fac = K._block_factor(kind, [8, 10], hyper)
    nll, s2, sol, _ = K._marginal(phi.T @ phi, phi.T @ y, float(y @ y), data.n, fac, None)
    prior = block_prior(kind, [8, 10], hyper)
    np.testing.assert_allclose(K._times(fac, K._times(fac, np.eye(18), True)), prior,
                               rtol=1e-9, atol=1e-14 * prior.max())
    dense = s2 * (phi @ prior @ phi.T + np.eye(data.n))
    ref = stats.multivariate_normal(np.zeros(data.n), dense).logpdf(y)
    assert -nll == pytest.approx(ref, rel=1e-10)
    if kind == "tc":                    # the search's path: T'GT and T'b formed once
        pre = K._tc_products(phi.T @ phi, phi.T @ y, [8, 10])
        got = K._marginal(phi.T @ phi, phi.T @ y, float(y @ y), data.n, fac, None, pre)[0]
        assert -got == pytest.approx(ref, rel=1e-10)
        z = np.log([0.4, 0.3 / 0.7, 2.0, 0.85 / 0.15])
        g, b = phi.T @ phi, phi.T @ y
        np.testing.assert_allclose(
            K._profiled(kind, z, g, b, float(y @ y), data.n, [8, 10], pre)[1],
            approx_fprime(z, lambda zz: K._profiled(kind, zz, g, b, float(y @ y), data.n,
                                                    [8, 10])[0], 1e-6), rtol=1e-4, atol=1e-4)
    # the posterior mean: P~ Phi'(Phi P~ Phi' + I)^-1 y
    mean = prior @ phi.T @ np.linalg.solve(dense / s2, y)
    np.testing.assert_allclose(K._posterior(sol, s2)[0], mean, rtol=1e-8, atol=1e-12)


@pytest.mark.parametrize("kind", K.KERNELS)
def test_gradient_matches_central_differences(case, kind):
    _, _, data = case
    x, y = centred(data, "joint", None)
    idx = K._index([4, 2], GRID.max_lag)
    g, b = x[:, idx].T @ x[:, idx], x[:, idx].T @ y
    z = np.array([0.3, 1.1, -0.2, 0.5, 0.4, 0.1] if kind == "dc" else [0.3, 1.1, 0.5, 0.4])
    f = lambda zz: K._profiled(kind, zz, g, b, float(y @ y), data.n, [8, 10])[0]
    np.testing.assert_allclose(K._profiled(kind, z, g, b, float(y @ y), data.n, [8, 10])[1],
                               approx_fprime(z, f, 1e-6), rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("kind", ["tc", "dc"])
def test_optimum_matches_bounded_lbfgsb(case, kind):
    # BFGS stopped by FTOL reaches the NLL that scipy's L-BFGS-B (bounded, no clipping)
    # reaches from the same starts
    from scipy.optimize import minimize
    _, _, data = case
    x, y = centred(data, "joint", None)
    gram, b, yy = x.T @ x, x.T @ y, float(y @ y)
    idx = K._index([4, 2], GRID.max_lag)
    k = 3 if kind == "dc" else 2
    starts = K._starts(kind, gram, [4, 2], GRID.max_lag, data.n)
    val = K._optimise(kind, gram, b, yy, data.n, [4, 2], GRID.max_lag, starts)[0]
    f = lambda z: K._profiled(kind, z, gram[np.ix_(idx, idx)], b[idx], yy, data.n, [8, 10])
    ref = min(minimize(f, z0, jac=True, method="L-BFGS-B", bounds=K.BOUNDS[:k] * 2,
                       options={"ftol": 1e-15, "gtol": 1e-10}).fun for z0 in starts)
    assert val == pytest.approx(ref, abs=1e-6 * abs(ref))
    assert val <= ref + 1e-6 * abs(ref)


def test_huge_prior_scale_gives_least_squares_on_the_same_window(case):
    u, y, data = case
    x, yc = centred(data, "joint", None)
    idx = K._index([4, 2], GRID.max_lag)              # lags 5..12 and 3..12
    g, b = x[:, idx].T @ x[:, idx], x[:, idx].T @ yc
    prior = block_prior("tc", [8, 10], [(1e10, 0.9, 0.0), (1e10, 0.9, 0.0)])
    theta, cov = K.posterior_mean_cov(g, b, prior / 0.09, 0.09)
    L = GRID.max_lag
    cols = np.column_stack([u[0, L - j:N - j] for j in range(5, 13)]
                           + [u[1, L - j:N - j] for j in range(3, 13)])
    ols = OLS(y[L:], add_constant(cols)).fit()
    lstsq = np.linalg.lstsq(np.column_stack([np.ones(N - L), cols]), y[L:], rcond=None)[0]
    np.testing.assert_allclose(theta, ols.params[1:], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(theta, lstsq[1:], rtol=1e-6, atol=1e-9)
    # posterior covariance -> 0.09 (X'X)^-1 of the slopes
    ref = 0.09 * np.linalg.inv(cols.T @ cols - np.outer(cols.sum(0), cols.sum(0)) / (N - L))
    np.testing.assert_allclose(cov, ref, rtol=1e-5)


def test_kernel_fit_finds_the_delays_and_the_gains(case):
    _, _, data = case
    kf = K.kernel_fit(data, GRID, "tc")
    assert kf.delays == {"current": 4, "arc_length": 2}
    assert kf.static_gain == pytest.approx([0.82, -0.6], abs=3 * kf.static_gain_se.max())
    # the optimum is no worse than the fixed delays of the truth at the starts
    assert kf.nll <= K.kernel_fit(data, GRID, "tc", delays={"current": 4,
                                                            "arc_length": 2}).nll + 1e-6
    fit = K.as_output_fit(kf, data)
    assert fit.structure == {"current": (4, 8), "arc_length": (2, 10)}
    np.testing.assert_allclose(fit.residuals, fit.y - fit.design @ fit.params)
    assert fit.residuals.mean() == pytest.approx(0, abs=1e-12)      # the intercept


def test_bad_kernel_and_delay_are_one_line_errors(case):
    _, _, data = case
    with pytest.raises(SearchError, match="kernel must be one of tc, dc, ss, got 'xx'"):
        K.kernel_fit(data, GRID, "xx")
    with pytest.raises(SearchError, match="delay of 'current' must be in 0..6, got 9"):
        K.kernel_fit(data, GRID, "tc", delays={"current": 9, "arc_length": 0})


def tc_delay_score(gram, b, yy, n, delays, L, hyper):
    """The delay search's tc score: T'GT from the running sums of the whole Gram matrix
    (no submatrix of it), given to the marginal likelihood as its tc products."""
    idx = K._index(delays, L)
    factor = K._block_factor("tc", [L - d for d in delays], hyper)
    pre = (K._tc_gram(K._tc_prefix(gram, 2, L), delays, L), None)
    return K._marginal(None, b[idx], yy, n, factor, None, pre)[0]


@pytest.mark.parametrize("delays", [(0, 0), (4, 2), (6, 0), (1, 6)])
def test_tc_delay_score_from_running_sums_is_the_dense_profiled_logpdf(case, delays):
    # the delay search's tc score: every block of T'GT from the running sums of the
    # whole Gram matrix; the oracle is the n x n normal density with the profiled sigma^2
    _, y_raw, data = case
    x, y = centred(data, "joint", None)
    L, hyper = GRID.max_lag, [(0.03, 0.8, 0.0), (0.2, 0.6, 0.0)]
    gram, b, yy = x.T @ x, x.T @ y, float(y @ y)
    score = tc_delay_score(gram, b, yy, data.n, list(delays), L, hyper)
    idx = np.concatenate([c * L + np.arange(d, L) for c, d in enumerate(delays)])
    phi = x[:, idx]
    prior = block_prior("tc", [L - d for d in delays], hyper)
    s2 = (yy - y @ phi @ prior @ np.linalg.solve(np.eye(idx.size) + phi.T @ phi @ prior,
                                                 phi.T @ y)) / data.n
    ref = stats.multivariate_normal(np.zeros(data.n),
                                    s2 * (phi @ prior @ phi.T + np.eye(data.n))).logpdf(y)
    assert -score == pytest.approx(ref, rel=1e-10)


def test_tc_delay_score_of_a_singular_prior_is_infinite_not_an_error(case):
    _, _, data = case
    x, y = centred(data, "joint", None)
    L = GRID.max_lag
    gram = x.T @ x
    nan_gram = np.full_like(gram, np.nan)
    assert tc_delay_score(nan_gram, x.T @ y, float(y @ y), data.n, [0, 0], L,
                          [(0.03, 0.8, 0.0)] * 2) == np.inf
