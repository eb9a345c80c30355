"""Tests of gtawid.io.store: the HDF5 schema and atomic writes.

Oracles: arrays written are compared with the arrays read back (``assert_array_equal``,
NaN equal to NaN); file bytes are compared byte for byte.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
import warnings
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_array_equal

import gtawid.io.store as store
from gtawid.errors import StoreError
from gtawid.core.model import Channel, MAModel, OutputModel
from gtawid.io.store import (Experiment, list_experiments, read_experiments, store_info,
                          write_experiments)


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
    inputs = np.clip(inputs, [[105.5], [1.5]], [[134.5], [4.5]])  # the permitted range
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

def _twice() -> list[Experiment]:
    return [make_experiment("1", simulated=True), make_experiment("2", seed=5)]


@pytest.fixture(scope="module", autouse=True)
def first_write(tmp_path_factory) -> tuple[Path, float]:
    """The store of :func:`_twice`, written when the module starts, and when
    (``time.monotonic``): the module's last test writes it again at least 1.1 s later
    without sleeping those seconds itself."""
    path = write_experiments(tmp_path_factory.mktemp("first") / "a.h5", _twice())
    return path, time.monotonic()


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
        assert f.attrs["format"] == "gtawid.store/2"
        assert f.attrs["created_by"].startswith("gtawid ")
        g = f["experiments/3"]
        assert list(g) == ["t", "current", "arc_length", "depression", "width", "measured"]
        assert g["measured"].shape == (2, 7) and g["measured"].dtype == bool
        assert all(g[k].fletcher32 and g[k].chunks for k in g)
        assert g.attrs["inputs"] == '["current", "arc_length"]'
        assert float(g.attrs["period"]) == 0.5
        assert "pixel_y" in g.attrs["units"] and "true_model" in g.attrs
        ub = f.userblock_size
        sha = g.attrs["sha256"]
        # the digest recomputed by hand with hashlib (the rule in store.digest's docstring)
        h = hashlib.sha256(b'"3"')
        for key in sorted(k for k in g.attrs if k != "sha256"):
            v = g.attrs[key]
            h.update(f"\n{key}={v.hex() if isinstance(v, float) else v}".encode())
        for k in g:
            a = g[k][()]
            h.update(f"\n{k}:{a.dtype.str}:{a.shape}\n".encode() + a.tobytes())
        assert h.hexdigest() == sha
    data = p.read_bytes()
    header = json.loads(data[:ub])
    assert ub == 512 and list(header) == ["format", "bytes", "structure_sha256", "chunks",
                                          "experiments"]
    assert header["format"] == "gtawid.store/2" and header["experiments"] == {"3": sha}
    assert header["bytes"] == len(data)
    # the chunks are the data: their bytes are the arrays (float64 + 4 B Fletcher-32)
    assert len(header["chunks"]) == 6 and header["chunks"][0][1] == 7 * 8 + 4
    outside = b"".join(data[a:b] for a, b in zip(
        [ub] + [o + n for o, n in header["chunks"]],
        [o for o, _ in header["chunks"]] + [len(data)]))
    assert hashlib.sha256(outside).hexdigest() == header["structure_sha256"]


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


@pytest.mark.parametrize("sizes", [[30], [30, 30, 30], [30] * 8, [20_000, 0, 30]])
def test_userblock_is_the_one_doubling_from_512_ends_with(sizes):
    """The store is built once at a userblock above the header's lower bound; oracle: the
    doubling from 512 B (build, grow the userblock past the header, build again) gives
    the same bytes, the predicted chunk sizes are HDF5's own (h5py's chunk info) and the
    bound is below the header's length."""
    from gtawid.io.files import hdf5_image

    exps = [make_experiment(str(i), n=n, seed=i) for i, n in enumerate(sizes)]
    userblock = 512
    while True:
        image, index = hdf5_image(lambda f: store._fill(f, exps), track_order=True,
                                  libver="latest", userblock_size=userblock)
        head = store._header(image, userblock, index)
        if len(head) < userblock:
            break
        userblock = 1 << len(head).bit_length()
    data = store._store_bytes(exps)
    assert data[userblock:] == image[userblock:]
    assert data[:userblock].rstrip() == head
    lengths = [length for _, length in json.loads(head)["chunks"]]
    assert sorted(store._chunk_sizes(exps)) == sorted(lengths)
    assert store._header_floor(exps) <= len(head)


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
    assert sorted(os.listdir(tmp_path)) == ["s.h5"]  # no temporary file, no lock left


