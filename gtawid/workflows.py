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


def fit_batch(store: PathLike, out: PathLike, settings: Settings = Settings(), *,
              experiments: Sequence[str] | None = None, executor: str = "processes",
              scheduler: str | None = None, fail_fast: bool = False, force: bool = False,
              progress=None) -> Written:
    """Identify every weld of ``store`` with bounded memory
    (:func:`gtawid.ident.batch.identify_batch`) into a batch results file
    (:mod:`gtawid.io.batch`), written model by model.

    Returns
    -------
    Written
        ``result`` the :class:`~gtawid.ident.batch.BatchResult`; ``files`` the file.
    """
    from gtawid.ident.batch import identify_batch
    from gtawid.io.batch import BatchWriter

    check_writable(out, force)
    with BatchWriter(out, force) as writer:
        result = identify_batch(store, settings, write=writer.add, fail=writer.fail,
                                experiments=experiments, executor=executor,
                                scheduler=scheduler, fail_fast=fail_fast, progress=progress)
        writer.attrs(operating_point=result.operating_point, settings=settings.to_dict(),
                     summary={"welds": result.welds, "fitted": result.fitted,
                              "failed": len(result.failed)})
    return Written(result, (str(out),))


def report(models: PathLike, out_dir: PathLike | None = None, force: bool = False,
           paper: Paper | None = None, names: Sequence[str] | None = None) -> Written:
    """Set a models file beside Table 2 and Eq. 8; write the tables into ``out_dir``.

    ``models`` is a ``models.json`` or a batch results file; ``names`` selects models
    (from a batch file only those are read). Default: all.

    Returns
    -------
    Written
        ``result`` the :class:`~gtawid.report.reproduction.ReproductionReport`; ``files`` what was written.
    """
    from gtawid.io.batch import load_model_set

    rep: ReproductionReport = reproduction_report(load_model_set(models, names),
                                                  paper or load_paper())
    files = rep.write(out_dir, force) if out_dir is not None else []
    return Written(rep, tuple(str(p) for p in files))

