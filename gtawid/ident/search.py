"""The exhaustive delay/order search, scored from shared factorizations.

For one output and a grid ``d in [0, max_delay]``, ``M in [1, max_order]`` per input
channel, every structure (one window of lags ``d+1 .. d+M`` per channel) is scored on the
same samples: those ``k`` at which the longest lag of the grid, ``L = max_delay +
max_order``, exists and the output is measured. No regression is run per candidate.

How the residual sums of squares (RSS) are obtained, for two channels ``u1, u2``::

    A = [ u1(k-1) .. u1(k-L) | u2(k-1) .. u2(k-L) | y(k) ]     (N x (2L+1), centred per
                                                                 experiment for intercepts)
    G = A' A                                    one Gram matrix, columns scaled to unit norm

    for every delay d1 of u1:  C C' = G[w, w] for u1's lags w = d1+1 .. d1+max_order,
        V = C^-1 G[w, r]        (r = u2's lags, y): partialling u1's window (d1, M1) out
                                of G leaves G[r, r] - V[:M1]' V[:M1], nested in M1
    for every delay d2 of u2:  R R' = G[b, b] for b = [d2+1 .. d2+max_order, y]
    for every pair (d1, d2), all at once, M1 = 1 .. max_order:
        R <- R downdated by V[M1-1, b]             (rank one, O(max_order^2): the factor
                                                    of u2's block with (d1, M1) partialled out)
        RSS(d1, M1, d2, M2) = S_yy(d1, M1) - sum_{j<=M2} R[y, j]^2     for all M2 at once

The downdates run column by column of the factor with every M1 and every (d1, d2) pair at
once (:func:`_sweep`: per column a few whole-array operations and a running sum over M1,
which also gives the column's pivots), so a whole output is about 30 max_order vectorized
steps over the 676 (d1, d2) pairs of the default grid instead of a factorization per (d1,
M1, d2). Everything but y's entries depends on the lag columns alone and is kept per thread
for the next output with the same inputs (:data:`_LOCAL`). One channel: one factor per delay (:func:`_nested_chains`).
More channels recurse: the window of the first channel is partialled out in turn, and the
remaining channels are searched on the Schur complement (:func:`_schur_order`). Intercepts are removed exactly by
centring (one per experiment for pooled ``joint`` offsets) before the Gram matrix is formed.

This module owns the grid (:class:`Grid`), the RSS kernel (:func:`rss_table`), the
tables kept for later searches on the same data (:func:`shared_tables`: the class
choice's MA searches take the ARX searches' ``na = 0`` tables), the search of one output
(:func:`search_output`) and its result (:class:`SearchResult`). The
criteria that choose from the RSS table (aic, bic, the F-test procedure) are
:mod:`gtawid.ident.criteria`.
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import logging
import math
import threading
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.lib.stride_tricks import as_strided, sliding_window_view

from gtawid import defaults
from gtawid.core.regressors import LaggedData
from gtawid.core.validate import check_int
from gtawid.errors import GtawidWarning, SearchError
from gtawid.ident.criteria import (CRITERIA, DEFAULT_CRITERION, choose, f_test, fit_term,
                                   ftest_select, information_criterion,
                                   n_params_table, table_criterion)
from gtawid.ident.fit import OFFSETS, target

# the criteria lived here before ident.criteria; their names still import from here
__all__ = ["CRITERIA", "DEFAULT_CRITERION", "Grid", "SearchResult", "check_data", "centred",
           "check_grid", "choose", "f_test", "ftest_select", "information_criterion",
           "n_offsets", "rss_table", "search_output"]

if TYPE_CHECKING:  # pandas is imported where a frame is built: quick start-up
    import pandas as pd

log = logging.getLogger("gtawid")


@dataclass(frozen=True)
class Grid:
    """The search grid: delays ``0..max_delay`` and orders ``1..max_order`` per channel.

    Parameters
    ----------
    max_delay : int
        Largest delay d (samples), >= 0.
    max_order : int
        Largest order M (samples), >= 1.
    """

    max_delay: int = defaults.MAX_DELAY
    max_order: int = defaults.MAX_ORDER

    def __post_init__(self) -> None:
        object.__setattr__(self, "max_delay",
                           check_int(self.max_delay, "max_delay", 0, whole=True,
                                     error=SearchError))
        object.__setattr__(self, "max_order",
                           check_int(self.max_order, "max_order", 1, whole=True,
                                     error=SearchError))

    @property
    def max_lag(self) -> int:
        """The longest lag of the grid, ``max_delay + max_order`` (samples)."""
        return self.max_delay + self.max_order

    @property
    def n_windows(self) -> int:
        """Candidate (d, M) windows per channel."""
        return (self.max_delay + 1) * self.max_order

    def n_structures(self, n_inputs: int) -> int:
        """Structures scored per output."""
        return self.n_windows ** n_inputs


# ----------------------------------------------------------------------------- RSS table

_SINGULAR = ("the lag columns are singular: an input does not excite enough (constant, "
             "too few level changes, or collinear)")


def _nested_chains(S: np.ndarray, grid: Grid) -> np.ndarray:
    """RSS of one channel's windows on a batch of Gram matrices (or Schur complements).

    ``S`` has shape (B, L+1, L+1): the channel's L lags, then y. Returns
    (B, max_delay+1, max_order): RSS for every start d and every order M, from one Cholesky
    factor of every block ``S[b]`` on rows/columns ``[d .. d+max_order-1, y]`` (its y row
    gives ``RSS(M) = S_yy - sum_{j<=M} R[y, j]^2`` for all M at once).
    """
    F, syy = _block_factors(S, grid)                        # (B, D+1, m+1, m), (B,)
    return syy[:, None, None] - np.cumsum(F[:, :, -1] ** 2, axis=-1)


def _block_factors(S: np.ndarray, grid: Grid) -> tuple[np.ndarray, np.ndarray]:
    """The Cholesky factors of the blocks of :func:`_nested_chains`, with their y rows.

    Returns ``F`` (B, max_delay+1, max_order+1, max_order), rows the block's lags then y,
    and ``S_yy`` (B,).
    """
    L, m, n_d = grid.max_lag, grid.max_order, grid.max_delay + 1
    R = _window_cholesky(_windows(S, n_d, m))                            # (B, D+1, m, m)
    yrow = _lower_solve(R, _windows(S[..., L:], n_d, m, 1))[..., 0]         # (B, D+1, m)
    return np.concatenate([R, yrow[:, :, None, :]], axis=2), S[:, L, L]


def _windows(A: np.ndarray, n_d: int, m: int, cols: int | None = None) -> np.ndarray:
    """Read-only views, no copy, for ``d < n_d`` and ``i, j < m``: ``A[..., d+i, d+j]`` (the
    windows' square blocks on the diagonal), shape ``(..., n_d, m, m)``; or with ``cols``,
    ``A[..., d+i, j]`` for ``j < cols`` (the windows' rows), shape ``(..., n_d, m, cols)``."""
    s0, s1 = A.strides[-2:]
    if cols is None:
        shape, strides = (n_d, m, m), (s0 + s1, s0, s1)
    else:
        shape, strides = (n_d, m, cols), (s0, s0, s1)
    return as_strided(A, A.shape[:-2] + shape, A.strides[:-2] + strides, writeable=False)


def _window_cholesky(blocks: np.ndarray, bordered: bool = False) -> np.ndarray:
    """``np.linalg.cholesky`` of the windows' Gram blocks, refusing singular lag columns
    (with ``bordered``, the blocks of :func:`_bordered_windows`, whose last pivot is not a
    lag's)."""
    try:
        R = np.linalg.cholesky(blocks)
    except np.linalg.LinAlgError:
        raise SearchError(_SINGULAR) from None
    pivots = np.diagonal(R, axis1=-2, axis2=-1)
    if not np.all((pivots[..., :-1] if bordered else pivots) ** 2 > 1e-13):
        raise SearchError(_SINGULAR)
    return R


_BORDER = 1e3
"""y's diagonal entry in :func:`_bordered_windows`' blocks: larger than the squared norm
of any direction of the unit-norm y, so the blocks stay positive definite when y is
explained exactly (the factor's y row does not depend on it)."""


def _bordered_windows(G: np.ndarray, starts: tuple[int, ...], y: int, n_d: int, m: int,
                      blocks: np.ndarray | None = None) -> np.ndarray:
    """For every channel whose L lags start at ``starts[j]`` in ``G`` and every delay
    ``d < n_d``: its window's Gram block ``G[s+d+i, s+d+j]`` (``i, j < m``) bordered by the
    window's column of y (``G[s+d+i, y]``) and :data:`_BORDER`, shape
    ``(len(starts), n_d, m+1, m+1)``. The last row of a block's Cholesky factor is
    ``(C^-1 G[w, y])'``: the window's directions on y. Given ``blocks`` of the same lag
    columns, only their borders are written."""
    fresh = blocks is None
    if fresh:
        blocks = np.empty((len(starts), n_d, m + 1, m + 1))
        blocks[:, :, m, m] = _BORDER
    for j, s in enumerate(starts):
        if fresh:
            blocks[j, :, :m, :m] = _windows(G[s:, s:], n_d, m)
        blocks[j, :, :m, m] = blocks[j, :, m, :m] = _windows(G[s:, y:y + 1], n_d, m, 1)[..., 0]
    return blocks


def _lower_solve(C: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``C^-1 b`` for a stack of lower-triangular ``C`` (..., m, m), ``b`` (..., m, R):
    forward substitution over the stack, one row of every system per step (a stack of
    small LAPACK solves costs more in call overhead than their arithmetic)."""
    y = np.array(b, dtype=float)
    m = C.shape[-1]
    for j in range(m):
        y[..., j, :] /= C[..., j, j, None]
        if j < m - 1:
            y[..., j + 1:, :] -= C[..., j + 1:, j, None] * y[..., j, None, :]
    return y


def _two_channels(G: np.ndarray, grid: Grid) -> np.ndarray:
    """RSS of every two-channel structure from ``G`` (``[u1 lags, u2 lags, y]``).

    u1's windows as Gram-Schmidt directions against the rest: with ``C C' = G[w, w]`` for
    the window ``w`` of lags ``d1+1 .. d1+max_order``, ``V[d1] = C^-1 G[w, rest]``, so that
    partialling the window ``(d1, M1)`` out of ``G`` leaves ``G[rest, rest] - V[d1, :M1]'
    V[d1, :M1]`` (nested in M1). Partialling it out of u2's block at delay d2 is then
    ``M1`` rank-one downdates of that block's Cholesky factor with nothing partialled out
    (by the rows ``x_1 .. x_M1`` of ``V[d1]``), so the factors of all ``M1`` are one sweep
    of downdates, ``O(m^2)`` each instead of a factorization (``O(m^3)``) per order. The
    sweep runs column by column of the factor, every order and every ``(d1, d2)`` pair at
    once (:func:`_sweep`); y's row of the factor gives ``RSS(d1, M1, d2, M2)`` for every
    ``M2``. Everything but y's entries depends on the lag columns alone: the outputs of one
    recording share the factors and the sweep's coefficients (:data:`_LOCAL`), the second
    output sweeping y's row alone. Returns (max_delay+1, max_order, max_delay+1, max_order).
    """
    L, m, n_d = grid.max_lag, grid.max_order, grid.max_delay + 1
    lags = G[:2 * L, :2 * L]
    ws = _workspace(m, n_d)
    X, E, col = ws.X, ws.E, ws.col
    done_key, kept = getattr(_LOCAL, "kept", (None, None))
    if kept is None or done_key[0] != grid or not np.array_equal(done_key[1], lags):
        kept, _LOCAL.kept = None, (None, None)        # its coefficients are overwritten
        # u1's and u2's window factors, one batched call on the windows bordered by y: u2's
        # last rows are its directions on y, yb = R^-1 G[w, y], without R's inverse
        blocks = _bordered_windows(G, (0, L), 2 * L, n_d, m)
        F = _window_cholesky(blocks, bordered=True)
        R = F[1, :, :m, :m]
        # u1's directions, C^-1 G[w, rest], by one batched inverse of u1's factors and a
        # product (the forward substitution of _lower_solve costs its 2 m numpy calls and
        # their temporaries; scipy's triangular inverse would be faster but the fit path
        # does not import scipy)
        Ci = np.linalg.inv(F[0, :, :m, :m])
        piv = np.diagonal(R, axis1=1, axis2=2)                        # (D2, k)
    else:                 # the same lag blocks and factors: u2's border refilled with y
        blocks, Ci, piv = kept
        F = _window_cholesky(_bordered_windows(G, (L,), 2 * L, n_d, m, blocks[1:]),
                             bordered=True)
    ya = (Ci @ _windows(G[:, 2 * L:], n_d, m, 1))[..., 0]             # (D1, M1)
    yb = F[-1, :, m, :m]                                              # (D2, k)
    # column k of u2's undowndated factor times its pivot (the Schur complement's column),
    # (k, rows, D2), and its pivot^2 for every pair b = (d1, d2), (k, B)
    col[:, m] = (yb * piv).T
    p0 = np.broadcast_to((piv ** 2).T[:, None, :], (m, n_d, n_d)).reshape(m, n_d * n_d)
    if kept is None:                                  # u2's lags d2+1 .. d2+m, then y
        col[:, :m] = (R * piv[:, None, :]).transpose(2, 1, 0)
        X4 = X.reshape(m, m + 1, n_d, n_d)            # (vector M1, row, d1, d2)
        V = Ci @ _windows(G[:, L:2 * L], n_d, m, L)     # u1's directions on u2's lags
        X4[:, :m] = sliding_window_view(V, m, axis=2).transpose(1, 3, 0, 2)
    else:                                             # y alone
        X = ws.Xy
    X.reshape(m, -1, n_d, n_d)[:, -1] = ya.T[:, :, None]
    _sweep(ws, p0, fresh=kept is None)
    if kept is None:
        _LOCAL.kept = ((grid, lags.copy()), (blocks, Ci, piv))
    syy = G[-1, -1] - np.cumsum(ya ** 2, axis=1)                      # (D1, M1)
    out = np.empty((n_d, m, n_d, m))
    np.subtract(syy[:, :, None, None], E.reshape(m, m, n_d, n_d).transpose(2, 1, 3, 0),
                out=out)
    return out


_LOCAL = threading.local()
"""Per thread: ``sweep``, the :class:`_Workspace` of :func:`_sweep` (its arrays, the
coefficients among them, and the views of every column's operations); ``kept``, the last
two-channel search's lag-only part, ((grid, lag block of G), (the bordered window blocks
of :func:`_bordered_windows`, the inverse factors of u1's windows, u2's pivots)), whose
coefficients are the ones in ``sweep``. The outputs of one recording share their lag
columns, so the second output's search reuses the first one's (compared by value)."""


def _forget_sweep() -> None:
    """Forget this thread's kept lag sweep (the benchmark times a search from scratch)."""
    _LOCAL.kept = (None, None)


class _Workspace:
    """This thread's arrays of :func:`_sweep` for ``m`` orders and ``n_d`` delays (``B =
    n_d^2`` pairs), kept from one search to the next (fresh megabytes cost their page
    faults in every search: about 1,000 per search of the default grid), and the views of
    every column's operations on them, made once (indexing and slicing made afresh cost
    about a quarter of the sweep's CPU: 28 whole-array operations per column, each on
    views of its own).

    ``X`` (m, m+1, B): the downdate vectors; ``W`` (m+1, m+1, B): their running sums;
    ``E`` (m, m, B): y's explained shares; ``coefs = (alpha, beta, p2)``; ``Xy``, ``Wy``
    (m, 1, B), (m+1, 1, B): the vectors and sums of y's row alone; ``col`` (m, m+1, n_d):
    the columns of u2's factors; ``g2``, ``ratio`` (m, B): the scales and their update.
    ``lag`` and ``y``: the steps of :func:`_sweep_columns` for a lag sweep and for y's row
    alone."""

    def __init__(self, m: int, n_d: int):
        n_b = n_d * n_d
        self.key = (m, n_d)
        self.X, self.W = np.empty((m, m + 1, n_b)), np.empty((m + 1, m + 1, n_b))
        self.E = np.empty((m, m, n_b))
        self.coefs = (*np.empty((2, m, m, n_b)), np.empty((m, m + 1, n_b)))
        self.Xy, self.Wy = np.empty((m, 1, n_b)), np.empty((m + 1, 1, n_b))
        self.col = np.empty((m, m + 1, n_d))
        self.g2, self.ratio = np.empty((m, n_b)), np.empty((m, n_b))
        self.lag = [self._step(k, True) for k in range(m)]
        self.y = [self._step(k, False) for k in range(m)]

    def _step(self, k: int, lag: bool) -> tuple:
        """The operands of column ``k``'s operations in :func:`_sweep_columns`."""
        m, n_d = self.key
        alpha, beta, p2 = self.coefs
        b, pp, al = beta[k], p2[k], alpha[k]          # pp: pivot^2 after 0 .. m downdates
        if lag:                   # column k's rows: its pivot's, the rows below, then y
            x, w, c = self.X[:, k:], self.W[:, :m + 1 - k], self.col[k, k:, None, :]
            a, bx, ey, pivot = self.X[:, k], b[:, None, :], w[1:, -1], w[1:, 0]
            move = (al[:, None, :], w[:-1, 1:], self.X[:, k + 1:])
        else:                     # y alone: (m, B), no broadcasting
            x, w, c = self.Xy[:, 0], self.Wy[:, 0], self.col[k, m]
            a, bx, ey, pivot = None, b, w[1:], None
            move = (al, w[:-1], x)
        return (a, b, c, w[0].reshape(c.shape[:-2] + (-1, n_d)), bx, x, w[1:],
                [(w[order + 1], w[order]) for order in range(m)], pivot, pp[1:], pp[:-1],
                al, ey, self.E[k], self.E[k - 1] if k else None, move if k < m - 1 else None)


def _workspace(m: int, n_d: int) -> _Workspace:
    """This thread's :class:`_Workspace` for ``m`` orders and ``n_d`` delays."""
    ws = getattr(_LOCAL, "sweep", None)
    if ws is None or ws.key != (m, n_d):
        _LOCAL.kept = (None, None)
        ws = _LOCAL.sweep = _Workspace(m, n_d)
    return ws


_SWEEP_BUFSIZE = 1024
"""numpy's ufunc buffer (elements) during the sweep. The coefficients' broadcast over the
vectors' rows (``b[:, None, :] * x``) goes through numpy's buffered loop, which copies the
broadcast operand into buffers of ``np.getbufsize()`` elements: at the default 8192 (64 KB
per operand, beyond the 32-48 KB L1 cache) that copy made each broadcast product cost about
twice a contiguous one, at 1024 about 1.4 times. Element-wise results do not depend on it
(the sweep has no reductions); it is set per thread and restored after the sweep."""


def _sweep(ws: _Workspace, p0: np.ndarray, fresh: bool) -> None:
    """The downdate sweep of :func:`_two_channels`, one column ``k`` of the factor at a
    time, every order and pair at once, on the arrays of ``ws`` (:class:`_Workspace`).

    ``ws.X`` (m, m+1, B) (``fresh``: the coefficients ``ws.coefs`` are written) or ``ws.Xy``
    (m, 1, B) (y alone, with the ``coefs`` of a sweep of the same lag columns): downdate
    vector ``M = 1..m`` of every pair ``b = (d1, d2)`` on its rows, u2's lags ``d2+1 ..
    d2+m`` then y, or y alone; overwritten. ``ws.col`` (k, m+1, D2): column k of u2's
    undowndated factor times its pivot; ``p0`` (k, B) its pivot^2. Writes ``ws.E[k, M1-1,
    b]``: y's explained share of ``RSS(d1, M1, d2, M2 = k+1)`` (the sum of its squared
    factor entries on the columns ``0 .. k``).

    In the unnormalized form (``c = pivot * column``, the Schur complement's column),
    column ``k`` after ``M`` downdates is

        p_M = p_{M-1} - x_M[k]^2,     c_M = c_{M-1} - x_M[k] x_M,

    y's share of it is ``c_M[y]^2 / p_M``, and each vector moves on to column ``k+1`` as
    ``x_M <- (x_M - x_M[k] c_{M-1} / p_{M-1}) sqrt(p_{M-1} / p_M)``. The vectors are held
    divided by a scale ``g`` (``x = g x~``), which spares the pass of that square root:
    with ``w_M = -c_M`` (a running sum over M: one vector operation per order),
    ``w_M = w_{M-1} + beta_M x~_M`` and ``x~_M += alpha_M w_{M-1}`` for
    ``alpha_M = x~_M[k] / p_{M-1}``, ``beta_M = g_M^2 x~_M[k]``.

    The pivots come with the running sums (``-w_M`` on the pivot's own row is ``p_M``).
    ``coefs = (alpha, beta, p2)``, (k, M1, B) and (k, M1 = 0..m, B): the coefficients, from
    which y's rows follow.
    """
    p2 = ws.coefs[2]
    if fresh:
        p2[:, 0] = p0
        ws.g2.fill(1.0)
    with np.errstate(all="ignore"):      # singular columns: refused once, at the end
        bufsize = np.setbufsize(_SWEEP_BUFSIZE)
        try:
            _sweep_columns(ws.lag if fresh else ws.y, ws.g2, ws.ratio)
        finally:
            np.setbufsize(bufsize)
    if fresh and not np.all(p2[:, 1:] > 1e-13):
        raise SearchError(_SINGULAR)


def _sweep_columns(steps: list[tuple], g2: np.ndarray, ratio: np.ndarray) -> None:
    """The column loop of :func:`_sweep` on the views of :meth:`_Workspace._step` (a lag
    sweep's steps carry the pivot row ``a``; y's alone do not), with ``g2`` the scales
    ``g^2`` and ``ratio`` their update's scratch."""
    multiply, add, divide = np.multiply, np.add, np.divide
    for (a, b, c, w0, bx, x, w1, sums, pivot, pp1, pp0, al, ey, e, e_prev,
         move) in steps:
        if a is not None:
            multiply(g2, a, b)
        np.negative(c, w0)
        multiply(bx, x, w1)
        for total, previous in sums:
            add(total, previous, total)
        if a is not None:
            np.negative(pivot, pp1)                   # the pivot's row: -p_M
            divide(a, pp0, al)
            divide(pp0, pp1, ratio)
            multiply(g2, ratio, g2)
        np.square(ey, e)
        divide(e, pp1, e)
        if e_prev is not None:
            add(e, e_prev, e)
        if move is not None:
            coef, w, x_next = move
            multiply(coef, w, w)
            add(x_next, w, x_next)


def _schur_order(G: np.ndarray, grid: Grid, m: int) -> np.ndarray:
    """Partial the first channel's windows of order ``m`` (every delay) out of ``G``.

    ``G`` has the first channel's L lag columns first, then the rest. Returns
    (max_delay+1, R, R): the Schur complement on the rest for every delay d.
    """
    L = grid.max_lag
    rest = np.arange(L, G.shape[0])
    w = np.arange(grid.max_delay + 1)[:, None] + np.arange(m)[None, :]    # (D+1, m)
    gww = G[w[:, :, None], w[:, None, :]]
    gwr = G[w[:, :, None], rest[None, None, :]]                          # (D+1, m, R)
    try:
        sol = np.linalg.solve(gww, gwr)
    except np.linalg.LinAlgError:
        raise SearchError(_SINGULAR) from None
    return G[np.ix_(rest, rest)][None] - gwr.transpose(0, 2, 1) @ sol


def _table_from_gram(G: np.ndarray, n_inputs: int, grid: Grid) -> np.ndarray:
    """RSS for every structure, shape ``(max_delay+1, max_order) * n_inputs``.

    One channel: :func:`_nested_chains`; two: :func:`_two_channels`; more: the first
    channel's windows are partialled out one order at a time and the rest searched on each
    Schur complement.
    """
    shape = (grid.max_delay + 1, grid.max_order)
    if n_inputs == 1:
        return _nested_chains(G[None], grid)[0]
    if n_inputs == 2:
        return _two_channels(G, grid)
    out = np.empty(shape * n_inputs)
    for m in range(1, grid.max_order + 1):
        S = _schur_order(G, grid, m)                                     # (D+1, R, R)
        for d in range(shape[0]):
            out[d, m - 1] = _table_from_gram(S[d], n_inputs - 1, grid)
    return out


def centred(data: LaggedData, offsets: str, base: Mapping[str, float] | None
            ) -> tuple[np.ndarray, np.ndarray]:
    """Lag columns (N, n_inputs*L) and target (N,) with the intercepts partialled out."""
    y = target(data, offsets, base)
    x = data.lags.reshape(data.n, len(data.inputs) * data.max_lag)
    if offsets == "joint":
        if len(data.experiments) == 1 and data.n:
            return x - x.mean(axis=0), y - y.mean()
        x, y = x.copy(), y.copy()
        g = data.group
        if g.size and np.all(g[1:] >= g[:-1]):     # stacked in order: runs of rows, slices
            edges = np.searchsorted(g, np.arange(len(data.experiments) + 1))
            parts = [slice(a, b) for a, b in zip(edges[:-1], edges[1:]) if b > a]
        else:
            parts = [rows for rows in (g == e for e in range(len(data.experiments)))
                     if rows.any()]
        for rows in parts:                          # each experiment's rows: its means
            x[rows] -= x[rows].mean(axis=0)
            y[rows] -= y[rows].mean()
    return x, y


def n_offsets(data: LaggedData, offsets: str) -> int:
    """Intercept parameters estimated for ``offsets``."""
    return len(data.experiments) if offsets == "joint" else 0


def check_data(data: LaggedData, grid: Grid, offsets: str, x: np.ndarray, *,
               gram: np.ndarray | None = None) -> None:
    """Stop with a clear message when the grid is too large or an input does not excite.

    ``x`` holds the lag columns with the intercepts partialled out (:func:`centred`);
    ``gram``, if given, is ``x'x`` already formed.

    Raises
    ------
    SearchError
        More parameters than samples (naming the largest feasible max_delay / max_order),
        a constant output, a constant input, or two collinear inputs.
    """
    n, c, k0 = data.n, len(data.inputs), n_offsets(data, offsets)
    p_max = k0 + c * grid.max_order
    counts = np.bincount(data.group, minlength=len(data.experiments))
    empty = [e for e, count in zip(data.experiments, counts) if not count]
    if empty and n > p_max:
        raise SearchError(
            f"experiment {empty[0]!r} has 0 scored samples of output {data.output!r} "
            f"(measured, and at least the grid's longest lag, {grid.max_lag} samples, into "
            "the record): the record is too short for the grid or its outputs are never "
            "measured (an excitation design?); leave it out with --experiments, use a "
            "smaller grid, or hold out less with --validate")
    check_grid(data, grid, offsets)
    if n < 2 * p_max:
        ok = max((m for m in range(1, grid.max_order + 1)
                  if data.scored_count(grid.max_delay + m) >= 2 * (k0 + c * m)), default=0)
        warnings.warn(f"output {data.output!r}: {n} scored samples for up to {p_max} "
                      f"parameters leave the largest candidates few residual degrees of "
                      f"freedom and the criteria overfit"
                      + (f"; max_order <= {ok} keeps n >= 2p" if ok else ""), GtawidWarning)
    spread = data.y - (np.bincount(data.group, data.y, len(counts))
                       / np.maximum(counts, 1))[data.group]
    if np.all(np.abs(spread) <= 1e-12 * max(1.0, float(np.max(np.abs(data.y))))):
        raise SearchError(f"output {data.output!r} is constant over the scored samples of "
                          f"experiment(s) {', '.join(map(repr, data.experiments))}: there is "
                          "no response to identify")
    lags = data.lags                        # over the rows first: contiguous reductions
    peak = np.maximum(np.max(lags, axis=0).max(axis=1), -np.min(lags, axis=0).min(axis=1))
    check_excitation(x.T @ x if gram is None else gram, n, peak, data.inputs, data.output)


def check_grid(data: LaggedData, grid: Grid, offsets: str, who: str | None = None) -> None:
    """Stop with a clear message when the grid's largest candidate has at least as many
    parameters as ``data`` has scored samples, naming the largest feasible max_order and
    max_delay (the other kept as it is).

    ``who`` starts the message (default: ``"experiment 'name': "`` for one experiment's
    data, nothing for pooled data).

    Raises
    ------
    SearchError
        The grid is too large for the data.
    """
    n, c, k0 = data.n, len(data.inputs), n_offsets(data, offsets)
    p_max = k0 + c * grid.max_order
    if n > p_max:
        return
    feas_order = max((m for m in range(1, grid.max_order + 1)
                      if data.scored_count(grid.max_delay + m) > k0 + c * m), default=0)
    feas_delay = max((d for d in range(0, grid.max_delay + 1)
                      if data.scored_count(d + grid.max_order) > p_max), default=-1)
    hint = []
    if feas_order:
        hint.append(f"max_order <= {feas_order} (with max_delay {grid.max_delay})")
    if feas_delay >= 0:
        hint.append(f"max_delay <= {feas_delay} (with max_order {grid.max_order})")
    if who is None:
        who = f"experiment {data.experiments[0]!r}: " if len(data.experiments) == 1 else ""
    raise SearchError(
        f"{who}grid too large for the data: output {data.output!r} has {n} scored samples "
        f"but the largest candidate has {p_max} parameters; the largest feasible grid "
        f"is {' or '.join(hint) if hint else 'none: the record is too short'}")


def check_excitation(gram: np.ndarray, n: int, peak: np.ndarray, inputs: tuple[str, ...],
                     output: str) -> None:
    """Stop when an input is constant or two inputs are collinear over the scored samples.

    ``gram`` is ``x'x`` of the lag columns with the intercepts partialled out (shape
    ``(c L, c L)``, input-major), ``n`` the scored samples and ``peak`` the largest
    ``|u_c|`` of each input over them (A, mm): a pooled model passes the sum of its
    experiments' Gram matrices.

    Raises
    ------
    SearchError
        Naming the constant input, or the collinear pair and their lags.
    """
    c = len(inputs)
    lag = gram.shape[0] // c
    scale = np.sqrt(np.maximum(np.diag(gram), 0.0) / n).reshape(c, lag)     # (c, L)
    for j, name in enumerate(inputs):
        if np.min(scale[j]) <= 1e-9 * max(1.0, float(peak[j])):
            raise SearchError(f"input {name!r} does not excite output {output!r}: "
                              "it is constant over the scored samples")
    for a, b in itertools.combinations(range(c), 2):      # unit-variance columns' blocks
        block = gram[a * lag:(a + 1) * lag, b * lag:(b + 1) * lag] / (
            n * scale[a][:, None] * scale[b])
        i, j = np.unravel_index(int(np.argmax(np.abs(block))), block.shape)
        if abs(block[i, j]) > 1 - 1e-8:
            raise SearchError(f"input {inputs[b]!r} is collinear with "
                              f"{inputs[a]!r} (correlation {block[i, j]:.6f} at lags "
                              f"{j + 1} and {i + 1}); the model cannot tell their effects "
                              "apart")


def rss_table(data: LaggedData, grid: Grid, *, offsets: str = defaults.FIT_OFFSETS,
              base: Mapping[str, float] | None = None) -> np.ndarray:
    """The residual sum of squares of every structure of the grid.

    Parameters
    ----------
    data : LaggedData
        Stacked lagged regressors, built with ``max_lag >= grid.max_lag``.
    grid : Grid
        The delays and orders to score.
    offsets : {"joint", "individual", "none"}
        Intercept handling, as in :func:`gtawid.ident.fit.fit_output`.
    base : mapping, optional
        Per-experiment ``b0`` for ``offsets="individual"``.

    Returns
    -------
    ndarray, shape ``(max_delay+1, max_order) * n_inputs``
        ``rss[d1, M1-1, d2, M2-1, ...]`` in output units squared.
    """
    return _rss_and_gram(data, grid, offsets, base)[0]


SHARED_TABLE_BYTES = 1 << 30
"""The most bytes of RSS tables and their Gram matrices a :func:`shared_tables` block
keeps per process (the glass furnace's class choice, three inputs and six outputs on two
grids: 0.44 GB)."""

_shared: dict | None = None     # the tables of the open shared_tables block, or None


@contextlib.contextmanager
def shared_tables(max_bytes: int = SHARED_TABLE_BYTES) -> Iterator[None]:
    """Within the block, the RSS table and Gram matrix of every :func:`rss_and_gram` are
    kept (at most ``max_bytes`` of them in all, read-only) and given again to a later
    call on the same data, grid and offsets: in the class choice
    (:func:`gtawid.workflows.fit` without ``--model-class``) the MA searches take the
    ARX searches' ``na = 0`` tables, which are the MA tables on the ARX common sample
    (:mod:`gtawid.ident.arx_search`) when that is the MA sample (``max_na`` at most the
    grid's longest lag, every output lag measured), the same bits as a search of their
    own. The tables live in the process that made them: a worker forked inside the block
    keeps its own (up to ``max_bytes`` more each, until its pool shuts down), so that
    with several workers an MA search takes a table only where it runs in the worker
    that made it. The parent's tables are dropped when the block ends; a block opened
    inside another shares the outer one's."""
    global _shared
    if _shared is not None:
        yield
        return
    _shared = {"bytes": 0, "max": int(max_bytes), "tables": {}}
    try:
        yield
    finally:
        _shared = None


def _data_key(data: LaggedData, grid: Grid, offsets: str,
              base: Mapping[str, float] | None) -> tuple:
    """What an RSS table depends on: the names, grid and offsets, and a digest of the
    scored rows, their target and their lag columns."""
    digest = hashlib.blake2b(digest_size=16)
    for a in (data.y, data.lags, data.group, data.rows):
        a = np.ascontiguousarray(a)
        digest.update(f"{a.shape}{a.dtype.str}".encode())
        digest.update(a.data)
    return (data.output, tuple(data.inputs), tuple(data.experiments), data.max_lag,
            data.first_lag, grid, offsets,
            None if base is None else tuple(sorted(base.items())), digest.digest())


def rss_and_gram(data: LaggedData, grid: Grid, offsets: str,
                 base: Mapping[str, float] | None, *, checked: bool = False
                 ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`rss_table` and the Gram matrix it was scored from, ``[X | y]' [X | y]`` of
    the lag columns and target with the intercepts partialled out (before the scaling to
    unit-norm columns): :func:`gtawid.ident.average.output_gram`'s, the same bits. Inside
    a :func:`shared_tables` block, the kept ones of the same data and grid. The data are
    checked (:func:`check_data`: its errors and warnings) whether the table is computed
    or kept, unless ``checked`` (the caller has checked them: the ARX search)."""
    if data.max_lag != grid.max_lag:
        data = trim(data, grid.max_lag)
    if _shared is None:
        return _rss_and_gram(data, grid, offsets, base, not checked)
    key = _data_key(data, grid, offsets, base)
    kept = _shared["tables"].get(key)
    if kept is not None:
        if not checked:
            check_data(data, grid, offsets, centred(data, offsets, base)[0],
                       gram=kept[1][:-1, :-1])
        return kept
    table, gram = _rss_and_gram(data, grid, offsets, base, not checked)
    size = table.nbytes + gram.nbytes
    if _shared["bytes"] + size <= _shared["max"]:
        for a in (table, gram):
            a.flags.writeable = False
        _shared["tables"][key] = (table, gram)
        _shared["bytes"] += size
    return table, gram


def _rss_and_gram(data: LaggedData, grid: Grid, offsets: str,
                  base: Mapping[str, float] | None, check: bool = True
                  ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`rss_and_gram` computed (``check``: :func:`check_data` first)."""
    if offsets not in OFFSETS:
        raise SearchError(f"offsets must be one of {', '.join(OFFSETS)}, got {offsets!r}")
    if data.max_lag != grid.max_lag:
        data = trim(data, grid.max_lag)
    x, y = centred(data, offsets, base)
    a = np.hstack([x, y[:, None]])
    G = a.T @ a                               # then scaled to the unit-norm columns' Gram
    if check:
        check_data(data, grid, offsets, x, gram=G[:-1, :-1])
    norms = np.sqrt(np.diagonal(G))           # |y| > 0: check_data refuses a constant one
    scale = 1.0 / np.where(norms > 0, norms, 1.0)
    unit = G * np.outer(scale, scale)         # symmetric to the bit
    return gram_table(unit, norms, len(data.inputs), grid), G


def gram_table(G: np.ndarray, norms: np.ndarray, n_inputs: int, grid: Grid) -> np.ndarray:
    """The RSS table from the Gram matrix of the unit-norm columns ``[lags..., y]``.

    Parameters
    ----------
    G : ndarray, shape (n_inputs*L + 1, n_inputs*L + 1)
        ``a'a`` with ``a`` the centred lag columns and target, each divided by its norm.
    norms : ndarray, shape (n_inputs*L + 1,)
        The column norms (the last is ``|y|``, output units).

    Returns
    -------
    ndarray
        As :func:`rss_table`.
    """
    if norms[-1] == 0:
        return np.zeros((grid.max_delay + 1, grid.max_order) * n_inputs)
    table = _table_from_gram(G, n_inputs, grid)           # in place: one table's memory
    table *= norms[-1] ** 2
    # the floor of double rounding on y'y: an exact fit scores as that, not below zero
    return np.maximum(table, 1e-13 * norms[-1] ** 2, out=table)


def trim(data: LaggedData, max_lag: int) -> LaggedData:
    """Keep the rows with ``k >= max_lag`` and the first ``max_lag`` lags."""
    if max_lag > data.max_lag:
        raise SearchError(f"the data were built for lags up to {data.max_lag}, "
                          f"the grid needs {max_lag}")
    keep = data.rows >= max_lag
    return LaggedData(data.output, data.inputs, data.experiments, data.y[keep],
                      data.lags[keep][:, :, :max_lag], data.group[keep], data.rows[keep],
                      max_lag, data.measured)


def smallest(values: np.ndarray, k: int) -> np.ndarray:
    """Indices of the ``k`` smallest values, ranked: ``np.argsort(values, kind="stable")[:k]``
    (ties in index order, NaN last) without sorting the whole table.

    >>> smallest(np.array([3.0, 1.0, 2.0, 1.0, np.nan]), 3)
    array([1, 3, 2])
    """
    if k <= 0 or k >= values.size:
        return np.argsort(values, kind="stable")[:max(k, 0)]
    cut = _cut(values, k)
    if np.isnan(cut):                                  # fewer than k numbers
        return np.argsort(values, kind="stable")[:k]
    pick = np.flatnonzero(values <= cut)       # the k smallest, their ties and a few more
    return pick[np.argsort(values[pick], kind="stable")][:k]


def _cut(values: np.ndarray, k: int) -> float:
    """A value at or above the ``k``-th smallest of ``values`` (0 < k < size), NaN when
    fewer than ``k`` are numbers: the k-th smallest of every s-th value (a copy of 1/s of
    the table to partition, not of all of it: a 3-input table is 475 MB), or of all of
    them when the sample holds fewer than k numbers. s is prime, so that the sample does
    not run along one axis of a table whose count of orders or delays divides it (all of
    one input's order 1, say: a cut near the top of the table)."""
    step = _prime_at_least(values.size // (SMALLEST_SAMPLE * k))
    sample = values[::step]
    cut = np.partition(sample, k - 1)[k - 1] if sample.size > k else np.nan
    return np.partition(values, k - 1)[k - 1] if np.isnan(cut) else cut


SMALLEST_SAMPLE = 1024
""":func:`smallest` partitions every s-th value, s the least prime (or 1) at or above
``size / (1024 k)``: the k-th smallest of that sample is at or above the table's, and
about the (s k)-th smallest of it, so some ``s k`` values are ranked exactly (the result
is ``np.argsort``'s, whatever s)."""


def _prime_at_least(n: int) -> int:
    """The least prime >= ``n`` (1 for ``n <= 1``).

    >>> [_prime_at_least(n) for n in (0, 1, 2, 15, 16, 2317)]
    [1, 1, 2, 17, 17, 2333]
    """
    if n <= 1:
        return 1
    while any(n % d == 0 for d in range(2, math.isqrt(n) + 1)):
        n += 1
    return n


# ----------------------------------------------------------------------------- results

@dataclass(frozen=True, eq=False)
class SearchResult:
    """The scored grid of one output and the structure a criterion chose.

    Attributes
    ----------
    output : str
        Output name.
    inputs : tuple of str
        Input channel names.
    grid : Grid
        The grid searched.
    n_samples : int
        Scored samples (the common sample of every candidate).
    n_offsets : int
        Intercepts estimated with every candidate.
    rss : ndarray
        RSS of every structure, ``rss[d1, M1-1, d2, M2-1, ...]`` (output units squared).
    criterion : str
        ``bic``, ``aic`` or ``ftest``.
    alpha : float
        Significance level of the F-tests.
    structure : dict of str to (int, int)
        The chosen ``{input: (delay, order)}``.
    tests : list of dict
        The F-tests the ``ftest`` procedure made (empty for aic/bic).
    """

    output: str
    inputs: tuple[str, ...]
    grid: Grid
    n_samples: int
    n_offsets: int
    rss: np.ndarray
    criterion: str
    alpha: float
    structure: dict[str, tuple[int, int]]
    tests: list = field(default_factory=list)

    @property
    def n_structures(self) -> int:
        return int(self.rss.size)

    def at_edge(self) -> dict[str, tuple[str, ...]]:
        """Per input, which of the chosen delay and order is the grid's largest:
        ``("delay",)``, ``("order",)``, both or ``()``. There the criterion may have
        wanted more than the grid offers (a longer delay, a slower channel): widen
        ``max_delay`` / ``max_order`` and fit again.

        Examples
        --------
        >>> r = SearchResult("y", ("u", "v"), Grid(4, 3), 50, 1, np.zeros((5, 3, 5, 3)),
        ...                  "bic", 0.05, {"u": (2, 3), "v": (4, 3)})
        >>> r.at_edge()
        {'u': ('order',), 'v': ('delay', 'order')}
        """
        tops = {"delay": self.grid.max_delay, "order": self.grid.max_order}
        return {u: tuple(k for k, v in zip(tops, dm) if v >= tops[k])
                for u, dm in self.structure.items()}

    def n_params(self) -> np.ndarray:
        """The number of estimated parameters of every structure (same shape as ``rss``)."""
        return np.broadcast_to(n_params_table(self.grid, len(self.inputs), self.n_offsets),
                               self.rss.shape)

    def fit_term(self) -> np.ndarray:
        """``n ln(RSS/n)`` of every structure, the first term of every criterion: computed
        once per result (:func:`search_table` hands over the one it chose with)."""
        fit = self.__dict__.get("_fit_term")
        if fit is None:
            fit = fit_term(self.rss, self.n_samples)
            object.__setattr__(self, "_fit_term", fit)       # a cache, not a field
        return fit

    def release(self) -> None:
        """Drop the :meth:`fit_term` cache (as large as ``rss``: 0.47 GB for three inputs
        on the default grid) once the choice and the recorded intervals are made; a
        later call computes it again (the same bits)."""
        self.__dict__.pop("_fit_term", None)

    @property
    def gram(self) -> np.ndarray | None:
        """The Gram matrix the table was scored from (:func:`search_output`: the
        centred ``[X | y]' [X | y]`` of the data searched, lags 1..``grid.max_lag``, as
        :func:`gtawid.ident.average.output_gram` builds it), so that what is computed
        from it afterwards (the recorded gain intervals, a batch's pooled term) is not
        built again; None for a result scored otherwise, or unpickled."""
        return self.__dict__.get("_gram")

    def __getstate__(self) -> dict:
        """Pickled without the :meth:`fit_term` and :attr:`gram` caches (the first as
        large as ``rss``)."""
        return {k: v for k, v in self.__dict__.items() if k not in ("_fit_term", "_gram")}

    def criterion_values(self, kind: str) -> np.ndarray:
        """``aic`` or ``bic`` of every structure (same shape as ``rss``)."""
        return table_criterion(self.rss, self.grid, self.n_samples, self.n_offsets, kind,
                               self.fit_term())

    def ranked(self, k: int, kind: str) -> np.ndarray:
        """The flat indices of the ``k`` best structures by ``kind``, best first
        (:func:`smallest`); those :func:`search_table` ranked when it chose are not
        ranked again (a prefix of a ranking is the ranking of fewer: ties go by index)."""
        kept_kind, kept = self.__dict__.get("_ranked", (None, None))
        if kind == kept_kind and k <= kept.size:
            return kept[:k]
        return smallest(self.criterion_values(kind).ravel(), k)

    def top(self, k: int = 10, kind: str | None = None) -> pd.DataFrame:
        """The ``k`` best structures by ``kind`` (default: bic for ftest), ranked.

        Columns: rank, ``d_<input>``, ``M_<input>`` per channel, p, rss, sigma, aic, bic,
        and ``chosen`` (the criterion's pick, which for ftest may rank lower).
        """
        import pandas as pd

        return pd.DataFrame(self.top_rows(k, kind))

    def top_rows(self, k: int = 10, kind: str | None = None) -> list[dict]:
        """The rows of :meth:`top` as dicts (without importing pandas)."""
        kind = kind or ("bic" if self.criterion == "ftest" else self.criterion)
        order = self.ranked(k, kind)
        chosen = tuple(v for i in self.inputs for v in self.structure[i])
        p, r = self.n_params().ravel()[order], self.rss.ravel()[order]
        aic, bic = (information_criterion(r, p, self.n_samples, c) for c in ("aic", "bic"))
        # the rows' numbers in whole arrays (the same IEEE operations element by element)
        flat = np.array(np.unravel_index(order, self.rss.shape)).T
        flat[:, 1::2] += 1                                # table index M-1 -> order M
        keys = [k for name in self.inputs for k in (f"d_{name}", f"M_{name}")]
        sigma = np.sqrt(r / (self.n_samples - p))
        rows = []
        for rank, (s, pj, rj, sj, aj, bj) in enumerate(zip(
                map(tuple, flat.tolist()), p.tolist(), r.tolist(), sigma.tolist(),
                aic.tolist(), bic.tolist()), 1):
            rows.append({"rank": rank, **dict(zip(keys, s)), "p": int(pj), "rss": rj,
                         "sigma": sj, "aic": aj, "bic": bj, "chosen": s == chosen})
        return rows

    def to_dict(self, k: int = 10) -> dict:
        return {"output": self.output, "criterion": self.criterion, "alpha": self.alpha,
                "n_samples": self.n_samples, "n_structures": self.n_structures,
                "max_delay": self.grid.max_delay, "max_order": self.grid.max_order,
                "max_lag": self.grid.max_lag, "structure": {i: {"delay": d, "order": m}
                              for i, (d, m) in self.structure.items()},
                "top": self.top_rows(k),
                "tests": [{**t, "from": list(t["from"]), "to": list(t["to"])}
                          for t in self.tests]}


def search_output(data: LaggedData, grid: Grid = Grid(), *, criterion: str = DEFAULT_CRITERION,
                  alpha: float = defaults.FTEST_ALPHA, offsets: str = defaults.FIT_OFFSETS,
                  base: Mapping[str, float] | None = None) -> SearchResult:
    """Score every structure of ``grid`` for one output and choose one by ``criterion``.

    Parameters
    ----------
    data : LaggedData
        Stacked regressors (``gtawid.core.regressors.stack(experiments, output, grid.max_lag)``).
    grid : Grid
        Delays and orders per channel.
    criterion : {"bic", "aic", "ftest"}
        Selection rule (module docstring).
    alpha : float
        Significance level of the F-tests (``ftest``).
    offsets, base
        Intercept handling, as in :func:`gtawid.ident.fit.fit_output`.

    Returns
    -------
    SearchResult
    """
    if data.max_lag != grid.max_lag:
        data = trim(data, grid.max_lag)
    table, gram = rss_and_gram(data, grid, offsets, base)
    res = search_table(table, data.output, data.inputs, grid, data.n,
                       n_offsets(data, offsets), criterion=criterion, alpha=alpha)
    object.__setattr__(res, "_gram", gram)                  # a cache, not a field
    return res


def search_table(table: np.ndarray, output: str, inputs: tuple[str, ...], grid: Grid,
                 n: int, n_off: int, *, criterion: str = DEFAULT_CRITERION,
                 alpha: float = defaults.FTEST_ALPHA) -> SearchResult:
    """Choose a structure from an RSS table scored on ``n`` samples with ``n_off``
    intercepts (by :func:`rss_table`, or from a pooled Gram matrix)."""
    fit = fit_term(table, n)
    # the criterion top_rows ranks by (bic for ftest), in one table made once
    ranked_by = "bic" if criterion == "ftest" else criterion
    if criterion == "ftest":                       # the F-tests first: one table at a time
        flat, tests = choose(table, grid, n, n_off, criterion, alpha, fit)
        values = table_criterion(table, grid, n, n_off, ranked_by, fit)
    else:
        values = table_criterion(table, grid, n, n_off, ranked_by, fit)
        flat, tests = choose(table, grid, n, n_off, criterion, alpha, fit, values)
    structure = {name: (flat[2 * c], flat[2 * c + 1]) for c, name in enumerate(inputs)}
    log.info("%s: %s chose %s on %d samples", output, criterion, structure, n)
    res = SearchResult(output=output, inputs=tuple(inputs), grid=grid, n_samples=n,
                       n_offsets=n_off, rss=table, criterion=criterion, alpha=alpha,
                       structure=structure, tests=tests)
    object.__setattr__(res, "_fit_term", fit)
    # what top_rows ranks (a cache): the table is neither kept nor computed again
    object.__setattr__(res, "_ranked", (ranked_by, smallest(values.ravel(), RANKED)))
    return res


RANKED = max(defaults.FIT_TOP, 25)
"""Structures :func:`search_table` ranks as it chooses (by its criterion; by bic for
ftest, as :meth:`SearchResult.top_rows` does), for ``top_rows`` of up to this many
(``fit --top``)."""
