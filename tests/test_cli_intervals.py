"""CLI tests of ``gtawid rga --intervals`` and ``gtawid fit --estimator`` (CliRunner).

Oracles: the library results (:func:`gtawid.analysis.intervals.window_pad` on the same
stacked data, :func:`gtawid.analysis.rga.run_rga`) read back from the JSON; the same
command twice gives the same bytes; ``--estimator ls`` gives the bytes of no option; every
bad input exits 2 with one line.
"""

from __future__ import annotations

import json

import pytest
from helpers import assert_user_error, run, simulated_case

from gtawid.analysis.intervals import DEFAULT_METHOD, METHODS, window_pad

from gtawid.core.regressors import stack
from gtawid.ident.search import Grid
from gtawid.io.models import load_models
from gtawid.io.store import read_experiments

GRID = ("--max-delay", "4", "--max-order", "4")


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("intervals")
    store, _, _ = simulated_case(tmp)
    models = tmp / "fitted.json"
    r = run("fit", store, "--out", models, *GRID, "--jobs", "1")
    assert r.exit_code == 0, r.output
    return store, models, tmp


@pytest.mark.parametrize("method", METHODS)
def test_each_method_json_keys_and_same_bytes_twice(case, method):
    store, models, _ = case
    args = ("rga", models, "--model", "1", "--store", store, "--intervals", method,
            *(("--seed", "2") if method == "bootstrap" else ()), "--format", "json")
    r = run(*args)
    assert r.exit_code == 0, r.output
    iv = json.loads(r.stdout)["intervals"]
    assert iv["default"] == method and set(iv) == {"default", method}  # delta: if asked
    lo, hi = iv[method]["static_gain_low"], iv[method]["static_gain_high"]
    assert all(a < b for ra, rb in zip(lo, hi) for a, b in zip(ra, rb))
    assert run(*args).stdout == r.stdout


def test_window_pad_json_is_the_library_result(case):
    store, models, _ = case
    d = json.loads(run("rga", models, "--model", "2", "--store", store, "--intervals",
                       "window-pad", "--pad", "1", "--format", "json").stdout)
    exp = [e for e in read_experiments(store) if e.name == "2"]
    structure = load_models(models).models["2"].outputs
    for i, out in enumerate(("depression", "width")):
        s = {u: (c.delay, c.order) for u, c in structure[out].channels.items()}
        g = window_pad(stack(exp, out, 8), s, Grid(4, 4), 1)
        assert d["intervals"]["window-pad"]["static_gain_low"][i] == pytest.approx(
            g.conf_int()[:, 0].tolist(), rel=1e-12)


def test_default_names_the_method_shown(case):
    store, models, _ = case
    for where in ((), ("--store", store)):       # recorded by fit: the same default
        d = json.loads(run("rga", models, *where, "--format", "json").stdout)
        assert d["intervals"]["default"] == DEFAULT_METHOD
        assert set(d["intervals"]) == {"default", DEFAULT_METHOD}
    text = run("rga", models, "--store", store, "--bootstrap", "10").stdout   # two shown
    line = next(x for x in text.splitlines() if x.startswith(f"{DEFAULT_METHOD} intervals"))
    assert line.endswith("[default]")


@pytest.mark.parametrize("extra, fragment", [
    (["--intervals", "nope"], "Invalid value for '--intervals'"),
    (["--intervals", "window-pad", "--pad", "-1", "--store", "STORE"],
     "--pad must be an int >= 0, got -1"),
    (["--intervals", "average"], "--intervals average needs STORE"),
    (["STORE", "--bootstrap", "-3"], "--bootstrap must be an int >= 0, got -3"),
    (["STORE", "--intervals", "delta", "--pad", "2"],
     "--pad 2 is for --intervals window-pad, which was not asked"),
])
def test_bad_interval_input_is_one_line(case, extra, fragment):
    store, models, _ = case
    args = [str(store) if a == "STORE" else a for a in extra]
    assert_user_error(run("rga", models, *args), fragment)


