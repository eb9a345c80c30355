"""``fit --validate FILE`` without ``--model-class`` chooses the class per output by the
free-run fit % on the held-out welds (:func:`gtawid.ident.validation.choose_class`):
checked against a numpy computation of the fit % of the written models' simulations, an
unstable candidate, and the explicit ``--model-class`` path left as it was."""

from __future__ import annotations

import json
from collections import Counter

import numpy as np
import pytest
from conftest import OPERATING_POINT, synthetic_experiment
from helpers import run
from scipy.signal import lfilter

from gtawid.core.model import MODEL_CLASSES, RATIONAL_CLASSES, Channel, MAModel, OutputModel
from gtawid.ident.validation import choose_class, is_unstable
from gtawid.io.models import load_models
from gtawid.io.store import read_experiments, write_experiments

SMALL = ("--max-delay", "2", "--max-order", "2", "--jobs", "1", "--no-general")
CHOOSE = ("--taps", "8")                        # the fir-kernel candidate's, small: fast


def _plant(ar: tuple[float, ...] | None) -> MAModel:
    """Two outputs: ``depression`` first order with pole ``ar`` (slow: ARX's), or the
    moving average ``0.8 q^-1 + 0.4 q^-2`` (None), ``width`` always that FIR."""
    fir = {"current": Channel(0, 2, (0.8, 0.4)), "arc_length": Channel(1, 1, (-0.5,))}
    slow = {"current": Channel(0, 1, (0.1,)), "arc_length": Channel(0, 1, (-0.05,))}
    return MAModel({"depression": OutputModel(slow if ar else fir, 1.0, ar=ar),
                    "width": OutputModel(fir, 2.0)},
                   model_class="arx" if ar else "ma")


def _stores(d, ar):
    truth = _plant(ar).as_fir()                 # simulated as its impulse responses
    train = write_experiments(d / "train.h5", [synthetic_experiment(
        "1", truth, 300, seed=1, sigma=0.02, hold=8)])
    held = write_experiments(d / "held.h5", [synthetic_experiment(
        "h", truth, 200, seed=2, sigma=0.02, hold=8, intercept=1.5)])
    return train, held


def _numpy_fit(om: OutputModel, exp, j: int, skip: int) -> float:
    """The free-run fit % of ``om`` on output ``j`` of ``exp`` after ``skip`` samples,
    by lfilter and the least-squares offset written out, and the formula
    100 (1 - |y - yhat| / |y - mean y|)."""
    u = exp.inputs - np.array([OPERATING_POINT[k] for k in exp.input_names])[:, None]
    den = np.r_[1.0, -np.asarray(om.ar or ())]
    x = sum(lfilter(ch.impulse_response(), den, row) for row, ch in
            zip(u, om.channels.values()))
    y, x = exp.outputs[j][skip:], x[skip:]
    b = np.mean(y - x)                          # yhat = x + b: the offset's least squares
    return 100 * (1 - np.linalg.norm(y - x - b) / np.linalg.norm(y - y.mean()))


@pytest.mark.parametrize("ar, want", [((0.95,), "arx"), (None, "ma")])
def test_the_class_of_the_best_held_out_fit_is_chosen(tmp_path, ar, want):
    train, held = _stores(tmp_path, ar)
    out = tmp_path / "m.json"
    # the offset alone (the free run from rest): what _numpy_fit writes out
    r = run("fit", train, "--out", out, *SMALL, *CHOOSE, "--validate", held,
            "--initial-state", "offset")
    assert r.exit_code == 0, r.output
    doc = json.loads(out.read_text())
    choice = doc["validation"]["class_choice"]
    assert "Model class chosen by validation" in r.output
    scores = {(s["output"], s["model_class"]): s for s in choice["scores"]}
    exp = read_experiments(held)[0]
    ms = load_models(out).models["1"]
    for j, o in enumerate(exp.output_names):
        n = {scores[o, c]["n_samples"] for c in MODEL_CLASSES}
        assert len(n) == 1                      # every class on the same samples
        skip = exp.n - n.pop()
        best = max(MODEL_CLASSES, key=lambda c: scores[o, c]["fit_free"])
        assert choice["chosen"][o] == best
        # the written model's fit %, recomputed with numpy on the same samples
        assert scores[o, best]["fit_free"] == pytest.approx(
            _numpy_fit(ms.outputs[o], exp, j, skip), abs=1e-8)
    if want == "arx":       # a first-order plant: arx, or oe (the same form) within noise
        cls = choice["chosen"]["depression"]
        assert cls in RATIONAL_CLASSES
        assert ms.outputs["depression"].na >= 1
        assert doc["models"]["1"]["model_class"] in RATIONAL_CLASSES
        assert abs(scores["depression", "oe"]["fit_free"]
                   - scores["depression", "arx"]["fit_free"]) < 1.0
        assert scores["depression", cls]["fit_free"] > scores["depression", "ma"][
            "fit_free"] + 10
    else:                   # a moving average: ma chosen, or the classes within noise
        for o in exp.output_names:
            fits = [scores[o, c]["fit_free"] for c in MODEL_CLASSES]
            assert choice["chosen"][o] == "ma" or max(fits) - scores[o, "ma"][
                "fit_free"] < 1.0
    # the validation rows are the chosen models' (named as in the file)
    assert {row["model"] for row in doc["validation"]["rows"]} == {"1"}


