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

import pandas as pd

from gtawid.sim.excitation import Excitation, ExcitationSpec, check_plot_path, design_excitation, \
    plot_excitation
from gtawid.errors import GtawidError
from gtawid.io.files import check_writable, write_text
from gtawid.ident.identify import Identification, Settings, identify
from gtawid.core.model import ModelSet
from gtawid.io.paper import Paper, load_paper
from gtawid.sim.ma_plant import read_excitation, simulate_experiments
from gtawid.report.reproduction import ReproductionReport, reproduction_report
from gtawid.io.store import Experiment, check_store_target, read_experiments, write_experiments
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
           paper: Paper | None = None, **spec) -> Written:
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
        store = write_experiments(out, [exc.to_experiment(name)], force=force, append=append)
        files.append(f"experiment {name!r} to {store}")
    if csv is not None:
        files.append(str(write_text(csv, exc.to_csv(), force)))
    if plot is not None:
        files.append(str(plot_excitation(exc, plot, force)))
    if xcorr is not None:
        table = pd.DataFrame({"lag": exc.lags.astype(int), "xcorr": exc.xcorr})
        files.append(str(write_text(xcorr, render(table, "csv"), force)))
    return Written(exc, tuple(files))


def simulate(out: PathLike, *, excitation: PathLike | None = None, seed: int = 0,
             experiments: Sequence[str] | None = None, plant: str = "individual",
             seam: bool = True, noise: bool = True, append: bool = False,
             force: bool = False, paper: Paper | None = None) -> Written:
    """Emulate the paper's experiments (:func:`gtawid.sim.ma_plant.simulate_experiments`) into a
    store; the excitation is read from ``excitation`` (a store or CSV) or designed.

    Returns
    -------
    Written
        ``result`` the list of :class:`~gtawid.core.experiment.Experiment`; ``files`` the store.
    """
    check_store_target(Path(out), force, append)
    paper = paper or load_paper()
    inputs = None if excitation is None else read_excitation(excitation, paper)
    exps: list[Experiment] = simulate_experiments(paper, inputs, seed=seed,
                                                  experiments=experiments, plant=plant,
                                                  seam=seam, noise=noise)
    return Written(exps, (str(write_experiments(out, exps, force=force, append=append)),))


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



def _control_models(models: PathLike | None, paper: Paper):
    from gtawid.control.study import Models

    if models is None:
        return Models.from_paper(paper)
    return Models.from_set(ModelSet.load(models), str(models))


