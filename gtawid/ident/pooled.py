"""The general (pooled) model streamed over experiments: bounded memory, any number of welds.

The stacked general model (:func:`gtawid.ident.identify.identify`) builds one regressor
row per scored sample of every experiment and, for ``joint`` offsets, one intercept
column per experiment: its memory grows with the square of the number of welds. The
search and the fit need much less. With each experiment's lag columns ``X_e`` and target
``y_e`` centred on their own means (which removes its intercept ``b0_e`` exactly, by
Frisch-Waugh-Lovell), the pooled normal equations are a sum over experiments::

    A_e = [ X_e - 1 xbar_e' | y_e - ybar_e ]          (n_e x (c L + 1), one experiment)
    G   = sum_e A_e' A_e                               (c L + 1)^2, whatever the welds

    beta  = G[w, w]^-1 G[w, y]                         w: the structure's lag columns
    RSS   = G[y, y] - G[y, w] beta,      sigma^2 = RSS / (n - E - p)
    b0_e  = ybar_e - xbar_e[w]' beta,    Var(b0_e) = sigma^2 / n_e + xbar_e[w]' Cov(beta) xbar_e[w]

(``ybar_e`` is uncorrelated with ``beta``, which depends on the centred target only.)
``individual`` offsets subtract each experiment's own ``b0_e`` instead and centre
nothing. So one pass keeps a :class:`PooledGram` (a fixed-size matrix, summed with ``+``)
and per experiment a :class:`WeldMoments` (its count and means); the search is the same
kernel as every other (:func:`gtawid.ident.search.gram_table`) and the fit follows from
the same matrix (:func:`fit_pooled`). Partial sums add in any grouping, so the sum can be
a tree reduction over workers.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from gtawid import defaults
from gtawid.core.experiment import Experiment
from gtawid.core.model import Channel, OutputModel
from gtawid.core.regressors import stack
from gtawid.errors import SearchError
from gtawid.ident.fit import LeastSquaresInference
from gtawid.ident.search import (DEFAULT_CRITERION, Grid, SearchResult, centred,
                                 check_excitation, gram_table, search_table)


@dataclass(frozen=True, eq=False)
class WeldMoments:
    """What one experiment contributes to the offsets of a pooled model.

    Attributes
    ----------
    name : str
        Experiment name.
    n : int
        Scored samples.
    x_mean : ndarray, shape (n_inputs * max_lag,)
        Mean of each lag column, input-major (A, mm).
    y_mean : float
        Mean of the output (output units).
    """

    name: str
    n: int
    x_mean: np.ndarray
    y_mean: float


@dataclass(frozen=True, eq=False)
class PooledGram:
    """The Gram matrix of the centred lag columns and target, summed over experiments.

    Attributes
    ----------
    output : str
        Output name.
    inputs : tuple of str
        Input names; the lag columns are input-major, lags 1..max_lag.
    max_lag : int
        Longest lag (samples), the grid's.
    offsets : {"joint", "individual"}
        How the intercepts were removed.
    gram : ndarray, shape (n_inputs * max_lag + 1, n_inputs * max_lag + 1)
        ``sum_e A_e' A_e``; the last row and column are the target.
    n : int
        Scored samples over all experiments.
    n_experiments : int
        Experiments summed.
    peak : ndarray, shape (n_inputs,)
        Largest ``|u_c|`` over the scored samples (A, mm), for the excitation check.
    """

    output: str
    inputs: tuple[str, ...]
    max_lag: int
    offsets: str
    gram: np.ndarray
    n: int
    n_experiments: int
    peak: np.ndarray

    def __add__(self, other: "PooledGram") -> "PooledGram":
        key = (self.output, self.inputs, self.max_lag, self.offsets)
        if key != (other.output, other.inputs, other.max_lag, other.offsets):
            raise SearchError(f"cannot pool {key} with "
                              f"{(other.output, other.inputs, other.max_lag, other.offsets)}")
        return PooledGram(self.output, self.inputs, self.max_lag, self.offsets,
                          self.gram + other.gram, self.n + other.n,
                          self.n_experiments + other.n_experiments,
                          np.maximum(self.peak, other.peak))

    @property
    def n_offsets(self) -> int:
        """Intercepts estimated with the coefficients (one per experiment for joint)."""
        return self.n_experiments if self.offsets == "joint" else 0


def accumulate(exp: Experiment, output: str, max_lag: int, offsets: str = defaults.FIT_OFFSETS,
               base: float | None = None, gram: np.ndarray | None = None
               ) -> tuple[PooledGram, WeldMoments]:
    """One experiment's term of the pooled Gram matrix and its moments.

    Parameters
    ----------
    exp : Experiment
        One recording (its training part, if some is held out).
    output : str
        Output name.
    max_lag : int
        The grid's longest lag (samples): the scored samples are ``k >= max_lag``.
    offsets : {"joint", "individual"}
        ``joint``: centre on the experiment's means; ``individual``: subtract ``base``.
    base : float, optional
        The experiment's own ``b0`` (output units), for ``individual``.
    gram : ndarray, optional
        The term itself when it is already computed: the Gram matrix of ``exp``'s lag
        columns and target centred as ``offsets`` and ``base`` say (the search of
        ``exp`` alone with these offsets has it, :attr:`SearchResult.gram`); only the
        moments are computed then.

    Returns
    -------
    (PooledGram, WeldMoments)
    """
    if offsets not in defaults.OFFSET_MODES:
        raise SearchError(f"offsets must be joint or individual, got {offsets!r}")
    data = stack([exp], output, max_lag)
    if gram is None:
        x, y = centred(data, offsets, None if base is None else {exp.name: base})
        a = np.hstack([x, y[:, None]])
        gram = a.T @ a
    flat = data.lags.reshape(data.n, -1)
    peak = (np.max(np.abs(data.lags), axis=(0, 2)) if data.n
            else np.zeros(len(data.inputs)))
    moments = WeldMoments(exp.name, data.n,
                          flat.mean(axis=0) if data.n else np.zeros(flat.shape[1]),
                          float(data.y.mean()) if data.n else 0.0)
    return (PooledGram(output, data.inputs, max_lag, offsets, gram, data.n, 1, peak),
            moments)


def pooled_search(pooled: PooledGram, grid: Grid, *, criterion: str = DEFAULT_CRITERION,
                  alpha: float = defaults.FTEST_ALPHA) -> SearchResult:
    """Score every structure of ``grid`` on the pooled samples and choose one.

    The same RSS table as :func:`gtawid.ident.search.rss_table` on the stacked rows
    (equal up to rounding), from the summed Gram matrix.

    Raises
    ------
    SearchError
        Fewer samples than the largest candidate's parameters, a constant input, two
        collinear inputs.
    """
    if grid.max_lag != pooled.max_lag:
        raise SearchError(f"the pooled Gram matrix was built for lags up to "
                          f"{pooled.max_lag}, the grid needs {grid.max_lag}")
    c, k0 = len(pooled.inputs), pooled.n_offsets
    p_max = k0 + c * grid.max_order
    if pooled.n <= p_max:
        raise SearchError(f"grid too large for the data: output {pooled.output!r} has "
                          f"{pooled.n} scored samples over {pooled.n_experiments} "
                          f"experiment(s) but the largest candidate has {p_max} parameters")
    G = pooled.gram
    check_excitation(G[:-1, :-1], pooled.n, pooled.peak, pooled.inputs, pooled.output)
    norms = np.sqrt(np.maximum(np.diag(G), 0.0))
    safe = np.where(norms > 0, norms, 1.0)
    table = gram_table(G / np.outer(safe, safe), norms, c, grid)
    return search_table(table, pooled.output, pooled.inputs, grid, pooled.n, k0,
                        criterion=criterion, alpha=alpha)


@dataclass(frozen=True, eq=False)
class PooledFit(LeastSquaresInference):
    """A least-squares fit of one output of a pooled model, from its Gram matrix.

    Attributes
    ----------
    output : str
        Output name.
    structure : dict of str to (int, int)
        ``{input: (delay, order)}``.
    model : OutputModel
        Coefficients, one intercept per experiment, sigma, n_samples.
    params : ndarray, shape (p,)
        The coefficients (the intercepts are in ``offsets``), named by ``param_names``.
    param_names : tuple of str
        ``"<input>[j]"``, j = 1..M, input by input.
    sigma : float
        ``sqrt(RSS / (n - E - p))`` for joint offsets, ``sqrt(RSS / (n - p))`` else.
    rss : float
        Residual sum of squares (output units squared).
    n_samples : int
        Scored samples over all experiments.
    offsets : dict of str to float
        Each experiment's ``b0`` (output units).
    offsets_bse : dict of str to float
        Their standard errors (joint offsets; 0 for given ``individual`` bases).
    df_resid : int
        Residual degrees of freedom ``n - E - p`` (joint offsets) or ``n - p``; with
        ``bse`` they give ``tvalues``, ``pvalues``, ``conf_int()``, ``to_frame()`` and
        ``summary()`` (:class:`gtawid.ident.fit.LeastSquaresInference`).
    """

    output: str
    structure: dict[str, tuple[int, int]]
    model: OutputModel
    params: np.ndarray
    param_names: tuple[str, ...]
    sigma: float
    rss: float
    n_samples: int
    offsets: dict[str, float]
    offsets_bse: dict[str, float]
    df_resid: int
    _cov: np.ndarray = field(repr=False)

    def cov_params(self) -> np.ndarray:
        """Covariance of ``params``, ``sigma^2 G[w, w]^-1`` (parameter units squared)."""
        return self._cov

    @property
    def bse(self) -> np.ndarray:
        """Standard errors of ``params``."""
        return np.sqrt(np.diag(self._cov))

    def to_dict(self) -> dict:
        """The model's entry (as in ``models.json``) with the coefficients' covariance
        and standard errors and the intercepts' standard errors (``intercept_se``)."""
        d = self.model.to_dict()
        d["parameters"] = list(self.param_names)
        d["covariance"] = self._cov.tolist()
        d["standard_errors"] = self.bse.tolist()
        d["intercept_se"] = dict(self.offsets_bse)
        return d


