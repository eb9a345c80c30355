"""Selection criteria: which structure of a scored grid to keep.

On the RSS table of :func:`gtawid.ident.search.rss_table` (``n`` scored samples, ``p``
estimated parameters of each structure, :func:`n_params_table`)::

    aic = n ln(RSS/n) + 2 p          bic = n ln(RSS/n) + p ln(n)

and ``ftest``, the classical order test (the paper's, ref. 25) run as a procedure on the
table (from single lags, growing with a look-ahead, Bonferroni-corrected), see
:func:`ftest_select`. :func:`choose` applies one of :data:`CRITERIA`. The recovery
benchmark (:mod:`gtawid.studies.recovery`) measures them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from gtawid import defaults
from gtawid.core.validate import check_choice, check_fraction
from gtawid.errors import SearchError

if TYPE_CHECKING:
    from gtawid.ident.search import Grid

CRITERIA = defaults.CRITERIA
"""The selection rules."""

DEFAULT_CRITERION = defaults.FIT_CRITERION


def n_params_table(grid: Grid, n_inputs: int, n_off: int) -> np.ndarray:
    """Estimated parameters of every structure, broadcastable to the RSS table."""
    orders = np.arange(1, grid.max_order + 1)
    p = np.full((1, 1) * n_inputs, float(n_off))
    for c in range(n_inputs):
        shape = [1, 1] * n_inputs
        shape[2 * c + 1] = grid.max_order
        p = p + orders.reshape(shape)
    return p


def information_criterion(rss: np.ndarray, p: np.ndarray, n: int, kind: str,
                          fit: np.ndarray | None = None) -> np.ndarray:
    """``n ln(RSS/n) + penalty * p`` with :func:`penalty` 2 (aic) or ln(n) (bic); ``fit``:
    the first term (:func:`fit_term`) when it is already computed (the same bits)."""
    return (fit_term(rss, n) if fit is None else fit) + penalty(kind, n) * p


def table_criterion(rss: np.ndarray, grid: Grid, n: int, n_off: int, kind: str,
                    fit: np.ndarray | None = None) -> np.ndarray:
    """``aic`` or ``bic`` (:func:`information_criterion`) of every structure of an RSS
    table scored on ``n`` samples with ``n_off`` intercepts, ``p`` from the grid
    (:func:`n_params_table`, broadcast in the sum); ``fit`` as there."""
    return information_criterion(rss, n_params_table(grid, rss.ndim // 2, n_off), n, kind,
                                 fit)


def penalty(kind: str, n: int) -> float:
    """The penalty per parameter of criterion ``kind``: 2 (aic), ln(n) (bic)."""
    return {"aic": 2.0, "bic": float(np.log(n))}[kind]


def fit_term(rss: np.ndarray, n: int) -> np.ndarray:
    """``n ln(RSS/n)``, the first term of every criterion here (of a table, in one array
    of its size: the same bits as ``n * np.log(rss / n)``)."""
    out = np.true_divide(rss, n)
    if not isinstance(out, np.ndarray):
        return n * np.log(out)
    np.log(out, out=out)
    out *= n
    return out


def f_test(rss_small: float, rss_large: float, p_small: int, p_large: int,
           n: int) -> tuple[float, float]:
    """The classical order test of a model nested in a larger one.

    ``F = ((V1 - V2) / V2) * ((n - p2) / (p2 - p1))`` against F(p2 - p1, n - p2), with
    V the residual sums of squares (the paper's ref. 25; statsmodels ``compare_f_test``).

    Returns
    -------
    (float, float)
        The F statistic and its p-value.
    """
    df1, df2 = p_large - p_small, n - p_large
    if df1 <= 0 or df2 <= 0:
        raise ValueError(f"not a nested pair: p {p_small} -> {p_large} with n {n}")
    from scipy import special      # here, not at import: only the ftest criterion needs it

    f = ((rss_small - rss_large) / rss_large) * (df2 / df1)
    return float(f), float(special.fdtrc(df1, df2, f))     # = scipy.stats.f.sf


LOOK_AHEAD = 4
"""Lags an F-test growth may add at once (bridges up to three near-zero coefficients)."""


def _moves(s: tuple[int, ...], grid: Grid, grow: bool, look_ahead: int = 1
           ) -> list[tuple[int, ...]]:
    """Structures ``k = 1..look_ahead`` lags longer (grow) or one lag shorter at either
    edge of one channel.

    A structure is a flat tuple ``(d1, M1, d2, M2, ...)`` (M as the order, >= 1).
    """
    out = []
    for c in range(len(s) // 2):
        d, m = s[2 * c], s[2 * c + 1]
        if grow:
            cands = [c2 for k in range(1, look_ahead + 1) for c2 in ((d, m + k), (d - k, m + k))]
        else:
            cands = [(d, m - 1), (d + 1, m - 1)]
        for nd, nm in cands:
            if 0 <= nd <= grid.max_delay and 1 <= nm <= grid.max_order:
                t = list(s)
                t[2 * c], t[2 * c + 1] = nd, nm
                out.append(tuple(t))
    return out


def flat_structure(ix: tuple) -> tuple[int, ...]:
    """A table index ``(d1, M1-1, ...)`` as a flat structure ``(d1, M1, ...)``."""
    return tuple(int(v) + 1 if i % 2 else int(v) for i, v in enumerate(ix))


def ftest_select(rss: np.ndarray, grid: Grid, n: int, n_off: int,
                 alpha: float = defaults.FTEST_ALPHA,
                 start: tuple[int, ...] | None = None, look_ahead: int = LOOK_AHEAD,
                 bonferroni: bool = True) -> tuple[tuple[int, ...], list[dict]]:
    """The F-test structure procedure on an RSS table (the classical order test).

    Every decision is an F-test of a model against one nested in it (:func:`f_test`),
    the way the paper's ref. 25 increases an order while the increase is significant:

    1. Start from one lag per channel: the pair of single lags (M = 1 each) with the
       smallest RSS (``start`` overrides).
    2. Grow. A window ``d+1 .. d+M`` grows at its right edge (``d, M+k``) or its left edge
       (``d-k, M+k``) by ``k`` lags. For ``k = 1, 2, .. look_ahead`` in turn: of all
       growths by ``k`` lags of all channels, take the most significant; accept it when
       its p-value is below ``alpha`` / (number of those growths) (Bonferroni: the best of
       several tests is not tested at ``alpha``) and go on from it; else try ``k + 1``.
       A one-lag-at-a-time test stops at the first near-zero coefficient inside an effect
       interval (the paper's b11 rows have several); the look-ahead steps over up to
       ``look_ahead - 1`` of them, while the smallest significant ``k`` adds no more lags
       than needed.
    3. Otherwise shrink: of all one-lag shrinks at either edge, take the least significant
       removed lag; accept when its p-value is at least ``alpha``.
    4. Otherwise stop. A structure is never visited twice.

    ``look_ahead=1, bonferroni=False`` is the naive rule (one lag at a time at ``alpha``),
    kept for the recovery benchmark's comparison.

    Returns
    -------
    (tuple, list of dict)
        The chosen flat structure ``(d1, M1, d2, M2, ...)`` and the accepted moves, each
        ``{"from", "to", "move", "p_value", "tests"}``.
    """
    pt = np.broadcast_to(n_params_table(grid, rss.ndim // 2, n_off), rss.shape)
    def at(s):
        ix = tuple(v - 1 if i % 2 else v for i, v in enumerate(s))
        return float(rss[ix]), int(pt[ix])
    if start is None:
        singles = rss[(slice(None), 0) * (rss.ndim // 2)]
        ix = np.unravel_index(int(np.argmin(singles)), singles.shape)
        start = tuple(v for d in ix for v in (int(d), 1))
    cur, seen, log_ = tuple(start), {tuple(start)}, []
    while True:
        r0, p0 = at(cur)
        move = None
        for k in range(1, look_ahead + 1):          # the fewest lags that are significant
            tests = []
            for g in _moves(cur, grid, True, k):
                r1, p1 = at(g)
                if g not in seen and p1 - p0 == k and n - p1 > 0:
                    tests.append((f_test(r0, r1, p0, p1, n)[1], g))
            if tests:
                pv, g = min(tests)
                if pv < (alpha / len(tests) if bonferroni else alpha):
                    move = {"move": "grow", "to": g, "p_value": pv, "tests": len(tests)}
                    break
        if move is None:
            tests = []
            for s in _moves(cur, grid, False):
                if s not in seen:
                    r1, p1 = at(s)
                    tests.append((f_test(r1, r0, p1, p0, n)[1], s))
            if tests:
                pv, s = max(tests)
                if pv >= alpha:
                    move = {"move": "shrink", "to": s, "p_value": pv, "tests": len(tests)}
        if move is None:
            return cur, log_
        log_.append({"from": cur, **move})
        cur = move["to"]
        seen.add(cur)


def choose(rss: np.ndarray, grid: Grid, n: int, n_off: int, criterion: str,
           alpha: float = defaults.FTEST_ALPHA, fit: np.ndarray | None = None,
           values: np.ndarray | None = None) -> tuple[tuple[int, ...], list[dict]]:
    """The flat structure ``(d1, M1, ...)`` that ``criterion`` picks from an RSS table
    (``fit``: its :func:`fit_term`, ``values``: the criterion of every structure, if
    already computed)."""
    check_choice(criterion, "criterion", CRITERIA, error=SearchError)
    check_fraction(alpha, "alpha", error=SearchError)
    if criterion == "ftest":
        return ftest_select(rss, grid, n, n_off, alpha)
    if values is None:
        values = table_criterion(rss, grid, n, n_off, criterion, fit)
    return flat_structure(np.unravel_index(int(np.argmin(values)), rss.shape)), []
