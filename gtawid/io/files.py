"""Safe file writing: never overwrite without ``force``, always write then rename.

Every file gtawid writes goes through :func:`atomic_output`: the content is written to a
temporary file in the target folder and moved into place with :func:`os.replace`, so a
failure part-way leaves the old file (or no file) and never a truncated one. A failed
write (a full disk, a read-only folder) is one :class:`~gtawid.errors.GtawidError` line
naming the file and the cause; the temporary file is removed. HDF5 files are built in
memory (:func:`hdf5_image`) and written as bytes, so HDF5 itself never meets a disk
error (which it reports with tracebacks and, at close, can crash on).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import tempfile
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")

from gtawid.errors import GtawidError


def check_writable(path: str | os.PathLike, force: bool) -> Path:
    """Return ``path`` as a Path; raise if it exists and ``force`` is false.

    Parameters
    ----------
    path : path-like
        The file to be written.
    force : bool
        Allow replacing an existing file.

    Raises
    ------
    GtawidError
        ``path`` exists and ``force`` is false, ``path`` is a directory, or it is no
        regular file (a FIFO, a device, a socket: a file written here replaces what
        is at its path, so ``--force`` would replace the device node itself).
    """
    problem = file_path_problem(path)
    if problem is not None:
        raise GtawidError(problem)
    p = Path(path)
    if p.exists() and not force:
        raise GtawidError(f"{p} exists; use --force to overwrite it")
    return p


def file_path_problem(path: str | os.PathLike, what: str = "file") -> str | None:
    """Why ``path`` cannot be a file written here (a temporary file beside it renamed
    onto it), or None: it is a directory, it names a folder (``d/``: ``Path()`` drops
    the slash, so ``d`` would be written), or it is no regular file (a FIFO, a device,
    a socket: the rename would replace the node itself). ``what`` names the file
    (``"store file"``) in the message.

    >>> file_path_problem("x/", "store file")
    "x/ names a folder (it ends with '/'), expected a store file path"
    """
    p = Path(path)
    if p.is_dir():
        return f"{p} is a directory, expected a {what} path"
    if str(path).endswith(("/", os.sep)):
        return f"{path} names a folder (it ends with '/'), expected a {what} path"
    if p.exists() and not p.is_file():
        return (f"{p} is not a regular file (a FIFO, device or socket): gtawid writes a "
                f"file beside it and renames it into place; give a {what} path")
    return None


def _write_failed(target: Path, existed: bool, err: OSError) -> GtawidError:
    cause = " ".join(str(err).split()) or type(err).__name__
    kept = "the existing file is left as it was" if existed else "it was not written"
    return GtawidError(f"{target}: cannot be written ({cause}); {kept}")


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike, force: bool = False,
                  mode: str | None = "w") -> Iterator[Any]:
    """Open a temporary file beside ``path``; rename it onto ``path`` on success.

    A text ``mode`` writes UTF-8 whatever the locale.

    With ``mode=None`` the temporary *path* is yielded instead of an open file (for
    writers such as matplotlib that open the file themselves).

    Raises
    ------
    GtawidError
        ``path`` exists without ``force``, is a directory, or cannot be written: any
        :class:`OSError` while making, writing, closing or renaming the temporary file
        (e.g. ``[Errno 28] No space left on device``) becomes one line naming ``path``
        and the cause. The temporary file is removed and ``path`` is left as it was.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> with atomic_output(d / "a.txt") as f:
    ...     _ = f.write("hello")
    >>> (d / "a.txt").read_text()
    'hello'
    """
    target = check_writable(path, force)
    existed = target.exists()
    tmp = None
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp",
                                   dir=target.parent)
        os.close(fd)
        if mode is None:
            yield tmp
        else:
            text = "b" not in mode
            with open(tmp, mode, newline="" if text else None,
                      encoding="utf-8" if text else None) as fh:
                yield fh
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual mode
        os.replace(tmp, target)
    except OSError as e:
        raise _write_failed(target, existed, e) from None
    finally:
        if tmp is not None and os.path.exists(tmp):
            with contextlib.suppress(OSError):
                os.unlink(tmp)


def _umask() -> int:
    """The process's file mode creation mask (read without changing it for long)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_text(path: str | os.PathLike, text: str, force: bool = False) -> Path:
    """Write ``text`` to ``path`` atomically; returns the path."""
    with atomic_output(path, force) as fh:
        fh.write(text)
    return Path(path)


def write_bytes(path: str | os.PathLike, data: bytes, force: bool = False) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    with atomic_output(path, force, mode="wb") as fh:
        fh.write(data)
    return Path(path)


