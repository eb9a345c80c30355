"""Identification of a store's experiments: individual and general (pooled) models.

For every experiment and every output, :func:`identify` scores the whole delay/order grid
(:mod:`gtawid.ident.search`), fits the chosen structure by least squares on the same common
sample (:mod:`gtawid.ident.fit`) and checks the residuals (:mod:`gtawid.ident.diagnostics`). The
general model pools all experiments into one structure and one set of coefficients with
each experiment's own offsets (Section 5.2 of the paper): ``joint`` (one intercept per
experiment estimated with the coefficients) or ``individual`` (subtract each experiment's
individual ``b0`` first, then fit without intercept).

:class:`Identification` writes ``models.json`` (format ``gtawid.models/1``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from gtawid import defaults
from gtawid.ident.diagnostics import (XCORR_Z, Diagnostics, kstep_errors,
                                      residual_diagnostics)
from gtawid.errors import SearchError
from gtawid.ident.fit import OutputFit, fit_lagged
from gtawid.core.model import (ESTIMATORS, GENERAL, MODEL_CLASSES, RATIONAL_CLASSES,
                               MAModel, ModelSet, OutputModel, check_max_na)
from gtawid.core.regressors import scored_rows, stack
from gtawid.core.validate import check_choice, check_fraction, check_int
from gtawid.ident.criteria import CRITERIA, DEFAULT_CRITERION
from gtawid.ident.search import Grid, SearchResult, check_grid, search_output
from gtawid.core.experiment import Experiment, check_outputs_measured

if TYPE_CHECKING:  # pandas is imported where a frame is built: quick start-up
    import pandas as pd


@dataclass(frozen=True)
class Settings:
    """How to identify.

    Parameters
    ----------
    grid : Grid
        Delays 0..max_delay and orders 1..max_order per channel (samples).
    criterion : {"bic", "aic", "ftest"}
        Structure selection rule.
    alpha : float
        F-test significance level.
    general : bool
        Also fit the pooled general model over all experiments.
    offsets : {"joint", "individual"}
        Offsets of the general model.
    validate : float or None
        Hold out this fraction (0 < f < 1) of each experiment's end for k-step-ahead
        prediction errors; the search and fit use the rest.
    top : int
        Ranked candidates kept per output.
    jobs : int
        Worker processes for the searches (forked; 1 runs them in this process). The
        search kernel is many small numpy calls, so threads would contend for the GIL.
    estimator : {"ls", "tc", "dc", "ss"}
        ``ls``: least squares on the chosen structure. A kernel: the kernel-regularized
        FIR of :mod:`gtawid.ident.kernel` (taps from a marginal-likelihood delay, started
        at the search's, to the grid's longest lag; posterior mean and covariance).
        With ``model_class="fir-kernel"``: the kernel (``ls`` means ``tc``).
    model_class : {"ma", "arx", "fir-kernel", "oe", "subspace"}
        ``ma``: the paper's moving-average model; ``arx``: output lags ``na = 0 ..
        max_na`` searched with the inputs' structure (:mod:`gtawid.ident.arx_search`);
        ``fir-kernel``: no search, an FIR of ``taps`` lags per input
        (:mod:`gtawid.ident.firkernel`), delays up to the grid's ``max_delay`` by
        marginal likelihood; ``oe``: the ARX search, then an output-error model on its
        windows by free-run prediction error (:mod:`gtawid.ident.oe`); ``subspace``: the
        ARX search, then one common denominator per output on its delays, its poles
        from a subspace estimate, refined by free-run prediction error
        (:mod:`gtawid.ident.subspace`).
    max_na : int
        Largest number of output lags of the ARX search (``arx``, ``oe``, ``subspace``).
    taps : int, optional
        fir-kernel: the longest lag (samples); default :func:`firkernel.choose_taps`.
    min_lag : {1, 0} or None
        The first lag a channel may act from: 1 (delays ``0 .. max_delay``, the paper's)
        or 0 (also a same-sample term, delay -1, MATLAB's ``nk = 0``:
        :mod:`gtawid.ident.lagzero`). None: not asked (``gtawid fit`` takes the process's
        ``[process.search] min_lag``, :func:`gtawid.workflows.with_grid`), which is 1.
    """

    grid: Grid = Grid()
    criterion: str = DEFAULT_CRITERION
    alpha: float = defaults.FTEST_ALPHA
    general: bool = True
    offsets: str = defaults.FIT_OFFSETS
    validate: float | None = None
    top: int = defaults.FIT_TOP
    jobs: int = defaults.FIT_JOBS
    estimator: str = defaults.FIT_ESTIMATOR
    model_class: str = "ma"
    max_na: int = defaults.ARX_MAX_NA
    taps: int | None = None
    min_lag: int | None = None
    grid_auto: dict | None = None
    """What ``--grid auto`` did to reach ``grid`` (:meth:`gtawid.ident.autogrid.GridAuto.to_dict`);
    None: the grid is the one asked (then ``to_dict`` has no ``grid_auto`` key)."""

    def __post_init__(self) -> None:
        check_choice(self.estimator, "estimator", ESTIMATORS, error=SearchError)
        check_choice(self.model_class, "model_class", MODEL_CLASSES, error=SearchError)
        object.__setattr__(self, "max_na", check_max_na(self.max_na))
        if self.model_class in RATIONAL_CLASSES and self.estimator != "ls":
            raise SearchError(f"estimator {self.estimator!r} is a kernel-regularized FIR; "
                              f"the {self.model_class} model class is fitted by least "
                              "squares (ls)")
        check_choice(self.criterion, "criterion", CRITERIA, error=SearchError)
        check_choice(self.offsets, "offsets", defaults.OFFSET_MODES, error=SearchError)
        check_fraction(self.alpha, "alpha", error=SearchError)
        if self.validate is not None:
            check_fraction(self.validate, "validate", error=SearchError)
        check_int(self.top, "top", 1, error=SearchError)
        check_int(self.jobs, "jobs", 1, error=SearchError)
        if self.min_lag is not None:
            check_int(self.min_lag, "min_lag", 0, 1, error=SearchError)

    def to_dict(self) -> dict:
        return {"max_delay": self.grid.max_delay, "max_order": self.grid.max_order,
                "max_lag": self.max_lag, "criterion": self.criterion,
                "alpha": self.alpha, "general": self.general, "offsets": self.offsets,
                "validate": self.validate,
                **({} if self.estimator == "ls" else {"estimator": self.estimator}),
                **({} if self.model_class == "ma" else {"model_class": self.model_class}),
                **({"max_na": self.max_na} if self.model_class in RATIONAL_CLASSES
                   else {}),
                **({"taps": self.taps, "kernel": self.kernel} if self.fir_kernel else {}),
                **({"min_lag": 0} if self.min_lag == 0 else {}),
                **({} if self.grid_auto is None else {"grid_auto": self.grid_auto})}

    @property
    def fir_kernel(self) -> bool:
        return self.model_class == "fir-kernel"

    @property
    def kernel(self) -> str:
        """The fir-kernel's kernel: the estimator's, ``tc`` for ``ls``."""
        return "tc" if self.estimator == "ls" else self.estimator

    @property
    def max_lag(self) -> int:
        """The longest lag fitted: the taps of a fir-kernel, else the grid's."""
        return self.taps if self.fir_kernel and self.taps else self.grid.max_lag


@dataclass(frozen=True, eq=False)
class OutputResult:
    """Search, fit and diagnostics of one output of one model."""

    search: SearchResult | None
    fit: OutputFit
    diagnostics: Diagnostics
    gain_intervals: dict | None = None
    """The recorded static-gain intervals (:func:`gtawid.analysis.intervals.record`)."""
    kernel: dict | None = None
    """A fir-kernel's ``kernel`` entry (:meth:`FIRKernelFit.to_dict`); it has no search."""
    subspace: dict | None = None
    """A subspace fit's ``subspace`` entry (:meth:`SubspaceFit.to_dict`: its order)."""
    min_lag: int = 1
    """0: the search ran on advanced inputs (:mod:`gtawid.ident.lagzero`); its record is
    said in the model's delays."""
    na_searched: bool = True
    """The fit's output lags are the search's (ARX); False for an oe fit, whose ``ar`` is
    one pole per input on the ARX search's windows, a subspace fit's its own order
    (:func:`refit_from_arx`)."""

    def to_dict(self, top: int = defaults.FIT_TOP) -> dict:
        if self.search is None:   # fir-kernel: its kernel, no covariance of its many taps
            d = self.fit.to_dict()
            d.pop("covariance", None)      # the gains' posterior is in gain_intervals
            d["kernel"] = dict(self.kernel)
        else:
            d = with_edges(self.fit.to_dict(), self.search, self.na_searched)
        d["standard_errors"] = self.fit.bse.tolist()
        if self.search is not None:
            d["search"] = self.search.to_dict(top)
            if self.min_lag == 0:
                from gtawid.ident.lagzero import search_record
                d["search"] = search_record(d["search"])
        d["diagnostics"] = self.diagnostics.to_dict()
        if self.gain_intervals is not None:
            d["gain_intervals"] = self.gain_intervals
        if self.subspace is not None:
            d["subspace"] = dict(self.subspace)
        return d


def with_edges(entry: dict, search: SearchResult, na_searched: bool = True) -> dict:
    """An output's ``models.json`` entry with ``at_edge`` in every channel: which of the
    delay and order the search chose is the grid's largest (:meth:`SearchResult.at_edge`;
    ``[]``: neither), and for an ARX fit (``na_searched``) whether its na is ``max_na``
    (an oe fit's ``ar`` is not the search's: ``[]``). Returns ``entry``, changed."""
    for u, edges in search.at_edge().items():
        entry["channels"][u]["at_edge"] = list(edges)
    if "ar" in entry and hasattr(search, "max_na"):        # ARX: na at max_na too
        entry["ar"]["at_edge"] = ["na"] if (na_searched and search.max_na
                                            and search.na >= search.max_na) else []
    return entry


def edge_notes(name: str, entry: Mapping, grid: Grid) -> list[str]:
    """One phrase per channel of model ``name``'s ``models.json`` entry whose chosen delay
    or order is the grid's largest (its ``at_edge``, :func:`with_edges`)."""
    notes = []
    tops = {"delay": grid.max_delay, "order": grid.max_order}
    for output, d in entry["outputs"].items():
        for u, ch in d["channels"].items():
            edges = ch.get("at_edge", [])
            if edges:
                notes.append(f"model {name}, {output} <- {u}: " + ", ".join(
                    f"{k} {ch[k]} = max_{k} {tops[k]}" for k in edges))
        if d.get("ar", {}).get("at_edge"):
            notes.append(f"model {name}, {output}: na {d['ar']['na']} = max_na (widen "
                         "--max-na)")
    return notes


LAG_ZERO_Z = 3.29
"""The two-sided 99.9 % normal quantile: a residual-input correlation at lag 0 beyond
``LAG_ZERO_Z / sqrt(n)`` is said by :func:`lag_zero_notes` (a well-specified model
leaves one there about once in a thousand)."""


def lag_zero_notes(name: str, entry: Mapping, min_lag: int | None) -> list[str]:
    """One phrase per output and input of model ``name``'s ``models.json`` entry whose
    residuals correlate with the input on the same sample although the fit could not
    use it: the input-residual correlation is largest at lag 0
    (``diagnostics.input_residual_xcorr``, :func:`gtawid.ident.diagnostics.residual_diagnostics`),
    beyond the 99.9 % band ``LAG_ZERO_Z / sqrt(n)``, and the channel acts from lag 1 or
    later (its delay >= 0) in a fit that did not allow lag 0 (``min_lag`` not 0). Such
    an output moves within the sample of its input (a direct feedthrough, MATLAB's
    ``nk = 0``), which only ``--min-lag 0`` can fit."""
    if min_lag == 0:
        return []
    notes = []
    for output, d in entry["outputs"].items():
        xcorr = (d.get("diagnostics") or {}).get("input_residual_xcorr") or {}
        bound = xcorr.get("bound")
        band = bound * LAG_ZERO_Z / XCORR_Z if bound else None    # the recorded 95 %'s
        for u, r in (xcorr.get("max") or {}).items():
            ch = d["channels"].get(u)
            if (band and ch is not None and ch["delay"] >= 0 and xcorr["lag"][u] == 0
                    and r > band):
                notes.append(f"model {name}, {output} <- {u}: |r| = {r:.2f} at lag 0 "
                             f"(99.9 % band {band:.3f})")
    return notes


LAG_ZERO_HEADING = ("Residuals that move with an input on the same sample (the largest "
                    "input-residual correlation is at lag 0, which the channels, acting "
                    "from lag 1, cannot fit: the output may react within the sample; "
                    "allow a same-sample term with --min-lag 0, or min_lag = 0 in the "
                    "process's [process.search], docs/methods.md):")
"""What :func:`notes_summary` says before :func:`lag_zero_notes`."""


def notes_summary(heading: str, notes: Sequence[str], fmt: str = "text") -> str:
    """``heading``, then a line (or for ``fmt="md"`` a list item) per note; ``""`` when
    there is none."""
    if not notes:
        return ""
    if fmt == "md":
        return "\n".join([heading, "", *(f"- {n}" for n in notes)])
    return "\n".join([heading, *(f"  {n}" for n in notes)])


def edge_summary(notes: Sequence[str], fmt: str = "text") -> str:
    """The channels at the edge of the grid in words (:data:`EDGE_HEADING`, then a line,
    or for ``fmt="md"`` a list item, per phrase of :func:`edge_notes`); ``""`` when there
    is none."""
    return notes_summary(EDGE_HEADING, notes, fmt)


EDGE_HEADING = ("At the edge of the grid (a chosen delay or order is the grid's largest: "
                "the criterion may want more than the grid offers; widen --max-delay / "
                "--max-order and fit again):")
"""What :meth:`Identification.edge_summary` says before the channels at the edge."""


@dataclass(frozen=True, eq=False)
class ModelFit:
    """All outputs of one model (an experiment's individual model, or the general one)."""

    name: str
    experiments: tuple[str, ...]
    outputs: dict[str, OutputResult]
    model_class: str = "ma"

    @property
    def model(self) -> MAModel:
        return MAModel(outputs={k: r.fit.model for k, r in self.outputs.items()},
                       experiments=self.experiments, model_class=self.model_class)


@dataclass(frozen=True, eq=False)
class Identification:
    """The result of :func:`identify`: every model, and what it took.

    Attributes
    ----------
    models : dict of str to ModelFit
        Keyed by experiment name, plus ``"general"``.
    settings : Settings
    operating_point : dict of str to float
    seconds : float
        Wall time of the searches and fits (s).
    """

    models: dict[str, ModelFit]
    settings: Settings
    operating_point: dict[str, float]
    seconds: float = 0.0
    n_structures: int = 0
    validation: object | None = None
    """The :class:`~gtawid.ident.validation.Validation` on held-out welds, if asked."""

    def to_dict(self) -> dict:
        """The ``models.json`` document: :meth:`ModelSet.to_dict` of the models, each
        output with its fit (parameters, covariance), search and diagnostics, and the
        settings."""
        doc = self.model_set().to_dict()
        for name, m in self.models.items():
            for o, r in m.outputs.items():
                doc["models"][name]["outputs"][o].update(r.to_dict(self.settings.top))
        doc["settings"] = self.settings.to_dict()
        if self.validation is not None:
            doc["validation"] = self.validation.to_dict()
        return doc

    def model_set(self) -> ModelSet:
        return ModelSet(models={k: m.model for k, m in self.models.items()},
                        operating_point=dict(self.operating_point))

    def diagnostics_frame(self) -> pd.DataFrame:
        """One row per model and output: whiteness, input-residual correlation, validation."""
        import pandas as pd

        return pd.DataFrame([diagnostics_row(name, o, d)
                             for name, entry in self._document["models"].items()
                             for o, d in entry["outputs"].items()])

    def to_markdown(self, top: int = 5) -> str:
        """Diagnostics and the ranked candidates of every model, as Markdown."""
        return models_markdown(self.settings, self.n_structures,
                               self.diagnostics_frame().to_dict("records"),
                               [(name, o, r.search.top_rows(top))
                                for name, m in self.models.items()
                                for o, r in m.outputs.items() if r.search], top,
                               self.edge_notes(), self.validation)

    @functools.cached_property
    def _document(self) -> dict:
        """:meth:`to_dict`, built once for what is read of it (rows, notes, the
        diagnostics): not to be changed (:meth:`to_dict` gives a document of one's
        own)."""
        return self.to_dict()

    def edge_notes(self) -> list[str]:
        """A phrase per channel whose chosen delay or order is the grid's largest
        (``at_edge`` in :meth:`to_rows` and models.json), in model order."""
        return [n for name, entry in self._document["models"].items()
                for n in edge_notes(name, entry, self.settings.grid)]

    def edge_summary(self, fmt: str = "text") -> str:
        """:func:`edge_summary` of :meth:`edge_notes`."""
        return edge_summary(self.edge_notes(), fmt)

    def lag_zero_summary(self, fmt: str = "text") -> str:
        """:func:`lag_zero_notes` of every model, under :data:`LAG_ZERO_HEADING`
        (``""``: none)."""
        return notes_summary(LAG_ZERO_HEADING, [
            n for name, entry in self._document["models"].items()
            for n in lag_zero_notes(name, entry, self.settings.min_lag)], fmt)

    def to_frame(self) -> pd.DataFrame:
        """One row per model, output and input channel."""
        import pandas as pd

        return pd.DataFrame(self.to_rows())

    def to_rows(self) -> list[dict]:
        """The rows of :meth:`to_frame` as dicts (without importing pandas)."""
        return [row for name, entry in self._document["models"].items()
                for row in entry_rows(name, entry)]


def entry_rows(name: str, entry: Mapping) -> list[dict]:
    """The rows ``gtawid fit`` prints for one ``models.json`` entry: one per output and
    input channel (for ARX its output lags na, then delay, order, static gain ``B(1) /
    A(1)``, b0, sigma, samples, Ljung-Box p)."""
    rows = []
    for out, d in entry["outputs"].items():
        m = OutputModel.from_dict(d, f"models.{name}.outputs.{out}")
        for inp, ch in m.channels.items():
            rows.append({"model": name, "output": out, "input": inp,
                         **({} if m.ar is None else {"na": m.na}),
                         "delay": ch.delay, "order": ch.order,
                         "static_gain": m.gain(inp),
                         "b0": m.intercept if not isinstance(m.intercept, dict) else np.nan,
                         "sigma": d["sigma"], "n_samples": d["n_samples"],
                         "lb_pvalue": d["diagnostics"]["ljung_box"]["pvalue"],
                         "at_edge": list(d["channels"][inp].get("at_edge", []))})
    return rows


def diagnostics_row(name: str, output: str, d: Mapping) -> dict:
    """One row of the diagnostics table from an output's ``models.json`` entry ``d``."""
    dg = d["diagnostics"]
    xc = dg["input_residual_xcorr"]
    row = {"model": name, "output": output, "n_samples": d["n_samples"],
           "sigma": d["sigma"], "ljung_box_p": dg["ljung_box"]["pvalue"],
           "xcorr_bound": xc["bound"]}
    for inp in d["channels"]:
        row[f"xcorr_{inp}"] = xc["max"][inp]
        row[f"lag_{inp}"] = xc["lag"][inp]
    if dg["validation"] is not None:
        row["validation_rms"] = dg["validation"]["rms"][0]
    return row


def models_markdown(s: Settings, n_structures: int, diagnostics: Sequence[Mapping],
                    tops: Iterable[tuple[str, str, Sequence[Mapping]]], top: int = 5,
                    edges: Sequence[str] = (), validation=None) -> str:
    """``gtawid fit --report``: the diagnostics rows (:func:`diagnostics_row`), the
    channels at the grid's edge (``edges``, :func:`edge_notes`), the fit % on held-out
    welds (``validation``, a :class:`~gtawid.ident.validation.Validation`) and each
    model's and output's ranked candidates (``(model, output, rows)``), as Markdown
    (from the rows, :func:`gtawid.report.tables.as_table`: pandas only where needed)."""
    from gtawid.report.tables import as_table, render

    fitted = (f"fir-kernel models: kernel {s.kernel}, lags up to {s.taps} per input, "
              f"delays 0..{s.grid.max_delay} and hyperparameters by marginal likelihood (no "
              "structure search)" if s.fir_kernel else
              f"Grid: delays 0..{s.grid.max_delay}, orders 1..{s.grid.max_order} per input "
              f"({n_structures:,} structures scored); criterion {s.criterion}"
              + (f" (alpha {s.alpha})" if s.criterion == "ftest" else ""))
    out = ["# Structure search and diagnostics", "",
           fitted + f"; general-model offsets {s.offsets}.", "",
           "## Residual diagnostics", "",
           "Ljung-Box p-value of the residuals (smallest over the experiments; small: "
           "not white), the largest |corr(e(k), u(k-m))| over m = 0..20 per input and "
           "the lag where it is, beside the 95 % band 1.96/sqrt(n).", "",
           render(as_table(diagnostics), "md"), "",
           *([] if validation is None else
             ["## Validation on held-out data", "", f"Criterion: {validation.criterion}; "
              f"{validation.starts()}; held out: {validation.source}.", "",
              render(as_table(validation.to_rows()), "md"), ""])]
    if s.fir_kernel:
        return "\n".join(out)
    out += ["## At the edge of the grid", "",
            edge_summary(edges, "md") or "No chosen delay or order is the grid's largest.",
            "",
            f"## Top {top} candidates per model and output (ranked by "
            f"{'bic' if s.criterion == 'ftest' else s.criterion})", ""]
    for name, o, rows in tops:
        out += [f"### {name}, {o}", "", render(as_table(list(rows)[:top]), "md"), ""]
    return "\n".join(out)


def training_split(exp: Experiment, fraction: float | None) -> tuple[Experiment, np.ndarray]:
    """The training part of ``exp`` and the held-out sample indices (last ``fraction``)."""
    if fraction is None:
        return exp, np.zeros(0, dtype=int)
    cut = int(round(exp.n * (1 - fraction)))
    train = dataclasses.replace(exp, inputs=exp.inputs[:, :cut], outputs=exp.outputs[:, :cut],
                                measured=exp.measured[:, :cut], t=exp.t[:cut])
    return train, np.arange(cut, exp.n)


def held_rows(exp: Experiment, held: np.ndarray, output: str, max_lag: int) -> np.ndarray:
    """The held-out samples of ``exp`` on which ``output`` is validated: measured, and at
    least ``max_lag`` samples into the record (so that every lag is known)."""
    j = exp.output_names.index(output)
    return held[(held >= max_lag) & exp.measured[j, held]]


MIN_HELD_OUT = 5
"""Fewest held-out samples per experiment and output that ``validate`` must leave (the
k-step RMS error of fewer is not worth reporting)."""


def check_experiments(experiments: Sequence[Experiment], settings: Settings) -> None:
    """Refuse data that cannot be identified, before any search starts.

    Raises
    ------
    SearchError
        An output is constant over an experiment's (training) samples, so every structure
        fits it exactly and the criteria are ``-inf``; ``settings.validate`` holds out
        fewer than :data:`MIN_HELD_OUT` scored samples of an experiment; or the grid is
        too large for an experiment's record (:func:`check_grids`).
    """
    check_outputs_measured(experiments, SearchError)    # before any length or grid
    for e in experiments:
        train, held = training_split(e, settings.validate)
        for j, o in enumerate(e.output_names):
            rows = scored_rows(train, o, settings.max_lag)
            y = train.outputs[j, rows]
            if rows.size and np.ptp(y) <= 1e-12 * max(1.0, float(np.max(np.abs(y)))):
                raise SearchError(f"experiment {e.name!r}: output {o!r} is constant "
                                  f"({float(y[0]):g}) over its {rows.size} scored samples; "
                                  "there is no dynamics to identify (leave the experiment "
                                  "out with --experiments)")
            if settings.validate is not None:
                n_held = held_rows(e, held, o, settings.max_lag).size
                if n_held < MIN_HELD_OUT:
                    raise SearchError(
                        f"validate = {settings.validate:g} holds out {n_held} measured "
                        f"sample(s) of output {o!r} of experiment {e.name!r} ({e.n} "
                        f"samples); at least {MIN_HELD_OUT} are needed: raise --validate "
                        f"to >= {math.ceil(MIN_HELD_OUT / e.n * 1000) / 1000:g}")
    if not settings.fir_kernel:
        _check_grid_lengths(experiments, settings)     # measured: checked above


def check_grids(experiments: Sequence[Experiment], settings: Settings, *,
                stands_for_all: bool = False) -> None:
    """Refuse a grid too large for the record of an experiment, before any search: the
    pooled searches, which have more samples, would otherwise run first and stop on
    something else (:func:`gtawid.ident.search.check_grid`).

    The message names the experiment, unless there are several and all of them fail
    alike (records of one length), or ``stands_for_all`` (a batch checks its first weld
    before it starts; each weld is checked again when it is fitted): then it is said of
    the data.

    Raises
    ------
    SearchError
        The grid's largest candidate has at least as many parameters as an experiment's
        (training) record has scored samples of an output; the message gives the largest
        feasible grid.
    """
    check_outputs_measured(experiments, SearchError)    # before the grid's lengths
    _check_grid_lengths(experiments, settings, stands_for_all)


def _check_grid_lengths(experiments: Sequence[Experiment], settings: Settings,
                        stands_for_all: bool = False) -> None:
    """:func:`check_grids` of experiments whose outputs are known to be measured."""
    train = [training_split(e, settings.validate)[0] for e in experiments]
    for o in train[0].output_names:
        failed = []
        for e in train:
            try:
                check_grid(stack([e], o, settings.grid.max_lag), settings.grid, "joint",
                           who="")
            except SearchError as err:
                failed.append((e.name, str(err)))
        if failed:
            name, message = failed[0]
            alike = stands_for_all or (len(train) > 1 and len(failed) == len(train)
                                       and len({m for _, m in failed}) == 1)
            raise SearchError(message if alike else f"experiment {name!r}: {message}")


def _arx(experiments: list[Experiment], output: str, settings: Settings, offsets: str,
         base: dict | None) -> tuple[SearchResult, OutputFit]:
    """The ARX search (:func:`gtawid.ident.arx_search.search_arx`) of one output and the
    least-squares fit of the structure it chose, on its common sample."""
    from gtawid.ident.arx_search import arx_stack, individual_lags, search_arx

    ad = arx_stack(experiments, output, settings.grid.max_lag, settings.max_na)
    res = search_arx(ad, settings.grid, criterion=settings.criterion, alpha=settings.alpha,
                     offsets=offsets, base=base, top=settings.top)
    return res, fit_lagged(ad.data, res.structure, offsets=offsets, base=base,
                           criterion=settings.criterion,
                           ar_lags=individual_lags(ad, res.na, offsets, base))


def _refitted(experiments: list[Experiment], output: str, settings: Settings,
              offsets: str, base: dict | None) -> tuple[SearchResult, OutputFit, dict]:
    """The ARX search of one output (:func:`_arx`) and the fit of the class of
    :data:`REFITS` on its windows or delays and samples (:func:`_refit`)."""
    res, arx = _arx(experiments, output, settings, offsets, base)
    return (res, *_refit(settings.model_class)(experiments, arx, offsets=offsets,
                                               base=base))


MODEL_FITS = {"arx": lambda *a: (*_arx(*a), {}), "oe": _refitted, "subspace": _refitted}
"""The search and fit of one output for each searched model class but ``ma`` (whose path
is :func:`_one`'s own; a fir-kernel has no search): ``fn(experiments, output, settings,
offsets, base) -> (search result, OutputFit, what the OutputResult keeps besides)``."""


def _one(experiments: list[Experiment], output: str, settings: Settings, offsets: str,
         base: dict | None, full: list[Experiment], held: dict) -> OutputResult:
    """The search, fit and check of one output (:func:`_checked`); with ``min_lag`` 0
    the search and fit on the inputs advanced by one sample, moved back
    (:mod:`gtawid.ident.lagzero`), and checked on the experiments themselves."""
    if settings.min_lag != 0:
        return _checked(*_searched(experiments, output, settings, offsets, base),
                        experiments, output, settings, full, held)
    from gtawid.ident.lagzero import advance, from_advanced, kernel_record, search_settings

    res, fit, extra = _searched([advance(e) for e in experiments], output,
                                search_settings(settings), offsets, base)
    extra = {**extra, "kernel": kernel_record(extra.get("kernel"))}
    return _checked(res, from_advanced(fit), extra, experiments, output, settings, full,
                    held)


def _searched(experiments: list[Experiment], output: str, settings: Settings,
              offsets: str, base: dict | None
              ) -> tuple[SearchResult | None, OutputFit, dict]:
    """The search (None for a fir-kernel) and fit of one output, and what the
    :class:`OutputResult` keeps besides (``gain_intervals``, ``kernel``)."""
    if settings.fir_kernel:
        from gtawid.ident.firkernel import fit_experiments
        fk = fit_experiments(experiments, output, settings.taps, settings.grid.max_delay,
                             settings.kernel, offsets=offsets, base=base)
        return None, fk.fit, {"gain_intervals": fk.gains_record(), "kernel": fk.to_dict()}
    if settings.model_class != "ma":
        return MODEL_FITS[settings.model_class](experiments, output, settings, offsets,
                                                base)
    data = stack(experiments, output, settings.grid.max_lag)
    res = search_output(data, settings.grid, criterion=settings.criterion,
                        alpha=settings.alpha, offsets=offsets, base=base)
    if settings.estimator == "ls":
        fit = fit_lagged(data, res.structure, offsets=offsets, base=base,
                         criterion=settings.criterion)
    else:
        from gtawid.ident.kernel import as_output_fit, kernel_fit
        kf = kernel_fit(data, settings.grid, settings.estimator, offsets=offsets, base=base,
                        start={i: d for i, (d, _) in res.structure.items()})
        fit = as_output_fit(kf, data, offsets=offsets, base=base,
                            criterion=settings.criterion)
    from gtawid.ident.average import record
    extra = {"gain_intervals": record(res.gram, res)}            # the search's Gram
    res.release()                           # the table's fit term: not needed any more
    return res, fit, extra


def _checked(res: SearchResult | None, fit: OutputFit, extra: Mapping,
             experiments: list[Experiment], output: str, settings: Settings,
             full: list[Experiment], held: dict) -> OutputResult:
    """The :class:`OutputResult` of a search (None for a fir-kernel) and fit, ``extra``
    what it keeps besides (:func:`_searched`), with the residual diagnostics and
    (``settings.validate``) the k-step errors on the held-out samples."""
    diag = residual_diagnostics(fit, experiments)
    if settings.validate is not None:
        lag = max(settings.max_lag, fit.model.na)
        rows = {e.name: held_rows(e, held[e.name], output, lag) for e in full}
        val = kstep_errors(fit.model, full, output, rows)
        diag = dataclasses.replace(diag, validation={"fraction": settings.validate, **val})
    return OutputResult(search=res, fit=fit, diagnostics=diag,
                        gain_intervals=extra.get("gain_intervals"),
                        kernel=extra.get("kernel"), subspace=extra.get("subspace"),
                        min_lag=0 if settings.min_lag == 0 else 1,
                        na_searched=settings.model_class not in REFITS)


def _recording(fn: Callable, *args) -> tuple:
    """``fn(*args)`` and the warnings it raised, as (message, category) pairs."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = fn(*args)
    return out, [(str(w.message), w.category) for w in caught]


def run_jobs(fn: Callable, args: Iterable[tuple], jobs: int,
         finished: Callable[[int], None] | None = None) -> list:
    """``[fn(*a) for a in args]``, in ``jobs`` forked processes when that is > 1.

    Warnings raised in a worker are raised again here, in order, so that none is lost.
    ``finished(n)``, if given, is called each time a call finishes (n of them so far);
    the results keep the order of ``args`` whatever the order they finish in.
    """
    args = list(args)
    tick = finished or (lambda n: None)
    from gtawid.ident.executor import can_fork, pool  # workers die with this process

    if jobs <= 1 or len(args) <= 1 or not can_fork():
        done = []
        for a in args:
            done.append(_recording(fn, *a))
            tick(len(done))
    else:
        from concurrent.futures import as_completed

        with pool(min(jobs, len(args))) as workers:
            futures = [workers.submit(_recording, fn, *a) for a in args]
            for n, _ in enumerate(as_completed(futures), 1):
                tick(n)
            done = [f.result() for f in futures]
    for _, caught in done:
        for message, category in caught:
            warnings.warn(message, category, stacklevel=2)
    return [out for out, _ in done]


def _as_general(r: OutputResult, name: str) -> OutputResult:
    """The general model of one experiment fitted with joint offsets: its individual
    model, the intercept keyed by the experiment's name."""
    model = r.fit.model
    return dataclasses.replace(r, fit=dataclasses.replace(r.fit, model=dataclasses.replace(
        model, intercept={name: model.intercept_for(None)})))


REFITS = ("oe", "subspace")
"""The classes fitted on an ARX search's result (its windows or delays and samples), by
:func:`refit_from_arx` without a second search."""


def _refit(model_class: str) -> Callable:
    """``fn(experiments, arx_fit, offsets=, base=) -> (OutputFit, extra)``: the class's
    fit from an ARX fit, and what its :class:`OutputResult` keeps besides (the subspace
    class: its ``subspace`` entry)."""
    if model_class == "oe":
        from gtawid.ident.oe import oe_output
        return lambda *a, **k: (oe_output(*a, **k), {})
    from gtawid.ident.subspace import subspace_from_arx

    def subspace(*a, **k):
        sf = subspace_from_arx(*a, **k)
        return sf.fit, {"subspace": sf.to_dict()}
    return subspace


def refit_from_arx(arx: Identification, experiments: Sequence[Experiment],
                   model_class: str = "oe") -> Identification:
    """The ``oe`` or ``subspace`` identification (:data:`REFITS`) of the same data as an
    ``arx`` one, without a second search: every output of every model refitted on its
    ARX fit's windows and samples (:func:`gtawid.ident.oe.oe_output`,
    :func:`gtawid.ident.subspace.subspace_from_arx`; the general model's offsets are the
    settings', each experiment's joint), its search record the ARX search's."""
    if model_class not in REFITS:
        raise ValueError(f"model_class must be one of {', '.join(REFITS)}")
    output_fit = _refit(model_class)
    settings = dataclasses.replace(arx.settings, model_class=model_class)
    split = {e.name: training_split(e, settings.validate) for e in experiments}
    held = {n: s[1] for n, s in split.items()}
    t0 = time.perf_counter()
    models = {}
    for name, m in arx.models.items():
        train = [split[n][0] for n in m.experiments]
        full = [e for e in experiments if e.name in m.experiments]
        offsets = settings.offsets if name == GENERAL else "joint"
        if name == GENERAL and offsets == "joint" and len(m.experiments) == 1:
            models[name] = ModelFit(name, m.experiments, {   # identify's: the individual's
                o: _as_general(r, m.experiments[0])
                for o, r in models[m.experiments[0]].outputs.items()}, model_class)
            continue
        outs = {}
        for o, r in m.outputs.items():
            base = ({n: models[n].outputs[o].fit.model.level_for(None) for n in m.experiments}
                    if offsets == "individual" else None)
            fit, extra = output_fit(train, r.fit, offsets=offsets, base=base)
            outs[o] = _checked(r.search, fit, extra, train, o, settings, full, held)
        models[name] = ModelFit(name, m.experiments, outs, model_class)
    return dataclasses.replace(arx, models=models, settings=settings,
                               seconds=time.perf_counter() - t0, n_structures=0)


def identify(experiments: Sequence[Experiment], settings: Settings = Settings()
             ) -> Identification:
    """Search, fit and check individual models (and the general model) of all outputs.

    Parameters
    ----------
    experiments : sequence of Experiment
        The recordings, sharing inputs, outputs and operating point.
    settings : Settings

    Returns
    -------
    Identification

    Raises
    ------
    SearchError
        Inconsistent experiments, a grid too large for the data, a dead input.
    """
    experiments = list(experiments)
    if not experiments:
        raise SearchError("the store holds no experiments")
    ops = {tuple(sorted(e.operating_point.items())) for e in experiments}
    if len(ops) != 1:
        raise SearchError("experiments have different operating points; fit them apart")
    names = [e.name for e in experiments]
    if len(set(names)) != len(names) or GENERAL in names:
        raise SearchError(f"experiment names must be unique and not {GENERAL!r}: {names}")
    outputs = experiments[0].output_names
    if settings.fir_kernel:
        from gtawid.ident.firkernel import choose_taps
        from gtawid.ident.lagzero import advance
        records = [training_split(e, settings.validate)[0] for e in experiments]
        settings = dataclasses.replace(settings, taps=choose_taps(
            [advance(e) for e in records] if settings.min_lag == 0 else records,
            settings.taps, settings.grid.max_delay))
    check_experiments(experiments, settings)
    t0 = time.perf_counter()
    split = [training_split(e, settings.validate) for e in experiments]
    train = [s[0] for s in split]
    held = {e.name: s[1] for e, s in zip(experiments, split)}
    individual = [([e], o, settings, "joint", None, [f], held)
                  for e, f in zip(train, experiments) for o in outputs]
    # one experiment, joint offsets: the general model is the individual one (the same
    # search and fit, its offset the experiment's): searched once
    alone = settings.general and settings.offsets == "joint" and len(experiments) == 1
    pooled = [(train, o, settings, settings.offsets, None, experiments, held)
              for o in outputs] if settings.general and not alone else []
    # joint offsets: the general model needs nothing from the individual ones, so all
    # searches share one pool (pooled first: they are the longest); individual offsets
    # need each experiment's b0 first
    together = settings.offsets == "joint"
    done = run_jobs(_one, (pooled + individual) if together else individual, settings.jobs)
    gen, done = (done[:len(pooled)], done[len(pooled):]) if together else ([], done)
    models: dict[str, dict[str, OutputResult]] = {}
    for job, r in zip(individual, done):
        models.setdefault(job[0][0].name, {})[job[1]] = r
    fits = {name: ModelFit(name, (name,), outs, settings.model_class)
            for name, outs in models.items()}
    if alone:
        gen = [_as_general(fits[names[0]].outputs[o], names[0]) for o in outputs]
    elif settings.general and not together:
        pooled = [(train, o, settings, settings.offsets,
                   {n: fits[n].outputs[o].fit.model.level_for(None) for n in names},
                   experiments, held) for o in outputs]
        gen = run_jobs(_one, pooled, settings.jobs)
    if settings.general:
        fits[GENERAL] = ModelFit(GENERAL, tuple(names), dict(zip(outputs, gen)),
                                 settings.model_class)
    n_struct = sum(r.search.n_structures for name, m in fits.items()
                   for r in m.outputs.values()
                   if r.search and not (alone and name == GENERAL))
    return Identification(models=fits, settings=settings,
                          operating_point=dict(experiments[0].operating_point),
                          seconds=time.perf_counter() - t0, n_structures=n_struct)