def test_an_unstable_candidate_is_never_chosen():
    exp = synthetic_experiment("h", _plant(None), 120, seed=3, sigma=0.02, hold=8)
    ma = _plant(None)
    grow = MAModel({o: OutputModel(m.channels, m.intercept, ar=(1.2,))
                    for o, m in ma.outputs.items()}, model_class="arx")
    assert is_unstable(grow.outputs["width"]) and not is_unstable(ma.outputs["width"])
    # the unstable model first: it would win a tie, and nothing about it is finite
    v = choose_class({"arx": {"m": grow}, "ma": {"m": ma}}, [exp], OPERATING_POINT,
                     reference="m", initial_state="offset")
    assert v.choice.chosen == {"depression": "ma", "width": "ma"}
    arx = [s for s in v.choice.scores if s["model_class"] == "arx"]
    assert all(s["unstable"] and s["fit_free"] is None and not s["chosen"] for s in arx)
    assert "arx unstable" in "\n".join(v.choice.lines())
    # the rows and traces are the chosen models', under their own names
    assert {(r["model"], r["output"]) for r in v.rows} == {("m", "depression"), ("m", "width")}
    assert set(v.traces) == {("m", "depression", "h"), ("m", "width", "h")}


def test_an_explicit_model_class_is_unchanged(tmp_path):
    """``--model-class`` given: no class choice, the file as validate() of one class
    (the models and rows those of the class's own fit without --validate FILE)."""
    train, held = _stores(tmp_path, (0.95,))
    for cls in ("ma", "arx"):
        a, b = tmp_path / f"{cls}.json", tmp_path / f"{cls}0.json"
        assert run("fit", train, "--out", a, *SMALL, "--model-class", cls,
                   "--validate", held).exit_code == 0
        assert run("fit", train, "--out", b, *SMALL, "--model-class", cls).exit_code == 0
        da, db = json.loads(a.read_text()), json.loads(b.read_text())
        assert "class_choice" not in da["validation"]
        assert da["models"] == db["models"]


def test_a_class_that_cannot_be_fitted_is_left_out(tmp_path):
    train, held = _stores(tmp_path, None)
    out = tmp_path / "m.json"
    r = run("fit", train, "--out", out, *SMALL, "--taps", "400", "--validate", held)
    assert r.exit_code == 0, r.output
    choice = json.loads(out.read_text())["validation"]["class_choice"]
    assert "taps 400 is too many" in choice["skipped"]["fir-kernel"]
    assert {s["model_class"] for s in choice["scores"]} == {"ma", "arx", "oe", "subspace"}
    assert "not a candidate: fir-kernel" in r.output


def test_choosing_the_class_with_grid_auto_reads_the_training_store_once(tmp_path,
                                                                         monkeypatch):
    """`fit --validate FILE --grid auto` fits three classes, each widening its grid (the
    slow plant's choice at max_order 1 is at the edge): the training welds are read once
    for all of them and the grid's bound (it opened the store 8 times, again per class),
    through the one handle the fit keeps open (gtawid.io.store.kept_open: 3 opens
    before). Oracle: h5py's own File, counted; the same choice as `--grid auto` per class
    would make."""
    from gtawid import workflows
    from gtawid.ident.identify import Settings
    from helpers import count_h5_opens

    train, held = _stores(tmp_path, (0.9,))
    opened = count_h5_opens(monkeypatch)
    done = workflows.fit(train, tmp_path / "m.json",
                         Settings(jobs=1, general=False, taps=8), grid="auto",
                         max_delay=2, max_order=1, held_out=held)
    assert any("max_order 1 ->" in line for line in done.notes)     # a class widened
    # listed once and its first weld read once (the held-out file's process, as `fit`
    # does for every class), the welds once for the three classes and their bounds: one
    # handle for all three reads
    assert opened.count(str(train)) == 1


