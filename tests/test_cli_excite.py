"""Tests of ``gtawid excite`` through click's CliRunner (library: test_sim_excitation.py)."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner
from helpers import user_error

from gtawid.cli import main
from gtawid.sim.excitation import ExcitationSpec, design_excitation
from gtawid.core.persistence import run_lengths
from gtawid.io.paper import load_paper
from gtawid.io.store import list_experiments, read_experiments


@pytest.fixture
def cwd(tmp_path, monkeypatch):
    """An empty working directory for the command's relative paths."""
    monkeypatch.chdir(tmp_path)
    return tmp_path


def run(*args: str):
    """Invoke ``gtawid excite ARGS`` in the current directory."""
    return CliRunner().invoke(main, ["excite", *args])


def read_csv(path) -> tuple[list[str], np.ndarray]:
    lines = open(path).read().splitlines()
    return lines[0].split(","), np.array([ln.split(",") for ln in lines[1:]], dtype=float)


def files(folder) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_default_prints_the_summary_and_writes_nothing(cwd):
    result = run()
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert lines[0].split()[:4] == ["input", "unit", "kind", "min"]
    assert lines[2].split()[:5] == ["current", "A", "gbn", "105", "135"]
    assert lines[3].split()[:5] == ["arc_length", "mm", "gbn", "1", "5"]
    assert lines[4].startswith("max |xcorr(current, arc_length)| = ")
    assert "bound 0.3" in lines[4] and "lags -20..20" in lines[4]
    assert files(cwd) == []


def test_csv_round_trip_equals_the_library_design(cwd):
    result = run("--seed", "4", "--csv", "x.csv")
    assert result.exit_code == 0, result.output
    header, data = read_csv("x.csv")
    assert header == ["t", "current", "arc_length"]
    exc = design_excitation(ExcitationSpec(seed=4), load_paper())
    np.testing.assert_array_equal(data[:, 0], exc.t)
    np.testing.assert_array_equal(data[:, 1:].T, exc.inputs)
    assert f"{exc.max_abs_xcorr:.3g}" in result.output


@pytest.mark.parametrize("args, check", [
    (["--kind", "prbs"], lambda d, out: np.unique(d[:, 1]).tolist() == [105.0, 135.0]),
    (["--kind", "gbn", "--min-hold", "4"], lambda d, out: "gbn" in out and "mean_hold" in out and np.unique(d[:, 2]).size == 2),
    (["--samples", "80"], lambda d, out: d.shape == (80, 3)),
    (["--period", "0.25"], lambda d, out: np.allclose(np.diff(d[:, 0]), 0.25)),
    (["--kind", "multilevel", "--min-hold", "4"], lambda d, out: all(run_lengths(u)[:-1].min() >= 8
                                               for u in d[:, 1:].T)),
    (["--kind", "multilevel", "--levels", "3"], lambda d, out: set(d[:, 1]) <= {105.0, 120.0, 135.0}),
    (["--amplitude", "0.5"], lambda d, out: d[:, 1].min() >= 112.5 and d[:, 2].max() <= 4),
    (["--max-xcorr", "0.2"], lambda d, out: "bound 0.2" in out),
    (["--max-lag", "5"], lambda d, out: "lags -5..5" in out),
    (["--max-draws", "50"], lambda d, out: d.shape == (200, 3)),
])
def test_each_option_reaches_the_design(cwd, args, check):
    result = run(*args, "--csv", "x.csv")
    assert result.exit_code == 0, result.output
    _, data = read_csv("x.csv")
    assert check(data, result.output)


def test_seed_changes_the_design_and_is_reproducible(cwd):
    for i, seed in enumerate(("1", "1", "2")):
        assert run("--seed", seed, "--csv", f"x{i}.csv").exit_code == 0
    data = [read_csv(f"x{i}.csv")[1] for i in range(3)]
    np.testing.assert_array_equal(data[0], data[1])
    assert not np.array_equal(data[0], data[2])