def control(*, plant: str = "individual:3", scenario: str = "none",
            controller: str = "adaptive-decoupling", models: PathLike | None = None,
            out: PathLike | None = None, seed: int = 0, plot: PathLike | None = None,
            settings=None, setpoint=None, noise: bool = True, all_runs: bool = False,
            plants: Sequence[str] | None = None, scenarios: Sequence[str] | None = None,
            controllers: Sequence[str] | None = None, seeds: int = 10,
            report: PathLike | None = None, command: str = "", jobs: int = 1,
            paper_set: bool = False, force: bool = False,
            paper: Paper | None = None) -> Written:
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

    Returns
    -------
    Written
        ``result`` the :class:`~gtawid.control.closed_loop.ClosedLoopRun` or the
        :class:`~gtawid.control.study.ControlTable`; ``files`` what was written.
    """
    from gtawid.control.controllers import CONTROLLERS, Settings
    from gtawid.control.study import control_run, paper_cells, physics_available, run_table

    settings = settings or Settings()
    for path in (out, report):
        if path is not None:
            check_writable(path, force)
    plot_dir = None if plot is None else Path(plot)
    if plot_dir is not None:
        if plot_dir.exists() and not plot_dir.is_dir():
            raise GtawidError(f"--plot {plot_dir}: not a directory")
        check_plot_path(plot_dir / "x.png")
    paper = paper or load_paper()
    mods = _control_models(models, paper)
    files: list[str] = []
    if not all_runs:
        run = control_run(plant, scenario, controller, paper=paper, models=mods,
                          settings=settings, seed=seed, setpoint=setpoint, noise=noise)
        if out is not None:
            files.append(str(write_run(out, run, force)))
        if plot_dir is not None:
            from gtawid.report.control_plots import plot_run

            plot_dir.mkdir(parents=True, exist_ok=True)
            files.append(str(plot_run(run, plot_dir / "run.png", force)))
        return Written(run, tuple(files))
    table = run_table(paper=paper, models=mods, plants=plants, scenarios=scenarios,
                      controllers=controllers or CONTROLLERS, seeds=seeds, seed=seed,
                      settings=settings, jobs=jobs,
                      cells=paper_cells(mods, plant, scenarios) if paper_set else None)
    figures: list[str] = []
    if plot_dir is not None:
        from gtawid.report.control_plots import plot_plants, plot_run

        plot_dir.mkdir(parents=True, exist_ok=True)
        ind = [p for p in dict.fromkeys(table.runs["plant"]) if p.startswith("individual:")]
        if ind:
            pair = {c: [control_run(p, "none", c, paper=paper, models=mods,
                                    settings=settings, seed=seed) for p in ind]
                    for c in ("adaptive-decoupling", "full-rls")}
            figures.append(str(plot_plants(pair, plot_dir / "fig10_11_plants.png", force)))
        fig_plant = plant if paper_set else ("physics" if physics_available() else "general")
        for sc in dict.fromkeys(table.runs["scenario"]):
            run = control_run(fig_plant, sc, "adaptive-decoupling", paper=paper,
                              models=mods, settings=settings, seed=seed)
            figures.append(str(plot_run(run, plot_dir / f"scenario_{sc}.png", force)))
    if report is not None:
        from gtawid.report.control_report import control_markdown

        files.append(str(write_text(report, control_markdown(
            table, command=command, figures=tuple(figures)), force)))
    return Written(table, tuple(files + figures))


def write_run(path: PathLike, run, force: bool = False) -> Path:
    """Write one closed-loop run as a series file (``gtawid.control/1``): group ``run``
    with ``t`` (s), ``setpoint``, ``outputs`` (depression, width, back_width), ``inputs``
    (current, arc_length), ``clean`` (noise-free outputs, MA plants) and
    ``estimate_<name>`` arrays; attributes ``metrics``, ``close``, ``events`` and the
    run's settings (plant, scenario, controller, seed, horizons, ...)."""
    from gtawid.io.series import SeriesGroup, write_series

    data = {"t": run.t, "setpoint": run.setpoint, "outputs": run.outputs,
            "inputs": run.inputs}
    if run.clean is not None:
        data["clean"] = run.clean
    data.update({f"estimate_{k}": v for k, v in run.estimates.items()})
    metrics = {k: (None if isinstance(v, float) and v != v else v)
               for k, v in run.metrics.items()}          # NaN (never) as null
    attrs = dict(run.attrs, metrics=metrics, close=run.close, events=list(run.events),
                 outputs=["depression", "width", "back_width"],
                 inputs=["current", "arc_length"])
    return write_series(path, "gtawid.control/1", {"run": SeriesGroup("run", data, attrs)},
                        {"command": "control"}, force=force)


def simulate_physics(out: PathLike, *, excitation: PathLike | None = None, seed: int = 0,
                     conditions: Sequence[str] | None = None,
                     disturbances: dict[str, float] | None = None,
                     params: PathLike | None = None, noise: bool = True,
                     append: bool = False, force: bool = False,
                     paper: Paper | None = None) -> Written:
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
    inputs = None if excitation is None else read_excitation(excitation, paper)
    exps = run(inputs, seed=seed, conditions=conditions, disturbances=disturbances,
               params=physics, noise=noise, paper=paper)
    return Written(exps, (str(write_experiments(out, exps, force=force, append=append)),))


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
