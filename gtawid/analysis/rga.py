"""Relative gain analysis of fitted models: the ``gtawid rga`` computation.

This module owns the result types (:class:`RGAResult`, :class:`RGATable`) and the entry
points :func:`analyze_gains` (a static gain matrix), :func:`analyze_model` (one fitted
model), :func:`rga_of_models` (the models of a models file) and :func:`rga_of_phi`
(``--phi``). It reads no file: :func:`gtawid.workflows.run_rga` does. The gains, relative gains and
pairing are computed by :mod:`gtawid.analysis.gains`; their intervals by
:mod:`gtawid.analysis.uncertainty`.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from gtawid import INPUTS, OUTPUTS, defaults
from gtawid.errors import AnalysisError, GtawidWarning
from gtawid.analysis.gains import (as_matrix, gain_unit, json_array, json_float,
                                   normalized_gain, pairing, relative_gain_array, static_gain)
from gtawid.analysis.intervals import (DEFAULT_PAD, METHODS, check_pad, from_record,
                                       gain_intervals, selection_intervals)
from gtawid.analysis.uncertainty import (GainIntervals, bootstrap_intervals,
                                         bootstrap_static_gains, check_level,
                                         check_parameters, delta_intervals, fitted_offsets,
                                         gain_covariance, gain_jacobian, gain_selector,
                                         model_experiments,
                                         refit_outputs)
from gtawid.core.model import GENERAL, MAModel, ModelSet
from gtawid.core.process import Process
from gtawid.core.seeds import bootstrap_stream
from gtawid.core.validate import check_int


# --------------------------------------------------------------------------- results
@dataclass(frozen=True, eq=False)
class RGAResult:
    """Static gains, relative gains and the pairing of one model.

    Attributes
    ----------
    name : str
        Model name (an experiment, ``"general"``, or ``"phi"`` for a given matrix).
    inputs, outputs : tuple of str
        Column and row labels.
    static_gain : ndarray, shape (n_outputs, n_inputs)
        ``Phi`` in output units per input unit (the paper's: pixel/A, pixel/mm).
    static_gain_normalized : ndarray or None
        ``phi_ij * input_scale_j / output_scale_i`` (dimensionless); None when an output
        scale is unknown.
    input_scale, output_scale : tuple of float or None
        The scales used: half the permitted input range (input units); each output's
        residual standard deviation (output units).
    rga : ndarray
        Relative gain array (dimensionless).
    pseudo_inverse : bool
        ``Phi`` is not square and ``pinv`` was used.
    pairing : dict of str to str
        ``{output: input}`` by Bristol's rule.
    niederlinski : float
        Niederlinski index of the pairing; NaN where it is not defined (a non-square
        system, or a paired gain of 0), which :attr:`niederlinski_reason` says.
    coupling : float
        Largest absolute relative gain off the pairing.
    condition_number : float
        2-norm condition number of ``Phi`` (in its physical units).
    intervals : tuple of GainIntervals
        Delta-method and/or bootstrap intervals (empty when no covariance was given), and
        the selection-aware ones of :mod:`gtawid.analysis.intervals`.
    default_interval : str or None
        The method the tables lead with when none was asked for (``intervals`` ->
        ``default`` in JSON).
    units : mapping of str to str or None
        The unit of every input and output (a process's ``units``): the tables then state
        the unit of each gain (output unit per input unit). None: not stated (the paper's
        process, whose tables are those of the versions before processes).
    """

    name: str
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    static_gain: np.ndarray
    static_gain_normalized: np.ndarray | None
    input_scale: tuple[float, ...] | None
    output_scale: tuple[float, ...] | None
    rga: np.ndarray
    pseudo_inverse: bool
    pairing: Mapping[str, str]
    niederlinski: float
    coupling: float
    condition_number: float
    intervals: tuple[GainIntervals, ...] = field(default_factory=tuple)
    default_interval: str | None = None
    units: Mapping[str, str] | None = None

    def gain_unit(self, output: str, input: str) -> str:
        """The unit of ``phi[output, input]``: ``"output unit/input unit"`` (``""``
        when the units are not stated)."""
        if self.units is None:
            return ""
        return gain_unit(self.units.get(output, ""), self.units.get(input, ""))

    @property
    def niederlinski_reason(self) -> str | None:
        """Why the Niederlinski index is not defined (None when it is): it is
        ``det(Phi) / prod(paired gains)`` of a square system with no paired gain 0."""
        n_out, n_in = self.static_gain.shape
        if n_out != n_in:
            count = lambda n, what: f"{n} {what}{'s' if n != 1 else ''}"
            return (f"not defined for a non-square system ({count(n_out, 'output')}, "
                    f"{count(n_in, 'input')})")
        if math.isfinite(self.niederlinski):
            return None
        zero = [f"{u}->{o}" for o, u in self.pairing.items()
                if self.static_gain[self.outputs.index(o), self.inputs.index(u)] == 0]
        return (f"not defined: the paired gain {zero[0]} is 0" if zero
                else "not defined: not a finite number")

    def interval(self, method: str) -> GainIntervals | None:
        """The intervals of ``method`` (one of
        :data:`gtawid.analysis.intervals.METHODS`), if computed."""
        return next((iv for iv in self.intervals if iv.method == method), None)

    def to_dict(self) -> dict[str, Any]:
        scale = lambda s: None if s is None else [json_float(v) for v in s]
        units = ({} if self.units is None else
                 {"units": {"static_gain": [[self.gain_unit(o, u) for u in self.inputs]
                                            for o in self.outputs],
                            **{n: self.units.get(n, "")
                               for n in self.inputs + self.outputs}}})
        return {
            "name": self.name, "inputs": list(self.inputs), "outputs": list(self.outputs),
            "static_gain": json_array(self.static_gain),
            "static_gain_normalized": json_array(self.static_gain_normalized),
            "normalization": {"input_scale": scale(self.input_scale),
                              "output_scale": scale(self.output_scale),
                              "meaning": "phi_ij * input half-range_j / output sigma_i"},
            "rga": json_array(self.rga), "pseudo_inverse": self.pseudo_inverse,
            "pairing": dict(self.pairing),
            "niederlinski": json_float(self.niederlinski),
            **({} if self.niederlinski_reason is None else
               {"niederlinski_reason": self.niederlinski_reason}),
            "coupling": json_float(self.coupling),
            "condition_number": json_float(self.condition_number),
            "intervals": {**{iv.method: iv.to_dict() for iv in self.intervals},
                          **({"default": self.default_interval or self.intervals[0].method}
                             if self.intervals else {})}, **units}

    def to_frame(self) -> pd.DataFrame:
        """One row per (output, input): gains (with their ``unit`` when the units are
        stated), relative gains, pairing and intervals."""
        rows = []
        for i, o in enumerate(self.outputs):
            for j, u in enumerate(self.inputs):
                unit = {} if self.units is None else {"unit": self.gain_unit(o, u)}
                row: dict[str, Any] = {
                    "output": o, "input": u, **unit, "static_gain": self.static_gain[i, j],
                    "normalized": (np.nan if self.static_gain_normalized is None
                                   else self.static_gain_normalized[i, j]),
                    "rga": self.rga[i, j], "paired": self.pairing.get(o) == u}
                for iv in self.intervals:
                    tag = "boot" if iv.method == "bootstrap" else iv.method
                    if iv.static_gain is not None:        # centred on its own gain
                        row[f"phi_{tag}"] = iv.static_gain[i, j]
                    row[f"phi_low_{tag}"] = iv.static_gain_low[i, j]
                    row[f"phi_high_{tag}"] = iv.static_gain_high[i, j]
                    row[f"rga_low_{tag}"] = iv.rga_low[i, j]
                    row[f"rga_high_{tag}"] = iv.rga_high[i, j]
                rows.append(row)
        return pd.DataFrame(rows)

    def summary_row(self) -> dict[str, Any]:
        """One flat row (for :class:`RGATable`): gains (``phi output/input``, with the
        gain's unit in parentheses when stated), relative gains, pairing, NI."""
        row: dict[str, Any] = {"model": self.name}
        for i, o in enumerate(self.outputs):
            for j, u in enumerate(self.inputs):
                unit = f" ({self.gain_unit(o, u)})" if self.units is not None else ""
                row[f"phi {o}/{u}{unit}"] = self.static_gain[i, j]
        for i, o in enumerate(self.outputs):
            for j, u in enumerate(self.inputs):
                row[f"lambda {o}/{u}"] = self.rga[i, j]
        row["pairing"] = pairing_text(self.pairing)
        row["niederlinski"] = self.niederlinski
        row["coupling"] = self.coupling
        boot = self.interval("bootstrap")
        if boot is not None:
            row["p_pairing"] = boot.pairing_probability
        return row

    def summary(self, fmt: str = "text") -> str:
        """The table (:func:`gtawid.report.tables.render`) followed by the pairing verdict."""
        from gtawid.report.tables import render

        text = render(self.to_frame(), fmt)
        if fmt == "csv":
            return text
        lines = [f"model: {self.name}",
                 f"pairing: {pairing_text(self.pairing)}",
                 "Niederlinski index: "
                 + (self.niederlinski_reason or f"{self.niederlinski:.4g}"),
                 f"coupling (largest off-pairing relative gain): {self.coupling:.4g}",
                 f"condition number of Phi: {self.condition_number:.4g}"]
        if self.pseudo_inverse:
            lines.append("Phi is not square: relative gains use the pseudo-inverse")
        for iv in self.intervals:
            lines.append(f"{iv.method} intervals at level {iv.level:g}"
                         + (f"; pairing reproduced in {iv.pairing_probability:.1%} of "
                            f"{iv.n_replicates} replicates ({iv.n_singular} singular)"
                            if iv.method == "bootstrap" else
                            " (assumes the outputs independent: block-diagonal gain "
                            "covariance)")
                         + (" [default]" if iv.method == self.default_interval
                            and len(self.intervals) > 1 else ""))
        sep = "\n\n" if fmt == "md" else "\n"
        return text + sep + ("  \n" if fmt == "md" else "\n").join(lines) + "\n"


def pairing_text(p: Mapping[str, str]) -> str:
    """``"current->depression, arc_length->width"`` (input -> output)."""
    return ", ".join(f"{u}->{o}" for o, u in p.items())


CSV_TWO_TABLES = ("--model all with --intervals prints two tables, which one CSV cannot "
                  "hold: use --format text, md or json")


@dataclass(frozen=True, eq=False)
class RGATable:
    """:class:`RGAResult` of several models (``--model all``)."""

    results: tuple[RGAResult, ...]
    shown: tuple[str, ...] = ()
    """Interval methods asked by name (``--intervals``): :meth:`summary` adds their table
    (:meth:`intervals_frame`). JSON carries every interval computed, asked or default."""

    def to_dict(self) -> dict[str, Any]:
        return {"models": [r.to_dict() for r in self.results]}

    def to_frame(self) -> pd.DataFrame:
        """One row per model: how gains, relative gains and the pairing vary."""
        return pd.DataFrame([r.summary_row() for r in self.results])

    def intervals_frame(self, methods: Sequence[str] | None = None) -> pd.DataFrame:
        """One row per model, interval method (``methods``, default every one computed),
        output and input: the static gain and the relative gain with their intervals, and
        ``phi_centre``, the gain a model-averaged interval is centred on (NaN for the
        others; the column only when such an interval is shown)."""
        rows = []
        for r in self.results:
            for iv in r.intervals:
                if methods is not None and iv.method not in methods:
                    continue
                for i, o in enumerate(r.outputs):
                    for j, u in enumerate(r.inputs):
                        centre = ({} if iv.static_gain is None else
                                  {"phi_centre": iv.static_gain[i, j]})
                        rows.append({
                            "model": r.name, "method": iv.method, "output": o, "input": u,
                            "static_gain": r.static_gain[i, j], **centre,
                            "phi_low": iv.static_gain_low[i, j],
                            "phi_high": iv.static_gain_high[i, j], "rga": r.rga[i, j],
                            "rga_low": iv.rga_low[i, j], "rga_high": iv.rga_high[i, j]})
        return pd.DataFrame(rows)

    def summary(self, fmt: str = "text") -> str:
        """The one-row-per-model table (:func:`gtawid.report.tables.render`), then the
        intervals of the methods in :attr:`shown` (text and Markdown)."""
        from gtawid.report.tables import render

        text = render(self.to_frame(), fmt)
        if not self.shown:
            return text
        if fmt == "csv":
            raise AnalysisError(CSV_TWO_TABLES)
        level = next((iv.level for r in self.results for iv in r.intervals), float("nan"))
        head = (f"Intervals at level {level:g} ({', '.join(self.shown)}); all but the "
                f"bootstrap assume the outputs independent (block-diagonal gain "
                f"covariance):")
        sep = "\n\n" if fmt == "md" else "\n"
        return text + sep + head + sep + render(self.intervals_frame(self.shown), fmt)


# --------------------------------------------------------------------------- entry points

def analyze_gains(phi: np.ndarray, *, name: str = "phi",
                  inputs: Sequence[str] = INPUTS, outputs: Sequence[str] = OUTPUTS,
                  input_scale: Sequence[float] | None = None,
                  output_scale: Sequence[float] | None = None,
                  phi_cov: np.ndarray | None = None,
                  replicates: np.ndarray | None = None,
                  level: float = defaults.GAIN_LEVEL,
                  units: Mapping[str, str] | None = None) -> RGAResult:
    """Relative gains, pairing and (optional) intervals of a static gain matrix.

    Parameters
    ----------
    phi : ndarray, shape (n_outputs, n_inputs)
        Static gains (output unit per input unit).
    name : str
        Label of the result.
    inputs, outputs : sequence of str
        Labels of the columns and rows; default the paper's (the package's vocabulary,
        :data:`gtawid.INPUTS`, :data:`gtawid.OUTPUTS`).
    input_scale, output_scale : sequence of float, optional
        For :func:`normalized_gain`; the normalized gains are None without both.
    phi_cov : ndarray, optional
        Covariance of ``phi.ravel()``: adds delta-method intervals.
    replicates : ndarray, optional
        Bootstrap replicates of ``phi``: adds percentile intervals.
    level : float
        Confidence level, default 0.95.
    units : mapping of str to str, optional
        The unit of every input and output (:attr:`RGAResult.units`).

    Examples
    --------
    >>> r = analyze_gains(np.array([[0.0984, -0.3845], [0.4060, 4.17]]))
    >>> r.pairing, round(r.coupling, 2)
    ({'depression': 'current', 'width': 'arc_length'}, 0.28)
    """
    phi = as_matrix(phi, "phi")
    inputs, outputs = tuple(inputs), tuple(outputs)
    if phi.shape != (len(outputs), len(inputs)):
        raise AnalysisError(f"phi must have shape ({len(outputs)}, {len(inputs)}) for "
                            f"outputs {list(outputs)} and inputs {list(inputs)}; "
                            f"got {phi.shape}")
    lam = relative_gain_array(phi)
    best = pairing(lam, phi)
    if not best.all_positive:
        warnings.warn(f"model {name}: no pairing has all relative gains positive",
                      GtawidWarning, stacklevel=2)
    if best.niederlinski < 0:
        warnings.warn(f"model {name}: Niederlinski index {best.niederlinski:.3g} < 0: "
                      "the paired loops cannot be stable with integral action",
                      GtawidWarning, stacklevel=2)
    normalized = (None if input_scale is None or output_scale is None
                  else normalized_gain(phi, input_scale, output_scale))
    intervals = []
    if phi_cov is not None:
        intervals.append(delta_intervals(phi, phi_cov, level))
    if replicates is not None:
        intervals.append(bootstrap_intervals(replicates, best, level))
    return RGAResult(
        name=name, inputs=inputs, outputs=outputs, static_gain=phi,
        static_gain_normalized=normalized,
        input_scale=None if input_scale is None else tuple(map(float, input_scale)),
        output_scale=None if output_scale is None else tuple(map(float, output_scale)),
        rga=lam, pseudo_inverse=phi.shape[0] != phi.shape[1],
        pairing={outputs[i]: inputs[j] for i, j in best.assignment},
        niederlinski=best.niederlinski, coupling=best.coupling,
        condition_number=float(np.linalg.cond(phi)), intervals=tuple(intervals),
        units=None if units is None else dict(units))


def _phi_names(names: Sequence[str] | None, default: Sequence[str] | None, prefix: str,
               count: int, option: str, what: str) -> tuple[str, ...]:
    """The row or column names of a ``--phi`` matrix (given, the process's, or numbered)."""
    if names is None:
        return tuple(default) if default is not None else tuple(f"{prefix}{k}"
                                                                for k in range(1, count + 1))
    names = tuple(names)
    if len(names) != count or len(set(names)) != count or not all(names):
        raise AnalysisError(f"{option} must give {count} distinct names, one per {what[:-1]}"
                            f" of --phi; got {list(names)}")
    return names


def interval_methods(intervals: Sequence[str], pad: int) -> list[str]:
    """The asked interval methods, checked (in the order asked, once each)."""
    check_pad(pad)
    if isinstance(intervals, str):
        intervals = [intervals]
    for m in intervals:
        if m not in METHODS:
            raise AnalysisError(f"--intervals must be one of {', '.join(METHODS)}, "
                                f"got {m!r}")
    return list(dict.fromkeys(intervals))


def parse_phi(text: str) -> np.ndarray:
    """Parse ``"a,b;c,d"`` (rows separated by ``;``) into a matrix.

    Examples
    --------
    >>> parse_phi("0.0984,-0.3845;0.4060,4.17").tolist()
    [[0.0984, -0.3845], [0.406, 4.17]]
    """
    try:
        rows = [[float(v) for v in row.split(",")] for row in text.strip().split(";")]
    except ValueError:
        rows = []
    if not rows or len({len(r) for r in rows}) != 1 or not np.all(np.isfinite(rows)):
        raise AnalysisError(f"--phi must be rows of equally many numbers like "
                            f"'0.0984,-0.3845;0.4060,4.17'; got {text!r}")
    return np.array(rows)


# --------------------------------------------------------------------------- models

def input_half_ranges(process: Any) -> dict[str, float]:
    """Half of each input's permitted range (input units) of a
    :class:`~gtawid.core.process.Process` (or of anything with its ``permitted_range``,
    such as the paper): the input scale of the normalized gains.

    Examples
    --------
    >>> from gtawid.io.paper import load_paper
    >>> input_half_ranges(load_paper())
    {'current': 15.0, 'arc_length': 2.0}
    """
    return {u: (hi - lo) / 2 for u, (lo, hi) in process.permitted_range.items()}


def select_models(models: ModelSet, name: str) -> list[str]:
    """The model names ``--model name`` selects (``"all"``: every model, in file order)."""
    if name == "all":
        return list(models.models)
    if name not in models.models:
        raise AnalysisError(f"--model {name!r} is not in the models file; have "
                            f"{', '.join(list(models.models) + ['all'])}")
    return [name]


def analyze_model(model: MAModel, name: str, *,
                  parameters: Mapping[str, tuple[tuple[str, ...], np.ndarray]] | None = None,
                  fits: Sequence[Any] | None = None, bootstrap: int = defaults.BOOTSTRAP,
                  rng: np.random.Generator | None = None, level: float = defaults.GAIN_LEVEL,
                  input_scale: Mapping[str, float] | None = None,
                  units: Mapping[str, str] | None = None) -> RGAResult:
    """Static gains, relative gains, pairing and intervals of one fitted model.

    Parameters
    ----------
    model : MAModel
        The model.
    name : str
        Its name in the models file.
    parameters : mapping, optional
        ``{output: (parameter names, covariance)}`` (from :func:`read_parameter_covariances`)
        for delta-method intervals; every output needs one.
    fits : sequence of OutputFit, optional
        Refits of every output (:func:`refit_outputs`), needed for ``bootstrap``.
    bootstrap : int
        Residual-bootstrap replicates (0: none).
    rng : numpy.random.Generator, optional
        Random source of the bootstrap (required when ``bootstrap`` > 0).
    level : float
        Confidence level, default 0.95.
    input_scale : mapping of str to float, optional
        Half range of each input (input units) for the normalized gains.
    units : mapping of str to str, optional
        The unit of every channel, stated in the tables (:attr:`RGAResult.units`).
    """
    outputs, inputs = model.output_names, model.inputs
    phi = static_gain(model)
    sigmas = [model.outputs[o].sigma for o in outputs]
    output_scale = None if any(s is None or s <= 0 for s in sigmas) else sigmas
    scale = (None if input_scale is None or any(u not in input_scale for u in inputs)
             else [input_scale[u] for u in inputs])
    phi_cov = None
    if parameters and all(o in parameters for o in outputs):
        for o in outputs:
            check_parameters(parameters[o][0], model, o, f"model {name!r}, {o}")
        phi_cov = gain_covariance([jacobian(model, o, parameters[o][0]) for o in outputs],
                                  [parameters[o][1] for o in outputs])
    replicates = None
    if bootstrap:
        if fits is None or rng is None:
            raise AnalysisError("bootstrap needs the refitted outputs and a random "
                                "generator (give the STORE after MODELS, and --seed)")
        replicates = bootstrap_static_gains(fits, inputs, bootstrap, rng)
    return analyze_gains(phi, name=name, inputs=inputs, outputs=outputs,
                         input_scale=scale, output_scale=output_scale, phi_cov=phi_cov,
                         replicates=replicates, level=level, units=units)


def jacobian(model: MAModel, output: str, names: Sequence[str]) -> np.ndarray:
    """The delta method's ``d gains / d params`` of ``output`` (parameters ``names``):
    the gain selector, or for ARX :func:`gtawid.analysis.uncertainty.gain_jacobian` at
    the model's coefficients."""
    om = model.outputs[output]
    if om.ar is None:
        return gain_selector(names, model.inputs)
    values = dict(zip([f"{output}[{i}]" for i in range(1, om.na + 1)], om.ar))
    for u, ch in om.channels.items():
        values.update(zip([f"{u}[{j}]" for j in range(1, ch.order + 1)], ch.coefficients))
    params = np.array([values.get(p, 0.0) for p in names])
    return gain_jacobian(names, model.inputs, output, params)


def recorded_gains(model: MAModel, recorded: Mapping[str, Mapping[str, Any]], method: str,
                   level: float) -> GainIntervals | None:
    """The :class:`GainIntervals` of ``method`` that ``gtawid fit`` recorded for every
    output of ``model`` (``recorded``: ``{output: entry}``), at ``level``; None when an
    output records none of that method."""
    entries = [recorded.get(o) for o in model.output_names]
    if any(e is None or e["method"] != method or e["inputs"] != list(model.inputs)
           for e in entries):
        return None
    return gain_intervals([from_record(e, model.inputs, level) for e in entries], level)


def check_seed(seed: Any, option: str = "--seed") -> int:
    """``seed`` as an int >= 0, else an :class:`AnalysisError` naming ``option``."""
    return check_int(seed, option, 0, error=AnalysisError)


def rga_of_phi(phi: str, input_scale: Mapping[str, float], level: float = defaults.GAIN_LEVEL, *,
               process: Process, inputs: Sequence[str] | None = None,
               outputs: Sequence[str] | None = None, units: Mapping[str, str] | None = None
               ) -> RGAResult:
    """Relative gains and pairing of a static gain matrix given as text ``"a,b;c,d"``.

    Rows (separated by ``;``) are outputs, columns inputs; any size, a non-square matrix
    uses the pseudo-inverse. ``inputs``/``outputs`` name the columns and rows; default
    those of ``process`` (the paper's: current, arc_length; depression, width) when the matrix has a column per input of the process and at most a row per output,
    else ``u1, u2, ...`` and ``y1, y2, ...``. ``units`` (a process's ``units``) are
    stated in the tables when they name every row and column.

    Examples
    --------
    >>> from gtawid.io.process import paper_process
    >>> r = rga_of_phi("0.0984,-0.3845;0.4060,4.17", {}, process=paper_process())
    >>> r.rga.round(2).tolist()
    [[0.72, 0.28], [0.28, 0.72]]
    """
    check_level(level)
    mat = parse_phi(phi)
    known_in, known_out = process.input_names, process.output_names
    fits = mat.shape[1] == len(known_in) and mat.shape[0] <= len(known_out)
    ins = _phi_names(inputs, known_in if fits else None, "u", mat.shape[1], "--inputs",
                     "columns")
    outs = _phi_names(outputs, known_out[:mat.shape[0]] if fits else None, "y",
                      mat.shape[0], "--outputs", "rows")
    if units is not None and not set(ins + outs) <= set(units):
        units = None
    return analyze_gains(mat, inputs=ins, outputs=outs,
                         input_scale=[input_scale.get(u, np.nan) for u in ins], units=units)


def rga_of_models(models: ModelSet, model: str = GENERAL, *,
                  covariances: Mapping[str, Mapping[str, Any]] | None = None,
                  max_lags: Mapping[str, Mapping[str, int]] | None = None,
                  experiments: Sequence[Any] = (), level: float = defaults.GAIN_LEVEL,
                  bootstrap: int = defaults.BOOTSTRAP, seed: int = 0,
                  input_scale: Mapping[str, float] | None = None,
                  intervals: Sequence[str] = (), refit: Sequence[str] = (),
                  grid: Any = None, pad: int = DEFAULT_PAD,
                  units: Mapping[str, str] | None = None,
                  recorded: Mapping[str, Mapping[str, Mapping[str, Any]]] | None = None,
                  from_record: Sequence[str] = ()) -> RGAResult | RGATable:
    """Gains, relative gains, pairing and intervals of the models of a models file.

    Parameters
    ----------
    models : ModelSet
        The models.
    model : str
        ``"general"``, an experiment's name, or ``"all"`` (one row per model).
    covariances, max_lags : mapping, optional
        From :class:`gtawid.io.models.ModelsFile`: the parameter covariances (delta-method
        intervals) and the longest lag of each output's search (for the refits).
    experiments : sequence of Experiment
        The (training) data the models were fitted on; needed for ``bootstrap`` and
        ``refit``.
    level : float
        Confidence level of the intervals, default 0.95.
    bootstrap : int
        Residual-bootstrap replicates (0: none).
    seed : int
        Seed (>= 0) of the bootstrap; each model draws from its own child of the seed
        tree (:func:`gtawid.core.seeds.bootstrap_stream`), so its intervals do not depend on
        which other models are selected.
    input_scale : mapping of str to float, optional
        Half range of each input (input units) for the normalized gains: the process's
        (:func:`input_half_ranges`).
    intervals : sequence of str
        The interval methods asked (:data:`gtawid.analysis.intervals.METHODS`); the tables
        show the first (``default`` in the JSON). None asked: every method computed but
        delta (which is shown only when asked), the first of ``from_record`` and
        ``refit`` the default.
    refit : sequence of str
        Selection-aware methods (window-pad, average, average-aic, posterior) to compute
        by refitting on ``experiments`` over ``grid`` (:class:`gtawid.ident.search.Grid`).
    pad : int
        Lags added on each side by ``window-pad`` (>= 0).
    units : mapping of str to str, optional
        The unit of every channel, stated in the tables (:attr:`RGAResult.units`).
    recorded : mapping, optional
        ``{model: {output: entry}}``: the intervals ``gtawid fit`` recorded
        (:attr:`gtawid.io.models.ModelsFile.gain_intervals`).
    from_record : sequence of str
        Methods taken from ``recorded`` (a model whose outputs do not all record the
        method gets none of it).

    Returns
    -------
    RGAResult, or RGATable for ``model="all"``.
    """
    level = check_level(level)
    recorded = recorded or {}
    seed = check_seed(seed)
    names = select_models(models, model)
    covariances, max_lags = covariances or {}, max_lags or {}
    asked = interval_methods(intervals, pad)
    results = []
    for n in names:
        m = models.models[n]
        fits = (refit_outputs(m, n, experiments, covariances.get(n), max_lags.get(n))
                if bootstrap else None)
        rng = bootstrap_stream(seed, n)
        r = analyze_model(m, n, parameters=covariances.get(n), fits=fits,
                          bootstrap=bootstrap, rng=rng, level=level,
                          input_scale=input_scale, units=units)
        extra = [iv for iv in (recorded_gains(m, recorded.get(n, {}), meth, level)
                               for meth in from_record) if iv is not None]
        if refit:
            exps = model_experiments(m, n, experiments)
            offs = {o: fitted_offsets(m, o, covariances.get(n, {}).get(o, (None,))[0])
                    for o in m.output_names}
            extra += [selection_intervals(m, n, exps, grid, meth, offsets=offs, pad=pad,
                                          level=level) for meth in refit]
        shown = [iv for iv in extra + list(r.intervals)
                 if iv.method in asked or (not asked and iv.method != "delta")]
        default = next((x for x in list(asked) + list(from_record) + list(refit)
                        if any(iv.method == x for iv in shown)),
                       shown[0].method if shown else None)
        results.append(dataclasses.replace(r, intervals=tuple(shown),
                                           default_interval=default))
    return RGATable(tuple(results), shown=tuple(asked)) if model == "all" else results[0]
