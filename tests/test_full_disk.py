"""A full disk is a message: one line naming the file and the cause, exit 2.

Two ways to fill the disk. (1) The write of every temporary file is patched to store
half of what it is given and then raise ``OSError(ENOSPC)``, as a full file system does
part-way; (2) where the tests run as root and may mount, a real 64 KiB tmpfs. The
oracles are the file system (the replaced file's bytes are unchanged, no ``*.tmp`` nor
lock file is left) and the CLI result (exit 2, exactly one ``Error:`` line naming the
file and "No space left on device").
"""

from __future__ import annotations

import errno
import os
import subprocess
from pathlib import Path

import pytest

from helpers import assert_user_error, run
import gtawid.io.files as files

PHI = "0.0984,-0.3845;0.4060,4.17"
SMALL = ("--max-delay", "3", "--max-order", "2", "--no-general")


class FullDisk:
    """A file object that takes half of the first write, then has no space left."""

    def __init__(self, fh):
        self.fh = fh

    def write(self, data):
        self.fh.write(data[:len(data) // 2])
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.fh.close()


@pytest.fixture
def full_disk(monkeypatch):
    real = open

    def fake_open(path, mode="r", *args, **kw):
        fh = real(path, mode, *args, **kw)
        return FullDisk(fh) if str(path).endswith(".tmp") and "w" in mode else fh

    return lambda: monkeypatch.setattr(files, "open", fake_open, raising=False)


def leftovers(folder: Path) -> list[str]:
    return sorted(n for n in os.listdir(folder) if n.endswith((".tmp", ".lock")))


def assert_refused(result, path: Path, before: bytes | None) -> None:
    assert_user_error(result, str(path), "cannot be written",
                      "[Errno 28] No space left on device",
                      "left as it was" if before is not None else "it was not written")
    if before is None:
        assert not path.exists()
    else:
        assert path.read_bytes() == before
    assert leftovers(path.parent) == []


def test_store_models_and_report_writes_that_fail_part_way(tmp_path, full_disk):
    store, models, report = tmp_path / "s.h5", tmp_path / "m.json", tmp_path / "r.md"
    assert run("simulate", "--out", store, "--experiments", "1").exit_code == 0
    assert run("fit", store, "--out", models, *SMALL).exit_code == 0
    report.write_text("the old report\n")
    old = {p: p.read_bytes() for p in (store, models, report)}
    full_disk()
    assert_refused(run("simulate", "--out", store, "--force"), store, old[store])
    assert_refused(run("simulate", "--out", tmp_path / "new.h5"), tmp_path / "new.h5",
                   None)
    assert_refused(run("fit", store, "--out", models, "--force", *SMALL), models,
                   old[models])
    assert_refused(run("rga", "--phi", PHI, "--out", report, "--force"), report,
                   old[report])
    assert_refused(run("excite", "--csv", tmp_path / "d.csv"), tmp_path / "d.csv", None)


@pytest.fixture
def tiny_disk(tmp_path):
    disk = tmp_path / "disk"
    disk.mkdir()
    try:
        mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs",
                                  str(disk)], capture_output=True, timeout=60).returncode == 0
    except OSError:
        mounted = False
    if not mounted:
        pytest.skip("mounting a tmpfs is not permitted here")
    try:
        yield disk
    finally:
        subprocess.run(["umount", str(disk)], check=True, timeout=60)


def fill(disk: Path) -> None:
    """Fill ``disk`` to the last byte."""
    fd = os.open(disk / "filler", os.O_CREAT | os.O_WRONLY)
    try:
        while True:
            os.write(fd, b"\0" * 4096)
    except OSError as e:
        assert e.errno == errno.ENOSPC
    finally:
        os.close(fd)


def test_a_command_of_several_files_says_which_it_wrote_when_one_fails(tmp_path,
                                                                       monkeypatch):
    """export writes one CSV per weld: the disk filling at the third leaves the first two
    (each complete) and the one-line error names them, where it once said "no file was
    written" (report writes its tables through the same gtawid.io.files.write_each)."""
    store = tmp_path / "s.h5"
    assert run("simulate", "--out", store, "--experiments", "1,2,3").exit_code == 0
    real, seen = open, []

    def third_fails(path, mode="r", *args, **kw):
        fh = real(path, mode, *args, **kw)
        if str(path).endswith(".tmp") and "w" in mode:
            seen.append(path)
            return FullDisk(fh) if len(seen) == 3 else fh
        return fh

    monkeypatch.setattr(files, "open", third_fails, raising=False)
    out = tmp_path / "csv"
    r = run("export", store, out)
    assert_user_error(r, str(out / "3.csv"), "it was not written",
                      f"written before it: {out / '1.csv'}, {out / '2.csv'}")
    assert sorted(p.name for p in out.iterdir()) == ["1.csv", "2.csv"]


def test_a_real_64k_file_system(tmp_path, tiny_disk):
    store = tiny_disk / "s6.h5"  # six experiments are about 100 KB
    assert_refused(run("simulate", "--out", store), store, None)
    assert os.listdir(tiny_disk) == []
    assert run("simulate", "--out", store, "--experiments", "1").exit_code == 0
    before = store.read_bytes()
    assert_refused(run("simulate", "--out", store, "--force"), store, before)
    here = tmp_path / "s.h5"
    assert run("simulate", "--out", here, "--experiments", "1").exit_code == 0
    fill(tiny_disk)
    models, report = tiny_disk / "m.json", tiny_disk / "r.md"
    assert_refused(run("fit", here, "--out", models, *SMALL), models, None)
    assert_refused(run("rga", "--phi", PHI, "--out", report), report, None)
    assert store.read_bytes() == before
    assert sorted(os.listdir(tiny_disk)) == ["filler", "s6.h5"]
