"""The plain reference of the structure search: nested Cholesky in numpy, one BLAS thread.

What ``make bench`` measures gtawid's search kernel (:func:`gtawid.ident.search.rss_table`)
against, and what ``tests/test_ident_search.py`` checks the kernel's choices and RSS with. It is
written the straightforward way, independently of gtawid's kernel (it shares no code with
it but the data container), for two input channels::

    A = [ u1(k-1) .. u1(k-L) | u2(k-1) .. u2(k-L) | y(k) ]   centred per experiment (the
                                                             joint offsets), unit columns
    G = A'A
    for every order M1 of u1:
        for every delay d1 (batched):  S = Schur complement of u1's window d1+1..d1+M1 in G
                                       (np.linalg.solve)
        for every (d1, d2) (batched):  R = np.linalg.cholesky(S[lags d2+1..d2+max_order])
                                       l = R^-1 S[.., y]                   (np.linalg.solve)
                                       RSS(d1, M1, d2, M2) = S_yy - sum_{j<=M2} l_j^2

that is the same nested search (one factorization of every (window of u1, delay of u2)
gives the RSS of every order M2), vectorized the natural way with numpy's batched LAPACK
calls. It runs on one BLAS thread (threadpoolctl when installed; the benchmark also sets
``OPENBLAS_NUM_THREADS=1`` before numpy is imported).
"""

from __future__ import annotations

import contextlib

import numpy as np

from gtawid.core.regressors import LaggedData


def _one_blas_thread():
    """A context that limits BLAS to one thread (threadpoolctl), or a no-op without it."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def reference_gram(data: LaggedData, max_lag: int) -> tuple[np.ndarray, float]:
    """The Gram matrix of the unit-norm, experiment-centred columns ``[u1 lags, u2 lags, y]``
    on the rows ``k >= max_lag``, and ``|y|^2`` of the centred target (output units^2)."""
    keep = data.rows >= max_lag
    x = data.lags[keep][:, :, :max_lag].reshape(int(keep.sum()), -1)
    a = np.column_stack([x, data.y[keep]])
    group = data.group[keep]
    for g in np.unique(group):                 # one intercept per experiment: centre
        rows = group == g
        a[rows] -= a[rows].mean(axis=0)
    norms = np.linalg.norm(a, axis=0)
    a = a / norms
    return a.T @ a, float(norms[-1] ** 2)


def reference_rss(data: LaggedData, max_delay: int, max_order: int) -> np.ndarray:
    """RSS of every two-channel structure, ``rss[d1, M1-1, d2, M2-1]`` (output units^2).

    Joint offsets (one intercept per experiment), the common sample ``k >= max_delay +
    max_order``: the quantity of ``gtawid.ident.search.rss_table(data, Grid(max_delay,
    max_order))``.
    """
    if len(data.inputs) != 2:
        raise ValueError("the reference search is written for two input channels")
    L, m, n_d = max_delay + max_order, max_order, max_delay + 1
    with _one_blas_thread():
        G, yy = reference_gram(data, L)
        rest = np.arange(L, 2 * L + 1)                     # u2's lags, then y
        y = rest.size - 1
        out = np.empty((n_d, m, n_d, m))
        d2 = np.arange(n_d)[:, None] + np.arange(m)[None, :]          # (D, m) u2 windows
        for order in range(1, m + 1):
            w = np.arange(n_d)[:, None] + np.arange(order)[None, :]    # (D, M1) u1 windows
            gww = G[w[:, :, None], w[:, None, :]]                      # (D, M1, M1)
            gwr = G[w[:, :, None], rest[None, None, :]]                # (D, M1, L+1)
            S = G[np.ix_(rest, rest)] - np.swapaxes(gwr, 1, 2) @ np.linalg.solve(gww, gwr)
            T = S[:, d2[:, :, None], d2[:, None, :]]                   # (D1, D2, m, m)
            s = S[:, d2, y]                                            # (D1, D2, m)
            R = np.linalg.cholesky(T)
            ell = np.linalg.solve(R, s[..., None])[..., 0]
            out[:, order - 1] = S[:, y, y][:, None, None] - np.cumsum(ell ** 2, axis=-1)
    return np.maximum(out, 1e-13) * yy


def reference_choice(data: LaggedData, max_delay: int, max_order: int
                     ) -> tuple[tuple[int, int, int, int], np.ndarray]:
    """The BIC choice ``(d1, M1, d2, M2)`` of the reference table, and the table.

    ``bic = n ln(RSS/n) + p ln n`` with ``p = M1 + M2 + experiments`` (joint offsets); ties
    go to the first structure in table order, as ``np.argmin``.
    """
    table = reference_rss(data, max_delay, max_order)
    n = int(np.sum(data.rows >= max_delay + max_order))
    orders = np.arange(1, max_order + 1)
    p = orders[None, :, None, None] + orders[None, None, None, :] + len(data.experiments)
    bic = n * np.log(table / n) + p * np.log(n)
    d1, m1, d2, m2 = np.unravel_index(int(np.argmin(bic)), bic.shape)
    return (int(d1), int(m1) + 1, int(d2), int(m2) + 1), table
