"""The batch results file: thousands of fitted models, read one at a time.

``models.json`` is one JSON document: every reader parses all of it, which is right for a
handful of models and wrong for ten thousand (about 70 kB of JSON per weld). A batch
(``gtawid fit STORE --out results.h5``) writes this HDF5 file instead, laid out like the
experiment store (``format = "gtawid.batch/1"``)::

    /                        attrs: format = "gtawid.batch/1", created_by = "gtawid <v>"
    |                               operating_point  JSON {"current": 120.0, ...}
    |                               settings         JSON, as models.json's "settings"
    |                               summary          JSON {"welds", "fitted", "failed"}
    |                               process          JSON Process.to_dict(); absent: the
    |                                                paper's (the default)
    +-- models/              one scalar UTF-8 string dataset per model, in the order
    |   +-- <name>           written: the JSON of models.json's ``models.<name>`` entry
    |   +-- general            ({"experiments": [...], "outputs": {...}})
    +-- failed/              one scalar UTF-8 string dataset per weld that failed:
        +-- <name>             the reason (one line)

HDF5 rather than JSON Lines because a model is found by name in the file's own index
(the group's B-tree) and read alone, the other models' bytes never touched; JSON Lines
would need a second index file or a scan of every line before the one wanted. h5py is
already a dependency, ``h5ls``/``h5dump`` show the file, and it is written like the
store: to a temporary file renamed into place, with no timestamps, so the same batch
gives the same bytes.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gtawid import __version__
from gtawid.core.model import MODELS_FORMAT
from gtawid.errors import DataFileError, GtawidError
from gtawid.io.files import atomic_output, check_writable, existing_file

BATCH_FORMAT = "gtawid.batch/1"
"""The value of the root ``format`` attribute of a batch results file."""

BATCH_SUFFIXES = (".h5", ".hdf5")
"""``gtawid fit --out`` writes a batch results file for these suffixes, else models.json."""


def is_batch_path(path: str | os.PathLike) -> bool:
    """Whether ``gtawid fit --out path`` writes a batch results file (by its suffix)."""
    return Path(path).suffix.lower() in BATCH_SUFFIXES


def _encode(entry: Mapping[str, Any], where: str) -> str:
    try:
        return json.dumps(entry, allow_nan=False, separators=(",", ":"))
    except (TypeError, ValueError) as e:
        raise GtawidError(f"{where}: cannot be stored as JSON ({e})") from None


def _decode(raw: Any, where: str) -> Any:
    """One JSON value read from the file (every model is read through here)."""
    text = raw.decode("utf-8") if isinstance(raw, bytes) else str(raw)
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise DataFileError(f"{where}: not valid JSON ({e})") from None


class BatchWriter:
    """Write a batch results file model by model (a context manager).

    Models and failures are added as they are fitted; :meth:`close` writes the root
    attributes and renames the file into place. An exception inside the ``with`` block
    leaves no file (and any old one untouched).

    Parameters
    ----------
    path : path-like
        The file to write (refused if it exists, unless ``force``).
    force : bool
        Replace an existing file.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "b.h5"
    >>> with BatchWriter(p) as w:
    ...     w.add("a", {"experiments": ["a"], "outputs": {}})
    ...     w.fail("b", "too short")
    ...     w.attrs(operating_point={"current": 120.0}, settings={})
    >>> with BatchResults(p) as r:
    ...     r.names(), r.failed()
    (['a'], {'b': 'too short'})
    """

    def __init__(self, path: str | os.PathLike, force: bool = False) -> None:
        self.path = check_writable(path, force)
        self._force = force
        self._root: dict[str, Any] = {}
        self._done = 0
        self._vlen = None               # the string type and creation list, made once

    def __enter__(self) -> "BatchWriter":
        import h5py

        self._ctx = atomic_output(self.path, force=self._force, mode=None)
        tmp = self._ctx.__enter__()
        try:
            self._file = h5py.File(tmp, "w", track_order=True)
            self._models = self._file.create_group("models", track_order=True)
            self._failed = self._file.create_group("failed", track_order=True)
        except BaseException as e:
            self._ctx.__exit__(type(e), e, e.__traceback__)
            raise
        return self

    def _string(self, group: Any, name: str, text: str) -> None:
        """A scalar UTF-8 string dataset, as ``group.create_dataset(name, data=text,
        dtype=h5py.string_dtype("utf-8"), track_times=False)`` makes it, through h5py's
        low-level calls (one per model of a batch: the high-level layers cost as much
        as encoding the model's JSON)."""
        import h5py
        from h5py import h5d, h5p, h5s, h5t

        key = name.encode("utf-8")
        if group.id.links.exists(key):
            raise GtawidError(f"{self.path}: {name!r} written twice")
        if self._vlen is None:
            dtype = h5py.string_dtype("utf-8")
            dcpl = h5p.create(h5p.DATASET_CREATE)
            dcpl.set_obj_track_times(False)
            dcpl.set_attr_creation_order(0)             # h5py's default track_order
            self._vlen = (dtype, h5t.py_create(dtype, logical=True), dcpl)
        dtype, tid, dcpl = self._vlen
        dset = h5d.create(group.id, key, tid, h5s.create_simple(()), dcpl=dcpl)
        dset.write(h5s.ALL, h5s.ALL, np.array(text, dtype=dtype))

    def add(self, name: str, entry: Mapping[str, Any]) -> None:
        """Add model ``name``: its ``models.json`` entry (``experiments``, ``outputs``)."""
        self._string(self._models, name, _encode(entry, f"model {name!r}"))
        self._done += 1

    def fail(self, name: str, reason: str) -> None:
        """Record that weld ``name`` failed, and why (one line)."""
        self._string(self._failed, name, " ".join(str(reason).split()))

    def attrs(self, **values: Any) -> None:
        """Root attributes (JSON values) written on close, e.g. ``operating_point``."""
        self._root.update(values)

    def __exit__(self, kind, exc, tb) -> bool:
        error = None
        try:
            if kind is None:
                f = self._file
                f.attrs["format"] = BATCH_FORMAT
                f.attrs["created_by"] = f"gtawid {__version__}"
                for key, value in self._root.items():
                    f.attrs[key] = _encode(value, f"attribute {key!r}")
        except BaseException as e:
            error = e
        finally:
            self._file.close()
        if error is not None:
            self._ctx.__exit__(type(error), error, error.__traceback__)
            raise error
        return bool(self._ctx.__exit__(kind, exc, tb))


def _json(value: Any, indent: int) -> str:
    """``value`` as ``json.dumps(..., indent=2, allow_nan=False)`` writes it nested
    ``indent`` spaces deep: by :func:`_indented` (the same text: json's indenting encoder
    is pure Python, about 1.5x slower on models.json's entries), or by ``json.dumps``
    itself for a value :func:`_indented` leaves to it (so its errors are json's)."""
    try:
        return _indented(value, " " * indent, 0)
    except _NotPlain:
        return json.dumps(value, indent=2, allow_nan=False).replace("\n", "\n" + " " * indent)


class _NotPlain(Exception):
    """A value :func:`_indented` leaves to ``json.dumps``."""


_ENCODE_STR = json.encoder.encode_basestring_ascii     # json's own (C) string encoder
_FLOAT_REPR = float.__repr__                           # json's float text (finite)
_INF = float("inf")
_DEPTH = 64
"""Nesting beyond which :func:`_indented` leaves a value to ``json.dumps`` (which tells a
circular reference)."""
_LITERALS = {type(None): lambda v: "null", bool: lambda v: "true" if v else "false",
             int: int.__repr__, str: _ENCODE_STR}
"""json's text of the plain scalars other than floats, by exact type."""


def _indented(value: Any, pad: str, depth: int) -> str:
    """``json.dumps(value, indent=2, allow_nan=False)`` with every line after the first
    indented by ``pad``, for values of exactly the types JSON's own are read back as:
    str (``ensure_ascii``), None, bool, int, finite float, and lists, tuples and dicts
    with str keys of them, in order. Anything else (a subclass, numpy's scalars, a NaN
    or infinity, another key, nesting deeper than :data:`_DEPTH`) raises
    :class:`_NotPlain`, for ``json.dumps`` to write or refuse."""
    kind = type(value)
    if kind is float:
        if -_INF < value < _INF:
            return _FLOAT_REPR(value)
        raise _NotPlain
    if kind is dict or kind is list or kind is tuple:
        if not value:
            return "{}" if kind is dict else "[]"
        if depth >= _DEPTH:
            raise _NotPlain
        inner = pad + "  "
        if kind is not dict:
            items = [_FLOAT_REPR(v) if type(v) is float and -_INF < v < _INF
                     else _indented(v, inner, depth + 1) for v in value]
            return "[\n" + inner + (",\n" + inner).join(items) + "\n" + pad + "]"
        items = [(_ENCODE_STR(k) if type(k) is str else _not_plain()) + ": "
                 + (_FLOAT_REPR(v) if type(v) is float and -_INF < v < _INF
                    else _indented(v, inner, depth + 1))
                 for k, v in value.items()]
        return "{\n" + inner + (",\n" + inner).join(items) + "\n" + pad + "}"
    literal = _LITERALS.get(kind)
    if literal is None:
        raise _NotPlain
    return literal(value)


def _not_plain() -> str:
    raise _NotPlain


class ModelsWriter:
    """Write ``models.json`` model by model (a context manager): the bytes
    :func:`gtawid.io.models.write_models` writes for the whole document, without holding it.

    A value of an entry with a ``rows()`` method (the general model's covariance over one
    intercept per weld, :class:`gtawid.ident.pooled.StackedCovariance`) is written row by
    row, so memory stays that of one row. Written to a temporary file renamed into place
    on success (:func:`gtawid.io.files.atomic_output`); an exception leaves no file.

    Parameters
    ----------
    path : path-like
        ``models.json`` (refused if it exists, unless ``force``).
    operating_point : mapping of str to float
        The document's ``operating_point`` (A, mm).
    force : bool
        Replace an existing file.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "m.json"
    >>> doc = {"format": MODELS_FORMAT, "operating_point": {"current": 120.0},
    ...        "models": {"a": {"experiments": ["a"], "outputs": {}}}, "settings": {}}
    >>> with ModelsWriter(p, doc["operating_point"]) as w:
    ...     w.add("a", doc["models"]["a"])
    ...     w.attrs(settings={})
    >>> p.read_text() == json.dumps(doc, indent=2) + chr(10)
    True
    """

    def __init__(self, path: str | os.PathLike, operating_point: Mapping[str, float],
                 force: bool = False) -> None:
        self.path = check_writable(path, force)
        self._force = force
        self._op = dict(operating_point)
        self._root: dict[str, Any] = {}
        self._count = 0

    def __enter__(self) -> "ModelsWriter":
        self._ctx = atomic_output(self.path, force=self._force)
        self._fh = self._ctx.__enter__()
        try:                  # a failure here is the atomic write's, as in __exit__
            self._fh.write(f'{{\n  "format": {json.dumps(MODELS_FORMAT)},\n  '
                           f'"operating_point": {_json(self._op, 2)},\n  "models": {{')
        except BaseException as e:
            self._ctx.__exit__(type(e), e, e.__traceback__)
            raise
        return self

    def add(self, name: str, entry: Mapping[str, Any]) -> None:
        """Add model ``name``: its entry (``experiments``, ``outputs``)."""
        streamed: list[Any] = []

        def mark(value: Any) -> Any:
            if hasattr(value, "rows"):
                streamed.append(value)
                return f"\x00rows{len(streamed) - 1}\x00"
            if isinstance(value, Mapping):
                return {k: mark(v) for k, v in value.items()}
            return value

        try:
            text = _json(mark(entry), 4)
        except (TypeError, ValueError) as e:
            raise GtawidError(f"model {name!r}: cannot be stored as JSON ({e})") from None
        fh = self._fh
        fh.write(("\n" if self._count == 0 else ",\n") + f"    {json.dumps(name)}: ")
        for k, rows in enumerate(streamed):
            token = json.dumps(f"\x00rows{k}\x00")
            head, text = text.split(token, 1)
            fh.write(head)
            pad = head[head.rfind("\n") + 1:]
            pad = " " * (len(pad) - len(pad.lstrip(" ")))
            first = True
            for row in rows.rows():
                fh.write(("[\n" if first else ",\n") + pad + "  " + _json(row, len(pad) + 2))
                first = False
            fh.write("[]" if first else "\n" + pad + "]")
        fh.write(text)
        self._count += 1

    def fail(self, name: str, reason: str) -> None:
        """A models.json records no failed weld: a failure is an error."""
        raise GtawidError(f"weld {name!r} failed: {reason}")

    def attrs(self, **values: Any) -> None:
        """Keys written after ``models`` on close, in order (``settings``, ``process``)."""
        self._root.update(values)

    def __exit__(self, kind, exc, tb) -> bool:
        if kind is None:
            try:
                self._fh.write("\n  }" if self._count else "}")
                for key, value in self._root.items():
                    self._fh.write(f",\n  {json.dumps(key)}: {_json(value, 2)}")
                self._fh.write("\n}\n")
            except BaseException as e:
                self._ctx.__exit__(type(e), e, e.__traceback__)
                raise
        return bool(self._ctx.__exit__(kind, exc, tb))


class BatchResults:
    """Read a batch results file model by model (a context manager).

    Only what is asked for is read: :meth:`names` lists the index, :meth:`entry` reads one
    model's dataset, :meth:`iter_entries` one model at a time.

    Raises
    ------
    DataFileError
        The file is missing, not HDF5, or not a ``gtawid.batch/1`` file.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)

    def __enter__(self) -> "BatchResults":
        import h5py

        p = existing_file(self.path)
        if not h5py.is_hdf5(p):
            raise DataFileError(f"{p}: not an HDF5 file")
        self._file = h5py.File(p, "r")
        fmt = self._file.attrs.get("format")
        fmt = fmt.decode() if isinstance(fmt, bytes) else fmt
        if fmt != BATCH_FORMAT or not isinstance(self._file.get("models"), h5py.Group):
            self._file.close()
            raise DataFileError(f"{p}: format is {fmt!r}, expected a models file: a "
                                f"models.json ({MODELS_FORMAT!r}, from gtawid fit -o "
                                f"X.json) or a batch results file ({BATCH_FORMAT!r}, "
                                f"from gtawid fit -o X.h5)")
        return self

    def __exit__(self, *exc) -> None:
        self._file.close()

    def attr(self, key: str, default: Any = None) -> Any:
        """A root attribute, decoded from JSON (``operating_point``, ``settings``, ...)."""
        if key not in self._file.attrs:
            return default
        return _decode(self._file.attrs[key], f"{self.path}: attribute {key!r}")

    def names(self) -> list[str]:
        """The model names, in the order written (the welds, then ``general``)."""
        return list(self._file["models"].keys())

    def failed(self) -> dict[str, str]:
        """``{weld: reason}`` of the welds that failed."""
        g = self._file.get("failed")
        return {} if g is None else {k: g[k].asstr()[()] for k in g}

    def entry(self, name: str) -> dict:
        """Model ``name``'s entry (as in ``models.json``), read alone."""
        models = self._file["models"]
        if name not in models:
            have = self.names()
            raise DataFileError(f"{self.path}: no model {name!r}; have "
                                f"{', '.join(have[:5])}{', ...' if len(have) > 5 else ''} "
                                f"({len(have)} models)")
        value = _decode(models[name][()], f"{self.path}: models.{name}")
        if not isinstance(value, dict):
            raise DataFileError(f"{self.path}: models.{name}: expected an object")
        return value

    def iter_entries(self, names: Sequence[str] | None = None
                     ) -> Iterator[tuple[str, dict]]:
        """``(name, entry)`` for every model (or ``names``), one read at a time."""
        for name in (self.names() if names is None else names):
            yield name, self.entry(name)

    def document(self, names: Sequence[str]) -> dict:
        """A ``models.json`` document holding only the models ``names``."""
        doc = {"format": MODELS_FORMAT, "operating_point": self.attr("operating_point", {}),
               "models": {n: e for n, e in self.iter_entries(names)},
               "settings": self.attr("settings", {})}
        process = self.attr("process")
        if process is not None:
            doc["process"] = process
        return doc


def is_batch_file(path: str | os.PathLike) -> bool:
    """Whether ``path`` is an existing batch results file (an HDF5 file; models.json is
    JSON)."""
    import h5py

    p = Path(path)
    return p.is_file() and h5py.is_hdf5(p)


def failed_welds(path: str | os.PathLike) -> dict[str, str]:
    """``{weld: reason}`` of a batch file's failed welds (a models.json has none)."""
    if not is_batch_file(path):
        return {}
    with BatchResults(path) as r:
        return r.failed()
