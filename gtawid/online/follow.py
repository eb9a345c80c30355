"""Live use: a CSV log in the ``gtawid load`` format, read line by line as it grows.

:func:`follow` takes the lines of a log (an open file or standard input; it opens nothing
itself), feeds each sample to an :class:`~gtawid.online.realtime.OnlineStream` as soon as
its line arrives, and yields one :class:`FollowStep` per sample. The format is the one of
:mod:`gtawid.io.logs`: a header naming ``t``, the inputs and the outputs (other columns
ignored), then one sample per line, its cells read by the rule of ``gtawid load``
(:func:`gtawid.core.cells.parse_cells`): an empty or NaN output cell is a missing
measurement, an infinite one an error.
A line with the wrong number of fields (a truncated line), a last line cut before its
end of line (a writer stopped mid-line: its last cell may be cut short), a cell that is
not a number, a missing time or input, or a time that does not increase is a one-line
:class:`~gtawid.errors.DataFileError` naming the source and the line (1-based).
"""

from __future__ import annotations

import csv
import math
import warnings
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass

from gtawid import defaults
from gtawid.core.cells import parse_cells
from gtawid.errors import DataFileError, GtawidWarning
from gtawid.online.realtime import OnlineStream, StreamStep


@dataclass(frozen=True)
class FollowStep:
    """One sample of a followed log: its time (s), file line and the stream's step."""

    t: float
    line: int
    step: StreamStep


def _numbers(cells: Sequence[str], where: str, columns: Sequence[str],
             may_miss: bool) -> list[float]:
    x, problem = parse_cells(cells, may_miss)
    if problem is not None:
        k, what = problem
        raise DataFileError(f"{where}: column {columns[k]!r}: {what}")
    return x.tolist()


def follow(lines: Iterable[str], stream: OnlineStream, source: str = "<stdin>", *,
           columns: Sequence[str] | None = None, period: float | None = None,
           tolerance: float = defaults.LOAD_TOLERANCE) -> Iterator[FollowStep]:
    """Feed the samples of a CSV log to ``stream`` as their lines arrive.

    Parameters
    ----------
    lines : iterable of str
        The log's lines (a text file or ``sys.stdin``), header first.
    stream : OnlineStream
        Receives each sample (absolute inputs in the model's input order, outputs in its
        output order).
    source : str
        The name used in error messages.
    columns : sequence of str, optional
        The process's inputs then outputs (the columns read after ``t``); they must be the
        model's. Default the model's inputs and outputs.
    period, tolerance : float, optional
        The process's sampling period (s): the first interval that differs from it by
        more than ``tolerance`` (relative) gives a :class:`~gtawid.errors.GtawidWarning`,
        as ``gtawid load`` does (the model's delays are in samples of ``period``).

    Yields
    ------
    FollowStep
        After each sample line (blank lines are skipped).

    Raises
    ------
    DataFileError
        No header, a header without a needed column, a truncated or malformed line.
    """
    model = stream.model
    needed = ("t",) + tuple(model.inputs) + tuple(model.output_names)
    if columns is not None and tuple(columns) != needed[1:]:
        raise DataFileError(f"{source}: the process's columns {', '.join(columns)} are not "
                            f"the model's inputs and outputs {', '.join(needed[1:])}")
    header: list[str] | None = None
    index: list[int] = []
    last_t = -math.inf
    ended = False             # the header ended with a newline: every full line must
    for number, text in enumerate(lines, start=1):
        if not text.strip():
            continue
        try:
            row = [c.strip() for c in next(csv.reader([text]))]
        except (csv.Error, StopIteration) as e:
            raise DataFileError(f"{source} line {number}: not a valid CSV line ({e})") from None
        if number == 1 and row and row[0].startswith("\ufeff"):
            row[0] = row[0][1:]
        if header is None:
            header = row
            missing = [c for c in needed if c not in header]
            if missing:
                raise DataFileError(f"{source} line {number}: no column "
                                    f"{', '.join(map(repr, missing))} (header: "
                                    f"{', '.join(header)})")
            index = [header.index(c) for c in needed]
            ended = text.endswith("\n")
            continue
        where = f"{source} line {number}"
        if ended and not text.endswith("\n"):
            raise DataFileError(f"{where}: input ended before the end of this line "
                                f"(truncated line?)")
        if len(row) != len(header):
            raise DataFileError(f"{where}: {len(row)} fields, the header has {len(header)}"
                                + (" (truncated line?)" if len(row) < len(header) else ""))
        n_in = len(model.inputs)
        cells = [row[i] for i in index]
        values = (_numbers(cells[:1 + n_in], where, needed[:1 + n_in], may_miss=False)
                  + _numbers(cells[1 + n_in:], where, needed[1 + n_in:], may_miss=True))
        t = values[0]
        if not t > last_t:
            raise DataFileError(f"{where}: time {t!r} s is not greater than the previous "
                                f"{last_t!r} s (time must increase strictly)")
        if (period is not None and math.isfinite(last_t)
                and abs(t - last_t - period) > tolerance * period):
            warnings.warn(f"{where}: sampled {t - last_t:g} s after the previous line, not "
                          f"at the process's period {period:g} s (the model's delays are "
                          f"in samples of {period:g} s)", GtawidWarning, stacklevel=2)
            period = None                  # once: a log at another rate says it every line
        last_t = t
        yield FollowStep(t, number, stream.step(values[1:1 + n_in], values[1 + n_in:]))
    if header is None:
        raise DataFileError(f"{source}: empty input; expected a header line with columns "
                            f"{', '.join(needed)}")
