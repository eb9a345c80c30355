"""The uncertainty of the static gains and the relative gain array.

This module owns the gain selectors and the covariance of ``Phi``, the Jacobian of the
relative gain array, delta-method and bootstrap intervals (:class:`GainIntervals`), the
residual bootstrap with the refits it needs. It reads no file: the parameter covariances
and the search's max lag come from :mod:`gtawid.io.models`. It uses the pure functions of
:mod:`gtawid.analysis.gains`; :mod:`gtawid.analysis.rga` uses it.

Uncertainty. ``phi_ij`` is a linear function of output ``i``'s parameters, so its variance
is exact from the least-squares covariance; the outputs are fitted independently, so
``Phi``'s covariance is taken block diagonal over outputs. ``Lambda`` is a smooth function
of ``Phi``; its covariance follows by the delta method (a central-difference Jacobian). The
delta-method intervals therefore assume the outputs' errors are independent: a correlation
between the outputs' noise (the paper's depression and width) is not in them. A residual bootstrap
(:func:`bootstrap_static_gains`) refits every output on its fixed structure with resampled,
rescaled residuals and gives percentile intervals and the frequency with which the
recommended pairing is chosen again.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gtawid import defaults
from gtawid.errors import AnalysisError, DataFileError, GtawidWarning
from gtawid.ident.fit import fit_output
from gtawid.analysis.gains import (Pairing, as_matrix, json_array, json_float, pairing,
                    relative_gain_array)
from gtawid.core.model import MAModel
from gtawid.core.validate import check_fraction, check_int

# --------------------------------------------------------------------------- uncertainty

def gain_selector(param_names: Sequence[str], inputs: Sequence[str]) -> np.ndarray:
    """Matrix ``S`` (n_inputs, p) with ``S @ params`` the static gains of one output.

    Parameters named ``"<input>[j]"`` are the coefficients of channel ``input``.

    Examples
    --------
    >>> gain_selector(["b0", "current[1]", "current[2]", "arc_length[1]"],
    ...               ["current", "arc_length"]).tolist()
    [[0.0, 1.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
    """
    s = np.zeros((len(inputs), len(param_names)))
    for c, name in enumerate(inputs):
        for p, pname in enumerate(param_names):
            if pname.startswith(f"{name}["):
                s[c, p] = 1.0
    return s


def lag_selector(param_names: Sequence[str], output: str | None) -> np.ndarray:
    """``r`` (p,) with ``r @ params`` the sum of an ARX output's lag weights ``a_i``
    (parameters named ``"<output>[i]"``); zeros for a moving-average output (or
    ``output`` None)."""
    return np.array([float(output is not None and p.startswith(f"{output}["))
                     for p in param_names])


def arx_gains(param_names: Sequence[str], inputs: Sequence[str], output: str,
              params: np.ndarray) -> np.ndarray:
    """The static gains ``B_c(1) / A(1)`` of one output from its parameters
    (``A(1) = 1 - sum a_i``; the coefficient sums of a moving-average output)."""
    return gain_selector(param_names, inputs) @ params / (
        1.0 - lag_selector(param_names, output) @ params)


def gain_jacobian(param_names: Sequence[str], inputs: Sequence[str], output: str,
                  params: np.ndarray) -> np.ndarray:
    """``d gains / d params`` (n_inputs, p) of :func:`arx_gains`, for the delta method:
    ``(S + g r') / A(1)`` (``S`` :func:`gain_selector`, ``r`` :func:`lag_selector`, ``g``
    the gains); ``S`` itself for a moving-average output."""
    sel, r = gain_selector(param_names, inputs), lag_selector(param_names, output)
    if not r.any():
        return sel
    a1 = 1.0 - r @ params
    return (sel + np.outer(sel @ params / a1, r)) / a1


def gain_covariance(selectors: Sequence[np.ndarray],
                    covariances: Sequence[np.ndarray]) -> np.ndarray:
    """Covariance of ``vec(Phi)`` (row-major: output-major) from per-output covariances.

    Outputs are fitted independently, so the result is block diagonal with blocks
    ``S_i C_i S_i^T`` (units: output unit squared per input unit squared): it assumes
    the outputs' errors are independent (no covariance between outputs).
    """
    from scipy.linalg import block_diag

    return block_diag(*(s @ np.asarray(c, dtype=float) @ s.T
                        for s, c in zip(selectors, covariances)))


def rga_jacobian(phi: np.ndarray, rel_step: float = 1e-6) -> np.ndarray:
    """Jacobian of ``vec(Lambda)`` with respect to ``vec(Phi)`` (row-major vec).

    For a square ``Phi`` with ``B = Phi^-1`` it is exact::

        d lambda_ij / d phi_kl = [i = k][j = l] B_ji - phi_ij B_jk B_li

    (from ``dB = -B dPhi B``). A non-square ``Phi`` (pseudo-inverse) uses central
    differences with steps ``rel_step * max(|phi_kl|, 1e-3 max |phi|)``.

    Examples
    --------
    >>> phi = np.array([[0.0984, -0.3845], [0.4060, 4.17]])
    >>> float(np.abs(rga_jacobian(phi).sum(axis=0)).max()) < 1e-12  # sum(Lambda) = 2
    True
    """
    phi = as_matrix(phi, "phi")
    n = phi.size
    if phi.shape[0] == phi.shape[1]:
        relative_gain_array(phi)                      # refuses a singular Phi
        b = np.linalg.inv(phi)
        jac = -np.einsum("ij,jk,li->ijkl", phi, b, b).reshape(n, n)
        jac[np.arange(n), np.arange(n)] += b.T.ravel()
        return jac
    jac = np.zeros((n, n))
    for k in range(n):
        h = rel_step * max(abs(phi.flat[k]), np.max(np.abs(phi)) * 1e-3)
        up, dn = phi.copy(), phi.copy()
        up.flat[k] += h
        dn.flat[k] -= h
        jac[:, k] = (relative_gain_array(up) - relative_gain_array(dn)).ravel() / (2 * h)
    return jac


@dataclass(frozen=True, eq=False)
class GainIntervals:
    """Confidence intervals of ``Phi`` and ``Lambda`` (arrays shaped like ``Phi``).

    Attributes
    ----------
    method : str
        ``"delta"`` (normal approximation) or ``"bootstrap"`` (residual bootstrap,
        percentile intervals).
    level : float
        Confidence level, e.g. 0.95.
    static_gain_se, rga_se : ndarray
        Standard errors (bootstrap: standard deviation of the replicates).
    static_gain_low, static_gain_high, rga_low, rga_high : ndarray
        Interval bounds.
    n_replicates : int
        Bootstrap replicates used (0 for the delta method).
    n_singular : int
        Bootstrap replicates whose ``Phi`` was singular (left out of the ``Lambda``
        intervals, counted as not reproducing the pairing).
    pairing_probability : float
        Fraction of replicates whose Bristol pairing equals the recommended one (NaN for
        the delta method).
    static_gain : ndarray or None
        The point gains the intervals are centred on when they are not the model's (a
        model average's: :mod:`gtawid.analysis.intervals`); None: the model's.
    """

    method: str
    level: float
    static_gain_se: np.ndarray
    static_gain_low: np.ndarray
    static_gain_high: np.ndarray
    rga_se: np.ndarray
    rga_low: np.ndarray
    rga_high: np.ndarray
    n_replicates: int = 0
    n_singular: int = 0
    pairing_probability: float = float("nan")
    static_gain: np.ndarray | None = None

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"method": self.method, "level": self.level}
        if self.static_gain is not None:
            d["static_gain"] = json_array(self.static_gain)
        for k in ("static_gain_se", "static_gain_low", "static_gain_high",
                  "rga_se", "rga_low", "rga_high"):
            d[k] = json_array(getattr(self, k))
        if self.method == "bootstrap":
            d.update(n_replicates=self.n_replicates, n_singular=self.n_singular,
                     pairing_probability=json_float(self.pairing_probability))
        return d


def check_level(level: float, option: str = "--level") -> float:
    """``level`` as a float in (0, 1), else an :class:`AnalysisError` naming ``option``
    (as :func:`gtawid.analysis.rga.check_seed` and ``check_pad`` name theirs)."""
    return check_fraction(level, option, error=AnalysisError)


def delta_intervals(phi: np.ndarray, phi_cov: np.ndarray,
                    level: float = defaults.GAIN_LEVEL) -> GainIntervals:
    """Normal-approximation intervals for ``Phi`` (exact variance) and ``Lambda`` (delta).

    With ``phi_cov`` from :func:`gain_covariance` (block diagonal) the intervals assume
    the outputs are independent.

    Parameters
    ----------
    phi : ndarray, shape (n_outputs, n_inputs)
        Static gains.
    phi_cov : ndarray, shape (phi.size, phi.size)
        Covariance of ``phi.ravel()`` (see :func:`gain_covariance`).
    level : float
        Confidence level in (0, 1), default 0.95.

    Examples
    --------
    >>> iv = delta_intervals(np.array([[1.0, 0.5], [0.5, 2.0]]), 1e-4 * np.eye(4))
    >>> iv.static_gain_se.round(4).tolist()
    [[0.01, 0.01], [0.01, 0.01]]
    """
    level = check_level(level)
    phi = as_matrix(phi, "phi")
    cov = np.asarray(phi_cov, dtype=float)
    if cov.shape != (phi.size, phi.size):
        raise AnalysisError(f"phi_cov must have shape ({phi.size}, {phi.size}); "
                            f"got {cov.shape}")
    # scipy.stats.norm.ppf is scipy.special.ndtri (scipy/stats/_continuous_distns.py):
    # the special function alone, here, spares rga and analyze importing scipy.stats
    from scipy.special import ndtri

    z = float(ndtri(0.5 + level / 2))
    lam = relative_gain_array(phi)
    jac = rga_jacobian(phi)
    se_phi = np.sqrt(np.clip(np.diag(cov), 0, None)).reshape(phi.shape)
    se_lam = np.sqrt(np.clip(np.diag(jac @ cov @ jac.T), 0, None)).reshape(phi.shape)
    return GainIntervals("delta", level, se_phi, phi - z * se_phi, phi + z * se_phi,
                         se_lam, lam - z * se_lam, lam + z * se_lam)


def bootstrap_static_gains(fits: Sequence[Any], inputs: Sequence[str], n: int,
                           rng: np.random.Generator) -> np.ndarray:
    """Residual-bootstrap replicates of ``Phi``, shape (n, n_outputs, n_inputs).

    Each replicate refits every output (``fits``, one :class:`gtawid.ident.fit.OutputFit` per
    output, in output order) by least squares on its fixed design with
    ``y* = fitted + e*``, where ``e*`` resamples the residuals with replacement within
    each experiment (pooled fits keep each experiment's noise level). The residuals are
    first centred within each experiment and multiplied by ``sqrt(n / (n - p))`` (``n``
    rows and ``p`` parameters of the output's fit): least-squares residuals are smaller
    than the errors (their mean square is ``RSS / n``, not ``sigma^2 = RSS / (n - p)``),
    and unscaled they would make the intervals too narrow.

    Parameters
    ----------
    fits : sequence of OutputFit-like
        Objects with ``design``, ``fitted``, ``residuals``, ``param_names`` and
        ``experiment_of_row``.
    inputs : sequence of str
        Input names (columns of ``Phi``).
    n : int
        Number of replicates (>= 1).
    rng : numpy.random.Generator
        The source of every random draw.
    """
    n = check_int(n, "bootstrap", 1, error=AnalysisError)
    out = np.empty((int(n), len(fits), len(inputs)))
    for i, fit in enumerate(fits):
        sel = gain_selector(fit.param_names, inputs)
        lag = lag_selector(fit.param_names, getattr(fit, "output", None))
        groups = [np.flatnonzero(fit.experiment_of_row == e)
                  for e in dict.fromkeys(fit.experiment_of_row.tolist())]
        rows, p = fit.design.shape                    # rows > p: fit_output checks it
        residuals = np.array(fit.residuals, dtype=float)
        for g in groups:
            residuals[g] -= residuals[g].mean()
        residuals *= math.sqrt(rows / (rows - p))
        for b in range(int(n)):
            idx = np.empty(rows, dtype=int)
            for g in groups:
                idx[g] = g[rng.integers(0, g.size, g.size)]
            y_star = fit.fitted + residuals[idx]
            params = np.linalg.lstsq(fit.design, y_star, rcond=None)[0]
            out[b, i] = sel @ params
            if lag.any():                           # ARX: B(1) / A(1)
                out[b, i] /= 1.0 - lag @ params
    return out


def bootstrap_intervals(replicates: np.ndarray, recommended: Pairing,
                        level: float = defaults.GAIN_LEVEL) -> GainIntervals:
    """Percentile intervals of ``Phi`` and ``Lambda`` from bootstrap replicates.

    Parameters
    ----------
    replicates : ndarray, shape (n, n_outputs, n_inputs)
        From :func:`bootstrap_static_gains`.
    recommended : Pairing
        The pairing of the point estimate; its frequency among the replicates is
        ``pairing_probability``.
    level : float
        Confidence level in (0, 1).
    """
    level = check_level(level)
    reps = np.asarray(replicates, dtype=float)
    q = [50 * (1 - level), 50 * (1 + level)]
    lams, same = [], 0
    for phi in reps:
        try:
            lam = relative_gain_array(phi)
        except AnalysisError:
            continue
        lams.append(lam)
        same += pairing(lam).assignment == recommended.assignment
    n_singular = reps.shape[0] - len(lams)
    lam_arr = np.array(lams) if lams else np.full(reps.shape, np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        plo, phi_hi = np.percentile(reps, q, axis=0)
        llo, lhi = np.percentile(lam_arr, q, axis=0)
        se_l = np.std(lam_arr, axis=0, ddof=1) if len(lams) > 1 else np.full(
            reps.shape[1:], np.nan)
    se_p = np.std(reps, axis=0, ddof=1) if reps.shape[0] > 1 else np.full(
        reps.shape[1:], np.nan)
    return GainIntervals("bootstrap", level, se_p, plo, phi_hi, se_l, llo, lhi,
                         n_replicates=int(reps.shape[0]), n_singular=int(n_singular),
                         pairing_probability=same / reps.shape[0])


# --------------------------------------------------------------------------- refits

def check_parameters(names: Sequence[str], model: MAModel, output: str,
                     where: str) -> None:
    """Refuse parameter names that do not name each channel's ``order`` coefficients."""
    ch = model.outputs[output].channels
    for u in model.inputs:
        n = sum(p.startswith(f"{u}[") for p in names)
        if n != ch[u].order:
            raise DataFileError(f"{where}: parameters name {n} coefficients of {u!r}, "
                                f"the channel has order {ch[u].order}")


def fitted_offsets(model: MAModel, output: str,
             names: Sequence[str] | None) -> tuple[str, dict[str, float] | None]:
    """The offset mode ``output`` was fitted with, and the bases it subtracted.

    ``"joint"`` (intercepts estimated: the parameter names hold ``b0``), ``"individual"``
    (each experiment's given level: ``b0``, ``b0 / A(1)`` for ARX), or ``"none"``.
    """
    om = model.outputs[output]
    if names is None or any(p.startswith("b0") for p in names):
        return "joint", None
    if isinstance(om.intercept, Mapping):
        return "individual", {k: om.level_for(k) for k in om.intercept}
    if om.intercept != 0:
        return "individual", {e: om.level_for(None) for e in model.experiments}
    return "none", None


def refit_outputs(model: MAModel, name: str, experiments: Sequence[Any],
                  parameters: Mapping[str, tuple[tuple[str, ...], np.ndarray]] | None = None,
                  max_lags: Mapping[str, int] | None = None) -> list[Any]:
    """Refit every output of ``model`` on its fixed structure (for the bootstrap).

    The experiments are those the model names (``model.experiments``; for an individual
    model without them, the experiment called ``name``). The intercept handling follows
    the stored parameter names; the scored sample starts at ``max_lags[output]`` (the
    search grid's longest lag, :attr:`gtawid.io.models.ModelsFile.max_lags`), else at the
    structure's own longest lag. A refit whose static gains differ from the model's by
    more than 1e-6 (relative) is warned about: the data are then not the ones the model
    was fitted on.

    Returns
    -------
    list of gtawid.ident.fit.OutputFit
        In output order.
    """
    exps = model_experiments(model, name, experiments)
    fits = []
    for output, om in model.outputs.items():
        structure = om.structure
        offsets, base = fitted_offsets(model, output,
                                       (parameters or {}).get(output, (None,))[0])
        max_lag = (max_lags or {}).get(output, om.max_lag)
        if om.ar is None:
            fit = fit_output(exps, output, structure, offsets=offsets, base=base,
                             max_lag=max_lag)
        else:       # ARX: its output lags too (rows with na measured lags)
            from gtawid.ident.arx_search import arx_stack, individual_lags
            from gtawid.ident.fit import first_lag, fit_lagged

            ad = arx_stack(exps, output, max_lag, om.na, first_lag(structure))
            fit = fit_lagged(ad.data, structure, offsets=offsets, base=base,
                             ar_lags=individual_lags(ad, om.na, offsets, base))
        gain = np.array([fit.model.gain(u) for u in fit.model.channels])
        want = np.array([om.gain(u) for u in om.channels])
        if not np.allclose(gain, want, rtol=1e-6, atol=1e-9 * np.max(np.abs(want))):
            warnings.warn(f"model {name!r}, {output}: refitting on the store gives static "
                          f"gains {np.round(gain, 4).tolist()}, the model has "
                          f"{np.round(want, 4).tolist()}; is this the store it was "
                          "fitted on?", GtawidWarning, stacklevel=2)
        fits.append(fit)
    return fits


def model_experiments(model: MAModel, name: str, experiments: Sequence[Any]) -> list[Any]:
    """The experiments ``model`` was fitted on (``model.experiments``, else ``[name]``).

    Raises
    ------
    AnalysisError
        One of them is not among ``experiments``.
    """
    by_name = {e.name: e for e in experiments}
    wanted = list(model.experiments) or [name]
    missing = [e for e in wanted if e not in by_name]
    if missing:
        raise AnalysisError(f"model {name!r} was fitted on experiment(s) {missing} that "
                            f"are not in the store; have {sorted(by_name)}")
    return [by_name[e] for e in wanted]
