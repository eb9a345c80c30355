"""CSV logs: the file format, reading and validating a log, writing one back.

The CSV format: one experiment per file, the file stem names it. The first non-blank line
is a header; every further non-blank line is one sample, with as many fields as the header.
Cells are stripped of spaces and parsed by :func:`pandas.to_numeric` (decimal numbers in
ASCII; ``nan`` is a missing value); the file is UTF-8 text (a byte-order mark is allowed).
One rule, :func:`~gtawid.core.cells.parse_cells`, reads every cell, here and in ``gtawid online --follow``:
an empty or NaN output cell is a missing measurement; an infinite one (``inf``) is an
error, as in time and inputs, where an empty or NaN cell is an error too.

Columns of the paper's process (:data:`CSV_COLUMNS`, in the order :func:`export_csv` writes
them); with another process (``process=``), ``t`` then its inputs and outputs, by name::

    t            s        time from arc start; required, finite
    current      A        absolute input; required, finite
    arc_length   mm       absolute input; required, finite
    depression   pixel_y  output; an empty or NaN cell is a missing measurement
    width        pixel_x  output; an empty or NaN cell is a missing measurement

Other columns are ignored; ``columns`` maps a canonical column to a file column of
another name (``{"current": "I_A"}``), and a header may not repeat a column. Time must
increase strictly and be uniformly sampled: every interval within ``tolerance``
(relative, default 0.01) of the period, which is given or else the median interval
(to 12 significant digits). A file needs at least ``min_samples`` (default 20) samples.
Inputs outside a ``permitted_range`` give a :class:`~gtawid.errors.GtawidWarning`, or an
error with ``strict``. An excitation design (``inputs_only``) may lack the output columns.

Every problem is a :class:`~gtawid.errors.DataFileError` of one line naming the file,
the file line (1-based, the header is line 1) or the column, and what is wrong.

This module owns the CSV side: :func:`read_csv` (one file), :func:`export_csv` (one
experiment, lossless), :func:`load_csvs` (many files into a store, all or nothing),
:func:`export_store` (a store to one file per experiment) and :func:`log_lines` (the
lines of a log as it grows, for ``gtawid online --follow``). The HDF5 store itself is
:mod:`gtawid.io.store`.
"""

from __future__ import annotations

import csv
import os
import sys
import warnings
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from gtawid import CSV_COLUMNS, INPUTS, OUTPUTS, defaults
from gtawid.core.cells import parse_cells
from gtawid.core.process import Process
from gtawid.core.validate import check_int, check_real
from gtawid.errors import DataFileError, GtawidError, GtawidWarning
from gtawid.io.files import atomic_output, check_writable, write_each
from gtawid.io.store import (LOCK_TIMEOUT, UNITS, Experiment, check_permitted_range,
                             check_store_target, read_experiments, write_experiments)


def _not_utf8(source: str | os.PathLike) -> DataFileError:
    """The error of a log that is not UTF-8 text (a binary file, a bad byte); a gtawid
    store under another name (``excite --out design.csv`` writes one) is said to be
    one."""
    try:
        with open(source, "rb") as fh:
            head = fh.read(1024)
    except OSError:
        head = b""
    if head.startswith(b'{"format": "gtawid.store'):
        return DataFileError(f"{source}: a gtawid store (HDF5), not a CSV log (gtawid "
                             "excite --out writes a store; --csv writes a CSV)")
    if b"\x89HDF\r\n\x1a\n" in head:
        return DataFileError(f"{source}: an HDF5 file, not a CSV log")
    return DataFileError(f"{source}: not a UTF-8 text file")


def open_log(source: str) -> tuple[TextIO, str]:
    """The log ``gtawid online --follow`` reads, open as text, and the name its errors
    give: a CSV file, or standard input for ``"-"`` (``<stdin>``). A file that cannot be
    opened is a :class:`~gtawid.errors.DataFileError` naming it."""
    if source == "-":
        return sys.stdin, "<stdin>"
    try:
        return open(source, encoding="utf-8-sig"), source
    except OSError as e:
        raise DataFileError(f"--follow {source}: cannot open ({e.strerror})") from None


