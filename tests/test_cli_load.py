"""CLI tests of ``gtawid load`` (CliRunner), and the help of load, export and info.

Oracles: what the commands write is read back with the library (``read_experiments``,
``read_csv``) and compared with the inputs; the paper's operating point and permitted range
come from :func:`gtawid.io.paper.load_paper` (experiments/paper1996.toml). ``gtawid
export`` is tested in test_cli_export.py, ``gtawid info`` in test_cli_info.py.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from helpers import assert_user_error, run, write_csv
from numpy.testing import assert_array_equal

from gtawid.io.logs import read_csv
from gtawid.io.paper import load_paper
from gtawid.io.store import read_experiments

BAD = Path(__file__).parent / "data" / "bad"


def test_load_writes_store_and_prints_one_line_each(tmp_path, logs):
    out = tmp_path / "s.h5"
    r = run("load", *logs, "--out", out)
    assert r.exit_code == 0, r.output
    assert r.stdout.splitlines() == [f"w1: 24 samples, period 0.5 s, 20 measured -> {out}",
                                     f"w2: 30 samples, period 0.5 s, 26 measured -> {out}"]
    back = read_experiments(out)
    assert [e.name for e in back] == ["w1", "w2"]
    assert_array_equal(back[1].inputs, read_csv(logs[1]).inputs)
    assert dict(back[0].operating_point) == load_paper().operating_point


def test_load_refuses_overwrite_then_append_and_force(tmp_path, logs):
    out = tmp_path / "s.h5"
    assert run("load", logs[0], "--out", out).exit_code == 0
    before = out.read_bytes()
    assert_user_error(run("load", logs[1], "--out", out),
                      "exists; use --force to overwrite or --append to add")
    assert out.read_bytes() == before
    assert_user_error(run("load", logs[0], "--out", out, "--append"),
                      "'w1' already in the store")
    assert run("load", logs[1], "--out", out, "--append").exit_code == 0
    assert [e.name for e in read_experiments(out)] == ["w1", "w2"]
    assert run("load", logs[1], "--out", out, "--force").exit_code == 0
    assert [e.name for e in read_experiments(out)] == ["w2"]


@pytest.mark.parametrize("bad, fragment", [
    ("non_numeric_input.csv", "line 4: column 'current': 'abc' is not a number"),
    ("time_not_increasing.csv", "line 5: time 1.0 s is not greater"),
    ("too_few_samples.csv", "3 samples, need at least 4"),
    ("missing_column.csv", "no column 'width'"),
])
def test_load_bad_file_writes_nothing(tmp_path, logs, bad, fragment):
    out = tmp_path / "s.h5"
    r = run("load", *logs, BAD / bad, "--out", out, "--min-samples", "4")
    assert_user_error(r, bad, fragment)
    assert not out.exists()
    assert r.stdout == ""


def test_load_range_warning_and_strict(tmp_path):
    out = tmp_path / "s.h5"
    # the bad file is 6 rows long and has 150 A, outside the paper's permitted range
    src = BAD / "input_out_of_range.csv"
    assert not (load_paper().permitted_range["current"][0] <= 150.0
                <= load_paper().permitted_range["current"][1])
    r = run("load", src, "--out", out, "--min-samples", "3")
    assert r.exit_code == 0, r.output
    assert "warning: " in r.stderr and "current 150 A is outside the permitted range" \
        in r.stderr
    assert_user_error(run("load", src, "--out", tmp_path / "t.h5", "--min-samples", "3",
                          "--strict"), "outside the permitted range")
    assert not (tmp_path / "t.h5").exists()


def test_load_column_mapping_tolerance_and_bad_column_option(tmp_path):
    src = write_csv(tmp_path / "m.csv", header="time,I_A,arc_length,depression,width")
    out = tmp_path / "s.h5"
    r = run("load", src, "--out", out, "--column", "t=time", "--column", "current=I_A")
    assert r.exit_code == 0, r.output
    assert_array_equal(read_experiments(out)[0].t, np.arange(24) * 0.5)
    assert_user_error(run("load", src, "--out", tmp_path / "x.h5", "--column", "current"),
                      "--column must be CANONICAL=FILE_COLUMN")
    assert_user_error(run("load", src, "--out", tmp_path / "x.h5", "--column", "t=time",
                          "--column", "current=I_A", "--period", "0.4", "--tolerance",
                          "0.1"), "differs from the period 0.4 s")
    assert not (tmp_path / "x.h5").exists()


@pytest.mark.parametrize("command", ["load", "export", "info"])
def test_help(command):
    r = run(command, "--help")
    assert r.exit_code == 0 and "Usage:" in r.stdout