def test_a_small_choice_runs_in_this_process(tmp_path, monkeypatch):
    """`--jobs 2` on a fit of a few thousand structures: no worker pool is started (each
    worker would import the fits' modules again)."""
    import gtawid.ident.executor as executor

    def no_pool(jobs):
        raise AssertionError(f"a pool of {jobs} workers was started")

    train, held = _stores(tmp_path, (0.95,))
    monkeypatch.setattr(executor, "local_pool", no_pool)
    r = run("fit", train, "--out", tmp_path / "m.json", "--max-delay", "2", "--max-order",
            "2", "--no-general", *CHOOSE, "--jobs", "2", "--validate", held)
    assert r.exit_code == 0, r.output


def test_a_diverging_candidate_is_scored_unstable_without_numpy_warnings():
    # a pole of 3: the free run overflows to inf within 400 samples (the CD player's ARX
    # printed "warning: invalid value encountered in scalar divide")
    import warnings
    exp = synthetic_experiment("h", _plant(None), 400, seed=3, sigma=0.02, hold=8)
    ma = _plant(None)
    wild = MAModel({o: OutputModel(m.channels, m.intercept, ar=(3.0,))
                    for o, m in ma.outputs.items()}, model_class="arx")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        v = choose_class({"ma": {"m": ma}, "arx": {"m": wild}}, [exp], OPERATING_POINT,
                         reference="m")
    assert v.choice.chosen == {"depression": "ma", "width": "ma"}
    assert all(s["unstable"] for s in v.choice.scores if s["model_class"] == "arx")


@pytest.mark.parametrize("grid", ["fixed", "auto"])
def test_the_choice_fits_each_class_as_its_own_fit_would(tmp_path, monkeypatch, grid):
    """The choice runs the ARX search first and its MA searches take the ARX searches'
    ``na = 0`` tables (gtawid.ident.search.shared_tables): the MA models it scores are
    those of `fit --model-class ma` to the bit (with `--grid auto` each class widening its
    own grid), and an MA search on a grid and sample the ARX search scored computes no
    table."""
    from gtawid.ident import search as search_module

    train, held = _stores(tmp_path, None)
    args = ("--max-delay", "3", "--max-order", "1", "--jobs", "1", "--no-general",
            "--grid", grid)
    alone = {}
    for cls in ("ma", "arx"):
        out = tmp_path / f"{cls}.json"
        r = run("fit", train, "--out", out, *args, "--model-class", cls, "--validate", held,
                "--initial-state", "offset")
        assert r.exit_code == 0, r.output
        alone[cls] = json.loads(out.read_text())
    tables = []
    real = search_module._rss_and_gram
    monkeypatch.setattr(search_module, "_rss_and_gram",
                        lambda data, g, *a: tables.append(g) or real(data, g, *a))
    out = tmp_path / "m.json"
    r = run("fit", train, "--out", out, *args, *CHOOSE, "--validate", held,
            "--initial-state", "offset")
    assert r.exit_code == 0, r.output
    doc = json.loads(out.read_text())
    scores = {(s["output"], s["model_class"]): s for s in
              doc["validation"]["class_choice"]["scores"]}
    exp = read_experiments(held)[0]
    for cls in ("ma", "arx"):
        # the choice's candidate is the class's own model: its free run, by numpy
        own = load_models(tmp_path / f"{cls}.json").models["1"]
        for j, o in enumerate(exp.output_names):
            skip = exp.n - scores[o, cls]["n_samples"]
            assert scores[o, cls]["fit_free"] == pytest.approx(
                _numpy_fit(own.outputs[o], exp, j, skip), abs=1e-8)
    if grid == "auto":
        lines = r.output.splitlines()
        assert any(line.startswith("ma: ") and "max_order 1 ->" in line
                   for line in lines)                      # the MA class widened its grid
        # said in the classes' order, though the ARX class was fitted first
        firsts = [next(i for i, ln in enumerate(lines) if ln.startswith(f"{c}: "))
                  for c in ("ma", "arx")]
        assert firsts == sorted(firsts)
    for o in exp.output_names:      # scored in the classes' order
        assert [s["model_class"] for s in doc["validation"]["class_choice"]["scores"]
                if s["output"] == o] == list(MODEL_CLASSES)
    # the start grid's table computed once per output (two), by the ARX search: none
    # again for the MA search (a wider grid with max_na 8 > its longest lag starts the
    # ARX common sample later: the MA search's is its own)
    counted = Counter(tables)
    assert counted[tables[0]] == 2, counted
    if grid == "fixed":
        assert set(counted.values()) == {2}, counted
