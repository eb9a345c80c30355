"""Tests of gtawid.analysis.uncertainty: the gains' covariance, the delta-method and bootstrap
intervals of the static gains and the relative gains, and the refit the bootstrap resamples.

Oracles: the covariance assembled block by block (the former code); the delta method's
derivative by hand and the closed form of d lambda_11; the delta intervals against a residual
bootstrap on simulated data (:func:`helpers.simulated_case`); scipy.stats.norm's quantiles;
the bootstrap's residuals centred and rescaled by hand.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from helpers import TRUTH, simulate, simulated_case
from numpy.testing import assert_allclose

from gtawid import INPUTS, OUTPUTS
from gtawid.errors import AnalysisError, GtawidWarning
from gtawid.ident.fit import fit_output
from gtawid.analysis.uncertainty import (bootstrap_intervals, bootstrap_static_gains,
                                     delta_intervals, gain_covariance, gain_selector,
                                     refit_outputs, rga_jacobian)
from gtawid.io.models import load_models
from gtawid.analysis.gains import pairing, relative_gain_array


def test_gain_covariance_sums_the_coefficient_blocks():
    names = ["b0", "current[1]", "current[2]", "arc_length[1]"]
    rng = np.random.default_rng(1)
    a = rng.normal(size=(4, 4))
    cov = a @ a.T
    s = gain_selector(names, INPUTS)
    block = gain_covariance([s, s], [cov, 2 * cov])
    var_cur = cov[1:3, 1:3].sum()            # var(c1 + c2)
    cov_cur_arc = cov[1:3, 3].sum()          # cov(c1 + c2, l1)
    assert block[0, 0] == pytest.approx(var_cur)
    assert block[0, 1] == pytest.approx(cov_cur_arc)
    assert block[2, 2] == pytest.approx(2 * var_cur)
    assert np.all(block[:2, 2:] == 0)        # outputs fitted independently


def old_gain_covariance(selectors, covariances):
    """The hand-written block assembly before scipy.linalg.block_diag (the oracle)."""
    blocks = [s @ c @ s.T for s, c in zip(selectors, covariances)]
    n = sum(b.shape[0] for b in blocks)
    out, at = np.zeros((n, n)), 0
    for b in blocks:
        out[at:at + b.shape[0], at:at + b.shape[0]] = b
        at += b.shape[0]
    return out


@pytest.mark.parametrize("n_outputs", [1, 2, 3])
def test_gain_covariance_equals_the_old_assembly(n_outputs):
    rng = np.random.default_rng(n_outputs)
    sels, covs = [], []
    for k in range(n_outputs):
        names = ["b0"] + [f"current[{j}]" for j in range(1, k + 2)] + ["arc_length[1]"]
        a = rng.normal(size=(len(names), len(names)))
        sels.append(gain_selector(names, INPUTS))
        covs.append(a @ a.T)
    np.testing.assert_array_equal(gain_covariance(sels, covs),
                                  old_gain_covariance(sels, covs))


def test_delta_method_matches_hand_derivative():
    # lambda11 = ad / (ad - bc); with D = ad - bc:
    # d/da = -bcd/D^2, d/db = acd/D^2, d/dc = abd/D^2, d/dd = -abc/D^2.
    (a, b), (c, d) = phi = np.array([[0.0984, -0.3845], [0.4060, 4.17]])
    D = a * d - b * c
    g = np.array([-b * c * d, a * c * d, a * b * d, -a * b * c]) / D ** 2
    cov = np.diag([1e-4, 4e-4, 9e-4, 1e-2])
    iv = delta_intervals(phi, cov, level=0.9)
    se = np.sqrt(g @ cov @ g)
    assert iv.rga_se[0, 0] == pytest.approx(se, rel=1e-6)
    assert_allclose(iv.rga_se, se, rtol=1e-6)   # all four are +-lambda11 + const
    z90 = 1.6448536269514722
    assert iv.rga_high[0, 0] - iv.rga_low[0, 0] == pytest.approx(2 * z90 * se, rel=1e-6)
    assert_allclose(iv.static_gain_se, np.sqrt(np.diag(cov)).reshape(2, 2))


def _fits(exps, structure):
    return [fit_output(exps, o, structure[o]) for o in OUTPUTS]


def test_delta_method_agrees_with_bootstrap_on_simulated_data():
    """Tolerance: bootstrap standard errors within 20 % of the delta method's and the
    95 % interval ends within 25 % of the delta half-width (400 replicates: the Monte
    Carlo error of a bootstrap standard deviation is about 1 / sqrt(800) = 3.5 %)."""
    rng = np.random.default_rng(7)
    exps = [simulate("a", 400, rng, noise=1.0)]
    structure = {o: {u: (d, len(c)) for u, (d, c) in ch.items()} for o, ch in TRUTH.items()}
    fits = _fits(exps, structure)
    phi = np.array([[c.static_gain for c in f.model.channels.values()] for f in fits])
    cov = gain_covariance([gain_selector(f.param_names, INPUTS) for f in fits],
                          [f.cov_params() for f in fits])
    delta = delta_intervals(phi, cov)
    reps = bootstrap_static_gains(fits, INPUTS, 400, np.random.default_rng(1))
    boot = bootstrap_intervals(reps, pairing(relative_gain_array(phi)))
    assert_allclose(boot.static_gain_se, delta.static_gain_se, rtol=0.2)
    assert_allclose(boot.rga_se, delta.rga_se, rtol=0.2)
    half = delta.rga_high - relative_gain_array(phi)
    assert np.all(np.abs(boot.rga_low - delta.rga_low) < 0.25 * half)
    assert np.all(np.abs(boot.rga_high - delta.rga_high) < 0.25 * half)
    assert boot.pairing_probability == 1.0 and boot.n_singular == 0


def test_bootstrap_is_reproducible_with_a_seed():
    rng = np.random.default_rng(2)
    exps = [simulate("a", 120, rng)]
    structure = {o: {u: (d, len(c)) for u, (d, c) in ch.items()} for o, ch in TRUTH.items()}
    fits = _fits(exps, structure)
    a = bootstrap_static_gains(fits, INPUTS, 20, np.random.default_rng(5))
    b = bootstrap_static_gains(fits, INPUTS, 20, np.random.default_rng(5))
    assert np.array_equal(a, b) and a.shape == (20, 2, 2)
    assert not np.allclose(a[0], a[1])
    with pytest.raises(AnalysisError, match="bootstrap must be an int >= 1, got 0"):
        bootstrap_static_gains(fits, INPUTS, 0, np.random.default_rng(5))


def test_refit_warns_when_the_store_is_not_the_one_fitted(tmp_path):
    store, models, exps = simulated_case(tmp_path)
    other = [simulate("1", 150, np.random.default_rng(99))]
    model = load_models(models).models["1"]
    with pytest.warns(GtawidWarning, match="is this the store it was fitted on"):
        refit_outputs(model, "1", other)
    with pytest.raises(AnalysisError, match=r"experiment\(s\) \['1'\] that are not"):
        refit_outputs(model, "1", [simulate("x", 50, np.random.default_rng(0))])


def test_bootstrap_rescales_the_centred_residuals():
    """The bootstrap variance of a least-squares gain is ``sigma_hat^2 S (X'X)^-1 S'``
    with ``sigma_hat^2 = RSS / (n - p)`` once the residuals are scaled by
    ``sqrt(n / (n - p))``; unscaled it would be ``RSS / n`` (here half of it: n = 2p).
    Tolerance 10 %: 4000 replicates give a Monte Carlo error of about
    sqrt(2 / 4000) = 2.2 % on a variance."""
    rng = np.random.default_rng(11)
    n, p = 24, 12
    design = np.column_stack([np.ones(n), rng.normal(size=(n, p - 1))])
    y = design @ rng.normal(size=p) + rng.normal(size=n)
    params = np.linalg.lstsq(design, y, rcond=None)[0]
    fitted = design @ params
    names = ["b0"] + [f"current[{k}]" for k in range(1, 7)] + \
        [f"arc_length[{k}]" for k in range(1, 6)]
    fit = SimpleNamespace(design=design, fitted=fitted, residuals=y - fitted,
                          param_names=names, experiment_of_row=np.array(["a"] * n))
    reps = bootstrap_static_gains([fit], INPUTS, 4000, np.random.default_rng(3))
    sel = gain_selector(names, INPUTS)
    sigma2 = np.sum((y - fitted) ** 2) / (n - p)
    want = sigma2 * np.diag(sel @ np.linalg.inv(design.T @ design) @ sel.T)
    assert_allclose(reps[:, 0].var(axis=0), want, rtol=0.1)


def test_bootstrap_centres_the_residuals_of_each_experiment():
    # A fit without intercept whose residuals have mean 1: uncentred, every replicate
    # would shift the gain by about 1 / mean(u); centred, the replicates scatter around
    # the estimate.
    n = 40
    u = np.linspace(1.0, 2.0, n)[:, None]
    res = 1.0 + np.tile([0.1, -0.1], n // 2)
    fit = SimpleNamespace(design=u, fitted=2.0 * u[:, 0], residuals=res,
                          param_names=["current[1]"], experiment_of_row=np.array(["a"] * n))
    reps = bootstrap_static_gains([fit], ["current"], 200, np.random.default_rng(0))
    assert abs(reps[:, 0, 0].mean() - 2.0) < 0.01


@pytest.mark.parametrize("phi", [[[0.0984, -0.3845], [0.4060, 4.17]],
                                 [[1e-3, 1.0], [1.0, 2e3]],      # cond ~ 4e6
                                 [[1.0, 0.999], [0.999, 1.0]]])  # nearly singular
def test_rga_jacobian_matches_the_closed_form_of_lambda_11(phi):
    # 2x2: lambda_11 = 1 / (1 - kappa), kappa = phi12 phi21 / (phi11 phi22), so
    # d lambda_11 / d phi_kl = (d kappa / d phi_kl) / (1 - kappa)^2 with
    # d kappa / d phi = kappa * [[-1/phi11, 1/phi12], [1/phi21, -1/phi22]].
    # Central differences were off by up to 3e-2 (absolute) on these matrices.
    phi = np.array(phi)
    kappa = phi[0, 1] * phi[1, 0] / (phi[0, 0] * phi[1, 1])
    dkappa = kappa * np.array([[-1, 1], [1, -1]]) / phi
    want = (dkappa / (1 - kappa) ** 2).ravel()
    np.testing.assert_allclose(rga_jacobian(phi)[0], want, rtol=1e-9)


@pytest.mark.parametrize("level", [0.5, 0.683, 0.9, 0.95, 0.99, 0.999])
def test_delta_intervals_use_the_normal_quantile_of_scipy_stats(level):
    """The interval is phi +- z se with z = scipy.stats.norm.ppf, to the bit (the module
    calls scipy.special.ndtri, which norm.ppf is)."""
    from scipy import stats

    phi = np.array([[1.0, 0.4], [0.3, 2.0]])
    cov = np.diag([1e-4, 4e-4, 9e-4, 1e-2])
    iv = delta_intervals(phi, cov, level=level)
    z = stats.norm.ppf(0.5 + level / 2)
    np.testing.assert_array_equal(iv.static_gain_high, phi + z * iv.static_gain_se)
    np.testing.assert_array_equal(iv.static_gain_low, phi - z * iv.static_gain_se)
