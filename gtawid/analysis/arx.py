"""ARX models: least-squares identification and k-step-ahead prediction, and the MA vs ARX
comparison of the paper's "why MA" argument.

The ARX model of one output is::

    y(k) = a0 + sum_{i=1..na} a_i y(k-i) + sum_c sum_{j=1..nb_c} b_cj u_c(k - d_c - j)

(``u_c`` the input deviations, ``d_c`` the delays). :func:`fit_arx` fits it by least
squares with one intercept per experiment (the fit of ``gtawid fit --model-class arx``); :func:`arx_kstep` predicts ``k`` steps ahead
by feeding back its own predictions of ``y``. :func:`compare_predictions` scores an MA
model (from the known inputs only) and an ARX model of comparable size
(:func:`arx_orders`: ``nb_c = ceil(M_c / 2)``, ``na = max(1, sum M_c - sum nb_c)``) on the
same targets at k = 1 .. :data:`HORIZONS`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gtawid.analysis.uncertainty import model_experiments
from gtawid.core.model import Channel, MAModel
from gtawid.core.regressors import lag_matrix
from gtawid.errors import AnalysisError, SearchError
from gtawid.core.model import arx_kstep  # noqa: F401  (the one ARX predictor; here too)
from gtawid.ident.diagnostics import kstep_errors

HORIZONS = 20
"""Largest prediction horizon k of the MA/ARX comparison (samples)."""


def arx_orders(model: MAModel, output: str) -> tuple[int, dict[str, int]]:
    """``(na, {input: nb})`` of the ARX model compared with ``output``'s MA model.

    Examples
    --------
    >>> from gtawid.core.model import OutputModel
    >>> out = OutputModel({"current": Channel(9, 13, (0.1,) * 13),
    ...                    "arc_length": Channel(16, 1, (0.1,))})
    >>> arx_orders(MAModel({"depression": out}), "depression")
    (6, {'current': 7, 'arc_length': 1})
    """
    ch = model.outputs[output].channels
    nb = {u: int(math.ceil(c.order / 2)) for u, c in ch.items()}
    total = sum(c.order for c in ch.values())
    return max(1, total - sum(nb.values())), nb


@dataclass(frozen=True, eq=False)
class PredictionComparison:
    """k-step-ahead RMS prediction errors of the MA model and of an ARX model.

    Attributes
    ----------
    output : str
        Output name.
    horizons : ndarray of int
        k = 1 .. HORIZONS (samples).
    rms_ma, rms_arx : ndarray
        RMS error at each k (output units).
    na : int
        ARX autoregressive order.
    nb : dict of str to int
        ARX input orders (the delays are the MA model's).
    n_params_ma, n_params_arx : int
        Dynamic parameters (coefficients, not intercepts) of each model.
    n_targets : int
        Samples scored at every k.
    targets : mapping of str to ndarray of int
        Per experiment, the samples scored (the same at every k).
    """

    output: str
    horizons: np.ndarray
    rms_ma: np.ndarray
    rms_arx: np.ndarray
    na: int
    nb: Mapping[str, int]
    n_params_ma: int
    n_params_arx: int
    n_targets: int
    targets: Mapping[str, np.ndarray] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"k": self.horizons.tolist(), "rms_ma": self.rms_ma.tolist(),
                "rms_arx": self.rms_arx.tolist(),
                "arx": {"na": self.na, "nb": dict(self.nb),
                        "n_params": self.n_params_arx},
                "n_params_ma": self.n_params_ma, "n_targets": self.n_targets}


def _input_part(u: np.ndarray, delays: Sequence[int], coefs: Sequence[Sequence[float]],
                rows: np.ndarray) -> np.ndarray:
    """``sum_c sum_j coefs_c[j-1] u_c(k - d_c - j)`` at the samples ``k = rows``."""
    out = np.zeros(rows.size)
    for c, (d, b) in enumerate(zip(delays, coefs)):
        out += lag_matrix(u[c], range(d + 1, d + len(b) + 1), rows) @ np.asarray(b, float)
    return out


def _window_measured(y: np.ndarray, width: int) -> np.ndarray:
    """True at ``s`` when ``y(s - width + 1) .. y(s)`` are all measured (finite)."""
    ok = np.isfinite(y).astype(int)
    return np.convolve(ok, np.ones(width, dtype=int))[:y.size] == width


@dataclass(frozen=True, eq=False)
class _Series:
    """One experiment's output and input deviations, with its prediction targets."""

    index: int
    name: str
    y: np.ndarray
    u: np.ndarray
    targets: np.ndarray


def _series(exps: Sequence[Any], output: str, inputs: Sequence[str], na: int,
            lag_arx: int, lag_ma: int, horizons: int) -> list[_Series]:
    out = []
    for g, e in enumerate(exps):
        j = e.output_names.index(output)
        y = np.where(e.measured[j], e.outputs[j], np.nan)
        u = e.input_deviations()[[e.input_names.index(c) for c in inputs]]
        k = np.arange(y.size)
        targets = np.flatnonzero(_window_measured(y, horizons + na)
                                 & (k >= max(lag_ma, lag_arx + horizons - 1)))
        out.append(_Series(g, e.name, y, u, targets))
    return out


def fit_arx(exps: Sequence[Any], output: str, inputs: Sequence[str], na: int,
            delays: Sequence[int], nb: Sequence[int], lag_arx: int
            ) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Least-squares ARX (one intercept per experiment): ``(intercepts, a, [b_c])``, by
    the ARX fit of ``gtawid fit --model-class arx`` (:func:`gtawid.ident.fit.fit_lagged`
    on :func:`gtawid.ident.arx_search.arx_stack`'s rows: ``k >= lag_arx``, ``y(k-na) ..
    y(k)`` measured)."""
    from gtawid.ident.arx_search import arx_stack
    from gtawid.ident.fit import first_lag, fit_lagged

    structure = {u: (d, m) for u, d, m in zip(inputs, delays, nb)}
    ad = arx_stack(exps, output, lag_arx, na, first_lag(structure))
    p = len(exps) + na + sum(nb)
    if ad.n <= p:
        raise AnalysisError(f"{ad.n} samples cannot fit an ARX model of {p} parameters")
    try:
        fit = fit_lagged(ad.data, structure, ar_lags=ad.ylags)
    except SearchError as e:
        raise AnalysisError(str(e)) from None
    om = fit.model
    return (fit.params[:len(exps)], np.asarray(om.ar),
            [np.asarray(om.channels[u].coefficients) for u in inputs])


def compare_predictions(model: MAModel, name: str, experiments: Sequence[Any],
                        horizons: int = HORIZONS) -> dict[str, PredictionComparison]:
    """k-step RMS errors of ``model`` and of a comparable ARX model on ``experiments``.

    Parameters
    ----------
    model : MAModel
        The fitted MA model (inputs in deviation from each experiment's operating point).
    name : str
        Its name (selects its experiments when ``model.experiments`` is empty).
    experiments : sequence of Experiment
        The data (the model's experiments are used).
    horizons : int
        Largest k (samples), default :data:`HORIZONS`.

    Raises
    ------
    AnalysisError
        An experiment is missing, or too few samples are left to fit or score the ARX.
    """
    exps = model_experiments(model, name, experiments)
    out = {}
    for o, om in model.outputs.items():
        na, nb = arx_orders(model, o)
        ins = list(om.channels)
        delays = [om.channels[u].delay for u in ins]
        lag_arx = max(d + nb[u] for d, u in zip(delays, ins))
        series = _series(exps, o, ins, na, lag_arx, om.max_lag, horizons)
        if not any(s.targets.size for s in series):
            raise AnalysisError(f"model {name!r}, {o}: no sample has {horizons + na} "
                                "measured outputs up to it; cannot score predictions")
        try:
            intercepts, a, b = fit_arx(exps, o, ins, na, delays, [nb[u] for u in ins],
                                       lag_arx)
        except AnalysisError as e:
            raise AnalysisError(f"model {name!r}, {o}: {e}") from None
        ma = kstep_errors(om, exps, o, {s.name: s.targets for s in series}, horizons)
        err_arx = [[] for _ in range(horizons)]
        for s in (s for s in series if s.targets.size):
            known = np.full(s.y.size, np.nan)
            known[lag_arx:] = intercepts[s.index] + _input_part(
                s.u, delays, b, np.arange(lag_arx, s.y.size))
            for k in range(1, horizons + 1):
                pred = arx_kstep(s.y, known, a, s.targets, k)
                err_arx[k - 1].append(s.y[s.targets] - pred)
        out[o] = PredictionComparison(
            output=o, horizons=np.arange(1, horizons + 1), rms_ma=np.array(ma["rms"]),
            rms_arx=np.array([np.sqrt(np.mean(np.concatenate(p) ** 2)) for p in err_arx]),
            na=na, nb=nb, n_params_ma=sum(c.order for c in om.channels.values()),
            n_params_arx=na + sum(nb.values()), n_targets=int(ma["n_samples"]),
            targets={s.name: s.targets for s in series})
    return out