def log_lines(handle: TextIO, source: str) -> Iterator[str]:
    """The lines of an open text log (a file or standard input) as they arrive, until
    ``handle.readline()`` returns ``''``; a byte that is not UTF-8 is the
    :class:`~gtawid.errors.DataFileError` :func:`read_csv` raises, naming ``source``.

    >>> import io
    >>> list(log_lines(io.StringIO("t,current\\n0,120\\n"), "log.csv"))
    ['t,current\\n', '0,120\\n']
    """
    try:
        yield from iter(handle.readline, "")
    except UnicodeDecodeError:
        raise _not_utf8(source) from None


def _read_rows(p: Path, canonical: Sequence[str] = CSV_COLUMNS
               ) -> tuple[list[str], list[tuple[int, list[str]]]]:
    """The header and the non-blank data rows of a CSV file, with their file lines."""
    if not p.is_file():
        raise DataFileError(f"{p}: no such file")
    try:
        with open(p, newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh)
            rows = [(reader.line_num, [c.strip() for c in r]) for r in reader
                    if any(c.strip() for c in r)]
    except UnicodeDecodeError:
        raise _not_utf8(p) from None
    except csv.Error as e:
        raise DataFileError(f"{p}: not a valid CSV file ({e})") from None
    if not rows:
        raise DataFileError(f"{p}: empty file; expected a header line with columns "
                            f"{', '.join(canonical)}")
    header = rows[0][1]
    for line, row in rows[1:]:
        if len(row) != len(header):
            raise DataFileError(f"{p} line {line}: {len(row)} fields, the header has "
                                f"{len(header)}")
    return header, rows[1:]


def _is_number_or_empty(cell: str) -> bool:
    """Whether a header cell is a number or empty (a line of data, not of names)."""
    try:
        float(cell)
    except ValueError:
        return not cell.strip()
    return True


def _column_index(p: Path, header: list[str], columns: Mapping[str, str] | None,
                  optional: Sequence[str] = (), canonical: Sequence[str] = CSV_COLUMNS
                  ) -> dict[str, tuple[int, str]]:
    """Map each canonical column to (position in the file, label for messages).

    Columns in ``optional`` may be absent from the header; they are left out."""
    columns = dict(columns or {})
    unknown = sorted(set(columns) - set(canonical))
    if unknown:
        raise DataFileError(f"columns: unknown column {', '.join(map(repr, unknown))}; "
                            f"expected one of {', '.join(canonical)}")
    needed = [columns.get(c, c) for c in canonical if c not in optional]
    if (all(_is_number_or_empty(h) for h in header)      # a line of data, and it is
            and any(c not in header for c in needed)):   # not a header --column maps
        raise DataFileError(f"{p} line 1: no header (the line holds numbers): the first "
                            f"line must name the columns ({', '.join(canonical)})")
    repeated = sorted({h for h in header if header.count(h) > 1})
    if repeated:
        raise DataFileError(f"{p} line 1: column {', '.join(map(repr, repeated))} "
                            f"appears more than once in the header")
    index = {}
    for canon in canonical:
        col = columns.get(canon, canon)
        if col not in header and canon in optional:
            continue
        if col not in header:
            raise DataFileError(f"{p}: no column {col!r}"
                                + (f" for {canon}" if col != canon else "")
                                + f" (header: {', '.join(header)})")
        index[canon] = (header.index(col), col if col == canon else f"{col} ({canon})")
    return index


def _parse_column(p: Path, rows: list[tuple[int, list[str]]], pos: int, label: str,
                  may_miss: bool) -> np.ndarray:
    """One column as floats (:func:`parse_cells`); a bad cell is an error naming the
    file line."""
    x, problem = parse_cells([row[pos] for _, row in rows], may_miss)
    if problem is not None:
        k, what = problem
        raise DataFileError(f"{p} line {rows[k][0]}: column {label!r}: {what}")
    return x