def test_fit_estimator(case):
    store, models, tmp = case
    ls = tmp / "ls.json"
    assert run("fit", store, "--out", ls, *GRID, "--jobs", "1",
               "--estimator", "ls").exit_code == 0
    assert ls.read_bytes() == models.read_bytes()                   # ls is the default
    tc = tmp / "tc.json"
    r = run("fit", store, "--out", tc, *GRID, "--jobs", "1", "--estimator", "tc")
    assert r.exit_code == 0, r.output
    d = json.loads(tc.read_text())
    assert d["settings"]["estimator"] == "tc"
    ch = d["models"]["1"]["outputs"]["depression"]["channels"]["current"]
    assert ch["delay"] + ch["order"] == 8                           # taps to the grid's end
    assert_user_error(run("fit", store, "--out", tmp / "x.json", "--estimator", "nope"),
                      "Invalid value for '--estimator'")


def test_library_bad_input_names_the_value(case):
    from gtawid.workflows import run_rga
    from gtawid.errors import AnalysisError

    store, models, tmp = case
    with pytest.raises(AnalysisError, match=f"--intervals must be one of "
                                            f"{', '.join(METHODS)}, got 'nope'"):
        run_rga(models, intervals=["nope"])
    with pytest.raises(AnalysisError, match="--pad must be an int >= 0, got -2"):
        run_rga(models, intervals=["window-pad"], store=store, pad=-2)
    bare = tmp / "bare.json"                   # no settings: the grid is not recorded
    d = json.loads(models.read_text())
    d.pop("settings")
    for m in d["models"].values():             # and no intervals recorded
        for o in m["outputs"].values():
            o.pop("gain_intervals")
    bare.write_text(json.dumps(d))
    with pytest.raises(AnalysisError, match="bare.json: settings.max_delay and "
                                            "settings.max_order are needed"):
        run_rga(bare, intervals=["average"], store=store)
    r = run_rga(bare, store=store)                 # no default refit, delta not asked
    assert r.default_interval is None and r.intervals == ()


def test_window_pad_at_the_grid_edge_warns(case):
    store, models, _ = case
    r = run("rga", models, "--model", "1", "--store", store, "--intervals", "window-pad",
            "--pad", "8")
    assert r.exit_code == 0, r.output
    assert "is cut at the grid's edge (lags 1..8 of 1..8)" in r.stderr


def test_bootstrap_replicates_are_shown_beside_the_asked_method(case):
    """``--bootstrap N --intervals M``: both are reported (the bootstrap is not dropped),
    the bootstrap's bytes those of ``--intervals bootstrap`` alone, M the default."""
    store, models, _ = case
    common = ("rga", models, store, "--model", "1", "--bootstrap", "30", "--seed", "1",
              "--format", "json")
    both = json.loads(run(*common, "--intervals", "window-pad").stdout)["intervals"]
    alone = json.loads(run(*common, "--intervals", "bootstrap").stdout)["intervals"]
    assert set(both) == {"default", "bootstrap", "window-pad"}
    assert both["default"] == "window-pad"
    assert both["bootstrap"] == alone["bootstrap"]


def test_window_pad_cut_only_at_lag_1_does_not_warn(case):
    """A window at delay 0 widened below lag 1 loses no tap (the model has none there):
    no warning; the same window cut at the grid's longest lag warns."""
    import dataclasses
    import warnings

    from gtawid.analysis.intervals import selection_intervals
    from gtawid.core.model import Channel
    from gtawid.errors import GtawidWarning

    store, models, _ = case
    model = load_models(models).models["1"]
    exps = [e for e in read_experiments(store) if e.name == "1"]
    om = model.outputs["width"]
    low = dataclasses.replace(om, channels={**om.channels,
                                            "arc_length": Channel(0, 2, (0.5, 0.5))})
    m = dataclasses.replace(model, outputs={"width": low})

    def warned(pad: int) -> list[str]:
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always", GtawidWarning)
            selection_intervals(m, "1", exps, Grid(4, 4), "window-pad",
                                offsets={"width": ("joint", None)}, pad=pad)
        return [str(x.message) for x in w if "arc_length" in str(x.message)]
    assert warned(2) == []                                   # lags -1..4 -> 1..4: none lost
    assert "lags 1..8 of 1..8" in warned(7)[0]               # lags 1..9 -> cut at lag 8


