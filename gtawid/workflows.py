"""What each command does, as one library call: read, compute, write, return the result.

The command line (:mod:`gtawid.cli`) parses options and calls one function of this
module (or of a library module, where one call already does the whole job), then prints.
These functions check every output path before any work or write, so a failure leaves
nothing half-written, and they read the paper's defaults (:mod:`gtawid.io.paper`) where the
caller gives none. This module sits at the end of the data flow and may import from every
other module.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import warnings
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from typing import TYPE_CHECKING, Any

import numpy as np

from gtawid import defaults
from gtawid.core.experiment import Experiment, check_outputs_measured
from gtawid.core.process import Process
from gtawid.core.model import GENERAL, MODEL_CLASSES, RATIONAL_CLASSES, MAModel, ModelSet
from gtawid.errors import (AnalysisError, ControlError, GtawidError, GtawidWarning,
                           OnlineError, PlantError, SearchError)
from gtawid.core.validate import check_choice, refuse_given
from gtawid.ident.autogrid import GRID_MODES
from gtawid.ident.identify import Identification, Settings, identify, training_split
from gtawid.io.files import check_distinct_paths, check_writable, same_path, write_text
from gtawid.io.process import (constants_process, is_default_process, is_other_process,
                               paper_process, process_entry, read_process)
from gtawid.io.store import (LOCK_TIMEOUT, check_permitted_range, check_store_target,
                             kept_open, list_experiments, read_experiments,
                             write_experiments)
from gtawid.report.json_text import json_text
from gtawid.report.tables import render

if TYPE_CHECKING:  # the analysis, excitation, simulation and report modules are imported
    # by the commands that use them (`gtawid fit` starts without them, and without the
    # paper's tables: its default process is io.process's)
    from gtawid.io.paper import Paper
    from gtawid.report.reproduction import ReproductionReport
    from gtawid.sim.excitation import Excitation
    from gtawid.analysis.dynamics import AnalysisReport
    from gtawid.analysis.rga import RGAResult, RGATable
    from gtawid.online.realtime import OnlineSettings

PathLike = str | os.PathLike


@dataclass(frozen=True)
class Written:
    """A result and the files a command wrote for it (in the order written); ``process``
    the process it was made under, where the result does not carry it (None: the
    paper's, or not said)."""

    result: object
    files: tuple[str, ...] = field(default_factory=tuple)
    process: Process | None = None
    notes: tuple[str, ...] = ()
    """What the command did beyond its result, a line each (``fit --grid auto``)."""
    source: str | None = None
    """What the command read where the result does not name it (``online --follow``: the
    log, ``<stdin>`` for standard input)."""
    text: str | None = None
    """The report as the command prints it, where the library renders it
    (``penetration``: its Markdown)."""

    @property
    def process_entry(self) -> dict[str, Any]:
        """``{"process": definition}`` of :attr:`process` for what the command prints as
        JSON, ``{}`` for the paper's or none (:func:`gtawid.io.process.process_entry`)."""
        return process_entry(self.process)


def check_out(out: PathLike | None, force: bool) -> None:
    """Before any work: ``out`` (None: standard output) may be written, not over an
    existing file without ``force`` (:func:`gtawid.io.files.check_writable`)."""
    if out is not None:
        check_writable(out, force)


def given_process(process_file: PathLike | None) -> Process | None:
    """The process of ``--process FILE`` (None when not given: the data's, or the
    paper's, is used)."""
    return None if process_file is None else read_process(process_file)


def load(csv_files: Sequence[PathLike], out: PathLike, *,
         process_file: PathLike | None = None, **options) -> Written:
    """Import CSV logs into a store (:func:`gtawid.io.logs.load_csvs`) under a process:
    its inputs and outputs are the columns, its operating point and permitted range
    apply, and the store records it.

    Returns
    -------
    Written
        ``result`` the list of :class:`~gtawid.core.experiment.Experiment`; ``files`` the store.
    """
    from gtawid.io.logs import load_csvs

    process = read_process(process_file)
    exps = load_csvs(csv_files, out=out, operating_point=process.operating_point,
                     permitted_range=process.permitted_range, process=process, **options)
    return Written(exps, (str(out),))


def excite(*, samples: int | None = None, period: float | None = None,
           out: PathLike | None = None, csv: PathLike | None = None,
           plot: PathLike | None = None, xcorr: PathLike | None = None,
           name: str = "excitation", append: bool = False, force: bool = False,
           process_file: PathLike | None = None, lock_timeout: float = LOCK_TIMEOUT,
           **spec) -> Written:
    """Design an excitation for a process and write it to a store, a CSV and a figure,
    as asked.

    Parameters
    ----------
    samples, period : optional
        Record length (samples) and sampling period (s); default the process's
        (the paper's: 200, 0.5 s).
    out, csv, plot : path-like, optional
        Store to write the design into (as experiment ``name``, recording the process),
        CSV (``t`` and the process's inputs) and figure. The store is written first: with
        ``append`` it is the one output that can still refuse.
    xcorr : path-like, optional
        CSV of the sample cross-correlation (:meth:`~gtawid.sim.excitation.Excitation.
        xcorr_frame`: ``lag,xcorr`` of the worst pair, lag in samples,
        -max_lag..max_lag, and with three or more inputs one column per pair); a process
        of one input has no pair (an error).
    process_file : path-like, optional
        ``--process``: the process (inputs, limits, period, ``[process.excitation]``
        defaults); default the paper's.
    **spec
        The other fields of :class:`~gtawid.sim.excitation.ExcitationSpec` (kind, seed,
        ...); None or absent: the process's default
        (:func:`~gtawid.sim.excitation.spec_for_process`).

    Returns
    -------
    Written
        ``result`` the :class:`~gtawid.sim.excitation.Excitation`; ``files`` what was written.
    """
    from gtawid.report.plots import check_plot_path, plot_excitation

    if append and out is None:
        raise GtawidError("--append needs --out (a store to add to)")
    check_distinct_paths({"--out": out, "--csv": csv, "--plot": plot, "--xcorr": xcorr})
    process = read_process(process_file)
    if xcorr is not None and len(process.inputs) < 2:
        raise GtawidError(f"--xcorr {xcorr}: process {process.name!r} has one input "
                          f"({process.input_names[0]}), no pair to cross-correlate")
    if len(process.inputs) < 2:
        for key in ("max_xcorr", "max_lag", "max_draws"):
            if spec.get(key) is not None:
                raise GtawidError(f"--{key.replace('_', '-')} {spec[key]:g} does nothing "
                                  f"with process {process.name!r}: one input "
                                  f"({process.input_names[0]}), no pair to cross-correlate")
    for path in (csv, plot, xcorr):
        if path is not None:
            check_writable(path, force)
    if out is not None:
        check_store_target(out, force, append)
    if plot is not None:
        check_plot_path(plot)
    from gtawid.sim.excitation import design_excitation, spec_for_process
    design = spec_for_process(process, samples=samples, period=period, **spec)
    if spec.get("levels") is not None and design.kind != "multilevel":
        raise GtawidError(f"--levels {spec['levels']} does nothing with --kind "
                          f"{design.kind} (two levels, the ends of the range); give --kind "
                          f"multilevel")
    exc: Excitation = design_excitation(design, process)
    if period is not None and not np.isclose(period, process.period, rtol=1e-9):
        warnings.warn(f"--period {period:g} s is not the period of process "
                      f"{process.name!r}, {process.period:g} s: its plants (simulate) "
                      f"refuse this design", GtawidWarning, stacklevel=2)
    files = []
    if out is not None:
        store = write_experiments(out, [exc.to_experiment(name)], force=force, append=append,
                                  lock_timeout=lock_timeout)
        files.append(f"experiment {name!r} to {store}")
    if csv is not None:
        files.append(str(write_text(csv, exc.to_csv(), force)))
    if plot is not None:
        files.append(str(plot_excitation(exc, plot, force)))
    if xcorr is not None:
        files.append(str(write_text(xcorr, render(exc.xcorr_rows(), "csv"), force)))
    return Written(exc, tuple(files))


def load_paper() -> "Paper":
    """:func:`gtawid.io.paper.load_paper` (the paper's TOML, cached), imported by the
    commands that need the paper's tables."""
    from gtawid.io.paper import load_paper as load

    return load()


def _source_process(source: Paper | Process) -> Process:
    """The process of a simulation's source: the paper's (its ``process``), or itself."""
    return source if isinstance(source, Process) else source.process


def read_excitation(path: PathLike, source: Paper | Process,
                    source_from: str = "--process") -> np.ndarray:
    """The inputs (n_inputs, n) of an excitation file: a store or a CSV (suffix ``.csv``).

    ``source`` is the paper (its inputs and period) or a process (its inputs and period;
    a store that records another process is refused, naming both and ``source_from``,
    where the process came from). From a store, the
    experiment named ``"excitation"`` or else the first; a CSV is read by
    :func:`gtawid.io.logs.read_csv` (columns ``t`` and the inputs). Its period must be
    the paper's (the process's) (:func:`gtawid.sim.ma_plant.excitation_inputs`).
    """
    from gtawid.io.logs import read_csv

    p = Path(path)
    process = source if isinstance(source, Process) else None  # None: io reads as recorded
    op = _source_process(source).operating_point
    if p.suffix.lower() == ".csv":
        e = read_csv(p, operating_point=op, inputs_only=True, process=process)
    else:
        found = read_experiments(p, permitted_range=None,  # excitation_inputs checks it
                                 process=process, process_from=source_from)
        if not found:
            raise PlantError(f"{p}: the store holds no experiment to take inputs from")
        e = next((x for x in found if x.name == "excitation"), found[0])
    from gtawid.sim.ma_plant import excitation_inputs
    return excitation_inputs(e, source, str(p))


def simulate(out: PathLike, *, excitation: PathLike | None = None, seed: int = 0,
             experiments: Sequence[str] | None = None, plant: str = defaults.SIMULATE_PLANT,
             seam: bool = True, noise: bool = True, append: bool = False,
             force: bool = False, paper: Paper | None = None, strict: bool = False,
             lock_timeout: float = LOCK_TIMEOUT, process_file: PathLike | None = None,
             model: PathLike | None = None, truth_model: str | None = None,
             welds: int | None = None) -> Written:
    """Emulate welds into a store; the excitation is read from ``excitation`` (a store or
    CSV) or designed.

    Without ``model``: the paper's experiments
    (:func:`gtawid.sim.ma_plant.simulate_experiments`; ``process_file``, if given, must
    be the paper's). With ``model`` (a ``models.json`` in the process's channels, the
    true model): ``welds`` welds of the process of ``process_file`` (default the one the
    models file records) on its model ``truth_model`` (default ``general``, else the only
    one) (:func:`gtawid.sim.welds.simulate_welds`); the store records the process. They
    are numbered from 1, but with ``append`` and without ``force`` after the largest
    integer name in the store (:func:`gtawid.sim.welds.next_weld`: 1..6 there, 7..12
    added), weld k's data from ``(seed, k)`` alone. The paper's experiments keep their
    Table 1 names (a name is the experiment's condition and plant).

    Returns
    -------
    Written
        ``result`` the list of :class:`~gtawid.core.experiment.Experiment`; ``files`` the store.
    """
    check_store_target(out, force, append)
    if model is not None:
        first = 1
        if append and not force and Path(out).exists():
            from gtawid.sim.welds import next_weld

            first = next_weld(list_experiments(out))
        exps = _simulate_process(process_file, model, truth_model, excitation, seed=seed,
                                 welds=welds, noise=noise, strict=strict, first=first)
    else:
        _paper_only(process_file, truth_model, welds)
        paper = paper or load_paper()
        inputs = _excitation_inputs(excitation, paper, strict)
        from gtawid.sim.ma_plant import simulate_experiments
        exps = simulate_experiments(paper, inputs, seed=seed, experiments=experiments,
                                    plant=plant, seam=seam, noise=noise)
    return Written(exps, (str(write_experiments(out, exps, force=force, append=append,
                                                lock_timeout=lock_timeout)),))


def _paper_only(process_file: PathLike | None, truth_model: str | None,
                welds: int | None) -> None:
    """Refuse the options of a true-model simulation without ``--models``."""
    for option, value in (("--model", truth_model), ("--welds", welds)):
        if value is not None:
            raise PlantError(f"{option} needs --models TRUTH.json (the true model of the "
                             f"welds); without it the paper's Table 1 experiments are "
                             f"simulated")
    process = given_process(process_file)
    if is_other_process(process):
        raise PlantError(f"--process {process_file}: process {process.describe()} needs "
                         f"--models TRUTH.json, the true model of its welds (only the "
                         f"paper's process has its own plant)")


def _simulate_process(process_file: PathLike | None, model: PathLike,
                      truth_model: str | None, excitation: PathLike | None, *, seed: int,
                      welds: int | None, noise: bool, strict: bool,
                      first: int = 1) -> list[Experiment]:
    """The welds ``first``.. of a process on a true model read from a models file."""
    from gtawid.sim.welds import WELDS, simulate_welds

    found, process = _models_process(model, None, process_file)
    if process is None:
        raise PlantError(f"--models {model}: the models record no process and are not the "
                         f"paper's channels; give --process FILE")
    names = list(found.models.models)
    if truth_model is None:
        truth_model = GENERAL if GENERAL in names or len(names) != 1 else names[0]
    if truth_model not in names:
        raise PlantError(f"--model {truth_model!r}: {model} has no such model; it has "
                         f"{', '.join(names)}")
    source = f"--process {process_file}" if process_file is not None else f"--models {model}"
    inputs = _excitation_inputs(excitation, process, strict, source)
    return simulate_welds(process, found.models.models[truth_model], inputs,
                          welds=WELDS if welds is None else welds, seed=seed, noise=noise,
                          where=f"{model}: model {truth_model!r}", model_name=truth_model,
                          first=first)


def _excitation_inputs(excitation: PathLike | None, source: Paper | Process, strict: bool,
                       source_from: str = "--process"):
    """The inputs read from ``excitation`` (a store or CSV; :func:`read_excitation`), or
    None to design them; with ``strict``, inputs outside the permitted range (the paper's
    or the process's) are a :class:`PlantError`."""
    inputs = (None if excitation is None
              else read_excitation(excitation, source, source_from))
    if strict and inputs is not None:  # a designed excitation is inside by construction
        process = _source_process(source)
        check_permitted_range(inputs, process.input_names, process.permitted_range,
                              f"excitation {excitation}", strict=True, error=PlantError,
                              units=process.units)
    return inputs


def fit(store: PathLike, out: PathLike, settings: Settings = Settings(), *,
        experiments: Sequence[str] | None = None, report: PathLike | None = None,
        force: bool = False, process_file: PathLike | None = None,
        max_delay: int | None = None, max_order: int | None = None,
        model_class: str | None = None, max_na: int | None = None,
        held_out: PathLike | None = None, plot: PathLike | None = None,
        grid: str = "fixed", initial_state: str = defaults.INITIAL_STATE) -> Written:
    """Identify the experiments of ``store`` (:func:`gtawid.ident.identify.identify`) and write
    ``models.json`` (and, with ``report``, the diagnostics as Markdown).

    Parameters
    ----------
    held_out : path-like, optional
        ``--validate FILE``: a store or CSV of held-out welds (:func:`read_held_out`);
        every fitted model is scored on them (:func:`gtawid.ident.validation.validate`),
        the result kept in ``models.json`` under ``validation``, in the report, and as the
        result's ``validation``. Without ``model_class`` (and with the ``ls``
        estimator) the class is chosen per output on them (:func:`_fit_choosing_class`).
    initial_state : {"offset", "estimate"}
        ``--initial-state``: how each free run on ``held_out`` starts
        (:data:`gtawid.ident.validation.INITIAL_STATES`: ``estimate`` fits the initial
        state of a model with output lags with its offset, as MATLAB's compare, and lets
        the class choice keep an unstable model).
    plot : path-like, optional
        With ``held_out``: a directory for the measured vs simulated figures
        (:func:`gtawid.report.plots.write_validation_figures`), checked before any work.
    grid : {"fixed", "auto"}
        ``auto``: while a chosen delay or order is the grid's largest, widen the grid
        within its bound and fit again, on the store's first
        :data:`~gtawid.ident.autogrid.SAMPLE_WELDS` welds; then fit the store once on
        the chosen grid (:func:`_grid_auto`, :mod:`gtawid.ident.autogrid`); the
        result's ``notes`` say what was done, ``settings.grid_auto`` of models.json
        records it.
    process_file : path-like, optional
        ``--process``: the store must record this process (else a ProcessError naming
        both); default the one it records.
    max_delay, max_order : int, optional
        The grid (samples); when given they replace ``settings.grid``'s. One not given
        comes from the process's ``[process.search]`` when it has one, else from
        ``settings.grid`` (:func:`with_grid`).
    model_class, max_na : optional
        ``--model-class`` and ``--max-na``: when given they replace ``settings``'s; one
        not given comes from the process's ``[process.search]`` when it has one. The
        ``ma`` class by least squares is fitted streamed (:func:`_fit_streamed`), the
        others in memory (:func:`gtawid.ident.identify.identify`).

    Returns
    -------
    Written
        ``result`` the :class:`~gtawid.ident.identify.Identification`; ``files`` what was written.
    """
    check_distinct_paths({"--out": out, "--report": report},
                         {"STORE": store, "--validate": held_out})
    for path in (out, report):
        if path is not None:
            check_writable(path, force)
    with kept_open(store):      # every read of the store through one handle
        return _fit(store, out, settings, experiments=experiments, report=report,
                    force=force, process_file=process_file, max_delay=max_delay,
                    max_order=max_order, model_class=model_class, max_na=max_na,
                    held_out=held_out, plot=plot, grid=grid, initial_state=initial_state)


def _fit(store, out, settings, *, experiments, report, force, process_file, max_delay,
         max_order, model_class, max_na, held_out, plot, grid, initial_state) -> Written:
    """:func:`fit` once its output paths are checked, the store kept open
    (:func:`gtawid.io.store.kept_open`)."""
    # the store's names and first weld, each read once per command
    listed = functools.cache(lambda: list(experiments or list_experiments(store)))
    first = functools.cache(lambda: _first_weld(store, listed(), process_file))
    held = None
    if held_out is not None:
        held = read_held_out(held_out, first().process, first().operating_point)
        if same_path(held_out, store):
            warnings.warn(f"--validate {held_out} is the store fitted: its fit % is on the "
                          f"data the models were fitted to, not on held-out welds",
                          GtawidWarning, stacklevel=2)
        if plot is not None:
            from gtawid.report.plots import validation_figure_paths
            validation_figure_paths(plot, [e.name for e in held], force)
    check_choice(grid, "grid", GRID_MODES, error=SearchError)
    # the names are defaults': a plain fit does not import ident.validation
    check_choice(initial_state, "initial_state", defaults.INITIAL_STATES, error=SearchError)

    def once(settings: Settings, max_delay, max_order, force: bool, names=experiments,
             to=out, report=report, held=held, na=max_na) -> Written:
        args = (store, to, settings, names, report, force, process_file, max_delay,
                max_order, model_class, na, held, held_out, initial_state)
        if settings.estimator == "ls" and model_class in (None, "ma"):
            return _fit_streamed(*args, first=first, listed=listed)
        return _fit_in_memory(*args)

    if held is not None and model_class is None and settings.estimator == "ls":
        done = _fit_choosing_class(store, out, settings, experiments, report, force,
                                   process_file, max_delay, max_order, max_na, held,
                                   held_out, grid, initial_state)
    elif grid == "auto":
        done = _grid_auto(once, settings, max_delay, max_order, force, store, experiments,
                          process_file, listed())
    else:
        done = once(settings, max_delay, max_order, force)
    validation = getattr(done.result, "validation", None)
    if plot is not None and validation is not None:
        from gtawid.report.plots import write_validation_figures
        done = dataclasses.replace(done, files=done.files + tuple(
            str(f) for f in write_validation_figures(validation, plot, force)))
    return done


def _grid_auto(once, settings: Settings, max_delay, max_order, force: bool,
               store: PathLike, experiments: Sequence[str] | None,
               process_file: PathLike | None,
               names: Sequence[str] | None = None,
               welds: Sequence[Experiment] | None = None) -> Written:
    """``fit --grid auto``: decide the grid on at most
    :data:`~gtawid.ident.autogrid.SAMPLE_WELDS` welds, the first (fit again on a wider
    grid while a choice is at its edge, :func:`gtawid.ident.autogrid.extend`, within
    :func:`~gtawid.ident.autogrid.grid_bound` of their training records; an ARX fit's
    ``max_na`` too, given to ``once`` as ``na``), then fit the store once on the chosen
    grid. A store of no more welds is its own sample: its last
    fit is the result (its file already written over the earlier ones); a larger one's
    trial fits go to a scratch file, and a choice at the edge of the store's fit is said,
    not searched again. The result has ``notes``: the lines of what was done. ``names``:
    the welds of ``experiments`` (all of the store's), when the caller has listed them;
    ``welds``: those welds themselves, when the caller holds them (else read for the
    grid's bound)."""
    import contextlib
    import tempfile

    from gtawid.ident.autogrid import (SAMPLE_WELDS, GridAuto, edges, extend, grid_bound,
                                       stopped_line)
    from gtawid.io.store import list_experiments

    names = list(names or experiments or ([e.name for e in welds] if welds is not None
                                          else list_experiments(store)))
    sample = names[:SAMPLE_WELDS] if len(names) > SAMPLE_WELDS else None
    with (contextlib.nullcontext() if sample is None else       # a scratch file to sample
          tempfile.TemporaryDirectory(prefix="gtawid-grid-auto-")) as scratch:
        trial = {} if sample is None else {"names": sample, "report": None, "held": None,
                                           "to": Path(scratch) / "sample.json"}
        done = once(settings, max_delay, max_order, force or sample is not None, **trial)
        start = grid = done.result.settings.grid
        na = start_na = (done.result.settings.max_na
                         if done.result.settings.model_class in RATIONAL_CLASSES else None)
        bound, extensions, stopped = None, [], None
        while (found := edges(done.result.to_rows(), na))[0]:
            at, largest_delay = found
            if bound is None:
                exps = (_store_data(store, sample or experiments, process_file)[0]
                        if welds is None else
                        [e for e in welds if sample is None or e.name in sample])
                bound = grid_bound(training_split(e, settings.validate)[0] for e in exps)
            step = extend(grid, at, bound, largest_delay, na)
            if step is None:
                stopped = stopped_line(grid, at, bound, na)
                break
            extensions.append(step)
            grid, na = step.after, na if step.na is None else step.na[1]
            record = GridAuto(start, bound, tuple(extensions), sample=sample and (
                len(sample), len(names)), start_na=start_na).to_dict()
            wider = dataclasses.replace(done.result.settings, grid=grid, grid_auto=record,
                                        **({} if na is None else {"max_na": na}))
            done = once(wider, grid.max_delay, grid.max_order, True, na=na, **trial)
    auto = GridAuto(start, bound, tuple(extensions), stopped,
                    sample=sample and (len(sample), len(names)), start_na=start_na)
    if sample is not None:          # the store, once: as --grid fixed without a widening
        done = (once(settings, max_delay, max_order, force) if not extensions else
                once(done.result.settings, grid.max_delay, grid.max_order, force, na=na))
        auto = dataclasses.replace(auto, left=tuple(edges(done.result.to_rows(), na)[0]))
    return dataclasses.replace(done, notes=tuple(auto.lines()))


def read_held_out(path: PathLike, process: Process | None,
                  operating_point) -> list[Experiment]:
    """The held-out welds of ``fit --validate FILE``: a store's experiments, or one CSV
    log (suffix ``.csv``, :func:`gtawid.io.logs.read_csv`, given the fitted data's
    operating point), of the fitted data's process (a store of another is refused)."""
    from gtawid.io.logs import read_csv

    p = Path(path)
    if p.suffix.lower() == ".csv":
        return [read_csv(p, operating_point=operating_point, process=process)]
    found = read_experiments(p, process=process, process_from="the fitted store")
    if not found:
        raise SearchError(f"--validate {p}: the store holds no experiment")
    return found


def _validation(models, held: Sequence[Experiment], operating_point, source,
                initial_state: str = defaults.INITIAL_STATE):
    """:func:`gtawid.ident.validation.validate` of ``models`` on ``held``."""
    from gtawid.ident.validation import validate

    return validate(models, held, operating_point, source=str(source),
                    initial_state=initial_state)


def _fit_choosing_class(store, out, settings, experiments, report, force, process_file,
                        max_delay, max_order, max_na, held, held_out, grid,
                        initial_state: str = defaults.INITIAL_STATE) -> Written:
    """:func:`fit` with ``--validate FILE`` and no ``--model-class``: every class of
    :data:`~gtawid.core.model.MODEL_CLASSES` fitted in memory (each with its own
    structure search, and with ``grid="auto"`` its own widening, :func:`_grid_auto`:
    the ``notes`` say what per class) and, per output, the one of the best free-run fit %
    on the held-out welds kept (:func:`gtawid.ident.validation.choose_class`; the choice
    is ``validation.class_choice`` of models.json). A class but the first (``ma``) that
    cannot be fitted on these data (a grid, ``max_na`` or ``taps`` too large) is left out,
    its error in ``notes`` and in ``class_choice.skipped``. The ``oe`` class is the
    ``arx`` fit refitted as output error, the ``subspace`` class a common denominator on
    the ``arx`` fit's delays and samples (:func:`~gtawid.ident.identify.refit_from_arx`:
    no second search). A model whose outputs are of several classes is written as
    ``arx`` when one of them is (the others read as ``na = 0``; an ``oe`` or ``subspace``
    output is in the ARX form), else ``oe``, else ``subspace`` when one is, else as the
    class most outputs chose; ``settings`` are that class's."""
    from gtawid.ident.executor import shared_pool
    from gtawid.ident.identify import ModelFit
    from gtawid.ident.validation import choose_class
    from gtawid.io.models import write_models

    exps, process = _store_data(store, experiments, process_file)
    # what the fits of every class import, imported before the pool's workers fork:
    # else each worker imports them again (scipy.optimize, scipy.signal)
    import gtawid.ident.firkernel  # noqa: F401
    import gtawid.ident.oe  # noqa: F401
    import gtawid.ident.subspace  # noqa: F401
    import scipy.optimize  # noqa: F401
    import scipy.signal  # noqa: F401
    with shared_pool(settings.jobs):             # one pool for the classes' fits
        fits, notes, skipped = _fit_classes(settings, exps, process, store, experiments,
                                            process_file, max_delay, max_order, max_na,
                                            force, grid)
    validation = choose_class({c: r.model_set().models for c, r in fits.items()}, held,
                              fits["ma"].operating_point, source=str(held_out),
                              skipped=skipped, initial_state=initial_state)
    chosen = validation.choice.chosen
    picks = list(chosen.values())
    label = next((c for c in RATIONAL_CLASSES if c in picks),
                 max(MODEL_CLASSES, key=picks.count))
    models = {name: ModelFit(name, m.experiments,
                             {o: fits[chosen[o]].models[name].outputs[o] for o in chosen},
                             label)
              for name, m in fits[label].models.items()}
    result = dataclasses.replace(
        fits[label], models=models, validation=validation,
        seconds=sum(r.seconds for r in fits.values()),
        n_structures=sum(r.n_structures for r in fits.values()))
    files = [str(write_models(out, result.to_dict(), force, process))]
    if report is not None:
        files.append(str(write_text(report, result.to_markdown(), force)))
    return Written(result, tuple(files), notes=tuple(notes))


CHOICE_ORDER = ("arx", "ma") + tuple(c for c in MODEL_CLASSES if c not in ("arx", "ma"))
"""The order in which the class choice fits the classes: ARX first, whose tables the MA
searches take (:func:`_fit_classes`)."""


def _fit_classes(settings, exps, process, store, experiments, process_file, max_delay,
                 max_order, max_na, force, grid) -> tuple[dict, list, dict]:
    """The candidates of :func:`_fit_choosing_class`: per class of
    :data:`~gtawid.core.model.MODEL_CLASSES` its identification (``fits``), the lines of
    what was done (``notes``) and the classes left out with why (``skipped``), each in
    the order of :data:`~gtawid.core.model.MODEL_CLASSES`. The ARX search runs first
    and an MA search on a grid and sample it scored takes its ``na = 0`` table
    (:func:`gtawid.ident.search.shared_tables`); an MA fit that fails (an error the
    command stops with) is then found after the ARX search."""
    from gtawid.ident.search import shared_tables

    with shared_tables():
        fits, notes, skipped = _each_class(settings, exps, process, store, experiments,
                                           process_file, max_delay, max_order, max_na,
                                           force, grid)
    def in_order(per_class: dict) -> dict:
        return {c: per_class[c] for c in MODEL_CLASSES if c in per_class}
    return (in_order(fits), [line for lines in in_order(notes).values() for line in lines],
            in_order(skipped))


def _each_class(settings, exps, process, store, experiments, process_file, max_delay,
                max_order, max_na, force, grid) -> tuple[dict, dict, dict]:
    """:func:`_fit_classes` in the order :data:`CHOICE_ORDER`, its notes per class."""
    from gtawid.ident.identify import REFITS, refit_from_arx

    fits, notes, skipped = {}, {}, {}
    for cls in CHOICE_ORDER:
        if cls in REFITS:
            if "arx" not in fits:
                skipped[cls] = "no arx fit to start from"
                notes[cls] = [f"{cls}: not a candidate: {skipped[cls]}"]
                continue
            try:
                fits[cls] = refit_from_arx(fits["arx"], exps, cls)
            except GtawidError as e:
                skipped[cls] = str(e)
                notes[cls] = [f"{cls}: not a candidate: {e}"]
            continue

        def once(s: Settings, max_delay, max_order, force: bool, cls=cls, names=None,
                 na=max_na, **_) -> Written:     # names: _grid_auto's sample of the welds
            wanted = None if names is None else set(names)
            data = exps if wanted is None else [e for e in exps if e.name in wanted]
            chosen = with_grid(s, process, max_delay, max_order, cls,
                               na if cls == "arx" else None)
            return Written(_identify_in_memory(data, chosen), ())

        try:
            done = (_grid_auto(once, settings, max_delay, max_order, force, store,
                               experiments, process_file, welds=exps) if grid == "auto"
                    else once(settings, max_delay, max_order, force))
        except GtawidError as e:
            if cls == MODEL_CLASSES[0]:
                raise
            skipped[cls] = str(e)
            notes[cls] = [f"{cls}: not a candidate: {e}"]
            continue
        notes[cls] = [f"{cls}: {line}" for line in done.notes]
        fits[cls] = done.result
    return fits, notes, skipped


def _identify_in_memory(exps: Sequence[Experiment], settings: Settings) -> Identification:
    """:func:`identify` in the workers the fit is worth (:func:`_memory_jobs`); the
    result's settings are those asked (``jobs`` too)."""
    result = identify(exps, _memory_jobs(settings, exps))
    return dataclasses.replace(result, settings=dataclasses.replace(result.settings,
                                                                    jobs=settings.jobs))


def _memory_jobs(settings: Settings, exps: Sequence[Experiment]) -> Settings:
    """``settings`` with the workers an in-memory fit of ``exps`` is worth
    (:func:`_jobs_worth` of its models: one per experiment, and the general one of
    several). Forked workers each import what their fit needs again (scipy.optimize, the
    kernel and diagnostics modules): on the CD player arm (1.3 million structures) the
    choice of the class took 7.4-9.6 s of CPU with two workers, 4.5-4.9 s in one process."""
    return _jobs_worth(settings, len(exps) + (settings.general and len(exps) > 1), exps[0])


def _jobs_worth(settings: Settings, models: int, weld: Experiment) -> Settings:
    """``settings`` with the workers that ``models`` searches of welds like ``weld`` are
    worth (:func:`gtawid.ident.executor.workers_for` of the structures scored: per output
    and model, the grid's, times ``max_na + 1`` for arx, oe and subspace; a fir-kernel counted as
    its grid's MA search), the ``jobs`` asked at most: a small fit runs in this process."""
    from gtawid.ident.executor import workers_for

    per = settings.grid.n_structures(len(weld.input_names))
    if settings.model_class in RATIONAL_CLASSES:
        per *= settings.max_na + 1
    jobs = workers_for(settings.jobs, per * models * len(weld.output_names))
    return settings if jobs == settings.jobs else dataclasses.replace(settings, jobs=jobs)


def _fit_in_memory(store, out, settings, experiments, report, force, process_file,
                   max_delay, max_order, model_class, max_na, held=None,
                   held_out=None, initial_state: str = defaults.INITIAL_STATE) -> Written:
    """:func:`fit` on the stacked experiments (a kernel estimator, a model class but
    ``ma``)."""
    from gtawid.io.models import write_models

    exps, process = _store_data(store, experiments, process_file)
    settings = with_grid(settings, process, max_delay, max_order, model_class, max_na)
    result = _identify_in_memory(exps, settings)
    if held is not None:
        result = dataclasses.replace(result, validation=_validation(
            result.model_set().models, held, result.operating_point, held_out,
            initial_state))
    files = [str(write_models(out, result.to_dict(), force, process))]
    if report is not None:
        files.append(str(write_text(report, result.to_markdown(), force)))
    return Written(result, tuple(files))


def _fit_streamed(store, out, settings, experiments, report, force, process_file,
                  max_delay, max_order, model_class=None, max_na=None, held=None,
                  held_out=None, initial_state: str = defaults.INITIAL_STATE, *, first,
                  listed) -> Written:
    """:func:`fit` by least squares: the batch's streamed path
    (:func:`gtawid.ident.batch.identify_batch`, the general model from the pooled Gram
    matrices) into ``models.json`` written model by model, so memory is bounded by the
    file's own largest entry (docs/batch.md). The first failing weld is an error.
    ``first()``: the first weld (:func:`_first_weld`) and ``listed()`` the store's names,
    each read once per command. The welds' searches run in ``settings.jobs`` workers at
    most, fewer for a small fit (:func:`gtawid.ident.executor.workers_for`: the paper's
    six experiments in this process: :func:`_jobs_worth`)."""
    from gtawid.ident.batch import ModelsFit, identify_batch
    from gtawid.io.batch import ModelsWriter

    from gtawid.ident.identify import check_grids

    names = experiments or listed()
    first = first()
    chosen = with_grid(settings, first.process, max_delay, max_order, model_class, max_na)
    if chosen.model_class != "ma" or chosen.min_lag == 0:   # the process's class, lag 0
        return _fit_in_memory(store, out, settings, experiments, report, force,
                              process_file, max_delay, max_order, model_class, max_na,
                              held, held_out, initial_state)
    settings = chosen
    # before any file is written; of several welds the first stands for the data
    check_grids([first], settings, stands_for_all=len(names) > 1)
    fitted = ModelsFit(settings, report=report is not None)
    models = {}                 # for the validation: channels and offsets only
    with ModelsWriter(out, first.operating_point, force) as writer:
        def write(name: str, entry: dict) -> None:
            writer.add(name, entry)
            fitted.add(name, entry)
            if held is not None:
                models[name] = MAModel.from_dict(entry, f"model {name}")

        # the first weld as read (with --process it may carry the process): not read again
        fitted.batch = identify_batch(store, _jobs_worth(settings, len(names), first),
                                      write=write, fail=writer.fail,
                                      experiments=experiments, fail_fast=True,
                                      stacked=True, read_before=None
                                      if process_file is not None else {first.name: first})
        writer.attrs(settings=settings.to_dict(), **process_entry(first.process))
        if held is not None:
            fitted.validation = _validation(models, held, first.operating_point, held_out,
                                            initial_state)
            writer.attrs(validation=fitted.validation.to_dict())
    files = [str(out)]
    if report is not None:
        files.append(str(write_text(report, fitted.to_markdown(), force)))
    return Written(fitted, tuple(files))


def _first_weld(store: PathLike, experiments: Sequence[str] | None,
                process_file: PathLike | None) -> Experiment:
    """The store's first weld (of ``experiments``), checked against ``--process``: its
    process and operating point stand for the batch's (which checks every weld's)."""
    from gtawid.io.store import list_experiments

    first = (experiments or list_experiments(store))[:1]
    if not first:
        raise SearchError("the store holds no experiments")
    return _store_data(store, first, process_file)[0][0]


def _store_data(store: PathLike, experiments: Sequence[str] | None,
                process_file: PathLike | None) -> tuple[list[Experiment], Process | None]:
    """The experiments of a store and the process they record, checked against
    ``--process`` (:func:`gtawid.io.store.read_experiments`)."""
    from gtawid.io.store import store_process

    exps = read_experiments(store, experiments, process=given_process(process_file),
                            process_from=str(process_file))
    return exps, store_process(exps)


def with_grid(settings: Settings, process: Process | None, max_delay: int | None,
              max_order: int | None, model_class: str | None = None,
              max_na: int | None = None) -> Settings:
    """``settings`` with the grid asked (``--max-delay``, ``--max-order``) and the model
    class (``--model-class``, ``--max-na``), the rest from the process's
    ``[process.search]``, else from ``settings`` (None: an unknown process, data that
    record none and have not the paper's channels, as the store's reader resolves it);
    ``settings.min_lag`` None (``--min-lag`` not given) too, else 1."""
    from dataclasses import replace

    from gtawid.ident.search import Grid

    search = dict(process.search) if process is not None else {}
    grid = Grid(search.get("max_delay", settings.grid.max_delay) if max_delay is None
                else max_delay,
                search.get("max_order", settings.grid.max_order) if max_order is None
                else max_order)
    cls = search.get("model_class", settings.model_class) if model_class is None \
        else model_class
    if max_na is not None and cls not in RATIONAL_CLASSES:  # maybe the process's default
        raise SearchError(f"--max-na is for the arx model class (or oe, subspace); the "
                          f"model class is {cls!r} (give --model-class arx)")
    na = search.get("max_na", settings.max_na) if max_na is None else max_na
    lag = search.get("min_lag", 1) if settings.min_lag is None else settings.min_lag
    if (grid, cls, na, lag) == (settings.grid, settings.model_class, settings.max_na,
                                settings.min_lag):
        return settings
    return replace(settings, grid=grid, model_class=cls, max_na=na, min_lag=lag)


def fit_batch(store: PathLike, out: PathLike, settings: Settings = Settings(), *,
              experiments: Sequence[str] | None = None, executor: str = defaults.EXECUTOR,
              scheduler: str | None = None, fail_fast: bool = False, force: bool = False,
              progress=None, process_file: PathLike | None = None,
              max_delay: int | None = None, max_order: int | None = None,
              chunk: int | None = None, model_class: str | None = None,
              max_na: int | None = None) -> Written:
    """Identify every weld of ``store`` with bounded memory
    (:func:`gtawid.ident.batch.identify_batch`) into a batch results file
    (:mod:`gtawid.io.batch`), written model by model.

    An ARX batch (``model_class`` ``"arx"``, or the process's) fits each weld alone as
    :func:`fit` does (``settings.general`` must be False: the general model is pooled
    from moving-average Gram matrices).

    Returns
    -------
    Written
        ``result`` the :class:`~gtawid.ident.batch.BatchResult`; ``files`` the file.
    """
    from gtawid.ident.batch import identify_batch
    from gtawid.io.batch import BatchWriter
    from gtawid.io.store import list_experiments

    check_distinct_paths({"--out": out}, {"STORE": store})
    check_writable(out, force)
    first = (experiments or list_experiments(store))[:1]
    process = _store_data(store, first, process_file)[1] if first else None
    settings = with_grid(settings, process, max_delay, max_order, model_class, max_na)
    if settings.min_lag == 0:
        raise SearchError("a batch (--out X.h5) fits channels from lag 1; min_lag 0 (a "
                          "same-sample term) is for models.json: write models.json, or "
                          "give --min-lag 1")
    if settings.model_class not in ("ma", "arx") or (settings.model_class == "arx"
                                                     and settings.general):
        raise SearchError(f"a batch (--out X.h5) fits the ma model class, or arx with "
                          f"--no-general (its general model is pooled from moving-average "
                          f"Gram matrices); the model class is {settings.model_class!r}: "
                          "write models.json, give --no-general, or give --model-class ma")
    with BatchWriter(out, force) as writer:
        result = identify_batch(store, settings, write=writer.add, fail=writer.fail,
                                experiments=experiments, executor=executor,
                                scheduler=scheduler, fail_fast=fail_fast, progress=progress,
                                **({} if chunk is None else {"chunk": chunk}))
        writer.attrs(operating_point=result.operating_point, settings=settings.to_dict(),
                     summary={"welds": result.welds, "fitted": result.fitted,
                              "failed": len(result.failed)})
        writer.attrs(**process_entry(process))
    return Written(result, (str(out),))


def report(models: PathLike, out_dir: PathLike | None = None, force: bool = False,
           paper: Paper | None = None, names: Sequence[str] | None = None,
           process_file: PathLike | None = None) -> Written:
    """Set a models file beside Table 2 and Eq. 8; write the tables into ``out_dir``.

    ``models`` is a ``models.json`` or a batch results file; ``names`` selects models
    (from a batch file only those are read). Default: all. The comparison is the paper's:
    models of another process (recorded, or ``process_file``, which the models must match)
    are refused, naming it (``gtawid rga``, ``analyze`` and ``batch-report`` take any).

    Returns
    -------
    Written
        ``result`` the :class:`~gtawid.report.reproduction.ReproductionReport`; ``files`` what was written.
    """
    from gtawid.core.process import ProcessError
    from gtawid.io.models import models_document
    chosen = ModelSet.from_dict(models_document(models, names), where=str(models))
    process = _models_process(models, list(chosen.models)[:1], process_file)[1]
    if is_other_process(process):
        raise ProcessError(f"{models}: gtawid report sets models beside the paper's Table 2 "
                           f"and Eq. 8, but these models are of process "
                           f"{process.describe()}, not the paper's; use gtawid rga, "
                           f"analyze or batch-report")
    from gtawid.report.reproduction import reproduction_report
    rep: ReproductionReport = reproduction_report(chosen, paper or load_paper())
    files = rep.write(out_dir, force) if out_dir is not None else []
    return Written(rep, tuple(str(p) for p in files))


def batch_report(models: PathLike, *, fence: float = defaults.BATCH_FENCE,
                 alpha: float = defaults.BATCH_ALPHA, out: PathLike | None = None,
                 force: bool = False):
    """``gtawid batch-report``: the population report of a batch results file (read one
    model at a time) or a ``models.json``
    (:func:`gtawid.report.batch.batch_report`; the options, and that ``out``, the file
    the caller writes the report to, is writable (:func:`check_out`), are checked before
    the file is read)."""
    from gtawid.io.batch import failed_welds
    from gtawid.io.models import iter_models, read_models
    from gtawid.report.batch import batch_report as population_report
    from gtawid.report.batch import check_report_options, population_frame

    check_out(out, force)
    check_report_options(fence, alpha)
    frame = population_frame(iter_models(models))
    process = (None if frame.empty
               else read_models(models, [str(frame["weld"].iloc[0])]).process)
    return population_report(str(models), frame, failed_welds(models), process,
                             fence=fence, alpha=alpha)


def run_rga(models: PathLike | None = None, *, model: str | None = None,
            phi: str | None = None, level: float = defaults.GAIN_LEVEL,
            bootstrap: int = defaults.BOOTSTRAP,
            seed: int = 0, store: PathLike | None = None,
            inputs: Sequence[str] | None = None, outputs: Sequence[str] | None = None,
            intervals: Sequence[str] = (), pad: int | None = None,
            process_file: PathLike | None = None, fmt: str | None = None,
            out: PathLike | None = None, force: bool = False,
            given: Collection[str] = ()) -> RGAResult | RGATable:
    """The ``gtawid rga`` computation: gains, relative gains, pairing and intervals.

    Every option is checked here, once: with ``phi``, ``model``, ``level``, ``seed``,
    ``bootstrap``, ``intervals`` and ``store`` are refused (they need a models file);
    without a bootstrap, ``seed`` is (only the bootstrap draws at random).

    Parameters
    ----------
    models : path-like, optional
        A ``models.json`` (``gtawid.models/1``); not needed with ``phi``.
    model : str, optional
        ``"general"``, an experiment's name, or ``"all"`` (one row per model); default
        :func:`gtawid.io.models.default_model` (the general model, else the file's only
        model, else all).
    phi : str, optional
        A static gain matrix ``"a,b;c,d"`` (rows separated by ``;``) of any size instead
        of a models file; a non-square one uses the pseudo-inverse.
    level : float
        Confidence level of the intervals, default 0.95.
    bootstrap : int
        Residual-bootstrap replicates (>= 0; 0: none); needs ``store``. Shown beside
        the ``intervals`` asked, if ``"bootstrap"`` is not among them.
    seed : int
        Seed (>= 0) of the bootstrap (:func:`gtawid.analysis.rga.rga_of_models`).
    store : path-like, optional
        The HDF5 store the models were fitted on. When the models file records
        ``settings.validate = f`` (``gtawid fit --validate``), the refits use the same
        training part: each experiment's first ``round(n * (1 - f))`` samples.
    inputs, outputs : sequence of str, optional
        With ``phi``: the column and row names (:func:`gtawid.analysis.rga.rga_of_phi`).
    intervals : sequence of str
        Interval methods (:data:`gtawid.analysis.intervals.METHODS`); ``window-pad``,
        ``average``, ``average-aic`` and ``posterior`` refit on ``store``, ``bootstrap``
        uses ``bootstrap`` replicates (200 when 0); without ``store``, a method the models
        file records (``gain_intervals``, written by ``gtawid fit``) is read from it. None
        asked: the recorded intervals (with or without ``store``), else with ``store`` (and
        the grid recorded in the models file's settings)
        :data:`gtawid.analysis.intervals.DEFAULT_METHOD` refitted, else none; the bootstrap
        beside them when ``bootstrap`` > 0. The delta method only when asked
        (docs/intervals.md).
    pad : int, optional
        Lags added on each side by ``window-pad`` (>= 0); default
        :data:`gtawid.analysis.intervals.DEFAULT_PAD`.
    process_file : path-like, optional
        ``--process``: the models (and ``store``) must be of this process, else a
        :class:`~gtawid.core.process.ProcessError` naming both. Default the process the
        models record (the paper's when they record none and have its channels). Its
        permitted ranges scale the normalized gains, and for another process than the
        paper's the tables state each gain's unit. Models that record none and have
        other channels (files written before processes, e.g. the physics plant's three
        outputs) are treated as before: the paper's ranges for the inputs it names.
        With ``phi``: the default row and column names and the input ranges (default
        the paper's).
    fmt : str, optional
        The format the result will be printed in: ``"csv"`` holds one table, so
        ``model="all"`` with ``intervals`` is refused before any refit.
    out, force : optional
        The file the caller writes the result to, checked first (:func:`check_out`).
    given : collection of str
        The options among ``--model``, ``--level`` and ``--seed`` the caller set (the
        CLI's: an option the user gave counts, not its value); an option whose value is
        not its default counts too.

    Returns
    -------
    RGAResult, or RGATable for ``model="all"``.

    Examples
    --------
    >>> run_rga(phi="0.0984,-0.3845;0.4060,4.17").rga.round(2).tolist()
    [[0.72, 0.28], [0.28, 0.72]]
    """
    from gtawid.analysis.intervals import (DEFAULT_METHOD, DEFAULT_PAD, SELECTION_AWARE,
                                           has_grid, settings_grid)
    from gtawid.analysis.rga import (CSV_TWO_TABLES, check_seed, input_half_ranges,
                                     interval_methods, rga_of_models, rga_of_phi,
                                     select_models)
    from gtawid.analysis.uncertainty import check_level

    from gtawid.core.validate import check_int

    set_ = [o for o, value, default in (("--model", model, None),
                                        ("--level", level, defaults.GAIN_LEVEL),
                                        ("--seed", seed, 0))
            if o in given or value != default]
    if phi is not None and set_:
        raise AnalysisError(f"{set_[0]} does nothing with --phi: " + {
            "--model": "it picks a model of MODELS.json",
            "--level": "it is the level of the intervals, which need a models file",
            "--seed": "it seeds the bootstrap, which needs a models file"}[set_[0]])
    if (phi is None and "--seed" in set_ and not bootstrap
            and "bootstrap" not in intervals):
        raise AnalysisError("--seed does nothing without --bootstrap or --intervals "
                            "bootstrap: only the bootstrap draws at random")
    check_out(out, force)
    if fmt == "csv" and model == "all" and intervals:
        raise AnalysisError(CSV_TWO_TABLES)
    if phi is None and (inputs or outputs):
        raise AnalysisError("--inputs and --outputs name the rows and columns of --phi; "
                            "give --phi")
    if pad is not None and "window-pad" not in intervals:
        raise AnalysisError(f"--pad {pad} is for --intervals window-pad, which was not "
                            f"asked")
    pad = DEFAULT_PAD if pad is None else pad
    level = check_level(level)
    check_seed(seed)
    bootstrap = check_int(bootstrap, "--bootstrap", 0, error=AnalysisError)
    if phi is not None and models is not None:
        raise AnalysisError(f"give a models file ({models}) or --phi, not both")
    asked = interval_methods(intervals, pad)
    if phi is not None:
        if bootstrap:
            raise AnalysisError("--bootstrap needs a models file and STORE, not --phi")
        if asked:
            raise AnalysisError("--intervals needs a models file, not --phi")
        if store is not None:
            raise AnalysisError(f"STORE {store} does nothing with --phi: it holds the data "
                                "a models file was fitted on")
        process = read_process(process_file)
        return rga_of_phi(phi, input_half_ranges(process), level, inputs=inputs,
                          outputs=outputs, process=process, units=_stated_units(process))
    if models is None:
        raise AnalysisError("give a models file (MODELS.json) or --phi")
    if "bootstrap" in asked and not bootstrap:
        bootstrap = defaults.INTERVAL_BOOTSTRAP
    if bootstrap and asked and "bootstrap" not in asked:
        asked.append("bootstrap")    # --bootstrap N asks for it too: shown, not dropped
    mfile, process, model = _chosen_models(models, model, process_file)
    chosen = select_models(mfile.models, model)
    held = {e["method"] for n in chosen for e in mfile.gain_intervals.get(n, {}).values()}
    refit = [m for m in asked if m in SELECTION_AWARE]
    # recorded by gtawid fit: the default, and an asked method the file holds without STORE
    if asked:
        from_record = [m for m in refit if m in held] if store is None else []
    else:
        from_record = [DEFAULT_METHOD] if DEFAULT_METHOD in held else sorted(held)[:1]
    refit = [m for m in refit if m not in from_record]
    if refit and store is None:
        raise AnalysisError(f"--intervals {refit[0]} needs STORE (the .h5 store) with the "
                            "data the models were fitted on (the models file records "
                            f"{', '.join(sorted(held)) or 'no intervals'})")
    settings = mfile.models.extra.get("settings")
    grid = settings_grid(settings, str(models)) if refit else None
    if not asked and not from_record and store is not None and has_grid(settings):
        refit, grid = [DEFAULT_METHOD], settings_grid(settings, str(models))
    if bootstrap and store is None:
        raise AnalysisError("--bootstrap needs STORE (the .h5 store) with the data the "
                            "models were fitted on")
    fitted_on, process = _fitted_on(store, process, mfile, models)
    experiments = ([training_split(e, mfile.validate)[0] for e in fitted_on]
                   if bootstrap or refit else [])
    return rga_of_models(mfile.models, model, covariances=mfile.covariances,
                         max_lags=mfile.max_lags, experiments=experiments, level=level,
                         bootstrap=bootstrap, seed=seed,
                         input_scale=input_half_ranges(constants_process(process)),
                         intervals=asked, refit=refit, grid=grid, pad=pad,
                         units=_stated_units(process), recorded=mfile.gain_intervals,
                         from_record=from_record)


def _models_process(models: PathLike, names: Sequence[str] | None,
                    process_file: PathLike | None):
    """A models file (:func:`gtawid.io.models.read_models`) and its process, checked
    against ``--process`` (:meth:`gtawid.io.models.ModelsFile.check_process`)."""
    from gtawid.io.models import read_models

    return _checked_process(read_models(models, names), process_file)


def _checked_process(mfile, process_file: PathLike | None):
    """``mfile`` and its process checked against ``--process``."""
    return mfile, mfile.check_process(given_process(process_file), str(process_file))


def _chosen_models(models: PathLike, model: str | None, process_file: PathLike | None):
    """The models file read for ``--model model`` (None: the file's default,
    :func:`gtawid.io.models.default_model`), its process checked against ``--process``
    (as :func:`_models_process`), and the model's name."""
    from gtawid.io.models import read_chosen

    mfile, model = read_chosen(models, model)
    return (*_checked_process(mfile, process_file), model)


def _fitted_on(store: PathLike | None, process: Process | None, mfile,
               models: PathLike) -> tuple[list[Experiment], Process | None]:
    """The experiments of the store the models were fitted on, and the process of both: a
    store of another process than the models' is a
    :class:`~gtawid.core.process.ProcessError` naming both; models that record no process
    take the store's, and must have the store's channels."""
    if store is None:
        return [], process
    exps = read_experiments(store, process=process, process_from=f"models file {models}")
    if process is None and exps:
        return exps, _store_decides(mfile, exps, store)
    return exps, process


def _store_decides(mfile, experiments: Sequence[Experiment], store: PathLike | None,
                   error: type[GtawidError] = AnalysisError) -> Process | None:
    """The process that the store the models were fitted on gives them: the one it
    records (the models must be of it, :meth:`~gtawid.io.models.ModelsFile.check_process`),
    else None once its channels are found to be the models' (:func:`check_fitted_on`, an
    ``error``)."""
    from gtawid.io.store import store_process

    recorded = store_process(experiments)
    if recorded is not None:
        return mfile.check_process(recorded, f"store {store}")
    check_fitted_on(mfile.models, experiments, mfile.path, store, error)
    return None


def check_fitted_on(models: ModelSet, experiments: Sequence[Experiment],
                    models_from: PathLike, store: PathLike,
                    error: type[GtawidError] = AnalysisError) -> None:
    """Refuse models whose channels (inputs and outputs, of the first model) are not
    those of the welds of ``store`` (its first experiment): they were not fitted on it.
    An ``error`` naming both files and both sets of channels."""
    model = next(iter(models.models.values()), None)
    if model is None or not experiments:
        return
    e = experiments[0]
    if (tuple(model.inputs), tuple(model.output_names)) != (e.input_names, e.output_names):
        raise error(f"{models_from}: models with inputs {list(model.inputs)} and outputs "
                    f"{list(model.output_names)} were not fitted on {store}, whose welds "
                    f"have {list(e.input_names)}, {list(e.output_names)}")


def _stated_units(process: Process | None) -> dict[str, str] | None:
    """The units the tables state: a process's, except the paper's (whose tables stay
    those of the versions before processes) and an unknown one."""
    return process.units if is_other_process(process) else None


def analyze(models: PathLike, *, store: PathLike | None = None, model: str | None = None,
            horizons: int | None = None, paper: Paper | None = None,
            process_file: PathLike | None = None) -> AnalysisReport:
    """The ``gtawid analyze`` computation (:func:`gtawid.analysis.dynamics.analyze_models`).

    Parameters
    ----------
    models : path-like
        A ``models.json`` (``gtawid.models/1``).
    store : path-like, optional
        The HDF5 store the models were fitted on: gives T, the torch speed and the MA vs
        ARX comparison.
    model : str, optional
        ``"all"``, ``"general"`` or an experiment's name; default
        :func:`gtawid.io.models.default_model` (the general model, else the file's only
        model, else all).
    horizons : int, optional
        Largest prediction horizon k (samples); default
        :data:`gtawid.analysis.arx.HORIZONS`.
    paper : Paper, optional
        The paper's constants (time constants, torch speed), used for the paper's
        process only; default :func:`load_paper`.
    process_file : path-like, optional
        ``--process``: as for :func:`run_rga`. Another process than the paper's takes T
        from the store or the process, and its report leaves the paper's torch speed and
        time constants out. Models that record no process are analysed as before
        processes (the paper's constants for the channels it names).
    """
    from gtawid.analysis.arx import HORIZONS
    from gtawid.analysis.dynamics import analyze_models

    mfile, process, model = _chosen_models(models, model, process_file)
    experiments, process = _fitted_on(store, process, mfile, models)
    own = not is_other_process(process)    # None: as before processes, the paper's
    paper = (paper or load_paper()) if own else None
    return analyze_models(mfile.models, constants_process(process), paper=paper,
                          model=model, covariances=mfile.covariances,
                          experiments=experiments, units=_stated_units(process),
                          horizons=HORIZONS if horizons is None else horizons,
                          orders_at_edge=mfile.orders_at_edge)

def run_analyze(models: PathLike, *, store: PathLike | None = None,
                model: str | None = None, plot: PathLike | None = None,
                force: bool = False, process_file: PathLike | None = None,
                out: PathLike | None = None, markdown: bool = False) -> Written:
    """The ``gtawid analyze`` command: :func:`analyze`, and with ``plot`` its figures
    (:func:`gtawid.report.plots.write_analysis_figures`) in that directory. ``out``, the
    file the caller writes the report to, is checked first (:func:`check_out`). With
    ``markdown`` the report is also rendered (:func:`analysis_markdown`) into ``text``.

    The figures are checked before any work: matplotlib must be installed, ``plot`` must
    not be a file, and an existing figure is refused without ``force``
    (:func:`gtawid.report.plots.check_analysis_figures`).

    Returns
    -------
    Written
        ``result`` the :class:`~gtawid.analysis.dynamics.AnalysisReport`; ``files`` the
        figures written; ``text`` its Markdown (with ``markdown``, else None).
    """
    from gtawid.report.plots import check_analysis_figures, write_analysis_figures

    check_out(out, force)
    if plot is not None:
        check_analysis_figures(plot, force, predictions=store is not None)
    report = analyze(models, store=store, model=model, process_file=process_file)
    files = [] if plot is None else write_analysis_figures(report, plot, force)
    return Written(report, tuple(str(f) for f in files),
                   text=analysis_markdown(report) if markdown else None)


def _control_models(models: PathLike | None, paper: Paper,
                    process_file: PathLike | None = None):
    """The plants and a priori model of ``control`` and their process: the paper's Table 2
    and Eq. 8 without ``models``, else the models file's process, checked against
    ``--process`` when given (a :class:`~gtawid.core.process.ProcessError` naming both)."""
    from gtawid.control.study import Models
    from gtawid.io.models import read_models
    from gtawid.io.process import process_source

    given = given_process(process_file)
    if models is None:
        if given is not None:
            from gtawid.core.process import check_same_process

            check_same_process(paper_process(), given, "the paper's Table 2 and Eq. 8 "
                               "(no --models)", process_source(process_file))
        return Models.from_paper(paper), paper_process()
    mfile = read_models(models)
    process = mfile.check_process(given, str(process_file))
    if process is None:      # no process recorded, not the paper's channels
        process = mfile.check_process(paper_process(), process_source(None))
    for name, m in mfile.models.models.items():
        m.check_sampled_loop(f"gtawid control: {models}, model {name}")
    return Models.from_set(mfile.models, str(models)), process


def control(*, plant: str = defaults.PLANT, scenario: str = "none",
            controller: str = defaults.CONTROLLER, models: PathLike | None = None,
            out: PathLike | None = None, seed: int = 0, plot: PathLike | None = None,
            settings=None, setpoint=None, noise: bool = True, all_runs: bool = False,
            plants: Sequence[str] | None = None, scenarios: Sequence[str] | None = None,
            controllers: Sequence[str] | None = None, seeds: int = defaults.CONTROL_SEEDS,
            report: PathLike | None = None, command: str = "", jobs: int = defaults.STUDY_JOBS,
            paper_set: bool = False, force: bool = False,
            paper: Paper | None = None, process_file: PathLike | None = None,
            objective: str = defaults.CONTROL_OBJECTIVE, bb_target: float | None = None,
            bb_every: int = 0, bb_model: PathLike | None = None,
            faults: Sequence[str] = (), progress=None, timing: bool = False) -> Written:
    """Run the closed loop (``gtawid control``): one run, or with ``all_runs`` the table of
    every controller on every plant and scenario over ``seeds`` replicates.

    Parameters
    ----------
    plant, scenario, controller : str
        See :mod:`gtawid.control.study`; ignored with ``all_runs`` (``plants``,
        ``scenarios``, ``controllers`` select; default every one).
    models : path-like, optional
        ``models.json`` with the individual models and ``general`` (default: the paper's
        Table 2 and Eq. 8).
    out : path-like, optional
        One run: the series file ``run.h5`` (format ``gtawid.control/1``).
    report : path-like, optional
        With ``all_runs``: the Markdown report (``results/control.md``).
    plot : path-like, optional
        A directory for the figures (one run: ``run.png``; all: Figs. 10/11 and one per
        scenario).
    settings : gtawid.control.controllers.Settings, optional
    jobs : int, default 1
        With ``all_runs``: processes for the (plant, scenario) cells.
    paper_set : bool, default False
        With ``all_runs``: instead of the product of plants and scenarios, the paper's
        comparison (:func:`gtawid.control.study.paper_cells`): every individual plant
        without disturbance, then every scenario on ``plant``.
    seed : int
        Noise seed (replicate 0 of it for one run).
    process_file : path-like, optional
        ``--process``: the process controlled; it must be the models file's (default:
        the models file's, else the paper's). Another process than the paper's runs the
        MA plants under scenario ``none`` (:func:`gtawid.control.study.check_loop_process`).
    objective : {"heights", "back-width"}, default "heights"
        One run: hold the setpoints h*, b* (the paper), or the back-side width: the
        setpoints of ``bb_target`` (mm, default experiments/penetration.toml's) moved by
        the outer loop of :class:`~gtawid.control.penetration.BackWidthLoop` on the
        on-line estimate bb = f(h, b); ``bb_every`` > 0 corrects the model from a bb
        measured every that many samples; ``bb_model`` a ``bb_model.json`` of ``gtawid
        penetration`` (default: identified on physics welds, ~10 s). The paper's process
        only; the run's metrics gain the bb metrics when the plant measures bb.
    faults : sequence of str, optional
        Camera faults (``[faults]`` of ``experiments/scenarios.toml``) added to the
        scenario of every run.
    progress : callable, optional
        With ``all_runs``: ``progress(runs_done, runs_total)`` after each cell.
    timing : bool, default False
        One run: record the controller's compute per sample in ``out``
        (:func:`write_run`).

    Returns
    -------
    Written
        ``result`` the :class:`~gtawid.control.closed_loop.ClosedLoopRun` or the
        :class:`~gtawid.control.study.ControlTable`; ``files`` what was written.
    """
    from gtawid.control.controllers import CONTROLLERS, Settings
    from gtawid.control.study import (control_run, paper_cells, physics_available, run_table,
                                      table_cells)

    settings = settings or Settings()
    for path in (out, report):
        if path is not None:
            check_writable(path, force)
    plot_dir = _plot_dir(plot)
    paper = paper or load_paper()
    mods, process = _control_models(models, paper, process_file)
    open_ended = process.bounded()
    if open_ended:
        raise ControlError(f"input {', '.join(map(repr, open_ended))} of process "
                           f"{process.name!r} has no finite permitted range (unbounded); "
                           f"the controller keeps each input within its range: give "
                           f"[process.permitted_range] {open_ended[0]} = [low, high]")
    paper_like = is_default_process(process)
    run_args = dict(paper=paper, models=mods, settings=settings, process=process,
                    faults=tuple(faults))
    files: list[str] = []
    if not all_runs:
        if plot_dir is not None:
            check_writable(plot_dir / "run.png", force)
        wrap = None
        if objective == "back-width":
            wrap, setpoint, bbm = _back_width(mods, process, paper, setpoint, bb_target,
                                              bb_every, bb_model)
        elif objective not in defaults.OBJECTIVES:
            raise GtawidError(f"objective must be one of {', '.join(defaults.OBJECTIVES)}, "
                              f"got {objective!r}")
        run = control_run(plant, scenario, controller, seed=seed, setpoint=setpoint,
                          noise=noise, wrap=wrap, bb=_bb_scoring(bb_target), **run_args)
        if out is not None:
            files.append(str(write_run(out, run, force, timing=timing)))
        if plot_dir is not None:
            from gtawid.report.control_plots import plot_run

            plot_dir.mkdir(parents=True, exist_ok=True)
            files.append(str(plot_run(run, plot_dir / "run.png", force)))
        return Written(run, tuple(files))
    cells = (paper_cells(mods, plant, scenarios, process=process) if paper_set
             else table_cells(mods, plants, scenarios, process=process))
    # the figures: Figs. 10/11 of the individual plants, then one per scenario; every
    # target is checked before the table is run, so none is written if one cannot be
    ind = [p for p in dict.fromkeys(p for p, _ in cells) if p.startswith("individual:")]
    scs = list(dict.fromkeys(s for _, s in cells))
    if plot_dir is not None:
        for name in (["fig10_11_plants"] if ind else []) + [f"scenario_{sc}" for sc in scs]:
            check_writable(plot_dir / f"{name}.png", force)
    from gtawid.studies.penetration import load_design

    design = load_design()
    table = run_table(controllers=CONTROLLERS if controllers is None else controllers,
                      seeds=seeds, seed=seed, jobs=jobs, cells=cells, progress=progress,
                      bb=_bb_scoring(None, design), reach=design.reach,
                      open_loop=True, **run_args)
    figures: list[str] = []
    if plot_dir is not None:
        from gtawid.report.control_plots import plot_plants, plot_run

        plot_dir.mkdir(parents=True, exist_ok=True)
        if ind:
            pair = {c: [control_run(p, "none", c, seed=seed, **run_args) for p in ind]
                    for c in ("adaptive-decoupling", "full-rls")}
            figures.append(str(plot_plants(pair, plot_dir / "fig10_11_plants.png", force)))
        fig_plant = plant if paper_set else ("physics" if paper_like and physics_available()
                                             else "general")
        for sc in scs:
            run = control_run(fig_plant, sc, "adaptive-decoupling", seed=seed, **run_args)
            figures.append(str(plot_run(run, plot_dir / f"scenario_{sc}.png", force)))
    if report is not None:
        from gtawid.report.control_report import control_markdown

        files.append(str(write_text(report, control_markdown(
            table, command=command, figures=tuple(figures)), force)))
    return Written(table, tuple(files + figures))


def run_control(*, fmt: str = "text", given: Mapping[str, str] | None = None,
                settings: Mapping[str, Any] | None = None, all_runs: bool = False,
                out: PathLike | None = None, force: bool = False,
                controller: str = defaults.CONTROLLER,
                controllers: Sequence[str] | None = None, noise: bool = True,
                **kw) -> Written:
    """``gtawid control``'s one call: the options checked, the settings built, the run
    (or with ``all_runs`` the table) run by :func:`control` and written.

    Parameters
    ----------
    fmt : {"text", "md", "json"}
        How the result is printed or, with ``all_runs`` and ``out``, written (``md``:
        the report of :func:`control`; ``text``, ``json``: the table as printed).
    given : mapping of str to str, optional
        ``{name: option}`` of the options the caller set (the CLI's: an option given
        counts, not its value), by :class:`~gtawid.control.controllers.Settings` field
        (``input_weight``: ``--weights``) or keyword name. A controller setting that none
        of the controllers run reads is refused (a :class:`ControlError` naming the
        option), as are ``forgetting`` with the ``window`` estimator, ``rate`` with the
        constraint ``none`` and ``seed`` without noise.
    settings : mapping, optional
        The fields of :class:`~gtawid.control.controllers.Settings`.
    all_runs, out, force, controller, controllers, noise, **kw
        As for :func:`control` (with ``all_runs``, ``out`` is the table's file).

    Returns
    -------
    Written
        :func:`control`'s, with ``text`` what the command prints on standard output
        (None: nothing, the table went to ``out``).
    """
    import pandas as pd

    from gtawid.control.controllers import CONTROLLERS, Settings as ControlSettings
    from gtawid.control.controllers import unused_settings

    given = dict(given or {})
    fields = dict(settings or {})
    refuse = functools.partial(refuse_given, given=given, error=ControlError)

    ran = ([controller] if not all_runs else list(CONTROLLERS) if controllers is None
           else list(controllers))
    if set(ran) <= set(CONTROLLERS):           # an unknown controller: control() says so
        where = (f"with --controllers {','.join(ran)}" if all_runs
                 else f"with --controller {ran[0]}")
        refuse({name: f"{where} ({why})" for name, why in unused_settings(ran).items()})
    refuse({**({"forgetting": f"with --estimator window (least squares on the last "
                              f"{ControlSettings().window} samples)"}
               if fields.get("estimator") == "window" else {}),
            **({"rate": "with --constraint none (no constraint is imposed)"}
               if fields.get("constraint") == "none" else {}),
            **({"seed": "with --noiseless (the seed draws only the measurement noise)"}
               if not noise else {})})
    to_file = all_runs and out is not None and fmt != "md"
    if to_file:
        check_writable(out, force)             # before the table is run, not after
    done = control(settings=ControlSettings(**fields), all_runs=all_runs,
                   out=None if all_runs else out, force=force, controller=controller,
                   controllers=controllers, noise=noise,
                   report=out if all_runs and fmt == "md" else None, **kw)
    result = done.result
    if not all_runs:
        text = (json_text({"plant": result.attrs["plant"],
                           "scenario": result.attrs["scenario"]["name"],
                           "controller": result.attrs["controller"],
                           "seed": result.attrs["seed"], "metrics": dict(result.metrics),
                           **process_entry(result.process)}) if fmt == "json"
                else render(pd.DataFrame({"metric": list(result.metrics),
                                          "value": list(result.metrics.values())}), fmt))
    else:
        text = control_table_text(result, fmt)
        if to_file:
            done = dataclasses.replace(done, files=(*done.files,
                                                    str(write_text(out, text, force))))
            text = None
        elif out is not None:                  # md: the report control() wrote
            text = None
    return dataclasses.replace(done, text=text)


def control_table_text(table, fmt: str) -> str:
    """A control table as ``gtawid control --all`` prints it: ``json`` (with the process
    entry of another process), ``md`` (:func:`control_markdown`), else text (the table,
    then the best controller of each cell)."""
    if fmt == "json":
        return json_text({**table.to_dict(), **process_entry(table.process)})
    if fmt == "md":
        return control_markdown(table)
    return render(table.to_frame(), "text") + "\n" + render(table.best(), "text")


def write_run(path: PathLike, run, force: bool = False, timing: bool = False) -> Path:
    """Write one closed-loop run as a series file (``gtawid.control/1``): group ``run``
    with ``t`` (s), ``setpoint``, ``outputs`` (depression, width, back_width), ``inputs``
    (current, arc_length), ``clean`` (noise-free outputs, MA plants), ``sensed`` (what
    the controller saw, with camera faults), ``estimate_<name>`` arrays and, with
    ``timing``, ``compute_seconds`` (2 x n: the controller's wall-clock and CPU time per
    sample, s; the machine's, so the file's bytes then differ from run to run);
    attributes ``metrics``, ``timing`` (with ``timing``: the first closed-loop sample,
    median, p99 and max, in s and in sampling periods), ``close``, ``events``, ``outputs``
    and ``inputs`` (the names of the rows: the process's for another process, which the
    attribute ``process`` then records) and the run's settings (plant, scenario,
    controller, seed, horizons, ...)."""
    from gtawid.io.series import SeriesGroup, write_series

    data = {"t": run.t, "setpoint": run.setpoint, "outputs": run.outputs,
            "inputs": run.inputs}
    if run.clean is not None:
        data["clean"] = run.clean
    data.update({f"estimate_{k}": v for k, v in run.estimates.items()})
    if timing and run.compute is not None:
        data["compute_seconds"] = run.compute
    if run.sensed is not None:
        data["sensed"] = run.sensed
    metrics = {k: (None if isinstance(v, float) and v != v else v)
               for k, v in run.metrics.items()}          # NaN (never) as null
    attrs = dict(run.attrs, metrics=metrics, close=run.close, events=list(run.events),
                 outputs=list(run.measured), inputs=list(run.input_names),
                 **({"timing": run.timing()} if timing else {}))
    return write_series(path, "gtawid.control/1", {"run": SeriesGroup("run", data, attrs)},
                        {"command": "control"}, force=force)


def simulate_physics(out: PathLike, *, excitation: PathLike | None = None, seed: int = 0,
                     conditions: Sequence[str] | None = None,
                     disturbances: dict[str, float] | None = None,
                     params: PathLike | None = None, noise: bool = True,
                     append: bool = False, force: bool = False,
                     paper: Paper | None = None, strict: bool = False,
                     lock_timeout: float = LOCK_TIMEOUT,
                     conditions_from: str = "conditions") -> Written:
    """The Table 1 conditions on the physics plant
    (:func:`gtawid.sim.physics.simulate_physics`) into a store; ``params`` a physics TOML
    (default ``experiments/physics.toml``), the excitation read or designed as for
    :func:`simulate`; ``conditions_from`` names ``conditions`` in errors (the option).

    Returns
    -------
    Written
        ``result`` the list of :class:`~gtawid.core.experiment.Experiment` (outputs
        depression, width, back_width); ``files`` the store.
    """
    from gtawid.io.physics_params import load_physics
    from gtawid.sim.physics import simulate_physics as run

    check_store_target(out, force, append)
    paper = paper or load_paper()
    physics = load_physics(params)
    inputs = _excitation_inputs(excitation, paper, strict)
    exps = run(inputs, seed=seed, conditions=conditions, disturbances=disturbances,
               params=physics, noise=noise, paper=paper, names_from=conditions_from)
    return Written(exps, (str(write_experiments(out, exps, force=force, append=append,
                                                lock_timeout=lock_timeout)),))


def _plot_dir(plot: PathLike | None) -> Path | None:
    """``--plot`` as a directory for figures (None: none): refused if it is a file or a
    figure cannot be written there."""
    from gtawid.report.plots import check_plot_path

    plot_dir = None if plot is None else Path(plot)
    if plot_dir is not None:
        if plot_dir.exists() and not plot_dir.is_dir():
            raise GtawidError(f"--plot {plot_dir}: not a directory")
        check_plot_path(plot_dir / "x.png")
    return plot_dir


def _bb_scoring(bb_target: float | None, design=None) -> dict[str, float]:
    """How ``control`` scores bb on the physics plant: the penetration design's
    (``design``, default ``experiments/penetration.toml`` [objective]) target (or
    ``bb_target`` mm), band and start, as keyword arguments of
    :func:`~gtawid.control.closed_loop.back_width_metrics`
    (:func:`~gtawid.control.study.control_run`'s ``bb``)."""
    from gtawid.studies.penetration import load_design

    d = design or load_design()
    return dict(target=(bb_target or d.bb_target_mm) / d.pixel_x, pixel_x=d.pixel_x,
                band=d.band, start=d.score_from)


def _back_width(mods, process, paper, setpoint, bb_target, bb_every, bb_model):
    """The outer loop and setpoints of ``control --objective back-width``."""
    from gtawid.control.penetration import BackWidthModel
    from gtawid.studies.penetration import back_width_objective

    if not is_default_process(process):
        raise GtawidError(f"--objective back-width holds the paper's back-side width; "
                          f"process {process.describe()} has none")
    if setpoint is not None:
        raise GtawidError("--setpoint is not read with --objective back-width (the bb "
                          "target sets h*, b*; give --bb-target)")
    model = None
    if bb_model is not None:
        import json

        try:
            doc = json.loads(Path(bb_model).read_text())
        except (OSError, ValueError) as err:
            raise GtawidError(f"--bb-model {bb_model}: {err}") from None
        model = BackWidthModel.from_dict(doc, f"--bb-model {bb_model}")
    wrap, sp, model = back_width_objective(paper=paper, models=mods, bb_model=model,
                                           target_mm=bb_target, measure_every=bb_every)
    return wrap, sp.tolist(), model


def physics_study(store: PathLike, models: PathLike, *, out: PathLike | None = None,
                  plot: PathLike | None = None, params: PathLike | None = None,
                  force: bool = False, paper: Paper | None = None,
                  seeds: int = defaults.PHYSICS_SEEDS,
                  jobs: int = defaults.STUDY_JOBS, progress=None) -> Written:
    """Set physics-plant welds and the models fitted on them beside the paper
    (:func:`gtawid.studies.physics.physics_study`); write the Markdown to ``out`` and
    the figure (:func:`gtawid.report.physics_figures.plot_physics`) to ``plot``.

    Parameters
    ----------
    seeds : int, default :data:`gtawid.defaults.PHYSICS_SEEDS`
        ``--seeds K``: the Table 2 check on the store's seed S (its models) and on the
        seeds S+1 .. S+K-1, each welded and fitted afresh (:func:`physics_seeds`);
        1: the store's seed alone (no section "Across seeds").
    jobs : int, default 1
        Forked processes for those seeds (the same result for any number).
    progress : callable, optional
        ``progress(done, total)`` after each of those seeds.

    Returns
    -------
    Written
        ``result`` the :class:`~gtawid.studies.physics.PhysicsStudy`; ``files`` what was
        written.
    """
    from gtawid.core.validate import check_int
    from gtawid.io.models import load_models
    from gtawid.io.physics_params import load_physics
    from gtawid.report.plots import check_plot_path
    from gtawid.studies.physics import check_physics_params, check_physics_welds, store_seed
    from gtawid.studies.physics import physics_study as study

    seeds = check_int(seeds, "--seeds", 1)
    jobs = check_int(jobs, "--jobs", 1)
    for path in (out, plot):
        if path is not None:
            check_writable(path, force)
    if plot is not None:
        check_plot_path(plot)
    physics = load_physics(params)
    welds, fitted = read_experiments(store), load_models(models)
    check_physics_welds(welds, f"STORE {store}")
    check_physics_params(welds, physics, f"STORE {store}",
                         f"--physics-params {params}" if params is not None else
                         "the default experiments/physics.toml")
    check_fitted_on(fitted, welds, models, store, PlantError)
    paper = paper or load_paper()
    first = store_seed(welds)
    others = physics_seeds(welds, range(first + 1, first + seeds), physics, paper,
                           jobs=jobs, progress=progress)
    result = study(welds, fitted, physics, paper, seeds=others)
    files = []
    if out is not None:
        files.append(str(write_text(out, result.to_markdown(), force)))
    if plot is not None:
        from gtawid.report.physics_figures import plot_physics

        files.append(str(plot_physics(physics, plot, force)))
    return Written(result, tuple(files))


def physics_seeds(welds: Sequence[Experiment], seeds: Sequence[int], params, paper: Paper,
                  *, jobs: int = defaults.STUDY_JOBS, progress=None, max_delay: int | None = None,
                  max_order: int | None = None) -> list:
    """The Table 2 check on other seeds of a physics store's welds.

    For each seed, :func:`gtawid.studies.physics.seed_welds` (the welds' conditions and
    disturbances with that seed's designed excitation and noise, as ``gtawid simulate
    --plant physics --seed S`` writes them) go to a scratch store, are fitted there by
    :func:`fit` as ``gtawid fit STORE --top 3`` fits them (the grid ``auto``; with
    ``max_delay`` or ``max_order`` that fixed grid, as ``fit --max-delay``), and the models
    read back are checked (:func:`gtawid.studies.physics.seed_check`). The scratch files
    are removed.

    Parameters
    ----------
    welds : sequence of Experiment
        The physics store's welds (their conditions, disturbances and length).
    seeds : sequence of int
    params : PhysicsParams
    jobs : int
        Forked processes, one seed each at a time (the same checks for any number).
    progress : callable, optional
        ``progress(done, total)`` after each seed.

    Returns
    -------
    list of SeedCheck
        In the order of ``seeds``.
    """
    from gtawid.ident.identify import run_jobs

    global _SEEDS_CONTEXT
    seeds = list(seeds)
    tick = None if progress is None else (lambda n: progress(n, len(seeds)))
    _SEEDS_CONTEXT = (list(welds), params, paper, max_delay, max_order)
    try:
        return run_jobs(_physics_seed, [(s,) for s in seeds], jobs, tick)
    finally:
        _SEEDS_CONTEXT = None


_SEEDS_CONTEXT: tuple | None = None
"""What the forked workers of :func:`physics_seeds` share: the welds, the plant's and the
paper's constants, the grid (they do not pickle: the workers inherit them)."""


def _physics_seed(seed: int):
    """One seed of :func:`physics_seeds` (a module-level function: it runs in a worker)."""
    import tempfile

    from gtawid.io.models import load_models
    from gtawid.studies.physics import seed_check, seed_welds

    welds, params, paper, max_delay, max_order = _SEEDS_CONTEXT
    grid = "auto" if max_delay is None and max_order is None else "fixed"
    with tempfile.TemporaryDirectory(prefix="gtawid-physics-seed-") as scratch:
        store, models = Path(scratch) / "store.h5", Path(scratch) / "models.json"
        write_experiments(store, seed_welds(welds, seed, params, paper))
        fit(store, models, Settings(top=3, jobs=1), max_delay=max_delay,
            max_order=max_order, grid=grid)
        return seed_check(seed, load_models(models), paper)


def online(store: PathLike, models: PathLike, out: PathLike, *, model: str = "general",
           settings: OnlineSettings | None = None,
           experiments: Sequence[str] | None = None, plot: PathLike | None = None,
           report: PathLike | None = None, seeds: int = defaults.ONLINE_SEEDS, force: bool = False,
           paper: Paper | None = None, process_file: PathLike | None = None) -> Written:
    """Identify the real-time model of Eq. 10 on-line along every weld of ``store``
    (:func:`gtawid.online.summary.identify_online`) and write ``online.h5``; with
    ``plot`` Figs. 8 and 9 into that folder, with ``report`` the Markdown summary (and,
    with ``seeds`` > 0, the simulated study of :mod:`gtawid.studies.online`).

    The process is the one the store and the models file record (they must agree, and
    ``process_file``, ``--process``, when given, must agree with both: a
    :class:`~gtawid.core.process.ProcessError` naming both otherwise); figure labels,
    units and the attributes of ``online.h5`` come from it. The simulated study is the
    paper's (its Table 2 plants): ``seeds`` > 0 with another process is an
    :class:`~gtawid.errors.OnlineError`.

    Returns
    -------
    Written
        ``result`` the :class:`~gtawid.online.summary.OnlineResult`; ``files`` what was
        written.
    """
    from gtawid.online.realtime import OnlineSettings
    from gtawid.online.summary import identify_online
    from gtawid.report.plots import check_plot_path
    from gtawid.studies.online import check_study_process, online_markdown

    settings = settings or OnlineSettings()
    figures = []
    if plot is not None:
        from gtawid.report.online_plots import FIG8, FIG9

        check_plot_path(Path(plot) / FIG8)
        figures = [Path(plot) / FIG8, Path(plot) / FIG9]
    for path in [out, report, *figures]:
        if path is not None:
            check_writable(path, force)
    mfile = _model(models, model)
    given = given_process(process_file)
    exps = read_experiments(store, experiments, process=given,
                            process_from=str(process_file))
    process = _online_process(mfile, given, process_file, exps, store)
    check_outputs_measured(exps, OnlineError)
    if report is not None and seeds > 0:
        check_study_process(process)
    chosen = mfile.models
    result = identify_online(exps, chosen.models[model], chosen.operating_point, settings,
                             model_name=model)
    files = [str(_write_online(result, out, {"store": str(store), "models": str(models)},
                               force, process))]
    if figures:
        from gtawid.report.online_plots import plot_estimates, plot_predictions

        units = None if process is None else process.units
        Path(plot).mkdir(parents=True, exist_ok=True)
        files.append(str(plot_estimates(result.runs, figures[0], force, units=units)))
        files.append(str(plot_predictions(result.runs, figures[1], 1, force, units=units)))
    if report is not None:
        files.append(str(write_text(report, online_markdown(result, seeds,
                                                            paper or load_paper(),
                                                            process=process), force)))
    return Written(result, tuple(files), process)


def _online_process(mfile, given: Process | None, process_file: PathLike | None,
                    experiments: Sequence[Experiment] = (),
                    store: PathLike | None = None) -> Process | None:
    """The process of ``online``: the models file's and the store's (which must agree),
    both checked against ``--process`` (``given``) when it is given; None when neither
    records one and the channels are not the paper's. The store is read under ``given``
    only; a store that records no process must have the model's channels
    (:func:`check_fitted_on`: an :class:`~gtawid.errors.OnlineError` naming both)."""
    from gtawid.core.process import check_same_process
    from gtawid.io.store import store_process

    from_models = mfile.check_process(given, str(process_file))
    from_store = store_process(experiments)
    if from_store is not None and from_models is not None:
        check_same_process(from_store, from_models, f"store {store}", mfile.path)
    else:                  # at most one of the two records a process
        _store_decides(mfile, experiments, store, OnlineError)
    return given or from_store or from_models


ONLINE_FORMAT = "gtawid.online/1"
"""The ``format`` attribute of ``online.h5``."""


def _write_online(result, out: PathLike, sources: dict, force: bool,
                  process: Process | None = None) -> Path:
    """``online.h5`` (schema in docs/formats.md, "online.h5"): one group per experiment, datasets per output.

    A process other than the paper's is recorded in the root attributes ``process`` (its
    definition) and ``labels`` (``{name: "symbol (unit)"}`` of every input and output);
    the paper's, by their absence."""
    from gtawid.io.series import SeriesGroup, write_series

    groups = {}
    for name, run in result.runs.items():
        data = {"t": run.t}
        for i, (o, tr) in enumerate(run.tracks.items()):
            data.update({f"{o}.y": run.outputs[i], f"{o}.params": tr.params,
                         f"{o}.bse": tr.bse, f"{o}.predictions": tr.predictions,
                         f"{o}.errors": tr.errors, f"{o}.gated": tr.gated})
        attrs = {"method": run.method, "noise_sigma": dict(run.noise_sigma),
                 "param_names": {o: list(tr.param_names) for o, tr in run.tracks.items()},
                 "exact": {o: tr.exact for o, tr in run.tracks.items()},
                 "events": {o: dict(tr.events) for o, tr in run.tracks.items()}}
        groups[name] = SeriesGroup(name, data, attrs)
    attrs = {"settings": result.settings.to_dict(), "model": result.model_name, **sources}
    if is_other_process(process):
        attrs.update(**process_entry(process),
                     labels={v.name: v.label for v in process.inputs + process.outputs})
    return write_series(out, ONLINE_FORMAT, groups, attrs, force=force)


def _model(models: PathLike, name: str):
    """The models file (:class:`~gtawid.io.models.ModelsFile`) holding model ``name``
    alone (with the operating point) of a ``models.json`` or of a batch results file,
    where it is read without the other models (:func:`gtawid.io.models.read_models`);
    a model with a same-sample channel is refused
    (:meth:`~gtawid.core.model.MAModel.check_sampled_loop`)."""
    from gtawid.io.models import read_models

    mfile = read_models(models, [name])               # a models.json is parsed whole
    if name not in mfile.models.models:
        raise OnlineError(f"--model: {models} has no model {name!r}; it has "
                          f"{', '.join(mfile.models.models)}")
    # the on-line estimators' regressors and predictions act from lag 1, as a loop does
    mfile.models.models[name].check_sampled_loop(f"gtawid online: {models}, model {name}")
    return mfile


def follow_online(lines, models: PathLike, *, model: str = "general",
                  settings: OnlineSettings | None = None, source: str = "<stdin>",
                  experiment: str | None = None,
                  process_file: PathLike | None = None) -> Written:
    """Live use: feed the lines of a growing CSV log to the real-time model, one sample at
    a time (:func:`gtawid.online.follow.follow`). The prior offset is ``experiment``'s in
    the model (a log's file stem), else the mean offset. The log's columns are ``t`` and
    the process's inputs and outputs (the models file's process, checked against
    ``--process`` when given).

    Returns
    -------
    Written
        ``result`` an iterator that yields a :class:`~gtawid.online.follow.FollowStep`
        per sample as its line arrives; ``process`` the process (None: not recorded, the
        paper's channels).
    """
    from gtawid.online.follow import follow
    from gtawid.online.realtime import OnlineSettings, OnlineStream

    mfile = _model(models, model)
    process = _online_process(mfile, given_process(process_file), process_file)
    ms = mfile.models
    settings = settings or OnlineSettings()
    stream = OnlineStream(ms.models[model], ms.operating_point, settings.estimator,
                          settings, experiment)
    columns = None if process is None else process.input_names + process.output_names
    return Written(follow(lines, stream, source, columns=columns,
                          period=None if process is None else process.period),
                   process=process)


def follow_log(source: str, models: PathLike, *, model: str = "general",
               settings: OnlineSettings | None = None,
               process_file: PathLike | None = None) -> Written:
    """``gtawid online --follow``: :func:`follow_online` on the log ``source`` (a CSV file,
    or ``"-"`` for standard input, :func:`gtawid.io.logs.open_log`), open until the last
    step has been taken. The prior offset is the file stem's experiment's.

    Returns
    -------
    Written
        As :func:`follow_online`; ``source`` the name of the log (``<stdin>``).
    """
    from gtawid.io.logs import log_lines, open_log

    handle, name = open_log(source)
    try:
        done = follow_online(log_lines(handle, name), models, model=model,
                             settings=settings, source=name,
                             experiment=None if source == "-" else Path(source).stem,
                             process_file=process_file)
    except BaseException:
        handle.close()
        raise

    def steps():
        with handle:
            yield from done.result

    return dataclasses.replace(done, result=steps(), source=name)


def _link_from(report: PathLike | None, folder: Path | None) -> str | None:
    """``folder`` as a link in the Markdown file ``report`` names it (relative to the
    report's folder, or to the working directory when the report is printed); None
    without a folder."""
    if folder is None:
        return None
    start = Path(report).parent if report is not None else Path.cwd()
    return Path(os.path.relpath(folder, start)).as_posix()


def penetration(*, out: PathLike | None = None, plot: PathLike | None = None,
                design: PathLike | None = None, full: bool = False, seeds: int | None = None,
                jobs: int = defaults.STUDY_JOBS, command: str = "", force: bool = False,
                paper: Paper | None = None, progress=None) -> Written:
    """The penetration study (``gtawid penetration``,
    :func:`gtawid.studies.penetration.penetration_study`): the Markdown report to ``out``,
    the bb model (``bb_model.json``) and the figures of bb along the seam to ``plot``.

    Returns
    -------
    Written
        ``result`` the :class:`~gtawid.studies.penetration.PenetrationStudy`; ``files``
        what was written; ``text`` the Markdown report (``command`` names how it was
        run).
    """
    from gtawid.control.study import Models
    from gtawid.io.files import write_json
    from gtawid.report.penetration import penetration_markdown, plot_back_width
    from gtawid.studies.penetration import load_design, penetration_study

    d = load_design(design, full=full, seeds=seeds)
    if out is not None:
        check_writable(out, force)
    plot_dir = _plot_dir(plot)
    if plot_dir is not None:
        for name in [f"bb_{s}.png" for s in d.scenarios] + ["bb_model.json", "runs.csv"]:
            check_writable(plot_dir / name, force)
    paper = paper or load_paper()
    result = penetration_study(paper=paper, models=Models.from_paper(paper), design=d,
                               jobs=jobs, progress=progress)
    files: list[str] = []
    text = penetration_markdown(result, command, _link_from(out, plot_dir))
    if out is not None:
        files.append(str(write_text(out, text, force)))
    if plot_dir is not None:
        runs = result.runs.drop(columns=["series"]).assign(
            point=result.runs.point.map(lambda p: ", ".join(f"{k} {v:g}" for k, v in
                                                            sorted(p.items()))))
        files.append(str(write_text(plot_dir / "runs.csv", render(runs, "csv"), force)))
        files += [str(p) for p in plot_back_width(result, plot_dir, force)]
        files.append(str(write_json(plot_dir / "bb_model.json", result.model.to_dict(),
                                    force)))
    return Written(result, tuple(files), text=text)


# --- the commands that read or check a file and compute little ---------------------------

def export(store: PathLike, folder: PathLike, *, names: Sequence[str] | None = None,
           force: bool = False) -> list[Path]:
    """``gtawid export``: ``folder/<name>.csv`` for each experiment of ``store``
    (:func:`gtawid.io.logs.export_store`); the paths written."""
    from gtawid.io.logs import export_store

    return export_store(store, folder, names=names, force=force)


def info(store: PathLike, *, verify: bool = False):
    """``gtawid info``: what ``store`` holds (:func:`gtawid.io.store.store_info`), or with
    ``verify`` every experiment checked against its digest
    (:func:`gtawid.io.store.verify_store`)."""
    from gtawid.io.store import store_info, verify_store

    return verify_store(store) if verify else store_info(store)


def process_show(file: PathLike | None = None) -> Process:
    """``gtawid process show``: the process of ``file``, of a shipped process by name, or
    (None) the paper's."""
    return read_process(file)


def run_process_show(file: PathLike | None = None, fmt: str = "text") -> Written:
    """``gtawid process show``: :func:`process_show`'s process as ``result``, and for
    ``fmt`` ``"text"`` or ``"md"`` its text (:func:`gtawid.report.process.process_text`)
    as ``text`` (``"json"``: None; the caller prints ``result.to_dict()``)."""
    from gtawid.report.process import process_text

    proc = process_show(file)
    return Written(proc, text=None if fmt == "json" else
                   process_text(proc, markdown=fmt == "md"))


def process_check(file: PathLike) -> tuple[list[str], Process | None]:
    """``gtawid process check``: every problem of the process file (one line each), and
    the process when there is none."""
    from gtawid.io.process import process_file_problems

    problems = process_file_problems(file)
    return problems, None if problems else read_process(file)


def recovery(*, seeds: int, max_delay: int, max_order: int, alpha: float,
             intervals: bool = True, out: PathLike | None = None, force: bool = False,
             paper: Paper | None = None, fmt: str | None = None) -> Written:
    """``gtawid recovery``: the structure recovery benchmark on the paper's Table 2 models
    over ``seeds`` seeds (:func:`gtawid.studies.recovery.recovery_benchmark`), and with
    ``out`` its Markdown (checked writable before the simulations). ``fmt``: the format
    the result will be printed in (``"csv"`` holds one table: refused with ``intervals``
    before the simulations)."""
    from gtawid.ident.search import Grid
    from gtawid.studies.recovery import BENCH_CRITERIA, CSV_TWO_TABLES, recovery_benchmark

    if fmt == "csv" and intervals:
        raise GtawidError(CSV_TWO_TABLES)
    if out:
        check_writable(out, force)
    res = recovery_benchmark(paper or load_paper(), range(seeds),
                             grid=Grid(max_delay, max_order), criteria=BENCH_CRITERIA,
                             alpha=alpha, intervals=intervals)
    files = (str(write_text(out, res.to_markdown(), force)),) if out else ()
    return Written(res, files)


# ------------------------------------------------------- the command line's one call
# A command of gtawid.cli parses its options, calls one function of this module, and
# prints or writes what it returns; it imports this module and gtawid.report.tables only
# (CONTRIBUTING.md, the layers table). What a command needs of another room (a settings
# class, a rendering) it takes from here.

def is_batch_path(out: PathLike) -> bool:
    """``--out`` names a batch results file (``.h5``, :mod:`gtawid.io.batch`), not a
    ``models.json``."""
    from gtawid.io.batch import is_batch_path as batch

    return batch(out)


def run_fit(store: PathLike, out: PathLike,
            settings: Settings | Mapping[str, Any] = Settings(), *,
            given: Mapping[str, str] | None = None, validate: float | str | None = None,
            experiments: Sequence[str] | None = None, force: bool = False,
            process_file: PathLike | None = None, max_delay: int | None = None,
            max_order: int | None = None, model_class: str | None = None,
            max_na: int | None = None, executor: str = defaults.EXECUTOR,
            scheduler: str | None = None, fail_fast: bool = False, progress=None,
            report: PathLike | None = None, held_out: PathLike | None = None,
            plot: PathLike | None = None, grid: str | None = "fixed",
            initial_state: str = defaults.INITIAL_STATE) -> Written:
    """The ``gtawid fit`` command, its options checked once: a batch (:func:`fit_batch`;
    ``executor``, ``scheduler``, ``fail_fast``, ``progress``) when ``out`` is a batch
    results file (:func:`is_batch_path`), else a ``models.json`` (:func:`fit`;
    ``report``, ``held_out``, ``plot``, ``grid``, ``initial_state``).

    Parameters
    ----------
    settings : Settings or mapping
        The search and fit settings, or the fields of a :class:`Settings` (built here,
        after the options that a batch cannot take are refused).
    given : mapping of str to str, optional
        ``{name: option}`` of the options the caller set (the CLI's: an option given
        counts, not its value), by keyword or :class:`Settings` field name; one that
        would do nothing here is refused (``alpha`` without the F test, ``taps`` without
        a fir-kernel, ``offsets`` without the general model, ``plot`` and
        ``initial_state`` without held-out welds).
    validate : float or path, optional
        A fraction of each weld to hold out (``settings.validate``), or a file of
        held-out welds (``held_out``).
    grid : {"fixed", "auto"} or None
        None: ``auto`` for a models.json without ``max_delay`` or ``max_order``, else
        ``fixed``.
    progress
        ``progress(done, total)`` of a batch's welds (a models.json fit reports none).
    """
    batch = is_batch_path(out)
    if isinstance(validate, str):
        held_out, validate = validate, None
        if batch:
            raise SearchError("--validate FILE is for models.json; a batch (--out X.h5) "
                              "takes --validate FRACTION")
    if batch and report is not None:
        raise SearchError("--report is for models.json; for a batch use gtawid "
                          "batch-report")
    if grid is None:
        grid = ("fixed" if batch or max_delay is not None or max_order is not None
                else "auto")
    if batch and grid == "auto":
        raise SearchError("--grid auto is for models.json; a batch (--out X.h5) searches "
                          "the grid as given")
    estimator = (settings.estimator if isinstance(settings, Settings) else
                 dict(settings).get("estimator", defaults.FIT_ESTIMATOR))
    if batch and estimator != "ls":
        raise SearchError("--estimator is for models.json; a batch fits by least squares")
    if batch and model_class not in (None, "ma", "arx"):
        raise SearchError("--model-class is for models.json; a batch fits the ma class, or "
                          "arx with --no-general")
    if not batch and (executor != defaults.EXECUTOR or scheduler is not None or fail_fast):
        raise SearchError("--executor, --scheduler and --fail-fast are for a batch: give "
                          "--out a name ending in .h5 (docs/batch.md)")
    if not isinstance(settings, Settings):
        settings = Settings(**dict(settings))
    if validate is not None:                       # a fraction given beside the settings
        settings = dataclasses.replace(settings, validate=validate)
    given = dict(given or {})
    choosing = model_class is None and held_out is not None   # fir-kernel a candidate
    unused = {
        **({"alpha": f"with --criterion {settings.criterion}: only ftest uses a "
                     "significance level"} if settings.criterion != "ftest" else {}),
        **({"taps": "without --model-class fir-kernel: only a fir-kernel has taps"}
           if model_class != "fir-kernel" and not choosing else {}),
        **({"offsets": "with --no-general: it sets the general model's offsets"}
           if not settings.general else {}),
        **({"plot": "without --validate FILE: it draws the held-out welds",
            "initial_state": "without --validate FILE: it sets how the held-out free "
                             "runs start"} if held_out is None else {})}
    refuse_given(unused, given, error=SearchError)   # after the values, before any work
    common = dict(experiments=experiments, force=force, process_file=process_file,
                  max_delay=max_delay, max_order=max_order, model_class=model_class,
                  max_na=max_na)
    if batch:
        return fit_batch(store, out, settings, executor=executor, scheduler=scheduler,
                         fail_fast=fail_fast, progress=progress, **common)
    return fit(store, out, settings, report=report, held_out=held_out, plot=plot,
               grid=grid, initial_state=initial_state, **common)


def run_simulate(out: PathLike, *, plant: str = defaults.SIMULATE_PLANT,
                 model: PathLike | None = None, excitation: PathLike | None = None,
                 seed: int = 0, noise: bool = True, append: bool = False,
                 force: bool = False, strict: bool = False,
                 lock_timeout: float = LOCK_TIMEOUT, process_file: PathLike | None = None,
                 truth_model: str | None = None, welds: int | None = None,
                 experiments: Sequence[str] | None = None, seam: bool = True,
                 conditions: Sequence[str] | None = None,
                 disturbances: dict[str, float] | None = None,
                 params: PathLike | None = None,
                 conditions_from: str = "conditions") -> Written:
    """The ``gtawid simulate`` command: welds on the true model of ``model``
    (:func:`simulate` with ``model``), else the physics plant (``plant="physics"``,
    :func:`simulate_physics`), else the paper's MA plants (:func:`simulate`); ``notes``
    one line per weld (condition, samples, measured samples, output ranges, the store)."""
    common = dict(excitation=excitation, seed=seed, noise=noise, append=append,
                  force=force, strict=strict, lock_timeout=lock_timeout)
    if model is not None:
        done = simulate(out, process_file=process_file, model=model,
                        truth_model=truth_model, welds=welds, **common)
    elif plant == "physics":
        done = simulate_physics(out, conditions=conditions, disturbances=disturbances,
                                params=params, conditions_from=conditions_from, **common)
    else:
        done = simulate(out, experiments=experiments, plant=plant, seam=seam,
                        process_file=process_file, truth_model=truth_model, welds=welds,
                        **common)
    return dataclasses.replace(done, notes=tuple(_weld_lines(done.result, done.files[0])))


def _weld_lines(exps: Sequence[Experiment], written: str) -> list[str]:
    """One line per simulated weld: condition, samples, measured, output ranges (units)."""
    from gtawid.sim.ma_plant import summary_frame

    units = exps[0].units
    return [f"{row['experiment']}: {row['condition']}; {row['samples']} samples, "
            f"{row['measured']} measured; "
            + ", ".join(f"{o} {row[f'{o}_min']:.4g}..{row[f'{o}_max']:.4g} {units[o]}"
                        for o in exps[0].output_names)
            + f" -> {written}"
            for row in summary_frame(exps).to_dict("records")]


def control_markdown(table) -> str:
    """The Markdown report of a control table
    (:func:`gtawid.report.control_report.control_markdown`)."""
    from gtawid.report.control_report import control_markdown as markdown

    return markdown(table)


def analysis_markdown(report: AnalysisReport) -> str:
    """The Markdown of an analysis (:func:`gtawid.report.analysis.analysis_markdown`)."""
    from gtawid.report.analysis import analysis_markdown as markdown

    return markdown(report)


def run_online(store: PathLike | None, models: PathLike, out: PathLike | None, *,
               follow: str | None = None, model: str = "general",
               settings: OnlineSettings | Mapping[str, Any] | None = None,
               process_file: PathLike | None = None, **options) -> Written:
    """The ``gtawid online`` command: with ``follow`` (a log, ``"-"`` standard input) the
    steps along it (:func:`follow_log`; ``store`` and ``out`` None), else the welds of
    ``store`` into ``out`` (:func:`online`; ``options`` its ``experiments``, ``plot``,
    ``report``, ``seeds``, ``force``). ``settings`` may be the fields of
    :class:`gtawid.online.realtime.OnlineSettings` (the command's options), checked
    first."""
    if isinstance(settings, Mapping):
        from gtawid.online.realtime import OnlineSettings

        settings = OnlineSettings(**settings)
    if follow is not None:
        return follow_log(follow, models, model=model, settings=settings,
                          process_file=process_file)
    return online(store, models, out, model=model, settings=settings,
                  process_file=process_file, **options)
