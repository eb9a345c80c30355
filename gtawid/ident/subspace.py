"""The ``subspace`` model class: one common denominator per output, its poles from a
subspace estimate, the whole model refined by free-run prediction error.

The model of one output (the state-space model of the inputs to that output, written
as transfer functions over its characteristic polynomial)::

    y(k) = level + sum_c q^-d_c B_c(q) / A(q) u_c(k) + e(k)

with ``A(q) = 1 + a_1 q^-1 + .. + a_n q^-n`` shared by every input (``n`` the number of
states), ``B_c(q) = sum_{j=1..n} b_cj q^-j`` and ``d_c`` the channel's delay, taken from
the ARX search as the ``oe`` class takes its windows (:func:`subspace_from_arx`). It is
what MATLAB's ``ssest`` does for one output: a subspace estimate, then the prediction
error of the output-error form (the noise is not modelled):

1. **Poles.** PO-MOESP (Verhaegen 1994, Automatica 30, 61; the past inputs and outputs
   as instruments): the block Hankel matrices of the delayed inputs (``BLOCK_ROWS``
   past and future block rows) and of the output, the LQ factorisation of
   ``[U_f; U_p; Y_p; Y_f]``, the SVD of the future outputs' part projected on the past
   (``L_32``); for each order ``n`` the extended observability matrix ``U_n S_n^1/2``
   and ``A`` from its shift invariance, its eigenvalues the poles (one outside the unit
   circle reflected to ``1 / conj(p)``).
   With several outputs in the records, the same estimate of all of them (the
   undelayed inputs, every output measured) gives a second candidate per order: the
   poles a multi-output state-space model shares, which the other outputs help to find.
2. **Order.** For each candidate (``n = 1 .. MAX_STATES``, own and shared poles), the
   numerators and levels given its poles by least squares (the inputs filtered by
   ``1 / A``: the free-run errors are linear in ``B`` given ``A``), and the candidate of
   the least BIC ``N ln(RSS / N) + k ln N`` (``k = n + n n_inputs`` plus the levels) of
   their free-run errors on the fitted rows (``SubspaceFit.at_edge``: the order chosen
   is the largest considered; the orders are not widened, doubling them lowered the
   held-out fit of the DaISy evaporator's product temperature from 75.5 to 70.0 %).
3. **Refinement.** Levenberg-Marquardt on all parameters (``a``, ``b``, the levels) of
   the free-run errors, the Jacobian analytic (``dx / db_cj`` the filtered input
   lagged, ``dx / da_i = -x(k - i) / A``); a refined model with a pole of magnitude >= 1
   is not kept (the start is). A candidate whose ``A(q)`` has a root outside the unit
   circle or ``A(1) = 0`` to rounding (many poles near 1, as a multi-output estimate
   repeats them) is not one.

The model is recorded in the ARX form of :mod:`gtawid.core.model`: ``ar = -a``, the
channels ``(d_c, n, b_c)`` and the intercept ``b0 = level A(1)``, so every command
that reads an ARX model reads it, as for ``oe`` (:mod:`gtawid.ident.oe`). This module
owns the subspace poles (:func:`moesp_poles`), the fit (:func:`fit_subspace`) and the
class's fit from an ARX fit (:func:`subspace_from_arx`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from gtawid import defaults
from gtawid.core.experiment import Experiment
from gtawid.core.model import Channel, OutputModel
from gtawid.errors import SearchError
from gtawid.ident.fit import OutputFit
from gtawid.ident.oe import FTOL, MAX_NFEV, FreeRunTargets, rows_of_fit, shifted

MODEL_CLASS = "subspace"
"""The name of the class in ``models.json`` (``model_class``) and ``gtawid fit``."""

MAX_STATES = 10
"""The largest number of states (the order ``n`` of ``A``) the order choice considers
(the record may hold fewer: ``n < s``, the horizon)."""

OWN, JOINT = "output", "outputs"
"""The candidate poles of an output's fit: from its own subspace estimate, and (records
of several outputs) from the estimate of them all, a multi-output model's."""

BLOCK_ROWS = 15
"""The past and future horizon of the block Hankel matrices (samples; at least
``MAX_STATES + 1``, fewer on a short record)."""


def _delayed(u: np.ndarray, delays: Sequence[int]) -> np.ndarray:
    """Each input row shifted by its delay (zeros before the record)."""
    return np.stack([shifted(row, d, 1)[:, 0] for row, d in zip(u, delays)])


