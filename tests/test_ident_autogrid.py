"""``fit --grid auto``: the grid widens where a chosen delay, order or na sits at its
edge, within the record; and the smaller rough edges of the structure search.

Oracles: the bounds of :mod:`gtawid.ident.autogrid` computed by hand (record length,
persistence order of a sum of sinusoids: 2 per frequency, Soderstrom & Stoica); a slow
simulated plant (first order, time constant 50 samples) whose order the default grid
cuts off ends interior with auto, a fast one (time constant 2 samples) is written byte
for byte as with ``--grid fixed``; the one-experiment general model equals the one the
pooled search gives (``--no-general`` beside it); a capped step response by hand.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import synthetic_experiment
from helpers import assert_user_error, one_input_process, run

from gtawid.analysis.dynamics import analyze_channels
from gtawid.core.experiment import Experiment
from gtawid.core.model import Channel, MAModel, OutputModel
from gtawid.ident.autogrid import (RECORD_MARGIN, Bound, edges, extend, grid_bound,
                                   stopped_line)
from gtawid.ident.search import Grid
from gtawid.io.store import write_experiments


def _first_order(tau: float, taps: int) -> tuple[float, ...]:
    """The sampled first-order kernel of gain 0.08 per A (per 10 A of input scale)."""
    a = np.exp(-1.0 / tau)
    return tuple(0.08 * (1 - a) * a ** np.arange(taps))


def _one_input_store(path, tau: float, n: int, sigma: float):
    plant = MAModel({"depression": OutputModel(
        {"current": Channel(1, int(8 * tau), _first_order(tau, int(8 * tau)))}, 9.0)})
    return write_experiments(path, [synthetic_experiment("1", plant, n, seed=1, sigma=sigma,
                                                         hold=3)])


# ------------------------------------------------------------------------- the bounds

class _Persistent(Bound):
    """A bound whose excitation is persistently exciting of order ``order``."""

    def __init__(self, n_samples, n_inputs, order):
        super().__init__(n_samples, n_inputs)
        object.__setattr__(self, "order", order)

    def persistence(self, upto):
        return min(upto, self.order)


def test_bounds_by_hand():
    b = _Persistent(n_samples=200, n_inputs=2, order=66)
    # n - D - M >= 4 (2 M + 1): M <= (200 - 10 - 4) // 9 = 20
    assert b.max_order(10) == (20, "the record length")
    assert b.max_delay(20) == (200 - 20 - RECORD_MARGIN * 41, "the record length")
    assert _Persistent(200, 2, 12).max_order(10) == (12, "the persistence order of the "
                                                   "excitation")
    x = extend(Grid(10, 15), ["order"], b)                # 30 wanted, 20 allowed
    assert x.after == Grid(10, 20) and x.limits == ("the record length",)
    assert extend(Grid(10, 20), ["order"], b) is None
    assert "max_order 20 (the record length)" in stopped_line(Grid(10, 20), ["order"], b)
    # the delays are narrowed to twice the largest chosen one (>= 5) for a longer order
    assert extend(Grid(25, 6), ["order"], _Persistent(10_000, 1, 500), 4).after == Grid(8, 12)
    assert extend(Grid(0, 6), ["delay"], _Persistent(10_000, 1, 500)).after == Grid(1, 6)
    assert edges([{"delay": 3, "at_edge": ["order"]}, {"delay": 7, "at_edge": []}]) == (
        ["order"], 7)


def test_the_persistence_order_of_the_excitation_bounds_the_grid():
    t = np.arange(400)
    u = 120 + 5 * (np.sin(0.3 * t) + np.sin(0.9 * t) + np.sin(1.7 * t))   # order 6
    e = Experiment("s", 0.5, u[None], np.zeros((1, 400)), np.ones((1, 400), bool),
                   t * 0.5, input_names=("current",), output_names=("depression",),
                   operating_point={"current": 120.0})
    b = grid_bound([e])
    x = extend(Grid(3, 4), ["order"], b)                  # 8 wanted, 6 allowed
    assert x.after == Grid(3, 6)
    assert x.limits == ("the persistence order of the excitation",)
    assert b.to_dict()["persistence_order"] == {"checked_to": 8, "order": 6}
    assert (b.n_samples, b.n_inputs, b.persistence(20)) == (400, 1, 6)


# ------------------------------------------------------------------- fit --grid auto

def test_a_slow_plant_ends_interior_with_auto(tmp_path):
    store = _one_input_store(tmp_path / "slow.h5", tau=50, n=600, sigma=0.05)
    out = tmp_path / "m.json"
    fixed = run("fit", store, "--out", tmp_path / "f.json", "--max-delay", "4",
                "--max-order", "6")
    assert "order 6 = max_order 6" in fixed.stdout          # cut off by the small grid
    r = run("fit", store, "--out", out, "--grid", "auto", "--max-delay", "4",
            "--max-order", "6")
    assert r.exit_code == 0, r.output
    doc = json.loads(out.read_text())
    auto = doc["settings"]["grid_auto"]
    assert auto["start"] == {"max_delay": 4, "max_order": 6}
    said = [ln for ln in r.stderr.splitlines() if ln.startswith("--grid auto:")]
    assert len(said) == len(auto["extensions"]) >= 2
    for x in auto["extensions"]:
        assert "order" in x["at_edge"] and x["max_order"][1] > x["max_order"][0]
    # interior: no chosen delay or order is the final grid's largest
    for m in doc["models"].values():
        for entry in m["outputs"].values():
            for ch in entry["channels"].values():
                assert ch["at_edge"] == [] and ch["order"] < doc["settings"]["max_order"]
                assert ch["delay"] < doc["settings"]["max_delay"]
    # within the bounds: the record length (n = 600, one input)
    s = doc["settings"]
    assert 600 - s["max_lag"] >= RECORD_MARGIN * (s["max_order"] + 1)
    assert "At the edge" not in r.stdout


def test_a_fast_plant_is_unchanged_by_auto(tmp_path):
    store = _one_input_store(tmp_path / "fast.h5", tau=2, n=200, sigma=0.02)
    auto, fixed = tmp_path / "a.json", tmp_path / "f.json"
    r = run("fit", store, "--out", auto)                   # default: auto
    assert r.exit_code == 0 and "--grid auto" not in r.stderr, r.output
    assert run("fit", store, "--out", fixed, "--grid", "fixed").exit_code == 0
    assert auto.read_bytes() == fixed.read_bytes()
    assert "grid_auto" not in json.loads(auto.read_text())["settings"]


def test_grid_auto_is_refused_for_a_batch(tmp_path):
    store = _one_input_store(tmp_path / "fast.h5", tau=2, n=100, sigma=0.02)
    assert_user_error(run("fit", store, "--out", tmp_path / "b.h5", "--grid", "auto"),
                      "--grid auto is for models.json")


# ------------------------------------------- rough edges of the structure search

def test_one_experiment_searches_once_and_its_general_model_is_its_own(tmp_path):
    store = _one_input_store(tmp_path / "one.h5", tau=2, n=150, sigma=0.02)
    both, alone = tmp_path / "g.json", tmp_path / "n.json"
    r = run("fit", store, "--out", both, "--max-delay", "3", "--max-order", "8")
    assert run("fit", store, "--out", alone, "--max-delay", "3", "--max-order", "8",
               "--no-general").exit_code == 0
    assert "32 structures scored" in r.stderr             # (3 + 1) * 8, once
    doc = json.loads(both.read_text())
    own, general = doc["models"]["1"], doc["models"]["general"]
    assert json.loads(alone.read_text())["models"]["1"] == own
    assert general["experiments"] == ["1"]
    for o, d in own["outputs"].items():
        g = dict(general["outputs"][o])
        assert g.pop("intercept") == {"1": d["intercept"]}
        assert g == {k: v for k, v in d.items() if k != "intercept"}


def test_a_capped_step_response_is_not_settled():
    # order 4 at the grid's edge, still rising at its last tap: not settled within
    # (d + M) T = 5 * 0.5 s; the same channel not at the edge keeps its times
    ch = Channel(1, 4, (0.1, 0.1, 0.1, 0.7))
    model = MAModel({"y": OutputModel({"u": ch}, 0.0)})
    capped = analyze_channels(model, 0.5, None, None, {"y": {"u"}})["y"].channels["u"]
    free = analyze_channels(model, 0.5, None)["y"].channels["u"]
    # s = [0, 0, .1, .2, .3, 1.0]: the 63 % and 95 % bands are entered at the last sample
    assert free.t63_s == free.t95_s == 2.5 and free.settled(0.95)
    assert not capped.settled(0.63) and not capped.settled(0.95)
    d = capped.to_dict()
    assert d["t63_s"] is None and d["t95_s"] is None
    assert d["not_settled_within_s"] == {"t63": 2.5, "t95": 2.5}
    assert free.to_dict()["t95_s"] == 2.5 and "not_settled_within_s" not in free.to_dict()


def test_analyze_says_not_settled_for_an_order_at_the_edge(tmp_path):
    store = _one_input_store(tmp_path / "slow.h5", tau=30, n=300, sigma=0.05)
    models = tmp_path / "m.json"
    assert run("fit", store, "--out", models, "--max-delay", "3",
               "--max-order", "4").exit_code == 0
    r = run("analyze", models, "--model", "1")
    assert r.exit_code == 0, r.output
    said = next(ln for ln in r.stdout.splitlines() if ln.startswith("- model 1, "))
    assert said.startswith("- model 1, depression <- current: order 4 is the grid's largest")
    assert "t95 >= " in said
    j = json.loads(run("analyze", models, "--model", "1", "--format", "json").stdout)
    ch = j["models"]["1"]["outputs"]["depression"]["channels"]["current"]
    assert ch["t95_s"] is None and ch["order_at_edge"] is True
    assert ch["not_settled_within_s"]["t95"] == pytest.approx(
        (ch["delay"] + ch["order"]) * 0.5)


def test_control_refuses_an_input_without_a_permitted_range(tmp_path):
    from gtawid.io.process import read_process

    p = read_process(one_input_process(tmp_path / "open.toml", inputs=("u", "u", "V"),
                                       outputs=("y", "y", "mm"), operating_point=2.0,
                                       permitted_range=(float("-inf"), float("inf"))))
    rng = np.random.default_rng(3)
    dev = np.repeat(rng.choice([-1.0, 1.0], 30), 4)
    y = 5.0 + 0.05 * rng.standard_normal(120)
    y[2:] += 0.8 * dev[:-2]
    t = np.arange(120) * p.period
    weld = Experiment("a", p.period, (2.0 + dev)[None], y[None], np.ones((1, 120), bool),
                      t, input_names=("u",), output_names=("y",),
                      operating_point={"u": 2.0}, process=p)
    store, models = tmp_path / "s.h5", tmp_path / "m.json"
    write_experiments(store, [weld])
    assert run("fit", store, "-o", models, "--max-delay", "3", "--max-order", "3",
               "--jobs", "1").exit_code == 0
    assert_user_error(run("control", "--models", models, "--plant", "general",
                          "--controller", "pi", "--setpoint", "6", "--out",
                          tmp_path / "r.h5"), "input 'u'", "no finite permitted range")


# ---------------------------------------------- the grid decided on a bounded sample

def _slow_and_fast_store(path, kinds: str):
    """One weld per letter of ``kinds``: ``s`` a slow plant (tau 5 samples, its order
    cut off by a 2/3 grid), ``f`` a fast one (tau 0.5), 200 samples each."""
    def weld(name, tau):
        taps = max(2, int(8 * tau))
        plant = MAModel({"depression": OutputModel(
            {"current": Channel(1, taps, _first_order(tau, taps))}, 9.0)})
        return synthetic_experiment(name, plant, 200, seed=int(name), sigma=0.05, hold=3)
    return write_experiments(path, [weld(str(k + 1), 5 if c == "s" else 0.5)
                                    for k, c in enumerate(kinds)])


def _counting_fits(monkeypatch, sample: int) -> list:
    """The ``experiments`` of every call of the streamed fit (identify_batch), with
    ``--grid auto`` deciding on ``sample`` welds."""
    from gtawid.ident import autogrid, batch

    monkeypatch.setattr(autogrid, "SAMPLE_WELDS", sample, raising=False)
    calls, real = [], batch.identify_batch

    def counted(store, settings, **kw):
        calls.append(kw.get("experiments"))
        return real(store, settings, **kw)
    monkeypatch.setattr(batch, "identify_batch", counted)
    return calls


def _channels(doc) -> dict:
    return {(m, o, u): ch for m, entry in doc["models"].items()
            for o, d in entry["outputs"].items() for u, ch in d["channels"].items()}


def test_the_grid_is_decided_on_a_sample_and_the_store_fitted_once(tmp_path, monkeypatch):
    store = _slow_and_fast_store(tmp_path / "s.h5", "ss")
    calls = _counting_fits(monkeypatch, 1)
    out = tmp_path / "auto.json"
    r = run("fit", store, "--out", out, "--grid", "auto", "--max-delay", "2",
            "--max-order", "3", "--jobs", "1")
    assert r.exit_code == 0, r.output
    whole = [c for c in calls if c is None]
    assert len(whole) == 1 and len(calls) >= 3           # trials on weld 1, then once
    assert all(c == ["1"] for c in calls if c not in whole)
    doc = json.loads(out.read_text())
    s = doc["settings"]
    assert s["grid_auto"]["sample"] == {"welds": 1, "of": 2}
    assert len(s["grid_auto"]["extensions"]) == len(calls) - 2 >= 1
    said = [ln for ln in r.stderr.splitlines() if ln.startswith("--grid auto:")]
    assert said[0] == "--grid auto: deciding the grid on the first 1 of 2 welds"
    assert said[-1].startswith("--grid auto: fitting all 2 welds once, max_delay "
                               f"{s['max_delay']}, max_order {s['max_order']}")
    # the same fit as the chosen grid given explicitly
    fixed = tmp_path / "fixed.json"
    assert run("fit", store, "--out", fixed, "--max-delay", s["max_delay"],
               "--max-order", s["max_order"], "--jobs", "1").exit_code == 0
    want = json.loads(fixed.read_text())
    got, ref = _channels(doc), _channels(want)
    assert got.keys() == ref.keys() and len(got) == 3        # 2 welds and general
    for k, ch in got.items():
        assert (ch["delay"], ch["order"]) == (ref[k]["delay"], ref[k]["order"])
        np.testing.assert_allclose(ch["coefficients"], ref[k]["coefficients"],
                                   rtol=0, atol=1e-10)
    for m, entry in doc["models"].items():
        for o, d in entry["outputs"].items():
            np.testing.assert_allclose(d["intercept"] if m != "general" else list(
                d["intercept"].values()), (lambda w: w if m != "general" else list(
                    w.values()))(want["models"][m]["outputs"][o]["intercept"]),
                rtol=0, atol=1e-10)


def test_an_edge_left_in_the_stores_fit_is_said_not_searched_again(tmp_path, monkeypatch):
    store = _slow_and_fast_store(tmp_path / "s.h5", "fss")       # weld 1 fast: inside
    calls = _counting_fits(monkeypatch, 1)
    auto, fixed = tmp_path / "auto.json", tmp_path / "fixed.json"
    r = run("fit", store, "--out", auto, "--grid", "auto", "--max-delay", "2",
            "--max-order", "3", "--jobs", "1")
    assert r.exit_code == 0, r.output
    assert calls == [["1"], None]             # a trial on weld 1, then the store
    said = [ln for ln in r.stderr.splitlines() if ln.startswith("--grid auto:")]
    assert len(said) == 1 and said[0].startswith(
        "--grid auto: in the fit of all 3 welds a chosen ") and "order" in said[0]
    assert "the grid's largest (it was decided on the first 1): not searched again" \
        in said[0]
    assert "order 3 = max_order 3" in r.stdout              # the edge notes say which
    assert run("fit", store, "--out", fixed, "--max-delay", "2", "--max-order", "3",
               "--jobs", "1", "--grid", "fixed").exit_code == 0
    assert auto.read_bytes() == fixed.read_bytes()           # nothing widened: as fixed


# ---------------------------------------------------- the ARX output lags follow too

def _arx_store(tmp_path, a, seed: int):
    """One weld of a one-input ARX plant ``y = sum a_i y(k-i) + 0.5 u(k-2) + 0.3 u(k-3)
    + e`` (``e`` 0.05), 600 samples, under a process of operating point 500 W."""
    import dataclasses

    from test_ident_arx_search import arx_plant

    from gtawid.io.process import read_process

    proc = read_process(one_input_process(tmp_path / "p.toml", dead_time=0.0))
    e = arx_plant(np.random.default_rng(seed), {"gap": (list(a), {"power": (1, [0.5, 0.3])})},
                  n=600, sigma=0.05, inputs=("power",), name="1")
    return write_experiments(tmp_path / "s.h5", [dataclasses.replace(
        e, inputs=500 + e.inputs, process=proc, operating_point={"power": 500.0})])


def _fit_arx(store, out, *more):
    return run("fit", store, "-o", out, "--jobs", "1", "--model-class", "arx",
               "--max-delay", "3", "--max-order", "3", "--no-general", *more)


def test_bounds_of_max_na_by_hand():
    # n - max(L, na) >= 4 (c M + na + 1); L = 10, M = 6, one input: na > L, so
    # 1000 - na >= 4 (7 + na): na <= (1000 - 28) // 5 = 194
    assert _Persistent(1000, 1, 66).max_na(4, 6, 16) == (194, "the record length")
    # na <= L = 30: 200 - 30 >= 4 (2 * 20 + na + 1): na <= 1
    assert _Persistent(200, 2, 66).max_na(10, 20, 8) == (1, "the record length")
    # persistent of order 12: na + M <= 12 with M = 6
    assert _Persistent(1000, 1, 12).max_na(4, 6, 16) == (
        6, "the persistence order of the excitation")
    # three inputs on the default grid: 390 ** 3 structures per na, over the cost
    b = _Persistent(10 ** 6, 3, 1000)
    assert b.max_na(25, 15, 8)[1] == "the search cost (5,000,000 structures)"
    assert extend(Grid(25, 15), ["na"], b, 3, max_na=4) is None
    assert "max_na 4 (the search cost" in stopped_line(Grid(25, 15), ["na"], b, 4)
    x = extend(Grid(4, 6), ["na"], _Persistent(1000, 1, 12), 2, max_na=4)
    assert (x.after, x.na, x.limits) == (Grid(4, 6), (4, 6), (
        "the persistence order of the excitation",))
    assert "max_na 4 -> 6" in x.line() and x.to_dict()["max_na"] == [4, 6]
    rows = [{"na": 4, "delay": 1, "at_edge": []}]
    assert edges(rows, 4) == (["na"], 1) and edges(rows, 5) == ([], 1)
    assert edges(rows) == ([], 1) and edges([{"na": 0, "delay": 0}], 0) == ([], 0)


def test_a_long_arx_denominator_widens_max_na_until_interior(tmp_path):
    import itertools

    from statsmodels.regression.linear_model import OLS

    # six poles (na = 6), beyond the starting max_na 2
    a = -np.real(np.poly([0.9, 0.6, 0.5 + 0.5j, 0.5 - 0.5j, -0.4 + 0.4j, -0.4 - 0.4j]))[1:]
    store, out = _arx_store(tmp_path, a, seed=5), tmp_path / "m.json"
    r = _fit_arx(store, out, "--max-na", "2", "--grid", "auto")
    assert r.exit_code == 0, r.output
    doc = json.loads(out.read_text())
    s = doc["settings"]
    auto = s["grid_auto"]
    assert auto["start"] == {"max_delay": 3, "max_order": 3, "max_na": 2}
    nas = [x["max_na"] for x in auto["extensions"]]
    assert nas[0][0] == 2 and nas[-1][1] == s["max_na"] > 6 and all(
        b == 2 * a for a, b in nas if b != a)
    said = [ln for ln in r.stderr.splitlines() if ln.startswith("--grid auto:")]
    assert len(said) == len(auto["extensions"]) and "max_na 2 -> 4" in said[0]
    entry = doc["models"]["1"]["outputs"]["gap"]
    ch = entry["channels"]["power"]
    na, d, m = entry["ar"]["na"], ch["delay"], ch["order"]
    assert entry["ar"]["at_edge"] == [] and ch["at_edge"] == []        # interior
    assert (na, d, m) == (6, 1, 2)                                     # the truth
    # the oracle: BIC of every structure of the final grid by numpy lstsq
    from gtawid.io.store import read_experiments
    exp = read_experiments(store)[0]
    u, y = exp.inputs[0] - 500.0, exp.outputs[0]
    lag = max(s["max_lag"], s["max_na"])
    k = np.arange(lag, exp.n)

    def design(na, d, m):
        return np.column_stack([np.ones(k.size)] + [y[k - i] for i in range(1, na + 1)]
                               + [u[k - d - j] for j in range(1, m + 1)])

    def bic(na, d, m):
        x = design(na, d, m)
        res = y[k] - x @ np.linalg.lstsq(x, y[k], rcond=None)[0]
        return k.size * np.log(res @ res / k.size) + x.shape[1] * np.log(k.size)

    grid = itertools.product(range(s["max_na"] + 1), range(s["max_delay"] + 1),
                             range(1, s["max_order"] + 1))
    assert min(grid, key=lambda g: bic(*g)) == (na, d, m)
    # the coefficients: statsmodels OLS on the chosen structure, on the fit's samples
    ols = OLS(y[k], design(na, d, m)).fit()
    assert entry["n_samples"] == k.size
    np.testing.assert_allclose(entry["ar"]["coefficients"], ols.params[1:na + 1],
                               rtol=1e-8)
    np.testing.assert_allclose(ch["coefficients"], ols.params[na + 1:], rtol=1e-8)


def test_an_interior_arx_na_is_not_widened(tmp_path):
    store = _arx_store(tmp_path, [0.7], seed=6)                # na = 1 < max_na 4
    auto, fixed = tmp_path / "a.json", tmp_path / "f.json"
    r = _fit_arx(store, auto, "--max-na", "4", "--grid", "auto")
    assert r.exit_code == 0 and "--grid auto" not in r.stderr, r.output
    assert _fit_arx(store, fixed, "--max-na", "4", "--grid", "fixed").exit_code == 0
    assert auto.read_bytes() == fixed.read_bytes()
    doc = json.loads(auto.read_text())
    assert "grid_auto" not in doc["settings"] and doc["settings"]["max_na"] == 4
    assert doc["models"]["1"]["outputs"]["gap"]["ar"]["na"] == 1
