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

This module owns the ARX data (:class:`ArxData`, :func:`arx_stack`), the RSS table
(:func:`arx_rss_table`), the search (:func:`search_arx`) and its result
(:class:`ArxSearchResult`, a :class:`~gtawid.ident.search.SearchResult` with ``na``).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from gtawid import defaults
from gtawid.core.experiment import Experiment
from gtawid.core.regressors import LaggedData, lag_matrix, stack
from gtawid.core.validate import check_choice, check_fraction, check_int
from gtawid.errors import SearchError
from gtawid.ident.criteria import (CRITERIA, DEFAULT_CRITERION, f_test, flat_structure,
                                   ftest_select, information_criterion, n_params_table)
from gtawid.ident.search import (Grid, SearchResult, centred, check_data, gram_table,
                                 n_offsets, smallest)

log = logging.getLogger("gtawid")

DEFAULT_MAX_NA = defaults.ARX_MAX_NA
""":data:`gtawid.defaults.ARX_MAX_NA`."""


def check_max_na(max_na: int) -> int:
    """``max_na`` as an int >= 0 (a :class:`SearchError` otherwise)."""
    return check_int(max_na, "max_na", 0, whole=True, error=SearchError)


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
              max_na: int = DEFAULT_MAX_NA) -> ArxData:
    """The ARX common sample of ``output`` over ``experiments`` (module docstring): input
    lags ``1 .. max_lag`` (the grid's ``max_lag``) and output lags ``1 .. max_na``.

    Raises
    ------
    SearchError
        As :func:`gtawid.core.regressors.stack`.
    """
    max_na = check_max_na(max_na)
    start = max(max_lag, max_na)
    data = stack(experiments, output, start)
    ys = []
    for g, exp in enumerate(experiments):
        j = exp.output_names.index(output)
        y = np.where(exp.measured[j], exp.outputs[j], np.nan)
        ys.append(lag_matrix(y, range(1, max_na + 1), data.rows[data.group == g]))
    ylags = np.concatenate(ys) if ys else np.zeros((0, max_na))
    keep = np.all(np.isfinite(ylags), axis=1)
    data = LaggedData(data.output, data.inputs, data.experiments, data.y[keep],
                      data.lags[keep][:, :, :max_lag], data.group[keep],
                      data.rows[keep], max_lag, data.measured)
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


def arx_rss_table(ad: ArxData, grid: Grid, *, offsets: str = "joint",
                  base: Mapping[str, float] | None = None) -> np.ndarray:
    """The RSS of every ARX structure, shape ``(max_na+1,) + (max_delay+1, max_order) *
    n_inputs``: ``rss[na, d1, M1-1, d2, M2-1, ...]`` in output units squared.

    Raises
    ------
    SearchError
        As :func:`gtawid.ident.search.rss_table`; also when the output lags are
        collinear (a constant or periodic output) or the largest candidate has as many
        parameters as there are samples.
    """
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
    G = a.T @ a
    out = np.empty((max_na + 1,) + (grid.max_delay + 1, grid.max_order) * n_in)
    rest = slice(max_na, None)
    for na in range(max_na + 1):
        S = G[rest, rest]
        if na:
            try:
                C = np.linalg.cholesky(G[:na, :na])
            except np.linalg.LinAlgError:
                C = None
            if C is None or not np.all(np.diag(C) ** 2 > 1e-10):
                raise SearchError(f"output {data.output!r}: its lags 1..{na} are "
                                  "collinear over the scored samples (a constant or "
                                  "periodic output); use a smaller max_na")
            V = np.linalg.solve(C, G[:na, rest])
            S = S - V.T @ V
        s = np.sqrt(np.maximum(np.diag(S), 0.0))
        if not np.all(s[:-1] > 1e-7):
            raise SearchError(f"output {data.output!r}: an input lag is explained by the "
                              f"output's lags 1..{na} (no excitation left to identify)")
        scale = np.where(s > 0, s, 1.0)
        out[na] = gram_table(S / np.outer(scale, scale), norms[rest] * s, n_in, grid)
    return out