def _usable(den: np.ndarray) -> bool:
    """Whether ``A(q)`` makes a model every reader can use: its roots inside the unit
    circle (clustered poles near 1 may move outside in the polynomial) and ``A(1)``
    not zero to rounding (:meth:`OutputModel.integrates`: many poles near 1 make it
    vanish, a model without a steady state)."""
    model = OutputModel({}, ar=tuple(-np.asarray(den[1:])))
    return model.pole_radius() < 1.0 and not model.integrates()


def _hankel(x: np.ndarray, first: int, rows: int, starts: np.ndarray) -> np.ndarray:
    """The block Hankel rows ``x(j + first + i)``, ``i = 0 .. rows - 1``, for each column
    start ``j`` of ``starts``: shape ``(rows * x.shape[0], len(starts))``."""
    return np.concatenate([x[:, starts + first + i] for i in range(rows)], axis=0)


def moesp_poles(records: Sequence[tuple[np.ndarray, np.ndarray]], orders: Sequence[int],
                block_rows: int = BLOCK_ROWS) -> dict[int, np.ndarray]:
    """The poles of the PO-MOESP estimate of each order (module docstring, step 1).

    Parameters
    ----------
    records : sequence of (ndarray, ndarray)
        Per recording, the (delayed) inputs, shape ``(n_inputs, N)``, and the outputs,
        shape ``(N,)`` or ``(n_outputs, N)``, NaN where unmeasured (a window with any
        output unmeasured is left out); each recording's output levels are a constant
        input of its own (projected out with the future inputs).
    orders : sequence of int
        The orders ``n`` wanted (each < ``block_rows``).
    block_rows : int
        The horizon ``s``.

    Returns
    -------
    dict of int to ndarray of complex
        ``{n: the n poles}``, each inside or on the unit circle (reflected).

    Raises
    ------
    SearchError
        Fewer Hankel columns (windows of ``2 s`` measured samples) than rows.
    """
    s = block_rows
    blocks, m = [], records[0][0].shape[0]
    n_out = np.atleast_2d(records[0][1]).shape[0]
    for u, y in records:
        y = np.atleast_2d(y)
        ok = np.all(np.isfinite(y), axis=0)
        n_win = y.shape[1] - 2 * s + 1
        if n_win <= 0:
            continue
        bad = np.convolve(~ok, np.ones(2 * s), "valid") > 0     # a window with a gap
        starts = np.flatnonzero(~bad[:n_win])
        if not starts.size:
            continue
        yy = np.nan_to_num(y)
        blocks.append(np.concatenate([_hankel(u, s, s, starts), _hankel(u, 0, s, starts),
                                      _hankel(yy, 0, s, starts), _hankel(yy, s, s, starts)]))
    if not blocks:
        raise SearchError(f"no window of {2 * s} measured samples for the subspace "
                          "estimate")
    # each recording's level: a constant input (one indicator row) among the future
    # inputs, so that it is projected out exactly (centring would leave a transient)
    levels = np.zeros((len(blocks), sum(b.shape[1] for b in blocks)))
    at = 0
    for r, b in enumerate(blocks):
        levels[r, at:at + b.shape[1]] = 1.0
        at += b.shape[1]
    h = np.concatenate(blocks, axis=1)
    h = np.concatenate([h[:s * m], levels, h[s * m:]])
    if h.shape[1] < h.shape[0]:
        raise SearchError(f"the subspace estimate needs more windows of {2 * s} samples "
                          f"than its {h.shape[0]} Hankel rows; the record gives "
                          f"{h.shape[1]}")
    r = np.linalg.qr(h.T, mode="r")            # H = L Q', L = R'
    low = r.T
    uf, wp = s * m + len(blocks), s * (m + n_out)
    l32 = low[uf + wp:, uf:uf + wp]
    left, sv, _ = np.linalg.svd(l32)
    poles = {}
    for n in orders:
        gamma = left[:, :n] * np.sqrt(sv[:n])
        a = np.linalg.lstsq(gamma[:-n_out], gamma[n_out:], rcond=None)[0]
        p = np.linalg.eigvals(a)
        big = np.abs(p) >= 1.0
        p[big] = 1.0 / np.conj(p[big])
        poles[n] = p
    return poles


