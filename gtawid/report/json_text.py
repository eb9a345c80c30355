"""JSON text of results, as every command prints it (``--format json``): pure Python, so
the command line writes it without importing numpy; the library (:mod:`gtawid.workflows`)
writes the same bytes into a file."""

from __future__ import annotations

import json
import math


def plain(obj):
    """``obj`` with NaN as None and numpy scalars as Python numbers (for JSON).

    Examples
    --------
    >>> plain({"a": [float("nan"), 1.5], "b": (2,)})
    {'a': [None, 1.5], 'b': [2]}
    """
    if isinstance(obj, dict):
        return {k: plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    if hasattr(obj, "item") and not isinstance(obj, (str, bytes)):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None if math.isnan(obj) else obj
    return obj


def json_text(obj) -> str:
    """``obj`` as indented JSON (NaN as null; an infinity is a bug and raises).

    Examples
    --------
    >>> print(json_text({"a": float("nan"), "b": 0.5}), end="")
    {
      "a": null,
      "b": 0.5
    }
    """
    return json.dumps(plain(obj), indent=2, allow_nan=False) + "\n"
