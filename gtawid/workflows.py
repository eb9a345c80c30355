"""What each command does, as one library call: read, compute, write, return the result.

The command line (:mod:`gtawid.cli`) parses options and calls one function of this
module (or of a library module, where one call already does the whole job), then prints.
These functions check every output path before any work or write, so a failure leaves
nothing half-written, and they read the paper's defaults (:mod:`gtawid.io.paper`) where the
caller gives none. This module sits at the end of the data flow and may import from every
other module.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from gtawid.sim.excitation import Excitation, ExcitationSpec, check_plot_path, design_excitation, \
    plot_excitation
from gtawid import INPUTS
from gtawid.errors import GtawidError, PlantError
from gtawid.io.files import check_writable, write_text
from gtawid.ident.identify import Identification, Settings, identify
from gtawid.core.model import ModelSet
from gtawid.io.paper import Paper, load_paper
from gtawid.sim.ma_plant import read_excitation, simulate_experiments
from gtawid.report.reproduction import ReproductionReport, reproduction_report
from gtawid.io.store import (LOCK_TIMEOUT, Experiment, check_permitted_range,
                             check_store_target, read_experiments, write_experiments)
from gtawid.report.tables import render

PathLike = str | os.PathLike


@dataclass(frozen=True)
class Written:
    """A result and the files a command wrote for it (in the order written)."""

    result: object
    files: tuple[str, ...] = field(default_factory=tuple)


def excite(*, samples: int | None = None, period: float | None = None,
           out: PathLike | None = None, csv: PathLike | None = None,
           plot: PathLike | None = None, xcorr: PathLike | None = None,
           name: str = "excitation", append: bool = False, force: bool = False,
           paper: Paper | None = None, lock_timeout: float = LOCK_TIMEOUT,
           **spec) -> Written:
    """Design an excitation and write it to a store, a CSV and a figure, as asked.

    Parameters
    ----------
    samples, period : optional
        Record length (samples) and sampling period (s); default the paper's (200, 0.5 s).
    out, csv, plot : path-like, optional
        Store to write the design into (as experiment ``name``), CSV (``t,current,
        arc_length``) and figure. The store is written first: with ``append`` it is the
        one output that can still refuse.
    xcorr : path-like, optional
        CSV of the sample cross-correlation of current and arc length, columns
        ``lag,xcorr`` (lag in samples, -max_lag..max_lag).
    **spec
        The other fields of :class:`~gtawid.sim.excitation.ExcitationSpec` (kind, seed, ...).

    Returns
    -------
    Written
        ``result`` the :class:`~gtawid.sim.excitation.Excitation`; ``files`` what was written.
    """
    if append and out is None:
        raise GtawidError("--append needs --out (a store to add to)")
    for path in (csv, plot, xcorr):
        if path is not None:
            check_writable(path, force)
    if out is not None:
        check_store_target(Path(out), force, append)
    if plot is not None:
        check_plot_path(plot)
    paper = paper or load_paper()
    exc: Excitation = design_excitation(ExcitationSpec(
        samples=paper.samples if samples is None else samples,
        period=paper.period if period is None else period, **spec), paper)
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
        import pandas as pd

        table = pd.DataFrame({"lag": exc.lags.astype(int), "xcorr": exc.xcorr})
        files.append(str(write_text(xcorr, render(table, "csv"), force)))
    return Written(exc, tuple(files))


def simulate(out: PathLike, *, excitation: PathLike | None = None, seed: int = 0,
             experiments: Sequence[str] | None = None, plant: str = "individual",
             seam: bool = True, noise: bool = True, append: bool = False,
             force: bool = False, paper: Paper | None = None, strict: bool = False,
             lock_timeout: float = LOCK_TIMEOUT) -> Written:
    """Emulate the paper's experiments (:func:`gtawid.sim.ma_plant.simulate_experiments`) into a
    store; the excitation is read from ``excitation`` (a store or CSV) or designed.

    Returns
    -------
    Written
        ``result`` the list of :class:`~gtawid.core.experiment.Experiment`; ``files`` the store.
    """
    check_store_target(Path(out), force, append)
    paper = paper or load_paper()
    inputs = _excitation_inputs(excitation, paper, strict)
    exps: list[Experiment] = simulate_experiments(paper, inputs, seed=seed,
                                                  experiments=experiments, plant=plant,
                                                  seam=seam, noise=noise)
    return Written(exps, (str(write_experiments(out, exps, force=force, append=append,
                                                lock_timeout=lock_timeout)),))


def _excitation_inputs(excitation: PathLike | None, paper: Paper, strict: bool):
    """The inputs read from ``excitation`` (a store or CSV), or None to design them; with
    ``strict``, inputs outside the permitted range are a :class:`PlantError`."""
    inputs = None if excitation is None else read_excitation(excitation, paper)
    if strict and inputs is not None:  # a designed excitation is inside by construction
        check_permitted_range(inputs, INPUTS, paper.permitted_range,
                              f"excitation {excitation}", strict=True, error=PlantError)
    return inputs


def fit(store: PathLike, out: PathLike, settings: Settings = Settings(), *,
        experiments: Sequence[str] | None = None, report: PathLike | None = None,
        force: bool = False) -> Written:
    """Identify the experiments of ``store`` (:func:`gtawid.ident.identify.identify`) and write
    ``models.json`` (and, with ``report``, the diagnostics as Markdown).

    Returns
    -------
    Written
        ``result`` the :class:`~gtawid.ident.identify.Identification`; ``files`` what was written.
    """
    for path in (out, report):
        if path is not None:
            check_writable(path, force)
    result: Identification = identify(read_experiments(store, experiments), settings)
    files = [str(result.save(out, force))]
    if report is not None:
        files.append(str(write_text(report, result.to_markdown(), force)))
    return Written(result, tuple(files))


def report(models: PathLike, out_dir: PathLike | None = None, force: bool = False,
           paper: Paper | None = None) -> Written:
    """Set a models file beside Table 2 and Eq. 8; write the tables into ``out_dir``.

    Returns
    -------
    Written
        ``result`` the :class:`~gtawid.report.reproduction.ReproductionReport`; ``files`` what was written.
    """
    rep: ReproductionReport = reproduction_report(ModelSet.load(models), paper or load_paper())
    files = rep.write(out_dir, force) if out_dir is not None else []
    return Written(rep, tuple(str(p) for p in files))



def simulate_physics(out: PathLike, *, excitation: PathLike | None = None, seed: int = 0,
                     conditions: Sequence[str] | None = None,
                     disturbances: dict[str, float] | None = None,
                     params: PathLike | None = None, noise: bool = True,
                     append: bool = False, force: bool = False,
                     paper: Paper | None = None, strict: bool = False,
                     lock_timeout: float = LOCK_TIMEOUT) -> Written:
    """The Table 1 conditions on the physics plant
    (:func:`gtawid.sim.physics.simulate_physics`) into a store; ``params`` a physics TOML
    (default ``experiments/physics.toml``), the excitation read or designed as for
    :func:`simulate`.

    Returns
    -------
    Written
        ``result`` the list of :class:`~gtawid.core.experiment.Experiment` (outputs
        depression, width, back_width); ``files`` the store.
    """
    from gtawid.io.physics_params import load_physics
    from gtawid.sim.physics import simulate_physics as run

    check_store_target(Path(out), force, append)
    paper = paper or load_paper()
    physics = load_physics(params)
    inputs = _excitation_inputs(excitation, paper, strict)
    exps = run(inputs, seed=seed, conditions=conditions, disturbances=disturbances,
               params=physics, noise=noise, paper=paper)
    return Written(exps, (str(write_experiments(out, exps, force=force, append=append,
                                                lock_timeout=lock_timeout)),))


def physics_study(store: PathLike, models: PathLike, *, out: PathLike | None = None,
                  plot: PathLike | None = None, params: PathLike | None = None,
                  force: bool = False, paper: Paper | None = None) -> Written:
    """Set physics-plant welds and the models fitted on them beside the paper
    (:func:`gtawid.studies.physics.physics_study`); write the Markdown to ``out`` and
    the figure (:func:`gtawid.report.physics_figures.plot_physics`) to ``plot``.

    Returns
    -------
    Written
        ``result`` the :class:`~gtawid.studies.physics.PhysicsStudy`; ``files`` what was
        written.
    """
    from gtawid.io.physics_params import load_physics
    from gtawid.studies.physics import physics_study as study

    for path in (out, plot):
        if path is not None:
            check_writable(path, force)
    if plot is not None:
        check_plot_path(plot)
    physics = load_physics(params)
    result = study(read_experiments(store), ModelSet.load(models), physics,
                   paper or load_paper())
    files = []
    if out is not None:
        files.append(str(write_text(out, result.to_markdown(), force)))
    if plot is not None:
        from gtawid.report.physics_figures import plot_physics

        files.append(str(plot_physics(physics, plot, force)))
    return Written(result, tuple(files))

def online(store: PathLike, models: PathLike, out: PathLike, *, model: str = "general",
           settings: "OnlineSettings | None" = None,
           experiments: Sequence[str] | None = None, plot: PathLike | None = None,
           report: PathLike | None = None, seeds: int = 0, force: bool = False,
           paper: Paper | None = None) -> Written:
    """Identify the real-time model of Eq. 10 on-line along every weld of ``store``
    (:func:`gtawid.online.summary.identify_online`) and write ``online.h5``; with
    ``plot`` Figs. 8 and 9 into that folder, with ``report`` the Markdown summary (and,
    with ``seeds`` > 0, the simulated study of :mod:`gtawid.studies.online`).

    Returns
    -------
    Written
        ``result`` the :class:`~gtawid.online.summary.OnlineResult`; ``files`` what was
        written.
    """
    from gtawid.online.realtime import OnlineSettings
    from gtawid.online.summary import identify_online
    from gtawid.studies.online import online_markdown

    settings = settings or OnlineSettings()
    figures = []
    if plot is not None:
        from gtawid.report.online_plots import FIG8, FIG9

        check_plot_path(Path(plot) / FIG8)
        figures = [Path(plot) / FIG8, Path(plot) / FIG9]
    for path in [out, report, *figures]:
        if path is not None:
            check_writable(path, force)
    chosen = _model(models, model)
    exps = read_experiments(store, experiments)
    result = identify_online(exps, chosen.models[model], chosen.operating_point, settings,
                             model_name=model)
    files = [str(_write_online(result, out, {"store": str(store), "models": str(models)},
                               force))]
    if figures:
        from gtawid.report.online_plots import plot_estimates, plot_predictions

        Path(plot).mkdir(parents=True, exist_ok=True)
        files.append(str(plot_estimates(result.runs, figures[0], force)))
        files.append(str(plot_predictions(result.runs, figures[1], 1, force)))
    if report is not None:
        files.append(str(write_text(report, online_markdown(result, seeds,
                                                            paper or load_paper()), force)))
    return Written(result, tuple(files))


ONLINE_FORMAT = "gtawid.online/1"
"""The ``format`` attribute of ``online.h5``."""


def _write_online(result, out: PathLike, sources: dict, force: bool) -> Path:
    """``online.h5`` (schema in README): one group per experiment, datasets per output."""
    from gtawid.io.series import SeriesGroup, write_series

    groups = {}
    for name, run in result.runs.items():
        data = {"t": run.t}
        for i, (o, tr) in enumerate(run.tracks.items()):
            data.update({f"{o}.y": run.outputs[i], f"{o}.params": tr.params,
                         f"{o}.bse": tr.bse, f"{o}.predictions": tr.predictions,
                         f"{o}.errors": tr.errors})
        attrs = {"method": run.method, "noise_sigma": dict(run.noise_sigma),
                 "param_names": {o: list(tr.param_names) for o, tr in run.tracks.items()},
                 "exact": {o: tr.exact for o, tr in run.tracks.items()}}
        groups[name] = SeriesGroup(name, data, attrs)
    attrs = {"settings": result.settings.to_dict(), "model": result.model_name, **sources}
    return write_series(out, ONLINE_FORMAT, groups, attrs, force=force)


def _model(models: PathLike, name: str) -> ModelSet:
    """The models file, checked to hold model ``name``."""
    from gtawid.errors import OnlineError

    ms = ModelSet.load(models)
    if name not in ms.models:
        raise OnlineError(f"--model: {models} has no model {name!r}; it has "
                          f"{', '.join(ms.models)}")
    return ms


def follow_online(lines, models: PathLike, *, model: str = "general",
                  settings: "OnlineSettings | None" = None, source: str = "<stdin>",
                  experiment: str | None = None):
    """Live use: feed the lines of a growing CSV log to the real-time model, one sample at
    a time (:func:`gtawid.online.follow.follow`); yields a
    :class:`~gtawid.online.follow.FollowStep` per sample as its line arrives. The prior
    offset is ``experiment``'s in the model (a log's file stem), else the mean offset."""
    from gtawid.online.follow import follow
    from gtawid.online.realtime import OnlineSettings, OnlineStream

    ms = _model(models, model)
    settings = settings or OnlineSettings()
    stream = OnlineStream(ms.models[model], ms.operating_point, settings.estimator,
                          settings, experiment)
    return follow(lines, stream, source)