@dataclass(frozen=True, eq=False)
class SubspaceFit:
    """A subspace-class fit of one output.

    Attributes
    ----------
    fit : OutputFit
        The record in the ARX form (module docstring), what models.json keeps.
    states : int
        The order ``n`` chosen (BIC, module docstring step 2).
    poles_from : {"output", "outputs"}
        Whose subspace estimate gave the starting poles: the output's own (``OWN``),
        or that of every output of the records (``JOINT``: the poles a multi-output
        state-space model shares).
    bic : dict of (str, int) to float
        ``{(poles_from, n): BIC}`` of the least-squares model on each candidate's poles
        (the candidates whose ``A(q)`` is stable, with a steady state).
    refined : bool
        Whether the prediction-error refinement was kept (False: it left the unit
        circle or did not lower the errors; the start is recorded).
    max_states : int
        The largest order considered (``max_states`` asked, or fewer: what the record
        holds).
    at_edge : bool
        Whether the order chosen is that largest.
    """

    fit: OutputFit
    states: int
    poles_from: str
    bic: dict[tuple[str, int], float]
    refined: bool
    max_states: int = MAX_STATES
    at_edge: bool = False

    def to_dict(self) -> dict:
        """The ``subspace`` entry of an output in models.json: ``states``,
        ``poles_from``, ``max_states``, ``at_edge``, ``refined``."""
        return {"states": self.states, "poles_from": self.poles_from,
                "max_states": self.max_states, "at_edge": bool(self.at_edge),
                "refined": bool(self.refined)}


