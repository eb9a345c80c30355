"""Model averaging of the static gains over a searched grid, from one Gram matrix.

What ``gtawid fit`` records of every output (:func:`record`, under :data:`RECORD_KEY` in
``models.json`` and the batch file) and what :mod:`gtawid.analysis.intervals` builds its
``average`` methods on: the structures of the search's RSS table that hold all but
:data:`AVERAGE_TAIL` of the criterion weight ``exp(-criterion/2)`` (:func:`bic_weights`),
their least-squares gains and covariances from one Gram matrix (:func:`gram_gains`: the
stacked data's, :func:`output_gram`, or the pooled one of :mod:`gtawid.ident.pooled`),
Buckland, Burnham and Augustin's (1997) average and standard error (:func:`buckland`) and
the mixture-quantile interval (:func:`mixture_bounds`). It lives in ``ident`` because the
identification records it; it reads and writes no file.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from gtawid import defaults
from gtawid.core.regressors import LaggedData
from gtawid.errors import AnalysisError
from gtawid.ident.criteria import fit_term, table_criterion
from gtawid.ident.search import Grid, centred, n_params_table

AVERAGES = {"average": ("bic", "wald"), "average-aic": ("aic", "wald"),
            "average-hq": ("hq", "wald"), "average-aicc": ("aicc", "wald"),
            "average-aic-mixture": ("aic", "mixture"),
            "average-hq-mixture": ("hq", "mixture"),
            "average-aicc-mixture": ("aicc", "mixture")}
"""The model averages of ``gtawid rga --intervals``: ``{method: (weights, shape)}``
(:data:`WEIGHTS`, :data:`INTERVAL_SHAPES`)."""
RECORD_KEY = "gain_intervals"
"""The key of each output entry of ``models.json`` under which ``gtawid fit`` records the
:data:`DEFAULT_METHOD` intervals of its static gains (:func:`record`)."""
DEFAULT_METHOD = defaults.INTERVAL_METHOD
"""The interval ``gtawid fit`` records and ``gtawid rga`` reports when none is asked
(docs/intervals.md)."""
AVERAGE_TAIL = 1e-3
"""BIC weight left out of the average (the least-weighted structures)."""
AVERAGE_MAX = 5000
"""At most this many structures are refitted for the average."""
_BORDER = 1e300
"""The diagonal ``D`` of the bordered Gram matrix of :func:`gram_gains`: far above the
squared norm of any ``z`` row of a factorable Gram block, so that the border stays
positive definite (its own factor is not used)."""
WEIGHTS = ("bic", "aic", "hq", "aicc")
"""Criteria whose weights ``exp(-criterion/2)`` the average may use (``hq``: Hannan and
Quinn's penalty ``2 ln ln n`` per parameter, between AIC's 2 and BIC's ``ln n``;
``aicc``: Hurvich and Tsai's (1989, Biometrika 76, 297) small-sample AIC of a Gaussian
regression, ``n ln(RSS/n) + n (n + p) / (n - p - 2)``, see :func:`criterion_table`)."""
INTERVAL_SHAPES = ("wald", "mixture")
"""How ``average`` makes its interval: ``wald`` ``g +- z SE`` (Buckland's SE); ``mixture``
the quantiles of the weighted mixture of the structures' normal sampling distributions
(the model-averaged tail area interval of Turek and Fletcher 2012, Comput. Stat. Data
Anal. 56, 2809)."""



_QUANTILES = {0.975: 1.9599639845400536}
"""``NormalDist().inv_cdf(p)`` of the level ``gtawid fit`` records (0.95: ``p = 0.5 +
0.95 / 2``, which is 0.975 to the bit), so that the fit does not import ``statistics``
(with ``fractions`` and ``decimal``, 4 ms of its start-up); tests check the float."""


def normal_quantile(p: float) -> float:
    """The standard normal quantile, ``statistics.NormalDist().inv_cdf(p)`` (imported here,
    where an interval is computed: no scipy on ``gtawid fit``'s path; the recorded
    level's from :data:`_QUANTILES`)."""
    known = _QUANTILES.get(p)
    if known is not None:
        return known
    from statistics import NormalDist

    return NormalDist().inv_cdf(p)


@dataclass(frozen=True, eq=False)
class OutputGains:
    """One output's static gains by one interval method.

    Attributes
    ----------
    output : str
    inputs : tuple of str
    method : str
        One of :data:`gtawid.analysis.intervals.METHODS`.
    static_gain : ndarray (n_inputs,)
        Point estimates (output unit per input unit).
    cov_params_ : ndarray (n_inputs, n_inputs)
        Their covariance (``average``: scaled so that the diagonal is the Buckland SE^2).
    level : float
    info : dict
        Method details: ``window-pad`` ``{"pad", "structure", "hit_edge"}``; ``average``
        ``{"n_averaged", "weight_kept", "top_weight"}``; ``posterior`` ``{"kernel",
        "delays", "sigma"}``.
    """

    output: str
    inputs: tuple[str, ...]
    method: str
    static_gain: np.ndarray
    cov_params_: np.ndarray
    level: float = defaults.GAIN_LEVEL
    info: dict = field(default_factory=dict)
    bounds: np.ndarray | None = None
    """(n_inputs, 2) interval at ``level`` when it is not ``gain +- z bse`` (the
    ``mixture`` shape of :func:`model_average`)."""

    def cov_params(self) -> np.ndarray:
        return self.cov_params_

    @property
    def bse(self) -> np.ndarray:
        """Standard errors of the gains."""
        return np.sqrt(np.clip(np.diag(self.cov_params_), 0, None))

    def conf_int(self) -> np.ndarray:
        """(n_inputs, 2): :attr:`bounds` when set, else the normal interval
        ``gain +- z bse`` at ``level``."""
        if self.bounds is not None:
            return np.asarray(self.bounds, dtype=float)
        z = normal_quantile(0.5 + self.level / 2)        # no scipy on fit's path
        return np.column_stack([self.static_gain - z * self.bse,
                                self.static_gain + z * self.bse])

    def to_dict(self) -> dict:
        ci = self.conf_int()
        return {"output": self.output, "method": self.method, "level": self.level,
                "static_gain": dict(zip(self.inputs, self.static_gain.tolist())),
                "bse": dict(zip(self.inputs, self.bse.tolist())),
                "static_gain_low": dict(zip(self.inputs, ci[:, 0].tolist())),
                "static_gain_high": dict(zip(self.inputs, ci[:, 1].tolist())),
                "info": self.info}


def criterion_table(rss: np.ndarray, grid: Grid, n: int, n_off: int, kind: str = "bic",
                    fit: np.ndarray | None = None) -> np.ndarray:
    """The criterion of every structure of the RSS table whose weights are
    ``exp(-criterion/2)``, with ``p`` the structure's regression coefficients (taps and
    ``n_off`` intercepts): ``bic`` and ``aic`` as
    :func:`gtawid.ident.criteria.information_criterion`; ``hq`` ``n ln(RSS/n) + 2 ln ln n
    p``; ``aicc`` ``n ln(RSS/n) + n (n + p) / (n - p - 2)`` (Hurvich and Tsai 1989: AIC
    with the noise variance counted, ``k = p + 1``, plus ``2 k (k + 1) / (n - k - 1)``).
    ``fit``: ``n ln(RSS/n)`` when already computed (:meth:`SearchResult.fit_term`).

    Raises
    ------
    AnalysisError
        ``kind`` is not one of :data:`WEIGHTS`, or ``aicc`` with ``n - p - 2 <= 0``.
    """
    if kind not in WEIGHTS:
        raise AnalysisError(f"weights must be one of {', '.join(WEIGHTS)}, got {kind!r}")
    if kind not in ("hq", "aicc"):
        return table_criterion(rss, grid, n, n_off, kind, fit)
    p = n_params_table(grid, rss.ndim // 2, n_off)     # broadcasts against rss
    fit = fit_term(rss, n) if fit is None else fit
    if kind == "hq":
        return fit + 2 * np.log(np.log(n)) * p
    if n - p.max() - 2 <= 0:
        raise AnalysisError(f"aicc weights need more samples than coefficients + 2: "
                            f"{n} samples, up to {int(p.max())} coefficients")
    return fit + n * (n + p) / (n - p - 2)           # the penalty on p's small table


def bic_weights(rss: np.ndarray, grid: Grid, n: int, n_off: int, tail: float = AVERAGE_TAIL,
                max_structures: int = AVERAGE_MAX, kind: str = "bic",
                fit: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """The structures that hold all but ``tail`` of the BIC weight, and their weights.

    ``kind="aic"`` uses Akaike weights ``exp(-AIC/2)`` instead (Buckland et al. 1997 use
    both); they spread over longer windows. ``fit`` as for :func:`criterion_table`.

    Returns
    -------
    (ndarray, ndarray, float)
        Flat structures (S, 2 n_inputs) ``(d1, M1, d2, M2, ...)``, best first; their
        weights renormalised to sum 1; the share of the whole weight they held.
    """
    return criterion_weights(criterion_table(rss, grid, n, n_off, kind, fit),  # its own
                             tail, max_structures)


def criterion_weights(criterion: np.ndarray, tail: float = AVERAGE_TAIL,
                      max_structures: int = AVERAGE_MAX
                      ) -> tuple[np.ndarray, np.ndarray, float]:
    """:func:`bic_weights` of any criterion table shaped as the RSS table (weights
    ``exp(-criterion/2)``); ``criterion`` is overwritten by its weights (pass a copy to
    keep it)."""
    w = criterion.ravel()                        # the table itself, a view when contiguous
    w -= w.min()                 # exp(-(bic - min) / 2) in that one array: the same bits
    w *= -0.5
    np.exp(w, out=w)
    # only structures above tail * 1e-9 of the best can matter (152,100 of them would
    # add < 2e-4 of the tail)
    big = np.flatnonzero(w > tail * 1e-9)
    if big.size > max_structures:     # only the heaviest can be kept: sort those alone
        cut = np.partition(w[big], big.size - max_structures)[big.size - max_structures]
        big = big[w[big] >= cut]      # ... with their ties (the order is a prefix of all's)
    order = big[_ranked(-w[big])]
    cum = np.cumsum(w[order]) / w.sum()
    # tail 0 keeps every structure: cum can round to 1 before its last term
    reach = order.size if tail <= 0 else int(np.searchsorted(cum, 1 - tail)) + 1
    keep = min(reach, max_structures, order.size)
    ix = np.array(np.unravel_index(order[:keep], criterion.shape)).T
    ix[:, 1::2] += 1                                  # table index M-1 -> order M
    kept = w[order[:keep]]
    return ix, kept / kept.sum(), float(cum[keep - 1])


def _ranked(values: np.ndarray) -> np.ndarray:
    """``np.argsort(values, kind="stable")`` by numpy's default sort (its vectorized
    introsort, about 3x faster on the 5,000 weights kept): without two equal values
    every sort gives the one order there is; with ties (or a NaN) the stable sort itself
    (ties in index order)."""
    rank = np.argsort(values)
    ranked = values[rank]
    if ranked.size > 1 and (np.any(ranked[1:] == ranked[:-1]) or np.isnan(ranked[-1])):
        return np.argsort(values, kind="stable")
    return rank


def output_gram(data: LaggedData, offsets: str = defaults.FIT_OFFSETS,
                base: Mapping[str, float] | None = None, max_lag: int | None = None
                ) -> np.ndarray:
    """The Gram matrix ``[X | y]' [X | y]`` of one output's lag columns (lags 1..L, input
    major) and target with the intercepts partialled out
    (:func:`gtawid.ident.search.centred`): the layout of
    :attr:`gtawid.ident.pooled.PooledGram.gram`, shape (c L + 1, c L + 1)."""
    L = data.max_lag if max_lag is None else max_lag
    x, y = centred(data, offsets, base)
    x = x.reshape(data.n, len(data.inputs), data.max_lag)[:, :, :L].reshape(data.n, -1)
    a = np.hstack([x, y[:, None]])
    return a.T @ a


GAINS_CHUNK = 128
"""Window groups whose bordered Gram matrices :func:`gram_gains` gathers and factors at
once: a chunk's matrices and gather index (about 2 MB at 33 x 33) stay in the processor's
cache between the gather, the factorization and the copy of the rows kept. Each matrix is
factored alone whatever the chunk, so the chunk changes no bit."""


def gram_gains(gram: np.ndarray, structures: np.ndarray, n_inputs: int, n: int, n_off: int
               ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`structure_gains` from the Gram matrix of :func:`output_gram` (or a pooled
    one, :class:`gtawid.ident.pooled.PooledGram`) of ``n`` samples and ``n_off``
    intercepts.

    Structures that differ only in the last input's order share one factor: their
    columns (input major, the last input's window last) are the leading ones of the
    longest of them, so one Cholesky factor ``G = R R'`` of its Gram block and
    ``z = R^-1 [b | A]`` (``A`` the channels' indicator columns) give every order at
    once: with the first ``p`` rows, ``rss = y'y - z_b'z_b``, gains ``z_A' z_b`` and
    covariance ``s^2 z_A' z_A`` (cumulative sums down the rows). ``z`` comes with the
    factor: the Cholesky factor of the bordered matrix ``[[G, [b | A]], [[b | A]', D]]``
    has ``z'`` below ``R`` for any ``D`` that keeps it positive definite
    (:data:`_BORDER`), so one batched factorization replaces a forward substitution.
    The groups are padded to one size with an identity block (which leaves the factor
    of the rest unchanged) and factored in batches of :data:`GAINS_CHUNK`.
    """
    nin = int(n_inputs)
    L = (gram.shape[0] - 1) // nin
    m = gram.shape[0] - 1
    s = np.asarray(structures, dtype=int).reshape(-1, 2 * nin)
    if s.shape[0] == 0:
        return np.empty((0, nin)), np.empty((0, nin, nin))
    # the groups (all but the last order), in ascending code order as np.unique gives
    # them, by one sort: the integers of np.unique and np.maximum.at, fewer calls
    radix = s.max(axis=0) + 1
    code = np.ravel_multi_index(s[:, :-1].T, radix[:-1])
    by = np.argsort(code, kind="stable")
    ranked = code[by]
    first = np.ones(code.size, bool)
    np.not_equal(ranked[1:], ranked[:-1], out=first[1:])
    starts = np.flatnonzero(first)
    key = ranked[starts]
    inv = np.empty(code.size, int)
    inv[by] = np.cumsum(first) - 1
    head = np.array(np.unravel_index(key, radix[:-1])).T
    n_groups = key.size
    order = np.empty((n_groups, nin), int)                             # (G, C)
    order[:, :-1] = head[:, 1::2]
    order[:, -1] = np.maximum.reduceat(s[by, -1], starts)              # the longest
    start = np.zeros((n_groups, nin + 1), int)                         # (G, C+1)
    np.cumsum(order, axis=1, out=start[:, 1:])
    size = int(start[:, -1].max())
    j = np.arange(size)
    chan = np.zeros((n_groups, size), int)              # (G, P): slot j's channel; nin = pad
    for end in range(1, nin + 1):                       # the channel ends at or before j
        chan += j >= start[:, end:end + 1]
    # slot j of channel c holds lag column c L + d_c + j - start_c: one offset per channel
    off = np.empty((n_groups, nin + 1), int)
    off[:, :nin] = np.arange(nin) * L + head[:, 0::2] - start[:, :nin]
    pad = chan == nin
    idx = np.take_along_axis(off, chan, axis=1) + j
    idx[pad] = m                                                      # m: the pad slot
    # ext: the lag columns' Gram, a zero pad slot m, then the border [b | A] and D
    w = m + 2 + nin
    ext = np.zeros((w, w))
    ext[:m, :m] = gram[:m, :m]
    ext[:m, m + 1] = ext[m + 1, :m] = gram[:m, m]
    ind = (np.arange(m)[:, None] // L == np.arange(nin)).astype(float)
    ext[:m, m + 2:] = ind
    ext[m + 2:, :m] = ind.T
    ext[m + 1:, m + 1:] = np.eye(nin + 1) * _BORDER
    q = size + nin + 1
    full = np.empty((n_groups, q), int)                                # (G, P + 1 + C)
    full[:, :size] = idx
    full[:, size:] = np.arange(m + 1, w)
    flat, rows = ext.ravel(), full * w
    # per chunk: g[k, a, b] = ext[full[k, a], full[k, b]] by one flat take, the pad's
    # identity block, the factors; kept of each its y row z_b and A rows z_A (contiguous)
    zb = np.empty((n_groups, size))
    za = np.empty((n_groups, nin, size))
    k = min(GAINS_CHUNK, n_groups)
    index, g = np.empty((k, q, q), int), np.empty((k, q, q))
    for lo in range(0, n_groups, GAINS_CHUNK):
        hi = min(lo + GAINS_CHUNK, n_groups)
        part, gk = index[:hi - lo], g[:hi - lo]
        np.add(rows[lo:hi, :, None], full[lo:hi, None, :], out=part)
        flat.take(part, out=gk, mode="clip")    # in range: "clip" writes out unbuffered
        gk[:, j, j] += pad[lo:hi]
        try:
            low = np.linalg.cholesky(gk)
        except np.linalg.LinAlgError:
            raise AnalysisError("a structure's lag columns are collinear: its gains cannot "
                                "be estimated") from None
        zb[lo:hi] = low[:, size, :size]
        za[lo:hi] = low[:, size + 1:, :size]
    # each structure's sums down its group's first p rows (the running sums along the
    # last axis add the same products in the same order as down the rows)
    last = s[:, 1::2].sum(axis=1) - 1                                 # p - 1
    p = last + 1
    s2 = (float(gram[m, m]) - np.cumsum(zb ** 2, axis=1)[inv, last]) / (n - p - n_off)
    gains = np.cumsum(za * zb[:, None, :], axis=2)[inv, :, last]
    covs = np.cumsum(za[:, :, None, :] * za[:, None, :, :], axis=3)[inv, :, :, last]
    return gains, s2[:, None, None] * covs


def buckland(gains: np.ndarray, covs: np.ndarray, weights: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """The model-averaged gains and their covariance, Buckland et al. (1997).

    ``g = sum_s w_s g_s``; ``SE_c = sum_s w_s sqrt(Var_s,c + (g_s,c - g_c)^2)``. The
    off-diagonal follows the mixture covariance ``sum_s w_s (V_s + (g_s - g)(g_s - g)')``
    rescaled to those standard errors.

    Parameters
    ----------
    gains : ndarray (S, C)
    covs : ndarray (S, C, C)
    weights : ndarray (S,), summing to 1

    Returns
    -------
    (ndarray (C,), ndarray (C, C))
    """
    w = np.asarray(weights, dtype=float)
    g = w @ gains
    dev = gains - g
    var = np.diagonal(covs, axis1=1, axis2=2)
    se = w @ np.sqrt(np.clip(var, 0, None) + dev ** 2)
    mix = np.einsum("s,scd->cd", w, covs + dev[:, :, None] * dev[:, None, :])
    d = np.sqrt(np.clip(np.diag(mix), 1e-300, None))
    return g, mix / np.outer(d, d) * np.outer(se, se)


def mixture_bounds(gains: np.ndarray, covs: np.ndarray, weights: np.ndarray,
                   level: float = defaults.GAIN_LEVEL) -> np.ndarray:
    """The ``(1 -+ level) / 2`` quantiles of the mixture ``sum_s w_s N(g_s, Var_s)``.

    Each bound solves ``sum_s w_s Phi((b - g_s) / se_s) = q`` (Turek and Fletcher 2012's
    model-averaged tail area Wald interval), by bisection to 2^-60 of the bracket.

    Returns
    -------
    ndarray (C, 2)
        Low and high bound of every gain.
    """
    from scipy.special import ndtr      # the mixture methods only: not on fit's default path

    w = np.asarray(weights, dtype=float)
    se = np.sqrt(np.clip(np.diagonal(covs, axis1=1, axis2=2), 1e-300, None))    # (S, C)
    z = normal_quantile(0.5 + level / 2)
    q = np.array([0.5 - level / 2, 0.5 + level / 2])
    lo = np.repeat((gains - z * se).min(0)[:, None], 2, axis=1)
    hi = np.repeat((gains + z * se).max(0)[:, None], 2, axis=1)
    for _ in range(60):                          # the bracket halves: 2^-60 of its width
        mid = (lo + hi) / 2
        cdf = np.einsum("s,scb->cb", w, ndtr(
            (mid[None, :, :] - gains[:, :, None]) / se[:, :, None]))
        below = cdf < q[None, :]
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    return (lo + hi) / 2


def gram_average(gram: np.ndarray, rss: np.ndarray, grid: Grid, output: str,
                 inputs: Sequence[str], n: int, n_off: int, *, level: float = defaults.GAIN_LEVEL,
                 tail: float = AVERAGE_TAIL, weights: str = "bic", shape: str = "wald",
                 method: str = "average", fit: np.ndarray | None = None) -> OutputGains:
    """:func:`model_average` from a Gram matrix (:func:`output_gram`, or a pooled one) of
    ``n`` samples and ``n_off`` intercepts, lags 1..``grid.max_lag`` (``fit`` as for
    :func:`criterion_table`)."""
    if shape not in INTERVAL_SHAPES:
        raise AnalysisError(f"shape must be one of {', '.join(INTERVAL_SHAPES)}, "
                            f"got {shape!r}")
    s, w, kept = bic_weights(rss, grid, n, n_off, tail, kind=weights, fit=fit)
    gains, covs = gram_gains(gram, s, len(inputs), n, n_off)
    g, cov = buckland(gains, covs, w)
    bounds = mixture_bounds(gains, covs, w, level) if shape == "mixture" else None
    return OutputGains(output, tuple(inputs), method, g, cov, level,
                       {"weights": weights, "shape": shape, "n_averaged": int(w.size),
                        "weight_kept": kept, "top_weight": float(w[0])}, bounds)


def record(gram: np.ndarray, search, level: float = defaults.GAIN_LEVEL) -> dict:
    """What ``gtawid fit`` records of one output under :data:`RECORD_KEY`: the
    :data:`DEFAULT_METHOD` gains from the search's Gram matrix (:func:`output_gram` of
    the data searched, or the pooled one) and its scored grid.

    Parameters
    ----------
    gram : ndarray (c L + 1, c L + 1)
    search : gtawid.ident.search.SearchResult
        Its ``rss`` table, ``grid``, ``output``, ``inputs``, ``n_samples`` and
        ``n_offsets``.
    level : float

    Returns
    -------
    dict
        :meth:`OutputGains.to_dict` plus ``covariance`` (the gains' covariance, a list
        of rows in input order), JSON-ready.
    """
    weights, shape = AVERAGES[DEFAULT_METHOD]
    g = gram_average(gram, search.rss, search.grid, search.output, search.inputs,
                     search.n_samples, search.n_offsets, level=level, weights=weights,
                     shape=shape, method=DEFAULT_METHOD, fit=search.fit_term())
    return as_record(g)


def as_record(gains: OutputGains) -> dict:
    """What is recorded under :data:`RECORD_KEY` of ``gains``: :meth:`OutputGains.to_dict`
    plus ``covariance`` (the gains' covariance, a list of rows in input order)."""
    return {**gains.to_dict(), "covariance": gains.cov_params().tolist()}
