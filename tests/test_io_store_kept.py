"""A store kept open for one command (gtawid.io.store.kept_open): one handle, every read
still checked.

Oracles: the same reads without the block (the experiments compared array by array and
attribute by attribute), the number of times h5py opens the file (counted by a wrapper of
``h5py.File``), and the errors the reads give without the block when the file is
written over (an atomic rewrite, a byte of a data chunk flipped in place), for a
format-1 store (its warning at every read), and in a forked child.
"""

from __future__ import annotations

import os
import shutil
import warnings
from pathlib import Path

import h5py
import numpy as np
import pytest
from numpy.testing import assert_array_equal

from helpers import count_h5_opens, simulate
import gtawid.io.store as store_module
from gtawid.errors import GtawidWarning, StoreError
from gtawid.io.store import (kept_open, list_experiments, read_experiments, read_parts,
                             store_version, write_experiments)

V1 = Path(__file__).parent / "data" / "store_v1.h5"


@pytest.fixture
def store(tmp_path) -> Path:
    rng = np.random.default_rng(5)
    return write_experiments(tmp_path / "s.h5", [simulate(n, 60, rng) for n in "abc"])


@pytest.fixture
def opens(monkeypatch) -> list[str]:
    """The paths h5py opens, in order (:func:`helpers.count_h5_opens`)."""
    return count_h5_opens(monkeypatch)


def reads(store: Path) -> tuple:
    """What a fit reads: the names, the first weld, the version, each weld by its task."""
    names = list_experiments(store)
    first = read_experiments(store, names[:1])
    version, listed, shas = store_version(store)
    parts = [read_parts(version, [n], [s]) for n, s in zip(listed, shas)]
    return names, first, (listed, shas), [e for part in parts for _, e in part]


def same_experiment(a, b) -> None:
    assert a.name == b.name and a.attrs == b.attrs and a.process == b.process
    assert a.operating_point == b.operating_point and a.period == b.period
    for k in ("inputs", "outputs", "measured", "t"):
        assert_array_equal(getattr(a, k), getattr(b, k))


def test_a_kept_store_is_opened_once_and_reads_the_same(store, opens):
    free = reads(store)
    assert len(opens) == 3 + 3                  # list, first, version, one per task
    del opens[:]
    with kept_open(store):
        kept = reads(store)
    assert opens == [str(store)]
    assert kept[0] == free[0] and kept[2] == free[2]
    for a, b in zip(kept[1] + kept[3], free[1] + free[3]):
        same_experiment(a, b)
    del opens[:]
    reads(store)                                # the block is over: each read opens
    assert len(opens) == 6


def test_nested_blocks_keep_the_handle_until_the_outermost_ends(store, opens):
    with kept_open(store):
        list_experiments(store)
        with kept_open(str(store)):
            list_experiments(store)
        list_experiments(store)
    list_experiments(store)
    assert len(opens) == 2


def test_a_store_written_over_is_read_again_and_a_batch_told(store, tmp_path, opens):
    rng = np.random.default_rng(6)
    with kept_open(store):
        version, names, shas = store_version(store)
        write_experiments(store, [simulate("d", 60, rng)], force=True)   # a new file
        assert list_experiments(store) == ["d"]
        with pytest.raises(StoreError, match="changed since the batch began"):
            read_parts(version, names[:1], shas[:1])
    assert [p for p in opens if p == str(store)] == [str(store)] * 2   # (and the write's)


def test_a_byte_flipped_in_place_is_refused_as_without_the_block(store, tmp_path):
    clean = tmp_path / "clean.h5"
    shutil.copy(store, clean)
    with h5py.File(store, "r") as f:
        at = f["experiments/b/current"].id.get_chunk_info(0).byte_offset + 8 * 10

    def damage(p: Path) -> None:
        with open(p, "r+b") as fh:
            fh.seek(at)
            byte = fh.read(1)
            fh.seek(at)
            fh.write(bytes([byte[0] ^ 0x10]))
        st = os.stat(p)                 # a later time than the open's, as any write's
        os.utime(p, ns=(st.st_atime_ns, st.st_mtime_ns + 10 ** 9))

    with pytest.raises(StoreError) as free:
        damage(clean)
        read_experiments(clean, ["b"])
    shutil.copy(store, clean)
    with kept_open(clean):
        assert [e.name for e in read_experiments(clean, ["b"])] == ["b"]   # kept, clean
        damage(clean)
        with pytest.raises(StoreError) as kept:
            read_experiments(clean, ["b"])
    assert str(kept.value) == str(free.value)
    assert "the store is damaged" in str(kept.value)


def test_a_format_1_store_is_not_kept_and_warns_at_every_read(tmp_path, opens):
    old = tmp_path / "v1.h5"
    shutil.copy(V1, old)

    def warned() -> int:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            list_experiments(old)
            read_experiments(old)
        return sum(issubclass(w.category, GtawidWarning) and "no checksums" in
                   str(w.message) for w in caught)

    free = warned()
    with kept_open(old):
        kept = warned()
    assert kept == free == 2 and len(opens) == 4


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")
def test_a_forked_child_opens_its_own_and_the_parent_reopens(store, opens):
    with kept_open(store):
        names = list_experiments(store)
        assert store_module._KEPT                   # kept in this process
        pid = os.fork()
        if pid == 0:                                # the child: its own handle, if any
            code = 1
            try:
                ok = (not store_module._KEPT and not store_module._KEEPING
                      and read_experiments(store, names[:1])[0].name == names[0])
                code = 0 if ok else 1
            finally:
                os._exit(code)
        _, status = os.waitpid(pid, 0)
        assert os.waitstatus_to_exitcode(status) == 0
        assert not store_module._KEPT               # closed before the fork
        list_experiments(store)
        list_experiments(store)
    assert opens == [str(store)] * 2