def fit_subspace(experiments: Sequence[Experiment], output: str,
                 delays: Mapping[str, int], rows: Mapping[str, np.ndarray], *,
                 offsets: str = defaults.FIT_OFFSETS,
                 base: Mapping[str, float] | None = None,
                 max_states: int = MAX_STATES, criterion: str | None = None
                 ) -> SubspaceFit:
    """Fit the subspace-class model (module docstring) of ``output`` on ``rows``.

    Parameters
    ----------
    experiments : sequence of Experiment
        The recordings (each simulated from its first sample, from rest).
    output : str
    delays : mapping of str to int
        ``{input: d_c}`` (samples, >= -1: -1 a same-sample term), every input of the
        experiments.
    rows : mapping of str to ndarray of int
        Per experiment name, the samples whose free-run error is minimised.
    offsets : {"joint", "individual", "none"}
        As :func:`gtawid.ident.oe.fit_oe`.
    max_states : int
        The largest order considered.
    criterion : str, optional
        Recorded in the model.

    Raises
    ------
    SearchError
        Too short a record for the subspace estimate or for the parameters, an
        unmeasured output among ``rows``, or no order whose fit is of full rank.
    """
    from scipy.optimize import least_squares
    from scipy.signal import lfilter

    inputs = experiments[0].input_names
    dl = [int(delays[i]) for i in inputs]
    t = FreeRunTargets.of(experiments, output, rows, offsets, base)
    recs, idx, y, group, n_lev = t.recs, t.idx, t.y, t.group, t.n_lev
    m, n_rows = len(inputs), len(y)
    total = sum(len(r[1]) for r in recs)     # H has 2 s (m + 1) rows: fewer than its columns
    s_bound = max(2, total // (2 * (m + 2)) - 1)
    # the horizon s is lowered while the record's runs of consecutive measured samples
    # give too few windows of 2 s (unmeasured outputs, a gap), down to 3
    s = min(max(BLOCK_ROWS, max_states + 5), s_bound)
    while True:
        orders = [n for n in range(1, max_states + 1)
                  if n < s and n_lev + n * (m + 1) < n_rows]
        if not orders:
            raise SearchError(f"{output}: {n_rows} samples cannot fit a subspace model")
        # a same-sample channel (delay -1) enters the subspace step undelayed, as a
        # direct feedthrough (the Hankel matrices' future inputs hold it)
        try:
            own = moesp_poles([(_delayed(u, [max(d, 0) for d in dl]), yk)
                               for u, yk in recs], orders, s)
            break
        except SearchError as e:
            if s <= 3:
                raise SearchError(
                    f"{output}: too few runs of consecutive measured samples for the "
                    f"subspace class ({e}): give a longer record, one with fewer gaps, "
                    "or another --model-class") from None
            s -= 1
    cands = {(OWN, n): p for n, p in own.items()}
    if len(experiments[0].output_names) > 1:     # the poles every output shares
        joint = [(e.input_deviations(), np.where(e.measured, e.outputs, np.nan))
                 for e in experiments]
        try:
            cands.update({(JOINT, n): p for n, p in moesp_poles(joint, orders, s).items()})
        except SearchError:                 # too few windows with every output measured
            pass
    levels = np.eye(n_lev)[group] if n_lev else np.zeros((n_rows, 0))

    def design(den: np.ndarray, n: int) -> np.ndarray:
        """The levels' and numerators' regressors given ``A`` (the inputs filtered by
        1 / A, lagged): the free-run errors' Jacobian in ``(levels, b)``."""
        return np.hstack([levels, np.vstack([
            np.hstack([shifted(lfilter([1.0], den, u[c]), d + 1, n)
                       for c, d in enumerate(dl)])[k] for (u, _), k in zip(recs, idx)])])

    def unpack(theta: np.ndarray, n: int):
        den = np.r_[1.0, theta[n_lev:n_lev + n]]
        b = [theta[n_lev + n + c * n: n_lev + n + (c + 1) * n] for c in range(m)]
        return den, b

    def simulate(theta: np.ndarray, n: int) -> list[np.ndarray]:
        den, b = unpack(theta, n)
        return [sum(lfilter(np.r_[np.zeros(d + 1), bc], den, u[c])
                    for c, (d, bc) in enumerate(zip(dl, b))) for u, _ in recs]

    def residual(theta: np.ndarray, n: int) -> np.ndarray:
        sim = np.concatenate([x[k] for x, k in zip(simulate(theta, n), idx)])
        return sim + (theta[:n_lev][group] if n_lev else 0.0) - y

    def jacobian(theta: np.ndarray, n: int) -> np.ndarray:
        """``(levels, a, b)``: ``dx/da_i = -x(k - i) / A``, the rest :func:`design`'s."""
        den, _ = unpack(theta, n)
        da = np.vstack([-shifted(lfilter([1.0], den, x), 1, n)[k]
                        for x, k in zip(simulate(theta, n), idx)])
        rest = design(den, n)
        return np.hstack([rest[:, :n_lev], da, rest[:, n_lev:]])

    starts, bic = {}, {}                # step 2: each usable candidate's start and BIC
    for (src, n), poles in cands.items():
        den = np.real(np.poly(poles))
        if not _usable(den):
            continue
        x = design(den, n)
        coef = np.linalg.lstsq(x, y, rcond=None)[0]
        rss = float(np.sum((y - x @ coef) ** 2))
        k = n_lev + n * (m + 1)
        bic[src, n] = n_rows * np.log(max(rss, 1e-300) / n_rows) + k * np.log(n_rows)
        starts[src, n] = np.r_[coef[:n_lev], den[1:], coef[n_lev:]]
    last = SearchError(f"{output}: no subspace estimate of order 1..{max(orders)} is "
                       "stable")
    for src, n in sorted(bic, key=lambda c: (bic[c], c[1], c[0] != OWN)):
        start = starts[src, n]
        res = least_squares(lambda th: residual(th, n), start, jac=lambda th: jacobian(th, n),
                            method="lm", x_scale="jac", ftol=FTOL, max_nfev=MAX_NFEV)
        theta, refined = res.x, True
        if (not _usable(np.r_[1.0, theta[n_lev:n_lev + n]])
                or 2 * res.cost > np.sum(residual(start, n) ** 2)):
            theta, refined = start, False

        def to_arx(th, n=n):
            den, b = unpack(th, n)
            return tuple(-den[1:]), [Channel(d, n, tuple(bc)) for d, bc in zip(dl, b)]

        try:
            fit, _ = t.record(theta, jacobian(theta, n), -residual(theta, n), inputs,
                              {i: (d, n) for i, d in zip(inputs, dl)}, to_arx, criterion,
                              "subspace")
        except SearchError as e:            # a pole cancelled by a zero: the next order
            last = e
            continue
        return SubspaceFit(fit, n, src, {c: float(v) for c, v in bic.items()}, refined,
                           max(orders), n == max(orders))
    raise last


def subspace_from_arx(experiments: Sequence[Experiment], arx: OutputFit, *,
                      offsets: str = defaults.FIT_OFFSETS,
                      base: Mapping[str, float] | None = None) -> SubspaceFit:
    """The subspace-class fit (:func:`fit_subspace`) of the output of an ARX fit
    ``arx``, on its samples and its channels' delays."""
    rows = rows_of_fit(arx)
    delays = {u: int(d) for u, (d, _) in arx.structure.items()}
    return fit_subspace([e for e in experiments if e.name in rows], arx.output, delays,
                        rows, offsets=offsets, base=base, criterion=arx.model.criterion)

