"""The experiment store: one HDF5 file holding many experiments.

The HDF5 schema (``format = "gtawid.store/1"``)::

    /                                 attrs: format = "gtawid.store/1"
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
            +-- t            float64 (n,)          s, time from arc start
            +-- current      float64 (n,)          A, absolute   (one dataset per input,
            +-- arc_length   float64 (n,)          mm             in ``inputs`` order)
            +-- depression   float64 (n,)          pixel_y, NaN   (one dataset per output,
            +-- width        float64 (n,)          pixel_x, NaN    in ``outputs`` order)
            +-- measured     bool (n_outputs, n)   True where an output sample is measured

Attributes hold only JSON strings and numbers (never pickle). Files are written
deterministically (no timestamps, creation order tracked), so the same experiments give
the same bytes, and atomically (a temporary file renamed into place), so a failed write
never damages an existing store.

CSV logs are read and written by :mod:`gtawid.io.logs`.
"""

from __future__ import annotations

import json
import logging
import math
import numbers
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pandas as pd

from gtawid import INPUTS, OUTPUTS, __version__
from gtawid.errors import DataFileError, StoreError
from gtawid.io.files import atomic_output
from gtawid.core.experiment import Experiment
from gtawid.core.model import MAModel

UNITS: dict[str, str] = {"t": "s", "current": "A", "arc_length": "mm",
                         "depression": "pixel_y", "width": "pixel_x",
                         "back_width": "pixel_x"}

STORE_FORMAT = "gtawid.store/1"
"""The value of the root ``format`` attribute of a store."""

_RESERVED = ("t", "measured")
_JSON_ATTRS = ("units", "operating_point", "condition", "attrs")

log = logging.getLogger("gtawid")


# ----------------------------------------------------------------- validation

def _check_name(name: Any, where: str) -> None:
    if not isinstance(name, str) or not name or "/" in name or name in (".", ".."):
        raise StoreError(f"{where}: experiment name must be a non-empty string without "
                         f"'/', got {name!r}")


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


# --------------------------------------------------------------------- writing

def _dataset(group: h5py.Group, name: str, data: np.ndarray) -> None:
    group.create_dataset(name, data=data, track_times=False)


def _write_experiment(parent: h5py.Group, e: Experiment) -> None:
    """Write one experiment as the group ``parent/<name>`` (see the module schema)."""
    where = f"experiment {e.name!r}"
    g = parent.create_group(e.name, track_order=True)
    g.attrs["inputs"] = json.dumps(list(e.input_names))
    g.attrs["outputs"] = json.dumps(list(e.output_names))
    g.attrs["period"] = float(e.period)
    units = {k: UNITS.get(k, "") for k in ("t",) + tuple(e.input_names + e.output_names)}
    values = {"units": units, "operating_point": dict(e.operating_point),
              "condition": dict(e.condition), "attrs": dict(e.attrs)}
    for key in _JSON_ATTRS:
        g.attrs[key] = _to_json(values[key], f"{where} {key}")
    if e.true_model is not None:
        g.attrs["true_model"] = _to_json(e.true_model.to_dict(), f"{where} true_model")
    _dataset(g, "t", np.asarray(e.t, dtype=np.float64))
    for name, row in zip(e.input_names + e.output_names,
                         np.vstack([e.inputs, e.outputs]).astype(np.float64)):
        _dataset(g, name, row)
    _dataset(g, "measured", np.asarray(e.measured, dtype=bool))


def check_store_target(path: Path, force: bool, append: bool) -> None:
    """Refuse to write a store over a directory, or over a file without force or append."""
    if path.is_dir():
        raise StoreError(f"{path} is a directory, expected a store file path")
    if path.exists() and not (force or append):
        raise StoreError(f"{path} exists; use --force to overwrite or --append to add")


