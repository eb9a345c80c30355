"""A process file for real data: descriptions optional, empty or
dimensionless units, permitted ranges optional or unbounded, names with spaces mapped to
identifiers with the original kept, CSV logs without a ``t`` column, and dropped rows
marked and filled. The oracles are hand-written expectations and numpy."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from helpers import assert_user_error, run

from gtawid.core.process import Process
from gtawid.io.logs import read_csv
from gtawid.io.process import read_process
from gtawid.io.store import read_experiments

NATURAL = """format = "gtawid.process/1"
[process]
name = "furnace"
period = 2.0
dead_time = 0.0
[[process.inputs]]
name = "Heater power"
unit = "kW"
[[process.inputs]]
name = "valve"
unit = "1"
[[process.outputs]]
name = "T [degC]"
unit = "degC"
[[process.outputs]]
name = "ratio"
unit = ""
[process.operating_point]
"Heater power" = 5.0
valve = 0.5
[process.permitted_range]
"Heater power" = [-inf, inf]
"""


@pytest.fixture()
def natural(tmp_path):
    path = tmp_path / "furnace.toml"
    path.write_text(NATURAL)
    return path


def test_a_natural_process_file_checks_clean(natural):
    r = run("process", "check", natural)
    assert r.exit_code == 0, r.output
    p = read_process(natural)
    assert p.input_names == ("Heater_power", "valve")
    assert p.output_names == ("T_degC", "ratio")
    heater = p.variable("Heater_power")
    assert (heater.original, heater.symbol, heater.column) == (
        "Heater power", "Heater power", "Heater power")
    assert p.variable("valve").original == "" and p.variable("valve").symbol == "valve"
    assert p.variable("ratio").label == "ratio" and p.variable("valve").label == "valve"
    assert p.variable("T_degC").label == "T [degC] (degC)"
    assert p.permitted_range["Heater_power"] == (-math.inf, math.inf)
    assert p.permitted_range["valve"] == (-math.inf, math.inf)      # left out: unbounded
    assert p.bounded() == ["Heater_power", "valve"]


def test_the_json_form_is_strict_json_and_round_trips(natural):
    p = read_process(natural)
    text = json.dumps(p.to_dict(), allow_nan=False)            # no Infinity in the file
    assert json.loads(text)["permitted_range"]["valve"] == [None, None]
    assert Process.from_dict(json.loads(text)) == p
    paper = read_process()
    assert "original" not in json.dumps(paper.to_dict())       # the paper's form unchanged


def test_excite_needs_finite_ranges_and_says_which(natural, tmp_path):
    r = run("excite", "--process", natural, "--csv", tmp_path / "d.csv")
    assert_user_error(r, "Heater_power", "permitted range")
    assert not (tmp_path / "d.csv").exists()


def _log(path, rows, header="Heater power,valve,T [degC],ratio"):
    path.write_text(header + "\n" + "\n".join(rows) + "\n")
    return path


def test_a_log_without_t_takes_the_period_and_the_written_column_names(natural, tmp_path):
    rows = [f"{5 + 0.1 * k},{0.5},{20 + k},{0.1}" for k in range(25)]
    e = read_csv(_log(tmp_path / "w.csv", rows), process=read_process(natural))
    np.testing.assert_array_equal(e.t, np.arange(25) * 2.0)
    assert e.period == 2.0 and "no t column" in e.attrs["time"]
    np.testing.assert_allclose(e.inputs[0], 5 + 0.1 * np.arange(25))
    out = tmp_path / "s.h5"
    r = run("load", tmp_path / "w.csv", "--process", natural, "--out", out)
    assert r.exit_code == 0, r.output
    assert read_experiments(out)[0].input_names == ("Heater_power", "valve")


def test_a_dropped_row_and_a_time_gap_are_refused_then_filled(tmp_path):
    t = [0.5 * k for k in range(30) if k not in (10, 11)]         # two rows missing
    rows = [f"{x},{120 + k % 3},3,8,140" for k, x in enumerate(t)]
    rows[20] = f"{t[20]},,,8.5,141"                               # a dropped row, marked
    path = _log(tmp_path / "g.csv", rows, "t,current,arc_length,depression,width")
    r = run("load", path, "--out", tmp_path / "a.h5")
    assert r.exit_code == 2 and "line" in r.stderr
    e = read_csv(path, fill="hold", period=0.5)
    np.testing.assert_allclose(e.t, 0.5 * np.arange(30))
    cur = np.array([120 + k % 3 for k in range(28)], float)
    want = np.r_[cur[:10], cur[9], cur[9], cur[10:]]           # the gap holds row 9
    want[22] = want[21]                                        # the dropped row holds
    np.testing.assert_allclose(e.inputs[0], want)
    assert not e.measured[:, 10:12].any() and e.measured[:, 22].all()
    assert e.attrs["filled_rows"] == 3
    r = run("load", path, "--out", tmp_path / "b.h5", "--fill", "hold")
    assert r.exit_code == 0 and "3 filled" in r.stdout, r.output