@dataclass(frozen=True, eq=False)
class ArxSearchResult(SearchResult):
    """The scored ARX grid of one output and the structure a criterion chose.

    As :class:`~gtawid.ident.search.SearchResult`, with ``rss[na, d1, M1-1, ...]``,
    ``max_na`` and the chosen ``na``; ``structure`` is the chosen input structure.
    """

    max_na: int = DEFAULT_MAX_NA
    na: int = 0

    def n_params(self) -> np.ndarray:
        p = n_params_table(self.grid, len(self.inputs), self.n_offsets)
        nas = np.arange(self.max_na + 1).reshape((-1,) + (1,) * p.ndim)
        return np.broadcast_to(p[None] + nas, self.rss.shape)

    def top_rows(self, k: int = 10, kind: str | None = None) -> list[dict]:
        """The ``k`` best structures by ``kind`` (default: bic for ftest), ranked: as
        :meth:`SearchResult.top_rows` with a column ``na`` after ``rank``."""
        kind = kind or ("bic" if self.criterion == "ftest" else self.criterion)
        order = smallest(self.criterion_values(kind).ravel(), k)
        chosen = (self.na,) + tuple(v for i in self.inputs for v in self.structure[i])
        p, r = self.n_params().ravel()[order], self.rss.ravel()[order]
        aic, bic = (information_criterion(r, p, self.n_samples, c) for c in ("aic", "bic"))
        rows = []
        for j in range(order.size):
            ix = np.unravel_index(order[j], self.rss.shape)
            s = flat_structure(ix[1:])
            row = {"rank": j + 1, "na": int(ix[0])}
            for c, name in enumerate(self.inputs):
                row[f"d_{name}"], row[f"M_{name}"] = s[2 * c], s[2 * c + 1]
            row.update(p=int(p[j]), rss=float(r[j]),
                       sigma=float(np.sqrt(r[j] / (self.n_samples - p[j]))),
                       aic=float(aic[j]), bic=float(bic[j]),
                       chosen=(int(ix[0]),) + s == chosen)
            rows.append(row)
        return rows

    def to_dict(self, k: int = 10) -> dict:
        """:meth:`SearchResult.to_dict` with ``max_na`` and the chosen ``na``."""
        return {**super().to_dict(k), "model_class": "arx", "max_na": self.max_na,
                "na": self.na}


def choose_arx(rss: np.ndarray, grid: Grid, n: int, n_off: int, criterion: str,
               alpha: float = 0.05) -> tuple[int, tuple[int, ...], list[dict]]:
    """``(na, flat input structure, F-tests)`` that ``criterion`` picks (module
    docstring) from an ARX RSS table."""
    check_choice(criterion, "criterion", CRITERIA, error=SearchError)
    check_fraction(alpha, "alpha", error=SearchError)
    n_in = (rss.ndim - 1) // 2
    if criterion != "ftest":
        p = n_params_table(grid, n_in, n_off)
        p = p[None] + np.arange(rss.shape[0]).reshape((-1,) + (1,) * p.ndim)
        vals = information_criterion(rss, np.broadcast_to(p, rss.shape), n, criterion)
        ix = np.unravel_index(int(np.argmin(vals)), rss.shape)
        return int(ix[0]), flat_structure(ix[1:]), []
    na = 0
    s, tests = ftest_select(rss[0], grid, n, n_off, alpha)
    pt = n_params_table(grid, n_in, n_off)
    while na + 1 < rss.shape[0]:
        ix = tuple(v - 1 if i % 2 else v for i, v in enumerate(s))
        p0 = int(np.broadcast_to(pt, rss.shape[1:])[ix]) + na
        if n - p0 - 1 <= 0:
            break
        pv = f_test(float(rss[(na,) + ix]), float(rss[(na + 1,) + ix]), p0, p0 + 1, n)[1]
        if pv >= alpha:
            break
        tests.append({"from": (na,) + s, "to": (na + 1,) + s, "move": "grow na",
                      "p_value": pv, "tests": 1})
        na += 1
        s, more = ftest_select(rss[na], grid, n, n_off + na, alpha, start=s)
        tests += more
    return na, s, tests


def search_arx(ad: ArxData, grid: Grid = Grid(), *, criterion: str = DEFAULT_CRITERION,
               alpha: float = 0.05, offsets: str = "joint",
               base: Mapping[str, float] | None = None) -> ArxSearchResult:
    """Score every ARX structure of ``grid`` and ``na = 0 .. ad.max_na`` for one output
    and choose one by ``criterion``.

    Parameters
    ----------
    ad : ArxData
        :func:`arx_stack` of the experiments, output, grid and ``max_na``.
    grid, criterion, alpha, offsets, base
        As for :func:`gtawid.ident.search.search_output` (the grid of the inputs'
        delays and orders; the criterion chooses ``na`` too, module docstring).

    Returns
    -------
    ArxSearchResult
    """
    table = arx_rss_table(ad, grid, offsets=offsets, base=base)
    n, n_off = ad.n, n_offsets(ad.data, offsets)
    na, flat, tests = choose_arx(table, grid, n, n_off, criterion, alpha)
    inputs = ad.data.inputs
    structure = {name: (flat[2 * c], flat[2 * c + 1]) for c, name in enumerate(inputs)}
    log.info("%s: ARX %s chose na=%d, %s on %d samples", ad.data.output, criterion, na,
             structure, n)
    return ArxSearchResult(output=ad.data.output, inputs=tuple(inputs), grid=grid,
                           n_samples=n, n_offsets=n_off, rss=table, criterion=criterion,
                           alpha=alpha, structure=structure, tests=tests,
                           max_na=ad.max_na, na=na)
