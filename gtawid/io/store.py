"""The experiment store: one HDF5 file holding many experiments, checksummed.

The HDF5 schema (``format = "gtawid.store/2"``)::

    userblock (512 B, or the next power of two that holds it): the header, JSON padded
    |   with spaces: {"format": "gtawid.store/2", "bytes": <file size>,
    |                 "structure_sha256": <SHA-256 of the HDF5 bytes outside the chunks>,
    |                 "chunks": [[offset, length], ...]   (every dataset chunk, bytes),
    |                 "experiments": {"<name>": "<sha256>", ...}}   (in file order)
    /                                 attrs: format = "gtawid.store/2"
    |                                        created_by = "gtawid <version>"
    +-- experiments/                  one group per experiment, in the order written
        +-- <name>/                   attrs (JSON strings unless noted):
            |                           inputs           ["current", "arc_length"]
            |                           outputs          ["depression", "width"]
            |                           period           0.5  (a float, s)
            |                           units            {"t": "s", "current": "A", ...}
            |                           operating_point  {"current": 120.0, ...}
            |                           condition        {"position": "butt", ...}
            |                           attrs            {"source": "a.csv", "seed": 1, ...}
            |                           true_model       MAModel.to_dict() (simulated only)
            |                           process          Process.to_dict() (gtawid.core.process);
            |                                            absent: the paper's (the default)
            |                           sha256           hex digest (see :func:`digest`)
            +-- t            float64 (n,)          s, time from arc start
            +-- current      float64 (n,)          A, absolute   (one dataset per input,
            +-- arc_length   float64 (n,)          mm             in ``inputs`` order)
            +-- depression   float64 (n,)          pixel_y, NaN   (one dataset per output,
            +-- width        float64 (n,)          pixel_x, NaN    in ``outputs`` order)
            +-- measured     bool (n_outputs, n)   True where an output sample is measured

Every non-empty dataset is chunked with HDF5's Fletcher-32 filter, the file uses HDF5's
newest object format (checksummed metadata), and each experiment carries a SHA-256 of its
name, attributes and arrays, repeated in the header beside the file size and a SHA-256 of
the file's HDF5 structure (all bytes outside the data chunks), which is checked before
HDF5 parses a byte of it (a damaged B-tree can send HDF5 into an endless loop). Every
read verifies them all: a damaged, truncated or edited store is a :class:`StoreError` naming
the store and the experiment, never silently changed data nor an h5py traceback. Stores
of format ``gtawid.store/1`` (no header, no checksums) still read, with a
:class:`GtawidWarning`; rewriting them (``--append``) upgrades them.

Attributes hold only JSON strings and numbers (never pickle). Files are written
deterministically (no timestamps, creation order tracked), so the same experiments give
the same bytes; atomically (built in memory, written to a temporary file, renamed into
place), so a failed write (a full disk) never damages an existing store; and under an
exclusive lock (``.<name>.lock`` beside the store) held across read, write and rename,
so concurrent writers to one store never lose each other's experiments (``fcntl.flock``;
the lock file is removed when the writer is done). Readers take no
lock: the rename means they see the old store or the new one, never half of one.

CSV logs are read and written by :mod:`gtawid.io.logs`.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import math
import numbers
import os
import threading
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gtawid import __version__
from gtawid.errors import DataFileError, GtawidError, GtawidWarning, StoreError
from gtawid.io.files import existing_file, file_path_problem, hdf5_image, write_bytes
from gtawid.core.experiment import WELD_UNITS, Experiment
from gtawid.core.model import MAModel
from gtawid.core.process import Process, ProcessError, check_same_process, is_dimensionless
from gtawid.io.process import default_process_for, is_other_process, paper_process

if TYPE_CHECKING:
    import h5py
    import pandas as pd

UNITS = WELD_UNITS
"""Units of a weld that records no process (:data:`gtawid.core.experiment.WELD_UNITS`)."""

STORE_FORMAT = "gtawid.store/2"
"""The value of the root ``format`` attribute (and of the header) of a new store."""

LEGACY_FORMAT = "gtawid.store/1"
"""The format before checksums: still read, with a warning."""

LOCK_TIMEOUT = 60.0
"""Default seconds a writer waits for another writer's lock on the same store."""

_SIGNATURE = b"\x89HDF\r\n\x1a\n"
_RESERVED = ("t", "measured")
_JSON_ATTRS = ("units", "operating_point", "condition", "attrs")
_READ_ERRORS = (OSError, KeyError, ValueError, RuntimeError, OverflowError, MemoryError,
                UnicodeError)
"""What h5py and numpy raise on a damaged file (turned into a StoreError, one line).

TypeError and AttributeError are left out: they are the marks of a bug in the reader, which
must surface as a bug, not as a damaged store (3,000 random byte corruptions of a store
raised only OSError, KeyError and RuntimeError inside h5py)."""

log = logging.getLogger("gtawid")


# ----------------------------------------------------------------- validation

def _check_name(name: Any, where: str) -> None:
    if not isinstance(name, str) or not name or "/" in name or name in (".", ".."):
        raise StoreError(f"{where}: experiment name must be a non-empty string without "
                         f"'/', got {name!r}")


def _check_new_name(name: str, where: str) -> None:
    """A name written to a store must be one ``--experiments`` and ``--model`` can
    select (they split on commas and strip spaces): no comma, no space at either end
    (a store written before this rule is still read)."""
    if "," in name or name != name.strip():
        raise StoreError(f"{where}: experiment name {name!r} could not be selected "
                         f"(--experiments and --model split on ',' and strip spaces): "
                         f"give a name without a comma or surrounding spaces (gtawid "
                         f"load names each weld after its CSV file: rename the file)")


def _check_names(inputs: Sequence[Any], outputs: Sequence[Any], where: str) -> None:
    chans = list(inputs) + list(outputs)
    ok = (inputs and outputs and len(set(map(str, chans))) == len(chans)
          and all(isinstance(k, str) and k and "/" not in k and k not in _RESERVED
                  for k in chans))
    if not ok:
        raise StoreError(f"{where}: channel names must be unique non-empty strings, not "
                         f"'t' or 'measured'; got inputs {list(inputs)}, outputs "
                         f"{list(outputs)}")


