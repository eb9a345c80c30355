"""CLI tests of ``gtawid export`` (CliRunner): a store's welds as CSV logs, read back by
``gtawid load``; the selection of welds, the refusals.

Oracles: what the command writes is read back with the library (``read_experiments``,
``read_csv``) and compared with the store; the files in the folder listed.
"""

from __future__ import annotations

import os

from helpers import assert_user_error, run
from numpy.testing import assert_array_equal

from gtawid.io.logs import read_csv
from gtawid.io.store import read_experiments


def test_export_then_load_round_trip(tmp_path, logs):
    store = tmp_path / "s.h5"
    run("load", *logs, "--out", store)
    r = run("export", store, tmp_path / "csv")
    assert r.exit_code == 0, r.output
    assert r.stderr.splitlines() == [f"wrote {tmp_path / 'csv' / 'w1.csv'}",
                                     f"wrote {tmp_path / 'csv' / 'w2.csv'}"]
    for a, b in zip(read_experiments(store), [read_csv(tmp_path / "csv" / f"{k}.csv")
                                             for k in ("w1", "w2")]):
        for key in ("t", "inputs", "outputs", "measured"):
            assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    again = run("load", tmp_path / "csv" / "w1.csv", "--out", tmp_path / "again.h5")
    assert again.exit_code == 0


def test_export_selection_and_errors(tmp_path, logs):
    store = tmp_path / "s.h5"
    run("load", *logs, "--out", store)
    d = tmp_path / "csv"
    assert run("export", store, d, "--experiments", "w2").exit_code == 0
    assert os.listdir(d) == ["w2.csv"]
    assert_user_error(run("export", store, d), "w2.csv exists; use --force")
    assert os.listdir(d) == ["w2.csv"]
    assert_user_error(run("export", store, d, "--experiments", "w1,zz"),
                      "no experiment 'zz'")
    assert os.listdir(d) == ["w2.csv"]
    assert run("export", store, d, "--force").exit_code == 0
    assert sorted(os.listdir(d)) == ["w1.csv", "w2.csv"]
    assert_user_error(run("export", tmp_path / "none.h5", d), "none.h5: no such file")
    for value, fragment in (("", "must name at least one experiment"),
                            ("w1,w1", "names 'w1' more than once")):
        assert_user_error(run("export", store, tmp_path / "e", "--experiments", value),
                          fragment)
    assert not (tmp_path / "e").exists()
