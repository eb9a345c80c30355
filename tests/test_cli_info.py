"""CLI tests of ``gtawid info`` (CliRunner): a store's welds listed as a table or CSV.

Oracle: the logs' own sample counts, periods and paths (helpers.write_csv).
"""

from __future__ import annotations

from helpers import assert_user_error, run


def test_info_lists_experiments(tmp_path, logs):
    store = tmp_path / "s.h5"
    run("load", *logs, "--out", store)
    r = run("info", store)
    assert r.exit_code == 0, r.output
    header, rule, *rows = r.stdout.splitlines()
    assert header.split() == ["name", "samples", "period", "measured", "condition",
                              "source"]
    assert rows[0].split() == ["w1", "24", "0.5", "20", "-", str(logs[0])]
    r = run("info", store, "--format", "csv")
    assert r.stdout.splitlines()[2] == f"w2,30,0.5,26,,{logs[1]}"
    (tmp_path / "x.h5").write_text("not hdf5")
    assert_user_error(run("info", tmp_path / "x.h5"), "x.h5: not an HDF5 file")
