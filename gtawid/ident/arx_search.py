"""The exhaustive ARX structure search of one output, scored from one Gram matrix.

The ARX model of one output (sign convention of :mod:`gtawid.analysis.arx`)::

    y(k) = b0 + sum_{i=1..na} a_i y(k-i) + sum_c sum_{j=1..M_c} b_cj u_c(k - d_c - j) + e(k)

so that ``A(q) = 1 - sum a_i q^-i`` and the channel's transfer function is
``q^-d_c B_c(q) / A(q)`` with ``B_c(q) = sum_j b_cj q^-j``. The structure is ``na`` in
``0 .. max_na`` (:data:`DEFAULT_MAX_NA`) and, per input, the MA grid's windows
``(d, M)`` (:class:`gtawid.ident.search.Grid`): ``(max_na + 1) * n_windows ** n_inputs``
structures per output, every one scored on the same samples: the ``k`` at which the
grid's longest lag ``max(max_delay + max_order, max_na)`` exists, the output is measured,
and so is every output lag ``y(k-1) .. y(k-max_na)`` (no lag crosses a recording).

The residual sums of squares come from one Gram matrix of the centred columns
``[y(k-1) .. y(k-max_na) | u lags | y]`` (intercepts removed by centring as for MA,
:func:`gtawid.ident.search.centred`): the output lags enter nested (``na`` of them, always
the first ``na``), so for each ``na`` their block is partialled out of the Gram matrix
(one Cholesky factor, ``S = G[r, r] - G[r, a] G[a, a]^-1 G[a, r]``) and the MA kernel
(:func:`gtawid.ident.search.gram_table`) scores every input structure on the Schur
complement ``S``. ``na = 0`` is the MA table on the ARX common sample.

The criteria are the MA search's (:mod:`gtawid.ident.criteria`) with ``p = intercepts + na
+ sum M_c``: aic and bic take the smallest over the whole table; ``ftest`` runs the MA
procedure at ``na = 0`` and then grows ``na`` one at a time while the added output lag is
significant at ``alpha`` (the nested pair: the same input structure with ``na`` and
``na + 1`` lags), the input structure searched again by the procedure (started from the
previous one) at every ``na`` accepted.

The search takes the table one ``na`` at a time (:func:`arx_tables`) and keeps of it the
best ``top`` structures over all ``na`` and the table of the chosen ``na``: the whole
table is ``max_na + 1`` times that (for three inputs on the default grid, 59 million
structures per ``na``, 0.47 GB each), so memory is bounded by three tables of one ``na``
whatever ``max_na``.

This module owns the ARX data (:class:`ArxData`, :func:`arx_stack`), the RSS tables
(:func:`arx_tables`, :func:`arx_rss_table`), the search (:func:`search_arx`) and its
result (:class:`ArxSearchResult`, a :class:`~gtawid.ident.search.SearchResult` with
``na``).
"""

from __future__ import annotations

import logging
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from gtawid import defaults
from gtawid.core.experiment import Experiment
from gtawid.core.model import check_max_na
from gtawid.core.regressors import LaggedData, lag_matrix, stack
from gtawid.core.validate import check_choice, check_fraction, check_int
from gtawid.errors import SearchError
from gtawid.ident.criteria import (CRITERIA, DEFAULT_CRITERION, f_test, fit_term,
                                   flat_structure, ftest_select, information_criterion,
                                   n_params_table, penalty)
from gtawid.ident.search import (Grid, SearchResult, centred, check_data, gram_table,
                                 n_offsets, rss_and_gram, smallest)

log = logging.getLogger("gtawid")

DEFAULT_MAX_NA = defaults.ARX_MAX_NA
""":data:`gtawid.defaults.ARX_MAX_NA`."""


@dataclass(frozen=True, eq=False)
class ArxData:
    """Stacked regressors of one output for ARX: the input lags and the output lags.

    Attributes
    ----------
    data : LaggedData
        The input lags (``data.max_lag`` = the grid's ``max_lag``) on the ARX common
        sample.
    ylags : ndarray, shape (N, max_na)
        ``ylags[r, i-1] = y(k_r - i)`` (output units), every one measured.
    """

    data: LaggedData
    ylags: np.ndarray

    @property
    def max_na(self) -> int:
        return int(self.ylags.shape[1])

    @property
    def n(self) -> int:
        return self.data.n


