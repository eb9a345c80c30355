"""Result files of time series (``online.h5``, the closed-loop ``run.h5``): one HDF5 writer.

A series file holds named groups of equal-purpose arrays (one group per experiment or per
run), JSON attributes on the root and on each group, and nothing else::

    /                      attrs: format = "<kind>/1", created_by, settings (JSON) ...
    +-- <group>/           attrs: JSON strings (metadata of this experiment or run)
        +-- <dataset>      float64 or bool arrays, any shape, in the order given

Writes are atomic (temporary file renamed into place) and never overwrite an existing file
without ``force``. Reads return plain dicts of numpy arrays and decoded attributes.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gtawid import __version__
from gtawid.errors import DataFileError
from gtawid.io.files import check_writable, hdf5_image, write_bytes


@dataclass(frozen=True)
class SeriesGroup:
    """One group of a series file: its arrays and its decoded JSON attributes."""

    name: str
    data: Mapping[str, np.ndarray]
    attrs: Mapping[str, Any]


@dataclass(frozen=True)
class SeriesFile:
    """A whole series file: its format, root attributes and groups (in written order)."""

    format: str
    attrs: Mapping[str, Any]
    groups: Mapping[str, SeriesGroup]


def _json(value: Any, where: str) -> str:
    try:
        return json.dumps(value, allow_nan=False, default=_default)
    except (TypeError, ValueError) as e:
        raise DataFileError(f"{where}: attribute is not JSON-serialisable ({e})") from None


def _default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"{type(obj).__name__} is not JSON-serialisable")


def write_series(path: str | os.PathLike, fmt: str, groups: Mapping[str, SeriesGroup],
                 attrs: Mapping[str, Any] | None = None, *, force: bool = False) -> Path:
    """Write a series file atomically.

    Parameters
    ----------
    path : path-like
        The ``.h5`` file to write.
    fmt : str
        The root ``format`` attribute, e.g. ``"gtawid.online/1"``.
    groups : mapping of str to SeriesGroup
        Written in the order given; each dataset is stored with gzip compression and the
        Fletcher-32 checksum filter.
    attrs : mapping, optional
        Root attributes, each stored as a JSON string.
    force : bool, default False
        Replace an existing file.

    Returns
    -------
    Path
        ``path``.
    """
    p = check_writable(path, force)

    def fill(f: Any) -> None:
        f.attrs["format"] = fmt
        f.attrs["created_by"] = f"gtawid {__version__}"
        for key, value in (attrs or {}).items():
            f.attrs[key] = _json(value, f"{p}: attribute {key!r}")
        for name, group in groups.items():
            g = f.create_group(name, track_order=True)
            for key, value in group.attrs.items():
                g.attrs[key] = _json(value, f"{p}: {name}: attribute {key!r}")
            for key, array in group.data.items():
                a = np.asarray(array)
                chunked = a.ndim > 0 and a.size > 0
                g.create_dataset(key, data=a, chunks=True if chunked else None,
                                 compression="gzip" if chunked else None,
                                 fletcher32=chunked)

    # built in memory, then written atomically: a disk error never reaches HDF5
    return write_bytes(p, hdf5_image(fill, track_order=True)[0], force)


def read_series(path: str | os.PathLike, fmt: str | None = None) -> SeriesFile:
    """Read a series file written by :func:`write_series`.

    Parameters
    ----------
    path : path-like
        The file.
    fmt : str, optional
        The expected ``format``; another format is a :class:`DataFileError`.

    Raises
    ------
    DataFileError
        The file is missing, not HDF5, corrupted (a checksum fails), or of another format.
    """
    import h5py

    p = Path(path)
    if not p.is_file():
        raise DataFileError(f"{p}: no such file")
    try:
        with h5py.File(p, "r") as f:
            got = f.attrs.get("format")
            got = got.decode() if isinstance(got, bytes) else got
            if fmt is not None and got != fmt:
                raise DataFileError(f"{p}: format is {got!r}, expected {fmt!r}")
            root = {k: json.loads(v) for k, v in f.attrs.items()
                    if k not in ("format", "created_by")}
            groups = {}
            for name, g in f.items():
                data = {k: np.asarray(d[()]) for k, d in g.items()}
                meta = {k: json.loads(v) for k, v in g.attrs.items()}
                groups[name] = SeriesGroup(name, data, meta)
    except DataFileError:
        raise
    except (OSError, KeyError, ValueError) as e:  # h5py reports damage as these
        raise DataFileError(f"{p}: unreadable series file ({' '.join(str(e).split())})"
                            ) from None
    return SeriesFile(str(got), root, groups)
