"""Least-squares fits of moving-average (and ARX) models on a given structure.

:func:`fit_output` fits one output on a fixed structure ``{input: (delay, order)}``;
offsets decide the intercepts:

- ``"joint"``: one intercept per experiment, estimated with the shared coefficients (for a
  single experiment, the ordinary intercept ``b0``);
- ``"individual"``: the paper's two-stage way (Section 5.2): each experiment's own ``b0``
  (``base``) is subtracted first, then the coefficients are fitted without intercept;
- ``"none"``: no intercept.

The result (:class:`OutputFit`) is named as a statsmodels ``RegressionResults``:
``params``, ``bse``, ``cov_params()`` (``scale * normalized_cov_params`` =
``sigma^2 (X'X)^-1`` with ``sigma^2 = RSS / (n - p)``), ``tvalues``, ``pvalues``,
``conf_int(alpha)`` (t distribution with ``n - p`` degrees of freedom), ``summary()``,
``to_frame()`` and ``to_dict()``. It keeps the residuals and the design, so that the
analysis can bootstrap and the diagnostics can test the residuals.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from gtawid import defaults
from gtawid.errors import SearchError
from gtawid.core.model import Channel, OutputModel
from gtawid.core.regressors import LaggedData, stack
from gtawid.core.validate import check_fraction
from gtawid.core.experiment import Experiment

OFFSETS = defaults.OFFSET_MODES + ("none",)


class LeastSquaresInference:
    """t statistics, p-values, confidence intervals, the parameter table and the summary
    of a least-squares fit, as statsmodels names them.

    A fit class mixes this in and provides ``params``, ``bse``, ``df_resid``,
    ``param_names``, ``output``, ``structure``, ``n_samples`` and ``sigma``
    (:class:`OutputFit`; the streamed general model's
    :class:`gtawid.ident.pooled.PooledFit`).
    """

    @property
    def tvalues(self) -> np.ndarray:
        """``params / bse``."""
        return self.params / self.bse

    @property
    def pvalues(self) -> np.ndarray:
        """Two-sided p-values of ``tvalues`` (t distribution, ``df_resid``)."""
        from scipy import stats

        return 2 * stats.t.sf(np.abs(self.tvalues), self.df_resid)

    def conf_int(self, alpha: float = 0.05) -> np.ndarray:
        """``1 - alpha`` confidence intervals of ``params``, shape (p, 2): low, high.

        ``params -+ t(1 - alpha/2, n - p) bse``, as statsmodels OLS ``conf_int``.
        """
        from scipy import stats

        check_fraction(alpha, "alpha", error=SearchError)
        q = stats.t.ppf(1 - alpha / 2, self.df_resid)
        return np.column_stack([self.params - q * self.bse, self.params + q * self.bse])

    def to_frame(self, alpha: float = 0.05) -> "pd.DataFrame":
        """One row per parameter (index ``param_names``): coef, std_err, t, p_value and
        the ``1 - alpha`` interval ci_low, ci_high."""
        import pandas as pd

        ci = self.conf_int(alpha)
        return pd.DataFrame({"coef": self.params, "std_err": self.bse, "t": self.tvalues,
                             "p_value": self.pvalues, "ci_low": ci[:, 0],
                             "ci_high": ci[:, 1]},
                            index=pd.Index(self.param_names, name="parameter"))

    def summary(self, fmt: str = "text", alpha: float = 0.05) -> str:
        """A heading (output, structure, n, sigma) and the :meth:`to_frame` table
        (:func:`gtawid.report.tables.render`, ``fmt`` text, md, csv or latex)."""
        from gtawid.report.tables import render

        struct = ", ".join(f"{u}: d={d}, M={m}" for u, (d, m) in self.structure.items())
        ar = getattr(getattr(self, "model", None), "ar", None)
        if ar is not None:                                   # ARX: its output lags too
            struct = f"na={len(ar)}, {struct}"
        head = (f"{self.output}: {struct}; n = {self.n_samples}, p = {len(self.params)}, "
                f"sigma = {self.sigma:.4g}")
        return head + "\n" + render(self.to_frame(alpha).reset_index(), fmt)


@dataclass(frozen=True, eq=False)
class OutputFit(LeastSquaresInference):
    """A least-squares fit of one output on one structure.

    Attributes
    ----------
    output : str
        Output name.
    structure : dict of str to (int, int)
        ``{input: (delay, order)}``.
    model : OutputModel
        The fitted model (coefficients, intercept(s), sigma, n_samples).
    params : ndarray, shape (p,)
        Estimated parameters, named by ``param_names``.
    param_names : tuple of str
        ``"b0"`` (or ``"b0[<experiment>]"``), then ``"<input>[j]"``, j = 1..M.
    normalized_cov_params : ndarray, shape (p, p)
        ``(X'X)^-1``; :meth:`cov_params` is ``scale`` times it.
    sigma : float
        Residual standard deviation ``sqrt(RSS / (n - p))`` (output units).
    rss : float
        Residual sum of squares (output units squared).
    residuals, fitted, y : ndarray, shape (n,)
        Residuals, fitted values and the fitted target (after any base subtraction).
    design : ndarray, shape (n, p)
        The regressor matrix.
    experiment_of_row : ndarray of str, shape (n,)
        Experiment name of each row.
    sample_index : ndarray of int, shape (n,)
        Sample ``k`` of each row within its experiment.
    """

    output: str
    structure: dict[str, tuple[int, int]]
    model: OutputModel
    params: np.ndarray
    param_names: tuple[str, ...]
    normalized_cov_params: np.ndarray
    sigma: float
    rss: float
    residuals: np.ndarray
    fitted: np.ndarray
    y: np.ndarray
    design: np.ndarray
    experiment_of_row: np.ndarray
    sample_index: np.ndarray

    @property
    def n_samples(self) -> int:
        return int(self.y.shape[0])

    @property
    def df_resid(self) -> int:
        """Residual degrees of freedom ``n - p``."""
        return int(self.design.shape[0] - self.design.shape[1])

    @property
    def scale(self) -> float:
        """``sigma^2 = RSS / (n - p)`` (output units squared)."""
        return self.rss / self.df_resid

    def cov_params(self) -> np.ndarray:
        """Parameter covariance ``sigma^2 (X'X)^-1``, shape (p, p)."""
        return self.scale * self.normalized_cov_params

    @property
    def bse(self) -> np.ndarray:
        """Standard errors of ``params`` (same units as the parameters)."""
        return np.sqrt(np.diag(self.cov_params()))

    def to_dict(self) -> dict:
        """The model's ``models.json`` entry plus ``parameters`` and ``covariance``."""
        d = self.model.to_dict()
        d["parameters"] = list(self.param_names)
        d["covariance"] = self.cov_params().tolist()
        return d


def offset_design(data: LaggedData, offsets: str) -> tuple[np.ndarray, list[str]]:
    """The intercept columns for ``offsets`` and their parameter names."""
    if offsets not in OFFSETS:
        raise SearchError(f"offsets must be one of {', '.join(OFFSETS)}, got {offsets!r}")
    if offsets != "joint":
        return np.zeros((data.n, 0)), []
    if len(data.experiments) == 1:
        return np.ones((data.n, 1)), ["b0"]
    return data.offset_matrix(), [f"b0[{e}]" for e in data.experiments]


def target(data: LaggedData, offsets: str, base: Mapping[str, float] | None) -> np.ndarray:
    """The fitted target: ``y``, or ``y - base[experiment]`` for ``individual`` offsets."""
    if offsets != "individual":
        return data.y
    if base is None:
        raise SearchError("offsets 'individual' needs each experiment's base value b0")
    missing = [e for e in data.experiments if e not in base]
    if missing:
        raise SearchError(f"offsets 'individual': no base value b0 for experiment(s) {missing}")
    b = np.array([base[e] for e in data.experiments])
    return data.y - b[data.group]


def output_model(data: LaggedData, structure: Mapping[str, tuple[int, int]],
                 beta: np.ndarray, n_intercepts: int, *, offsets: str,
                 base: Mapping[str, float] | None, sigma: float,
                 criterion: str | None, na: int | None = None) -> OutputModel:
    """The :class:`OutputModel` of estimated parameters ``beta`` (intercepts first, then
    for ARX (``na`` not None) the ``na`` output-lag weights, then each channel's
    coefficients in input order)."""
    ar = None if na is None else tuple(beta[n_intercepts:n_intercepts + na])
    coefs = beta[n_intercepts + (na or 0):]
    channels, at = {}, 0
    for name in data.inputs:
        d, m = structure[name]
        channels[name] = Channel(d, m, tuple(coefs[at:at + m]))
        at += m
    if offsets == "joint":
        icpt = (float(beta[0]) if len(data.experiments) == 1 else
                {e: float(b) for e, b in zip(data.experiments, beta[:n_intercepts])})
    elif offsets == "individual":      # base: each experiment's level; ARX: b0 = level A(1)
        a1 = 1.0 - float(np.sum(ar or ()))
        icpt = {e: float(base[e]) * a1 if ar else float(base[e]) for e in data.experiments}
    else:
        icpt = 0.0
    return OutputModel(channels=channels, intercept=icpt, sigma=sigma,
                       n_samples=data.n, criterion=criterion, ar=ar)


def fit_lagged(data: LaggedData, structure: Mapping[str, tuple[int, int]], *,
               offsets: str = defaults.FIT_OFFSETS, base: Mapping[str, float] | None = None,
               criterion: str | None = None, ar_lags: np.ndarray | None = None
               ) -> OutputFit:
    """Fit ``structure`` on prepared :class:`LaggedData` (see :func:`fit_output`).

    ``ar_lags`` (N, na), for an ARX output: the output-lag columns ``y(k-1) .. y(k-na)``
    of the same rows (minus each experiment's ``base`` for ``individual`` offsets,
    :func:`gtawid.ident.arx_search.individual_lags`); their weights, named
    ``"<output>[i]"``, follow the intercepts. For ARX, ``base`` is each experiment's
    output level (``b0 / A(1)`` of its own model, what ``individual`` subtracts from the
    output and its lags) and the intercept recorded is ``base * A(1)``.
    """
    structure = {k: (int(structure[k][0]), int(structure[k][1])) for k in data.inputs}
    z, znames = offset_design(data, offsets)
    na = None if ar_lags is None else int(ar_lags.shape[1])
    x = np.hstack([z] + ([] if ar_lags is None else [ar_lags]) + [data.columns(structure)])
    names = (znames + [f"{data.output}[{i}]" for i in range(1, (na or 0) + 1)]
             + [f"{i}[{j}]" for i in data.inputs for j in range(1, structure[i][1] + 1)])
    n, p = x.shape
    if n <= p:
        raise SearchError(f"{data.output}: {n} samples cannot fit {p} parameters")
    y = target(data, offsets, base)
    q, r = np.linalg.qr(x)
    if np.min(np.abs(np.diag(r))) <= 1e-10 * np.max(np.abs(np.diag(r))):
        raise SearchError(f"{data.output}: the regressors are collinear for structure "
                          f"{structure}")
    beta = np.linalg.solve(r, q.T @ y)
    fitted = x @ beta
    resid = y - fitted
    rss = float(resid @ resid)
    s2 = rss / (n - p)
    rinv = np.linalg.solve(r, np.eye(p))
    model = output_model(data, structure, beta, len(znames), offsets=offsets, base=base,
                         sigma=float(np.sqrt(s2)), criterion=criterion, na=na)
    return OutputFit(output=data.output, structure=structure, model=model, params=beta,
                     param_names=tuple(names), normalized_cov_params=rinv @ rinv.T,
                     sigma=float(np.sqrt(s2)),
                     rss=rss, residuals=resid, fitted=fitted, y=y, design=x,
                     experiment_of_row=np.array(data.experiments)[data.group],
                     sample_index=data.rows)


def first_lag(structure: Mapping[str, tuple[int, int]]) -> int:
    """The first lag the regressors of ``structure`` need: 0 when a channel acts at lag 0
    (delay -1), else 1."""
    return 0 if min(d for d, _ in structure.values()) < 0 else 1


def fit_output(experiments: Sequence[Experiment], output: str,
               structure: Mapping[str, tuple[int, int]], *, offsets: str = defaults.FIT_OFFSETS,
               base: Mapping[str, float] | None = None, max_lag: int | None = None,
               criterion: str | None = None) -> OutputFit:
    """Least-squares fit of one output of one or more experiments on a fixed structure.

    Parameters
    ----------
    experiments : sequence of Experiment
        The recordings (rows are stacked; no lag crosses a recording).
    output : str
        Output name, e.g. ``"depression"``.
    structure : mapping of str to (int, int)
        ``{input: (delay, order)}`` in samples.
    offsets : {"joint", "individual", "none"}
        Intercept handling (module docstring).
    base : mapping of str to float, optional
        Each experiment's ``b0`` for ``offsets="individual"`` (output units).
    max_lag : int, optional
        Score the samples ``k >= max_lag`` (the common sample of a search grid); default
        the structure's own longest lag.
    criterion : str, optional
        Recorded in the model.

    Returns
    -------
    OutputFit

    Examples
    --------
    >>> import numpy as np
    >>> from gtawid.core.experiment import Experiment
    >>> rng = np.random.default_rng(0)
    >>> u = rng.normal(size=(2, 300))
    >>> y = 5 + np.r_[0, 0, u[0, :-2]] * 0.5 - np.r_[0, u[1, :-1]]
    >>> exp = Experiment("a", 0.5, u, np.vstack([y, y]), np.ones((2, 300), bool),
    ...                  np.arange(300) * 0.5, operating_point={"current": 0.0,
    ...                                                         "arc_length": 0.0})
    >>> f = fit_output([exp], "depression", {"current": (1, 1), "arc_length": (0, 1)})
    >>> np.round(f.params, 6).tolist()
    [5.0, 0.5, -1.0]
    """
    if max_lag is None:
        max_lag = max(d + m for d, m in structure.values())
    data = stack(experiments, output, max_lag, first_lag(structure))
    return fit_lagged(data, structure, offsets=offsets, base=base, criterion=criterion)
