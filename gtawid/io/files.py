"""Safe file writing: never overwrite without ``force``, always write then rename.

Every file gtawid writes goes through :func:`atomic_output`: the content is written to a
temporary file in the target folder and moved into place with :func:`os.replace`, so a
failure part-way leaves the old file (or no file) and never a truncated one.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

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
        ``path`` exists and ``force`` is false, or ``path`` is a directory.
    """
    p = Path(path)
    if p.is_dir():
        raise GtawidError(f"{p} is a directory, expected a file path")
    if p.exists() and not force:
        raise GtawidError(f"{p} exists; use --force to overwrite it")
    return p


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike, force: bool = False,
                  mode: str = "w") -> Iterator[Any]:
    """Open a temporary file beside ``path``; rename it onto ``path`` on success.

    With ``mode=None`` the temporary *path* is yielded instead of an open file (for
    writers such as h5py that open the file themselves).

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
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    try:
        if mode is None:
            yield tmp
        else:
            newline = "" if "b" not in mode else None
            with open(tmp, mode, newline=newline) as fh:
                yield fh
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual mode
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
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


def write_json(path: str | os.PathLike, obj: Any, force: bool = False) -> Path:
    """Write ``obj`` as indented, key-ordered-as-given JSON atomically; returns the path."""
    return write_text(path, json.dumps(obj, indent=2, allow_nan=False) + "\n", force)
