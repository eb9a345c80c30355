"""Tests of gtawid.io.series: the HDF5 writer of time-series result files.

Oracle: h5py read directly (not through read_series) and numpy equality."""

import h5py
import numpy as np
import pytest

from gtawid.errors import DataFileError, GtawidError
from gtawid.io.series import SeriesGroup, read_series, write_series


def _groups():
    rng = np.random.default_rng(0)
    return {"1": SeriesGroup("1", {"theta": rng.normal(size=(4, 200)),
                                   "mask": rng.normal(size=200) > 0},
                             {"note": "a", "n": 3})}


def test_round_trip_checked_with_h5py(tmp_path):
    p = write_series(tmp_path / "o.h5", "gtawid.test/1", _groups(), {"settings": {"a": 1}})
    with h5py.File(p) as f:
        assert f.attrs["format"] == "gtawid.test/1"
        np.testing.assert_array_equal(f["1/theta"][()], _groups()["1"].data["theta"])
        assert f["1/theta"].fletcher32
    s = read_series(p, "gtawid.test/1")
    assert s.attrs == {"settings": {"a": 1}}
    assert s.groups["1"].attrs == {"note": "a", "n": 3}
    np.testing.assert_array_equal(s.groups["1"].data["mask"], _groups()["1"].data["mask"])


def test_same_input_same_bytes(tmp_path):
    a = write_series(tmp_path / "a.h5", "f/1", _groups()).read_bytes()
    b = write_series(tmp_path / "b.h5", "f/1", _groups()).read_bytes()
    assert a == b


def test_no_overwrite_without_force_and_format_checked(tmp_path):
    p = write_series(tmp_path / "o.h5", "f/1", _groups())
    with pytest.raises(GtawidError, match="--force"):
        write_series(p, "f/1", _groups())
    write_series(p, "f/1", _groups(), force=True)
    with pytest.raises(DataFileError, match="expected 'g/1'"):
        read_series(p, "g/1")


def test_damaged_file_is_a_data_file_error(tmp_path):
    p = write_series(tmp_path / "o.h5", "f/1", _groups())
    raw = bytearray(p.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    p.write_bytes(bytes(raw))
    try:
        s = read_series(p)
    except DataFileError as e:
        assert str(p) in str(e)
    else:  # the flipped byte fell in slack space: the data must then be intact
        np.testing.assert_array_equal(s.groups["1"].data["theta"], _groups()["1"].data["theta"])