def arx_stack(experiments: Sequence[Experiment], output: str, max_lag: int,
              max_na: int = DEFAULT_MAX_NA, first_lag: int = 1) -> ArxData:
    """The ARX common sample of ``output`` over ``experiments`` (module docstring): input
    lags ``first_lag .. max_lag`` (the grid's ``max_lag``; ``first_lag`` 0 for a
    same-sample channel, :func:`gtawid.core.regressors.stack`) and output lags
    ``1 .. max_na``.

    Raises
    ------
    SearchError
        As :func:`gtawid.core.regressors.stack`.
    """
    max_na = check_max_na(max_na)
    start = max(max_lag, max_na)
    data = stack(experiments, output, start, first_lag)
    ys = []
    for g, exp in enumerate(experiments):
        j = exp.output_names.index(output)
        y = np.where(exp.measured[j], exp.outputs[j], np.nan)
        ys.append(lag_matrix(y, range(1, max_na + 1), data.rows[data.group == g]))
    ylags = np.concatenate(ys) if ys else np.zeros((0, max_na))
    keep = np.all(np.isfinite(ylags), axis=1)
    data = LaggedData(data.output, data.inputs, data.experiments, data.y[keep],
                      data.lags[keep][:, :, :max_lag + 1 - first_lag], data.group[keep],
                      data.rows[keep], max_lag, data.measured, first_lag)
    return ArxData(data, ylags[keep])


def centred_ylags(ad: ArxData, na: int, offsets: str,
                  base: Mapping[str, float] | None) -> np.ndarray:
    """The first ``na`` output lags as the fit uses them: minus each experiment's ``b0``
    for ``individual`` offsets, centred per experiment for ``joint`` (as
    :func:`gtawid.ident.search.centred` treats the target), raw for ``none``."""
    data, a = ad.data, ad.ylags[:, :na]
    if offsets == "individual":
        return a - np.array([base[e] for e in data.experiments])[data.group][:, None]
    if offsets == "joint":
        counts = np.maximum(np.bincount(data.group, minlength=len(data.experiments)), 1)
        sums = np.zeros((len(data.experiments), na))
        np.add.at(sums, data.group, a)
        return a - (sums / counts[:, None])[data.group]
    return a


def individual_lags(ad: ArxData, na: int, offsets: str,
                    base: Mapping[str, float] | None) -> np.ndarray:
    """The output-lag columns of the fit's design (intercepts not partialled out):
    ``y(k-i) - b0_e`` for ``individual`` offsets, else ``y(k-i)``."""
    if offsets == "individual":
        return centred_ylags(ad, na, offsets, base)
    return ad.ylags[:, :na]


def arx_rss_table(ad: ArxData, grid: Grid, *, offsets: str = defaults.FIT_OFFSETS,
                  base: Mapping[str, float] | None = None) -> np.ndarray:
    """The RSS of every ARX structure, shape ``(max_na+1,) + (max_delay+1, max_order) *
    n_inputs``: ``rss[na, d1, M1-1, d2, M2-1, ...]`` in output units squared (the tables
    of :func:`arx_tables`, stacked).

    Raises
    ------
    SearchError
        As :func:`arx_tables`.
    """
    return np.stack(list(arx_tables(ad, grid, offsets=offsets, base=base)))


def arx_tables(ad: ArxData, grid: Grid, *, offsets: str = defaults.FIT_OFFSETS,
               base: Mapping[str, float] | None = None) -> Iterator[np.ndarray]:
    """The RSS table of each ``na = 0 .. max_na`` in turn, shape ``(max_delay+1,
    max_order) * n_inputs`` (``rss[d1, M1-1, ...]`` with ``na`` output lags, output
    units squared); the data are checked before the first.

    Raises
    ------
    SearchError
        As :func:`gtawid.ident.search.rss_table`; also when the output lags are
        collinear (a constant or periodic output) or the largest candidate has as many
        parameters as there are samples.
    """
    return _tables(ad, grid, *_checked_gram(ad, grid, offsets, base), offsets, base)


def _checked_gram(ad: ArxData, grid: Grid, offsets: str,
                  base: Mapping[str, float] | None) -> tuple[np.ndarray, np.ndarray]:
    """The Gram matrix of the unit-norm centred columns ``[y lags | u lags | y]`` and
    their norms, once the data are checked (:func:`arx_tables`)."""
    data = ad.data
    if data.max_lag != grid.max_lag:
        raise SearchError(f"the ARX data were built for the grid of longest lag "
                          f"{data.max_lag}, not {grid.max_lag}")
    x, y = centred(data, offsets, base)
    check_data(data, grid, offsets, x)
    n_in, max_na = len(data.inputs), ad.max_na
    p_max = n_offsets(data, offsets) + max_na + n_in * grid.max_order
    if data.n <= p_max:
        raise SearchError(f"grid too large for the data: output {data.output!r} has "
                          f"{data.n} scored samples but the largest ARX candidate has "
                          f"{p_max} parameters (max_na {max_na}); use a smaller grid or "
                          "max_na")
    a = np.hstack([centred_ylags(ad, max_na, offsets, base), x, y[:, None]])
    norms = np.sqrt(np.sum(a ** 2, axis=0))
    a = a / np.where(norms > 0, norms, 1.0)
    return a.T @ a, norms


