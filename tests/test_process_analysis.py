"""``fit -> rga -> analyze`` under processes other than the paper's.

A 3-input, 3-output store is written from synthetic welds of
``experiments/travel_speed.toml`` (numpy, seeded), fitted with the CLI on a small grid, and
checked against independent oracles: the fitted RSS, coefficients and intercepts of one
output against statsmodels OLS on lagged regressors built here with numpy (inputs in
deviation from the operating point, lags ``d+1 .. d+M`` per channel, one intercept per
experiment for the general model and one for an individual model, on the rows where the
grid's longest lag ``max_delay + max_order`` exists and the output is measured:
``gtawid/core/regressors.py``); the 3x3 relative gains against ``G * inv(G).T`` of the
static gains summed from the fitted coefficients, the pairing against a brute force over
the permutations. A 1-input, 1-output process runs the same chain. Models of another
process are refused by name, and the paper's ``rga``/``analyze`` outputs (the Makefile's
``results/rga.md`` and ``results/analysis.md`` commands) are the same bytes with and
without ``--process experiments/paper1996.toml``.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
from helpers import (assert_same_values, assert_user_error, one_input_process, run,
                     simulated_case)
from numpy.testing import assert_allclose

from gtawid.core.experiment import Experiment
from gtawid.io.process import read_process
from gtawid.io.store import write_experiments

ROOT = Path(__file__).resolve().parents[1]
TRAVEL = ROOT / "experiments" / "travel_speed.toml"
PAPER = ROOT / "experiments" / "paper1996.toml"
GRID = ("--max-delay", "4", "--max-order", "3")
MAX_LAG = 4 + 3

# {output: {input: (delay, coefficients)}} in output units per input unit; intercepts
# 5, 6, 7 (+ a per-weld shift), noise sigma 0.05. Diagonal pairing by construction.
TRUTH3 = {"depression": {"current": (1, [0.02, 0.01]), "arc_length": (0, [-0.05]),
                         "travel_speed": (2, [0.3, 0.2])},
          "width": {"current": (2, [0.01]), "arc_length": (1, [0.6, 0.3]),
                    "travel_speed": (0, [-0.4])},
          "back_width": {"current": (0, [0.03, 0.02, 0.01]), "arc_length": (3, [0.1]),
                         "travel_speed": (1, [-1.5, -0.5])}}


def _weld(process, truth, name: str, n: int, rng: np.random.Generator,
          first_measured: int, holes=()) -> Experiment:
    """One weld: inputs held 3 samples at uniform levels in the permitted range, outputs
    the MA truth of the deviations plus an intercept and white noise, measured from
    ``first_measured`` (samples) except at ``holes`` (output index, slice)."""
    ins, outs = process.input_names, process.output_names
    lo = np.array([process.permitted_range[u][0] for u in ins])
    hi = np.array([process.permitted_range[u][1] for u in ins])
    levels = rng.uniform(lo[:, None], hi[:, None], size=(len(ins), -(-n // 3)))
    u = np.repeat(levels, 3, axis=1)[:, :n]
    dev = u - np.array([process.operating_point[x] for x in ins])[:, None]
    y = np.empty((len(outs), n))
    for i, o in enumerate(outs):
        y[i] = 5.0 + i + rng.normal(0, 0.2) + rng.normal(0, 0.05, n)
        for j, c in enumerate(ins):
            d, coefficients = truth[o][c]
            for m, cm in enumerate(coefficients, start=1):
                y[i, d + m:] += cm * dev[j, :n - d - m]
    measured = np.zeros((len(outs), n), dtype=bool)
    measured[:, first_measured:] = True
    for i, s in holes:
        measured[i, s] = False
    y[~measured] = np.nan
    t = np.arange(n) * process.period
    return Experiment(name=name, period=process.period, inputs=u, outputs=y,
                      measured=measured, t=t, input_names=ins, output_names=outs,
                      operating_point=dict(process.operating_point), process=process)


def _welds(process, truth, n: int, seed: int) -> list[Experiment]:
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3)]
    dead = int(round(process.dead_time / process.period))
    # weld "2" is measured from sample 3 (< the grid's longest lag) with a hole in its
    # last output: the common-sample rule decides which of its rows count
    return [_weld(process, truth, "1", n, rngs[0], dead),
            _weld(process, truth, "2", n, rngs[1], 3,
                  holes=[(len(process.output_names) - 1, slice(60, 66))]),
            _weld(process, truth, "3", n, rngs[2], dead)]


@pytest.fixture(scope="module")
def three(tmp_path_factory):
    """The 3x3 store, its welds and the models fitted by ``gtawid fit``."""
    d = tmp_path_factory.mktemp("travel")
    process = read_process(TRAVEL)
    exps = _welds(process, TRUTH3, 300, 13)
    store = write_experiments(d / "store.h5", exps)
    models = d / "models.json"
    r = run("fit", store, "--out", models, *GRID, "--jobs", "1")
    assert r.exit_code == 0, r.output
    return {"dir": d, "store": store, "models": models, "exps": exps,
            "process": process, "doc": json.loads(models.read_text())}


def _ols(exps, output: str, structure: dict, process, per_experiment: bool):
    """statsmodels OLS on lagged regressors built here: intercept dummies (one per
    experiment, or one), then each input's lags d+1..d+M in the process's order."""
    import statsmodels.api as sm

    op = np.array([process.operating_point[u] for u in process.input_names])
    X, Y = [], []
    for g, e in enumerate(exps):
        j = process.output_names.index(output)
        dev = e.inputs - op[:, None]
        for k in range(MAX_LAG, e.n):
            if not (e.measured[j, k] and np.isfinite(e.outputs[j, k])):
                continue
            dummies = ([1.0 * (h == g) for h in range(len(exps))] if per_experiment
                       else [1.0])
            lags = [dev[c, k - lag] for c, u in enumerate(process.input_names)
                    for lag in range(structure[u][0] + 1, sum(structure[u]) + 1)]
            X.append(dummies + lags)
            Y.append(e.outputs[j, k])
    return sm.OLS(np.array(Y), np.array(X)).fit(), len(Y)


@pytest.mark.parametrize("model", ["general", "2"])
def test_fit_of_one_output_is_statsmodels_ols(three, model):
    out = three["doc"]["models"][model]["outputs"]["back_width"]
    structure = {u: (c["delay"], c["order"]) for u, c in out["channels"].items()}
    truth = {u: (d, len(c)) for u, (d, c) in TRUTH3["back_width"].items()}
    assert structure == truth                       # BIC finds the simulated structure
    exps = three["exps"] if model == "general" else [three["exps"][1]]
    ols, n = _ols(exps, "back_width", structure, three["process"], model == "general")
    rows_2 = 300 - MAX_LAG - 6                      # from the longest lag, less the hole
    assert out["n_samples"] == n == (2 * (300 - 21) + rows_2 if model == "general"
                                     else rows_2)
    k0 = len(exps)
    coefficients = np.concatenate([out["channels"][u]["coefficients"]
                                   for u in three["process"].input_names])
    assert_allclose(coefficients, ols.params[k0:], rtol=1e-8, atol=1e-12)
    intercepts = (list(out["intercept"].values()) if model == "general"
                  else [out["intercept"]])
    assert_allclose(intercepts, ols.params[:k0], rtol=1e-8)
    chosen = out["search"]["top"][0]
    assert chosen["chosen"] and chosen["rss"] == pytest.approx(ols.ssr, rel=1e-8)
    assert out["sigma"] == pytest.approx(np.sqrt(ols.ssr / ols.df_resid), rel=1e-8)


def test_3x3_rga_is_numpy_of_the_fitted_static_gains(three):
    r = run("rga", three["models"], "--format", "json")
    assert r.exit_code == 0, r.output
    got = json.loads(r.stdout)
    p = three["process"]
    general = three["doc"]["models"]["general"]["outputs"]
    G = np.array([[sum(general[o]["channels"][u]["coefficients"]) for u in p.input_names]
                  for o in p.output_names])
    assert_allclose(got["static_gain"], G, rtol=1e-12)
    lam = G * np.linalg.inv(G).T
    assert_allclose(got["rga"], lam, rtol=1e-10, atol=1e-14)
    # Bristol's rule by brute force: positive paired gains, then closest to 1
    best = min(itertools.permutations(range(3)),
               key=lambda c: (not all(lam[i, c[i]] > 0 for i in range(3)),
                              sum(abs(lam[i, c[i]] - 1) for i in range(3))))
    assert got["pairing"] == {o: p.input_names[best[i]] for i, o in enumerate(p.output_names)}
    assert best == (0, 1, 2)                        # diagonal, as simulated
    assert got["niederlinski"] == pytest.approx(np.linalg.det(G) / np.prod(np.diag(G)))
    # normalized by the process's half ranges (15 A, 2 mm, 0.5 mm/s) and each sigma
    sigma = np.array([general[o]["sigma"] for o in p.output_names])
    half = np.array([15.0, 2.0, 0.5])
    assert_allclose(got["static_gain_normalized"], G * half / sigma[:, None], rtol=1e-12)
    assert got["units"]["static_gain"][2] == ["pixel_x/A", "pixel_x/mm", "pixel_x/(mm/s)"]
    text = run("rga", three["models"]).stdout
    assert "pixel_y/(mm/s)" in text and "travel_speed->back_width" in text


def test_3x3_analyze_takes_period_and_dead_time_from_the_process(three):
    r = run("analyze", three["models"], three["store"], "--format", "json")
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert (d["period"], d["torch_speed"], d["source"]) == (0.5, None, "store")
    assert d["process"] == {"name": "travel_speed", "dead_time": 10.5}
    ch = d["models"]["general"]["outputs"]["width"]["channels"]["travel_speed"]
    assert ch["delay_mm"] is None and ch["paper_time_constant_s"] is None
    coefficients = three["doc"]["models"]["general"]["outputs"]["width"]["channels"][
        "travel_speed"]["coefficients"]
    assert ch["step_response"][-1] == pytest.approx(sum(coefficients))
    assert set(d["models"]["general"]["why_ma"]) == {"depression", "width", "back_width"}
    md = run("analyze", three["models"], "--model", "general").stdout
    assert "Process 'travel_speed'" in md and "from the process definition" in md
    assert "paper_time_constant" not in md and "delay_mm" not in md
    coupling = md.split("## Coupling")[1]      # gains in output unit per input unit:
    assert "torch speed v" not in md and "| width | pixel_x |" in coupling
    assert "(per mm/s)" in coupling
    assert md.count("| general | back_width |") >= 3 * 3      # inertia, delays, zeros


@pytest.mark.parametrize("command", ["rga", "analyze"])
def test_models_of_another_process_are_refused_by_name(three, command):
    r = run(command, three["models"], "--process", PAPER)
    assert_user_error(r, "'travel_speed'", "'paper1996'", str(PAPER))
    r = run("report", three["models"])
    assert_user_error(r, "'travel_speed'", "Table 2")


def test_a_store_of_another_process_is_refused_by_name(three, tmp_path):
    store, models, _ = simulated_case(tmp_path)         # the paper's process
    r = run("analyze", models, three["store"])
    assert_user_error(r, "'travel_speed'", "'paper1996'", str(models))
    r = run("rga", three["models"], store, "--bootstrap", "5")
    assert_user_error(r, "'travel_speed'", "'paper1996'")




def test_1x1_process_runs_fit_rga_analyze(tmp_path):
    process = read_process(one_input_process(
        tmp_path / "one.toml", inputs=("power", "P", "kW"), outputs=("gap", "g", "um"),
        operating_point=2.0, permitted_range=(1.0, 4.0), period=0.2, dead_time=0.4))
    exps = _welds(process, {"gap": {"power": (1, [0.5, 0.25])}}, 120, 5)
    store = write_experiments(tmp_path / "one.h5", exps)
    models = tmp_path / "models.json"
    assert run("fit", store, "--out", models, *GRID, "--jobs", "1").exit_code == 0
    general = json.loads(models.read_text())["models"]["general"]["outputs"]["gap"]
    g = sum(general["channels"]["power"]["coefficients"])
    r = run("rga", models, store, "--format", "json", "--process", tmp_path / "one.toml")
    assert r.exit_code == 0, r.output
    got = json.loads(r.stdout)
    assert got["pairing"] == {"gap": "power"} and got["rga"] == [[1.0]]
    assert got["static_gain"] == [[pytest.approx(g)]] and g == pytest.approx(0.75, abs=0.02)
    assert got["static_gain_normalized"] == [[pytest.approx(g * 1.5 / general["sigma"])]]
    assert got["units"]["static_gain"] == [["um/kW"]]
    r = run("analyze", models, store)
    assert r.exit_code == 0, r.output
    assert "Process 'one'" in r.stdout and "outputs measured from 0.4 s" in r.stdout
    assert "| general | gap | power |" in r.stdout
    d = json.loads(run("analyze", models, "--format", "json").stdout)
    assert (d["period"], d["source"]) == (0.2, "process")


def test_the_papers_rga_and_analysis_do_not_change_with_its_process_file(tmp_path):
    """The Makefile's results/rga.md and results/analysis.md commands (analysis without
    --plot, which does not change the Markdown) against the committed files (by value:
    any machine), and each the same bytes with and without --process
    experiments/paper1996.toml (one machine). That pair of rga runs draws 20 bootstrap
    samples, not the Makefile's 200: the process file gives the names, units and ranges,
    which every draw and every section of the report read alike (the pair at 200 was
    2.5 s of CPU)."""
    results = ROOT / "results"
    models, store = results / "models.json", results / "store.h5"

    def written(name: str, *args) -> Path:
        r = run(*args, "--out", tmp_path / name)
        assert r.exit_code == 0, r.output
        return tmp_path / name

    rga = ["rga", models, store, "--model", "all", "--format", "md", "--seed", "0"]
    assert_same_values(written("rga.md", *rga, "--bootstrap", "200"), results / "rga.md")
    assert (written("rga20.md", *rga, "--bootstrap", "20").read_bytes()
            == written("rga20p.md", *rga, "--bootstrap", "20", "--process", PAPER).read_bytes())
    analyze = ["analyze", models, store, "--model", "all", "--format", "md"]
    made = written("analysis.md", *analyze)
    assert_same_values(made, results / "analysis.md")
    assert made.read_bytes() == written("analysisp.md", *analyze, "--process",
                                        PAPER).read_bytes()


def test_batch_report_and_phi_take_names_and_units_from_the_process(three):
    md = run("batch-report", three["models"]).stdout
    assert ("static gains in output unit per input unit (depression pixel_y, width pixel_x, "
            "back_width pixel_x; per current A, arc_length mm, travel_speed mm/s)") in md
    assert "pixel per A (current)" not in md
    r = run("rga", "--phi", "1,0.2,0.1;0.3,2,0.4;0.1,0.5,3", "--process", TRAVEL,
            "--format", "json")
    got = json.loads(r.stdout)
    assert got["inputs"] == ["current", "arc_length", "travel_speed"]
    assert got["outputs"] == ["depression", "width", "back_width"]
    assert got["normalization"]["input_scale"] == [15.0, 2.0, 0.5]


def test_a_wide_coupling_table_is_one_row_per_output(three):
    """A 3x3 gain matrix is printed one row per output (a column per
    input), not 18 matrix columns in one row; the values are rga's JSON static gains."""
    md = run("analyze", three["models"], "--model", "general").stdout
    coupling = md.split("## Coupling")[1].split("## Why MA")[0]
    rows = [ln for ln in coupling.splitlines() if ln.startswith("| general |")]
    assert [r.split("|")[2].strip() for r in rows[:3]] == ["depression", "width",
                                                           "back_width"]
    header = coupling.splitlines()[[i for i, ln in enumerate(coupling.splitlines())
                                    if ln.startswith("| model")][0]]
    assert header.count("|") == 3 + 2 * 3 + 1          # model, output, unit, 3 phi, 3 lambda
    assert "phi /travel_speed (per mm/s)" in header
    gains = json.loads(run("rga", three["models"], "--format", "json").stdout)
    phi = np.array(gains["general"]["static_gain"] if "general" in gains
                   else gains["static_gain"])
    shown = np.array([[float(c) for c in r.split("|")[4:7]] for r in rows[:3]])
    assert_allclose(shown, phi, rtol=5e-4)
    assert "pairing" in coupling.split(rows[2])[1]              # the model's facts below
