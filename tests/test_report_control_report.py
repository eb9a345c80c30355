"""Tests of gtawid.report.control_report: results/control.md's tables and verdicts mark the
saturated controllers.

Oracle: a ControlTable of constructed runs (helpers.constructed_control_table) whose rows,
marks and counts are known by construction.
"""

from __future__ import annotations

from helpers import constructed_control_table as _constructed


def test_report_marks_the_saturated_controllers_of_a_cell_in_reach():
    """Constructed runs: in (p, near), within reach by b (5 %), a sits at a bound on 30 %
    of its samples and has the least score; in (p, mid) neither exceeds 10 %. The score table lists a in near's row, the best table marks near's
    best, and the wins line counts 1 of 2 cells and 1 of 4 scores. No number changes."""
    from gtawid.report.control_report import control_markdown

    table = _constructed((("near", {"a": 0.3, "b": 0.05}), ("mid", {"a": 0.08, "b": 0.0})))
    sat = table.saturation().set_index(["scenario", "controller"])
    assert sat.saturated.tolist() == [True, False, False, False]
    md = control_markdown(table).splitlines()
    assert "| p | near | 2 | 3 | a |" in md and "| p | mid | 2 | 3 | none |" in md
    assert "| p | near | a | 2 | b | 50 | - | in reach | yes |" in md
    assert "| p | mid | a | 2 | b | 50 | - | in reach | no |" in md
    assert ("Saturated (own share at an input bound above 10 %) among the scored cells: "
            "the best in 1 of 2; 1 of the 4 scored (cell, controller) scores: a on p near "
            "(30 %).") in md
