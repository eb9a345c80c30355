"""Static gains, Bristol's relative gain array, the pairing and their uncertainty.

The static gain ``phi_ij`` of output ``i`` to input ``j`` is the sum of the channel's
coefficients (the paper's Section 7): the change of output ``i`` (pixel) after a unit step
of input ``j`` (A or mm) once the moving-average kernel has passed. With the static gain
matrix ``Phi`` (outputs x inputs) the relative gain array is (Bristol 1966)::

    Lambda = Phi * (Phi^-1)^T          (element-wise product)

and, for a non-square ``Phi``, ``Phi * pinv(Phi)^T`` (flagged ``pseudo_inverse``). The
pairing follows Bristol's rule: among all one-to-one assignments of outputs to inputs,
prefer those whose paired relative gains are all positive, and among them the one whose
paired relative gains are closest to 1 (least ``sum |lambda_paired - 1|``). The
Niederlinski index of a square pairing is ``det(Phi_p) / prod(diag(Phi_p))`` with
``Phi_p`` the columns of ``Phi`` reordered so that the pairs are on the diagonal; a
negative index means the decentralised loops cannot be stable with integral action.
The coupling is the largest absolute relative gain off the pairing (0.28 for the paper).

Normalized gains. ``Lambda`` does not depend on the units of the signals, but ``Phi`` does.
:func:`normalized_gain` states ``Phi`` as "output change in residual standard deviations
per half of the permitted input range": ``phi_ij * r_j / sigma_i`` with ``r_j`` the input's
half range (the paper's 105-135 A and 1-5 mm: 15 A and 2 mm, read from
``experiments/paper1996.toml``) and ``sigma_i`` the output model's residual standard
deviation (pixel).

Uncertainty. ``phi_ij`` is a linear function of output ``i``'s parameters, so its variance
is exact from the least-squares covariance; the outputs are fitted independently, so
``Phi``'s covariance is taken block diagonal over outputs. ``Lambda`` is a smooth function
of ``Phi``; its covariance follows by the delta method (a central-difference Jacobian). The
delta-method intervals therefore assume the outputs' errors are independent: a correlation
between the depression and width noise is not in them. A residual bootstrap
(:func:`bootstrap_static_gains`) refits every output on its fixed structure with resampled,
rescaled residuals and gives percentile intervals and the frequency with which the
recommended pairing is chosen again.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from . import INPUTS, OUTPUTS
from .errors import AnalysisError, DataFileError, GtawidWarning
from .fit import fit_output
from .identify import _split
from .model import MAModel, ModelSet
from .paper import load_paper
from .regressors import scored_rows
from .store import read_experiments
from .tables import render

SINGULAR_COND = 1e12
"""Condition number of ``Phi`` above which it is treated as singular."""


# --------------------------------------------------------------------------- gains

def static_gain(model: MAModel) -> np.ndarray:
    """The static gain matrix Phi of a model, shape (n_outputs, n_inputs).

    Parameters
    ----------
    model : MAModel
        A moving-average model; rows follow ``model.output_names``, columns
        ``model.inputs``.

    Returns
    -------
    ndarray
        ``phi_ij = sum_j c_ij`` in output units per input unit (pixel/A, pixel/mm).

    Examples
    --------
    >>> from gtawid.model import Channel, OutputModel, MAModel
    >>> out = OutputModel({"current": Channel(0, 2, (0.1, 0.2)),
    ...                    "arc_length": Channel(1, 1, (-0.5,))})
    >>> static_gain(MAModel({"depression": out})).round(3).tolist()
    [[0.3, -0.5]]
    """
    return model.static_gain()


def normalized_gain(phi: np.ndarray, input_scale: Sequence[float],
                    output_scale: Sequence[float]) -> np.ndarray:
    """``phi_ij * input_scale_j / output_scale_i`` (dimensionless).

    Parameters
    ----------
    phi : ndarray, shape (n_outputs, n_inputs)
        Static gains in output units per input unit.
    input_scale : sequence of float
        One per input, in input units (A, mm); e.g. half the permitted range.
    output_scale : sequence of float
        One per output, in output units (pixel); e.g. the residual standard deviation.

    Examples
    --------
    >>> normalized_gain(np.array([[0.1, -0.4]]), [15.0, 2.0], [1.2]).round(3).tolist()
    [[1.25, -0.667]]
    """
    phi = _as_matrix(phi, "phi")
    r = np.asarray(input_scale, dtype=float)
    s = np.asarray(output_scale, dtype=float)
    if r.shape != (phi.shape[1],) or s.shape != (phi.shape[0],):
        raise AnalysisError(f"scales must have {phi.shape[1]} input and {phi.shape[0]} "
                            f"output values; got {r.shape} and {s.shape}")
    return phi * r[None, :] / s[:, None]


def _as_matrix(phi: Any, name: str) -> np.ndarray:
    a = np.asarray(phi, dtype=float)
    if a.ndim != 2 or a.size == 0:
        raise AnalysisError(f"{name} must be a non-empty 2-D matrix; got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise AnalysisError(f"{name} must be finite; got {a.tolist()}")
    return a


def relative_gain_array(phi: np.ndarray) -> np.ndarray:
    """Bristol's relative gain array ``Phi * (Phi^-1)^T`` (``pinv`` when not square).

    Parameters
    ----------
    phi : ndarray, shape (n_outputs, n_inputs)
        Static gain matrix (any units: the result is dimensionless).

    Returns
    -------
    ndarray, same shape
        ``lambda_ij = phi_ij * (Phi^-1)_ji``; for a square ``Phi`` rows and columns sum
        to 1.

    Raises
    ------
    AnalysisError
        ``Phi`` is singular (condition number above :data:`SINGULAR_COND`).

    Examples
    --------
    The paper's printed static gains (Section 7):

    >>> relative_gain_array([[0.0984, -0.3845], [0.4060, 4.17]]).round(4).tolist()
    [[0.7244, 0.2756], [0.2756, 0.7244]]
    """
    phi = _as_matrix(phi, "phi")
    cond = float(np.linalg.cond(phi))
    if not math.isfinite(cond) or cond > SINGULAR_COND:
        raise AnalysisError(f"static gain matrix is singular (cond = {cond:.3g}); "
                            "no relative gain array")
    inv = np.linalg.inv(phi) if phi.shape[0] == phi.shape[1] else np.linalg.pinv(phi)
    return phi * inv.T


# --------------------------------------------------------------------------- pairing

@dataclass(frozen=True)
class Pairing:
    """A pairing of outputs to inputs by Bristol's rule.

    Attributes
    ----------
    assignment : tuple of (int, int)
        ``(output index, input index)`` pairs.
    niederlinski : float
        ``det(Phi_p) / prod(diag(Phi_p))``; NaN when ``Phi`` is not square.
    coupling : float
        Largest absolute relative gain off the pairing (NaN for a 1x1 system).
    all_positive : bool
        Every paired relative gain is positive.
    """

    assignment: tuple[tuple[int, int], ...]
    niederlinski: float
    coupling: float
    all_positive: bool


def _assignments(n_out: int, n_in: int) -> list[tuple[tuple[int, int], ...]]:
    """All one-to-one assignments between outputs and inputs (the smaller side full)."""
    if n_out <= n_in:
        return [tuple(zip(range(n_out), cols))
                for cols in itertools.permutations(range(n_in), n_out)]
    return [tuple(sorted(zip(rows, range(n_in))))
            for rows in itertools.permutations(range(n_out), n_in)]


def _perm_sign(cols: Sequence[int]) -> int:
    sign, seen = 1, list(cols)
    for i in range(len(seen)):
        while seen[i] != i:
            j = seen[i]
            seen[i], seen[j] = seen[j], seen[i]
            sign = -sign
    return sign


def niederlinski_index(phi: np.ndarray, assignment: Sequence[tuple[int, int]]) -> float:
    """Niederlinski index of a square ``phi`` paired as ``assignment`` (NaN otherwise).

    Examples
    --------
    >>> round(niederlinski_index(np.array([[0.0984, -0.3845], [0.406, 4.17]]),
    ...                          [(0, 0), (1, 1)]), 4)
    1.3804
    """
    phi = np.asarray(phi, dtype=float)
    if phi.shape[0] != phi.shape[1]:
        return float("nan")
    cols = [j for _, j in sorted(assignment)]
    diag = np.prod([phi[i, j] for i, j in assignment])
    if diag == 0:
        return float("nan")
    return float(_perm_sign(cols) * np.linalg.det(phi) / diag)


def pairing(rga: np.ndarray, static_gain: np.ndarray | None = None) -> Pairing:
    """Choose the pairing by Bristol's rule (module docstring) over all assignments.

    Parameters
    ----------
    rga : ndarray, shape (n_outputs, n_inputs)
        Relative gain array.
    static_gain : ndarray, optional
        ``Phi``, for the Niederlinski index (NaN when not given).

    Examples
    --------
    >>> p = pairing(np.array([[0.28, 0.72], [0.72, 0.28]]))
    >>> p.assignment, round(p.coupling, 2)
    (((0, 1), (1, 0)), 0.28)
    """
    lam = _as_matrix(rga, "rga")
    best, best_key = None, None
    for a in _assignments(*lam.shape):
        paired = np.array([lam[i, j] for i, j in a])
        key = (not bool(np.all(paired > 0)), float(np.sum(np.abs(paired - 1.0))))
        if best_key is None or key < best_key:
            best, best_key = a, key
    off = np.ones(lam.shape, dtype=bool)
    for i, j in best:
        off[i, j] = False
    coupling = float(np.max(np.abs(lam[off]))) if off.any() else float("nan")
    ni = (float("nan") if static_gain is None
          else niederlinski_index(_as_matrix(static_gain, "static_gain"), best))
    return Pairing(assignment=best, niederlinski=ni, coupling=coupling,
                   all_positive=not best_key[0])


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


def gain_covariance(selectors: Sequence[np.ndarray],
                    covariances: Sequence[np.ndarray]) -> np.ndarray:
    """Covariance of ``vec(Phi)`` (row-major: output-major) from per-output covariances.

    Outputs are fitted independently, so the result is block diagonal with blocks
    ``S_i C_i S_i^T`` (units: output unit squared per input unit squared): it assumes
    the outputs' errors are independent (no covariance between outputs).
    """
    blocks = [s @ np.asarray(c, dtype=float) @ s.T for s, c in zip(selectors, covariances)]
    n = sum(b.shape[0] for b in blocks)
    out, at = np.zeros((n, n)), 0
    for b in blocks:
        k = b.shape[0]
        out[at:at + k, at:at + k] = b
        at += k
    return out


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
    phi = _as_matrix(phi, "phi")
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

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"method": self.method, "level": self.level}
        for k in ("static_gain_se", "static_gain_low", "static_gain_high",
                  "rga_se", "rga_low", "rga_high"):
            d[k] = _json_array(getattr(self, k))
        if self.method == "bootstrap":
            d.update(n_replicates=self.n_replicates, n_singular=self.n_singular,
                     pairing_probability=json_float(self.pairing_probability))
        return d


def _check_level(level: float) -> float:
    if not (isinstance(level, (int, float)) and 0 < level < 1):
        raise AnalysisError(f"level must be a number in (0, 1), got {level!r}")
    return float(level)


def delta_intervals(phi: np.ndarray, phi_cov: np.ndarray,
                    level: float = 0.95) -> GainIntervals:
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
    level = _check_level(level)
    phi = _as_matrix(phi, "phi")
    cov = np.asarray(phi_cov, dtype=float)
    if cov.shape != (phi.size, phi.size):
        raise AnalysisError(f"phi_cov must have shape ({phi.size}, {phi.size}); "
                            f"got {cov.shape}")
    z = float(stats.norm.ppf(0.5 + level / 2))
    lam = relative_gain_array(phi)
    jac = rga_jacobian(phi)
    se_phi = np.sqrt(np.clip(np.diag(cov), 0, None)).reshape(phi.shape)
    se_lam = np.sqrt(np.clip(np.diag(jac @ cov @ jac.T), 0, None)).reshape(phi.shape)
    return GainIntervals("delta", level, se_phi, phi - z * se_phi, phi + z * se_phi,
                         se_lam, lam - z * se_lam, lam + z * se_lam)


def bootstrap_static_gains(fits: Sequence[Any], inputs: Sequence[str], n: int,
                           rng: np.random.Generator) -> np.ndarray:
    """Residual-bootstrap replicates of ``Phi``, shape (n, n_outputs, n_inputs).

    Each replicate refits every output (``fits``, one :class:`gtawid.fit.OutputFit` per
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
    if int(n) != n or n < 1:
        raise AnalysisError(f"bootstrap must be an int >= 1, got {n!r}")
    out = np.empty((int(n), len(fits), len(inputs)))
    for i, fit in enumerate(fits):
        sel = gain_selector(fit.param_names, inputs)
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
    return out


def bootstrap_intervals(replicates: np.ndarray, recommended: Pairing,
                        level: float = 0.95) -> GainIntervals:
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
    level = _check_level(level)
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


# --------------------------------------------------------------------------- results

def json_float(x: float | None) -> float | None:
    """``x`` as a JSON number; None for None, NaN and infinities (JSON has none)."""
    return None if x is None or not math.isfinite(x) else float(x)


def _json_array(a: np.ndarray | None) -> list | None:
    if a is None:
        return None
    return [[json_float(v) for v in row] for row in np.asarray(a, dtype=float)]


@dataclass(frozen=True, eq=False)
class RGAResult:
    """Static gains, relative gains and the pairing of one model.

    Attributes
    ----------
    name : str
        Model name (an experiment, ``"general"``, or ``"phi"`` for a given matrix).
    inputs, outputs : tuple of str
        Column and row labels.
    static_gain : ndarray, shape (n_outputs, n_inputs)
        ``Phi`` in output units per input unit (pixel/A, pixel/mm).
    static_gain_normalized : ndarray or None
        ``phi_ij * input_scale_j / output_scale_i`` (dimensionless); None when an output
        scale is unknown.
    input_scale, output_scale : tuple of float or None
        The scales used: half the permitted input range (A, mm); each output's residual
        standard deviation (pixel).
    rga : ndarray
        Relative gain array (dimensionless).
    pseudo_inverse : bool
        ``Phi`` is not square and ``pinv`` was used.
    pairing : dict of str to str
        ``{output: input}`` by Bristol's rule.
    niederlinski : float
        Niederlinski index of the pairing (NaN when not square).
    coupling : float
        Largest absolute relative gain off the pairing.
    condition_number : float
        2-norm condition number of ``Phi`` (in its physical units).
    intervals : tuple of GainIntervals
        Delta-method and/or bootstrap intervals (empty when no covariance was given).
    """

    name: str
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    static_gain: np.ndarray
    static_gain_normalized: np.ndarray | None
    input_scale: tuple[float, ...] | None
    output_scale: tuple[float, ...] | None
    rga: np.ndarray
    pseudo_inverse: bool
    pairing: Mapping[str, str]
    niederlinski: float
    coupling: float
    condition_number: float
    intervals: tuple[GainIntervals, ...] = field(default_factory=tuple)

    def interval(self, method: str) -> GainIntervals | None:
        """The intervals of ``method`` (``"delta"`` or ``"bootstrap"``), if computed."""
        return next((iv for iv in self.intervals if iv.method == method), None)

    def to_dict(self) -> dict[str, Any]:
        scale = lambda s: None if s is None else [json_float(v) for v in s]
        return {
            "name": self.name, "inputs": list(self.inputs), "outputs": list(self.outputs),
            "static_gain": _json_array(self.static_gain),
            "static_gain_normalized": _json_array(self.static_gain_normalized),
            "normalization": {"input_scale": scale(self.input_scale),
                              "output_scale": scale(self.output_scale),
                              "meaning": "phi_ij * input half-range_j / output sigma_i"},
            "rga": _json_array(self.rga), "pseudo_inverse": self.pseudo_inverse,
            "pairing": dict(self.pairing),
            "niederlinski": json_float(self.niederlinski),
            "coupling": json_float(self.coupling),
            "condition_number": json_float(self.condition_number),
            "intervals": {iv.method: iv.to_dict() for iv in self.intervals}}

    def to_frame(self) -> pd.DataFrame:
        """One row per (output, input): gains, relative gains, pairing and intervals."""
        rows = []
        for i, o in enumerate(self.outputs):
            for j, u in enumerate(self.inputs):
                row: dict[str, Any] = {
                    "output": o, "input": u, "static_gain": self.static_gain[i, j],
                    "normalized": (np.nan if self.static_gain_normalized is None
                                   else self.static_gain_normalized[i, j]),
                    "rga": self.rga[i, j], "paired": self.pairing.get(o) == u}
                for iv in self.intervals:
                    tag = "boot" if iv.method == "bootstrap" else iv.method
                    row[f"phi_low_{tag}"] = iv.static_gain_low[i, j]
                    row[f"phi_high_{tag}"] = iv.static_gain_high[i, j]
                    row[f"rga_low_{tag}"] = iv.rga_low[i, j]
                    row[f"rga_high_{tag}"] = iv.rga_high[i, j]
                rows.append(row)
        return pd.DataFrame(rows)

    def summary_row(self) -> dict[str, Any]:
        """One flat row (for :class:`RGATable`): gains, relative gains, pairing, NI."""
        row: dict[str, Any] = {"model": self.name}
        for i, o in enumerate(self.outputs):
            for j, u in enumerate(self.inputs):
                row[f"phi {o}/{u}"] = self.static_gain[i, j]
        for i, o in enumerate(self.outputs):
            for j, u in enumerate(self.inputs):
                row[f"lambda {o}/{u}"] = self.rga[i, j]
        row["pairing"] = pairing_text(self.pairing)
        row["niederlinski"] = self.niederlinski
        row["coupling"] = self.coupling
        boot = self.interval("bootstrap")
        if boot is not None:
            row["p_pairing"] = boot.pairing_probability
        return row

    def summary(self, fmt: str = "text") -> str:
        """The table (:func:`gtawid.tables.render`) followed by the pairing verdict."""
        text = render(self.to_frame(), fmt)
        if fmt == "csv":
            return text
        lines = [f"model: {self.name}",
                 f"pairing: {pairing_text(self.pairing)}",
                 f"Niederlinski index: {self.niederlinski:.4g}",
                 f"coupling (largest off-pairing relative gain): {self.coupling:.4g}",
                 f"condition number of Phi: {self.condition_number:.4g}"]
        if self.pseudo_inverse:
            lines.append("Phi is not square: relative gains use the pseudo-inverse")
        for iv in self.intervals:
            lines.append(f"{iv.method} intervals at level {iv.level:g}"
                         + (f"; pairing reproduced in {iv.pairing_probability:.1%} of "
                            f"{iv.n_replicates} replicates ({iv.n_singular} singular)"
                            if iv.method == "bootstrap" else
                            " (assumes the outputs independent: block-diagonal gain "
                            "covariance)"))
        sep = "\n\n" if fmt == "md" else "\n"
        return text + sep + ("  \n" if fmt == "md" else "\n").join(lines) + "\n"


def pairing_text(p: Mapping[str, str]) -> str:
    """``"current->depression, arc_length->width"`` (input -> output)."""
    return ", ".join(f"{u}->{o}" for o, u in p.items())


@dataclass(frozen=True, eq=False)
class RGATable:
    """:class:`RGAResult` of several models (``--model all``)."""

    results: tuple[RGAResult, ...]

    def to_dict(self) -> dict[str, Any]:
        return {"models": [r.to_dict() for r in self.results]}

    def to_frame(self) -> pd.DataFrame:
        """One row per model: how gains, relative gains and the pairing vary."""
        return pd.DataFrame([r.summary_row() for r in self.results])

    def summary(self, fmt: str = "text") -> str:
        """The one-row-per-model table (:func:`gtawid.tables.render`)."""
        return render(self.to_frame(), fmt)


# --------------------------------------------------------------------------- entry points

def analyze_gains(phi: np.ndarray, *, name: str = "phi",
                  inputs: Sequence[str] = INPUTS, outputs: Sequence[str] = OUTPUTS,
                  input_scale: Sequence[float] | None = None,
                  output_scale: Sequence[float] | None = None,
                  phi_cov: np.ndarray | None = None,
                  replicates: np.ndarray | None = None,
                  level: float = 0.95) -> RGAResult:
    """Relative gains, pairing and (optional) intervals of a static gain matrix.

    Parameters
    ----------
    phi : ndarray, shape (n_outputs, n_inputs)
        Static gains (pixel/A, pixel/mm).
    name : str
        Label of the result.
    inputs, outputs : sequence of str
        Labels of the columns and rows.
    input_scale, output_scale : sequence of float, optional
        For :func:`normalized_gain`; the normalized gains are None without both.
    phi_cov : ndarray, optional
        Covariance of ``phi.ravel()``: adds delta-method intervals.
    replicates : ndarray, optional
        Bootstrap replicates of ``phi``: adds percentile intervals.
    level : float
        Confidence level, default 0.95.

    Examples
    --------
    >>> r = analyze_gains(np.array([[0.0984, -0.3845], [0.4060, 4.17]]))
    >>> r.pairing, round(r.coupling, 2)
    ({'depression': 'current', 'width': 'arc_length'}, 0.28)
    """
    phi = _as_matrix(phi, "phi")
    inputs, outputs = tuple(inputs), tuple(outputs)
    if phi.shape != (len(outputs), len(inputs)):
        raise AnalysisError(f"phi must have shape ({len(outputs)}, {len(inputs)}) for "
                            f"outputs {list(outputs)} and inputs {list(inputs)}; "
                            f"got {phi.shape}")
    lam = relative_gain_array(phi)
    best = pairing(lam, phi)
    if not best.all_positive:
        warnings.warn(f"model {name}: no pairing has all relative gains positive",
                      GtawidWarning, stacklevel=2)
    if best.niederlinski < 0:
        warnings.warn(f"model {name}: Niederlinski index {best.niederlinski:.3g} < 0: "
                      "the paired loops cannot be stable with integral action",
                      GtawidWarning, stacklevel=2)
    normalized = (None if input_scale is None or output_scale is None
                  else normalized_gain(phi, input_scale, output_scale))
    intervals = []
    if phi_cov is not None:
        intervals.append(delta_intervals(phi, phi_cov, level))
    if replicates is not None:
        intervals.append(bootstrap_intervals(replicates, best, level))
    return RGAResult(
        name=name, inputs=inputs, outputs=outputs, static_gain=phi,
        static_gain_normalized=normalized,
        input_scale=None if input_scale is None else tuple(map(float, input_scale)),
        output_scale=None if output_scale is None else tuple(map(float, output_scale)),
        rga=lam, pseudo_inverse=phi.shape[0] != phi.shape[1],
        pairing={outputs[i]: inputs[j] for i, j in best.assignment},
        niederlinski=best.niederlinski, coupling=best.coupling,
        condition_number=float(np.linalg.cond(phi)), intervals=tuple(intervals))


def parse_phi(text: str) -> np.ndarray:
    """Parse ``"a,b;c,d"`` (rows separated by ``;``) into a matrix.

    Examples
    --------
    >>> parse_phi("0.0984,-0.3845;0.4060,4.17").tolist()
    [[0.0984, -0.3845], [0.406, 4.17]]
    """
    try:
        rows = [[float(v) for v in row.split(",")] for row in text.strip().split(";")]
    except ValueError:
        rows = []
    if not rows or len({len(r) for r in rows}) != 1 or not np.all(np.isfinite(rows)):
        raise AnalysisError(f"--phi must be rows of equally many numbers like "
                            f"'0.0984,-0.3845;0.4060,4.17'; got {text!r}")
    return np.array(rows)


def read_parameter_covariances(path: str | os.PathLike
                               ) -> dict[str, dict[str, tuple[tuple[str, ...], np.ndarray]]]:
    """The ``parameters`` and ``covariance`` of every output model in a models.json.

    Returns
    -------
    dict
        ``{model: {output: (parameter names, covariance (p, p))}}``; outputs without
        both keys are left out.

    Raises
    ------
    DataFileError
        The file is not JSON, ``parameters`` is not a list of names, or ``covariance``
        is not a square matrix of finite numbers matching them (the message names the
        key path). Other malformed parts are left to :meth:`ModelSet.load`.
    """
    try:
        raw = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise DataFileError(f"{path}: cannot be read as JSON ({e})") from None
    out: dict[str, dict[str, tuple[tuple[str, ...], np.ndarray]]] = {}
    models = raw.get("models") if isinstance(raw, dict) else None
    for mname, m in (models.items() if isinstance(models, dict) else ()):
        outputs = m.get("outputs") if isinstance(m, dict) else None
        for oname, o in (outputs.items() if isinstance(outputs, dict) else ()):
            if not isinstance(o, dict) or "parameters" not in o or "covariance" not in o:
                continue
            where = f"{path}: models.{mname}.outputs.{oname}"
            out.setdefault(mname, {})[oname] = _parameter_covariance(o, where)
    return out


def _parameter_covariance(entry: Mapping[str, Any], where: str
                          ) -> tuple[tuple[str, ...], np.ndarray]:
    """Check one output's raw ``parameters`` and ``covariance`` (JSON values)."""
    names = entry["parameters"]
    if not isinstance(names, list) or not all(isinstance(p, str) for p in names):
        raise DataFileError(f"{where}.parameters: expected a list of parameter names, "
                            f"got {_describe(names)}")
    p, rows = len(names), entry["covariance"]
    if (not isinstance(rows, list) or len(rows) != p
            or not all(isinstance(r, list) and len(r) == p for r in rows)):
        raise DataFileError(f"{where}.covariance: expected a {p}x{p} matrix (a list of {p}"
                            f" lists of {p} numbers) matching 'parameters', got "
                            f"{_describe(rows)}")
    for i, row in enumerate(rows):
        for j, v in enumerate(row):
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise DataFileError(f"{where}.covariance[{i}][{j}]: expected a number, "
                                    f"got {_describe(v)}")
    cov = np.array(rows, dtype=float).reshape(p, p)
    bad = np.argwhere(~np.isfinite(cov))
    if bad.size:
        i, j = bad[0]
        raise DataFileError(f"{where}.covariance: values must be finite, got {cov[i, j]} "
                            f"at [{i}][{j}]")
    return tuple(names), cov


def _describe(value: Any) -> str:
    """A short text of a JSON value for an error message."""
    if isinstance(value, list) and value and all(isinstance(r, list) for r in value):
        lengths = ", ".join(map(str, sorted({len(r) for r in value})))
        return f"{len(value)} rows of length {lengths}"
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _check_parameters(names: Sequence[str], model: MAModel, output: str,
                      where: str) -> None:
    ch = model.outputs[output].channels
    for u in model.inputs:
        n = sum(p.startswith(f"{u}[") for p in names)
        if n != ch[u].order:
            raise DataFileError(f"{where}: parameters name {n} coefficients of {u!r}, "
                                f"the channel has order {ch[u].order}")


# --------------------------------------------------------------------------- from files

def input_half_ranges() -> dict[str, float]:
    """Half of each input's permitted range (A, mm), from the paper's TOML.

    Examples
    --------
    >>> input_half_ranges()
    {'current': 15.0, 'arc_length': 2.0}
    """
    return {u: (hi - lo) / 2 for u, (lo, hi) in load_paper().permitted_range.items()}


def select_models(models: ModelSet, name: str) -> list[str]:
    """The model names ``--model name`` selects (``"all"``: every model, in file order)."""
    if name == "all":
        return list(models.models)
    if name not in models.models:
        raise AnalysisError(f"--model {name!r} is not in the models file; have "
                            f"{', '.join(list(models.models) + ['all'])}")
    return [name]


def _offsets(model: MAModel, output: str,
             names: Sequence[str] | None) -> tuple[str, dict[str, float] | None]:
    """How ``output`` was fitted: joint intercepts, given per-experiment bases, or none."""
    om = model.outputs[output]
    if names is None or any(p.startswith("b0") for p in names):
        return "joint", None
    if isinstance(om.intercept, Mapping):
        return "individual", {k: float(v) for k, v in om.intercept.items()}
    if om.intercept != 0:
        return "individual", {e: float(om.intercept) for e in model.experiments}
    return "none", None


def refit_outputs(model: MAModel, name: str, experiments: Sequence[Any],
                  parameters: Mapping[str, tuple[tuple[str, ...], np.ndarray]] | None = None
                  ) -> list[Any]:
    """Refit every output of ``model`` on its fixed structure (for the bootstrap).

    The experiments are those the model names (``model.experiments``; for an individual
    model without them, the experiment called ``name``). The intercept handling follows
    the stored parameter names; the scored sample is the one that gives the model's
    ``n_samples`` (a search may have used a longer common lag). A refit whose static
    gains differ from the model's by more than 1e-6 (relative) is warned about: the data
    are then not the ones the model was fitted on.

    Returns
    -------
    list of gtawid.fit.OutputFit
        In output order.
    """
    exps = model_experiments(model, name, experiments)
    fits = []
    for output, om in model.outputs.items():
        structure = {u: (c.delay, c.order) for u, c in om.channels.items()}
        offsets, base = _offsets(model, output, (parameters or {}).get(output, (None,))[0])
        max_lag = max(d + m for d, m in structure.values())
        if om.n_samples is not None:
            for lag in range(max_lag, max(e.n for e in exps)):
                if sum(scored_rows(e, output, lag).size for e in exps) <= om.n_samples:
                    max_lag = lag
                    break
        fit = fit_output(exps, output, structure, offsets=offsets, base=base,
                         max_lag=max_lag)
        gain = np.array([c.static_gain for c in fit.model.channels.values()])
        want = np.array([c.static_gain for c in om.channels.values()])
        if not np.allclose(gain, want, rtol=1e-6, atol=1e-9 * np.max(np.abs(want))):
            warnings.warn(f"model {name!r}, {output}: refitting on the store gives static "
                          f"gains {np.round(gain, 4).tolist()}, the model has "
                          f"{np.round(want, 4).tolist()}; is this the store it was "
                          "fitted on?", GtawidWarning, stacklevel=2)
        fits.append(fit)
    return fits


def validate_fraction(models: ModelSet, where: str | os.PathLike) -> float | None:
    """The held-out fraction ``settings.validate`` of ``gtawid fit --validate`` (or None).

    Raises
    ------
    DataFileError
        It is neither null nor a number in (0, 1).
    """
    settings = models.extra.get("settings")
    value = settings.get("validate") if isinstance(settings, Mapping) else None
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < 1:
        raise DataFileError(f"{where}: settings.validate: expected null or a fraction in "
                            f"(0, 1), got {value!r}")
    return float(value)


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


def analyze_model(model: MAModel, name: str, *,
                  parameters: Mapping[str, tuple[tuple[str, ...], np.ndarray]] | None = None,
                  fits: Sequence[Any] | None = None, bootstrap: int = 0,
                  rng: np.random.Generator | None = None, level: float = 0.95,
                  input_scale: Mapping[str, float] | None = None) -> RGAResult:
    """Static gains, relative gains, pairing and intervals of one fitted model.

    Parameters
    ----------
    model : MAModel
        The model.
    name : str
        Its name in the models file.
    parameters : mapping, optional
        ``{output: (parameter names, covariance)}`` (from :func:`read_parameter_covariances`)
        for delta-method intervals; every output needs one.
    fits : sequence of OutputFit, optional
        Refits of every output (:func:`refit_outputs`), needed for ``bootstrap``.
    bootstrap : int
        Residual-bootstrap replicates (0: none).
    rng : numpy.random.Generator, optional
        Random source of the bootstrap (required when ``bootstrap`` > 0).
    level : float
        Confidence level, default 0.95.
    input_scale : mapping of str to float, optional
        Half range of each input (A, mm) for the normalized gains.
    """
    outputs, inputs = model.output_names, model.inputs
    phi = static_gain(model)
    sigmas = [model.outputs[o].sigma for o in outputs]
    output_scale = None if any(s is None or s <= 0 for s in sigmas) else sigmas
    scale = (None if input_scale is None or any(u not in input_scale for u in inputs)
             else [input_scale[u] for u in inputs])
    phi_cov = None
    if parameters and all(o in parameters for o in outputs):
        for o in outputs:
            _check_parameters(parameters[o][0], model, o, f"model {name!r}, {o}")
        phi_cov = gain_covariance([gain_selector(parameters[o][0], inputs) for o in outputs],
                                  [parameters[o][1] for o in outputs])
    replicates = None
    if bootstrap:
        if fits is None or rng is None:
            raise AnalysisError("bootstrap needs the refitted outputs and a random "
                                "generator (--store STORE.h5 and --seed)")
        replicates = bootstrap_static_gains(fits, inputs, bootstrap, rng)
    return analyze_gains(phi, name=name, inputs=inputs, outputs=outputs,
                         input_scale=scale, output_scale=output_scale, phi_cov=phi_cov,
                         replicates=replicates, level=level)


def run_rga(models: str | os.PathLike | None = None, *, model: str = "general",
            phi: str | None = None, level: float = 0.95, bootstrap: int = 0,
            seed: int = 0, store: str | os.PathLike | None = None
            ) -> RGAResult | RGATable:
    """The ``gtawid rga`` computation: gains, relative gains, pairing and intervals.

    Parameters
    ----------
    models : path-like, optional
        A ``models.json`` (``gtawid.models/1``); not needed with ``phi``.
    model : str
        ``"general"``, an experiment's name, or ``"all"`` (one row per model).
    phi : str, optional
        A static gain matrix ``"a,b;c,d"`` (rows: depression, width; columns: current,
        arc_length) instead of a models file.
    level : float
        Confidence level of the intervals, default 0.95.
    bootstrap : int
        Residual-bootstrap replicates (0: none); needs ``store``.
    seed : int
        Seed (>= 0) of the bootstrap. Each model draws from its own stream
        ``numpy.random.default_rng([seed, *name.encode()])``, so its intervals do not
        depend on which other models are selected.
    store : path-like, optional
        The HDF5 store the models were fitted on. When the models file records
        ``settings.validate = f`` (``gtawid fit --validate``), the refit uses the same
        training part: each experiment's first ``round(n * (1 - f))`` samples.

    Returns
    -------
    RGAResult, or RGATable for ``model="all"``.

    Examples
    --------
    >>> run_rga(phi="0.0984,-0.3845;0.4060,4.17").rga.round(2).tolist()
    [[0.72, 0.28], [0.28, 0.72]]
    """
    level = _check_level(level)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise AnalysisError(f"--seed must be an int >= 0, got {seed!r}")
    scale = input_half_ranges()
    if phi is not None and models is not None:
        raise AnalysisError(f"give a models file ({models}) or --phi, not both")
    if phi is not None:
        mat = parse_phi(phi)
        if mat.shape[1] != len(INPUTS) or mat.shape[0] > len(OUTPUTS):
            raise AnalysisError(f"--phi must have {len(INPUTS)} columns ({', '.join(INPUTS)})"
                                f" and at most {len(OUTPUTS)} rows; got shape {mat.shape}")
        if bootstrap:
            raise AnalysisError("--bootstrap needs a models file and --store, not --phi")
        return analyze_gains(mat, inputs=INPUTS, outputs=OUTPUTS[:mat.shape[0]],
                             input_scale=[scale.get(u, np.nan) for u in INPUTS])
    if models is None:
        raise AnalysisError("give a models file (MODELS.json) or --phi")
    mset = ModelSet.load(models)
    names = select_models(mset, model)
    params = read_parameter_covariances(models)
    if bootstrap and store is None:
        raise AnalysisError("--bootstrap needs --store STORE.h5 with the data the models "
                            "were fitted on")
    experiments = []
    if bootstrap:
        fraction = validate_fraction(mset, models)
        experiments = [_split(e, fraction)[0] for e in read_experiments(store)]
    results = []
    for n in names:
        m = mset.models[n]
        fits = refit_outputs(m, n, experiments, params.get(n)) if bootstrap else None
        rng = np.random.default_rng([int(seed), *n.encode()])
        results.append(analyze_model(m, n, parameters=params.get(n), fits=fits,
                                     bootstrap=bootstrap, rng=rng, level=level,
                                     input_scale=scale))
    return RGATable(tuple(results)) if model == "all" else results[0]
