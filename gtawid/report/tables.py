"""Rendering of result tables in one place: terminal text, Markdown, CSV, LaTeX.

Every result object gives a :class:`pandas.DataFrame` (``to_frame()``); this module turns a
frame, or the same table as a list of row dicts (so that a command can print without
importing pandas), into text. Numbers are formatted with a fixed number of significant digits so that
the same results give the same bytes.
"""

from __future__ import annotations

import io
import math
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from gtawid import defaults

if TYPE_CHECKING:  # pandas is imported where a frame is built: quick start-up
    from typing import TypeAlias

    import pandas as pd

    Table: TypeAlias = "pd.DataFrame | Sequence[Mapping[str, object]]"
    """A table: a DataFrame, or rows as mappings with the same keys (the columns)."""

FORMATS = defaults.RENDER_FORMATS


def format_value(x: object, digits: int = 4) -> str:
    """Format one cell: floats with ``digits`` significant digits, NaN/None as ``-``."""
    if x is None:
        return "-"
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    if isinstance(x, (float, np.floating)):
        if not math.isfinite(x):
            return "-" if math.isnan(x) else ("inf" if x > 0 else "-inf")
        if x == 0:
            return "0"
        s = f"{x:.{digits}g}"
        return "0" if s in ("-0", "0") else s
    if isinstance(x, (list, tuple, np.ndarray)):
        return ",".join(format_value(v, digits) for v in x)
    return str(x)


def _cells(df: Table, digits: int) -> tuple[list[str], list[list[str]]]:
    if isinstance(df, Sequence):
        columns = list(df[0]) if len(df) else []
        values = ([row[c] for c in columns] for row in df)
    else:
        columns, values = list(df.columns), df.itertuples(index=False)
    header = [str(c) for c in columns]
    rows = [[format_value(v, digits) for v in row] for row in values]
    return header, rows


def to_text(df: Table, digits: int = 4) -> str:
    """A plain aligned table for the terminal."""
    header, rows = _cells(df, digits)
    widths = [max([len(h)] + [len(r[i]) for r in rows]) for i, h in enumerate(header)]
    line = lambda cells: "  ".join(c.rjust(w) for c, w in zip(cells, widths)).rstrip()
    out = [line(header), "  ".join("-" * w for w in widths)]
    out += [line(r) for r in rows]
    return "\n".join(out) + "\n"


def to_markdown(df: Table, digits: int = 4) -> str:
    """A GitHub-flavoured Markdown table."""
    header, rows = _cells(df, digits)
    esc = lambda s: s.replace("|", "\\|")
    out = ["| " + " | ".join(esc(h) for h in header) + " |",
           "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(esc(c) for c in r) + " |" for r in rows]
    return "\n".join(out) + "\n"


def to_csv(df: Table, digits: int = 10) -> str:
    """CSV with ``digits`` significant digits (full precision by default)."""
    header, rows = _cells(df, digits)
    buf = io.StringIO()
    import csv

    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows([["" if c == "-" else c for c in r] for r in rows])
    return buf.getvalue()


_TEX = {"\\": "\\textbackslash{}", "_": "\\_", "%": "\\%", "&": "\\&", "#": "\\#",
        "$": "\\$", "{": "\\{", "}": "\\}", "~": "\\textasciitilde{}",
        "^": "\\textasciicircum{}"}
"""LaTeX's special characters and how a table cell writes them."""


def to_latex(df: Table, digits: int = 4, caption: str | None = None) -> str:
    """A LaTeX ``tabular`` (booktabs rules) wrapped in a ``table`` environment."""
    header, rows = _cells(df, digits)
    tex = lambda s: "".join(_TEX.get(ch, ch) for ch in s)
    out = ["\\begin{table}[ht]", "\\centering"]
    if caption:
        out.append(f"\\caption{{{tex(caption)}}}")
    out += ["\\begin{tabular}{" + "r" * len(header) + "}", "\\toprule",
            " & ".join(tex(h) for h in header) + " \\\\", "\\midrule"]
    out += [" & ".join(tex(c) for c in r) + " \\\\" for r in rows]
    out += ["\\bottomrule", "\\end{tabular}", "\\end{table}"]
    return "\n".join(out) + "\n"


def as_table(rows: Sequence[Mapping[str, object]]) -> Table:
    """``rows`` to render as their :class:`pandas.DataFrame` renders, without pandas
    where the bytes are the same: the rows themselves when every row has the first's
    keys, in order, and no column holds an int beside a float or a None (which a frame
    makes floats: 12345 would print as ``1.234e+04``); else the frame.

    >>> as_table([{"a": 1, "b": 2.5}, {"a": 2, "b": None}])[1]
    {'a': 2, 'b': None}
    >>> type(as_table([{"a": 1}, {"a": None}])).__name__
    'DataFrame'
    """
    rows = list(rows)
    keys = list(rows[0]) if rows else []
    if all(list(r) == keys for r in rows):
        def kinds(c: str) -> set[str]:
            return {"none" if v is None else "int" if isinstance(v, (int, np.integer))
                    and not isinstance(v, (bool, np.bool_)) else "float"
                    if isinstance(v, (float, np.floating)) else "other"
                    for v in (r[c] for r in rows)}
        if not any("int" in k and k & {"none", "float"} for k in map(kinds, keys)):
            return rows
    import pandas as pd

    return pd.DataFrame(rows)


RENDERERS: dict[str, Callable[..., str]] = {
    "text": to_text, "md": to_markdown, "csv": to_csv, "latex": to_latex}


def render(df: Table, fmt: str = "text", digits: int | None = None) -> str:
    """Render ``df`` as ``fmt`` (one of :data:`FORMATS`).

    Examples
    --------
    >>> import pandas as pd
    >>> print(render(pd.DataFrame({"a": [1.23456], "b": ["x"]}), "md"), end="")
    | a | b |
    |---|---|
    | 1.235 | x |
    >>> print(render([{"a": 1.23456, "b": "x"}], "md"), end="")
    | a | b |
    |---|---|
    | 1.235 | x |
    """
    if fmt not in RENDERERS:
        raise ValueError(f"format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    kw = {} if digits is None else {"digits": digits}
    return RENDERERS[fmt](df, **kw)