def _tables(ad: ArxData, grid: Grid, G: np.ndarray, norms: np.ndarray, offsets: str,
            base: Mapping[str, float] | None) -> Iterator[np.ndarray]:
    """:func:`arx_tables` from the checked Gram matrix and norms; the ``na = 0`` table is
    the MA search's (:func:`gtawid.ident.search.rss_and_gram`, kept for the MA searches
    of a :func:`~gtawid.ident.search.shared_tables` block)."""
    data, max_na, n_in = ad.data, ad.max_na, len(ad.data.inputs)
    rest = slice(max_na, None)
    yield rss_and_gram(data, grid, offsets, base, checked=True)[0]   # checked above
    for na in range(1, max_na + 1):
        try:
            C = np.linalg.cholesky(G[:na, :na])
        except np.linalg.LinAlgError:
            C = None
        if C is None or not np.all(np.diag(C) ** 2 > 1e-10):
            raise SearchError(f"output {data.output!r}: its lags 1..{na} are "
                              "collinear over the scored samples (a constant or "
                              "periodic output); use a smaller max_na")
        V = np.linalg.solve(C, G[:na, rest])
        S = G[rest, rest] - V.T @ V
        s = np.sqrt(np.maximum(np.diag(S), 0.0))
        if not np.all(s[:-1] > 1e-7):
            raise SearchError(f"output {data.output!r}: an input lag is explained by the "
                              f"output's lags 1..{na} (no excitation left to identify)")
        scale = np.where(s > 0, s, 1.0)
        yield gram_table(S / np.outer(scale, scale), norms[rest] * s, n_in, grid)


@dataclass(frozen=True, eq=False)
class ArxSearchResult(SearchResult):
    """The scored ARX grid of one output and the structure a criterion chose.

    As :class:`~gtawid.ident.search.SearchResult`, with ``max_na`` and the chosen ``na``;
    ``structure`` is the chosen input structure. ``rss`` is the table of the chosen
    ``na`` (``rss[d1, M1-1, ...]``, every input structure with ``na`` output lags; the
    other ``na``'s are not kept, module docstring); ``ranked``: the best structures over
    every ``na`` by ``ranked_by`` (the criterion; bic for ftest), at most the search's
    ``top``, as flat indices of the whole table ``(max_na+1,) + rss.shape`` and their
    RSS.
    """

    max_na: int = DEFAULT_MAX_NA
    na: int = 0
    ranked: tuple[np.ndarray, np.ndarray] = field(
        default_factory=lambda: (np.zeros(0, int), np.zeros(0)))
    ranked_by: str = "bic"

    @property
    def n_structures(self) -> int:
        return int(self.rss.size) * (self.max_na + 1)

    def n_params(self) -> np.ndarray:
        """The parameters of every structure of ``rss`` (the chosen ``na``'s)."""
        return super().n_params() + self.na

    def criterion_values(self, kind: str) -> np.ndarray:
        """``aic`` or ``bic`` of every structure of ``rss`` (the chosen ``na``'s)."""
        return information_criterion(self.rss, self.n_params(), self.n_samples, kind,
                                     self.fit_term())

    def top_rows(self, k: int = 10, kind: str | None = None) -> list[dict]:
        """The ``k`` best structures over every ``na`` (at most those ``ranked``), by
        ``ranked_by``: as :meth:`SearchResult.top_rows` with a column ``na`` after
        ``rank``.

        Raises
        ------
        SearchError
            ``kind`` is not ``ranked_by`` (the others are not kept).
        """
        if kind not in (None, self.ranked_by):
            raise SearchError(f"the ARX search ranked its structures by {self.ranked_by}, "
                              f"not {kind}")
        order, r = self.ranked[0][:k], self.ranked[1][:k]
        shape = (self.max_na + 1,) + self.rss.shape
        ix = np.unravel_index(order, shape)
        p = n_params_table(self.grid, len(self.inputs), self.n_offsets)
        p = np.broadcast_to(p, self.rss.shape)[ix[1:]] + ix[0]
        aic, bic = (information_criterion(r, p, self.n_samples, c) for c in ("aic", "bic"))
        chosen = (self.na,) + tuple(v for i in self.inputs for v in self.structure[i])
        rows = []
        for j in range(order.size):
            s = (int(ix[0][j]),) + flat_structure(tuple(i[j] for i in ix[1:]))
            row = {"rank": j + 1, "na": s[0]}
            for c, name in enumerate(self.inputs):
                row[f"d_{name}"], row[f"M_{name}"] = s[1 + 2 * c], s[2 + 2 * c]
            row.update(p=int(p[j]), rss=float(r[j]),
                       sigma=float(np.sqrt(r[j] / (self.n_samples - p[j]))),
                       aic=float(aic[j]), bic=float(bic[j]), chosen=s == chosen)
            rows.append(row)
        return rows

    def to_dict(self, k: int = 10) -> dict:
        """:meth:`SearchResult.to_dict` with ``max_na`` and the chosen ``na``."""
        return {**super().to_dict(k), "model_class": "arx", "max_na": self.max_na,
                "na": self.na}


