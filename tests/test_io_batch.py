"""The streamed models.json writer's JSON text (gtawid.io.batch._json, ModelsWriter).

Oracle: ``json.dumps(value, indent=2, allow_nan=False)`` of the standard library, its
lines after the first indented, which is what the writer's own encoder must give for
every value (drawn by hypothesis: nested lists, tuples and dicts of strings, ints of any
size, floats, booleans and None), and whose errors it must raise for the values it
leaves to json (NaN, infinities, numpy scalars, other keys, circular references).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gtawid.io.batch import ModelsWriter, _json


def oracle(value, indent: int) -> str:
    return json.dumps(value, indent=2, allow_nan=False).replace("\n", "\n" + " " * indent)


def outcome(fn, *args):
    """The text ``fn`` returns, or the class and message of what it raised."""
    try:
        return fn(*args)
    except (TypeError, ValueError) as e:
        return (type(e), str(e))


scalars = (st.none() | st.booleans() | st.integers() | st.text()
           | st.floats(allow_nan=False, allow_infinity=False))
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=6)
                      | st.lists(inner, max_size=4).map(tuple)
                      | st.dictionaries(st.text(max_size=8), inner, max_size=5),
                      max_leaves=40)


@settings(max_examples=150)
@given(values, st.integers(0, 8))
def test_the_text_is_json_dumps_indent_2(value, indent):
    assert _json(value, indent) == oracle(value, indent)


@pytest.mark.parametrize("value", [
    [1.0, float("nan")], {"a": float("inf")}, [-float("inf")],          # json refuses
    {"a": np.float64(0.1), "b": [np.float64(2.5), 3]},                   # json writes
    {1: "x", 2.5: [True]}, {None: 1, True: 2}, [np.int64(3)], {"a": object()},
    [1, (2, [3, {"k": ()}]), {}, [], ""], "\u00e9\u2603\n\t\"", 10 ** 40, -0.0, 5e-324,
])
def test_values_left_to_json_give_its_text_or_its_error(value):
    assert outcome(_json, value, 4) == outcome(oracle, value, 4)


def test_a_circular_value_is_json_s_error():
    loop: list = [1.0]
    loop.append(loop)
    with pytest.raises(ValueError, match="Circular reference detected"):
        _json({"a": loop}, 2)


def test_models_writer_writes_the_document_json_dumps_writes(tmp_path):
    """A whole models.json entry (nested dicts, rows of floats, tuples, booleans, None)
    streamed entry by entry equals ``json.dumps(document, indent=2)`` of the whole."""
    rng = np.random.default_rng(0)
    entry = {"experiments": ["a", "b"],
             "outputs": {"depression": {
                 "channels": {"current": {"delay": 3, "order": 2,
                                          "coefficients": rng.normal(size=2).tolist()}},
                 "covariance": rng.normal(size=(3, 3)).tolist(), "edge": (True, None),
                 "search": {"top": [{"rank": 1, "rss": 1e-300, "chosen": False}]}}}}
    doc = {"format": "gtawid.models/1", "operating_point": {"current": 120.0},
           "models": {"a": entry, "general": {**entry, "experiments": []}},
           "settings": {"grid": {"max_delay": 25}, "top": 10}}
    out = tmp_path / "m.json"
    with ModelsWriter(out, doc["operating_point"]) as w:
        for name, e in doc["models"].items():
            w.add(name, e)
        w.attrs(settings=doc["settings"])
    assert out.read_text() == json.dumps(doc, indent=2) + "\n"