def _check_time(p: Path, t: np.ndarray, lines: list[int], period: float | None,
                tolerance: float) -> float:
    """Check strictly increasing, uniform sampling; return the period (s)."""
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        k = bad[0] + 1
        raise DataFileError(f"{p} line {lines[k]}: time {float(t[k])!r} s is not greater "
                            f"than the previous {float(t[k - 1])!r} s (time must increase "
                            f"strictly)")
    est = float(f"{np.median(dt):.12g}") if period is None else float(period)
    bad = np.flatnonzero(np.abs(dt - est) > tolerance * est)
    if bad.size:
        k = bad[0] + 1
        raise DataFileError(f"{p} line {lines[k]}: sampling interval {dt[k - 1]:.6g} s "
                            f"differs from the period {est:.6g} s by more than the "
                            f"tolerance {tolerance:g} (relative)")
    return est


def _check_range(p: Path, name: str, x: np.ndarray, lines: list[int],
                 bounds: Sequence[float], strict: bool,
                 units: Mapping[str, str] | None = None) -> None:
    check_permitted_range(x[np.newaxis], [name], {name: bounds}, str(p), strict,
                          locate=lambda k: f"{p} line {lines[k]}", units=units)


def _check_csv_options(period: float | None, tolerance: float, min_samples: int) -> None:
    if period is not None:
        check_real(period, "period", 0, low_open=True, unit="s", error=DataFileError)
    check_real(tolerance, "tolerance", 0, 0.5, unit="relative to the sampling period",
               error=DataFileError)
    check_int(min_samples, "min_samples", 2, error=DataFileError)


