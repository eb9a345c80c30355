"""Tests of gtawid.report.plots: the analysis and excitation figures, written once (refused
without --force) and their format checked before anything is drawn.

Oracles: the PNG signature of each file, the file names, the files' modification times
unchanged after a refusal.
"""

from __future__ import annotations


import pytest

from gtawid.io.store import write_experiments
from gtawid.report.plots import write_analysis_figures
from gtawid.workflows import analyze
from gtawid.errors import GtawidError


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
