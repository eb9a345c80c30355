"""``control --all``: its progress, and the same result whatever ``--jobs``.

Oracles: the table of one process against the table of two (the same rows, the same
bytes of the report), and the progress calls counted against the cells run.
"""

from __future__ import annotations

import pandas as pd

from helpers import run

from gtawid.control.study import Models, control_table
from gtawid.io.paper import load_paper

PAPER = load_paper()
MODELS = Models.from_paper(PAPER)
CELLS = [("individual:1", "none"), ("individual:2", "gas-step"), ("general", "none")]


def test_progress_counts_the_runs_and_jobs_do_not_change_the_table():
    calls = {1: [], 2: []}
    tables = {j: control_table(paper=PAPER, process=PAPER.process,
                               models=MODELS, cells=CELLS, controllers=["pi"],
                               seeds=2, jobs=j, progress=lambda d, t, j=j: calls[j].append((d, t)))
              for j in (1, 2)}
    assert calls[1] == [(2, 6), (4, 6), (6, 6)]
    assert calls[2] == calls[1]              # counted as the cells finish, in any order
    pd.testing.assert_frame_equal(tables[1], tables[2])


def test_jobs_give_the_same_report_bytes(tmp_path):
    args = ("control", "--all", "--plants", "individual:1,general", "--scenarios", "none",
            "--controllers", "pi,fixed", "--seeds", "1", "--format", "md")
    a = run(*args, "--jobs", "1", "--out", tmp_path / "a.md")
    b = run(*args, "--jobs", "2", "--out", tmp_path / "b.md")
    assert a.exit_code == b.exit_code == 0, a.output + b.output
    strip = lambda p: p.read_text().split("\n", 3)[3]     # noqa: E731  (the command line)
    assert strip(tmp_path / "a.md") == strip(tmp_path / "b.md")
