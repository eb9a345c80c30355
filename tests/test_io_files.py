"""Tests of gtawid.io.files: atomic writes that never overwrite without ``force``.

Oracles: the file system itself (contents read back, directory listings for stray
temporary files) and :func:`json.loads` for the JSON writer.
"""

from __future__ import annotations

import json
import os
import re
import stat

import pytest

from gtawid.errors import GtawidError
from gtawid.io.files import atomic_output, check_writable, write_json, write_text


class Boom(Exception):
    pass


def test_write_then_rename_and_no_temp_left(tmp_path):
    target = tmp_path / "sub" / "a.txt"           # the folder is created
    with atomic_output(target) as fh:
        fh.write("hello")
        assert not target.exists()                # nothing in place before the rename
    assert target.read_text() == "hello"
    assert os.listdir(target.parent) == ["a.txt"]


def test_error_keeps_the_old_content_and_leaves_no_temp(tmp_path):
    target = tmp_path / "a.txt"
    target.write_text("old")
    with pytest.raises(Boom):
        with atomic_output(target, force=True) as fh:
            fh.write("new, half written")
            raise Boom
    assert target.read_text() == "old"
    assert os.listdir(tmp_path) == ["a.txt"]


def test_error_on_a_new_file_leaves_nothing(tmp_path):
    with pytest.raises(Boom):
        with atomic_output(tmp_path / "a.bin", mode="wb") as fh:
            fh.write(b"\x00\x01")
            raise Boom
    assert os.listdir(tmp_path) == []


def test_path_mode_for_writers_that_open_the_file(tmp_path):
    target = tmp_path / "store.h5"
    with atomic_output(target, mode=None) as tmp:
        assert os.path.dirname(tmp) == str(tmp_path) and tmp != str(target)
        with open(tmp, "wb") as fh:
            fh.write(b"data")
    assert target.read_bytes() == b"data"
    assert os.listdir(tmp_path) == ["store.h5"]
    with pytest.raises(Boom):
        with atomic_output(target, force=True, mode=None) as tmp:
            with open(tmp, "wb") as fh:
                fh.write(b"other")
            raise Boom
    assert target.read_bytes() == b"data"
    assert os.listdir(tmp_path) == ["store.h5"]


@pytest.mark.parametrize("mode", ["w", None])
def test_refuses_an_existing_file_without_force(tmp_path, mode):
    target = tmp_path / "a.txt"
    target.write_text("old")
    with pytest.raises(GtawidError, match=re.escape(f"{target} exists; use --force to overwrite it")):
        with atomic_output(target, mode=mode):
            pytest.fail("the body must not run")
    assert target.read_text() == "old"
    assert os.listdir(tmp_path) == ["a.txt"]
    write_text(target, "new", force=True)
    assert target.read_text() == "new"


@pytest.mark.parametrize("force", [False, True])
def test_a_directory_is_not_a_file_path(tmp_path, force):
    with pytest.raises(GtawidError, match=re.escape(f"{tmp_path} is a directory, expected a file path")):
        check_writable(tmp_path, force)
    with pytest.raises(GtawidError, match="is a directory"):
        write_text(tmp_path, "x", force=force)
    assert os.listdir(tmp_path) == []


def test_text_is_written_as_given(tmp_path):
    # newline="" : "\r\n" and "\n" reach the file unchanged on every platform.
    p = write_text(tmp_path / "t.csv", "a,b\r\n1,2\n")
    assert p == tmp_path / "t.csv"
    assert p.read_bytes() == b"a,b\r\n1,2\n"


def test_written_files_get_the_usual_mode_not_the_temp_files(tmp_path):
    old = os.umask(0o022)
    try:
        p = write_text(tmp_path / "a.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE(p.stat().st_mode) == 0o644     # mkstemp alone would give 0600


def test_write_json_is_valid_json_in_order(tmp_path):
    obj = {"z": 1, "a": [1.5, None, "x"], "nested": {"b": True}}
    p = write_json(tmp_path / "o.json", obj)
    text = p.read_text()
    assert json.loads(text) == obj
    assert list(json.loads(text)) == ["z", "a", "nested"]      # key order as given
    assert text.endswith("}\n")
    with pytest.raises(GtawidError, match="exists"):
        write_json(p, {})
    assert json.loads(p.read_text()) == obj


def test_write_json_refuses_nan_and_writes_nothing(tmp_path):
    with pytest.raises(ValueError):
        write_json(tmp_path / "o.json", {"sigma": float("nan")})
    assert os.listdir(tmp_path) == []
