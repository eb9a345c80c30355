"""Tests of gtawid.report.penetration: the penetration report's claims and its saturated rows.

Oracles: hand-built runs and a small study whose metrics are drawn by hand (helpers): the
claim each design allows, the rows marked and counted.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from gtawid.control.penetration import BackWidthModel
from gtawid.studies.penetration import comparisons, load_design
from helpers import bb_data as _xy, penetration_runs as _fake_runs
from helpers import small_penetration_study as _small_study


def test_report_says_which_comparisons_a_design_leaves_out():
    """A design without the back-width controllers says so in the verdict, not "not run"
    beside numbers; the claims it ran are reported."""
    from dataclasses import replace

    from gtawid.report.penetration import _claim

    runs = _fake_runs()
    study = SimpleNamespace(design=replace(load_design(), controllers=(
        "open-loop", "fixed", "adaptive-decoupling", "full-rls")), comparisons=comparisons(runs))
    assert _claim(study, "back-width", "adaptive-decoupling", ["none", "gap"]) \
        == "not in this design (back-width not run)"
    assert _claim(study, "adaptive-decoupling", "fixed", ["gap"]).startswith(
        "bb RMS: adaptive-decoupling better in 1, worse in 0")


def test_report_marks_saturated_rows_and_counts_them(monkeypatch):
    """fixed sits at a bound on 30 % of the gap ramp's samples in the small study: its row
    of the bb table is marked, the verdict counts 1 of 15 scored rows, and the winner
    table is in the report."""
    from gtawid.report.penetration import penetration_markdown

    runs, study = _small_study(monkeypatch)
    runs = runs.assign(bb_within=0.5, bb_full=1.0, bb_mean_mm=6.0, rms_h=1.0, rms_b=2.0)
    X, y = _xy()
    model = BackWidthModel.fit(X, y, smooth=5).with_heldout(
        [SimpleNamespace(outputs=np.vstack([X[:, 1], X[:, 2], y]))])
    from dataclasses import replace

    study = replace(study, runs=runs, model=model)
    md = penetration_markdown(study)
    rows = [line for line in md.splitlines() if line.startswith("| gap-ramp | fixed |")]
    assert len(rows) == 1 and rows[0].endswith("| 0.3 | in reach | yes |")
    assert sum(line.endswith("| in reach | yes |") for line in md.splitlines()) == 1
    assert ("1 of the 15 scored rows (cell, controller), in 1 of 3 cells: gap-ramp "
            "(fixed 30 %)") in md
    assert "## Which controller wins where" in md
    assert "bb RMS, least mean in 2 cells: " in md
