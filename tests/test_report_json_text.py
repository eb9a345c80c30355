"""Tests of gtawid.report.json_text, the JSON text every command prints with ``--format
json``: numpy scalars as Python numbers, NaN as null, tuples as arrays, an infinity refused.

Oracles: the expected document written out by hand and read back with the standard
library's json (its types too); json.dumps(indent=2) of that document for the bytes.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from gtawid.report.json_text import json_text, plain


def test_numpy_scalars_nan_and_tuples_become_plain_json():
    obj = {"gain": np.float64(0.25), "n": np.int64(3), "ok": np.bool_(True),
           "rms": [np.float32(0.5), float("nan"), np.float64("nan")],
           "lags": (1, (2, 3)), "name": "w1", "none": None}
    want = {"gain": 0.25, "n": 3, "ok": True, "rms": [0.5, None, None],
            "lags": [1, [2, 3]], "name": "w1", "none": None}
    got = plain(obj)
    assert got == want
    assert [type(got[k]) for k in ("gain", "n", "ok")] == [float, int, bool]
    text = json_text(obj)
    assert json.loads(text) == want
    assert text == json.dumps(want, indent=2) + "\n"


@pytest.mark.parametrize("bad", [math.inf, -math.inf, np.float64("inf")])
def test_an_infinity_is_refused_not_written(bad):
    assert plain({"x": bad}) == {"x": bad}             # kept: only NaN has a JSON name
    with pytest.raises(ValueError):
        json_text({"x": [1.0, bad]})
