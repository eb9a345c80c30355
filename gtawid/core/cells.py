"""The one rule for the cells of a CSV log, read whole or line by line.

:func:`parse_cells` turns the stripped text cells of a column (or of one line) into floats
and names the first bad one: :func:`gtawid.io.logs.read_csv` reads a file with it and
:func:`gtawid.online.follow.follow` the lines of a log as it grows. It opens nothing
(pandas is imported when it is called). Cells that are all plain decimal numbers (and,
for outputs, empty cells) are read by ``float`` without pandas: the values are the same
(both round correctly), and a line of a followed log costs microseconds, not the
~1.4 ms of building a Series for its three cells.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence

import numpy as np

_PLAIN = re.compile(r"[+-]?(?:[0-9]{1,15}(?:\.[0-9]{0,24})?|\.[0-9]{1,24})"
                    r"(?:[eE][+-]?[0-9]{1,3})?")
"""A decimal number that ``float`` and pandas' ``to_numeric`` read alike: ASCII digits,
at most 15 before the point (no integer that pandas would read as int64 first loses
digits) and 24 after it, a 1-3 digit exponent (checked equal on 300,000 random cells)."""


def parse_cells(cells: Sequence[str], may_miss: bool
                ) -> tuple[np.ndarray, tuple[int, str] | None]:
    """The one rule for the cells of a log (:func:`gtawid.io.logs.read_csv` and
    ``online --follow``).

    Parameters
    ----------
    cells : sequence of str
        Stripped cells of one column (or of one line's output columns).
    may_miss : bool
        True for outputs: an empty or NaN cell is a missing measurement (NaN). False for
        time and inputs: it is an error. An infinite cell is an error either way.

    Returns
    -------
    values : ndarray of float, shape (len(cells),)
    problem : (int, str) or None
        The index of the first bad cell and what is wrong with it, e.g. ``"'inf' is not
        a finite number"``; None when every cell is good.

    Examples
    --------
    >>> parse_cells(["1.5", "", "nan"], may_miss=True)[1] is None
    True
    >>> parse_cells(["1.5", "inf"], may_miss=True)[1]
    (1, "'inf' is not a finite number")
    >>> parse_cells(["1.5", ""], may_miss=False)[1]
    (1, 'empty (time and inputs are required)')
    """
    cells = list(cells)
    plain = _plain(cells, may_miss)
    if plain is not None:
        return plain, None
    import pandas as pd

    cells = pd.Series(cells, dtype=object)
    x = pd.to_numeric(cells.replace("", np.nan), errors="coerce").to_numpy(dtype=float)
    nan_token = cells.str.lower().isin(("nan", "+nan", "-nan")).to_numpy()
    bad = np.isnan(x) & (cells != "").to_numpy() & ~nan_token   # did not parse
    bad |= np.isinf(x) if may_miss else ~np.isfinite(x)
    if not bad.any():
        return x, None
    k = int(np.flatnonzero(bad)[0])
    cell = cells.iloc[k]
    if np.isnan(x[k]) and cell != "" and not nan_token[k]:
        return x, (k, f"{cell!r} is not a number")
    what = "empty" if cell == "" else f"{cell!r} is not a finite number"
    return x, (k, what + ("" if may_miss else " (time and inputs are required)"))


def _plain(cells: list[str], may_miss: bool) -> np.ndarray | None:
    """The cells as floats when each is a plain finite decimal number (or empty, where a
    measurement may be missing: NaN); None otherwise (pandas then reads and judges
    them)."""
    values = []
    for cell in cells:
        if cell == "" and may_miss:
            values.append(math.nan)
        elif _PLAIN.fullmatch(cell):
            values.append(float(cell))
        else:
            return None
    x = np.array(values, dtype=float)
    return None if np.isinf(x).any() else x
