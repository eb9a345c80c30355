"""Figures of the on-line identification: the paper's Fig. 8 and Fig. 9.

- :func:`plot_estimates` (Fig. 8): the real-time model's estimates along the seam,
  ``b10, lambda1`` (depression) and ``b20, lambda2`` (width), one curve per condition.
- :func:`plot_predictions` (Fig. 9): the outputs predicted ``m`` samples ahead with the
  estimates of the moment, against the measured ones, one panel per condition and output.

Both draw every output of the runs (any number); the units of the labels are the
process's (default the paper's).

Matplotlib's Agg canvas is used (no display, no global backend change); figures are
written atomically and never overwrite a file without ``force``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from gtawid.io.files import atomic_output, check_writable
from gtawid.core.experiment import WELD_UNITS as UNITS
from gtawid.online.realtime import OnlineRun

FIG8 = "fig8_online_estimates.png"
FIG9 = "fig9_online_predictions.png"


def _figure(size, grid: tuple[int, int], left: float = 0.75, wgap: float = 0.85):
    """A figure of ``size`` (in) with a fixed layout for a ``grid`` (rows, columns) of
    panels: margins and gaps in inches (the y labels take ``left`` and ``wgap``, the
    title the top, the x labels the bottom), so that the panels keep their place for
    any number of rows. Matplotlib's constrained layout would measure every tick label
    for it, a second of CPU for these two figures; their labels are known in advance."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size)
    FigureCanvasAgg(fig)
    width, height = size
    rows, cols = grid
    right, top, bottom, hgap = 0.1, 0.4, 0.5, 0.2
    panel_w = (width - left - right - (cols - 1) * wgap) / cols
    panel_h = (height - top - bottom - (rows - 1) * hgap) / rows
    fig.subplots_adjust(left=left / width, right=1 - right / width, bottom=bottom / height,
                        top=1 - top / height, wspace=wgap / panel_w, hspace=hgap / panel_h)
    return fig


def _save(fig, path: Path, force: bool) -> Path:
    with atomic_output(path, force, mode=None) as tmp:
        fig.savefig(tmp, format="png", dpi=100, metadata={"Software": None})
    return path


def plot_estimates(runs: Mapping[str, OnlineRun], path: str | os.PathLike,
                   force: bool = False, units: Mapping[str, str] | None = None) -> Path:
    """Fig. 8: each output's first two parameters (b0, lambda) against time, per weld.

    Parameters
    ----------
    runs : mapping of str to OnlineRun
        Per experiment (from :class:`gtawid.online.summary.OnlineResult`).
    path : path-like
        The PNG to write.
    force : bool
        Replace an existing file.
    units : mapping of str to str, optional
        The unit of each output (the process's, :attr:`gtawid.core.process.Process.units`);
        default the paper's.
    """
    p = check_writable(path, force)
    first = next(iter(runs.values()))
    outputs = list(first.tracks)
    fig = _figure((9.0, 2.6 * len(outputs)), (len(outputs), 2))
    axes = np.atleast_2d(fig.subplots(len(outputs), 2, sharex=True))
    for i, o in enumerate(outputs):
        names = first.tracks[o].param_names
        for j in range(2):
            ax = axes[i, j]
            for name, run in runs.items():
                ax.plot(run.t, run.tracks[o].params[:, j], lw=1.0, label=name)
            unit = (units or UNITS).get(o, "") if j == 0 else "-"
            ax.set_ylabel(f"{o}: {names[j]} ({unit})")
        axes[i, 1].axhline(1.0, color="0.5", ls=":", lw=0.8)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    axes[0, 0].legend(title="experiment", fontsize=7, ncol=3)
    fig.suptitle(f"On-line estimates of the real-time model ({first.method})", y=0.99,
                 va="top")
    return _save(fig, p, force)


def plot_predictions(runs: Mapping[str, OnlineRun], path: str | os.PathLike,
                     horizon: int = 1, force: bool = False,
                     units: Mapping[str, str] | None = None) -> Path:
    """Fig. 9: the outputs predicted ``horizon`` samples ahead against the measured ones.

    The prediction of ``y(k+m)`` made at sample k is drawn at ``t(k+m)``; ``units`` as
    for :func:`plot_estimates`.
    """
    p = check_writable(path, force)
    first = next(iter(runs.values()))
    outputs = list(first.tracks)
    fig = _figure((4.2 * len(outputs), 1.9 * len(runs)), (len(runs), len(outputs)),
                  left=0.7, wgap=0.75)
    axes = np.atleast_2d(fig.subplots(len(runs), len(outputs), sharex=True, squeeze=False))
    m = int(horizon)
    for i, (name, run) in enumerate(runs.items()):
        for j, o in enumerate(outputs):
            ax = axes[i, j]
            ax.plot(run.t, run.outputs[j], color="k", lw=0.9, label="measured")
            pred = run.tracks[o].predictions[:, m - 1]
            ax.plot(run.t[m:], pred[:-m], color="tab:red", lw=0.9,
                    label=f"predicted {m} ahead")
            ax.set_ylabel(f"{name}: {o}\n({(units or UNITS).get(o, '')})", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"Outputs predicted with the on-line identified model ({first.method})",
                 y=0.995, va="top")
    return _save(fig, p, force)
