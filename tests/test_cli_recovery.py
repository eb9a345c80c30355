"""CLI tests of ``gtawid recovery`` (CliRunner).

Oracle: :func:`gtawid.studies.recovery.recovery_benchmark` run directly with the same seeds and
grid; the command must print its table and write its Markdown (one seed: ~3 s each).
"""

from __future__ import annotations

import pytest
from helpers import assert_user_error, run

from gtawid.io.paper import load_paper
from gtawid.studies.recovery import BENCH_CRITERIA, recovery_benchmark
from gtawid.ident.search import Grid
from gtawid.report.tables import render


@pytest.fixture(scope="module")
def library_result():
    return recovery_benchmark(load_paper(), range(1), grid=Grid(25, 15),
                              criteria=BENCH_CRITERIA, alpha=0.05)


def test_one_seed_prints_the_table_and_writes_the_report(tmp_path, library_result):
    out = tmp_path / "r.md"
    r = run("recovery", "--seeds", 1, "--max-delay", 25, "--max-order", 15, "--out", out)
    assert r.exit_code == 0, r.output
    assert r.stdout == (render(library_result.to_frame(), "text")
                        + f"best: {library_result.best()}\n")
    assert out.read_text() == library_result.to_markdown()
    assert len(library_result.to_frame()) == 2 * len(BENCH_CRITERIA)   # gbn, multilevel


def test_existing_out_needs_force_and_is_checked_first(tmp_path, monkeypatch):
    out = tmp_path / "r.md"
    out.write_text("mine")
    monkeypatch.setattr("gtawid.cli.recovery.recovery_benchmark",
                        lambda *a, **k: pytest.fail("ran the benchmark before the check"))
    assert_user_error(run("recovery", "--seeds", 1, "--out", out), "r.md exists", "--force")
    assert out.read_text() == "mine"


@pytest.mark.parametrize("args, fragment", [
    (["--seeds", "0"], "Invalid value for '--seeds'"),
    (["--seeds", "x"], "Invalid value for '--seeds'"),
    (["--max-order", "1.5"], "Invalid value for '--max-order'"),
])
def test_bad_values_are_usage_errors(tmp_path, args, fragment):
    r = run("recovery", *args, "--out", tmp_path / "r.md")
    assert r.exit_code == 2
    assert fragment in r.stderr and "Traceback" not in r.output
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args, fragment", [
    (["--max-delay", "-1"], "max_delay must be an int >= 0, got -1"),
    (["--max-order", "0"], "max_order must be an int >= 1, got 0"),
    (["--alpha", "2"], "alpha must be a number in (0, 1), got 2.0"),
])
def test_bad_grid_is_a_one_line_error(tmp_path, args, fragment):
    assert_user_error(run("recovery", "--seeds", 1, *args, "--out", tmp_path / "r.md"),
                      fragment)
    assert list(tmp_path.iterdir()) == []
