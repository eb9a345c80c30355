"""Tests of gtawid.store: the HDF5 schema, atomic writes, CSV import and export.

Oracles: arrays written are compared with the arrays read back (``assert_array_equal``,
NaN equal to NaN); file bytes are compared byte for byte; CSV expectations are worked by
hand from the tiny files in ``tests/data/bad`` (line numbers count the header as line 1).
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_array_equal

import gtawid.store as store
from gtawid.errors import DataFileError, GtawidError, GtawidWarning, StoreError
from gtawid.model import Channel, MAModel, OutputModel
from gtawid.store import (Experiment, export_csv, export_store, list_experiments,
                          load_csvs, read_csv, read_experiments, store_info,
                          write_experiments)

BAD = Path(__file__).parent / "data" / "bad"
HEADER = "t,current,arc_length,depression,width\n"


def true_model() -> MAModel:
    ch = {"current": Channel(2, 3, (0.01, 0.02, -0.005)),
          "arc_length": Channel(5, 1, (-0.3,))}
    return MAModel({"depression": OutputModel(ch, 8.0, 1.2, 200, "paper"),
                    "width": OutputModel(ch, {"1": 140.0, "2": 135.5})}, ("1", "2"))


def make_experiment(name: str = "1", n: int = 30, seed: int = 0, *,
                    simulated: bool = False) -> Experiment:
    """An experiment with irregular floats, a NaN mask, and JSON metadata."""
    rng = np.random.default_rng(seed)
    inputs = np.vstack([120 + 10 * rng.standard_normal(n), 3 + rng.standard_normal(n)])
    measured = rng.random((2, n)) > 0.3
    values = rng.standard_normal((2, n)) * [[1.0], [10.0]] + [[8.0], [140.0]]
    outputs = np.where(measured, values, np.nan)
    return Experiment(name=name, period=0.5, inputs=inputs, outputs=outputs,
                      measured=measured, t=np.arange(n) * 0.5,
                      condition={"position": "butt", "gap": 0.5, "argon_flow": 15.0},
                      true_model=true_model() if simulated else None,
                      operating_point={"current": 120.0, "arc_length": 3.0},
                      attrs={"seed": seed, "note": "x"})


def assert_same(a: Experiment, b: Experiment) -> None:
    assert (a.name, a.period, a.input_names, a.output_names) == \
        (b.name, b.period, b.input_names, b.output_names)
    for key in ("t", "inputs", "outputs", "measured"):
        assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    assert b.measured.dtype == bool
    assert dict(a.condition) == dict(b.condition)
    assert dict(a.operating_point) == dict(b.operating_point)
    assert dict(a.attrs) == dict(b.attrs)
    assert (a.true_model is None) == (b.true_model is None)
    if a.true_model is not None:
        assert a.true_model.to_dict() == b.true_model.to_dict()


# ------------------------------------------------------------------ HDF5 store

def test_round_trip_arrays_attrs_and_true_model(tmp_path):
    exps = [make_experiment("1", seed=1, simulated=True), make_experiment("2", seed=2)]
    write_experiments(tmp_path / "s.h5", exps)
    back = read_experiments(tmp_path / "s.h5")
    for a, b in zip(exps, back, strict=True):
        assert_same(a, b)
    assert back[0].true_model == true_model()


def test_schema_on_disk(tmp_path):
    """The layout documented in the module docstring: datasets, attrs as JSON strings."""
    p = write_experiments(tmp_path / "s.h5", [make_experiment("3", n=7, simulated=True)])
    with h5py.File(p, "r") as f:
        assert f.attrs["format"] == "gtawid.store/1"
        assert f.attrs["created_by"].startswith("gtawid ")
        g = f["experiments/3"]
        assert list(g) == ["t", "current", "arc_length", "depression", "width", "measured"]
        assert g["measured"].shape == (2, 7) and g["measured"].dtype == bool
        assert g.attrs["inputs"] == '["current", "arc_length"]'
        assert float(g.attrs["period"]) == 0.5
        assert "pixel_y" in g.attrs["units"] and "true_model" in g.attrs


def test_file_order_not_alphabetical(tmp_path):
    names = ["b", "a", "10", "2"]
    p = write_experiments(tmp_path / "s.h5", [make_experiment(k, n=5) for k in names])
    assert list_experiments(p) == names
    assert [e.name for e in read_experiments(p, ["2", "b"])] == ["b", "2"]


@settings(max_examples=25, deadline=None)
@given(n=st.integers(0, 40), n_in=st.integers(1, 3), n_out=st.integers(1, 3),
       seed=st.integers(0, 2**32 - 1), period=st.floats(1e-3, 10.0))
def test_round_trip_property(n, n_in, n_out, seed, period):
    rng = np.random.default_rng(seed)
    measured = rng.random((n_out, n)) < rng.random()
    outputs = rng.standard_normal((n_out, n)) * 1e3
    outputs[~measured & (rng.random((n_out, n)) < 0.8)] = np.nan
    e = Experiment(name=f"e{seed % 7}", period=period,
                   inputs=rng.standard_normal((n_in, n)), outputs=outputs,
                   measured=measured, t=np.cumsum(rng.random(n) + 0.1),
                   input_names=tuple(f"u{k}" for k in range(n_in)),
                   output_names=tuple(f"y{k}" for k in range(n_out)))
    with tempfile.TemporaryDirectory() as d:
        write_experiments(Path(d) / "s.h5", [e])
        (back,) = read_experiments(Path(d) / "s.h5")
    assert_same(e, back)


def test_same_bytes_twice_and_append_equals_one_write(tmp_path):
    exps = [make_experiment("1", simulated=True), make_experiment("2", seed=5)]
    write_experiments(tmp_path / "a.h5", exps)
    time.sleep(1.1)  # HDF5 timestamps have 1 s resolution: they would differ now
    write_experiments(tmp_path / "b.h5", exps)
    write_experiments(tmp_path / "c.h5", exps[:1])
    write_experiments(tmp_path / "c.h5", exps[1:], append=True)
    a = (tmp_path / "a.h5").read_bytes()
    assert a == (tmp_path / "b.h5").read_bytes()
    assert a == (tmp_path / "c.h5").read_bytes()


def test_no_overwrite_without_force(tmp_path):
    p = write_experiments(tmp_path / "s.h5", [make_experiment("1")])
    before = p.read_bytes()
    with pytest.raises(StoreError, match=r"s\.h5 exists; use --force to overwrite or "
                                         r"--append to add"):
        write_experiments(p, [make_experiment("2")])
    assert p.read_bytes() == before
    write_experiments(p, [make_experiment("2")], force=True)
    assert list_experiments(p) == ["2"]


def test_append_keeps_existing_and_force_replaces_in_place(tmp_path):
    p = write_experiments(tmp_path / "s.h5", [make_experiment("1"), make_experiment("2")])
    write_experiments(p, [make_experiment("3", seed=3)], append=True)
    assert list_experiments(p) == ["1", "2", "3"]
    before = p.read_bytes()
    with pytest.raises(StoreError, match=r"'2' already in the store; use --force"):
        write_experiments(p, [make_experiment("2", seed=9)], append=True)
    assert p.read_bytes() == before
    new2 = make_experiment("2", n=12, seed=9)
    write_experiments(p, [new2, make_experiment("4")], append=True, force=True)
    back = read_experiments(p)
    assert [e.name for e in back] == ["1", "2", "3", "4"]
    assert_same(new2, back[1])
    assert_same(make_experiment("1"), back[0])


@pytest.mark.parametrize("kw", [{"force": True}, {"append": True}])
def test_failing_write_leaves_old_file_intact(tmp_path, monkeypatch, kw):
    p = write_experiments(tmp_path / "s.h5", [make_experiment("1")])
    before = p.read_bytes()
    real, calls = store._write_experiment, []

    def fail_on_second(group, e):
        calls.append(e.name)
        if len(calls) == 2:
            raise OSError("disk full")
        real(group, e)

    monkeypatch.setattr(store, "_write_experiment", fail_on_second)
    with pytest.raises(OSError, match="disk full"):
        write_experiments(p, [make_experiment("2"), make_experiment("3")], **kw)
    assert len(calls) == 2
    assert p.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["s.h5"]  # no temporary file left


def _edit(p: Path, how: str) -> None:
    """Damage a good store in one way (the read-error cases below)."""
    with h5py.File(p, "r+") as f:
        g = f["experiments/3"]
        if how == "no_format":
            del f.attrs["format"]
        elif how == "old_format":
            f.attrs["format"] = "gtawid.store/0"
        elif how == "no_group":
            del f["experiments"]
        elif how == "no_width":
            del g["width"]
        elif how == "short_current":
            del g["current"]
            g["current"] = np.full(9, 120.0)
        elif how == "nan_input":
            g["arc_length"][4] = np.nan
        elif how == "bad_json":
            g.attrs["condition"] = "{not json"
        elif how == "no_period":
            del g.attrs["period"]
        elif how == "bad_true_model":
            g.attrs["true_model"] = '{"outputs": {}}'
        elif how == "text_operating_point":
            g.attrs["operating_point"] = '{"current": "120 A", "arc_length": 3.0}'
        elif how == "text_current":
            del g["current"]
            g["current"] = np.array([b"120"] * 10)
        elif how == "complex_period":
            g.attrs["period"] = 0.5 + 1j


@pytest.mark.parametrize("how, message", [
    ("no_format", "{p} has no attribute 'format'"),
    ("old_format", "{p}: format is 'gtawid.store/0', expected 'gtawid.store/1'"),
    ("no_group", "{p}: has no group '/experiments'"),
    ("no_width", "{p}: experiment '3' has no dataset 'width'"),
    ("short_current", "{p}: experiment '3': dataset 'current' has shape (9,), "
                      "expected (10,) like 't'"),
    ("nan_input", "{p}: experiment '3': input 'arc_length' is not finite at sample 4"),
    ("bad_json", "{p}: experiment '3': attribute 'condition' is not valid JSON"),
    ("no_period", "{p}: experiment '3' has no attribute 'period'"),
    ("bad_true_model", "{p}: experiment '3': true_model.outputs: expected a non-empty"),
    # these three escaped as TypeError/ValueError (later, in input_deviations or astype)
    ("text_operating_point", "{p}: experiment '3': attribute 'operating_point': "
                             "'current' must be a finite number, got '120 A'"),
    ("text_current", "{p}: experiment '3': dataset 'current' must hold real numbers"),
    ("complex_period", "{p}: experiment '3': attribute 'period' must be a real number"),
])
def test_read_errors_name_file_and_problem(tmp_path, how, message):
    p = write_experiments(tmp_path / "store.h5", [make_experiment("3", n=10,
                                                                  simulated=True)])
    _edit(p, how)
    with pytest.raises(StoreError) as err:
        read_experiments(p)
    assert str(err.value).startswith(message.format(p=p))
    assert "\n" not in str(err.value)


def test_read_errors_missing_not_hdf5_unknown_name(tmp_path):
    with pytest.raises(StoreError, match=r"nope\.h5: no such file"):
        read_experiments(tmp_path / "nope.h5")
    (tmp_path / "text.h5").write_text("hello\n")
    with pytest.raises(StoreError, match=r"text\.h5: not an HDF5 file"):
        list_experiments(tmp_path / "text.h5")
    p = write_experiments(tmp_path / "s.h5", [make_experiment("1")])
    with pytest.raises(StoreError, match=r"s\.h5: no experiment '9'; have 1"):
        read_experiments(p, ["1", "9"])


def _replace(e: Experiment, **kw) -> Experiment:
    d = {k: getattr(e, k) for k in Experiment.__dataclass_fields__}
    d.update(kw)
    return Experiment(**d)


@pytest.mark.parametrize("change, message", [
    ({"inputs": np.ones((2, 5))},
     "inputs must have shape (2, n) with n = len(t); got (2, 5)"),
    ({"name": "a/b"}, "experiment name must be a non-empty string without '/'"),
    ({"period": 0.0}, "period must be a number > 0 (s), got 0.0"),
    ({"output_names": ("depression", "t")}, "channel names must be unique"),
    ({"attrs": {"f": object()}}, "attrs: cannot be stored as JSON"),
    ({"condition": {"gap": float("nan")}}, "condition: cannot be stored as JSON"),
])
def test_write_rejects_bad_experiments(tmp_path, change, message):
    e = _replace(make_experiment("1", n=6), **change)
    with pytest.raises(StoreError) as err:
        write_experiments(tmp_path / "s.h5", [e])
    assert message in str(err.value)
    assert not (tmp_path / "s.h5").exists()


def test_write_rejects_nan_input_and_repeated_names(tmp_path):
    e = make_experiment("1", n=6)
    e.inputs[1, 2] = np.nan
    with pytest.raises(StoreError, match=r"input 'arc_length' is not finite at sample 2"):
        write_experiments(tmp_path / "s.h5", [e])
    with pytest.raises(StoreError, match=r"repeated: '2'"):
        write_experiments(tmp_path / "s.h5", [make_experiment("2"), make_experiment("2")])
    assert os.listdir(tmp_path) == []


def test_store_info_rows(tmp_path):
    csv_e = _replace(make_experiment("w", n=8), attrs={"source": "logs/w.csv"},
                     condition={})
    p = write_experiments(tmp_path / "s.h5", [make_experiment("1", simulated=True), csv_e])
    info = store_info(p)
    frame = info.to_frame()
    assert list(frame.columns) == ["name", "samples", "period", "measured", "condition",
                                   "source"]
    assert frame["name"].tolist() == ["1", "w"]
    assert frame["samples"].tolist() == [30, 8]
    # measured: samples where both outputs are measured, counted by brute force
    want = [sum(all(e.measured[:, k]) for k in range(e.n))
            for e in (make_experiment("1"), csv_e)]
    assert frame["measured"].tolist() == want
    assert frame["source"].tolist() == ["simulated", "logs/w.csv"]
    assert frame["condition"][0] == "position=butt, gap=0.5, argon_flow=15.0"
    assert info.to_dict()["experiments"][1]["name"] == "w"


# ------------------------------------------------------------------------- CSV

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


def test_every_bad_file_has_a_case():
    assert sorted(p.name for p in BAD.glob("*.csv")) == sorted(
        n for n, _ in BAD_CASES if n != "no_such_file.csv")


def test_out_of_range_warns_without_strict():
    with pytest.warns(GtawidWarning, match=r"line 4: current 150 A is outside"):
        e = read_csv(BAD / "input_out_of_range.csv", min_samples=3,
                     permitted_range={"current": (105, 135)})
    assert e.inputs[0, 2] == 150.0


@pytest.mark.parametrize("kw, message", [
    ({"tolerance": -1.0}, "tolerance must be a number from 0 to 0.5"),
    ({"tolerance": 5.0}, "tolerance must be a number from 0 to 0.5"),
    ({"period": 0.0}, "period must be a number > 0 (s) or None, got 0.0"),
    ({"min_samples": 1}, "min_samples must be an int >= 2, got 1"),
    ({"period": "0.5"}, "period must be a number > 0 (s) or None, got '0.5'"),
    ({"tolerance": None}, "tolerance must be a number from 0 to 0.5"),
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