def test_fit_records_what_rga_with_store_computes_and_rga_shows_it(case):
    """``gtawid fit`` records the default method's intervals in models.json; ``rga`` without
    STORE shows exactly those (no refit, delta only when asked), and they equal what
    ``rga MODELS STORE --intervals <default>`` computes from the data (to rounding)."""
    import numpy as np

    store, models, _ = case
    doc = json.loads(models.read_text())
    for name in ("1", "general"):
        common = ("rga", models, "--model", name, "--format", "json")
        shown = json.loads(run(*common).stdout)["intervals"]
        refit = json.loads(run(*common, "--store", store, "--intervals",
                               DEFAULT_METHOD).stdout)["intervals"]
        assert shown["default"] == DEFAULT_METHOD and "delta" not in shown
        for key in ("static_gain", "static_gain_se", "static_gain_low", "static_gain_high",
                    "rga_low", "rga_high"):
            np.testing.assert_allclose(shown[DEFAULT_METHOD][key], refit[DEFAULT_METHOD][key],
                                       rtol=1e-9, atol=1e-12, err_msg=key)
        for i, out in enumerate(("depression", "width")):
            rec = doc["models"][name]["outputs"][out]["gain_intervals"]
            assert rec["method"] == DEFAULT_METHOD and rec["level"] == 0.95
            for key in ("static_gain", "static_gain_low", "static_gain_high"):
                assert shown[DEFAULT_METHOD][key][i] == list(rec[key].values())
    delta = json.loads(run("rga", models, "--intervals", "delta", "--format",
                           "json").stdout)["intervals"]
    assert set(delta) == {"default", "delta"} and delta["default"] == "delta"


def test_the_batch_file_records_the_same_intervals(case, tmp_path):
    """``fit --out X.h5`` records them too (the general model from the pooled Gram matrix):
    ``rga X.h5`` shows what ``rga models.json`` shows, to rounding."""
    import numpy as np

    store, models, _ = case
    batch = tmp_path / "fitted.h5"
    r = run("fit", store, "--out", batch, *GRID, "--jobs", "1")
    assert r.exit_code == 0, r.output
    for name in ("2", "general"):
        a, b = (json.loads(run("rga", f, "--model", name, "--format", "json").stdout)
                ["intervals"][DEFAULT_METHOD] for f in (models, batch))
        for key in ("static_gain", "static_gain_low", "static_gain_high", "rga_low"):
            np.testing.assert_allclose(a[key], b[key], rtol=1e-8, err_msg=key)


def test_another_level_than_recorded(case):
    """A Wald interval is rescaled from the recorded SE (what a refit gives); a mixture
    interval is known only at its recorded level: without STORE that is a one-line error
    that says to give STORE."""
    import numpy as np

    from gtawid.analysis.intervals import AVERAGES

    store, models, _ = case
    common = ("rga", models, "--model", "2", "--level", "0.8", "--format", "json")
    refit = run(*common, store, "--intervals", DEFAULT_METHOD)
    assert refit.exit_code == 0, refit.output
    if AVERAGES[DEFAULT_METHOD][1] == "mixture":
        assert_user_error(run(*common), "are at level 0.95, not 0.8; give STORE")
    else:
        a = json.loads(run(*common).stdout)["intervals"][DEFAULT_METHOD]
        b = json.loads(refit.stdout)["intervals"][DEFAULT_METHOD]
        np.testing.assert_allclose(a["static_gain_low"], b["static_gain_low"], rtol=1e-9)
