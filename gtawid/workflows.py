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

import numpy as np

from gtawid.analysis.arx import HORIZONS
from gtawid.analysis.dynamics import AnalysisReport, analyze_models
from gtawid.analysis.rga import (RGAResult, RGATable, check_seed, input_half_ranges,
                                 rga_of_models, rga_of_phi, select_models)
from gtawid.analysis.uncertainty import check_level
from gtawid.core.experiment import Experiment
from gtawid.core.model import GENERAL
from gtawid.errors import AnalysisError, GtawidError, PlantError
from gtawid.ident.identify import Identification, Settings, identify, training_split
from gtawid.io.files import check_writable, write_text
from gtawid.io.logs import read_csv
from gtawid.io.models import load_models, read_models
from gtawid.io.paper import Paper, load_paper
from gtawid.io.store import check_store_target, read_experiments, write_experiments
from gtawid.report.plots import check_plot_path, plot_excitation
from gtawid.report.reproduction import ReproductionReport, reproduction_report
from gtawid.report.tables import render
from gtawid.sim.excitation import Excitation, ExcitationSpec, design_excitation
from gtawid.sim.ma_plant import excitation_inputs, simulate_experiments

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


def read_excitation(path: PathLike, paper: Paper) -> np.ndarray:
    """The inputs (2, n) of an excitation file: a store or a CSV (suffix ``.csv``).

    From a store, the experiment named ``"excitation"`` or else the first; a CSV is read
    by :func:`gtawid.io.logs.read_csv`. Its period must be ``paper.period``
    (:func:`gtawid.sim.ma_plant.excitation_inputs`).
    """
    p = Path(path)
    if p.suffix.lower() == ".csv":
        e = read_csv(p, operating_point=paper.operating_point, inputs_only=True)
    else:
        found = read_experiments(p)
        if not found:
            raise PlantError(f"{p}: the store holds no experiment to take inputs from")
        e = next((x for x in found if x.name == "excitation"), found[0])
    return excitation_inputs(e, paper, str(p))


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
    rep: ReproductionReport = reproduction_report(load_models(models), paper or load_paper())
    files = rep.write(out_dir, force) if out_dir is not None else []
    return Written(rep, tuple(str(p) for p in files))


def run_rga(models: PathLike | None = None, *, model: str = GENERAL,
            phi: str | None = None, level: float = 0.95, bootstrap: int = 0,
            seed: int = 0, store: PathLike | None = None, paper: Paper | None = None
            ) -> RGAResult | RGATable:
    """The ``gtawid rga`` computation: gains, relative gains, pairing and intervals.

    Parameters
    ----------
    models : path-like, optional
        A ``models.json`` (``gtawid.models/1``); not needed with ``phi``.
    model : str
        ``"general"``, an experiment's name, or ``"all"`` (one row per model).
    phi : str, optional
        A static gain matrix ``"a,b;c,d"`` (rows: depression, width; columns: current,
        arc_length) instead of a models file.
    level : float
        Confidence level of the intervals, default 0.95.
    bootstrap : int
        Residual-bootstrap replicates (0: none); needs ``store``.
    seed : int
        Seed (>= 0) of the bootstrap (:func:`gtawid.analysis.rga.rga_of_models`).
    store : path-like, optional
        The HDF5 store the models were fitted on. When the models file records
        ``settings.validate = f`` (``gtawid fit --validate``), the refit uses the same
        training part: each experiment's first ``round(n * (1 - f))`` samples.
    paper : Paper, optional
        The input ranges of the normalized gains; default :func:`load_paper`.

    Returns
    -------
    RGAResult, or RGATable for ``model="all"``.

    Examples
    --------
    >>> run_rga(phi="0.0984,-0.3845;0.4060,4.17").rga.round(2).tolist()
    [[0.72, 0.28], [0.28, 0.72]]
    """
    level = check_level(level)
    check_seed(seed)
    scale = input_half_ranges(paper or load_paper())
    if phi is not None and models is not None:
        raise AnalysisError(f"give a models file ({models}) or --phi, not both")
    if phi is not None:
        if bootstrap:
            raise AnalysisError("--bootstrap needs a models file and --store, not --phi")
        return rga_of_phi(phi, scale, level)
    if models is None:
        raise AnalysisError("give a models file (MODELS.json) or --phi")
    mfile = read_models(models)
    select_models(mfile.models, model)
    if bootstrap and store is None:
        raise AnalysisError("--bootstrap needs --store STORE.h5 with the data the models "
                            "were fitted on")
    experiments = ([training_split(e, mfile.validate)[0] for e in read_experiments(store)]
                   if bootstrap else [])
    return rga_of_models(mfile.models, model, covariances=mfile.covariances,
                         max_lags=mfile.max_lags, experiments=experiments, level=level,
                         bootstrap=bootstrap, seed=seed, input_scale=scale)


def analyze(models: PathLike, *, store: PathLike | None = None, model: str = "all",
            horizons: int = HORIZONS, paper: Paper | None = None) -> AnalysisReport:
    """The ``gtawid analyze`` computation (:func:`gtawid.analysis.dynamics.analyze_models`).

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
    paper : Paper, optional
        Default :func:`load_paper`.
    """
    mfile = read_models(models)
    experiments = read_experiments(store) if store is not None else []
    return analyze_models(mfile.models, paper or load_paper(), model=model,
                          covariances=mfile.covariances, experiments=experiments,
                          horizons=horizons)
