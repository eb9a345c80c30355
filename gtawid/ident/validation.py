"""Validation on held-out experiments, as MATLAB's ``compare`` reports it.

For every model of a fitted set and every output, :func:`validate` simulates the held-out
experiments and scores the simulation by the normalized root-mean-square fit::

    fit % = 100 (1 - ||y - yhat|| / ||y - mean(y)||)

(``compare``'s NRMSE fit: 100 is a perfect fit, 0 no better than the output's mean,
negative worse than it), over the samples where the output is measured and every lag
of every compared model is inside the record. It is given for the free run (the
simulation from the inputs alone) and for the k-step-ahead predictions
(:data:`HORIZONS`, samples).

A model plugs in through :func:`predict_ahead`: a model with output lags (ARX) gives
``predict_ahead(inputs, outputs, k, intercept)``, the prediction of ``y(t)`` from the
outputs up to ``t - k`` and the inputs up to ``t``; a moving-average model
(:class:`~gtawid.core.model.OutputModel`) has no output lags, so its k-step predictor
is its free run for every ``k`` (the paper's reason for MA models: the prediction error
does not grow with the horizon).

The offset ``b0`` of a held-out weld is not known to the model (each weld has its own:
the paper's general model carries one per experiment). With ``offset="estimated"``
(default, as ``compare`` estimates initial conditions) it is the one least-squares
offset that best fits the free run to the held-out record, used for every horizon;
with ``offset="model"`` it is the model's own (its experiment's, else the mean of the
general model's). No I/O: the CLI reads the held-out files (``gtawid fit --validate``).

:func:`choose_class` is ``fit --validate FILE`` without ``--model-class``: every
candidate class's models scored together (so on the same samples), and per output the
class of the best free-run fit % kept. By default (``initial_state="estimate"``,
:data:`CHOICE_RULE_STATE`, ``compare``'s way) a model with output lags is scored by its
free run from an initial state fitted on the scored samples, so an unstable candidate (a
pole of magnitude >= 1, :func:`is_unstable`) is scored too and may be chosen (what a
model of an integrating plant needs), and the choice says so; with ``"offset"``
(:data:`CHOICE_RULE`) every free run starts from rest and an unstable candidate is
never chosen. A class whose lags leave less than half of a held-out record to score is
no candidate (:data:`SCORED_SHARE`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from gtawid import defaults
from gtawid.core.experiment import Experiment
from gtawid.errors import SearchError

if TYPE_CHECKING:  # pandas is imported where a frame is built
    import pandas as pd

    from gtawid.core.model import OutputModel

HORIZONS = (1, 5, 10)
"""The k-step horizons reported by default (samples), beside the free run."""

OFFSETS = ("estimated", "model")

INITIAL_STATES = defaults.INITIAL_STATES
"""How the free run of a model with output lags starts (module docstring): ``offset``
from the operating point, b0 alone fitted; ``estimate`` from its initial state and b0
fitted by least squares on the scored samples."""

CRITERION = ("fit % = 100 (1 - ||y - yhat|| / ||y - mean y||) (NRMSE, as MATLAB's "
             "compare) on held-out data; free = simulation from the inputs alone, k<n> = "
             "n-step-ahead prediction (an MA model has no output lags: its k-step "
             "predictor is the free run)")
"""The criterion in words, printed with the table."""


def fit_percent(y: np.ndarray, yhat: np.ndarray) -> float:
    """The NRMSE fit ``100 (1 - ||y - yhat|| / ||y - mean(y)||)`` in percent.

    NaN when ``y`` is empty or constant (no variation to explain).

    Examples
    --------
    >>> fit_percent(np.array([0.0, 2.0]), np.array([0.5, 1.5]))   # 1 - 0.707/1.414
    50.0
    """
    y, yhat = np.asarray(y, dtype=float), np.asarray(yhat, dtype=float)
    if y.size == 0:
        return float("nan")
    den = float(np.linalg.norm(y - y.mean()))
    if den == 0.0:
        return float("nan")
    return float(100.0 * (1.0 - np.linalg.norm(y - yhat) / den))


def pooled_fit_percent(ys: Sequence[np.ndarray], yhats: Sequence[np.ndarray]) -> float:
    """The fit % of several records together: ``100 (1 - sqrt(sum ||y_e - yhat_e||^2) /
    sqrt(sum ||y_e - mean(y_e)||^2))``, each record about its own mean (each weld has its
    own offset: the spread between the welds' levels is not variation to explain).

    Examples
    --------
    >>> pooled_fit_percent([np.array([0.0, 2.0]), np.array([10.0, 12.0])],
    ...                    [np.array([0.5, 1.5]), np.array([10.5, 11.5])])
    50.0
    """
    num = math.fsum(float(np.sum((y - h) ** 2)) for y, h in zip(ys, yhats))
    den = math.fsum(float(np.sum((y - y.mean()) ** 2)) for y in ys)
    if den == 0.0:
        return float("nan")
    return float(100.0 * (1.0 - math.sqrt(num) / math.sqrt(den)))


def predict_ahead(model: Any, inputs: np.ndarray, outputs: np.ndarray, k: int | None,
                  intercept: float) -> np.ndarray:
    """The ``k``-step-ahead prediction of one output (``k=None``: the free run).

    Parameters
    ----------
    model
        An output model: ``model.predict(inputs, intercept)`` is its free run; a model
        with output lags also has ``model.predict_ahead(inputs, outputs, k, intercept)``.
        Without that method the model has no output lags (moving average) and every
        k-step prediction is the free run. The hook must give a finite prediction at
        every sample from ``model.max_lag`` on (where the outputs it needs precede the
        record, the free run), NaN outputs being unmeasured samples.
    inputs : ndarray, shape (n_inputs, n)
        Input deviations from the operating point (input units).
    outputs : ndarray, shape (n,)
        The measured output (NaN where not measured); unused by an MA model.
    k : int or None
        Horizon (samples, >= 1), or None for the free run.
    intercept : float
        ``b0`` (output units).

    Returns
    -------
    ndarray, shape (n,)
        NaN everywhere for a model with a pole at z = 1 (:meth:`OutputModel.integrates`):
        it has no steady state to start a free run from, so it is not scorable from rest
        (with ``--initial-state estimate`` its free run starts from the fitted state,
        :func:`_fitted_start`).
    """
    if getattr(model, "na", 0) and model.integrates():
        return np.full(np.shape(inputs)[1], np.nan)
    hook = getattr(model, "predict_ahead", None)
    if k is None or hook is None:
        return np.asarray(model.predict(inputs, intercept), dtype=float)
    return np.asarray(hook(inputs, outputs, k, intercept), dtype=float)


@dataclass(frozen=True, eq=False)
class Trace:
    """Measured and free-run simulated output of one model on one held-out experiment
    (for the figure): sample times ``t`` (s), ``y`` and ``yhat`` (output units; NaN
    outside the scored samples)."""

    t: np.ndarray
    y: np.ndarray
    yhat: np.ndarray


@dataclass(frozen=True, eq=False)
class Validation:
    """Fit % of every model and output on held-out experiments (:func:`validate`).

    Attributes
    ----------
    rows : tuple of dict
        One per model, output and held-out experiment (and ``experiment="all"``, the
        experiments pooled by :func:`pooled_fit_percent`, when there are several): ``model``, ``output``,
        ``experiment``, ``n_samples``, ``offset`` (b0 used, output units), ``fit_free``
        and ``fit_k<k>`` per horizon (%); with ``initial_state="estimate"`` also
        ``initial_state``, the fitted ``y(t0-1), .., y(t0-na)`` (output units; ``[]`` for
        a model without output lags, None for the pooled row).
    horizons : tuple of int
        The k-step horizons (samples).
    offset : str
        ``estimated`` or ``model`` (module docstring).
    initial_state : str
        ``offset`` or ``estimate`` (:data:`INITIAL_STATES`).
    experiments : tuple of str
        The held-out experiments.
    source : str or None
        Where they came from (a file), for the record.
    traces : dict
        ``{(model, output, experiment): Trace}``: the free run beside the measurement.
    """

    rows: tuple[dict, ...]
    horizons: tuple[int, ...]
    offset: str
    experiments: tuple[str, ...]
    source: str | None = None
    traces: Mapping[tuple[str, str, str], Trace] = field(default_factory=dict)
    choice: "ClassChoice | None" = None
    """How the model class was chosen on these welds (:func:`choose_class`), if it was."""
    initial_state: str = defaults.INITIAL_STATE

    criterion = CRITERION

    def columns(self) -> list[str]:
        """The fit columns: ``fit_free``, then ``fit_k<k>`` per horizon."""
        return ["fit_free"] + [f"fit_k{k}" for k in self.horizons]

    def to_rows(self) -> list[dict]:
        """The rows as dicts (without importing pandas)."""
        return [dict(r) for r in self.rows]

    def to_frame(self) -> pd.DataFrame:
        """One row per model, output and held-out experiment."""
        import pandas as pd

        return pd.DataFrame(self.to_rows())

    def to_dict(self) -> dict:
        """The ``validation`` entry of ``models.json``: criterion, horizons, offset (and
        ``initial_state`` when it is estimated), the held-out experiments and their
        source, and the rows (a non-finite fit, offset or state as ``null``: a free run
        that diverged)."""
        out = {"criterion": self.criterion, "horizons": list(self.horizons),
               "offset": self.offset, "source": self.source,
               "experiments": list(self.experiments),
               "rows": [{k: _json_value(v) for k, v in r.items()} for r in self.rows]}
        if self.initial_state != "offset":      # absent: the files written before
            out["initial_state"] = self.initial_state
        if self.choice is not None:
            out["class_choice"] = self.choice.to_dict()
        return out

    def starts(self) -> str:
        """How the free runs start, in words (``offsets estimated``, as before, or with
        the initial state)."""
        return (f"offsets {self.offset}" if self.initial_state == "offset"
                else f"offsets {self.offset} with the initial state")

    def summary(self) -> str:
        """The criterion, then per model and output its pooled free-run fit %."""
        lines = [f"Validation on {len(self.experiments)} held-out experiment(s) "
                 f"({', '.join(self.experiments)}), {self.starts()}.",
                 f"Criterion: {self.criterion}."]
        pooled = "all" if len(self.experiments) > 1 else self.experiments[0]
        for r in self.rows:
            if r["experiment"] == pooled:
                lines.append(f"  model {r['model']}, {r['output']}: free run "
                             f"{r['fit_free']:.1f} %, " + ", ".join(
                                 f"k={k} {r[f'fit_k{k}']:.1f} %" for k in self.horizons))
        return "\n".join(lines)


def _deviations(exp: Experiment, inputs: Sequence[str], outputs: Sequence[str],
                operating_point: Mapping[str, float]) -> np.ndarray:
    """The inputs of ``exp`` in deviation from the models' operating point, after
    checking its channels and operating point are the models'."""
    if tuple(exp.input_names) != tuple(inputs) or not set(outputs) <= set(exp.output_names):
        raise SearchError(f"held-out experiment {exp.name!r} has inputs "
                          f"{list(exp.input_names)} and outputs {list(exp.output_names)}; "
                          f"the models have {list(inputs)} and {list(outputs)}")
    op = {k: float(v) for k, v in exp.operating_point.items()}
    if any(abs(op.get(k, np.nan) - float(operating_point[k])) > 1e-9 * max(1.0, abs(
            float(operating_point[k]))) or k not in op for k in inputs):
        raise SearchError(f"held-out experiment {exp.name!r} has operating point {op}, "
                          f"the models {dict(operating_point)}; validate on welds of "
                          "the same operating point")
    return exp.inputs - np.array([float(operating_point[k]) for k in inputs])[:, None]


def _model_offset(model: Any, name: str) -> float:
    """The model's own b0 for experiment ``name``: its own, else the mean of a pooled
    model's per-experiment offsets."""
    icpt = model.intercept
    if isinstance(icpt, Mapping):
        return float(icpt[name]) if name in icpt else float(np.mean(list(icpt.values())))
    return float(icpt)


def validate(models: Mapping[str, Any], experiments: Sequence[Experiment],
             operating_point: Mapping[str, float], *,
             horizons: Sequence[int] = HORIZONS, offset: str = "estimated",
             source: str | None = None, initial_state: str | None = None) -> Validation:
    """Free-run and k-step fit % of every model and output on held-out experiments.

    Parameters
    ----------
    models : mapping of str to model
        Multi-output models by name (e.g. :class:`~gtawid.core.model.MAModel`): each has
        ``outputs``, a mapping of output name to an output model with ``predict``,
        ``intercept`` and ``max_lag`` (and, with output lags, ``predict_ahead``:
        :func:`predict_ahead`).
    experiments : sequence of Experiment
        The held-out welds, of the models' inputs, outputs and operating point.
    operating_point : mapping of str to float
        The models' operating point (input units).
    horizons : sequence of int
        k-step horizons (samples, >= 1).
    offset : {"estimated", "model"}
        The held-out welds' b0 (module docstring).
    source : str, optional
        Where the experiments came from, for the record.
    initial_state : {"offset", "estimate"} or None
        How the free run of a model with output lags starts (module docstring);
        ``estimate`` needs ``offset="estimated"``. None: the default
        (:data:`gtawid.defaults.INITIAL_STATE`, ``estimate``) with an estimated offset,
        ``offset`` with the model's own b0. Models without output lags have no state to
        fit: ``estimate`` of them is ``offset`` (and is recorded so).

    Returns
    -------
    Validation

    Raises
    ------
    SearchError
        No model or experiment; a bad horizon, offset or initial state; an experiment of other
        channels or another operating point; an output with no scored sample.
    """
    if not models:
        raise SearchError("no model to validate")
    experiments = list(experiments)
    if not experiments:
        raise SearchError("no held-out experiment to validate on")
    if offset not in OFFSETS:
        raise SearchError(f"offset must be one of {', '.join(OFFSETS)}; got {offset!r}")
    if initial_state is None:
        initial_state = defaults.INITIAL_STATE if offset == "estimated" else "offset"
    if initial_state == "estimate" and not any(
            getattr(om, "na", 0) for m in models.values() for om in m.outputs.values()):
        initial_state = "offset"    # no output lags: no state, the offset alone (the same)
    if initial_state not in INITIAL_STATES:
        raise SearchError(f"initial_state must be one of {', '.join(INITIAL_STATES)}; "
                          f"got {initial_state!r}")
    if initial_state == "estimate" and offset != "estimated":
        raise SearchError("initial_state 'estimate' fits b0 with the initial state: it "
                          "needs offset 'estimated'")
    estimate = initial_state == "estimate"
    horizons = tuple(int(k) for k in horizons)
    if any(k < 1 for k in horizons):
        raise SearchError(f"horizons must be >= 1 sample; got {list(horizons)}")
    first = next(iter(models.values()))
    outputs = tuple(first.outputs)
    inputs = tuple(next(iter(first.outputs.values())).inputs)
    devs = {e.name: _deviations(e, inputs, outputs, operating_point) for e in experiments}
    keys = [None, *horizons]
    rows, traces = [], {}
    for o in outputs:
        # every model of the output scored on the same samples: each lag inside the record
        skip = max(m.outputs[o].max_lag for m in models.values())
        for name, mm in models.items():
            om = mm.outputs[o]
            pooled: dict = {"y": [], **{k: [] for k in keys}}
            for e in experiments:
                j = e.output_names.index(o)
                y = np.where(e.measured[j], e.outputs[j], np.nan)
                rows_k = np.flatnonzero(e.measured[j] & (np.arange(e.n) >= skip))
                if rows_k.size < 2:
                    raise SearchError(f"held-out experiment {e.name!r}: output {o!r} has "
                                      f"{rows_k.size} measured sample(s) after the first "
                                      f"{skip} (the longest lag); too short to validate on")
                if estimate and rows_k.size < 2 * (getattr(om, "na", 0) + 1):
                    raise SearchError(
                        f"held-out experiment {e.name!r}: output {o!r} has {rows_k.size} "
                        f"measured sample(s) to score on, too few to estimate an initial "
                        f"state of {om.na} output(s) and b0 (at least twice as many "
                        f"samples as parameters); validate on a longer record or with "
                        f"--initial-state offset")
                # an unstable candidate's free run diverges: its scores come out
                # non-finite (read as unstable by choose_class), without numpy's warnings
                with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                    preds, x0 = {}, []          # x0: the fitted state (none without lags)
                    if estimate and getattr(om, "na", 0):
                        b0, x0, preds[None] = _fitted_start(om, devs[e.name], y, rows_k)
                        x0 = x0.tolist()
                    else:
                        b0 = (_fitted_offset(om, devs[e.name], y, rows_k)
                              if offset == "estimated" else _model_offset(om, e.name))
                    preds.update({k: predict_ahead(om, devs[e.name], y, k, b0)
                                  for k in keys if k not in preds})
                    fits = {k: fit_percent(y[rows_k], preds[k][rows_k]) for k in keys}
                rows.append(_row(name, o, e.name, rows_k.size, b0, fits, horizons,
                                 x0 if estimate else ()))
                shown = np.full(e.n, np.nan)
                shown[rows_k] = preds[None][rows_k]
                traces[(name, o, e.name)] = Trace(e.t, y, shown)
                pooled["y"].append(y[rows_k])
                for k in keys:
                    pooled[k].append(preds[k][rows_k])
            if len(experiments) > 1:
                with np.errstate(over="ignore", invalid="ignore"):   # as above
                    pooled_fits = {k: pooled_fit_percent(pooled["y"], pooled[k])
                                   for k in keys}
                rows.append(_row(name, o, "all", sum(y.size for y in pooled["y"]), None,
                                 pooled_fits, horizons, None if estimate else ()))
    return Validation(rows=tuple(rows), horizons=horizons, offset=offset,
                      experiments=tuple(e.name for e in experiments), source=source,
                      traces=traces, initial_state=initial_state)


def _fitted_offset(model: Any, inputs: np.ndarray, y: np.ndarray, rows: np.ndarray
                   ) -> float:
    """The least-squares b0 of the free run on ``rows``: the simulation is affine in b0
    (``yhat(b) = yhat(0) + b g``, ``g = yhat(1) - yhat(0)``: 1 for an MA model), so
    ``b = <y - yhat(0), g> / <g, g>``."""
    y0 = predict_ahead(model, inputs, y, None, 0.0)[rows]
    g = predict_ahead(model, inputs, y, None, 1.0)[rows] - y0
    return float((y[rows] - y0) @ g / (g @ g))


def _fitted_start(model: Any, inputs: np.ndarray, y: np.ndarray, rows: np.ndarray
                  ) -> tuple[float, np.ndarray, np.ndarray]:
    """``b0``, the initial state ``x = (y(t0-1), .., y(t0-na))`` (output units) and the
    free run from it (NaN before ``t0 = rows[0]``) of a model with output lags, ``b0``
    and ``x`` the least-squares fit of the free run to ``y`` on ``rows`` (module
    docstring)."""
    from scipy.signal import lfilter, lfiltic

    na = model.na

    den, t0, n = model.denominator, int(rows[0]), y.size
    steps = n - t0
    w = lfilter([1.0], den, model.input_terms(np.asarray(inputs, float), 0.0)[t0:])
    cols = [lfilter([1.0], den, np.ones(steps))]           # the response to a unit b0
    for i in range(na):                                     # to each unit initial output
        cols.append(lfilter([1.0], den, np.zeros(steps),
                            zi=lfiltic([1.0], den, np.eye(na)[i]))[0])
    design = np.column_stack(cols)
    at = rows - t0
    free = np.full(n, np.nan)
    if not (np.abs(design[at]) < DIVERGED).all() or not (np.abs(w[at]) < DIVERGED).all():
        return math.nan, np.full(na, np.nan), free      # diverged: scores non-finite
    theta = np.linalg.lstsq(design[at], y[rows] - w[at], rcond=None)[0]
    free[t0:] = w + design @ theta
    return float(theta[0]), theta[1:], free


DIVERGED = 1e100
"""A free run (or its response to a unit initial output) beyond this magnitude on the
scored samples has diverged past what a least-squares start can recover (an unstable
model over a long record; beyond it the numbers overflow and LAPACK fails): the
candidate's scores are NaN, read as not scorable by :func:`choose_class`."""


def _json_value(v: Any) -> Any:
    """A row's value for JSON: a non-finite number (the free run of a diverging model,
    an undefined fit) as None (``null``), in lists too."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, list):
        return [_json_value(x) for x in v]
    return v


def _row(model: str, output: str, experiment: str, n: int, b0: float | None, fits: dict,
         horizons: Sequence[int], initial: Sequence[float] | None = ()) -> dict:
    """A row of :attr:`Validation.rows`; ``initial`` (the fitted initial state) kept
    unless it is ``()``, the default's (no estimated state: the rows as before)."""
    row = {"model": model, "output": output, "experiment": experiment,
           "n_samples": int(n), "offset": b0, "fit_free": fits[None],
           **{f"fit_k{k}": fits[k] for k in horizons}}
    return row if initial == () else {**row, "initial_state": initial}


SCORED_SHARE = 0.5
"""A class whose longest lag leaves less than this share of a held-out record to score
is not a candidate of :func:`choose_class` (every class is scored after the longest lag
of any candidate: one long FIR would leave the others a few samples; said in
``skipped``), unless no class leaves as much."""


def _short_scored(candidates: Mapping[str, Mapping[str, Any]],
                  experiments: Sequence[Experiment]) -> dict[str, str]:
    """The classes of ``candidates`` whose longest lag leaves less than
    :data:`SCORED_SHARE` of a held-out record's measured samples (of any output) to
    score, and why; none when that would leave no class."""
    lags = {c: max(om.max_lag for m in models.values() for om in m.outputs.values())
            for c, models in candidates.items()}
    short = {}
    for c, lag in lags.items():
        for e in experiments:
            measured = e.measured.sum(axis=1)
            after = e.measured[:, lag:].sum(axis=1)
            j = int(np.argmin(after - SCORED_SHARE * measured))
            if after[j] < SCORED_SHARE * measured[j]:
                short[c] = (f"its longest lag, {lag} samples, leaves {int(after[j])} of "
                            f"the {int(measured[j])} measured samples of output "
                            f"{e.output_names[j]!r} of {e.name!r} to score, fewer than "
                            f"{100 * SCORED_SHARE:g} %")
                break
    return {} if len(short) == len(candidates) else short


_CHOICE_RULE_HEAD = ("per output, the model class (ma, arx, fir-kernel, each with its "
                     "own structure search, oe, the arx fit refitted as output "
                     "error, and subspace, a common denominator on the arx fit's "
                     "delays) whose model has the best free-run fit % on the held-out "
                     "welds (the general model's, else the mean of the individual "
                     "models'), every class scored on the same samples (after the "
                     "longest lag of any candidate; a class whose longest lag leaves "
                     "less than half of the held-out record is not one)")

CHOICE_RULE = _CHOICE_RULE_HEAD + (
    "; an unstable ARX, OE or subspace candidate (a pole of magnitude >= 1) scores as "
    "unstable and "
    "is never chosen; a tie goes to the earlier class")
"""The rule of :func:`choose_class` in words, printed and kept in models.json."""

CHOICE_RULE_STATE = _CHOICE_RULE_HEAD + (
    "; each free run from its initial state and b0 fitted on the scored samples (as "
    "compare), so that an unstable ARX, OE or subspace candidate (a pole of magnitude "
    ">= 1) is "
    "scored too and may be chosen; a tie goes to the earlier class")
"""The rule of :func:`choose_class` with ``initial_state="estimate"``."""


def is_unstable(model: OutputModel) -> bool:
    """Whether an output model's free run can diverge: output lags whose denominator
    ``A(q)`` has a root of magnitude >= 1 (:meth:`OutputModel.pole_radius`; a moving
    average never)."""
    return model.pole_radius() >= 1.0


@dataclass(frozen=True, eq=False)
class ClassChoice:
    """What :func:`choose_class` chose: ``chosen`` maps output to class; ``scores`` has
    one row per output and candidate class: ``output``, ``model_class``, ``fit_free``
    (the score, %; None for an unstable candidate unless the initial state is
    estimated), ``unstable``, ``n_samples`` (the scored samples, the same for every class
    of the output), ``chosen``."""

    chosen: Mapping[str, str]
    scores: tuple[dict, ...]
    reference: str
    skipped: Mapping[str, str] = field(default_factory=dict)
    """Classes that could not be fitted on the data: their error."""
    rule: str = CHOICE_RULE

    def to_dict(self) -> dict:
        """The ``validation.class_choice`` entry of models.json."""
        return {"rule": self.rule, "scored_model": self.reference,
                "chosen": dict(self.chosen), "scores": [dict(r) for r in self.scores],
                "skipped": dict(self.skipped)}

    def lines(self) -> list[str]:
        """The choice in words: the rule, then per output every class's score."""
        out = [f"Model class chosen by validation: {self.rule}."]
        for o, cls in self.chosen.items():
            rows = [r for r in self.scores if r["output"] == o]
            said = ", ".join(f"{r['model_class']} " + (
                "n/a" if r["fit_free"] is None and not r["unstable"]
                else "unstable" if r["fit_free"] is None
                else f"{r['fit_free']:.1f} %" + (" unstable" if r["unstable"] else ""))
                for r in rows)
            out.append(f"  {o}: {cls} (free run on {rows[0]['n_samples']} samples: "
                       f"{said})")
            if any(r["unstable"] and r["chosen"] for r in rows):
                out.append(f"    the chosen {cls} model is unstable (a pole of magnitude "
                           ">= 1): scored by its free run from the fitted initial state; "
                           "from any other start it diverges (an integrating plant's "
                           "model, not for simulation from rest)")
            left = [r["model_class"] for r in rows if r["unstable"] and r["fit_free"] is None]
            if left and self.rule == CHOICE_RULE:
                out.append(f"    {' and '.join(left)} unstable, not scored: from rest its "
                           "free run diverges; with --initial-state estimate it is scored "
                           "by its free run from the fitted initial state, as compare "
                           "scores it, and may be chosen (what a model of an integrating "
                           "plant needs)")
        out += [f"  not a candidate: {c} ({why})" for c, why in self.skipped.items()]
        return out


def choose_class(candidates: Mapping[str, Mapping[str, Any]],
                 experiments: Sequence[Experiment], operating_point: Mapping[str, float],
                 *, reference: str = "general", horizons: Sequence[int] = HORIZONS,
                 offset: str = "estimated", source: str | None = None,
                 skipped: Mapping[str, str] | None = None,
                 initial_state: str | None = None) -> Validation:
    """Choose the model class per output by the free-run fit % on held-out welds.

    Parameters
    ----------
    candidates : mapping of str to mapping of str to model
        Per class (``"ma"``, ``"arx"``, ...), in order of preference on a tie, its
        models by name (the same names in every class).
    experiments, operating_point, horizons, offset, source, initial_state
        As :func:`validate`; with ``initial_state="estimate"`` an unstable candidate is
        scored and may be chosen (:data:`CHOICE_RULE_STATE`).
    reference : str
        The model whose fit decides (the general one); when a class has no model of
        this name, the mean of its models' fits decides.
    skipped : mapping of str to str, optional
        Classes left out (they could not be fitted) and why, for the record.

    Returns
    -------
    Validation
        Of the chosen models (``rows`` and ``traces`` named as the candidates' models,
        each output the chosen class's), with ``choice`` the :class:`ClassChoice`.

    Raises
    ------
    SearchError
        As :func:`validate`; candidates of different model names.
    """
    short = _short_scored(candidates, experiments)
    candidates = {c: m for c, m in candidates.items() if c not in short}
    skipped = {**(skipped or {}), **short}
    classes = list(candidates)
    names = list(next(iter(candidates.values())))
    if any(list(m) != names for m in candidates.values()):
        raise SearchError("the candidate classes have different models; cannot choose")
    key = {(n, c): f"{n} [{c}]" for c in classes for n in names}
    joint = validate({key[n, c]: candidates[c][n] for c in classes for n in names},
                     experiments, operating_point, horizons=horizons, offset=offset,
                     source=source, initial_state=initial_state)
    scores_unstable = joint.initial_state == "estimate"
    pooled = "all" if len(joint.experiments) > 1 else joint.experiments[0]
    rows = {(r["model"], r["output"]): r for r in joint.rows if r["experiment"] == pooled}
    scored = [reference] if reference in names else names
    outputs = tuple(next(iter(candidates[classes[0]].values())).outputs)
    chosen, scores = {}, []
    for o in outputs:
        best, best_fit = classes[0], -math.inf
        per = []
        for c in classes:
            unstable = any(is_unstable(candidates[c][n].outputs[o]) for n in scored)
            fits = [rows[key[n, c], o]["fit_free"] for n in scored]
            fit = None if (unstable and not scores_unstable) or not all(
                map(math.isfinite, fits)) else float(np.mean(fits))
            per.append({"output": o, "model_class": c, "fit_free": fit,
                        "unstable": unstable, "n_samples": rows[key[scored[0], c], o][
                            "n_samples"]})
            if fit is not None and fit > best_fit:
                best, best_fit = c, fit
        chosen[o] = best
        scores += [{**r, "chosen": r["model_class"] == best} for r in per]
    rev = {k: nc for nc, k in key.items()}          # candidate key -> (name, class)
    kept = tuple({**r, "model": rev[r["model"]][0]} for r in joint.rows
                 if rev[r["model"]][1] == chosen[r["output"]])
    traces = {(rev[m][0], o, e): t for (m, o, e), t in joint.traces.items()
              if rev[m][1] == chosen[o]}
    lagged = any(getattr(candidates[chosen[o]][n].outputs[o], "na", 0)
                 for o in outputs for n in names)
    if not lagged and joint.initial_state == "estimate":    # no state kept: offset
        kept = tuple({k: v for k, v in r.items() if k != "initial_state"} for r in kept)
    return dataclasses.replace(joint, rows=kept, traces=traces,
                               initial_state=(joint.initial_state if lagged
                                              else "offset"),
                               choice=ClassChoice(chosen, tuple(scores),
                                                  scored[0] if len(scored) == 1
                                                  else "mean of the individual models",
                                                  dict(skipped or {}),
                                                  CHOICE_RULE_STATE if scores_unstable
                                                  else CHOICE_RULE))
