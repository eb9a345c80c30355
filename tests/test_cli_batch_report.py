"""``gtawid batch-report``: the models are read through the one validating reader.

A damaged entry of a ``models.json`` or of a batch file is one line and exit 2, the same
line ``gtawid rga`` gives for the same file; an ARX weld's static gain is ``B(1) / A(1)``
(checked against the hand-computed value).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from gtawid.core.model import Channel, MAModel, ModelSet, OutputModel
from gtawid.io.batch import BatchWriter
from helpers import OP, assert_user_error, run, user_error


def _model(scale: float, ar: tuple[float, ...] | None = None) -> MAModel:
    """A 2x2 model (the paper's channels) whose coefficients are ``scale`` times fixed
    ones; with ``ar`` each output has those output lags (an ARX model)."""
    def out(c: tuple[float, float], a: tuple[float, float]) -> OutputModel:
        return OutputModel({"current": Channel(2, 2, tuple(scale * x for x in c)),
                            "arc_length": Channel(3, 1, (scale * a[0],))},
                           intercept=1.0, sigma=0.1, n_samples=100, ar=ar)
    return MAModel({"depression": out((0.04, 0.06), (-0.3, 0)),
                    "width": out((0.2, 0.1), (4.0, 0))},
                   model_class="ma" if ar is None else "arx")


def _document(ar: tuple[float, ...] | None = None) -> dict:
    models = {str(i): _model(s, ar) for i, s in enumerate((1.0, 1.1, 0.9, 1.05), 1)}
    doc = ModelSet(models, OP).to_dict()
    for entry in doc["models"].values():
        for o in entry["outputs"].values():
            o["diagnostics"] = {"ljung_box": {"pvalue": 0.5}}
    return doc


@pytest.fixture
def damaged(tmp_path):
    """A models.json and a batch file of the same models, one channel's ``delay`` deleted
    from weld 2."""
    doc = _document()
    del doc["models"]["2"]["outputs"]["width"]["channels"]["current"]["delay"]
    js = tmp_path / "m.json"
    js.write_text(json.dumps(doc))
    h5 = tmp_path / "b.h5"
    with BatchWriter(h5) as w:
        for name, entry in doc["models"].items():
            w.add(name, entry)
        w.attrs(operating_point=doc["operating_point"], settings={})
    return js, h5


def test_a_damaged_entry_is_one_line_and_exit_2_as_in_rga(damaged):
    for path in damaged:
        code, cls, line = user_error("batch-report", path)
        assert (code, cls) == (2, "DataFileError"), line
        assert line == (f"Error: {path}: models.2.outputs.width.channels.current: "
                        "missing key 'delay'"), line
        assert_user_error(run("batch-report", path), "missing key 'delay'")
    # the same message as rga's, which reads the file with read_models
    js = damaged[0]
    assert user_error("rga", js, "--model", "all")[2] == user_error("batch-report", js)[2]


def test_a_ljung_box_p_value_out_of_range_is_one_line(tmp_path):
    doc = _document()
    doc["models"]["3"]["outputs"]["depression"]["diagnostics"]["ljung_box"]["pvalue"] = 1.5
    path = tmp_path / "m.json"
    path.write_text(json.dumps(doc))
    assert_user_error(run("batch-report", path),
                      "models.3.outputs.depression.diagnostics.ljung_box.pvalue",
                      "got 1.5")


def test_an_arx_wells_static_gain_is_b_of_1_over_a_of_1(tmp_path):
    """B(1) / A(1), by hand: ``A(q) = 1 - 0.5 q^-1``, so A(1) = 0.5 and weld 1's
    width/current gain is (0.2 + 0.1) / 0.5 = 0.6 (the sum of the coefficients alone,
    0.3, was what the report read before)."""
    path = tmp_path / "arx.json"
    path.write_text(json.dumps(_document(ar=(0.5,))))
    r = run("batch-report", path, "--format", "json")
    assert r.exit_code == 0, r.output
    row = next(d for d in json.loads(r.stdout)["distribution"]
               if (d["output"], d["input"], d["quantity"]) == ("width", "current",
                                                               "static_gain"))
    gains = [0.3 * s / 0.5 for s in (1.0, 1.1, 0.9, 1.05)]
    assert row["min"] == pytest.approx(min(gains)) and row["min"] == pytest.approx(0.54)
    assert row["median"] == pytest.approx(float(np.median(gains)))
