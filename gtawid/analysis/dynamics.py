"""Process characteristics from fitted models (the paper's Section 7), and why MA.

For every model, output and input channel (delay ``d``, order ``M``, coefficients
``c_1..c_M``) this module reports:

Inertia
    The step response ``s(m) = sum_{l <= m} g(l)`` (``g`` the channel's kernel, see
    :meth:`gtawid.core.model.Channel.impulse_response``) to a unit step of the input at
    ``k = 0``, and its settling times: ``t_p`` is the time from the step until the
    response *enters and stays within* the band ``|s - s_final| <= (1 - p) |s_final|``,
    for ``p`` = 63 % and 95 %. For a monotone response this is the first time it reaches
    ``p`` of its final value. The time counts from the step, so it includes the dead time
    ``d T``; ``t_p - d T`` (the time after the response starts) is what compares with the
    paper's time constants (h-i 4 s, h-l 1 s, b-i 2 s, b-l 1 s). A channel with a zero
    static gain has no settling time (NaN).
Delays
    ``d`` in samples, seconds (``d T``) and mm of torch travel (``d T v``), and the spread
    of ``d`` over the individual models (every model but ``general``).
Nonminimum phase
    The zeros of the FIR polynomial ``c_1 + c_2 z^-1 + ... + c_M z^-(M-1)``, i.e. the
    roots of ``c_1 z^(M-1) + ... + c_M``; a channel with a zero outside the unit circle
    (``|z| > 1``) is nonminimum phase, and so is an output with any such channel.
Coupling
    The relative gain summary of :mod:`gtawid.analysis.rga`.
Why MA (needs the experiments)
    The k-step-ahead prediction error (k = 1..20) of the MA model against an ARX model of
    comparable size fitted by least squares to the same data. The MA model predicts from
    the known inputs only, so its error does not depend on k. The ARX model
    ``y(k) = a0 + sum_{i=1..na} a_i y(k-i) + sum_c sum_{j=1..nb_c} b_cj u_c(k-d_c-j)``
    keeps the MA delays, takes ``nb_c = ceil(M_c / 2)`` and ``na = max(1, sum M_c -
    sum nb_c)`` (the same number of dynamic parameters when possible), and predicts k
    steps ahead by feeding back its own predictions of ``y``. Both are scored on the same
    targets: samples whose every origin (k = 1..20) has a measured history.

The sampling period ``T`` and torch speed ``v`` come from the store when given, else the
paper's (``experiments/paper1996.toml``: 0.5 s, 2 mm/s).
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from gtawid.ident.diagnostics import kstep_errors
from gtawid.errors import AnalysisError, GtawidError, GtawidWarning
from gtawid.io.files import atomic_output, check_writable
from gtawid.analysis.uncertainty import model_experiments, read_models
from gtawid.analysis.gains import json_float
from gtawid.core.model import Channel, MAModel, ModelSet
from gtawid.io.paper import load_paper
from gtawid.core.regressors import lag_matrix
from gtawid.analysis.rga import RGAResult, analyze_model, input_half_ranges, select_models
from gtawid.io.store import read_experiments
from gtawid.report.tables import render

HORIZONS = 20
"""Largest prediction horizon k of the MA/ARX comparison (samples)."""

UNIT_CIRCLE_TOL = 1e-9
"""A zero is outside the unit circle when ``|z| > 1 + UNIT_CIRCLE_TOL``."""


# --------------------------------------------------------------------------- channels

def step_response(channel: Channel) -> np.ndarray:
    """Response to a unit step at ``k = 0``: ``s[m]`` for ``m = 0 .. d+M`` (samples).

    Examples
    --------
    >>> step_response(Channel(1, 2, (0.5, 0.25))).tolist()
    [0.0, 0.0, 0.5, 0.75]
    """
    return np.cumsum(channel.impulse_response())


def settling_time(response: np.ndarray, fraction: float, period: float) -> float:
    """Time (s) from the step until ``response`` enters and stays in the ``fraction`` band.

    Parameters
    ----------
    response : ndarray, shape (n,)
        Step response, ``response[m]`` at ``m`` samples after the step; the last value is
        the final one.
    fraction : float
        E.g. 0.63 or 0.95: the band is ``|s - s_final| <= (1 - fraction) |s_final|``.
    period : float
        Sampling period T (s).

    Returns
    -------
    float
        ``m T`` for the first ``m`` after which the response stays in the band; NaN when
        the final value is 0.

    Examples
    --------
    >>> settling_time(np.array([0.0, 0.5, 0.7, 1.2, 1.0]), 0.63, 0.5)
    1.0
    >>> settling_time(np.array([0.0, 0.5, 0.7, 1.2, 1.0]), 0.95, 0.5)
    2.0
    """
    s = np.asarray(response, dtype=float)
    final = s[-1]
    if final == 0:
        return float("nan")
    outside = np.flatnonzero(np.abs(s - final) > (1 - fraction) * abs(final))
    return float((outside[-1] + 1 if outside.size else 0) * period)


def channel_zeros(channel: Channel) -> np.ndarray:
    """Zeros of ``c_1 z^(M-1) + ... + c_M`` (complex, ``M - 1`` of them at most).

    Examples
    --------
    >>> channel_zeros(Channel(0, 2, (1.0, -1.5))).tolist()
    [(1.5+0j)]
    """
    return np.roots(np.asarray(channel.coefficients, dtype=float)).astype(complex)


@dataclass(frozen=True, eq=False)
class ChannelAnalysis:
    """Inertia, delay and zeros of one channel.

    Attributes
    ----------
    input : str
        Input name.
    delay, order : int
        ``d`` and ``M`` (samples).
    static_gain : float
        Sum of the coefficients (output unit per input unit).
    step : ndarray
        Step response, ``step[m]`` at ``m`` samples after a unit step.
    period : float
        T (s).
    torch_speed : float
        v (mm/s).
    zeros : ndarray of complex
        Zeros of the FIR polynomial.
    paper_time_constant : float or None
        The paper's step-response time constant of this output-input pair (s).
    """

    input: str
    delay: int
    order: int
    static_gain: float
    step: np.ndarray
    period: float
    torch_speed: float
    zeros: np.ndarray
    paper_time_constant: float | None = None

    @property
    def delay_s(self) -> float:
        return self.delay * self.period

    @property
    def delay_mm(self) -> float:
        return self.delay * self.period * self.torch_speed

    @property
    def t63_s(self) -> float:
        return settling_time(self.step, 0.63, self.period)

    @property
    def t95_s(self) -> float:
        return settling_time(self.step, 0.95, self.period)

    @property
    def outside_zeros(self) -> np.ndarray:
        return self.zeros[np.abs(self.zeros) > 1 + UNIT_CIRCLE_TOL]

    @property
    def nonminimum_phase(self) -> bool:
        return bool(self.outside_zeros.size)

    def to_dict(self) -> dict[str, Any]:
        return {"delay": self.delay, "order": self.order,
                "static_gain": self.static_gain,
                "delay_s": self.delay_s, "delay_mm": self.delay_mm,
                "t63_s": json_float(self.t63_s), "t95_s": json_float(self.t95_s),
                "t63_after_delay_s": json_float(self.t63_s - self.delay_s),
                "t95_after_delay_s": json_float(self.t95_s - self.delay_s),
                "paper_time_constant_s": self.paper_time_constant,
                "step_response": self.step.tolist(),
                "zeros": [[float(z.real), float(z.imag)] for z in self.zeros],
                "outside_unit_circle": [float(abs(z)) for z in self.outside_zeros],
                "nonminimum_phase": self.nonminimum_phase}


@dataclass(frozen=True, eq=False)
class OutputAnalysis:
    """The channels of one output of one model."""

    output: str
    channels: Mapping[str, ChannelAnalysis]

    @property
    def nonminimum_phase(self) -> bool:
        """Any channel of the output is nonminimum phase."""
        return any(c.nonminimum_phase for c in self.channels.values())

    def to_dict(self) -> dict[str, Any]:
        return {"nonminimum_phase": self.nonminimum_phase,
                "channels": {k: c.to_dict() for k, c in self.channels.items()}}


def analyze_channels(model: MAModel, period: float, torch_speed: float,
                     time_constants: Mapping[str, Mapping[str, float]] | None = None
                     ) -> dict[str, OutputAnalysis]:
    """Inertia, delay and zeros of every channel of ``model``.

    Parameters
    ----------
    model : MAModel
        The model.
    period : float
        Sampling period T (s).
    torch_speed : float
        Torch travel speed v (mm/s).
    time_constants : mapping, optional
        ``{output: {input: seconds}}``, the paper's, reported beside the settling times.
    """
    tc = time_constants or {}
    out = {}
    for o, om in model.outputs.items():
        out[o] = OutputAnalysis(o, {
            u: ChannelAnalysis(u, ch.delay, ch.order, ch.static_gain, step_response(ch),
                               period, torch_speed, channel_zeros(ch),
                               tc.get(o, {}).get(u))
            for u, ch in om.channels.items()})
    return out


# --------------------------------------------------------------------------- delays

@dataclass(frozen=True, eq=False)
class DelaySpread:
    """The spread of each channel's delay over the individual models.

    Attributes
    ----------
    frame : pandas.DataFrame
        One row per (output, input): ``n_models``, ``min``, ``max``, ``mean``, ``std``
        (samples, population std), ``mean_s`` (s), ``mean_mm`` (mm), ``general`` (the
        pooled model's delay, if any).
    """

    frame: pd.DataFrame

    def to_dict(self) -> list[dict[str, Any]]:
        return [{k: (json_float(v) if isinstance(v, float) else v) for k, v in r.items()}
                for r in self.frame.to_dict(orient="records")]


def delay_spread(models: ModelSet, period: float, torch_speed: float) -> DelaySpread:
    """Delays of every channel over the individual models (all models but ``general``)."""
    rows = []
    general = models.models.get("general")
    individual = [m for n, m in models.models.items() if n != "general"]
    first = next(iter(models.models.values()))
    for o, om in first.outputs.items():
        for u in om.channels:
            d = np.array([m.outputs[o].channels[u].delay for m in individual
                          if o in m.outputs and u in m.outputs[o].channels], dtype=float)
            g = (general.outputs[o].channels[u].delay if general is not None
                 and o in general.outputs and u in general.outputs[o].channels else None)
            stat = (lambda f: float(f(d)) if d.size else float("nan"))
            rows.append({"output": o, "input": u, "n_models": int(d.size),
                         "min": stat(np.min), "max": stat(np.max), "mean": stat(np.mean),
                         "std": stat(np.std), "mean_s": stat(np.mean) * period,
                         "mean_mm": stat(np.mean) * period * torch_speed, "general": g})
    return DelaySpread(pd.DataFrame(rows))


# --------------------------------------------------------------------------- why MA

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


def arx_kstep(y: np.ndarray, known: np.ndarray, a: np.ndarray, targets: np.ndarray,
              k: int) -> np.ndarray:
    """k-step-ahead ARX predictions of ``y`` at ``targets``, feeding back predictions.

    Parameters
    ----------
    y : ndarray, shape (n,)
        The measured output.
    known : ndarray, shape (n,)
        The part known in advance at every sample: intercept plus the input terms.
    a : ndarray, shape (na,)
        Autoregressive coefficients (``a[i-1]`` multiplies ``y(k-i)``).
    targets : ndarray of int
        Samples ``s`` predicted from the origin ``s - k`` (needs ``s - k - na + 1 >= 0``).
    k : int
        Horizon (>= 1).

    Returns
    -------
    ndarray, shape (len(targets),)

    Examples
    --------
    >>> y = np.array([1.0, 0.0, 0.0, 0.0])
    >>> arx_kstep(y, np.zeros(4), np.array([0.5]), np.array([3]), 3).tolist()
    [0.125]
    """
    origin = np.asarray(targets, dtype=int) - k
    buf = y[origin[:, None] - np.arange(a.size)[None, :]]   # y(t), ..., y(t-na+1)
    for h in range(1, k + 1):
        buf = np.column_stack([known[origin + h] + buf @ a, buf[:, :-1]])
    return buf[:, 0]


@dataclass(frozen=True, eq=False)
class _Series:
    """One experiment's output and input deviations, with its fit rows and targets."""

    index: int
    name: str
    y: np.ndarray
    u: np.ndarray
    fit_rows: np.ndarray
    targets: np.ndarray


def _series(exps: Sequence[Any], output: str, inputs: Sequence[str], na: int,
            lag_arx: int, lag_ma: int, horizons: int) -> list[_Series]:
    out = []
    for g, e in enumerate(exps):
        j = e.output_names.index(output)
        y = np.where(e.measured[j], e.outputs[j], np.nan)
        u = e.input_deviations()[[e.input_names.index(c) for c in inputs]]
        k = np.arange(y.size)
        fit_rows = np.flatnonzero(_window_measured(y, na + 1) & (k >= lag_arx))
        targets = np.flatnonzero(_window_measured(y, horizons + na)
                                 & (k >= max(lag_ma, lag_arx + horizons - 1)))
        out.append(_Series(g, e.name, y, u, fit_rows, targets))
    return out


def fit_arx(series: Sequence[_Series], na: int, delays: Sequence[int],
            nb: Sequence[int]) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Least-squares ARX (one intercept per experiment): ``(offsets, a, [b_c])``."""
    blocks, ys = [], []
    for s in series:
        z = np.zeros((s.fit_rows.size, len(series)))
        z[:, s.index] = 1.0
        cols = [z, lag_matrix(s.y, range(1, na + 1), s.fit_rows)]
        cols += [lag_matrix(s.u[c], range(d + 1, d + m + 1), s.fit_rows)
                 for c, (d, m) in enumerate(zip(delays, nb))]
        blocks.append(np.hstack(cols))
        ys.append(s.y[s.fit_rows])
    x, y = np.vstack(blocks), np.concatenate(ys)
    if x.shape[0] <= x.shape[1]:
        raise AnalysisError(f"{x.shape[0]} samples cannot fit an ARX model of "
                            f"{x.shape[1]} parameters")
    theta = np.linalg.lstsq(x, y, rcond=None)[0]
    ne = len(series)
    return theta[:ne], theta[ne:ne + na], np.split(theta[ne + na:], np.cumsum(nb)[:-1])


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
            offsets, a, b = fit_arx(series, na, delays, [nb[u] for u in ins])
        except AnalysisError as e:
            raise AnalysisError(f"model {name!r}, {o}: {e}") from None
        ma = kstep_errors(om, exps, o, {s.name: s.targets for s in series}, horizons)
        err_arx = [[] for _ in range(horizons)]
        for s in (s for s in series if s.targets.size):
            known = np.full(s.y.size, np.nan)
            known[lag_arx:] = offsets[s.index] + _input_part(
                s.u, delays, b, np.arange(lag_arx, s.y.size))
            for k in range(1, horizons + 1):
                pred = arx_kstep(s.y, known, a, s.targets, k)
                err_arx[k - 1].append(s.y[s.targets] - pred)
        out[o] = PredictionComparison(
            output=o, horizons=np.arange(1, horizons + 1), rms_ma=np.array(ma["rms"]),
            rms_arx=np.array([np.sqrt(np.mean(np.concatenate(p) ** 2)) for p in err_arx]),
            na=na, nb=nb, n_params_ma=sum(c.order for c in om.channels.values()),
            n_params_arx=na + sum(nb.values()), n_targets=int(ma["n_samples"]))
    return out


# --------------------------------------------------------------------------- the report

@dataclass(frozen=True, eq=False)
class ModelAnalysis:
    """Everything :func:`analyze` reports about one model.

    Attributes
    ----------
    name : str
        Model name.
    outputs : mapping of str to OutputAnalysis
        Inertia, delays and zeros per output and channel.
    coupling : RGAResult or None
        Static and relative gains; None when they cannot be computed (``coupling_note``).
    coupling_note : str
        Why ``coupling`` is None (empty otherwise).
    predictions : mapping of str to PredictionComparison
        MA vs ARX per output (empty without experiments).
    """

    name: str
    outputs: Mapping[str, OutputAnalysis]
    coupling: RGAResult | None
    coupling_note: str = ""
    predictions: Mapping[str, PredictionComparison] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"outputs": {k: o.to_dict() for k, o in self.outputs.items()},
                "coupling": (self.coupling.to_dict() if self.coupling is not None
                             else {"error": self.coupling_note}),
                "why_ma": {k: p.to_dict() for k, p in self.predictions.items()}}


@dataclass(frozen=True, eq=False)
class AnalysisReport:
    """The ``gtawid analyze`` report: inertia, delays, zeros, coupling and why MA.

    Attributes
    ----------
    models : mapping of str to ModelAnalysis
        The analysed models, in file order.
    delays : DelaySpread
        The spread of the delays over the individual models of the file.
    period : float
        Sampling period T (s).
    torch_speed : float
        Torch speed v (mm/s).
    source : str
        Where ``period`` and ``torch_speed`` come from (``"store"`` or ``"paper"``).
    """

    models: Mapping[str, ModelAnalysis]
    delays: DelaySpread
    period: float
    torch_speed: float
    source: str

    def to_dict(self) -> dict[str, Any]:
        return {"period": self.period, "torch_speed": self.torch_speed,
                "source": self.source,
                "models": {k: m.to_dict() for k, m in self.models.items()},
                "delay_spread": self.delays.to_dict()}

    def _channels(self):
        for name, m in self.models.items():
            for o, oa in m.outputs.items():
                for u, c in oa.channels.items():
                    yield name, o, u, c, oa

    def to_frame(self) -> pd.DataFrame:
        """One row per (model, output, input) channel: inertia, delay and zeros."""
        return pd.DataFrame([
            {"model": n, "output": o, "input": u, "delay": c.delay, "order": c.order,
             "delay_s": c.delay_s, "delay_mm": c.delay_mm, "t63_s": c.t63_s,
             "t95_s": c.t95_s, "t63_after_delay_s": c.t63_s - c.delay_s,
             "t95_after_delay_s": c.t95_s - c.delay_s,
             "paper_time_constant_s": (np.nan if c.paper_time_constant is None
                                       else c.paper_time_constant),
             "n_zeros": int(c.zeros.size), "zeros_outside": int(c.outside_zeros.size),
             "max_abs_zero": float(np.max(np.abs(c.zeros))) if c.zeros.size else np.nan,
             "nonminimum_phase": c.nonminimum_phase}
            for n, o, u, c, _ in self._channels()])

    def prediction_frame(self) -> pd.DataFrame:
        """One row per (model, output, k): RMS errors of MA and ARX (output units)."""
        return pd.DataFrame([
            {"model": n, "output": o, "k": int(k), "rms_ma": p.rms_ma[i],
             "rms_arx": p.rms_arx[i]}
            for n, m in self.models.items() for o, p in m.predictions.items()
            for i, k in enumerate(p.horizons)],
            columns=["model", "output", "k", "rms_ma", "rms_arx"])

    def markdown(self) -> str:
        """The report as Markdown: Inertia, Delays, Nonminimum phase, Coupling, Why MA."""
        ch = self.to_frame()
        parts = ["# Process analysis", "",
                 f"Sampling period T = {self.period:g} s, torch speed v = "
                 f"{self.torch_speed:g} mm/s (from the {self.source}).", "",
                 "## Inertia", "",
                 "Settling time t_p: from a unit input step until the step response enters "
                 "and stays within (1 - p) of its final value; 'after delay' subtracts the "
                 "dead time d T, which is what the paper's time constants describe.", "",
                 render(ch[["model", "output", "input", "order", "t63_s", "t95_s",
                            "t63_after_delay_s", "t95_after_delay_s",
                            "paper_time_constant_s"]], "md"),
                 "## Delays", "",
                 render(ch[["model", "output", "input", "delay", "delay_s", "delay_mm"]],
                        "md"),
                 "Spread of the delay (samples) over the individual models:", "",
                 render(self.delays.frame, "md"),
                 "## Nonminimum phase", "",
                 "Zeros of c_1 + c_2 z^-1 + ... + c_M z^-(M-1); a zero with |z| > 1 makes "
                 "the channel nonminimum phase.", "",
                 render(self._zeros_frame(), "md"),
                 "## Coupling", "", self._coupling_md(),
                 "## Why MA", "", self._why_ma_md()]
        return "\n".join(parts).rstrip() + "\n"

    def _zeros_frame(self) -> pd.DataFrame:
        return pd.DataFrame([
            {"model": n, "output": o, "input": u, "order": c.order,
             "zeros outside |z|": ", ".join(f"{abs(z):.3g}" for z in c.outside_zeros)
             or "-", "channel NMP": c.nonminimum_phase, "output NMP": oa.nonminimum_phase}
            for n, o, u, c, oa in self._channels()])

    def _coupling_md(self) -> str:
        rows = [m.coupling.summary_row() for m in self.models.values()
                if m.coupling is not None]
        notes = [f"- {n}: {m.coupling_note}" for n, m in self.models.items()
                 if m.coupling is None]
        text = render(pd.DataFrame(rows), "md") if rows else ""
        return text + ("\n".join(notes) + "\n" if notes else "")

    def _why_ma_md(self) -> str:
        rows = []
        shown = [k for k in (1, 2, 5, 10, 20) if k <= HORIZONS]
        for n, m in self.models.items():
            for o, p in m.predictions.items():
                row: dict[str, Any] = {"model": n, "output": o,
                                       "ARX (na, nb)": f"{p.na}, " + "/".join(
                                           str(v) for v in p.nb.values()),
                                       "params MA/ARX": f"{p.n_params_ma}/{p.n_params_arx}",
                                       "RMS MA": p.rms_ma[0]}
                row.update({f"ARX k={k}": p.rms_arx[k - 1] for k in shown
                            if k <= p.horizons.size})
                rows.append(row)
        if not rows:
            return "Needs the experiments: run with --store STORE.h5.\n"
        return ("RMS k-step-ahead prediction error (output units); the MA model uses only "
                "the known inputs, so its error is the same at every k.\n\n"
                + render(pd.DataFrame(rows), "md"))

    def write_figures(self, directory: str | os.PathLike, force: bool = False) -> list[Path]:
        """Write the figures into ``directory`` (created if needed); returns their paths.

        ``step_responses.png`` (one panel per output and input, a line per model),
        ``zeros.png`` (the zeros of every channel with the unit circle) and, with
        experiments, ``prediction_error.png`` (RMS error vs horizon k). Refuses to
        overwrite an existing figure without ``force`` (checked before any is written).
        """
        d = Path(directory)
        if d.exists() and not d.is_dir():
            raise GtawidError(f"--plot {d}: is a file, expected a directory")
        figures = {"step_responses.png": self._step_figure, "zeros.png": self._zeros_figure}
        if any(m.predictions for m in self.models.values()):
            figures["prediction_error.png"] = self._prediction_figure
        for f in figures:
            check_writable(d / f, force)
        paths = []
        for fname, draw in figures.items():
            fig = draw()
            with atomic_output(d / fname, force, mode=None) as tmp:
                fig.savefig(tmp, format="png", dpi=100)
            paths.append(d / fname)
        return paths

    def _grid(self, rows: Sequence[str], cols: Sequence[str]):
        from matplotlib.figure import Figure

        fig = Figure(figsize=(4.5 * len(cols), 3.6 * len(rows)))
        axes = fig.subplots(len(rows), len(cols), squeeze=False)
        fig.subplots_adjust(left=0.1, right=0.97, bottom=0.1, top=0.93, hspace=0.45,
                            wspace=0.3)
        return fig, axes

    def _labels(self) -> tuple[list[str], list[str]]:
        outs = list(dict.fromkeys(o for _, o, *_ in self._channels()))
        ins = list(dict.fromkeys(u for _, _, u, *_ in self._channels()))
        return outs, ins

    def _step_figure(self):
        outs, ins = self._labels()
        fig, axes = self._grid(outs, ins)
        length = max(c.step.size for *_, c, _ in self._channels()) + 2
        for n, o, u, c, _ in self._channels():
            ax = axes[outs.index(o), ins.index(u)]
            held = np.pad(c.step, (0, length - c.step.size), mode="edge")
            ax.step(np.arange(length) * self.period, held, where="post", label=n)
            ax.set_title(f"{o} / {u}")
            ax.set_xlabel("time after the step (s)")
        for ax in axes.flat:
            ax.legend(fontsize="x-small")
        return fig

    def _zeros_figure(self):
        outs, ins = self._labels()
        fig, axes = self._grid(outs, ins)
        theta = np.linspace(0, 2 * np.pi, 361)
        for ax in axes.flat:
            ax.plot(np.cos(theta), np.sin(theta), "k-", lw=0.8)
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_xlabel("Re z")
            ax.set_ylabel("Im z")
        for n, o, u, c, _ in self._channels():
            ax = axes[outs.index(o), ins.index(u)]
            ax.plot(c.zeros.real, c.zeros.imag, "o", mfc="none", label=n)
            ax.set_title(f"zeros {o} / {u}")
        for ax in axes.flat:
            ax.legend(fontsize="x-small")
        return fig

    def _prediction_figure(self):
        outs = list(dict.fromkeys(o for m in self.models.values() for o in m.predictions))
        fig, axes = self._grid(outs, ["k"])
        for n, m in self.models.items():
            for o, p in m.predictions.items():
                ax = axes[outs.index(o), 0]
                line, = ax.plot(p.horizons, p.rms_arx, "--", label=f"{n} ARX")
                ax.plot(p.horizons, p.rms_ma, "-", color=line.get_color(), label=f"{n} MA")
                ax.set_title(f"{o}: k-step-ahead RMS error")
                ax.set_xlabel("horizon k (samples)")
        for ax in axes.flat:
            ax.legend(fontsize="x-small")
        return fig


def _period_and_speed(experiments: Sequence[Any]) -> tuple[float, float, str]:
    paper = load_paper()
    if not experiments:
        return paper.period, paper.torch_speed, "paper"
    periods = sorted({float(e.period) for e in experiments})
    if len(periods) > 1:
        warnings.warn(f"the experiments have different periods {periods} s; using "
                      f"{periods[0]} s", GtawidWarning, stacklevel=3)
    speeds = [e.attrs.get("torch_speed") for e in experiments]
    speed = next((float(v) for v in speeds if v is not None), paper.torch_speed)
    return periods[0], speed, "store"


def analyze(models: str | os.PathLike, *, store: str | os.PathLike | None = None,
            model: str = "all", horizons: int = HORIZONS) -> AnalysisReport:
    """The ``gtawid analyze`` computation (module docstring).

    Parameters
    ----------
    models : path-like
        A ``models.json`` (``gtawid.models/1``).
    store : path-like, optional
        The HDF5 store the models were fitted on: gives T, the torch speed and the MA vs
        ARX comparison.
    model : str
        ``"all"`` (default), ``"general"`` or an experiment's name.
    horizons : int
        Largest prediction horizon k (samples).

    Returns
    -------
    AnalysisReport
    """
    mset, params = read_models(models, model)
    names = select_models(mset, model)
    experiments = read_experiments(store) if store is not None else []
    period, speed, source = _period_and_speed(experiments)
    tc: dict[str, dict[str, float]] = {}
    for (o, u), v in load_paper().time_constants.items():
        tc.setdefault(o, {})[u] = v
    scale = input_half_ranges()
    out = {}
    for n in names:
        m = mset.models[n]
        try:
            coupling, note = analyze_model(m, n, parameters=params.get(n),
                                           input_scale=scale), ""
        except GtawidError as e:
            coupling, note = None, str(e)
        preds = compare_predictions(m, n, experiments, horizons) if experiments else {}
        out[n] = ModelAnalysis(n, analyze_channels(m, period, speed, tc), coupling, note,
                               preds)
    return AnalysisReport(out, delay_spread(mset, period, speed), period, speed, source)