def lag_columns(inputs: Sequence[str], max_lag: int,
                structure: Mapping[str, tuple[int, int]]) -> np.ndarray:
    """Indices of a structure's lag columns in the input-major ``(c L)`` layout.

    Examples
    --------
    >>> lag_columns(["current", "arc_length"], 5, {"current": (1, 2), "arc_length": (0, 1)})
    array([1, 2, 5])
    """
    cols = []
    for c, name in enumerate(inputs):
        d, m = structure[name]
        if d + m > max_lag:
            raise SearchError(f"{name}: delay {d} + order {m} exceeds the longest lag "
                              f"built, {max_lag}")
        cols.append(c * max_lag + np.arange(d, d + m))
    return np.concatenate(cols)


def fit_pooled(pooled: PooledGram, moments: Sequence[WeldMoments],
               structure: Mapping[str, tuple[int, int]], *,
               base: Mapping[str, float] | None = None,
               criterion: str | None = None) -> PooledFit:
    """Fit ``structure`` on a pooled Gram matrix (module docstring for the formulas).

    Parameters
    ----------
    pooled : PooledGram
        The summed Gram matrix.
    moments : sequence of WeldMoments
        One per experiment summed, in the order the intercepts are reported.
    structure : mapping of str to (int, int)
        ``{input: (delay, order)}``.
    base : mapping of str to float, optional
        The experiments' own ``b0`` (``individual`` offsets).
    criterion : str, optional
        Recorded in the model.

    Raises
    ------
    SearchError
        Collinear regressors, too few samples, moments that do not match the sum.
    """
    from numpy.linalg import LinAlgError        # numpy only: fit starts without scipy

    if len(moments) != pooled.n_experiments or sum(m.n for m in moments) != pooled.n:
        raise SearchError(f"{pooled.output}: {len(moments)} experiment moments do not "
                          f"match the pooled sum of {pooled.n_experiments}")
    structure = {k: (int(structure[k][0]), int(structure[k][1])) for k in pooled.inputs}
    w = lag_columns(pooled.inputs, pooled.max_lag, structure)
    G = pooled.gram
    gww, gwy, gyy = G[np.ix_(w, w)], G[w, -1], float(G[-1, -1])
    n, p = pooled.n, pooled.n_offsets + w.size
    if n <= p:
        raise SearchError(f"{pooled.output}: {n} samples cannot fit {p} parameters")
    scale = np.sqrt(np.diag(gww))
    try:
        if not np.all(scale > 0):
            raise LinAlgError("a zero column")
        factor = np.linalg.cholesky(gww / np.outer(scale, scale))
    except LinAlgError:
        raise SearchError(f"{pooled.output}: the regressors are collinear for structure "
                          f"{structure}") from None
    beta = _cho_solve(factor, gwy / scale) / scale
    rss = max(gyy - float(gwy @ beta), 0.0)
    s2 = rss / (n - p)
    cov = s2 * _cho_solve(factor, np.eye(w.size)) / np.outer(scale, scale)
    names = [m.name for m in moments]
    if pooled.offsets == "joint":
        xbar = np.array([m.x_mean[w] for m in moments])
        b0 = np.array([m.y_mean for m in moments]) - xbar @ beta
        var = s2 / np.array([m.n for m in moments]) + np.einsum("ek,kl,el->e", xbar, cov,
                                                                 xbar)
        offsets = dict(zip(names, b0.tolist()))
        bse = dict(zip(names, np.sqrt(var).tolist()))
    else:
        if base is None or any(k not in base for k in names):
            raise SearchError("offsets 'individual' needs each experiment's base value b0")
        offsets = {k: float(base[k]) for k in names}
        bse = {k: 0.0 for k in names}
    channels, at = {}, 0
    for name in pooled.inputs:
        d, m = structure[name]
        channels[name] = Channel(d, m, tuple(beta[at:at + m]))
        at += m
    sigma = float(np.sqrt(s2))
    model = OutputModel(channels=channels, intercept=offsets, sigma=sigma, n_samples=n,
                        criterion=criterion)
    pnames = tuple(f"{i}[{j}]" for i in pooled.inputs for j in range(1, structure[i][1] + 1))
    return PooledFit(output=pooled.output, structure=structure, model=model, params=beta,
                     param_names=pnames, sigma=sigma, rss=rss, n_samples=n,
                     offsets=offsets, offsets_bse=bse, df_resid=n - p, _cov=cov)


