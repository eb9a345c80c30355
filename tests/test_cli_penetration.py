"""``gtawid penetration``: its options reach the study, the report is printed or written,
and bad options or existing files are refused in one line before any closed-loop run.

Oracles: the options given, against what the library call receives (recorded by a
stand-in for gtawid.workflows.penetration); the --help's contract (seeds >= 2, jobs >= 1,
no overwrite without --force) against a study that fails the test if it is started;
the bytes of the files already there, unchanged.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from helpers import assert_user_error, run

from gtawid import workflows

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def no_study(monkeypatch):
    import gtawid.studies.penetration as study

    def fail(**kw):
        raise AssertionError("the study was started before the options were checked")

    monkeypatch.setattr(study, "penetration_study", fail)


@pytest.fixture
def calls(monkeypatch) -> list[dict]:
    """The keyword arguments of every call of workflows.penetration, which returns a
    one-line report and the files it names as written."""
    seen = []

    def fake(**kw):
        seen.append(kw)
        files = tuple(str(p) for p in (kw["out"], kw["plot"]) if p is not None)
        return workflows.Written(None, files, text="# Holding bb\n")

    monkeypatch.setattr(workflows, "penetration", fake)
    return seen


def test_the_options_reach_the_study_and_the_report_is_printed(calls):
    r = run("penetration", "--full", "--seeds", "4", "--jobs", "3",
            "--design", ROOT / "experiments" / "penetration.toml")
    assert r.exit_code == 0, r.output
    assert r.stdout.rstrip("\n") == "# Holding bb" and r.stderr == ""
    (kw,) = calls
    assert {k: kw[k] for k in ("out", "plot", "full", "seeds", "jobs", "force")} == {
        "out": None, "plot": None, "full": True, "seeds": 4, "jobs": 3, "force": False}
    assert kw["design"] == str(ROOT / "experiments" / "penetration.toml")
    assert kw["command"].startswith("gtawid ")


def test_a_written_report_is_not_printed_and_each_file_is_a_status_line(tmp_path, calls):
    out, plot = tmp_path / "p.md", tmp_path / "figs"
    r = run("penetration", "--out", out, "--plot", plot, "--force")
    assert r.exit_code == 0, r.output
    assert r.stdout == ""
    assert r.stderr.splitlines() == [f"wrote {out}", f"wrote {plot}"]
    assert calls[0]["force"] is True and calls[0]["seeds"] is None     # the design's
    assert run("-q", "penetration", "--out", out, "--force").stderr == ""


@pytest.mark.parametrize("args, fragment", [
    (("--seeds", "1"), "seeds must be >= 2 (paired tests), got 1"),
    (("--design", "{tmp}/none.toml"), "none.toml: no such file"),
])
def test_bad_options_are_one_line_before_any_run(tmp_path, no_study, args, fragment):
    argv = [str(a).format(tmp=tmp_path) for a in args]
    assert_user_error(run("penetration", *argv), fragment)


def test_jobs_below_one_is_a_usage_error(no_study):
    r = run("penetration", "--jobs", "0")
    assert r.exit_code == 2 and "--jobs" in r.stderr and "Traceback" not in r.output


def test_existing_files_are_kept_without_force(tmp_path, no_study):
    out = tmp_path / "p.md"
    out.write_text("keep")
    assert_user_error(run("penetration", "--out", out), str(out), "--force")
    assert out.read_text() == "keep"
    figs = tmp_path / "figs"
    figs.mkdir()
    (figs / "bb_model.json").write_text("keep")
    assert_user_error(run("penetration", "--plot", figs), "bb_model.json", "--force")
    assert sorted(p.name for p in figs.iterdir()) == ["bb_model.json"]
    assert (figs / "bb_model.json").read_text() == "keep"