def legacy(p: Path) -> Path:
    """Rewrite the store ``p`` as format 1 (no header, no checksums), as gtawid wrote it
    before checksums: same groups, datasets and attributes, contiguous datasets."""
    old = p.with_name("legacy-" + p.name)
    with h5py.File(p, "r") as src, h5py.File(old, "w", track_order=True) as dst:
        dst.attrs["format"] = "gtawid.store/1"
        dst.attrs["created_by"] = src.attrs["created_by"]
        top = dst.create_group("experiments", track_order=True)
        for name, g in src["experiments"].items():
            new = top.create_group(name, track_order=True)
            for key, value in g.attrs.items():
                if key != "sha256":
                    new.attrs[key] = value
            for key, ds in g.items():
                new.create_dataset(key, data=ds[()], track_times=False)
    shutil.move(old, p)
    return p


def _edit(p: Path, how: str) -> None:
    """Damage a good (format-1) store in one way (the read-error cases below)."""
    with h5py.File(legacy(p), "r+") as f:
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
    with pytest.raises(StoreError) as err, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # format 1 has no checksums: said as a warning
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


@pytest.mark.parametrize("name", ["a,b", " ", " a", "b "])
def test_write_refuses_a_name_no_option_could_select(tmp_path, name):
    """A name with a comma or a space at either end is refused on writing (--experiments
    and --model split on ',' and strip spaces: 'a,b' was written, then 'export
    --experiments a,b' found no 'a', 'b'); a space inside is a name like any other."""
    with pytest.raises(StoreError, match="could not be selected"):
        write_experiments(tmp_path / "s.h5", [make_experiment(name)])
    assert not (tmp_path / "s.h5").exists()
    write_experiments(tmp_path / "t.h5", [make_experiment("run 1")])
    assert list_experiments(tmp_path / "t.h5") == ["run 1"]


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



def test_a_store_that_records_no_process_reads_as_the_papers_for_its_channels(tmp_path):
    """The reader resolves a store written without a ``process`` attribute (as before
    processes, and the paper's since) to the paper's process when it has the paper's
    channels, else to None (unknown); the code after it tests no None for the paper's."""
    from dataclasses import replace

    from gtawid.io.process import paper_process
    from gtawid.io.store import store_process, write_experiments

    e = make_experiment("1")
    other = replace(make_experiment("2"), output_names=("depression", "width", "back_width"),
                    outputs=np.vstack([e.outputs, e.outputs[1]]),
                    measured=np.vstack([e.measured, e.measured[1]]))
    paper = write_experiments(tmp_path / "paper.h5", [e])
    unknown = write_experiments(tmp_path / "other.h5", [other])
    for path in (paper, unknown):
        with h5py.File(path) as f:
            assert not any("process" in g.attrs for g in f["experiments"].values())
    assert [x.process for x in read_experiments(paper)] == [paper_process()]
    assert store_process(read_experiments(paper)) == paper_process()
    assert [x.process for x in read_experiments(unknown)] == [None]
    assert store_process(read_experiments(unknown)) is None