@dataclass(frozen=True, eq=False)
class StackedCovariance:
    """The covariance of a joint-offsets pooled fit over all its parameters, the stacked
    fit's (one intercept per experiment, then the coefficients), made row by row.

    With ``C = Cov(beta)``, ``s2 = RSS / df_resid`` and each experiment's lag means
    ``xbar_e`` (``b0_e = ybar_e - xbar_e' beta``, ``ybar_e`` uncorrelated with ``beta``)::

        Cov(b0_e, b0_f) = s2 / n_e [e = f] + xbar_e' C xbar_f
        Cov(b0_e, beta) = -xbar_e' C,        Cov(beta) = C

    The matrix has ``(E + p)^2`` entries, so it is never held whole: :meth:`rows` makes
    one row at a time (``models.json`` writes it so).
    """

    fit: PooledFit
    xbar: np.ndarray                 # (E, p): each experiment's means of the chosen lags
    n: np.ndarray                    # (E,): scored samples per experiment

    @property
    def shape(self) -> tuple[int, int]:
        k = self.xbar.shape[0] + self.xbar.shape[1]
        return k, k

    def rows(self):
        """Each row as a list of floats, intercepts first."""
        C = self.fit.cov_params()
        s2 = self.fit.rss / self.fit.df_resid
        xc = self.xbar @ C                                    # (E, p)
        for e in range(self.xbar.shape[0]):
            row = self.xbar @ xc[e]
            row[e] += s2 / self.n[e]
            yield row.tolist() + (-xc[e]).tolist()
        for k in range(C.shape[0]):
            yield (-xc[:, k]).tolist() + C[k].tolist()