def read_csv(path: str | os.PathLike, *, columns: Mapping[str, str] | None = None,
             period: float | None = None, tolerance: float = defaults.LOAD_TOLERANCE,
             min_samples: int = defaults.LOAD_MIN_SAMPLES,
             operating_point: Mapping[str, float] | None = None,
             permitted_range: Mapping[str, Sequence[float]] | None = None,
             strict: bool = False, inputs_only: bool = False,
             process: Process | None = None, fill: str | None = None) -> Experiment:
    """Read and validate one CSV log as an :class:`Experiment` named by the file stem.

    Parameters
    ----------
    path : path-like
        The CSV file: a header line, then one sample per line.
    columns : mapping of str to str, optional
        File column name for a canonical one (``t``, ``current``, ``arc_length``,
        ``depression``, ``width``), e.g. ``{"current": "I_A"}``; others keep their name.
    period : float, optional
        Sampling period (s); default the median sampling interval rounded to 12
        significant digits.
    tolerance : float, default 0.01
        Allowed relative deviation of each sampling interval from the period.
    min_samples : int, default 20
        Fewest samples accepted.
    operating_point : mapping of str to float, optional
        Stored with the experiment (A, mm); the CLI passes the paper's.
    permitted_range : mapping of str to (float, float), optional
        Input bounds (A, mm); inputs outside give a :class:`GtawidWarning`.
    strict : bool, default False
        Make inputs outside ``permitted_range`` an error.
    inputs_only : bool, default False
        Accept a file without output columns (an excitation design written by
        ``gtawid excite --csv``): its outputs are all missing.
    process : Process, optional
        The process of the log (:mod:`gtawid.core.process`): its inputs and outputs are
        the canonical columns (``t`` first; a channel whose name the process file wrote
        with spaces is found under that name, :attr:`~gtawid.core.process.Variable.column`),
        and the experiment records it; default the paper's columns (:data:`CSV_COLUMNS`),
        no process recorded.
    fill : {"hold"}, optional
        Fill missing rows instead of refusing them: a row whose input cells are empty (a
        dropped row, marked so) takes the inputs of the row before it, and a gap in time
        of k periods (k = 2, 3, ...) gets the k - 1 rows it lacks, with the inputs held;
        the outputs of an inserted row are not measured. ``attrs["filled_rows"]``
        counts the rows filled. Default None: such a row is an error.

    Without a ``t`` column the samples are taken one ``period`` apart from t = 0, the
    period given or else the process's; ``attrs["time"]`` then says so.

    Returns
    -------
    Experiment
        Outputs NaN and ``measured`` False where a cell is empty or NaN.

    Raises
    ------
    DataFileError
        One line naming the file, the file line (1-based, the header is line 1) or the
        column, and the problem.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "w1.csv"
    >>> rows = [f"{k * 0.5},120,3,{'' if k < 2 else 8.0},140" for k in range(20)]
    >>> _ = p.write_text("t,current,arc_length,depression,width\\n" + "\\n".join(rows))
    >>> e = read_csv(p)
    >>> e.name, e.n, e.period, e.n_measured
    ('w1', 20, 0.5, 18)
    """
    p = Path(path)
    _check_csv_options(period, tolerance, min_samples)
    ins, outs = ((INPUTS, OUTPUTS) if process is None
                 else (process.input_names, process.output_names))
    if fill is not None and fill not in defaults.FILLS:
        raise DataFileError(f"fill: expected one of {', '.join(defaults.FILLS)} or None, "
                            f"got {fill!r}")
    canonical = ("t",) + ins + outs
    header, rows = _read_rows(p, canonical)
    columns = {**_written_columns(process, header), **dict(columns or {})}
    given_period = period if period is not None else (
        None if process is None else process.period)
    optional = (outs if inputs_only else ()) + (("t",) if given_period is not None else ())
    index = _column_index(p, header, columns, optional, canonical)
    lines = [line for line, _ in rows]
    data = {canon: _parse_column(p, rows, pos, label,
                                 may_miss=canon in outs or (fill is not None and canon in ins))
            for canon, (pos, label) in index.items()}
    for canon in outs:
        data.setdefault(canon, np.full(len(rows), np.nan))
    if len(rows) < min_samples:
        raise DataFileError(f"{p}: {len(rows)} samples, need at least {min_samples}")
    attrs: dict[str, Any] = {"source": str(p)}
    if "t" not in data:
        data["t"] = np.arange(len(rows)) * float(given_period)
        attrs["time"] = f"no t column: one period ({float(given_period):g} s) apart from 0"
        period = given_period
    if fill is not None:
        data, lines, attrs["filled_rows"] = _fill_rows(
            p, data, lines, ins, period if period is not None else given_period, tolerance)
    t = data["t"]
    est = _check_time(p, t, lines, period, tolerance)
    if (process is not None and not inputs_only   # an excitation: its plant checks it
            and abs(est - process.period) > tolerance * process.period):
        warnings.warn(f"{p}: sampled every {est:g} s, not at the period of process "
                      f"{process.name!r}, {process.period:g} s (its delays and orders are "
                      f"in samples of {est:g} s)", GtawidWarning, stacklevel=2)
    units = None if process is None else process.units
    for name, bounds in (permitted_range or {}).items():
        if name in ins:
            _check_range(p, name, data[name], lines, bounds, strict, units)
    outputs = np.vstack([data[k] for k in outs])
    return Experiment(name=p.stem, period=est, inputs=np.vstack([data[k] for k in ins]),
                      outputs=outputs, measured=np.isfinite(outputs), t=t,
                      input_names=ins, output_names=outs,
                      operating_point=dict(operating_point or {}),
                      attrs=attrs, process=process)


def _written_columns(process: Process | None, header: Sequence[str]) -> dict[str, str]:
    """The file column of each channel whose process name is not the one written (a
    name with spaces), unless the file uses the identifier itself."""
    if process is None:
        return {}
    return {v.name: v.column for v in process.inputs + process.outputs
            if v.column != v.name and v.name not in header}