def write_experiments(path: str | os.PathLike, experiments: Iterable[Experiment], *,
                      force: bool = False, append: bool = False) -> Path:
    """Write experiments to an HDF5 store atomically.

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

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    StoreError
        The file exists without ``force``/``append``, a name is already in the store
        (append without force), names repeat, or an experiment does not fit the schema.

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
    names = [e.name for e in new]
    repeated = sorted({k for k in names if names.count(k) > 1})
    if repeated:
        raise StoreError(f"{p}: experiment names must be unique; repeated: "
                         f"{', '.join(map(repr, repeated))}")
    check_store_target(p, force, append)
    merged = new
    if append and p.exists():
        old = read_experiments(p)
        clash = [e.name for e in old if e.name in names]
        if clash and not force:
            raise StoreError(f"{p}: experiment {', '.join(map(repr, clash))} already in "
                             f"the store; use --force to replace")
        by_name = {e.name: e for e in new}
        merged = [by_name.get(e.name, e) for e in old]
        merged += [e for e in new if e.name not in clash]
    with atomic_output(p, force=True, mode=None) as tmp:
        with h5py.File(tmp, "w", track_order=True) as f:
            f.attrs["format"] = STORE_FORMAT
            f.attrs["created_by"] = f"gtawid {__version__}"
            group = f.create_group("experiments", track_order=True)
            for e in merged:
                _write_experiment(group, e)
    log.info("wrote %d experiment(s) to %s", len(merged), p)
    return p


# --------------------------------------------------------------------- reading

def _attr_str(obj: h5py.HLObject, key: str, where: str) -> str:
    if key not in obj.attrs:
        raise StoreError(f"{where} has no attribute {key!r}")
    v = obj.attrs[key]
    if isinstance(v, bytes):
        v = v.decode("utf-8", "replace")
    if not isinstance(v, str):
        raise StoreError(f"{where}: attribute {key!r} must be a string, got {v!r}")
    return v


def _attr_json(g: h5py.Group, key: str, where: str, kind: type) -> Any:
    text = _attr_str(g, key, where)
    try:
        value = json.loads(text)
    except json.JSONDecodeError as e:
        raise StoreError(f"{where}: attribute {key!r} is not valid JSON ({e})") from None
    if not isinstance(value, kind):
        raise StoreError(f"{where}: attribute {key!r} must be a JSON {kind.__name__}, "
                         f"got {text[:60]!r}")
    return value


def _open_store(p: Path) -> h5py.File:
    """Open ``p`` read-only after checking it is a gtawid store."""
    if not p.is_file():
        raise StoreError(f"{p}: no such file")
    if not h5py.is_hdf5(p):
        raise StoreError(f"{p}: not an HDF5 file")
    try:
        f = h5py.File(p, "r")
    except OSError as e:
        raise StoreError(f"{p}: cannot be opened as HDF5 ({e})") from None
    try:
        fmt = _attr_str(f, "format", str(p))
        if fmt != STORE_FORMAT:
            raise StoreError(f"{p}: format is {fmt!r}, expected {STORE_FORMAT!r}")
        if not isinstance(f.get("experiments"), h5py.Group):
            raise StoreError(f"{p}: has no group '/experiments'")
    except StoreError:
        f.close()
        raise
    return f


def _read_experiment(g: h5py.Group, name: str, store: str) -> Experiment:
    """Read and check one experiment group (see the module schema)."""
    where = f"{store}: experiment {name!r}"
    ins = tuple(_attr_json(g, "inputs", where, list))
    outs = tuple(_attr_json(g, "outputs", where, list))
    _check_names(ins, outs, where)
    if "period" not in g.attrs:
        raise StoreError(f"{where} has no attribute 'period'")
    period = g.attrs["period"]
    if not (np.isscalar(period) and np.issubdtype(np.asarray(period).dtype, np.number)
            and not np.iscomplexobj(period)):
        raise StoreError(f"{where}: attribute 'period' must be a real number (s), "
                         f"got {period!r}")
    meta = {key: _attr_json(g, key, where, dict) for key in _JSON_ATTRS}
    _check_operating_point(meta["operating_point"], ins, where)
    for ds in ("t",) + ins + outs + ("measured",):
        if not isinstance(g.get(ds), h5py.Dataset):
            raise StoreError(f"{where} has no dataset {ds!r}")
        kind = g[ds].dtype.kind
        if kind not in ("b" if ds == "measured" else "iuf"):
            raise StoreError(f"{where}: dataset {ds!r} must hold "
                             + ("booleans" if ds == "measured" else "real numbers")
                             + f", got dtype {g[ds].dtype}")
    t = np.asarray(g["t"][()], dtype=np.float64)
    if t.ndim != 1:
        raise StoreError(f"{where}: dataset 't' must be 1-D, got shape {t.shape}")
    for ds in ins + outs:
        if g[ds].shape != t.shape:
            raise StoreError(f"{where}: dataset {ds!r} has shape {g[ds].shape}, "
                             f"expected {t.shape} like 't'")
    if g["measured"].shape != (len(outs), t.shape[0]):
        raise StoreError(f"{where}: dataset 'measured' has shape {g['measured'].shape}, "
                         f"expected {(len(outs), t.shape[0])}")
    true_model = None
    if "true_model" in g.attrs:
        try:
            true_model = MAModel.from_dict(_attr_json(g, "true_model", where, dict),
                                           f"{where}: true_model")
        except DataFileError as e:
            raise StoreError(str(e)) from None
    e = Experiment(name=name, period=float(period),
                   inputs=np.vstack([g[k][()] for k in ins]).astype(np.float64),
                   outputs=np.vstack([g[k][()] for k in outs]).astype(np.float64),
                   measured=np.asarray(g["measured"][()], dtype=bool), t=t,
                   input_names=ins, output_names=outs, condition=meta["condition"],
                   true_model=true_model, operating_point=meta["operating_point"],
                   attrs=meta["attrs"])
    _check_experiment(e, store)
    return e


def _check_operating_point(op: Mapping[str, Any], inputs: Sequence[str],
                           where: str) -> None:
    """The ``operating_point`` attribute: a finite number (A, mm) per stored input."""
    for k, v in op.items():
        if k in inputs and (isinstance(v, bool) or not isinstance(v, (int, float))
                            or not math.isfinite(v)):
            raise StoreError(f"{where}: attribute 'operating_point': {k!r} must be a "
                             f"finite number, got {v!r}")


def list_experiments(path: str | os.PathLike) -> list[str]:
    """The experiment names in a store, in file order.

    Raises
    ------
    StoreError
        The file is missing, not HDF5, or not a ``gtawid.store/1`` store.
    """
    p = Path(path)
    with _open_store(p) as f:
        return list(f["experiments"].keys())


def read_experiments(path: str | os.PathLike,
                     names: Sequence[str] | None = None) -> list[Experiment]:
    """Read experiments from a store, in file order, checking the schema.

    Parameters
    ----------
    path : path-like
        The store file.
    names : sequence of str, optional
        Only these experiments (all when None); each must be in the store.

    Returns
    -------
    list of Experiment

    Raises
    ------
    StoreError
        Naming the file and what is wrong: missing file, not HDF5, wrong or missing
        ``format``, unknown experiment, missing dataset or attribute, length mismatch,
        NaN in an input.
    """
    p = Path(path)
    with _open_store(p) as f:
        group = f["experiments"]
        have = list(group.keys())
        unknown = [k for k in (names or ()) if k not in have]
        if unknown:
            raise StoreError(f"{p}: no experiment {', '.join(map(repr, unknown))}; "
                             f"have {', '.join(have) or 'none'}")
        wanted = have if names is None else [k for k in have if k in set(names)]
        out = []
        for name in wanted:
            g = group[name]
            if not isinstance(g, h5py.Group):
                raise StoreError(f"{p}: experiment {name!r} is not a group")
            out.append(_read_experiment(g, name, str(p)))
    return out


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

    def to_dict(self) -> dict[str, Any]:
        return {"path": self.path, "format": STORE_FORMAT,
                "experiments": [asdict(e) for e in self.experiments]}

    def to_frame(self) -> pd.DataFrame:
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
    for e in read_experiments(path):
        cond = ", ".join(f"{k}={v}" for k, v in e.condition.items()) or "-"
        source = ("simulated" if e.true_model is not None
                  else str(e.attrs.get("source", "-")))
        rows.append(ExperimentInfo(e.name, e.n, e.period, e.n_measured, cond, source))
    return StoreInfo(str(path), tuple(rows))