def test_out_writes_and_appends_to_the_store(cwd):
    first = run("--out", "s.h5", "--name", "d1")
    assert first.exit_code == 0, first.output
    again = run("--out", "s.h5", "--name", "d2")
    assert again.exit_code == 2 and "exists" in again.output
    added = run("--out", "s.h5", "--name", "d2", "--append", "--seed", "3")
    assert added.exit_code == 0, added.output
    assert list_experiments("s.h5") == ["d1", "d2"]
    d1, d2 = read_experiments("s.h5")
    assert np.isnan(d1.outputs).all() and not d1.measured.any()
    assert d2.attrs["excitation"]["seed"] == 3
    clash = run("--out", "s.h5", "--name", "d2", "--append", "--csv", "x.csv")
    assert clash.exit_code == 2 and "already in" in clash.output
    assert files(cwd) == ["s.h5"]  # the store refused before the CSV was written
    replaced = run("--out", "s.h5", "--force")
    assert replaced.exit_code == 0 and list_experiments("s.h5") == ["excitation"]


def test_plot_writes_a_png(cwd):
    result = run("--samples", "40", "--plot", "f.png")
    assert result.exit_code == 0, result.output
    assert (cwd / "f.png").read_bytes()[:4] == b"\x89PNG"


def test_no_overwrite_without_force_and_nothing_else_written(cwd):
    (cwd / "x.csv").write_text("keep\n")
    refused = run("--csv", "x.csv", "--out", "s.h5", "--plot", "f.png")
    assert refused.exit_code == 2
    line = refused.output.strip()
    assert line.startswith("Error: x.csv ") and "--force" in line and "\n" not in line
    assert (cwd / "x.csv").read_text() == "keep\n" and files(cwd) == ["x.csv"]
    forced = run("--csv", "x.csv", "--force")
    assert forced.exit_code == 0 and (cwd / "x.csv").read_text().startswith("t,current,")


# (arguments, the class of the library error or None for a usage error, the key facts
# the one line must name: the argument and the value)
@pytest.mark.parametrize("args, cls, facts", [
    (["--samples", "5"], "GtawidError", ("samples", "20", "5")),
    (["--samples", "100000000"], "GtawidError", ("samples", "1000000", "100000000")),
    (["--amplitude", "0"], "GtawidError", ("amplitude", "0.0")),
    (["--levels", "1"], "GtawidError", ("levels", "2", "1")),
    (["--period", "-0.5"], "GtawidError", ("period", "-0.5")),
    (["--period", "1e308"], "GtawidError", ("period", "finite", "1e+308")),  # 200 x: inf
    (["--min-hold", "60"], "GtawidError", ("min_hold", "60")),
    (["--seed", "-1"], "GtawidError", ("seed", "-1")),
    (["--max-xcorr", "2"], "GtawidError", ("max_xcorr", "2.0")),
    (["--max-lag", "500"], "GtawidError", ("max_lag", "500")),
    (["--max-xcorr", "0.01", "--max-draws", "20"], "GtawidError", ("0.01", "20")),
    (["--append"], "GtawidError", ("--append", "--out")),
    (["--kind", "sine"], None, ("--kind", "'sine'")),
])
def test_bad_values_exit_2_with_one_line_and_write_nothing(cwd, args, cls, facts):
    out = [] if "--append" in args else ["--out", "s.h5"]
    argv = (*args, "--csv", "x.csv", "--plot", "f.png", *out)
    result = run(*argv)
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: ") and "Traceback" not in lines[0]
    assert all(f in lines[0] for f in facts), (facts, lines[0])
    assert files(cwd) == []
    assert user_error("excite", *argv)[:2] == (2, cls)
    assert files(cwd) == []


def test_an_unwritable_plot_format_fails_before_anything_is_written(cwd):
    result = run("--csv", "new.csv", "--out", "new.h5", "--plot", "a.txt")
    assert result.exit_code == 2
    line = result.output.strip()
    assert line.startswith("Error: ") and "\n" not in line
    assert all(f in line for f in ("--plot", "a.txt", "'txt'", "png")), line
    assert files(cwd) == []


def test_a_failed_append_prints_no_summary(cwd):
    (cwd / "text.h5").write_text("not a store\n")
    result = run("--out", "text.h5", "--append", "--csv", "x.csv")
    assert result.exit_code == 2
    assert result.output.startswith("Error: ") and len(result.output.splitlines()) == 1
    assert files(cwd) == ["text.h5"] and (cwd / "text.h5").read_text() == "not a store\n"


def test_the_summary_comes_before_what_was_written(cwd):
    lines = run("--csv", "x.csv", "--out", "s.h5").output.splitlines()
    assert lines[4].startswith("max |xcorr(")
    assert lines[5:] == ["wrote experiment 'excitation' to s.h5", "wrote x.csv"]