def test_low_level_attribute_and_dataset_reads_equal_h5py_high_level(tmp_path):
    """The batch's low-level reads (``_attrs``: its scalar fast path and the fallback;
    ``_read_all``: its float64 dtype and the others) against h5py's own ``attrs`` and
    ``dataset[()]`` (the oracle), on every attribute and dataset type a store could
    meet: variable-length UTF-8 and ASCII strings, fixed-length bytes, floats of both
    byte orders and widths, ints, bools, arrays, and non-ASCII text."""
    p = tmp_path / "t.h5"
    with h5py.File(p, "w") as f:
        g = f.create_group("g")
        g.attrs["utf8"] = "größe ✓"
        g.attrs.create("ascii", "plain", dtype=h5py.string_dtype("ascii"))
        g.attrs["fixed"] = np.bytes_(b"fixed bytes")
        g.attrs["f8"] = 0.1
        g.attrs.create("f8_be", 0.1, dtype=">f8")
        g.attrs.create("f4", 0.1, dtype="f4")
        g.attrs["int"] = 7
        g.attrs["bool"] = np.bool_(True)
        g.attrs["array"] = np.arange(3.0)
        g.attrs["strings"] = ["a", "b"]
        for name, data in (("f8", np.linspace(0, 1, 5)), ("f8_be", np.arange(4, dtype=">f8")),
                           ("f4", np.arange(3, dtype="f4")), ("i4", np.arange(3, dtype="i4")),
                           ("b", np.array([[True, False]])), ("scalar", np.float64(2.5)),
                           ("empty", np.zeros(0))):
            g.create_dataset(name, data=data, fletcher32=np.ndim(data) > 0 and np.size(data) > 0)
    with h5py.File(p, "r") as f:
        g = f["g"]
        want = {k: v.decode("utf-8") if isinstance(v, bytes) else v
                for k, v in g.attrs.items()}
        got = store._attrs(g)
        assert list(got) == list(want)
        for k in want:
            assert type(got[k]) is type(want[k]), k
            assert_array_equal(got[k], want[k])
        for name in ("f8", "f8_be", "f4", "i4", "b", "scalar", "empty"):
            d = store._dataset(g, name)
            oracle = g[name][()]
            read = store._read_all(d, d.shape, store._dtype(d))
            assert np.asarray(read).dtype == oracle.dtype, name
            assert np.shape(read) == np.shape(oracle) and type(read) is type(oracle), name
            assert_array_equal(read, oracle)
        assert store._dataset(g, "missing") is None


def test_true_models_kept_by_text_and_a_malformed_one_refused_each_time():
    """The built true models are kept by their JSON text (the welds of a store share
    them): a kept one equals a fresh ``MAModel.from_dict`` of the text (the oracle), and
    a text that fails is never kept, so each experiment holding it is refused naming
    itself."""
    from gtawid.errors import DataFileError

    model = MAModel({"width": OutputModel(
        {"current": Channel(1, 2, (0.5, 0.25))}, 1.0, 0.1)})
    text = json.dumps(model.to_dict())
    first = store._typed_attr({"true_model": text}, "true_model", MAModel, DataFileError,
                              "a", None)
    again = store._typed_attr({"true_model": text}, "true_model", MAModel, DataFileError,
                              "b", None)
    assert again is first
    assert first.to_dict() == MAModel.from_dict(json.loads(text)).to_dict() == model.to_dict()
    bad = json.dumps({"outputs": "not a mapping"})
    for where in ("s.h5: experiment 'a'", "s.h5: experiment 'b'"):
        with pytest.raises(StoreError, match=where):
            store._typed_attr({"true_model": bad}, "true_model", MAModel, DataFileError,
                              where, None)


def test_same_bytes_twice_and_append_equals_one_write(first_write, tmp_path):
    """The same experiments written at least 1.1 s apart (HDF5 timestamps have 1 s
    resolution: they would differ), and appended one by one, are the same bytes. The
    first write is the module's (:func:`first_write`): this test, the module's last,
    sleeps only what is left of the 1.1 s (the sleep was the test's 1.1 s of wall)."""
    first, at = first_write
    exps = _twice()
    time.sleep(max(0.0, 1.1 - (time.monotonic() - at)))
    write_experiments(tmp_path / "b.h5", exps)
    write_experiments(tmp_path / "c.h5", exps[:1])
    write_experiments(tmp_path / "c.h5", exps[1:], append=True)
    a = first.read_bytes()
    assert a == (tmp_path / "b.h5").read_bytes()
    assert a == (tmp_path / "c.h5").read_bytes()