def hdf5_image(fill: Callable[[Any], T], **file_options: Any) -> tuple[bytes, T]:
    """Build an HDF5 file in memory: ``fill(h5py.File)`` writes it; returns its bytes
    (for :func:`write_bytes`) and what ``fill`` returned.

    Parameters
    ----------
    fill : callable
        Writes the groups, datasets and attributes into the open file.
    **file_options
        For :class:`h5py.File` (``track_order``, ``libver``, ``userblock_size``, ...).

    Examples
    --------
    >>> data, _ = hdf5_image(lambda f: f.create_dataset("x", data=[1.0, 2.0]))
    >>> data[:8] == b"\\x89HDF\\r\\n\\x1a\\n"
    True
    """
    import h5py

    buf = io.BytesIO()
    with h5py.File(buf, "w", **file_options) as f:
        result = fill(f)
    return buf.getvalue(), result


def write_json(path: str | os.PathLike, obj: Any, force: bool = False) -> Path:
    """Write ``obj`` as indented, key-ordered-as-given JSON atomically; returns the path."""
    return write_text(path, json.dumps(obj, indent=2, allow_nan=False) + "\n", force)


def existing_file(path: str | os.PathLike, error: type[GtawidError] | None = None) -> Path:
    """``path`` as a Path if it names an existing file, for the readers of input files.

    Raises
    ------
    DataFileError (or ``error``, e.g. :class:`~gtawid.errors.StoreError`)
        One line saying what is wrong: ``<path>: no such file``, ``<path>: is a directory,
        expected a file``, or an empty name (which :class:`~pathlib.Path` would read as
        the current directory).

    Examples
    --------
    >>> existing_file(tempfile.mkdtemp())  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    gtawid.errors.DataFileError: ...: is a directory, expected a file
    """
    from gtawid.errors import DataFileError

    error = error or DataFileError
    if str(path) == "":
        raise error("an empty file name was given, expected a file")
    p = Path(path)
    if p.is_dir():
        raise error(f"{p}: is a directory, expected a file")
    if not p.is_file():
        raise error(f"{p}: no such file")
    return p


def same_path(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """``a`` and ``b`` name one file: the same absolute path, or (both existing) the same
    file through a link."""
    pa, pb = Path(a), Path(b)
    if pa.resolve() == pb.resolve():
        return True
    try:
        return pa.exists() and pb.exists() and os.path.samefile(pa, pb)
    except OSError:
        return False


def _named(paths: dict[str, str | os.PathLike | None]) -> list[tuple[str, str | os.PathLike]]:
    """The (name, path) pairs of the paths given (not None, not empty)."""
    return [(k, v) for k, v in paths.items() if v is not None and str(v) != ""]


def write_each(writes: Iterable[Callable[[], Path]]) -> list[Path]:
    """Call each writer (each writes one file, atomically, and returns its path) in
    turn: the paths written. When one fails, its one-line error also names the files
    the writers before it wrote (they stay: each is complete), so that a message never
    says less was written than was.

    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> def bad():
    ...     raise GtawidError(f"{d / 'b'}: cannot be written (disk full); it was not written")
    >>> try:
    ...     write_each([lambda: write_text(d / "a", "x"), bad])
    ... except GtawidError as e:
    ...     print(str(e).endswith(f"it was not written; written before it: {d / 'a'}"))
    True
    """
    done: list[Path] = []
    for write in writes:
        try:
            done.append(write())
        except GtawidError as e:
            if not done:
                raise
            raise GtawidError(f"{e}; written before it: {', '.join(map(str, done))}") \
                from None
    return done


def check_distinct_paths(outputs: dict[str, str | os.PathLike | None],
                         inputs: dict[str, str | os.PathLike | None] | None = None) -> None:
    """Refuse, before any work, an output file that is also an input or another output.

    Without this check a command would write the first output and then refuse the second
    as existing (or, with ``--force``, replace it), or replace its own input.

    Parameters
    ----------
    outputs, inputs : dict of str to path-like or None
        The files written and read, keyed by what names them on the command line
        (``"--out"``, ``"--report"``, ``"STORE"``); None entries (not given) are skipped.

    Raises
    ------
    GtawidError
        ``--report same.json is also --out: give each output its own file``, or
        ``--out self.h5 is also the input STORE: write the result elsewhere``.

    Examples
    --------
    >>> check_distinct_paths({"--out": "a.json", "--report": "b.md"}, {"STORE": "s.h5"})
    >>> check_distinct_paths({"--out": "a.json", "--report": "./a.json"})
    Traceback (most recent call last):
    ...
    gtawid.errors.GtawidError: --report ./a.json is also --out: give each output its own file
    """
    given, read = _named(outputs), _named(inputs or {})
    for i, (name, path) in enumerate(given):
        for other, was in read:
            if same_path(path, was):
                raise GtawidError(f"{name} {path} is also the input {other}: write the "
                                  f"result elsewhere")
        for other, was in given[:i]:
            if same_path(path, was):
                raise GtawidError(f"{name} {path} is also {other}: give each output its "
                                  f"own file")
