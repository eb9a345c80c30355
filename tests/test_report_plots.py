"""Tests of gtawid.report.plots: the analysis and excitation figures, written once (refused
without --force) and their format checked before anything is drawn.

Oracles: the PNG signature of each file, the file names, the files' modification times
and bytes unchanged after a refusal. The excitation plotted is designed as in
test_sim_excitation.py (its design(), on the paper's limits).
"""

from __future__ import annotations

import sys
from types import SimpleNamespace

import pytest

from gtawid.errors import GtawidError
from gtawid.io.store import write_experiments
from gtawid.report.plots import check_plot_path, plot_excitation, write_analysis_figures
from gtawid.sim.excitation import Excitation, ExcitationSpec, design_excitation
from gtawid.workflows import analyze


# Explicit limits (the paper's Section 4.2 values, written here so the library tests do
# not depend on the TOML).
OP = {"current": 120.0, "arc_length": 3.0}
RANGE = {"current": (105.0, 135.0), "arc_length": (1.0, 5.0)}
LIMITS = SimpleNamespace(operating_point=OP, permitted_range=RANGE)


def design(**kw) -> Excitation:
    return design_excitation(ExcitationSpec(**kw), LIMITS)


def test_analysis_figures_are_written_once(tmp_path):
    """The three figures of a report with a store, then refused without --force; on a
    one-input one-output fit (a panel per channel and output: the 2 x 2 case drew 10; with
    test_report_with_store 2.0 -> 1.2 s of CPU, matplotlib loaded)."""
    from helpers import one_input_welds, run

    store = write_experiments(tmp_path / "s.h5", one_input_welds(tmp_path / "one.toml"))
    models = tmp_path / "m.json"
    assert run("fit", store, "-o", models, "--max-delay", 3, "--max-order", 2).exit_code == 0
    rep = analyze(models, store=store, model="all")
    assert all(m.predictions for m in rep.models.values())
    paths = write_analysis_figures(rep, tmp_path / "fig")
    assert sorted(p.name for p in paths) == ["prediction_error.png", "step_responses.png",
                                             "zeros.png"]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in paths)
    before = [p.stat().st_mtime_ns for p in paths]
    with pytest.raises(GtawidError, match="exists; use --force"):
        write_analysis_figures(rep, tmp_path / "fig")
    assert [p.stat().st_mtime_ns for p in paths] == before


def test_plot_writes_once_and_needs_matplotlib(tmp_path, monkeypatch):
    """An existing file is kept without force and replaced with it: one figure drawn (the
    write to a new path without force is tests/test_cli_excite.py's test_plot_writes_a_png;
    a first figure here only made the file to refuse, 0.35 s of CPU)."""
    exc = design(samples=40)
    path = tmp_path / "f.png"
    path.write_bytes(b"keep")
    with pytest.raises(GtawidError, match="exists; use --force"):
        plot_excitation(exc, path)
    assert path.read_bytes() == b"keep"
    assert plot_excitation(exc, path, force=True) == path
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(GtawidError, match=r"--plot needs matplotlib: pip install 'gtawid\[plot\]'"):
        plot_excitation(exc, tmp_path / "g.png")
    assert not (tmp_path / "g.png").exists()


def test_plot_format_is_checked_before_drawing(tmp_path):
    assert [check_plot_path(f"f.{s}") for s in ("png", "pdf", "svg", "PNG")] == \
        ["png", "pdf", "svg", "png"]
    assert check_plot_path("figure") == "png"          # no suffix: PNG, as savefig
    with pytest.raises(GtawidError, match=r"^--plot a\.txt: format 'txt' is not one "
                                          r"matplotlib can write; expected one of .*png"):
        check_plot_path("a.txt")
    with pytest.raises(GtawidError, match="format 'txt'"):
        plot_excitation(design(samples=40), tmp_path / "a.txt")
    assert list(tmp_path.iterdir()) == []