def stacked_entry(fit: PooledFit, moments: Sequence[WeldMoments], offsets: str) -> dict:
    """The ``models.json`` entry of a pooled fit as the stacked fit writes it: parameters
    named ``b0[<experiment>]`` (``b0`` for one) then the coefficients for joint offsets,
    their covariance (a :class:`StackedCovariance`, written row by row) and standard
    errors; the coefficients alone for individual offsets."""
    d = fit.to_dict()
    del d["intercept_se"]
    if offsets == "joint":
        names = [m.name for m in moments]
        inputs = list(fit.structure)
        w = lag_columns(inputs, len(moments[0].x_mean) // len(inputs), fit.structure)
        d["parameters"] = (["b0"] if len(names) == 1 else [f"b0[{k}]" for k in names]) \
            + list(fit.param_names)
        d["covariance"] = StackedCovariance(fit, np.array([m.x_mean[w] for m in moments]),
                                            np.array([m.n for m in moments], dtype=float))
        d["standard_errors"] = [fit.offsets_bse[k] for k in names] + fit.bse.tolist()
    return d


def _cho_solve(lower: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``x`` with ``L L' x = b`` for the lower Cholesky factor ``L`` (two solves)."""
    return np.linalg.solve(lower.T, np.linalg.solve(lower, b))
