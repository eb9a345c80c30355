"""Batch identification: the streamed general model, the executors, the results file.

Oracles: the stacked general model of :func:`gtawid.ident.identify.identify` (one row per
sample, one intercept column per weld, fitted by QR and itself checked against
statsmodels in test_ident_fit.py) for the streamed one; the entries written for the
results file read back. Dask (the local pool's bytes, the --scheduler and
DASK_SCHEDULER_ADDRESS routes, malformed addresses) is tests/test_ident_executor_dask.py's,
on its one cluster. The streaming itself (gtawid.ident.pooled) against the stacked fit is
tested in test_ident_pooled.py.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from helpers import assert_user_error, run
from conftest import random_model, shared_experiments, synthetic_experiment
from gtawid.errors import SearchError
from gtawid.ident.batch import identify_batch
from gtawid.ident.executor import TreeSum, map_reduce
from gtawid.ident.identify import Settings, identify
from gtawid.ident.search import Grid
from gtawid.io import batch as batch_io
from gtawid.io.batch import BatchResults, BatchWriter
from gtawid.io.models import read_models
from gtawid.io.store import write_experiments

GRID = Grid(5, 3)
GRID_ARGS = ("--max-delay", 5, "--max-order", 3)


@pytest.fixture(scope="module")
def welds() -> list:
    model = random_model(np.random.default_rng(11), max_delay=4, max_order=3)
    return shared_experiments(model, count=7, n=120, sigma=0.2, unmeasured=5)


def test_tree_sum_pairs_by_position_whatever_the_count():
    for n in range(1, 12):
        t = TreeSum(lambda a, b: (a, b))
        for v in range(n):
            t.push(v)
        got = t.result()
        # the level-by-level pairing it promises, computed directly
        level = list(range(n))
        while len(level) > 1:
            nxt = [(level[i], level[i + 1]) for i in range(0, len(level) - 1, 2)]
            if len(level) % 2:
                nxt.append(level[-1])
            level = nxt
        if n & (n - 1) == 0:                       # powers of two: exactly the same tree
            assert got == level[0]
        flat = lambda x: [x] if isinstance(x, int) else flat(x[0]) + flat(x[1])
        assert flat(got) == list(range(n))


def _square(x: int) -> tuple[int, int]:
    return x, x * x


def _plus(a: int, b: int) -> int:
    return a + b


def test_local_map_reduce_keeps_order_and_stops_on_a_consumer_error():
    seen = []
    assert map_reduce(_square, [(i,) for i in range(9)], _plus, seen.append, jobs=2,
                      window=2) == sum(i * i for i in range(9))
    assert seen == list(range(9))
    def stop(item):
        if item == 3:
            raise SearchError("stop at 3")
    with pytest.raises(SearchError, match="stop at 3"):
        map_reduce(_square, [(i,) for i in range(50)], _plus, stop, jobs=2)


@pytest.mark.parametrize("validate, offsets", [(None, "joint"), (0.25, "joint"),
                                               (None, "individual")])
def test_batch_equals_identify_per_weld_and_general(welds, tmp_path, validate, offsets):
    store = write_experiments(tmp_path / "s.h5", welds)
    settings = Settings(grid=GRID, jobs=2, validate=validate, offsets=offsets)
    written = {}
    res = identify_batch(str(store), settings, write=written.__setitem__,
                         fail=lambda *a: pytest.fail(str(a)), chunk=3)
    ref = identify(welds, settings)
    doc = ref.to_dict()["models"]
    for e in welds:
        assert written[e.name] == doc[e.name]
    assert list(written) == [e.name for e in welds] + ["general"]
    for o, g in res.general.items():
        r = ref.models["general"].outputs[o].fit
        assert g.fit.structure == r.structure
        k = len(welds) if offsets == "joint" else 0
        np.testing.assert_allclose(g.fit.params, r.params[k:], atol=1e-10)
        np.testing.assert_allclose(list(g.fit.offsets.values()),
                                   list(r.model.intercept.values()), atol=1e-10)
        assert written["general"]["outputs"][o]["intercept"] == g.fit.offsets
        d, d_ref = g.diagnostics, ref.models["general"].outputs[o].diagnostics
        assert (d.ljung_box_lags, d.xcorr_lag) == (d_ref.ljung_box_lags, d_ref.xcorr_lag)
        assert d.ljung_box_pvalue == pytest.approx(d_ref.ljung_box_pvalue, rel=1e-6)
        assert d.ljung_box_stat == pytest.approx(d_ref.ljung_box_stat, rel=1e-8)
        for i in d.xcorr_max:
            assert d.xcorr_max[i] == pytest.approx(d_ref.xcorr_max[i], rel=1e-8)
        assert d.xcorr_bound == d_ref.xcorr_bound
        if validate is None:
            assert d.validation is None and d_ref.validation is None
        else:
            assert d.validation["n_samples"] == d_ref.validation["n_samples"] > 0
            np.testing.assert_allclose(d.validation["rms"], d_ref.validation["rms"],
                                       rtol=1e-9)
    assert res.fitted == res.welds == len(welds) and not res.failed


def test_a_batch_reads_each_weld_once(welds, tmp_path, monkeypatch):
    """The second pass (the general model's diagnostics) takes the welds the first pass
    read instead of reading them again; the results are those of Dask's path, which
    reads every weld twice (its tasks receive no arrays)."""
    import gtawid.io.store as store_io

    store = str(write_experiments(tmp_path / "s.h5", welds))
    reads, real = [], store_io.read_parts
    monkeypatch.setattr(store_io, "read_parts",
                        lambda v, names, shas: reads.extend(names) or real(v, names, shas))
    once, twice = {}, {}
    identify_batch(store, Settings(grid=GRID, jobs=1), write=once.__setitem__,
                   fail=lambda *a: pytest.fail(str(a)), chunk=3)
    assert sorted(reads) == sorted(e.name for e in welds)
    monkeypatch.setattr("gtawid.ident.batch.KEEP_BYTES", 0)     # keeps nothing
    reads.clear()
    identify_batch(store, Settings(grid=GRID, jobs=1), write=twice.__setitem__,
                   fail=lambda *a: pytest.fail(str(a)), chunk=3)
    assert sorted(reads) == sorted(2 * [e.name for e in welds])
    assert once == twice


def test_kept_welds_stay_within_their_bound_oldest_out_first(welds):
    from gtawid.ident.batch import _Kept

    size = welds[0].inputs.nbytes + welds[0].outputs.nbytes + welds[0].measured.nbytes \
        + welds[0].t.nbytes
    kept = _Kept(limit=2 * size)
    for e in welds[:3]:
        kept.put(e.name, e)
    assert list(kept.items) == [welds[1].name, welds[2].name] and kept.nbytes == 2 * size
    assert kept.take(welds[1].name) is welds[1] and kept.take(welds[1].name) is None
    assert kept.nbytes == size


def test_results_file_round_trips_and_reads_one_model_alone(tmp_path, monkeypatch):
    entries = {f"w{i}": {"experiments": [f"w{i}"],
                         "outputs": {"depression": {"criterion": "bic", "n_samples": 100 + i,
                                                    "sigma": 0.5 * i, "intercept": 8.0 + i,
                                                    "channels": {"current": {
                                                        "delay": i, "order": 1,
                                                        "coefficients": [0.1 * i]}}}}}
               for i in range(5)}
    path = tmp_path / "b.h5"
    with BatchWriter(path) as w:
        for name, entry in entries.items():
            w.add(name, entry)
        w.fail("bad", "input 'current' does not excite\noutput 'width'")
        w.attrs(operating_point={"current": 120.0}, settings={"validate": None})
    with BatchResults(path) as r:
        assert r.names() == list(entries)
        assert r.failed() == {"bad": "input 'current' does not excite output 'width'"}
        assert dict(r.iter_entries()) == entries
        assert r.attr("operating_point") == {"current": 120.0}
    reads = []
    real = batch_io._decode
    monkeypatch.setattr(batch_io, "_decode",
                        lambda raw, where: reads.append(where) or real(raw, where))
    mset = read_models(path, ["w3"]).models
    assert list(mset.models) == ["w3"]
    assert mset.models["w3"].outputs["depression"].channels["current"].delay == 3
    assert [w for w in reads if "models." in w] == [f"{path}: models.w3"]
    with pytest.raises(batch_io.DataFileError, match="no model 'nope'"):
        read_models(path, ["nope"])
    with pytest.raises(batch_io.GtawidError, match="exists"):
        BatchWriter(path)


def _dead_and_short(welds):
    dead = dataclasses.replace(welds[1], name="dead",
                               inputs=np.vstack([np.full(welds[1].n, 120.0),
                                                 welds[1].inputs[1]]))
    short = synthetic_experiment("short", welds[0].true_model, n=12, seed=5)
    return [welds[0], dead, welds[2], short, welds[3]]


def test_failed_welds_are_named_and_the_batch_goes_on(welds, tmp_path):
    store = write_experiments(tmp_path / "s.h5", _dead_and_short(welds))
    out = tmp_path / "r.h5"
    r = run("fit", store, "--out", out, *GRID_ARGS, "--jobs", 1)
    assert r.exit_code == 3, r.output
    assert "3 of 5 welds identified" in r.stderr and "2 failed" in r.stderr
    assert "dead: input 'current' does not excite" in r.stderr
    assert "short: experiment 'short': grid too large" in r.stderr
    with BatchResults(out) as b:
        assert b.names() == [welds[0].name, welds[2].name, welds[3].name, "general"]
        assert set(b.failed()) == {"dead", "short"}
        assert b.entry("general")["experiments"] == [welds[0].name, welds[2].name,
                                                    welds[3].name]
    again = run("fit", store, "--out", tmp_path / "ff.h5", *GRID_ARGS, "--fail-fast")
    assert_user_error(again, "weld 'dead' failed", "does not excite")
    assert not (tmp_path / "ff.h5").exists()


def test_batch_options_need_a_batch_file(welds, tmp_path):
    store = write_experiments(tmp_path / "s.h5", welds[:2])
    assert_user_error(run("fit", store, "--out", tmp_path / "m.json", "--executor", "dask"),
                      "give --out a name ending in .h5")
    assert_user_error(run("fit", store, "--out", tmp_path / "m.h5", "--scheduler",
                          "tcp://127.0.0.1:1"), "needs --executor dask")


def test_rga_analyze_report_read_one_model_of_a_batch_file(tmp_path):
    store, grid = tmp_path / "s.h5", ("--max-delay", 8, "--max-order", 5)
    assert run("simulate", "--out", store, "--seed", 1).exit_code == 0
    assert run("fit", store, "--out", tmp_path / "m.json", *grid).exit_code == 0
    assert run("fit", store, "--out", tmp_path / "b.h5", *grid, "--jobs", 1).exit_code == 0
    for args in (("rga", "--model", "3", "--format", "json"),
                 ("rga", "--model", "general"),
                 ("analyze", "--model", "2", "--format", "json"),
                 ("report", "--model", "1,2,3,4,5,6,general")):
        a = run(args[0], tmp_path / "m.json", *args[1:])
        b = run(args[0], tmp_path / "b.h5", *args[1:])
        assert a.exit_code == b.exit_code == 0, b.output
        if args[0] == "analyze":           # the delay spread covers the models read
            a_doc, b_doc = json.loads(a.stdout), json.loads(b.stdout)
            assert b_doc.pop("delay_spread") != a_doc.pop("delay_spread")
            assert b_doc == a_doc
        else:
            assert b.stdout == a.stdout, args
    assert_user_error(run("rga", tmp_path / "b.h5", "--model", "nope"), "no model 'nope'")


def test_batch_report_names_the_welds_that_stand_out(welds, tmp_path):
    base = welds[0].true_model
    odd_model = dataclasses.replace(base, outputs={
        o: dataclasses.replace(m, channels={
            k: dataclasses.replace(ch, coefficients=tuple(5 * c for c in ch.coefficients))
            if k == "arc_length" and o == "width" else ch for k, ch in m.channels.items()})
        for o, m in base.outputs.items()})
    odd = synthetic_experiment("odd", odd_model, n=120, seed=77, sigma=0.2, intercept=9.0)
    store = write_experiments(tmp_path / "s.h5", welds + [odd] + _dead_and_short(welds)[1:2])
    out = tmp_path / "r.h5"
    assert run("fit", store, "--out", out, *GRID_ARGS, "--jobs", 1).exit_code == 3
    r = run("batch-report", out, "--out", tmp_path / "rep.md")
    assert r.exit_code == 0, r.output
    text = (tmp_path / "rep.md").read_text()
    assert "8 welds identified, 1 failed" in text
    assert "| dead | input 'current' does not excite" in text
    doc = json.loads(run("batch-report", out, "--format", "json").stdout)
    flagged = {(o["weld"], o["output"], o["input"], o["quantity"]) for o in doc["outliers"]}
    assert ("odd", "width", "arc_length", "static_gain") in flagged
    assert all(w == "odd" for w, *_ in flagged), flagged
    # the range it states, recomputed from the file's models with numpy
    with BatchResults(out) as b:
        gains = [sum(b.entry(n)["outputs"]["width"]["channels"]["arc_length"]["coefficients"])
                 for n in b.names() if n != "general"]
    q1, q3 = np.percentile(gains, [25, 75])
    row = next(d for d in doc["distribution"] if (d["output"], d["input"], d["quantity"])
               == ("width", "arc_length", "static_gain"))
    assert row["low"] == pytest.approx(q1 - 3 * (q3 - q1)) and row["n"] == 8
    assert row["high"] == pytest.approx(q3 + 3 * (q3 - q1))
    assert q3 + 3 * (q3 - q1) < 2 * np.median(gains)      # the odd weld's gain is ~5x


def test_batch_report_plot_writes_the_four_histograms(tmp_path):
    """``--plot DIR``: delays, orders, static gains and sigma, a panel per output and input,
    and the Markdown beside them; an existing figure is kept without --force. On a
    one-input one-output batch (a panel per figure: the 2 x 2 batch above drew 14 panels;
    the two tests 3.8 -> 1.7 s of CPU with matplotlib loaded)."""
    from helpers import one_input_welds

    store = write_experiments(tmp_path / "s.h5", one_input_welds(tmp_path / "one.toml",
                                                                 ("a", "b", "c")))
    out, fig = tmp_path / "r.h5", tmp_path / "fig"
    assert run("fit", store, "--out", out, "--max-delay", 3, "--max-order", 2,
               "--jobs", 1).exit_code == 0
    r = run("batch-report", out, "--out", tmp_path / "rep.md", "--plot", fig)
    assert r.exit_code == 0, r.output
    assert "3 welds identified, 0 failed" in (tmp_path / "rep.md").read_text()
    names = ["delays.png", "orders.png", "sigma.png", "static_gains.png"]
    assert sorted(p.name for p in fig.iterdir()) == names
    assert all((fig / n).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for n in names)
    before = (fig / "delays.png").read_bytes()
    assert_user_error(run("batch-report", out, "--plot", fig), "delays.png", "--force")
    assert (fig / "delays.png").read_bytes() == before


def test_models_json_never_stacks_two_welds(welds, tmp_path, monkeypatch):
    """``fit --out models.json`` takes the streamed path, so its memory does
    not grow with the welds: no regressor matrix ever holds more than one weld (the
    stacked general model held them all, with one intercept column per weld)."""
    import sys

    from gtawid import workflows
    from gtawid.core import regressors

    real = regressors.stack

    def one_weld(experiments, *a, **k):
        assert len(experiments) == 1, f"stacked {len(experiments)} welds"
        return real(experiments, *a, **k)

    for name, module in list(sys.modules.items()):
        if name.startswith("gtawid") and getattr(module, "stack", None) is real:
            monkeypatch.setattr(module, "stack", one_weld)
    store = write_experiments(tmp_path / "s.h5", welds)
    settings = Settings(grid=GRID, jobs=1)
    workflows.fit(store, tmp_path / "m.json", settings)
    doc = json.loads((tmp_path / "m.json").read_text())
    assert list(doc["models"]) == [e.name for e in welds] + ["general"]
    g = doc["models"]["general"]["outputs"]["width"]
    k = len(welds) + len(g["parameters"]) - len(welds)
    assert g["parameters"][:len(welds)] == [f"b0[{e.name}]" for e in welds]
    assert np.shape(g["covariance"]) == (k, k) and len(g["standard_errors"]) == k


def test_models_json_of_many_welds_holds_the_coefficients_covariance(welds, tmp_path,
                                                                     monkeypatch):
    """Beyond ``STACKED_COVARIANCE_MAX`` welds the general model's
    covariance in models.json leaves the welds' intercepts out (it would grow with their
    square); what it keeps is the full covariance's coefficient block and its offsets'
    standard errors are the square roots of the full one's diagonal (oracle: the same
    fit below the threshold, every intercept a parameter)."""
    from gtawid import workflows
    from gtawid.ident import batch

    store = write_experiments(tmp_path / "s.h5", welds)
    settings = Settings(grid=GRID, jobs=1)
    workflows.fit(store, tmp_path / "full.json", settings)
    monkeypatch.setattr(batch, "STACKED_COVARIANCE_MAX", len(welds) - 1)
    workflows.fit(store, tmp_path / "small.json", settings)
    full, small = (json.loads((tmp_path / f"{n}.json").read_text())["models"]["general"]
                   for n in ("full", "small"))
    e = len(welds)
    for o, f in full["outputs"].items():
        s = small["outputs"][o]
        assert s["parameters"] == f["parameters"][e:]
        np.testing.assert_allclose(s["covariance"], np.array(f["covariance"])[e:, e:],
                                   rtol=1e-10)
        np.testing.assert_allclose(s["standard_errors"], f["standard_errors"][e:], rtol=1e-12)
        np.testing.assert_allclose([s["intercept_se"][w.name] for w in welds],
                                   np.sqrt(np.diag(f["covariance"])[:e]), rtol=1e-10)
        assert s["channels"] == f["channels"] and s["intercept"] == f["intercept"]
