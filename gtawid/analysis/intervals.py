"""Static-gain intervals that know the structure was chosen from the data.

The delta interval of :mod:`gtawid.analysis.uncertainty` treats the selected structure as
known. When the search drops small edge coefficients of an effect interval, the gain is
biased and that interval is too narrow (the benchmark, :mod:`gtawid.studies.intervals`).
This module owns the per-output gain estimates and covariances of the methods that
account for it, on one output's :class:`gtawid.core.regressors.LaggedData`:

- ``window-pad`` (:func:`window_pad`): every selected window ``d+1 .. d+M`` widened by
  ``k`` lags on each side (clipped to lags ``1 .. L`` of the grid, flagged when clipped),
  least squares and the delta method on that window;
- ``average`` (:func:`model_average`; ``average-aic``, ``average-aicc`` with Akaike or
  small-sample Akaike weights): the gain
  averaged over all structures of the grid
  with BIC weights ``w_s = exp(-BIC_s/2) / sum exp(-BIC/2)`` from the search's RSS table,
  and the standard error of Buckland, Burnham and Augustin (1997, Biometrics 53, 603)
  ``SE = sum_s w_s sqrt(Var_s + (g_s - g)^2)``; only the structures holding all but
  :data:`AVERAGE_TAIL` of the weight are refitted (from one Gram matrix);
- ``posterior`` (:func:`posterior`): the posterior of the gain under the kernel-regularized
  FIR of :mod:`gtawid.ident.kernel`, ``a'theta +- z sqrt(sigma^2 a' M^-1 a)``.

The averages (:data:`AVERAGES`) also take Hannan-Quinn weights (``average-hq``) and the
mixture-quantile interval (``-mixture``, :func:`mixture_bounds`); their core, which works
from one Gram matrix (:func:`gram_average`: the stacked data's, :func:`output_gram`, or
the pooled one of the batch path), is :mod:`gtawid.ident.average`, re-exported here. Each returns :class:`OutputGains` (one output's gains, their
covariance, the interval); :func:`gain_intervals` turns one per output into the
:class:`GainIntervals` that ``gtawid rga`` reports (with the relative-gain intervals by the
delta method). :func:`record` makes what ``gtawid fit`` records of the
:data:`DEFAULT_METHOD` under :data:`RECORD_KEY`, and :func:`from_record` reads it back.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import numpy as np

from gtawid import defaults
from gtawid.analysis.uncertainty import (GainIntervals, delta_intervals, gain_covariance,
                                         gain_selector)
from gtawid.core.regressors import LaggedData
from gtawid.errors import AnalysisError, GtawidError
# the averages' core is in ident (gtawid fit records it); re-exported for the analysis API
from gtawid.ident.average import (AVERAGE_MAX, AVERAGE_TAIL, AVERAGES,  # noqa: F401
                                  DEFAULT_METHOD, INTERVAL_SHAPES, RECORD_KEY, WEIGHTS,
                                  OutputGains, bic_weights, buckland, gram_average,
                                  gram_gains, mixture_bounds, output_gram, record)
from gtawid.ident.fit import fit_lagged
from gtawid.ident.search import Grid

METHODS = defaults.INTERVAL_METHODS
"""Interval methods of ``gtawid rga --intervals`` (every average of :data:`AVERAGES`)."""
DEFAULT_PAD = defaults.INTERVAL_PAD
"""Lags added on each side by ``window-pad``."""


def check_pad(pad: int) -> int:
    if isinstance(pad, bool) or not isinstance(pad, (int, np.integer)) or pad < 0:
        raise AnalysisError(f"--pad must be an int >= 0, got {pad!r}")
    return int(pad)


# --------------------------------------------------------------------------- window-pad

def pad_structure(structure: Mapping[str, tuple[int, int]], grid: Grid, pad: int
                  ) -> tuple[dict[str, tuple[int, int]], dict[str, bool]]:
    """Each window ``d+1 .. d+M`` widened to ``d+1-pad .. d+M+pad``, within lags 1..L.

    Returns
    -------
    (dict, dict)
        The widened ``{input: (delay, order)}`` and, per input, whether the grid's edge
        (lag 1 or lag ``grid.max_lag``) cut the widening short.

    Examples
    --------
    >>> pad_structure({"current": (7, 11), "arc_length": (0, 1)}, Grid(25, 15), 2)
    ({'current': (5, 15), 'arc_length': (0, 3)}, {'current': False, 'arc_length': True})
    """
    pad = check_pad(pad)
    out, edge = {}, {}
    for name, (d, m) in structure.items():
        lo, hi = d + 1 - pad, d + m + pad
        edge[name] = lo < 1 or hi > grid.max_lag
        lo, hi = max(lo, 1), min(hi, grid.max_lag)
        out[name] = (lo - 1, hi - lo + 1)
    return out, edge


def window_pad(data: LaggedData, structure: Mapping[str, tuple[int, int]], grid: Grid,
               pad: int = DEFAULT_PAD, *, offsets: str = defaults.FIT_OFFSETS,
               base: Mapping[str, float] | None = None,
               level: float = defaults.GAIN_LEVEL) -> OutputGains:
    """Least squares and the delta method on the selected windows widened by ``pad`` lags.

    Parameters
    ----------
    data : LaggedData
        One output's regressors, built for the grid (``max_lag >= grid.max_lag``): the
        fit uses the search's common sample.
    structure : mapping of str to (int, int)
        The selected ``{input: (delay, order)}``.
    grid : Grid
        The grid searched (its longest lag bounds the widening).
    pad : int
        Lags added on each side (>= 0).
    offsets, base
        As in :func:`gtawid.ident.fit.fit_output`.
    level : float
        Confidence level.
    """
    padded, edge = pad_structure(structure, grid, pad)
    fit = fit_lagged(data, padded, offsets=offsets, base=base)
    return from_fit(fit, data.inputs, "window-pad", level,
                    {"pad": int(pad), "structure": {k: list(v) for k, v in padded.items()},
                     "hit_edge": edge})


def from_fit(fit, inputs: Sequence[str], method: str, level: float = defaults.GAIN_LEVEL,
             info: dict | None = None, *, df: int | None = None) -> OutputGains:
    """The gains of a least-squares :class:`gtawid.ident.fit.OutputFit` and their delta
    covariance ``S C S'`` (``S`` the gain selector).

    With ``df`` (the fit's ``df_resid``) the interval is Student's ``gain +- t_df(level)
    bse``, statsmodels' ``OLSResults.t_test(S).conf_int()``: exact for least squares on
    the true structure with white Gaussian noise. Without it, the normal ``gain +- z bse``
    (:meth:`OutputGains.conf_int`; ``z`` 1.960 against ``t_145`` 1.977 at n = 160).
    """
    sel = gain_selector(fit.param_names, inputs)
    gain, cov = sel @ fit.params, sel @ fit.cov_params() @ sel.T
    bounds = None
    if df is not None:
        from scipy import stats                       # not on fit's path (df is None there)

        q = stats.t.ppf(0.5 + level / 2, df) * np.sqrt(np.diag(cov))
        bounds = np.column_stack([gain - q, gain + q])
    return OutputGains(fit.output, tuple(inputs), method, gain, cov, level, info or {},
                       bounds)


# --------------------------------------------------------------------------- average

def structure_gains(data: LaggedData, structures: np.ndarray, *,
                    offsets: str = defaults.FIT_OFFSETS,
                    base: Mapping[str, float] | None = None, max_lag: int | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares gains and their covariances of many structures from one Gram matrix.

    With the intercepts partialled out (:func:`gtawid.ident.search.centred`), the slope
    coefficients and their covariance equal those of the full regression (Frisch-Waugh);
    ``sigma_s^2 = RSS_s / (n - p_s)`` with the intercepts counted in ``p_s``.

    Parameters
    ----------
    structures : ndarray (S, 2 n_inputs)
        Flat ``(d1, M1, d2, M2, ...)``.

    Returns
    -------
    (ndarray (S, n_inputs), ndarray (S, n_inputs, n_inputs))
    """
    L = data.max_lag if max_lag is None else max_lag
    n_off = len(data.experiments) if offsets == "joint" else 0
    return gram_gains(output_gram(data, offsets, base, L), structures, len(data.inputs),
                      data.n, n_off)


def model_average(data: LaggedData, rss: np.ndarray, grid: Grid, *,
                  offsets: str = defaults.FIT_OFFSETS,
                  base: Mapping[str, float] | None = None, level: float = defaults.GAIN_LEVEL,
                  tail: float = AVERAGE_TAIL, weights: str = "bic",
                  shape: str = "wald") -> OutputGains:
    """BIC-weight (or AIC-weight) model averaging of the gains with Buckland's SE.

    Parameters
    ----------
    data : LaggedData
        One output's regressors built for ``grid``.
    rss : ndarray
        The search's RSS table of the grid (:func:`gtawid.ident.search.rss_table`, or
        ``SearchResult.rss``).
    grid : Grid
    offsets, base, level
        As in :func:`window_pad`.
    tail : float
        Weight that may be left out (the least-weighted structures).
    weights : {"bic", "aic", "hq", "aicc"}
        The criterion of the weights (:data:`WEIGHTS`).
    shape : {"wald", "mixture"}
        The interval (:data:`INTERVAL_SHAPES`); the covariance is Buckland's either way.
    """
    n_off = len(data.experiments) if offsets == "joint" else 0
    return gram_average(output_gram(data, offsets, base, grid.max_lag), rss, grid,
                        data.output, data.inputs, data.n, n_off, level=level, tail=tail,
                        weights=weights, shape=shape)


# --------------------------------------------------------------------------- posterior

def posterior(data: LaggedData, grid: Grid, kernel: str = "tc", *,
              start: Mapping[str, int] | None = None, offsets: str = defaults.FIT_OFFSETS,
              base: Mapping[str, float] | None = None,
              level: float = defaults.GAIN_LEVEL) -> OutputGains:
    """The gain's posterior under the delay-shifted kernel FIR (:func:`kernel_fit`)."""
    from gtawid.ident.kernel import kernel_fit, posterior_gains

    return posterior_gains(kernel_fit(data, grid, kernel, offsets=offsets, base=base,
                                      start=start), level)


# --------------------------------------------------------------------------- for rga

def gain_intervals(per_output: Sequence[OutputGains],
                   level: float = defaults.GAIN_LEVEL) -> GainIntervals:
    """The :class:`GainIntervals` of one method from each output's gains (in output
    order): centred on their gains (``static_gain``), the gain intervals of
    :meth:`OutputGains.conf_int`, the relative-gain ones by the delta method on the
    block-diagonal gain covariance."""
    if not per_output:
        raise AnalysisError("no outputs to make intervals of")
    method = per_output[0].method
    phi = np.vstack([o.static_gain for o in per_output])
    cov = gain_covariance([np.eye(phi.shape[1])] * phi.shape[0],
                          [o.cov_params() for o in per_output])
    ci = np.stack([o.conf_int() for o in per_output])          # (outputs, inputs, 2)
    return dataclasses.replace(delta_intervals(phi, cov, level), method=method,
                               static_gain=phi, static_gain_low=ci[..., 0],
                               static_gain_high=ci[..., 1])


SELECTION_AWARE = ("window-pad",) + tuple(AVERAGES) + ("posterior",)
"""The methods that refit on the store's data (``gtawid rga --intervals``)."""


def has_grid(settings: Mapping | None) -> bool:
    """Whether a models file's ``settings`` record the search grid."""
    return isinstance(settings, Mapping) and all(
        isinstance(settings.get(k), int) and not isinstance(settings.get(k), bool)
        for k in ("max_delay", "max_order"))


def settings_grid(settings: Mapping | None, where: str) -> Grid:
    """The search grid a models file records (``settings.max_delay``, ``max_order``).

    Raises
    ------
    AnalysisError
        The models file does not record them (the message names it).
    """
    if has_grid(settings):
        try:
            return Grid(settings["max_delay"], settings["max_order"])
        except GtawidError as e:
            raise AnalysisError(f"{where}: settings: {e}") from None
    raise AnalysisError(f"{where}: settings.max_delay and settings.max_order are "
                        "needed for selection-aware intervals (a models file written "
                        "by gtawid fit)")


def selection_intervals(model, name: str, experiments: Sequence, grid: Grid,
                        method: str, *, offsets: Mapping[str, tuple[str, Mapping | None]],
                        pad: int = DEFAULT_PAD, kernel: str = "tc",
                        level: float = defaults.GAIN_LEVEL) -> GainIntervals:
    """``window-pad``, ``average`` or ``posterior`` intervals of one fitted model.

    Every output is stacked on the search's common sample (lags up to ``grid.max_lag``)
    of ``experiments`` (those the model was fitted on) and treated as in the module
    docstring; a widened window cut at the grid's longest lag is warned about (one cut at lag 1
    loses no tap: the model has none below it).

    Parameters
    ----------
    model : MAModel
    name : str
        Its name (for messages).
    experiments : sequence of Experiment
    grid : Grid
        The grid the structure was searched on.
    method : str
        One of :data:`SELECTION_AWARE`.
    offsets : mapping
        ``{output: (offsets, base)}`` as the output was fitted.
    pad, kernel, level
        Lags added by ``window-pad``; kernel of ``posterior``; confidence level.
    """
    import warnings

    from gtawid.core.regressors import stack
    from gtawid.errors import GtawidWarning
    from gtawid.ident.search import rss_table

    if method not in SELECTION_AWARE:
        raise AnalysisError(f"method must be one of {', '.join(SELECTION_AWARE)}, "
                            f"got {method!r}")
    pad = check_pad(pad)
    per_output = []
    for output, om in model.outputs.items():
        structure = om.structure
        off, base = offsets[output]
        data = stack(list(experiments), output, grid.max_lag)
        if method == "window-pad":
            g = window_pad(data, structure, grid, pad, offsets=off, base=base, level=level)
            for u, (d0, m0) in structure.items():
                # only the longest lag can cut true taps off: none lies below lag 1
                if g.info["hit_edge"][u] and d0 + m0 + pad > grid.max_lag:
                    d, m = g.info["structure"][u]
                    warnings.warn(f"model {name!r}, {output}: the window of {u} widened by "
                                  f"{pad} lags is cut at the grid's edge (lags {d + 1}.."
                                  f"{d + m} of 1..{grid.max_lag}); taps beyond it are not "
                                  "in the interval", GtawidWarning, stacklevel=2)
        elif method in AVERAGES:
            weights, shape = AVERAGES[method]
            g = model_average(data, rss_table(data, grid, offsets=off, base=base), grid,
                              offsets=off, base=base, level=level, weights=weights,
                              shape=shape)
            g = dataclasses.replace(g, method=method)
        else:
            g = posterior(data, grid, kernel, start={u: d for u, (d, _) in structure.items()},
                          offsets=off, base=base, level=level)
        per_output.append(g)
    return gain_intervals(per_output, level)


def from_record(entry: Mapping, inputs: Sequence[str], level: float | None = None
                ) -> OutputGains:
    """The :class:`OutputGains` of a recorded entry (:func:`record`, as checked by
    :func:`gtawid.io.models.recorded_intervals`).

    Parameters
    ----------
    entry : mapping
        ``{"output", "method", "level", "static_gain", "covariance", "low", "high",
        "info"}`` with arrays in ``inputs`` order.
    inputs : sequence of str
    level : float, optional
        The level wanted (default the recorded one). A Wald interval is ``gain +- z bse``
        at any level; a mixture interval is only known at its recorded level.

    Raises
    ------
    AnalysisError
        A mixture interval asked at another level than recorded.
    """
    rec_level = float(entry["level"])
    level = rec_level if level is None else float(level)
    mixture = dict(entry.get("info") or {}).get("shape") == "mixture"
    if mixture and not np.isclose(level, rec_level, rtol=0, atol=1e-12):
        raise AnalysisError(f"the recorded {entry['method']} intervals are at level "
                            f"{rec_level:g}, not {level:g}; give STORE to compute them "
                            f"at {level:g}")
    bounds = np.column_stack([entry["low"], entry["high"]]) if mixture else None
    return OutputGains(entry["output"], tuple(inputs), entry["method"],
                       np.asarray(entry["static_gain"], dtype=float),
                       np.asarray(entry["covariance"], dtype=float), level,
                       dict(entry.get("info") or {}), bounds)
