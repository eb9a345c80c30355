"""Tests of gtawid.io.logs: CSV import and export.

Oracles: CSV expectations are worked by hand from the tiny files in ``tests/data/bad``
(line numbers count the header as line 1); a store or CSV written is compared with what
is read back (``assert_array_equal``, NaN equal to NaN) and file text with file text.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_array_equal
from test_io_store import assert_same, make_experiment

from gtawid.errors import DataFileError, GtawidError, GtawidWarning, StoreError
from gtawid.io.logs import export_csv, export_store, load_csvs, read_csv
from gtawid.io.store import read_experiments, write_experiments

BAD = Path(__file__).parent / "data" / "bad"
HEADER = "t,current,arc_length,depression,width\n"


def test_read_csv_hand_computed(tmp_path):
    p = tmp_path / "w7.csv"
    p.write_text(HEADER + "0.0,120,3,,\n0.5,121.5,2.5,8.25,NaN\n\n1.0,119,3.5,8.5,141\n")
    e = read_csv(p, min_samples=3, operating_point={"current": 120.0, "arc_length": 3.0})
    assert (e.name, e.n, e.period) == ("w7", 3, 0.5)
    assert_array_equal(e.t, [0.0, 0.5, 1.0])
    assert_array_equal(e.inputs, [[120, 121.5, 119], [3, 2.5, 3.5]])
    assert_array_equal(e.outputs, [[np.nan, 8.25, 8.5], [np.nan, np.nan, 141]])
    assert_array_equal(e.measured, [[False, True, True], [False, False, True]])
    assert_array_equal(e.input_deviations(), [[0, 1.5, -1], [0, -0.5, 0.5]])
    assert e.attrs == {"source": str(p)} and e.n_measured == 1


def test_read_csv_period_estimate_and_tolerance(tmp_path):
    # intervals 0.1 (x3) and 0.1004: median 0.1; 0.4 % off passes 1 %, fails 0.1 %
    p = tmp_path / "a.csv"
    p.write_text(HEADER + "".join(f"{t},120,3,8,140\n" for t in (0, 0.1, 0.2, 0.3, 0.4004)))
    assert read_csv(p, min_samples=3).period == 0.1
    with pytest.raises(DataFileError, match=r"a\.csv line 6: sampling interval 0\.1004 s"):
        read_csv(p, min_samples=3, tolerance=0.001)
    with pytest.raises(DataFileError, match=r"line 3: sampling interval 0\.1 s differs "
                                            r"from the period 0\.2 s"):
        read_csv(p, min_samples=3, period=0.2)


def test_read_csv_column_mapping(tmp_path):
    p = tmp_path / "m.csv"
    p.write_text("time,I_A,arc_length,depression,width,extra\n0,120,3,8,140,x\n"
                 "0.5,125,3,8,140,y\n1.0,130,3,8,140,z\n")
    e = read_csv(p, columns={"t": "time", "current": "I_A"}, min_samples=3)
    assert_array_equal(e.inputs[0], [120, 125, 130])
    with pytest.raises(DataFileError, match=r"m\.csv: no column 'I' for current"):
        read_csv(p, columns={"t": "time", "current": "I"}, min_samples=3)
    with pytest.raises(DataFileError, match=r"columns: unknown column 'voltage'"):
        read_csv(p, columns={"voltage": "U"}, min_samples=3)


BAD_CASES = [
    ("non_numeric_input.csv", " line 4: column 'current': 'abc' is not a number"),
    ("empty_input.csv", " line 5: column 'current': empty (time and inputs are required)"),
    ("empty_time.csv", " line 4: column 't': empty (time and inputs are required)"),
    ("infinite_input.csv", " line 4: column 'arc_length': 'inf' is not a finite number"),
    ("non_numeric_output.csv", " line 5: column 'width': 'oops' is not a number"),
    ("time_not_increasing.csv", " line 5: time 1.0 s is not greater than the previous "
                                "1.0 s"),
    ("nonuniform_sampling.csv", " line 6: sampling interval 1 s differs from the period "
                                "0.5 s by more than the tolerance 0.01 (relative)"),
    ("too_few_samples.csv", ": 3 samples, need at least 20"),
    ("missing_column.csv", ": no column 'width' (header: t, current, arc_length, "
                           "depression)"),
    ("wrong_field_count.csv", " line 5: 4 fields, the header has 5"),
    ("duplicate_column.csv", " line 1: column 'current' appears more than once"),
    ("no_header.csv", " line 1: no header (the line holds numbers): the first line must "
                      "name the columns (t, current, arc_length, depression, width)"),
    ("empty_file.csv", ": empty file; expected a header line"),
    ("input_out_of_range.csv", " line 4: current 150 A is outside the permitted range "
                               "[105, 135] A (1 sample(s) outside)"),
    ("no_such_file.csv", ": no such file"),
]


@pytest.mark.parametrize("name, message", BAD_CASES)
def test_read_csv_errors(name, message):
    kw = {"min_samples": 20 if name == "too_few_samples.csv" else 3,
          "permitted_range": {"current": (105.0, 135.0), "arc_length": (1.0, 5.0)},
          "strict": True}
    with pytest.raises(DataFileError) as err:
        read_csv(BAD / name, **kw)
    assert str(err.value).startswith(f"{BAD / name}{message}")
    assert "\n" not in str(err.value)


def test_numbered_column_names_mapped_by_columns_are_a_header(tmp_path):
    """A header of numbers is a header when --column maps every needed column to it
    (0..4 here); only when a needed column is then missing is it said to be no header."""
    p = tmp_path / "numbered.csv"
    p.write_text("0,1,2,3,4\n" + "".join(f"{0.5 * k},120,3,8,140\n" for k in range(30)))
    e = read_csv(p, columns={"t": "0", "current": "1", "arc_length": "2",
                             "depression": "3", "width": "4"}, min_samples=3)
    assert e.n == 30 and e.inputs[0, 0] == 120.0
    with pytest.raises(DataFileError, match="no header"):
        read_csv(p, min_samples=3)


def test_every_bad_file_has_a_case():
    assert sorted(p.name for p in BAD.glob("*.csv")) == sorted(
        n for n, _ in BAD_CASES if n != "no_such_file.csv")


def test_out_of_range_warns_without_strict():
    with pytest.warns(GtawidWarning, match=r"line 4: current 150 A is outside"):
        e = read_csv(BAD / "input_out_of_range.csv", min_samples=3,
                     permitted_range={"current": (105, 135)})
    assert e.inputs[0, 2] == 150.0


@pytest.mark.parametrize("kw, message", [
    ({"tolerance": -1.0}, "tolerance must be a number in [0, 0.5]"),
    ({"tolerance": 5.0}, "tolerance must be a number in [0, 0.5]"),
    ({"period": 0.0}, "period must be a number > 0 (s), got 0.0"),
    ({"min_samples": 1}, "min_samples must be an int >= 2, got 1"),
    ({"period": "0.5"}, "period must be a number > 0 (s), got '0.5'"),
    ({"tolerance": None}, "tolerance must be a number in [0, 0.5]"),
    ({"min_samples": "20"}, "min_samples must be an int >= 2, got '20'"),
])
def test_read_csv_bad_arguments(kw, message):
    with pytest.raises(DataFileError) as err:
        read_csv(BAD / "empty_file.csv", **kw)
    assert str(err.value).startswith(message)


def test_load_export_load_is_lossless(tmp_path):
    orig = make_experiment("w1", n=40, seed=11)
    export_csv(orig, tmp_path / "a" / "w1.csv")
    first = read_csv(tmp_path / "a" / "w1.csv")
    for key in ("t", "inputs", "outputs", "measured"):
        assert_array_equal(getattr(first, key), getattr(orig, key), err_msg=key)
    assert first.period == orig.period
    export_csv(first, tmp_path / "b" / "w1.csv")
    second = read_csv(tmp_path / "b" / "w1.csv")
    for key in ("t", "inputs", "outputs", "measured"):
        assert_array_equal(getattr(second, key), getattr(first, key), err_msg=key)
    a, b = ((tmp_path / d / "w1.csv").read_text() for d in "ab")
    assert a == b
    with pytest.raises(GtawidError, match="exists; use --force"):
        export_csv(first, tmp_path / "b" / "w1.csv")


def _good_csv(path: Path, n: int = 25, current: float = 120.0) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(HEADER + "".join(f"{k * 0.5},{current},3.0,{'' if k < 3 else 8.0},140\n"
                                     for k in range(n)))
    return path


def test_load_csvs_all_or_nothing(tmp_path):
    good = [_good_csv(tmp_path / "g1.csv"), _good_csv(tmp_path / "g2.csv", n=30)]
    out = tmp_path / "s.h5"
    with pytest.raises(DataFileError, match="non_numeric_input"):
        load_csvs([*good, BAD / "non_numeric_input.csv"], out=out)
    assert not out.exists()
    with pytest.raises(DataFileError, match=r"both name experiment 'g1'"):
        load_csvs([good[0], _good_csv(tmp_path / "sub" / "g1.csv")], out=out)
    assert not out.exists()
    exps = load_csvs(good, out=out, operating_point={"current": 120.0})
    assert [(e.name, e.n, e.n_measured) for e in exps] == [("g1", 25, 22), ("g2", 30, 27)]
    back = read_experiments(out)
    assert_same(exps[1], back[1])
    with pytest.raises(StoreError, match="exists; use --force"):
        load_csvs(good, out=out)


def test_export_store_checks_all_targets_first(tmp_path):
    p = write_experiments(tmp_path / "s.h5", [make_experiment("1"), make_experiment("2")])
    d = tmp_path / "csv"
    d.mkdir()
    (d / "2.csv").write_text("keep")
    with pytest.raises(GtawidError, match=r"2\.csv exists; use --force"):
        export_store(p, d)
    assert sorted(os.listdir(d)) == ["2.csv"]
    with pytest.raises(StoreError, match="no experiment 'x'"):
        export_store(p, d, names=["1", "x"])
    paths = export_store(p, d, force=True)
    assert [q.name for q in paths] == ["1.csv", "2.csv"]
    assert_array_equal(read_csv(paths[1]).outputs, make_experiment("2").outputs)


def _old_parse_column(p, rows, pos, label, may_miss):
    """The per-cell ``float()`` loop before pandas.to_numeric (the oracle)."""
    import math

    out = np.empty(len(rows))
    for k, (line, row) in enumerate(rows):
        cell = row[pos]
        try:
            x = float(cell) if cell else math.nan
        except ValueError:
            raise DataFileError(f"{p} line {line}: column {label!r}: {cell!r} is not a "
                                f"number") from None
        if not math.isfinite(x) and not (may_miss and math.isnan(x)):
            what = "empty" if not cell else f"{cell!r} is not a finite number"
            raise DataFileError(f"{p} line {line}: column {label!r}: {what}"
                                + ("" if may_miss else " (time and inputs are required)"))
        out[k] = x
    return out


CELLS = ["1", "-2.5", "1e3", ".5", "5.", "+3", "1E-7", "nan", "NaN", "-nan", "inf",
         "-Infinity", "abc", "", "1.5e", "0x1", "1,5", "--1"]


@pytest.mark.parametrize("may_miss", [True, False])
@pytest.mark.parametrize("cell", CELLS)
def test_column_parsing_equals_the_old_per_cell_loop(cell, may_miss):
    from gtawid.io.logs import _parse_column

    rows = [(2, ["0.5"]), (3, [cell]), (5, ["7"])]
    outcome = []
    for parse in (_parse_column, _old_parse_column):
        try:
            outcome.append(("ok", parse("f.csv", rows, 0, "width", may_miss).tolist()))
        except DataFileError as e:
            outcome.append(("error", str(e)))
    new, old = outcome
    if new[0] == old[0] == "ok":
        np.testing.assert_array_equal(new[1], old[1])
    else:
        assert new == old


@pytest.mark.parametrize("cell", ["1_000", "\u0661\u0662"])
def test_python_only_spellings_are_not_numbers_any_more(cell):
    # float() took these (underscores, non-ASCII digits); a CSV log does not
    from gtawid.io.logs import _parse_column

    with pytest.raises(DataFileError) as err:
        _parse_column("f.csv", [(2, [cell])], 0, "t", False)
    assert "f.csv line 2" in str(err.value) and repr(cell) in str(err.value)