def _check_experiment(e: Experiment, store: str) -> None:
    """Raise :class:`StoreError` unless the arrays and names of ``e`` fit the schema."""
    _check_name(e.name, store)
    where = f"{store}: experiment {e.name!r}"
    _check_names(e.input_names, e.output_names, where)
    if not (isinstance(e.period, numbers.Real) and math.isfinite(e.period)
            and e.period > 0):
        raise StoreError(f"{where}: period must be a number > 0 (s), got {e.period!r}")
    n = np.shape(e.t)[0] if np.ndim(e.t) == 1 else None
    for label, arr, rows in (("t", e.t, None), ("inputs", e.inputs, len(e.input_names)),
                             ("outputs", e.outputs, len(e.output_names)),
                             ("measured", e.measured, len(e.output_names))):
        want = (n,) if rows is None else (rows, n)
        if n is None or np.shape(arr) != want:
            raise StoreError(f"{where}: {label} must have shape "
                             f"{'(n,)' if rows is None else f'({rows}, n)'} with n = "
                             f"len(t); got {np.shape(arr)}")
    bad = ~np.isfinite(np.asarray(e.inputs, dtype=float))
    if bad.any():
        c, k = np.argwhere(bad)[0]
        raise StoreError(f"{where}: input {e.input_names[c]!r} is not finite at sample "
                         f"{k} (0-based): {float(e.inputs[c, k])!r}")
    if e.process is not None and (tuple(e.input_names) != e.process.input_names
                                  or tuple(e.output_names) != e.process.output_names):
        raise StoreError(f"{where}: channels {list(e.input_names)}, {list(e.output_names)} "
                         f"are not those of its process {e.process.describe()}: "
                         f"{list(e.process.input_names)}, {list(e.process.output_names)}")
    meas = np.asarray(e.measured, dtype=bool)
    bad = meas & ~np.isfinite(np.asarray(e.outputs, dtype=float))
    if bad.any():
        c, k = np.argwhere(bad)[0]
        raise StoreError(f"{where}: output {e.output_names[c]!r} is marked measured but "
                         f"not finite at sample {k} (0-based)")


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (tuple, set, frozenset)):
        return list(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def _to_json(obj: Any, where: str) -> str:
    try:
        return json.dumps(obj, allow_nan=False, default=_json_default)
    except (TypeError, ValueError) as e:
        raise StoreError(f"{where}: cannot be stored as JSON ({e})") from None


# ------------------------------------------------------------------- checksums

def digest(name: str, attrs: Mapping[str, Any],
           arrays: Iterable[tuple[str, np.ndarray]]) -> str:
    """The SHA-256 of one experiment as stored: its name, attributes and arrays.

    Hashed in this order: the name as JSON; each attribute ``key=value`` in key order
    (a float as :meth:`float.hex`, anything else as ``str``); each array's name, dtype,
    shape and C-order bytes. The ``sha256`` attribute itself is left out.

    Examples
    --------
    >>> digest("1", {"period": 0.5}, [("t", np.arange(3.0))])[:12]
    'db142afcaf09'
    """
    h = hashlib.sha256(json.dumps(name).encode())
    for key in sorted(k for k in attrs if k != "sha256"):
        v = attrs[key]
        text = float(v).hex() if isinstance(v, (float, np.floating)) else str(v)
        h.update(f"\n{key}={text}".encode("utf-8", "surrogateescape"))
    for label, arr in arrays:
        a = np.ascontiguousarray(arr)
        h.update(f"\n{label}:{a.dtype.str}:{a.shape}\n".encode("utf-8", "surrogateescape"))
        h.update(a.tobytes())
    return h.hexdigest()


def _one_line(err: BaseException) -> str:
    text = " ".join(str(err).split()) or type(err).__name__
    return text if len(text) <= 200 else text[:200] + "..."


# --------------------------------------------------------------------- writing

def _stored_form(e: Experiment) -> tuple[dict[str, Any], list[tuple[str, np.ndarray]]]:
    """The attributes and arrays of ``e`` exactly as written (see the module schema)."""
    where = f"experiment {e.name!r}"
    attrs: dict[str, Any] = {"inputs": json.dumps(list(e.input_names)),
                             "outputs": json.dumps(list(e.output_names)),
                             "period": float(e.period)}
    known = e.units
    units = {k: known.get(k, "") for k in ("t",) + tuple(e.input_names + e.output_names)}
    values = {"units": units, "operating_point": dict(e.operating_point),
              "condition": dict(e.condition), "attrs": dict(e.attrs)}
    for key in _JSON_ATTRS:
        attrs[key] = _to_json(values[key], f"{where} {key}")
    if e.true_model is not None:
        attrs["true_model"] = _to_json(e.true_model.to_dict(), f"{where} true_model")
    if is_other_process(e.process):
        attrs["process"] = _to_json(e.process.to_dict(), f"{where} process")
    arrays = [("t", np.asarray(e.t, dtype=np.float64))]
    arrays += list(zip(e.input_names + e.output_names,
                       np.vstack([e.inputs, e.outputs]).astype(np.float64)))
    arrays.append(("measured", np.asarray(e.measured, dtype=bool)))
    return attrs, arrays


def _write_experiment(parent: h5py.Group, e: Experiment) -> str:
    """Write one experiment as the group ``parent/<name>``; return its digest."""
    attrs, arrays = _stored_form(e)
    sha = digest(e.name, attrs, arrays)
    g = parent.create_group(e.name, track_order=True)
    for key, value in attrs.items():
        g.attrs[key] = value
    g.attrs["sha256"] = sha
    for label, data in arrays:
        checked = {"chunks": True, "fletcher32": True} if data.size else {}
        g.create_dataset(label, data=data, track_times=False, **checked)
    return sha


def _data_ranges(data: bytes) -> list[list[int]]:
    """The ``[offset, length]`` (bytes) of every dataset chunk of an HDF5 file image.

    Read through h5py's low-level calls (the image opened in memory, every object visited
    once by HDF5 itself): half the CPU of a visit through h5py's File and Dataset objects,
    which took a quarter of a store's build."""
    import h5py

    ranges = []
    fid = h5py.h5f.open_file_image(data)  # the image just built, in memory

    def collect(name: bytes, info: Any) -> None:
        if info.type != h5py.h5o.TYPE_DATASET:
            return
        dataset = h5py.h5d.open(fid, name)
        if dataset.get_create_plist().get_layout() == h5py.h5d.CHUNKED:
            for k in range(dataset.get_num_chunks()):
                chunk = dataset.get_chunk_info(k)
                ranges.append([int(chunk.byte_offset), int(chunk.size)])

    try:
        h5py.h5o.visit(fid, collect, info=True)
    finally:
        fid.close()
    return sorted(ranges)


def _structure_digest(data: bytes, userblock: int, ranges: Sequence[Sequence[int]]) -> str:
    """SHA-256 of the HDF5 part of a store (after the userblock) outside the chunks: its
    superblock, object headers, B-trees and heaps, checked before HDF5 parses them."""
    h, at = hashlib.sha256(), userblock
    for offset, length in ranges:
        h.update(data[at:offset])
        at = offset + length
    h.update(data[at:])
    return h.hexdigest()


def _header(data: bytes, userblock: int, index: Mapping[str, str]) -> bytes:
    ranges = _data_ranges(data)
    return json.dumps({"format": STORE_FORMAT, "bytes": len(data),
                       "structure_sha256": _structure_digest(data, userblock, ranges),
                       "chunks": ranges, "experiments": dict(index)}).encode()


def _fill(f: h5py.File, experiments: Sequence[Experiment]) -> dict[str, str]:
    """Write the store's groups into ``f``; return the ``{name: sha256}`` index."""
    f.attrs["format"] = STORE_FORMAT
    f.attrs["created_by"] = f"gtawid {__version__}"
    group = f.create_group("experiments", track_order=True)
    return {e.name: _write_experiment(group, e) for e in experiments}


def _chunk_sizes(experiments: Sequence[Experiment]) -> list[int]:
    """The stored size (bytes) of every dataset chunk :func:`_write_experiment` makes:
    h5py's chunk shape for ``chunks=True`` (``guess_chunk``), edge chunks stored whole,
    plus Fletcher-32's 4 bytes."""
    import h5py

    guess_chunk = h5py.filters.guess_chunk
    sizes = []
    for e in experiments:
        n = e.t.size
        if not n:
            continue
        shapes = [((n,), 8)] * (1 + len(e.input_names) + len(e.output_names))
        for shape, item in shapes + [(np.shape(e.measured), 1)]:
            chunk = guess_chunk(shape, None, item)
            count = math.prod(-(-s // c) for s, c in zip(shape, chunk))
            sizes += [math.prod(chunk) * item + 4] * count
    return sizes


def _header_floor(experiments: Sequence[Experiment]) -> int:
    """A lower bound of the header's length in any userblock (>= 512 B).

    Exact but for the digits of the file size and of the chunk offsets: the k-th chunk
    in file order starts past the userblock and k chunks, so at least at 512 + the sum
    of the k smallest chunk sizes, and the file is at least 512 B + all chunks long."""
    sizes = sorted(_chunk_sizes(experiments))
    text = len(json.dumps({"format": STORE_FORMAT, "bytes": 0, "structure_sha256": "0" * 64,
                           "chunks": [], "experiments": {e.name: "0" * 64
                                                         for e in experiments}}))
    before = 512
    for size in sizes:                       # "[offset, length]" and ", " between
        text += 4 + len(str(before)) + len(str(size)) + 2
        before += size
    return text - 1 + len(str(before)) - (2 if sizes else 0)


def _store_bytes(experiments: Sequence[Experiment]) -> bytes:
    """The whole store file, built in memory (so a disk error never reaches HDF5)."""
    # a userblock no larger than the header's lower bound would fail: start above it.
    # The build is then the one the doubling from 512 B ends with (the header's length
    # does not fall as the userblock grows: it only shifts the offsets), so the bytes do
    # not depend on the bound; a store of many welds is built once, not twice
    floor = _header_floor(experiments)
    userblock = 512
    while userblock <= floor:
        userblock *= 2
    while True:  # the header must fit the userblock, fixed before the file is built
        image, index = hdf5_image(lambda f: _fill(f, experiments), track_order=True,
                                  libver="latest", userblock_size=userblock)
        data = bytearray(image)
        head = _header(image, userblock, index)
        if len(head) < userblock:
            data[:userblock] = head + b" " * (userblock - len(head) - 1) + b"\n"
            return bytes(data)
        userblock = 1 << len(head).bit_length()


def check_store_target(path: str | os.PathLike, force: bool, append: bool) -> None:
    """Refuse to write a store over a directory, a path that names a folder (``d/``), a
    FIFO or device, or over a file without force or append."""
    problem = file_path_problem(path, "store file")
    if problem is not None:
        raise StoreError(problem)
    path = Path(path)
    if path.exists() and not (force or append):
        raise StoreError(f"{path} exists; use --force to overwrite or --append to add")


def lock_path(path: str | os.PathLike) -> Path:
    """The lock file of a store: ``.<name>.lock`` in the store's folder (it exists only
    while a writer holds the lock)."""
    p = Path(path)
    return p.with_name(f".{p.name}.lock")


def _try_lock(lock: Path) -> int | None:
    """An open descriptor holding ``flock(LOCK_EX)`` on the file now at ``lock``, or None
    when another process holds it. The holder unlinks the file before unlocking, so a
    descriptor locked on a file no longer at ``lock`` is let go and tried again."""
    import fcntl

    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return None
        except OSError:
            os.close(fd)
            raise
        try:
            here = os.stat(lock)
        except FileNotFoundError:
            here = None
        mine = os.fstat(fd)
        if here is not None and (here.st_dev, here.st_ino) == (mine.st_dev, mine.st_ino):
            return fd
        os.close(fd)  # the previous holder removed it as we locked it: take the new one


@contextlib.contextmanager
def store_lock(path: str | os.PathLike, timeout: float = LOCK_TIMEOUT) -> Iterator[None]:
    """Hold the exclusive write lock of the store ``path`` (``fcntl.flock`` on
    :func:`lock_path`), waiting up to ``timeout`` seconds for another writer.

    Raises
    ------
    StoreError
        ``timeout`` is not a number >= 0, the lock is not had in ``timeout`` seconds,
        or the lock file cannot be made (the folder is not writable).
    """
    import time

    if (isinstance(timeout, bool) or not isinstance(timeout, numbers.Real)
            or not timeout >= 0):
        raise StoreError(f"--lock-timeout must be a number >= 0 (s), got {timeout!r}")
    lock = lock_path(path)
    deadline, pause = time.monotonic() + float(timeout), 0.002
    try:
        lock.parent.mkdir(parents=True, exist_ok=True)
        while (fd := _try_lock(lock)) is None:
            if time.monotonic() >= deadline:
                raise StoreError(f"{path}: another writer held the store's lock {lock} "
                                 f"for {timeout:g} s; try again or raise --lock-timeout")
            time.sleep(pause)
            pause = min(2 * pause, 0.05)
    except OSError as e:
        raise StoreError(f"{path}: cannot take the store's lock {lock} "
                         f"({_one_line(e)})") from None
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            os.unlink(lock)
        os.close(fd)  # closing releases the flock


def write_experiments(path: str | os.PathLike, experiments: Iterable[Experiment], *,
                      force: bool = False, append: bool = False,
                      lock_timeout: float = LOCK_TIMEOUT) -> Path:
    """Write experiments to an HDF5 store atomically, under the store's lock.

    Parameters
    ----------
    path : path-like
        The store file.
    experiments : iterable of Experiment
        Written in the order given; names must be unique.
    force : bool, default False
        Replace an existing store; with ``append``, replace experiments of the same
        name (the others are kept, in place).
    append : bool, default False
        Keep the experiments already in the store and add these after them.
    lock_timeout : float, default :data:`LOCK_TIMEOUT`
        Seconds to wait for another writer of the same store (:func:`store_lock`).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    StoreError
        The file exists without ``force``/``append``, a name is already in the store
        (append without force), names repeat, an experiment does not fit the schema,
        the lock is not had in ``lock_timeout`` s, or the file cannot be written (the
        message names it and the cause; the old store is left as it was).

    Examples
    --------
    >>> import numpy as np, tempfile, pathlib
    >>> e = Experiment("1", 0.5, np.ones((2, 3)), np.zeros((2, 3)),
    ...                np.ones((2, 3), bool), np.arange(3) * 0.5)
    >>> p = write_experiments(pathlib.Path(tempfile.mkdtemp()) / "s.h5", [e])
    >>> list_experiments(p)
    ['1']
    """
    p = Path(path)
    new = list(experiments)
    if not new:
        raise StoreError(f"{p}: expected at least one experiment to write, got none")
    for e in new:
        _check_experiment(e, str(p))
        _check_new_name(e.name, str(p))
    names = [e.name for e in new]
    _check_one_process([], new, str(p))
    repeated = sorted({k for k in names if names.count(k) > 1})
    if repeated:
        raise StoreError(f"{p}: experiment names must be unique; repeated: "
                         f"{', '.join(map(repr, repeated))}")
    check_store_target(path, force, append)
    with store_lock(p, lock_timeout):
        check_store_target(p, force, append)  # again: another writer may have made it
        merged = new
        if append and p.exists():
            old = read_experiments(p, permitted_range=None)
            clash = [e.name for e in old if e.name in names]
            if clash and not force:
                raise StoreError(f"{p}: experiment {', '.join(map(repr, clash))} already "
                                 f"in the store; use --force to replace")
            by_name = {e.name: e for e in new}
            kept = [e for e in old if e.name not in by_name]
            _check_one_process(kept, new, str(p))
            merged = [by_name.get(e.name, e) for e in old]
            merged += [e for e in new if e.name not in clash]
        write_bytes(p, _store_bytes(merged), force=True)
    log.info("wrote %d experiment(s) to %s", len(merged), p)
    return p


def _check_one_process(old: Sequence[Experiment], new: Sequence[Experiment],
                       store: str) -> None:
    """One store, one process: when the process of any experiment is known (recorded, or
    the paper's for the paper's channels), every experiment has that same one."""
    def known(e: Experiment) -> Process | None:
        return e.process or default_process_for(e.input_names, e.output_names)

    everyone = [(e, known(e)) for e in list(old) + list(new)]
    first, process = next(((e, p) for e, p in everyone if p is not None), (None, None))
    if process is None:
        return
    what = "the store holds" if first in old else f"experiment {first.name!r} has"
    for e, p in everyone:
        if p != process:
            made = (f"records no process and its channels {list(e.input_names)}, "
                    f"{list(e.output_names)} are not the paper's" if p is None
                    else f"was made with process {p.describe()}")
            raise ProcessError(f"{store}: experiment {e.name!r} {made}, but {what} process "
                               f"{process.describe()}; one store holds one process "
                               f"(write another store)")


def store_process(experiments: Sequence[Experiment]) -> Process | None:
    """The process the experiments of one store record (None: none records one)."""
    return next((e.process for e in experiments if e.process is not None), None)


# --------------------------------------------------------------------- reading

def _attr_str(attrs: Mapping[str, Any], key: str, where: str) -> str:
    if key not in attrs:
        raise StoreError(f"{where} has no attribute {key!r}")
    v = attrs[key]
    if not isinstance(v, str):
        raise StoreError(f"{where}: attribute {key!r} must be a string, got {v!r}")
    return v


def _attr_json(attrs: Mapping[str, Any], key: str, where: str, kind: type) -> Any:
    text = _attr_str(attrs, key, where)
    try:
        value = json.loads(text)
    except json.JSONDecodeError as e:
        raise StoreError(f"{where}: attribute {key!r} is not valid JSON ({e})") from None
    if not isinstance(value, kind):
        raise StoreError(f"{where}: attribute {key!r} must be a JSON {kind.__name__}, "
                         f"got {text[:60]!r}")
    return value


def _attrs(obj: h5py.HLObject) -> dict[str, Any]:
    """The attributes of an HDF5 object, byte strings decoded, each value once.

    A scalar variable-length string or 64-bit float (what a store's experiment holds:
    nine attributes, read for every weld of a batch) is read through h5py's low-level
    calls (:func:`_scalar_attr`), its type told from the HDF5 type's class instead of a
    numpy dtype built for it; anything else through ``attrs`` (whose fixed-length
    strings come back as bytes, decoded here as UTF-8)."""
    from h5py import h5a, h5s

    out = {}
    manager = obj.attrs
    for key in manager:
        a = h5a.open(obj.id, key.encode("utf-8"))
        v = (_scalar_attr(a) if a.get_space().get_simple_extent_type() == h5s.SCALAR
             else None)
        if v is None:
            v = manager[key]
        out[key] = v.decode("utf-8", "surrogateescape") if isinstance(v, bytes) else v
    return out


_VLEN_TYPES: dict[int, tuple[Any, str]] = {}
"""Per HDF5 character set, the memory type a variable-length string attribute is read
with and the encoding it is decoded with (made once per process)."""


def _scalar_attr(a: Any) -> Any:
    """A scalar attribute (an AttrID) as ``attrs[key]`` reads it (a string decoded with
    its character set's encoding) when it is a variable-length string or a little-endian
    64-bit float; None for any other type (the caller reads it through ``attrs``)."""
    import h5py
    from h5py import h5t

    tid = a.get_type()
    kind = tid.get_class()
    if kind == h5t.STRING and tid.is_variable_str():
        cset = tid.get_cset()
        if cset not in _VLEN_TYPES:
            encoding = "utf-8" if cset == h5t.CSET_UTF8 else "ascii"
            _VLEN_TYPES[cset] = (h5t.py_create(h5py.string_dtype(encoding)), encoding)
        mtype, encoding = _VLEN_TYPES[cset]
        arr = np.empty((), object)
        a.read(arr, mtype=mtype)
        v = arr[()]
        return v.decode(encoding, "surrogateescape") if isinstance(v, bytes) else v
    if kind == h5t.FLOAT and tid.get_size() == 8 and tid.get_order() == h5t.ORDER_LE:
        arr = np.empty((), "<f8")
        a.read(arr)
        return arr[()]
    return None


def _read_header(p: Path, hashed: bool = True) -> dict[str, Any] | None:
    """The header of a format-2 store (its HDF5 userblock), checked against the file:
    its size and (``hashed``) the SHA-256 of its HDF5 structure. None for format 1."""
    with open(p, "rb") as fh:
        if fh.read(8) == _SIGNATURE:
            return None
        size, ub = p.stat().st_size, 512
        while ub < size:  # HDF5 looks for its superblock at 0, 512, 1024, 2048, ...
            fh.seek(ub)
            if fh.read(8) == _SIGNATURE:
                break
            ub *= 2
        else:
            raise StoreError(f"{p}: not an HDF5 file")
        fh.seek(0)
        raw = fh.read(ub)
    try:
        head = json.loads(raw.decode("utf-8").rstrip(" \n"))
        ok = (isinstance(head, dict) and head.get("format") == STORE_FORMAT
              and type(head.get("bytes")) is int and isinstance(head.get("experiments"), dict)
              and all(isinstance(v, str) for v in head["experiments"].values())
              and isinstance(head.get("structure_sha256"), str)
              and isinstance(head.get("chunks"), list)
              and all(isinstance(r, list) and len(r) == 2
                      and all(type(x) is int and x >= 0 for x in r) for r in head["chunks"])
              and head["chunks"] == sorted(head["chunks"]))
    except (UnicodeDecodeError, json.JSONDecodeError):
        ok = False
    if not ok:
        raise StoreError(f"{p}: not a gtawid store, or its header (the first {ub} bytes) "
                         f"is damaged")
    if head["bytes"] != size:
        names = ", ".join(map(repr, head["experiments"])) or "none"
        raise StoreError(f"{p}: is {size} bytes but was written as {head['bytes']}: "
                         f"truncated or damaged; experiments {names} cannot be read")
    if hashed and (_structure_digest(p.read_bytes(), ub, head["chunks"])
                   != head["structure_sha256"]):
        names = ", ".join(map(repr, head["experiments"])) or "none"
        raise StoreError(f"{p}: its HDF5 structure fails its SHA-256 checksum: the store "
                         f"is damaged; experiments {names} cannot be read")
    return head


@dataclass(frozen=True)
class StoreVersion:
    """A store checked whole once, so that the tasks of a batch can read parts of it.

    Checking a store's structure means hashing all of its HDF5 metadata, which grows with
    the number of experiments; a batch checks it once (:func:`store_version`) and hands this
    small value to its tasks (:func:`read_parts`). A task on the same machine that finds
    the file unchanged (the same device, inode, size and modification and change times)
    reads without hashing again; anywhere else (another machine, a file rewritten since)
    the task's process checks the whole store once more, requires the same structure
    digest, and remembers it for its later tasks. The data every task reads is still
    verified experiment by experiment (SHA-256 and Fletcher-32).

    Attributes
    ----------
    path : str
        The store, an absolute path (workers may run in another directory).
    stat : tuple of int
        ``(st_dev, st_ino, st_size, st_mtime_ns, st_ctime_ns)`` when it was checked.
    structure_sha256 : str or None
        The SHA-256 of its HDF5 structure (None: format 1, no checksums).
    """

    path: str
    stat: tuple[int, ...]
    structure_sha256: str | None


def _stat(p: Path) -> tuple[int, ...]:
    st = os.stat(p)
    return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)


_CHECKED: dict[tuple[str, tuple[int, ...]], str | None] = {}
"""Store versions this process checked whole for a :class:`StoreVersion` other than its
own stat (a worker on another machine): ``(path, stat) -> structure digest``."""


def _is_checked(p: Path, version: StoreVersion) -> bool:
    """Whether the file at ``p`` is the version checked (here or by this process)."""
    try:
        now = _stat(p)
    except OSError:
        return False
    return now == version.stat or _CHECKED.get((str(p), now), 0) == version.structure_sha256


def store_version(path: str | os.PathLike) -> tuple[StoreVersion, list[str], list[str | None]]:
    """Check a whole store once: its version, and its experiments' names and digests.

    Returns
    -------
    (StoreVersion, list of str, list of str or None)
        The version for :func:`read_parts`, the names in file order, and each one's SHA-256
        from the header (None for format 1).

    Raises
    ------
    StoreError
        As :func:`list_experiments`.
    """
    p = Path(os.path.abspath(existing_file(path, StoreError)))
    stat = _stat(p)
    with _open_store(p) as (f, index):
        names = list(f["experiments"].keys())
        kept = _KEPT.get(str(p))
        digest_ = (None if index is None else kept.digest if kept is not None
                   and kept.file is f else _read_header(p, hashed=False)["structure_sha256"])
    shas = [None] * len(names) if index is None else [index[n] for n in names]
    return StoreVersion(str(p), stat, digest_), names, shas


def read_parts(version: StoreVersion, names: Sequence[str], shas: Sequence[str | None]
               ) -> list[tuple[str, Experiment | str]]:
    """The experiments ``names`` of a checked store, or for each that cannot be read (a
    damaged group) the reason, in the order given; inputs outside the permitted range warn
    as in :func:`read_experiments`.

    Parameters
    ----------
    version : StoreVersion
        From :func:`store_version`.
    names, shas : sequence of str
        The experiments and their SHA-256 digests as :func:`store_version` gave them.

    Raises
    ------
    StoreError
        The store as a whole cannot be read here (missing, not readable, changed since it
        was checked): one error, not one per experiment.
    """
    p = Path(version.path)
    where = f"{p} (checked by the batch)"
    try:
        existing_file(p, StoreError)
        if not os.access(p, os.R_OK):
            raise StoreError(f"{p}: permission denied")
    except StoreError as e:
        raise StoreError(f"the store cannot be read where the task runs: {e}") from None
    out: list[tuple[str, Experiment | str]] = []
    with _open_store(p, version) as (f, _):
        group = f["experiments"]
        for name, sha in zip(names, shas):
            try:
                if name not in group:
                    raise StoreError(f"{where}: no experiment {name!r}")
                e = _read_experiment(group, name, str(p), sha)
            except StoreError as err:
                out.append((name, str(err)))
                continue
            process = e.process or paper_process()
            check_permitted_range(e.inputs, e.input_names, process.permitted_range,
                                  f"{p}: experiment {e.name!r}",
                                  units=None if e.process is None else e.process.units)
            out.append((name, e))
    return out


class _Kept:
    """A store's open handle kept by :func:`kept_open`: this process's (``pid``), checked
    when it was opened (the file's ``stat`` then, its header's ``index``, None for a
    handle a batch task opened trusting its version, and its structure ``digest``); the
    reads using it (``users``), and ``stale`` once it may serve no more (closed when
    its last user is done). A plain class: a dataclass costs the fit's start-up about
    1 ms to build."""

    __slots__ = ("file", "pid", "stat", "index", "digest", "users", "stale")

    def __init__(self, file: Any, pid: int, stat: tuple[int, ...],
                 index: dict[str, str] | None, digest: str, users: int = 0) -> None:
        self.file, self.pid, self.stat, self.index = file, pid, stat, index
        self.digest, self.users, self.stale = digest, users, False


_KEPT: dict[str, _Kept] = {}
"""The handles kept open, by the store's absolute path."""
_KEEPING: dict[str, int] = {}
"""The stores whose handles are kept (:func:`kept_open` blocks open, by absolute path)."""
_KEPT_LOCK = threading.RLock()


@contextlib.contextmanager
def kept_open(path: str | os.PathLike) -> Iterator[None]:
    """Within the block, this process reads the store at ``path`` through one open
    handle: every :func:`list_experiments`, :func:`read_experiments`,
    :func:`store_version` and :func:`read_parts` of it after the first opens nothing
    (the six-experiment fit opened the file 9 times: a listing, its first weld, the
    version, one per task).

    Nothing is opened until the first read, which checks the file as any read does (the
    header's size and structure SHA-256). A later read uses the handle only while the file
    is the one checked (the same device, inode, size and modification and change times,
    as for a batch task's :class:`StoreVersion`); a file written over since is opened and
    checked again (and a batch's version told it changed, as without the block). Every
    experiment read is still verified (its SHA-256 and Fletcher-32), however it is read.
    A format-1 store (no checksums) is not kept: it warns at each read as before. The
    handle is closed at the end of the outermost block of the store, and before this
    process forks (:func:`os.register_at_fork`: a worker opens its own).
    """
    key = os.path.abspath(path)
    with _KEPT_LOCK:
        _KEEPING[key] = _KEEPING.get(key, 0) + 1
    try:
        yield
    finally:
        with _KEPT_LOCK:
            _KEEPING[key] -= 1
            if not _KEEPING[key]:
                del _KEEPING[key]
                _release(key)


def _release(key: str) -> None:
    """Close the kept handle of ``key`` (or, while a read uses it, once it is done)."""
    kept = _KEPT.pop(key, None)
    if kept is None:
        return
    if kept.users:
        kept.stale = True
    else:
        _close_quietly(kept.file)


def _close_quietly(f) -> None:
    with contextlib.suppress(*_READ_ERRORS):  # read-only: nothing to lose
        f.close()


def _release_all_before_fork() -> None:
    with _KEPT_LOCK:
        for key in list(_KEPT):
            _release(key)


def _forget_all_in_child() -> None:
    global _KEPT_LOCK
    _KEPT.clear()           # the parent's handles, closed by it (or stale): not touched
    _KEEPING.clear()
    _KEPT_LOCK = threading.RLock()      # whichever thread held it is not in the child


if hasattr(os, "register_at_fork"):
    os.register_at_fork(before=_release_all_before_fork,
                        after_in_child=_forget_all_in_child)


def _kept_for(key: str, version: StoreVersion | None) -> _Kept | None:
    """The kept handle that may serve a read of ``key`` (at ``version``), counted as in
    use; None if there is none, or the file is no longer the one it was opened on."""
    with _KEPT_LOCK:
        kept = _KEPT.get(key)
        if kept is None or kept.pid != os.getpid() or kept.stale:
            return None
        try:
            if _stat(Path(key)) != kept.stat:
                return None
        except OSError:
            return None
        if (kept.index is None if version is None
                else kept.digest != version.structure_sha256):
            return None
        kept.users += 1
        return kept


def _done_with(kept: _Kept) -> None:
    with _KEPT_LOCK:
        kept.users -= 1
        if kept.stale and not kept.users:
            _close_quietly(kept.file)


@contextlib.contextmanager
def _open_store(p: Path, version: StoreVersion | None = None
                ) -> Iterator[tuple[h5py.File, dict[str, str] | None]]:
    """Open ``p`` read-only after checking it is a gtawid store.

    Yields the file and the header's ``{name: sha256}`` index (None for format 1, after
    warning that it carries no checksums). Closes the file whatever happens; an h5py or
    OS error anywhere inside becomes a one-line :class:`StoreError` naming ``p``.

    With ``version`` (a batch task) the structure is not hashed again when the file is
    that version (:class:`StoreVersion`), and the index is None then; else the file is
    checked whole and must have the version's structure digest.

    Within :func:`kept_open` of ``p`` the handle an earlier read opened and checked
    serves while the file is unchanged (:func:`_kept_for`), and a handle opened here is
    kept for the reads after instead of closed.
    """
    existing_file(p, StoreError)
    key = os.path.abspath(p)
    keeping = key in _KEEPING
    kept = _kept_for(key, version) if keeping else None
    f = None
    try:
        if kept is not None:
            f, index = kept.file, kept.index if version is None else None
        else:
            f, index, kept = _open_checked(p, version, keeping)
        yield f, index
    except StoreError:
        raise
    except (OSError, KeyError, RuntimeError) as e:  # h5py on a damaged file
        raise StoreError(f"{p}: cannot be read ({_one_line(e)})") from None
    finally:
        if kept is not None:
            _done_with(kept)
        elif f is not None:
            _close_quietly(f)


def _open_checked(p: Path, version: StoreVersion | None, keep: bool
                  ) -> tuple[h5py.File, dict[str, str] | None, _Kept | None]:
    """:func:`_open_store`'s own open and checks: the file, the header's index, and with
    ``keep`` (a format-2 store unchanged while it was checked and opened) the
    :class:`_Kept` entry that now holds it (in use once), else None."""
    import h5py

    stat = _stat(p)
    trusted = version is not None and _is_checked(p, version)
    head = None if trusted else _read_header(p)
    if version is not None and not trusted:
        got = None if head is None else head["structure_sha256"]
        if got != version.structure_sha256:
            raise StoreError(f"{p}: changed since the batch began (another store was "
                             f"written over it); run the batch again")
    legacy = head is None if version is None else version.structure_sha256 is None
    try:
        f = h5py.File(p, "r")
    except _READ_ERRORS as e:
        names = "" if head is None else (
            "; experiments " + (", ".join(map(repr, head["experiments"])) or "none")
            + " cannot be read")
        raise StoreError(f"{p}: cannot be opened as HDF5 ({_one_line(e)}){names}"
                         ) from None
    try:
        fmt = _attr_str(_attrs(f), "format", str(p))
        want = LEGACY_FORMAT if legacy else STORE_FORMAT
        if fmt != want:
            raise StoreError(f"{p}: format is {fmt!r}, expected {want!r}" + (
                f" (or {STORE_FORMAT!r}, with its header)" if legacy else ""))
        if not isinstance(f.get("experiments"), h5py.Group):
            raise StoreError(f"{p}: has no group '/experiments'")
        index = None if head is None else head["experiments"]
        if index is not None and list(f["experiments"].keys()) != list(index):
            raise StoreError(f"{p}: holds experiments {list(f['experiments'].keys())} but "
                             f"its header lists {list(index)}: the store is damaged")
        if legacy and version is None:
            warnings.warn(f"{p}: format {LEGACY_FORMAT} carries no checksums, so damage "
                          f"cannot be detected; rewrite it (e.g. gtawid load/simulate "
                          f"--append) for {STORE_FORMAT}", GtawidWarning, stacklevel=5)
        if version is not None and not trusted:
            if len(_CHECKED) >= 16:
                _CHECKED.clear()
            _CHECKED[(str(p), _stat(p))] = version.structure_sha256
        kept = None
        if keep and not legacy and _stat(p) == stat:
            kept = _Kept(f, os.getpid(), stat, index, version.structure_sha256
                         if head is None else head["structure_sha256"], users=1)
            with _KEPT_LOCK:
                key = os.path.abspath(p)
                if key not in _KEEPING:                 # the block ended meanwhile
                    kept = None
                else:
                    _release(key)                       # a file written over since
                    _KEPT[key] = kept
        return f, index, kept
    except BaseException:
        _close_quietly(f)
        raise


def _read_experiment(group: h5py.Group, name: str, store: str,
                     sha: str | None) -> Experiment:
    """Read and check one experiment group (see the module schema); with ``sha`` (the
    header's digest, format 2) verify its checksums."""
    import h5py

    where = f"{store}: experiment {name!r}"
    try:
        g = group[name]
        if not isinstance(g, h5py.Group):
            raise StoreError(f"{where} is not a group")
        attrs = _attrs(g)
        ins = tuple(_attr_json(attrs, "inputs", where, list))
        outs = tuple(_attr_json(attrs, "outputs", where, list))
        _check_names(ins, outs, where)
        arrays = {}
        for ds in ("t",) + ins + outs + ("measured",):
            d = _dataset(g, ds)
            if d is None:
                raise StoreError(f"{where} has no dataset {ds!r}")
            dtype = _dtype(d)
            if dtype.kind not in ("b" if ds == "measured" else "iuf"):
                raise StoreError(f"{where}: dataset {ds!r} must hold "
                                 + ("booleans" if ds == "measured" else "real numbers")
                                 + f", got dtype {dtype}")
            shape = d.shape
            if sha is not None and shape is not None and math.prod(shape) \
                    and not _fletcher32(d):
                raise StoreError(f"{where}: dataset {ds!r} has lost its Fletcher-32 "
                                 f"checksum filter: the store is damaged")
            try:
                arrays[ds] = _read_all(d, shape, dtype)
            except _READ_ERRORS as e:
                raise StoreError(f"{where}: dataset {ds!r} cannot be read, the store is "
                                 f"damaged ({_one_line(e)})") from None
    except StoreError:
        raise
    except _READ_ERRORS as e:
        raise StoreError(f"{where} cannot be read, the store is damaged "
                         f"({_one_line(e)})") from None
    if sha is not None:
        got = digest(name, attrs, arrays.items())
        if not (got == sha == attrs.get("sha256")):
            raise StoreError(f"{where} fails its SHA-256 checksum (stored {sha[:12]}, "
                             f"computed {got[:12]}): the store is damaged")
    return _experiment(name, attrs, arrays, ins, outs, where, store)


def _dataset(group: h5py.Group, name: str):
    """The dataset ``name`` of ``group`` (links followed, as ``group.get`` does) as
    h5py's low-level DatasetID: what a batch reads six of per weld, without the
    high-level object around each. None if there is no dataset of that name."""
    from h5py import h5d, h5o

    try:
        oid = h5o.open(group.id, name.encode("utf-8"))
    except KeyError:
        return None
    return oid if isinstance(oid, h5d.DatasetID) else None


_F8 = np.dtype("<f8")


def _dtype(d) -> np.dtype:
    """The numpy dtype of a dataset (a DatasetID) as ``d.dtype`` gives it, without
    building it from the HDF5 type when that is a little-endian 64-bit float (a store's
    arrays but ``measured``)."""
    from h5py import h5t

    tid = d.get_type()
    if (tid.get_class() == h5t.FLOAT and tid.get_size() == 8
            and tid.get_order() == h5t.ORDER_LE):
        return _F8
    return tid.dtype


def _fletcher32(d) -> bool:
    """Whether the dataset (a DatasetID) has the Fletcher-32 checksum filter."""
    from h5py import h5z

    return d.get_create_plist().get_filter_by_id(h5z.FILTER_FLETCHER32) is not None


def _read_all(d, shape: tuple[int, ...] | None, dtype: np.dtype | None = None) -> Any:
    """The whole dataset (a DatasetID) as ``dataset[()]`` reads it: an array of its
    shape and dtype (a scalar for a scalar dataset; ``dtype``, :func:`_dtype`'s, when the
    caller has it)."""
    import h5py
    from h5py import h5s

    if shape is None:                   # a null dataspace: h5py's own Empty
        return h5py.Dataset(d)[()]
    arr = np.empty(shape, _dtype(d) if dtype is None else dtype)
    if arr.size:
        d.read(h5s.ALL, h5s.ALL, arr)
    return arr if shape else arr[()]


def _experiment(name: str, attrs: Mapping[str, Any], arrays: Mapping[str, np.ndarray],
                ins: tuple[str, ...], outs: tuple[str, ...], where: str,
                store: str) -> Experiment:
    """Check the values read for one experiment and build it."""
    if "period" not in attrs:
        raise StoreError(f"{where} has no attribute 'period'")
    period = attrs["period"]
    if not (np.isscalar(period) and np.issubdtype(np.asarray(period).dtype, np.number)
            and not np.iscomplexobj(period)):
        raise StoreError(f"{where}: attribute 'period' must be a real number (s), "
                         f"got {period!r}")
    meta = {key: _attr_json(attrs, key, where, dict) for key in _JSON_ATTRS}
    _check_operating_point(meta["operating_point"], ins, where)
    t = np.asarray(arrays["t"], dtype=np.float64)
    if t.ndim != 1:
        raise StoreError(f"{where}: dataset 't' must be 1-D, got shape {t.shape}")
    for ds in ins + outs:
        if arrays[ds].shape != t.shape:
            raise StoreError(f"{where}: dataset {ds!r} has shape {arrays[ds].shape}, "
                             f"expected {t.shape} like 't'")
    if arrays["measured"].shape != (len(outs), t.shape[0]):
        raise StoreError(f"{where}: dataset 'measured' has shape "
                         f"{arrays['measured'].shape}, expected {(len(outs), t.shape[0])}")
    true_model = _typed_attr(attrs, "true_model", MAModel, DataFileError, where, None)
    process = _typed_attr(attrs, "process", Process, ProcessError, where,
                          default_process_for(ins, outs))
    e = Experiment(name=name, period=float(period),
                   inputs=np.vstack([arrays[k] for k in ins]).astype(np.float64),
                   outputs=np.vstack([arrays[k] for k in outs]).astype(np.float64),
                   measured=np.asarray(arrays["measured"], dtype=bool), t=t,
                   input_names=ins, output_names=outs, condition=meta["condition"],
                   true_model=true_model, operating_point=meta["operating_point"],
                   attrs=meta["attrs"], process=process)
    _check_experiment(e, store)
    return e


def _typed_attr(attrs: Mapping[str, Any], key: str, kind: type, error: type[Exception],
                where: str, default: Any) -> Any:
    """The JSON attribute ``key`` as ``kind.from_dict`` builds it (``default`` when absent);
    a malformed one is a :class:`StoreError`."""
    if key not in attrs:
        return default
    text = attrs[key]
    built = _TYPED.get((kind, text)) if isinstance(text, str) else None
    if built is not None:
        return built
    try:
        built = kind.from_dict(_attr_json(attrs, key, where, dict), f"{where}: {key}")
    except error as e:
        raise StoreError(str(e)) from None
    if len(_TYPED) >= 64:
        _TYPED.clear()
    _TYPED[(kind, text)] = built
    return built


_TYPED: dict[tuple[type, str], Any] = {}
"""The frozen objects (a true model, a process) :func:`_typed_attr` built, keyed by
their class and JSON text: the welds of a store mostly share them, so a batch parses and
checks each text once per process (errors are never kept: a malformed text raises for
every experiment that holds it, naming it)."""


def _check_operating_point(op: Mapping[str, Any], inputs: Sequence[str],
                           where: str) -> None:
    """The ``operating_point`` attribute: a finite number (A, mm) per stored input."""
    for k, v in op.items():
        if k in inputs and (isinstance(v, bool) or not isinstance(v, (int, float))
                            or not math.isfinite(v)):
            raise StoreError(f"{where}: attribute 'operating_point': {k!r} must be a "
                             f"finite number, got {v!r}")


def check_permitted_range(inputs: np.ndarray, names: Sequence[str],
                          permitted_range: Mapping[str, Sequence[float]], where: str,
                          strict: bool = False,
                          error: type[GtawidError] = DataFileError,
                          locate: Callable[[int], str] | None = None,
                          units: Mapping[str, str] | None = None) -> None:
    """Warn (or with ``strict`` raise ``error``) when an input leaves its permitted range.

    Parameters
    ----------
    inputs : ndarray, shape (len(names), n)
        Absolute inputs (A, mm); those named in ``permitted_range`` are checked.
    names : sequence of str
        The input names, one per row.
    permitted_range : mapping of str to (float, float)
        Inclusive bounds per input (the paper's ``process.permitted_range``).
    where : str
        What the message names first (a file, a store's experiment).
    strict : bool, default False
        Raise instead of warning (``load --strict``, ``simulate --strict``).
    error : GtawidError subclass
        Raised with ``strict``.
    locate : callable, optional
        ``locate(k)`` names the first sample outside in place of ``where`` and its index
        (e.g. a CSV's file and line).
    units : mapping of str to str, optional
        The unit of each input in the message (a process's ``units``); default the paper's.

    Examples
    --------
    >>> check_permitted_range(np.array([[120.0, 140.0]]), ["current"],
    ...                       {"current": (105, 135)}, "run.csv", strict=True)
    Traceback (most recent call last):
    ...
    gtawid.errors.DataFileError: run.csv: current 140 A at sample 1 (0-based) is outside the permitted range [105, 135] A (1 sample(s) outside)
    """
    names = list(names)
    for name, bounds in permitted_range.items():
        if name not in names:
            continue
        x = np.asarray(inputs)[names.index(name)]
        lo, hi = (float(b) for b in bounds)
        out = np.flatnonzero((x < lo) | (x > hi))
        if out.size:
            k, unit = out[0], (UNITS if units is None else units).get(name, "")
            unit = "" if is_dimensionless(unit) else f" {unit}"
            at = (f"{where}: {name} {x[k]:g}{unit} at sample {k} (0-based)" if locate is None
                  else f"{locate(k)}: {name} {x[k]:g}{unit}")
            msg = (f"{at} is outside the permitted range [{lo:g}, {hi:g}]{unit} "
                   f"({out.size} sample(s) outside)")
            if strict:
                raise error(msg)
            warnings.warn(msg, GtawidWarning, stacklevel=3)


_PAPER_RANGE = object()


def list_experiments(path: str | os.PathLike) -> list[str]:
    """The experiment names in a store, in file order.

    Raises
    ------
    StoreError
        The file is missing, not HDF5, not a gtawid store, or damaged.
    """
    p = Path(path)
    with _open_store(p) as (f, _):
        return list(f["experiments"].keys())


def read_experiments(path: str | os.PathLike, names: Sequence[str] | None = None, *,
                     permitted_range: Mapping[str, Sequence[float]] | None | object
                     = _PAPER_RANGE, process: Process | None = None,
                     process_from: str = "--process") -> list[Experiment]:
    """Read experiments from a store, in file order, verifying checksums and schema.

    Parameters
    ----------
    path : path-like
        The store file.
    names : sequence of str, optional
        Only these experiments (all when None); each must be in the store.
    permitted_range : mapping of str to (float, float), optional
        Inputs outside these bounds warn as ``gtawid load`` does
        (:func:`check_permitted_range`). Default: those of the process the store records
        (else of ``process``, else the paper's); None: no check.
    process : Process, optional
        The process the caller expects (``--process FILE``): a store that records another
        is a :class:`~gtawid.core.process.ProcessError` naming both; one that records
        none must have its channels. Experiments that record none take it.
    process_from : str
        Where ``process`` came from, for the message (a file).

    Returns
    -------
    list of Experiment

    Raises
    ------
    StoreError
        Naming the file (and the experiment) and what is wrong: missing file, not HDF5,
        wrong or missing ``format``, truncated, a checksum that does not match, unknown
        experiment, missing dataset or attribute, length mismatch, NaN in an input.
    """
    p = Path(path)
    with _open_store(p) as (f, index):
        group = f["experiments"]
        have = list(group.keys())
        unknown = [k for k in (names or ()) if k not in have]
        if unknown:
            raise StoreError(f"{p}: no experiment {', '.join(map(repr, unknown))}; "
                             f"have {', '.join(have) or 'none'}")
        wanted = have if names is None else [k for k in have if k in set(names)]
        out = [_read_experiment(group, name, str(p), None if index is None else index[name])
               for name in wanted]
    if process is not None:
        out = [_with_process(e, process, f"{p}: experiment {e.name!r}", process_from)
               for e in out]
    if permitted_range is _PAPER_RANGE:
        permitted_range = (store_process(out) or paper_process()).permitted_range
    for e in out:
        check_permitted_range(e.inputs, e.input_names, permitted_range or {},
                              f"{p}: experiment {e.name!r}",
                              units=None if e.process is None else e.process.units)
    return out


def _with_process(e: Experiment, process: Process, where: str, given_from: str
                  ) -> Experiment:
    """``e`` checked against the process asked for; one that records none takes it when
    its channels are the process's."""
    if e.process is not None:
        check_same_process(e.process, process, where, given_from)
        return e
    process.check_channels(e.input_names, e.output_names, where, given_from)
    return replace(e, process=process)


@dataclass(frozen=True)
class VerifiedExperiment:
    """One experiment checked by :func:`verify_store`.

    Parameters
    ----------
    name : str
        Experiment name.
    ok : bool
        Its checksums and schema check out.
    message : str
        ``"ok"`` with its SHA-256, or what is wrong (one line).
    """

    name: str
    ok: bool
    message: str


@dataclass(frozen=True)
class StoreVerification:
    """The result of :func:`verify_store`: one row per experiment, in file order."""

    path: str
    format: str
    experiments: tuple[VerifiedExperiment, ...]

    @property
    def ok(self) -> bool:
        return all(e.ok for e in self.experiments)

    @property
    def damaged(self) -> list[str]:
        return [e.name for e in self.experiments if not e.ok]

    def to_dict(self) -> dict[str, Any]:
        return {"path": self.path, "format": self.format, "ok": self.ok,
                "experiments": [asdict(e) for e in self.experiments]}

    def summary(self) -> str:
        """One line per experiment: ``<name>: ok ...`` or ``<name>: DAMAGED: ...``."""
        return "".join(f"{e.name}: {e.message if e.ok else 'DAMAGED: ' + e.message}\n"
                       for e in self.experiments)


def verify_store(path: str | os.PathLike) -> StoreVerification:
    """Check every experiment of a store: its checksums (format 2) and its schema.

    Raises
    ------
    StoreError
        The store as a whole cannot be read (missing, not a store, truncated, header
        damaged); a damaged experiment is a row, not an error.
    """
    p = Path(path)
    rows = []
    with _open_store(p) as (f, index):
        fmt = LEGACY_FORMAT if index is None else STORE_FORMAT
        group = f["experiments"]
        for name in list(group.keys()):
            sha = None if index is None else index[name]
            try:
                _read_experiment(group, name, str(p), sha)
            except StoreError as e:
                rows.append(VerifiedExperiment(name, False, str(e)))
                continue
            rows.append(VerifiedExperiment(
                name, True, "ok (no checksums: format 1)" if sha is None
                else f"ok, sha256 {sha[:16]}, Fletcher-32 on every dataset"))
    return StoreVerification(str(p), fmt, tuple(rows))


@dataclass(frozen=True)
class ExperimentInfo:
    """One row of :class:`StoreInfo`.

    Parameters
    ----------
    name : str
        Experiment name.
    samples : int
        Number of samples n.
    period : float
        Sampling period (s).
    measured : int
        Samples at which every output is measured.
    condition : str
        The welding condition as ``key=value`` pairs.
    source : str
        ``"simulated"`` when a true model is stored, else the ``source`` attribute.
    """

    name: str
    samples: int
    period: float
    measured: int
    condition: str
    source: str


@dataclass(frozen=True)
class StoreInfo:
    """What a store holds: one :class:`ExperimentInfo` per experiment, in file order."""

    path: str
    experiments: tuple[ExperimentInfo, ...]
    format: str = STORE_FORMAT
    process: Process | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"path": self.path, "format": self.format,
                "process": None if self.process is None else self.process.to_dict(),
                "experiments": [asdict(e) for e in self.experiments]}

    def heading(self) -> str:
        """``process 'name' (digest): description`` for a process other than the paper's
        (the paper's store reads as it always did), else ``""``."""
        p = self.process
        if not is_other_process(p):
            return ""
        return (f"process {p.describe()}: inputs {', '.join(p.input_names)}; outputs "
                f"{', '.join(p.output_names)}\n")

    def to_frame(self) -> pd.DataFrame:
        import pandas as pd

        cols = ["name", "samples", "period", "measured", "condition", "source"]
        return pd.DataFrame([asdict(e) for e in self.experiments], columns=cols)


def store_info(path: str | os.PathLike) -> StoreInfo:
    """Summarise a store (``gtawid info``): one row per experiment.

    Raises
    ------
    StoreError
        As :func:`read_experiments`.
    """
    rows = []
    experiments = read_experiments(path)
    fmt = LEGACY_FORMAT if _read_header(Path(path)) is None else STORE_FORMAT
    for e in experiments:
        cond = ", ".join(f"{k}={v}" for k, v in e.condition.items()) or "-"
        source = ("simulated" if e.true_model is not None
                  else str(e.attrs.get("source", "-")))
        rows.append(ExperimentInfo(e.name, e.n, e.period, e.n_measured, cond, source))
    return StoreInfo(str(path), tuple(rows), fmt, store_process(experiments))
