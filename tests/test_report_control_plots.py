"""Tests of gtawid.report.control_plots, the figures of ``gtawid control --plot`` (one run,
like the paper's Figs. 13-19, and the plants under each controller, like Figs. 10-11;
the command is tests/test_cli_control.py's).

Oracles: closed-loop runs constructed here, whose every series is known, against the
lines the figure draws (captured before it is saved); the paper's symbols and units
(h, b, i, l; TRANSCRIPTION.md) for the labels; the PNG's size in pixels worked out from
the figure's inches and 110 dpi; an existing file left as it was without ``force``.
"""

from __future__ import annotations

import numpy as np
import pytest

import gtawid.report.control_plots as cp
from gtawid.control.closed_loop import ClosedLoopRun
from gtawid.errors import GtawidError
from gtawid.io.process import paper_process
from helpers import captured_figures, has_line, png_size

N = 20
T = np.arange(N) * 0.5


def _run(plant: str = "individual:1", shift: float = 0.0) -> ClosedLoopRun:
    k = np.arange(N, dtype=float)
    outputs = np.vstack([10 + 0.1 * k + shift, 150 - k, 120 + 0.5 * k])   # h, b, bb
    inputs = np.vstack([120 + np.sin(k), 3 + 0.1 * np.cos(k)])
    return ClosedLoopRun(t=T, setpoint=np.array([11.0, 148.0]), outputs=outputs,
                         inputs=inputs, clean=None, estimates={}, close=5, events=(4.0,),
                         metrics={}, process=paper_process(),
                         attrs={"permitted_range": {"current": (105.0, 135.0),
                                                    "arc_length": (1.0, 5.0)},
                                "controller": "pi", "plant": plant, "seed": 7,
                                "scenario": {"name": "gas-step"}})


@pytest.fixture
def drawn(monkeypatch):
    """The figures saved, captured as they are handed to save_figure."""
    return captured_figures(monkeypatch, cp, "save_figure")


def test_one_run_draws_each_output_input_setpoint_and_bound(tmp_path, drawn):
    run = _run()
    path = cp.plot_run(run, tmp_path / "run.png")
    (fig,) = drawn
    axes = fig.axes
    assert [a.get_ylabel() for a in axes] == ["h (pixel_y)", "b (pixel_x)", "i (A)", "l (mm)"]
    assert has_line(axes[0], T, run.outputs[0]) and has_line(axes[1], T, run.outputs[1])
    assert has_line(axes[1], T, run.outputs[2])                   # bb on the width panel
    assert has_line(axes[0], [0, 1], [11.0, 11.0]) and has_line(axes[1], [0, 1], [148, 148])
    for a, u, (lo, hi) in zip(axes[2:], run.inputs, [(105, 135), (1, 5)]):
        assert has_line(a, T, u)
        assert has_line(a, [0, 1], [lo, lo]) and has_line(a, [0, 1], [hi, hi])
    for a in axes:
        assert has_line(a, [4.0, 4.0], [0, 1])                    # the event at 4 s
    assert axes[0].get_title() == "pi on individual:1, scenario gas-step (seed 7)"
    assert axes[-1].get_xlabel() == "t (s)"
    assert png_size(path) == (770, 825)          # 7.0 in x 4 panels of 1.875 in, 110 dpi


def test_the_plants_figure_has_a_panel_per_output_and_controller(tmp_path, drawn):
    runs = {c: [_run(f"individual:{p}", shift=p + j) for p in (1, 2, 3)]
            for j, c in enumerate(("pi", "gpc"))}
    path = cp.plot_plants(runs, tmp_path / "plants.png")
    (fig,) = drawn
    axes = np.array(fig.axes).reshape(2, 2)                       # outputs x controllers
    assert [a.get_title() for a in axes[0]] == ["pi (3 plants)", "gpc (3 plants)"]
    for j, c in enumerate(runs):
        for k in range(2):
            for r in runs[c]:
                assert has_line(axes[k, j], T, r.outputs[k])
    assert png_size(path) == (880, 605)          # 2 x 4.0 in by 2 x 2.75 in, 110 dpi


def test_an_existing_figure_is_kept_without_force(tmp_path):
    path = tmp_path / "run.png"
    path.write_bytes(b"keep")
    with pytest.raises(GtawidError, match="exists; use --force"):
        cp.plot_run(_run(), path)
    assert path.read_bytes() == b"keep"
    cp.plot_run(_run(), path, force=True)
    assert png_size(path) == (770, 825)