def _fill_rows(p: Path, data: dict[str, np.ndarray], lines: list[int], ins: Sequence[str],
               period: float | None, tolerance: float
               ) -> tuple[dict[str, np.ndarray], list[int], int]:
    """Fill dropped rows (empty inputs: held) and gaps of whole periods (rows inserted,
    inputs held, outputs unmeasured); return the data, the file line of every row (a
    filled row has the line of the row before it) and how many rows were filled."""
    t = data["t"]
    missing = np.zeros(t.size, bool)
    for name in ins:
        missing |= np.isnan(data[name])
    if missing[:1].any():
        raise DataFileError(f"{p} line {lines[0]}: the first row's inputs are empty; "
                            f"nothing to hold (fill needs a measured row before a gap)")
    dt = np.diff(t)
    step = float(f"{np.median(dt):.12g}") if period is None else float(period)
    gaps = np.rint(dt / step).astype(int) if t.size > 1 else np.zeros(0, int)
    whole = (gaps >= 2) & (np.abs(dt - gaps * step) <= tolerance * step)
    reps = np.ones(t.size, int)
    reps[:-1][whole] = gaps[whole]
    at = np.repeat(np.arange(t.size), reps)           # source row of every output row
    first = np.r_[True, at[1:] != at[:-1]]            # the row itself, not an inserted one
    offset = np.arange(at.size) - np.flatnonzero(first)[np.cumsum(first) - 1]
    out = {"t": t[at] + offset * step}
    for name, x in data.items():
        if name == "t":
            continue
        y = x[at].copy()
        if name in ins:
            y[~first] = np.nan
            valid = ~np.isnan(y)                       # hold: the last valid value
            y = y[np.maximum.accumulate(np.where(valid, np.arange(y.size), 0))]
        else:
            y[~first] = np.nan
        out[name] = y
    filled = int((~first).sum() + missing.sum())
    return out, [lines[k] for k in at], filled


def export_csv(experiment: Experiment, path: str | os.PathLike,
               force: bool = False) -> Path:
    """Write an experiment in the CSV format :func:`read_csv` reads, losslessly.

    Floats are written with ``repr`` (shortest exact form); missing outputs as empty
    cells. Columns are ``t``, the inputs, the outputs, under the experiment's names.

    Returns
    -------
    Path
        The CSV file written.

    Raises
    ------
    GtawidError
        ``path`` exists and ``force`` is false.
    """
    e = experiment
    header = ["t", *e.input_names, *e.output_names]
    with atomic_output(path, force) as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(header)
        for k in range(e.n):
            w.writerow([repr(float(e.t[k]))]
                       + [repr(float(x)) for x in e.inputs[:, k]]
                       + [repr(float(y)) if m else ""
                          for y, m in zip(e.outputs[:, k], e.measured[:, k])])
    return Path(path)


def load_csvs(paths: Sequence[str | os.PathLike], *, out: str | os.PathLike,
              force: bool = False, append: bool = False,
              lock_timeout: float = LOCK_TIMEOUT, **csv_options: Any) -> list[Experiment]:
    """Read and validate every CSV, then write them all to the store ``out``.

    Nothing is written when any file fails. ``csv_options`` go to :func:`read_csv`;
    ``force``, ``append`` and ``lock_timeout`` to :func:`write_experiments`.

    Returns
    -------
    list of Experiment
        The imported experiments, in the order of ``paths``.

    Raises
    ------
    DataFileError
        A CSV is invalid, or two files have the same stem.
    StoreError
        The store cannot be written as asked.
    """
    if not paths:
        raise DataFileError("paths: expected at least one CSV file, got none")
    check_store_target(out, force, append)
    target = Path(out)
    exps, seen = [], {}
    for path in paths:
        e = read_csv(path, **csv_options)
        if e.name in seen:
            raise DataFileError(f"{seen[e.name]} and {path} both name experiment "
                                f"{e.name!r}; rename one")
        seen[e.name] = path
        exps.append(e)
    write_experiments(target, exps, force=force, append=append, lock_timeout=lock_timeout)
    return exps


def export_store(store: str | os.PathLike, directory: str | os.PathLike, *,
                 names: Sequence[str] | None = None, force: bool = False) -> list[Path]:
    """Write ``directory/<name>.csv`` for each experiment of a store (``gtawid export``).

    Every target is checked before the first is written, so an existing file (without
    ``force``) or an unknown name writes nothing.

    Returns
    -------
    list of Path
        The files written, in store order.
    """
    d = Path(directory)
    if d.exists() and not d.is_dir():
        raise GtawidError(f"{d} exists and is not a directory")
    exps = read_experiments(store, names)
    targets = [check_writable(d / f"{e.name}.csv", force) for e in exps]
    return write_each(lambda e=e, t=t: export_csv(e, t, force) for e, t in zip(exps, targets))