def _ranked(kept: tuple[np.ndarray, np.ndarray, np.ndarray], values: np.ndarray,
            table: np.ndarray, offset: int, top: int
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ``top`` best of ``kept`` (flat indices, criterion values, RSS; ranked, of
    lower indices) and of one more table (its criterion ``values``, its first flat index
    ``offset``), ranked as :func:`gtawid.ident.search.smallest` ranks the whole."""
    local = smallest(values.ravel(), top)
    idx = np.concatenate([kept[0], local + offset])
    vals = np.concatenate([kept[1], values.ravel()[local]])
    rss = np.concatenate([kept[2], table.ravel()[local]])
    pick = smallest(vals, top)
    return idx[pick], vals[pick], rss[pick]


def search_arx(ad: ArxData, grid: Grid = Grid(), *, criterion: str = DEFAULT_CRITERION,
               alpha: float = defaults.FTEST_ALPHA, offsets: str = defaults.FIT_OFFSETS,
               base: Mapping[str, float] | None = None,
               top: int = defaults.FIT_TOP) -> ArxSearchResult:
    """Score every ARX structure of ``grid`` and ``na = 0 .. ad.max_na`` for one output
    and choose one by ``criterion``, one ``na``'s table at a time (module docstring).

    Parameters
    ----------
    ad : ArxData
        :func:`arx_stack` of the experiments, output, grid and ``max_na``.
    grid, criterion, alpha, offsets, base
        As for :func:`gtawid.ident.search.search_output` (the grid of the inputs'
        delays and orders; the criterion chooses ``na`` too, module docstring).
    top : int
        The best structures kept (:attr:`ArxSearchResult.ranked`).

    Returns
    -------
    ArxSearchResult
    """
    check_choice(criterion, "criterion", CRITERIA, error=SearchError)
    check_fraction(alpha, "alpha", error=SearchError)
    n, n_off = ad.n, n_offsets(ad.data, offsets)
    kind = "bic" if criterion == "ftest" else criterion
    pt = n_params_table(grid, len(ad.data.inputs), n_off)
    kept = (np.zeros(0, int), np.zeros(0), np.zeros(0))
    tests, growing = [], criterion == "ftest"
    chosen = None                 # (na, flat structure, its na's table)
    for na, table in enumerate(arx_tables(ad, grid, offsets=offsets, base=base)):
        values = fit_term(table, n)           # the criterion, in one array of the table's
        values += penalty(kind, n) * (pt + na)
        kept = _ranked(kept, values, table, na * table.size, top)
        del values
        if criterion != "ftest":
            if kept[0][0] >= na * table.size:             # the best so far is this na's
                ix = np.unravel_index(int(kept[0][0]) - na * table.size, table.shape)
                chosen = (na, flat_structure(ix), table)
        elif na == 0:
            flat, tests = ftest_select(table, grid, n, n_off, alpha)
            chosen = (0, flat, table)
        elif growing:                 # is the output lag na significant (the same inputs)?
            was, flat, small = chosen
            ix = tuple(v - 1 if i % 2 else v for i, v in enumerate(flat))
            p0 = int(np.broadcast_to(pt, table.shape)[ix]) + was
            pv = (f_test(float(small[ix]), float(table[ix]), p0, p0 + 1, n)[1]
                  if n - p0 - 1 > 0 else 1.0)
            growing = pv < alpha
            if growing:
                tests.append({"from": (was,) + flat, "to": (na,) + flat,
                              "move": "grow na", "p_value": pv, "tests": 1})
                flat, more = ftest_select(table, grid, n, n_off + na, alpha, start=flat)
                tests += more
                chosen = (na, flat, table)
        del table
    na, flat, table = chosen
    inputs = ad.data.inputs
    structure = {name: (flat[2 * c], flat[2 * c + 1]) for c, name in enumerate(inputs)}
    log.info("%s: ARX %s chose na=%d, %s on %d samples", ad.data.output, criterion, na,
             structure, n)
    return ArxSearchResult(output=ad.data.output, inputs=tuple(inputs), grid=grid,
                           n_samples=n, n_offsets=n_off, rss=table, criterion=criterion,
                           alpha=alpha, structure=structure, tests=tests,
                           max_na=ad.max_na, na=na, ranked=(kept[0], kept[2]),
                           ranked_by=kind)
