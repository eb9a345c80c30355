"""Tests of gtawid.io.models: the one reader and writer of models.json.

The search grid's longest lag is stored (``settings.max_lag``, ``search.max_lag``) and
read back; files written before these keys existed still read (the lag then comes from
``settings.max_delay + settings.max_order``), and the bootstrap refit of such a file
reproduces the models.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from gtawid.analysis.uncertainty import refit_outputs

from gtawid.errors import DataFileError, GtawidWarning
from gtawid.ident.identify import Settings, identify
from gtawid.ident.search import Grid
from gtawid.io.models import load_models, read_models, write_models

from helpers import simulate


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    rng = np.random.default_rng(3)
    exps = [simulate(n, 120, rng) for n in ("1", "2")]
    res = identify(exps, Settings(grid=Grid(6, 4), jobs=1))
    path = write_models(tmp_path_factory.mktemp("m") / "models.json", res.to_dict())
    return exps, res, path


def test_grid_and_max_lag_are_stored_and_read(fitted):
    exps, res, path = fitted
    doc = json.loads(path.read_text())
    assert doc["settings"]["max_lag"] == 10
    assert {doc["models"][m]["outputs"][o]["search"]["max_lag"]
            for m in ("1", "2", "general") for o in ("depression", "width")} == {10}
    mf = read_models(path)
    assert mf.models.models == res.model_set().models
    assert mf.max_lags == {m: {"depression": 10, "width": 10} for m in ("1", "2", "general")}
    assert mf.validate is None
    names, cov = mf.covariances["general"]["width"]
    fit = res.models["general"].outputs["width"].fit
    assert names == fit.param_names
    np.testing.assert_array_equal(cov, fit.cov_params())


def _strip(doc: dict, settings: bool) -> dict:
    doc = json.loads(json.dumps(doc))
    doc["settings"].pop("max_lag")
    if not settings:
        doc.pop("settings")
    for m in doc["models"].values():
        for o in m["outputs"].values():
            o["search"].pop("max_lag")
    return doc


def test_an_old_file_without_max_lag_still_reads_and_refits(fitted, tmp_path):
    exps, res, path = fitted
    old = tmp_path / "old.json"
    old.write_text(json.dumps(_strip(json.loads(path.read_text()), settings=True)))
    mf = read_models(old)
    assert mf.models.models == read_models(path).models.models
    assert mf.max_lags == read_models(path).max_lags       # max_delay + max_order
    m = mf.models.models["1"]
    with warnings.catch_warnings():
        warnings.simplefilter("error", GtawidWarning)
        fits = refit_outputs(m, "1", exps, mf.covariances["1"], mf.max_lags["1"])
    assert [f.n_samples for f in fits] == [m.outputs[o].n_samples for o in m.output_names]


def test_without_any_grid_the_refit_uses_the_structure_lag(fitted, tmp_path):
    exps, res, path = fitted
    bare = tmp_path / "bare.json"
    bare.write_text(json.dumps(_strip(json.loads(path.read_text()), settings=False)))
    mf = read_models(bare)
    assert mf.max_lags == {}
    m = mf.models.models["1"]
    with pytest.warns(GtawidWarning, match="is this the store"):   # another sample
        fits = refit_outputs(m, "1", exps, mf.covariances["1"])
    for f, om in zip(fits, m.outputs.values()):       # scored from the structure's lag
        assert f.sample_index.min() == max(om.max_lag, 6)   # 6 unmeasured samples


@pytest.mark.parametrize("where, value", [("settings", -1), ("search", "ten"),
                                          ("search", True)])
def test_a_malformed_max_lag_names_the_key(fitted, tmp_path, where, value):
    _, _, path = fitted
    doc = json.loads(path.read_text())
    if where == "settings":
        doc["settings"]["max_lag"] = value
        for m in doc["models"].values():
            for o in m["outputs"].values():
                o["search"].pop("max_lag")
    else:
        doc["models"]["2"]["outputs"]["width"]["search"]["max_lag"] = value
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(DataFileError) as err:
        read_models(bad)
    key = "settings.max_lag" if where == "settings" else "models.2.outputs.width.search.max_lag"
    assert key in str(err.value) and repr(value) in str(err.value)


def test_write_models_is_the_writer_of_model_sets(tmp_path, fitted):
    ms = fitted[1].model_set()
    p = write_models(tmp_path / "m.json", ms.to_dict())
    assert load_models(p) == ms
    with pytest.raises(ValueError, match="gtawid.models/1"):
        write_models(tmp_path / "x.json", {"format": "other"})


@pytest.mark.parametrize("key, value, fragment", [
    ("level", 1.5, "gain_intervals.level: expected a number in (0, 1), got 1.5"),
    ("method", 3, "gain_intervals.method: expected a method name, got 3"),
    ("covariance", [[1.0]], "gain_intervals.covariance: expected a 2x2 matrix"),
    ("static_gain_low", {"current": 1.0}, "gain_intervals.static_gain_low: expected a "
                                          "finite number for each of current, arc_length"),
])
def test_a_malformed_gain_interval_names_the_key(fitted, tmp_path, key, value, fragment):
    """Every output of a fitted file records gain_intervals; a bad one is a one-line
    DataFileError naming its key path."""
    _, _, path = fitted
    doc = json.loads(path.read_text())
    assert all("gain_intervals" in o for m in doc["models"].values()
               for o in m["outputs"].values())
    assert set(read_models(path).gain_intervals) == {"1", "2", "general"}
    doc["models"]["1"]["outputs"]["depression"]["gain_intervals"][key] = value
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(DataFileError) as err:
        read_models(bad)
    assert "models.1.outputs.depression." + fragment in str(err.value)
