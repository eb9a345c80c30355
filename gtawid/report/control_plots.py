"""Figures of ``gtawid control``: one closed-loop run (like the paper's Figs. 13-19) and the
six individual plants under two controllers (like Figs. 10 and 11).

matplotlib's Agg canvas only (no display, no global backend change); the format follows
the file suffix. One panel per output and per input of the run's process, labelled
``symbol (unit)`` (the paper's: h, b, i, l).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from gtawid.control.closed_loop import ClosedLoopRun, uncontrolled_row
from gtawid.io.files import atomic_output
from gtawid.report.plots import check_plot_path

PANEL_HEIGHT = 1.875
"""Height (in) of one panel of :func:`plot_run` (four for the paper: 7.5 in)."""


def figure(rows: int, cols: int, size: tuple[float, float]):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.subplots(rows, cols, sharex=True, squeeze=False)


def save_figure(fig, path: str | os.PathLike, force: bool) -> Path:
    fmt = check_plot_path(path)
    with atomic_output(path, force, mode=None) as tmp:
        fig.savefig(tmp, format=fmt, dpi=110)
    return Path(path)


def plot_run(run: ClosedLoopRun, path: str | os.PathLike, force: bool = False) -> Path:
    """Outputs against their setpoints and the inputs against the permitted range.

    The open-loop range (before the first measurement) is shaded; scenario events are
    dotted vertical lines.
    """
    outputs, inputs = run.output_names, run.input_names
    n_out = len(outputs)
    rows = n_out + len(inputs)
    fig, ax = figure(rows, 1, (7.0, PANEL_HEIGHT * rows))
    t0 = run.t[min(run.close, run.t.size - 1)]
    for k, name in enumerate(outputs):
        label = run.label(name)
        a = ax[k, 0]
        a.plot(run.t, run.outputs[k], color="0.6", lw=0.8, label="measured")
        if run.clean is not None:
            a.plot(run.t, np.where(np.isfinite(run.outputs[k]), run.clean[k], np.nan),
                   color="k", lw=1.2, label="noise-free")
        a.axhline(run.setpoint[k], color="tab:red", ls="--", lw=0.9, label="setpoint")
        a.set_ylabel(label)
    row = uncontrolled_row(run.measured, n_out, "back_width")
    if row is not None and "width" in outputs:
        bb = run.outputs[row]
        if np.isfinite(bb).any():
            ax[outputs.index("width"), 0].plot(run.t, bb, color="tab:blue", lw=0.9,
                                               label="back width")
    ax[0, 0].legend(loc="lower right", fontsize=7, ncol=3)
    rng = run.attrs.get("permitted_range", {})
    for k, name in enumerate(inputs):
        label = run.label(name)
        a = ax[n_out + k, 0]
        a.step(run.t, run.inputs[k], where="post", color="k", lw=1.0)
        for bound in rng.get(name, ()):
            a.axhline(bound, color="0.5", ls="--", lw=0.8)
        a.set_ylabel(label)
    for a in ax[:, 0]:
        a.axvspan(run.t[0], t0, color="0.92", lw=0)
        for ev in run.events:
            a.axvline(ev, color="tab:blue", ls=":", lw=0.9)
    ax[-1, 0].set_xlabel("t (s)")
    sc = run.attrs.get("scenario", {})
    ax[0, 0].set_title(f"{run.attrs.get('controller', '')} on {run.attrs.get('plant', '')}, "
                       f"scenario {sc.get('name', '')} (seed {run.attrs.get('seed', '')})",
                       fontsize=9)
    return save_figure(fig, path, force)


def plot_plants(runs: Mapping[str, Sequence[ClosedLoopRun]], path: str | os.PathLike,
                force: bool = False) -> Path:
    """h and b (every output) of every plant (rows) under each controller (columns: the
    mapping's keys), noise-free outputs where the plant gives them, with the setpoints
    dashed."""
    names = list(runs)
    first = next(iter(runs.values()))
    n_plants = len(first)
    outputs = first[0].output_names
    fig, ax = figure(len(outputs), len(names), (4.0 * len(names), 2.75 * len(outputs)))
    for j, ctrl in enumerate(names):
        for r in runs[ctrl]:
            for k, label in enumerate(r.label(o) for o in outputs):
                y = r.clean[k] if r.clean is not None else r.outputs[k]
                y = np.where(np.isfinite(r.outputs[k]), y, np.nan)
                ax[k, j].plot(r.t, y, lw=0.9, label=r.attrs.get("plant", ""))
                ax[k, j].axhline(r.setpoint[k], color="k", ls="--", lw=0.6)
                ax[k, j].set_ylabel(label)
        ax[0, j].set_title(f"{ctrl} ({n_plants} plants)", fontsize=9)
        ax[-1, j].set_xlabel("t (s)")
    ax[0, 0].legend(fontsize=6, ncol=2)
    return save_figure(fig, path, force)
