"""The process as data: process files, stores that record their process, and ``load ->
fit`` for a process other than the paper's (``gtawid process show|check`` is
tests/test_cli_process.py's).

Oracles: the paper's printed process (TRANSCRIPTION.md, Sections 2 and 4), statsmodels
OLS on lagged regressors built here with numpy, and hand-written bad files.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gtawid.core.process import Process, ProcessError, process_problems
from gtawid.io.process import paper_process, process_file_problems, read_process
from gtawid.io.store import read_experiments, write_experiments
from helpers import (assert_same_values, one_input_process, one_input_process_text,
                     run as gtawid, write_file as _write)

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "experiments" / "paper1996.toml"
SPEED = ROOT / "experiments" / "travel_speed.toml"

GOOD = one_input_process_text()


# ------------------------------------------------------------------ the paper's process

def test_the_default_process_is_the_papers_as_printed():
    """Sections 2 and 4: i0 = 120 A, l0 = 3 mm, 105-135 A, 1-5 mm, T = 0.5 s, 200 samples,
    outputs h (pixel_y) and b (pixel_x), outputs unmeasured for 20 mm / 2 mm/s + 0.5 s."""
    p = read_process()
    assert p.name == "paper1996"
    assert [(v.name, v.symbol, v.unit) for v in p.inputs] == [("current", "i", "A"),
                                                                ("arc_length", "l", "mm")]
    assert [(v.name, v.symbol, v.unit) for v in p.outputs] == [
        ("depression", "h", "pixel_y"), ("width", "b", "pixel_x")]
    assert dict(p.operating_point) == {"current": 120.0, "arc_length": 3.0}
    assert dict(p.permitted_range) == {"current": (105.0, 135.0), "arc_length": (1.0, 5.0)}
    assert (p.period, p.dead_time, p.samples) == (0.5, 20.0 / 2.0 + 0.5, 200)
    assert read_process(PAPER) == p          # the file is the default, read the same way


def test_shipped_processes_check_clean():
    for path in (PAPER, SPEED):
        assert process_file_problems(path) == []
        r = gtawid("process", "check", str(path))
        assert r.exit_code == 0 and "valid process" in r.stdout, r.output


# ------------------------------------------------------------------- bad process files

def test_not_toml_missing_file_and_wrong_format(tmp_path):
    bad = _write(tmp_path, "this is = not [toml")
    assert "not valid TOML" in process_file_problems(bad)[0]
    assert "no such file" in process_file_problems(tmp_path / "none.toml")[0]
    other = _write(tmp_path, GOOD.replace("gtawid.process/1", "gtawid.models/1"))
    assert "format must be 'gtawid.process/1'" in process_file_problems(other)[0]
    for path in (bad, tmp_path / "none.toml", other):
        r = gtawid("process", "check", str(path))
        assert r.exit_code == 2 and len(r.stderr.strip().splitlines()) == 1, r.output


def test_unknown_keys_are_problems_not_ignored():
    table = dict(read_process(SPEED).to_dict(), colour="red")
    table["inputs"][0]["unti"] = "A"
    table["excitation"] = {"sample": 400}
    problems = process_problems(table)
    assert any("colour is not a field" in p for p in problems)
    assert any("unti is not a field" in p for p in problems)
    assert any("excitation.sample is not a field" in p for p in problems)


def test_excitation_kinds_are_the_generators():
    """A process file may name exactly the kinds the generator makes."""
    from gtawid.sim.excitation import KINDS

    for kind in KINDS + ("sine",):
        table = read_process(SPEED).to_dict()
        table["excitation"] = {"kind": kind}
        problems = process_problems(table)
        assert any("kind" in p for p in problems) is (kind not in KINDS), (kind, problems)


# ------------------------------------------------------------- store <-> process

def _experiment(process: Process, name: str, n: int, seed: int, truth=None,
                noise: float = 0.05):
    """A weld of ``process``: binary random inputs at the range edges (mean hold 3
    samples), outputs from ``truth[o] = (b0, {input: (delay, coefficients)})`` computed
    here with a plain loop, unmeasured before the dead time."""
    from gtawid.core.experiment import Experiment

    rng = np.random.default_rng(seed)
    ins = process.input_names
    u = np.empty((len(ins), n))
    for c, name_c in enumerate(ins):
        lo, hi = process.permitted_range[name_c]
        level = rng.integers(2, size=n)
        hold = np.repeat(level[::3], 3)[:n]
        u[c] = np.where(hold == 1, hi, lo)
    dev = u - np.array([process.operating_point[k] for k in ins])[:, None]
    y = np.zeros((len(process.outputs), n))
    for j, o in enumerate(process.output_names):
        b0, chans = truth[o] if truth else (1.0, {})
        for k in range(n):
            y[j, k] = b0 + noise * rng.standard_normal()
            for inp, (d, coefs) in chans.items():
                c = ins.index(inp)
                for m, b in enumerate(coefs, start=d + 1):
                    if k - m >= 0:
                        y[j, k] += b * dev[c, k - m]
    t = np.arange(n) * process.period
    measured = np.repeat((t >= process.dead_time)[None, :], len(process.outputs), axis=0)
    return Experiment(name, process.period, u, np.where(measured, y, np.nan), measured, t,
                      input_names=ins, output_names=process.output_names,
                      operating_point=dict(process.operating_point), process=process)


def test_a_welds_units_are_its_processs_else_the_papers_and_the_back_width():
    import dataclasses

    e = _experiment(read_process(SPEED), "w", 30, 0)
    assert (e.units["travel_speed"], e.units["back_width"]) == ("mm/s", "pixel_x")  # toml
    none = dataclasses.replace(e, process=None).units
    assert (none["current"], none["arc_length"], none["width"], none["back_width"]) == (
        "A", "mm", "pixel_x", "pixel_x")


def test_store_records_a_non_default_process_and_refuses_another(tmp_path):
    speed = read_process(SPEED)
    store = tmp_path / "speed.h5"
    write_experiments(store, [_experiment(speed, "1", 60, 1)])
    back = read_experiments(store)[0]
    assert back.process == speed                         # recorded, read back
    with pytest.raises(ProcessError) as err:
        read_experiments(store, process=paper_process(), process_from=str(PAPER))
    msg = str(err.value)
    assert "'travel_speed'" in msg and "'paper1996'" in msg and str(PAPER) in msg
    # the command line says it in one line, exit 2
    r = gtawid("fit", str(store), "-o", str(tmp_path / "m.json"), "--process", str(PAPER))
    assert r.exit_code == 2 and len(r.stderr.strip().splitlines()) == 1, r.output
    assert "travel_speed" in r.stderr and "paper1996" in r.stderr
    assert not (tmp_path / "m.json").exists()


def test_a_paper_store_is_refused_under_another_process(tmp_path):
    store = tmp_path / "paper.h5"
    assert gtawid("simulate", "-o", str(store), "--experiments", "1").exit_code == 0
    r = gtawid("fit", str(store), "-o", str(tmp_path / "m.json"), "--process", str(SPEED))
    assert r.exit_code == 2 and "paper1996" in r.stderr and "travel_speed" in r.stderr


def test_one_store_holds_one_process(tmp_path):
    speed = read_process(SPEED)
    store = tmp_path / "s.h5"
    write_experiments(store, [_experiment(speed, "1", 60, 1)])
    moved = Process.from_dict(dict(speed.to_dict(), operating_point={
        "current": 125.0, "arc_length": 3.0, "travel_speed": 2.0}))
    with pytest.raises(ProcessError, match="one store holds one process"):
        write_experiments(store, [_experiment(moved, "2", 60, 2)], append=True)
    assert [e.name for e in read_experiments(store)] == ["1"]      # nothing lost


def test_the_papers_store_records_no_process_attribute(tmp_path):
    """The default is recorded by its absence: the paper's stores keep their bytes."""
    import h5py

    store = tmp_path / "paper.h5"
    assert gtawid("simulate", "-o", str(store), "--experiments", "1").exit_code == 0
    with h5py.File(store, "r") as f:
        assert "process" not in f["experiments/1"].attrs
    assert read_experiments(store)[0].process == paper_process()


# ----------------------------------------------------- load -> fit, checked against OLS

TRUTH = {"depression": (8.0, {"current": (2, (0.05, 0.03)), "arc_length": (1, (-0.4,)),
                              "travel_speed": (0, (-2.0, -1.0))}),
         "width": (150.0, {"current": (1, (0.8,)), "arc_length": (0, (4.0, 2.0)),
                           "travel_speed": (2, (-20.0,))}),
         "back_width": (90.0, {"current": (3, (1.2, 0.6)), "arc_length": (2, (1.0,)),
                               "travel_speed": (1, (-30.0, -10.0))})}


def _csvs(tmp_path: Path, process: Process, n: int = 160, welds: int = 2) -> list[str]:
    from gtawid.io.logs import export_csv

    paths = []
    for w in range(welds):
        p = tmp_path / f"weld{w + 1}.csv"
        export_csv(_experiment(process, p.stem, n, 10 + w, TRUTH, noise=0.3), p)
        paths.append(str(p))
    return paths


def test_three_inputs_load_fit_match_statsmodels_ols(tmp_path):
    """``load --process`` of CSV logs with three inputs and three outputs, then ``fit``:
    the chosen structure's coefficients, intercept and sigma for one output equal
    statsmodels OLS on lagged regressors built here (inputs in deviation from the
    process's operating point, lags d+1..d+M, rows k >= max_delay + max_order that are
    measured)."""
    from statsmodels.regression.linear_model import OLS
    from statsmodels.tools import add_constant

    speed = read_process(SPEED)
    files = _csvs(tmp_path, speed)
    store, models = tmp_path / "s.h5", tmp_path / "m.json"
    r = gtawid("load", *files, "-o", str(store), "--process", str(SPEED))
    assert r.exit_code == 0, r.output
    r = gtawid("fit", str(store), "-o", str(models), "--max-delay", "4", "--max-order", "3",
               "--jobs", "1", "--no-general")
    assert r.exit_code == 0, r.output
    doc = json.loads(models.read_text())
    assert Process.from_dict(doc["process"]) == speed          # the models file records it
    out = doc["models"]["weld1"]["outputs"]["back_width"]
    L = doc["settings"]["max_lag"]
    assert L == 7
    e = read_experiments(store, ["weld1"])[0]
    dev = e.inputs - np.array([speed.operating_point[k] for k in speed.input_names])[:, None]
    j = e.output_names.index("back_width")
    rows = [k for k in range(L, e.n) if e.measured[j, k]]
    cols, names = [], []
    for c, inp in enumerate(speed.input_names):
        ch = out["channels"][inp]
        for m in range(ch["delay"] + 1, ch["delay"] + ch["order"] + 1):
            cols.append([dev[c, k - m] for k in rows])
            names.append(f"{inp}[{m}]")
    X = add_constant(np.array(cols).T)
    ols = OLS(np.array([e.outputs[j, k] for k in rows]), X).fit()
    coefs = [b for inp in speed.input_names for b in out["channels"][inp]["coefficients"]]
    np.testing.assert_allclose([out["intercept"], *coefs], ols.params, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(out["sigma"], np.sqrt(ols.ssr / ols.df_resid), rtol=1e-9)
    chosen = next(t for t in out["search"]["top"] if t["chosen"])
    np.testing.assert_allclose(chosen["rss"], ols.ssr, rtol=1e-9)
    # and the truth is found: every channel's delay and order
    for inp, (d, coefs_true) in TRUTH["back_width"][1].items():
        assert (out["channels"][inp]["delay"], out["channels"][inp]["order"]) == (
            d, len(coefs_true)), inp
    # rga and analyze on the loaded store: the 3x3 relative gains are numpy's
    # G * inv(G)^T of the fitted coefficient sums, the units the process's
    r = gtawid("rga", models, store, "--model", "weld1", "--format", "json")
    assert r.exit_code == 0, r.output
    got = json.loads(r.stdout)
    weld = doc["models"]["weld1"]["outputs"]
    G = np.array([[sum(weld[o]["channels"][i]["coefficients"]) for i in speed.input_names]
                  for o in speed.output_names])
    np.testing.assert_allclose(got["rga"], G * np.linalg.inv(G).T, rtol=1e-9)
    assert got["units"]["static_gain"][2][2] == "pixel_x/(mm/s)"
    r = gtawid("analyze", models, store, "--model", "weld1")
    assert r.exit_code == 0 and "travel_speed" in r.stdout, r.output


def test_load_checks_the_process_columns_and_ranges(tmp_path):
    speed = read_process(SPEED)
    files = _csvs(tmp_path, speed, n=40, welds=1)
    # the paper's columns are not those of the file: the missing one is named
    r = gtawid("load", *files, "-o", str(tmp_path / "a.h5"))
    assert r.exit_code == 0, r.output          # extra columns are ignored under the paper's
    assert read_experiments(tmp_path / "a.h5")[0].input_names == ("current", "arc_length")
    text = Path(files[0]).read_text().replace("travel_speed", "speed")
    Path(files[0]).write_text(text)
    r = gtawid("load", *files, "-o", str(tmp_path / "b.h5"), "--process", str(SPEED))
    assert r.exit_code == 2 and "no column 'travel_speed'" in r.stderr, r.output
    r = gtawid("load", *files, "-o", str(tmp_path / "b.h5"), "--process", str(SPEED),
               "--column", "travel_speed=speed", "--strict")
    assert r.exit_code == 0, r.output
    # a speed outside 1.5..2.5 mm/s is named with its unit, from the process
    lines = Path(files[0]).read_text().splitlines()
    head = lines[0].split(",")
    cells = lines[5].split(",")
    cells[head.index("speed")] = "3.0"
    lines[5] = ",".join(cells)
    Path(files[0]).write_text("\n".join(lines) + "\n")
    r = gtawid("load", *files, "-o", str(tmp_path / "c.h5"), "--process", str(SPEED),
               "--column", "travel_speed=speed", "--strict")
    assert r.exit_code == 2 and "3 mm/s" in r.stderr and "[1.5, 2.5] mm/s" in r.stderr


def test_one_input_one_output_process_loads_and_fits(tmp_path):
    small = _write(tmp_path, GOOD, "small.toml")
    proc = read_process(small)
    truth = {"gap": (0.2, {"power": (1, (0.002, 0.001))})}
    from gtawid.io.logs import export_csv

    files = []
    for w in range(2):
        p = tmp_path / f"r{w}.csv"
        export_csv(_experiment(proc, p.stem, 80, w, truth, noise=0.01), p)
        files.append(str(p))
    store, models = tmp_path / "s.h5", tmp_path / "m.json"
    assert gtawid("load", *files, "-o", str(store), "--process", str(small)).exit_code == 0
    r = gtawid("fit", str(store), "-o", str(models), "--max-delay", "3", "--max-order", "3",
               "--jobs", "1")
    assert r.exit_code == 0, r.output
    general = json.loads(models.read_text())["models"]["general"]["outputs"]["gap"]
    assert (general["channels"]["power"]["delay"], general["channels"]["power"]["order"]) \
        == (1, 2)
    np.testing.assert_allclose(general["channels"]["power"]["coefficients"],
                               [0.002, 0.001], atol=3e-4)


def test_the_process_search_grid_is_the_fit_default(tmp_path):
    speed = read_process(SPEED)
    grid = {"max_delay": 2, "max_order": 2}
    proc = Process.from_dict(dict(speed.to_dict(), search=grid, name="small_grid"))
    store = tmp_path / "s.h5"
    write_experiments(store, [_experiment(proc, "1", 60, 3, TRUTH)])
    models = tmp_path / "m.json"
    assert gtawid("fit", str(store), "-o", str(models), "--jobs", "1",
                  "--no-general").exit_code == 0
    settings = json.loads(models.read_text())["settings"]
    # --grid auto (the default) starts from the process's grid and records that start
    start = settings.get("grid_auto", {}).get("start", settings)
    assert (start["max_delay"], start["max_order"]) == (2, 2)
    assert gtawid("fit", str(store), "-o", str(models), "--jobs", "1", "--no-general",
                  "--grid", "fixed", "--force").exit_code == 0
    settings = json.loads(models.read_text())["settings"]
    assert (settings["max_delay"], settings["max_order"]) == (2, 2)
    assert "grid_auto" not in settings
    assert gtawid("fit", str(store), "-o", str(models), "--jobs", "1", "--no-general",
                  "--max-order", "1", "--force").exit_code == 0
    settings = json.loads(models.read_text())["settings"]
    assert (settings["max_delay"], settings["max_order"]) == (2, 1)


def test_the_default_process_is_the_one_the_paper_loader_reads():
    """``paper_process`` reads the paper TOML's ``[process]`` table alone (fit starts
    without the paper's tables); the paper's own loader, which checks the whole file,
    gives an equal process, and so does the file read by its shipped name."""
    from gtawid.io.paper import load_paper

    assert paper_process() == load_paper().process == read_process("paper1996")
    assert paper_process() is paper_process()                        # cached


def test_the_package_defaults_are_the_papers_process():
    """``gtawid.INPUTS``/``OUTPUTS``/``UNITS`` (the defaults of an Experiment) name the
    channels of experiments/paper1996.toml's process, with its units."""
    from gtawid import INPUTS, OUTPUTS, UNITS

    p = paper_process()
    assert (INPUTS, OUTPUTS) == (p.input_names, p.output_names)
    assert UNITS == p.units


def test_info_names_a_stores_process(tmp_path):
    speed = read_process(SPEED)
    store = tmp_path / "s.h5"
    write_experiments(store, [_experiment(speed, "1", 40, 1)])
    r = gtawid("info", str(store))
    assert r.exit_code == 0 and r.stdout.startswith("process 'travel_speed'"), r.output
    doc = json.loads(gtawid("info", str(store), "--format", "json").stdout)
    assert Process.from_dict(doc["process"]) == speed
    paper = tmp_path / "p.h5"
    assert gtawid("simulate", "-o", str(paper), "--experiments", "1").exit_code == 0
    assert gtawid("info", str(paper)).stdout.startswith("name")      # as it always read


def test_the_papers_simulate_and_fit_are_the_committed_results(tmp_path):
    """The Makefile's simulate and fit of the paper give the committed ``results/`` store,
    models.json, fit table and diagnostics by value (to ``VALUE_RTOL``: another CPU
    differs in the last bits, so not byte for byte; the same bytes twice on one machine
    are tested in ``test_core_seeds``). With ``--process experiments/paper1996.toml`` the
    same commands give the same bytes: below, the full simulate and a fit on a small grid
    (the file has no ``[process.search]``, so the grid is the default either way; a second
    full fit of the paper is 8 s of CPU)."""
    results = ROOT / "results"
    outs = {}
    for extra in ([], ["--process", str(PAPER)]):
        d = tmp_path / str(len(extra))
        d.mkdir()
        store = d / "store.h5"
        r = gtawid("simulate", "--excitation", results / "excitation.csv", "--seed", "0",
                   "--out", store, *extra)
        assert r.exit_code == 0, r.output
        r = gtawid("fit", store, "--out", d / "small.json", "--max-delay", "4",
                   "--max-order", "2", "--report", d / "small.md", *extra)
        assert r.exit_code == 0, r.output
        outs[len(extra)] = d, r.stdout
    (d0, text0), (d2, text2) = outs[0], outs[2]
    assert (d0 / "store.h5").read_bytes() == (d2 / "store.h5").read_bytes()
    assert text0 == text2
    assert_same_values(d2 / "small.json", d0 / "small.json", rtol=0)
    assert_same_values(d2 / "small.md", d0 / "small.md")
    store, models = d0 / "store.h5", d0 / "models.json"
    assert_same_values(store, results / "store.h5")
    r = gtawid("fit", store, "--out", models, "--report", tmp_path / "diagnostics.md")
    assert r.exit_code == 0, r.output
    assert_same_values(models, results / "models.json")
    (tmp_path / "fit.txt").write_text(r.stdout)
    assert_same_values(tmp_path / "fit.txt", results / "fit.txt")
    assert_same_values(tmp_path / "diagnostics.md", results / "diagnostics.md")


# ------------------------------------------------ what the independent review found

def test_simulate_cannot_append_welds_of_another_process(tmp_path):
    speed = read_process(SPEED)
    store = tmp_path / "s.h5"
    write_experiments(store, [_experiment(speed, "1", 60, 1), _experiment(speed, "2", 60, 2)])
    r = gtawid("simulate", "-o", store, "--append", "--experiments", "1", "--force")
    assert r.exit_code == 2 and "one store holds one process" in r.stderr, r.output
    assert "'paper1996'" in r.stderr and "'travel_speed'" in r.stderr
    assert [e.process for e in read_experiments(store)] == [speed, speed]   # untouched
    paper = tmp_path / "p.h5"
    assert gtawid("simulate", "-o", paper, "--experiments", "1").exit_code == 0
    r = gtawid("simulate", "--plant", "physics", "-o", paper, "--append",
               "--experiments", "3")
    assert r.exit_code == 2 and "records no process" in r.stderr, r.output


def test_a_table_that_is_not_a_table_is_one_problem():
    table = dict(read_process(SPEED).to_dict(), operating_point=5)
    assert process_problems(table) == [
        "operating_point must be a table keyed by input name, got 5"]
    table = dict(read_process(SPEED).to_dict(), inputs=["current"])
    assert process_problems(table) == [
        "inputs must be a non-empty array of tables ([[process.inputs]]), got ['current']"]


def test_load_warns_when_a_log_is_not_at_the_process_period(tmp_path):
    small = read_process(one_input_process(tmp_path / "one.toml"))     # T = 1 s
    slow = Process.from_dict(dict(small.to_dict(), period=2.0, dead_time=4.0))
    from gtawid.io.logs import export_csv

    export_csv(_experiment(slow, "w", 40, 1), tmp_path / "w.csv")
    r = gtawid("load", tmp_path / "w.csv", "-o", tmp_path / "s.h5", "--process",
               tmp_path / "one.toml")
    assert r.exit_code == 0
    assert "warning: " in r.stderr and "sampled every 2 s, not at the period of process " \
        "'one', 1 s" in r.stderr, r.stderr


def test_models_at_another_operating_point_are_refused(tmp_path):
    doc = json.loads((ROOT / "results" / "models.json").read_text())
    doc["operating_point"]["current"] = 125.0
    bad = tmp_path / "m.json"
    bad.write_text(json.dumps(doc))
    r = gtawid("rga", bad, "--process", PAPER)
    assert r.exit_code == 2 and "operating_point" in r.stderr and "125" in r.stderr, r.output
    assert "'paper1996'" in r.stderr
    # a models file that records its process must sit at that process's operating point
    speed = read_process(SPEED)
    doc.update(process=speed.to_dict(), operating_point=dict(speed.operating_point,
                                                             current=125.0))
    bad.write_text(json.dumps(doc))
    r = gtawid("rga", bad)
    assert r.exit_code == 2 and "not that of process 'travel_speed'" in r.stderr, r.output


def test_models_without_a_process_take_the_stores(tmp_path):
    speed = read_process(SPEED)
    store = tmp_path / "s.h5"
    write_experiments(store, [_experiment(speed, "1", 80, 1, TRUTH)])
    models = tmp_path / "m.json"
    assert gtawid("fit", store, "-o", models, "--max-delay", "3", "--max-order", "2",
                  "--jobs", "1").exit_code == 0
    doc = json.loads(models.read_text())
    del doc["process"]                              # as a hand-written models file
    models.write_text(json.dumps(doc))
    r = gtawid("rga", models, store, "--format", "json")
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["units"]["static_gain"][1][2] == "pixel_x/(mm/s)"
    other = tmp_path / "o.h5"
    write_experiments(other, [_experiment(read_process(one_input_process(
        tmp_path / "one.toml")), "1", 40, 1)])
    r = gtawid("rga", models, other)
    assert r.exit_code == 2 and "'one'" in r.stderr, r.output


def test_simulate_refuses_a_dead_time_beyond_the_record(tmp_path):
    text = SPEED.read_text()
    assert "\ndead_time = 10.5 " in text
    late = _write(tmp_path, text.replace("\ndead_time = 10.5 ", "\ndead_time = 1000.0 "))
    assert read_process(late).dead_time == 1000.0
    r = gtawid("simulate", "--process", late, "--models",
               ROOT / "experiments" / "travel_speed_truth.json", "-o", tmp_path / "s.h5")
    assert r.exit_code == 2 and "no output would be measured" in r.stderr, r.output
    assert not (tmp_path / "s.h5").exists()


def test_analysis_figures_label_their_axes_with_the_process_units(tmp_path):
    from gtawid import workflows
    from gtawid.report.plots import _prediction_figure, _step_figure

    speed = read_process(SPEED)
    store, models = tmp_path / "s.h5", tmp_path / "m.json"
    write_experiments(store, [_experiment(speed, "1", 80, 1, TRUTH),
                              _experiment(speed, "2", 80, 2, TRUTH)])
    assert gtawid("fit", store, "-o", models, "--max-delay", "3", "--max-order", "2",
                  "--jobs", "1").exit_code == 0
    report = workflows.analyze(models, store=store, model="general")
    labels = [ax.get_ylabel() for ax in _step_figure(report).axes]
    assert labels[:3] == ["pixel_y per A of current", "pixel_y per mm of arc_length",
                          "pixel_y per mm/s of travel_speed"]
    assert _prediction_figure(report).axes[2].get_ylabel() == "RMS error (pixel_x)"
    paper = workflows.analyze(ROOT / "results" / "models.json", model="general")
    assert {ax.get_ylabel() for ax in _step_figure(paper).axes} == {""}   # as before


# --------------------------------------------- what the second review found

@pytest.fixture(scope="module")
def noiseless3(tmp_path_factory):
    """Two noiseless welds of the worked example on a truth without sigma, and the
    models fitted on them on the smallest grid that holds the truth: the process's
    orders 1..6, delays 0..10 (the process's reach 12: 1.6x the structures; ``--grid
    fixed``: auto would double the orders for the true order 6 at the edge, 8x)."""
    tmp = tmp_path_factory.mktemp("noiseless3")
    truth = json.loads((ROOT / "experiments" / "travel_speed_truth.json").read_text())
    for out in truth["models"]["general"]["outputs"].values():
        out.pop("sigma", None)
    (tmp / "truth.json").write_text(json.dumps(truth))
    store, models = tmp / "s.h5", tmp / "m.json"
    assert gtawid("simulate", "--process", "travel_speed", "--models", tmp / "truth.json",
                  "--noiseless", "--welds", "2", "-o", store).exit_code == 0
    assert gtawid("fit", store, "-o", models, "--jobs", "1", "--grid", "fixed",
                  "--max-delay", "10").exit_code == 0
    return tmp, store, models


def test_online_of_noiseless_welds_has_a_zero_noise_floor(noiseless3):
    # one weld of the two: each weld's run reads its own sigma-less record (~0.4 s less)
    tmp, store, models = noiseless3
    r = gtawid("online", store, "--models", models, "--out", tmp / "o.h5", "--format",
               "json", "--experiments", "1")
    assert r.exit_code == 0, r.output
    assert "Traceback" not in r.output


def test_online_refuses_models_at_another_operating_point(noiseless3):
    tmp, store, models = noiseless3
    doc = json.loads(models.read_text())
    del doc["process"]
    doc["operating_point"]["current"] = 125.0
    (tmp / "moved.json").write_text(json.dumps(doc))
    r = gtawid("online", store, "--models", tmp / "moved.json", "--out", tmp / "x.h5")
    assert r.exit_code == 2 and "operating_point" in r.stderr, r.output
    assert "'travel_speed'" in r.stderr and not (tmp / "x.h5").exists()


def test_batch_fit_takes_the_process_grid(tmp_path):
    """A batch fit (``-o *.h5``) searches the process's ``[process.search]`` grid: here a
    small one (4, 3) that holds the truth, on short welds (the worked example's 12 x 6 on
    its welds is 8 s of CPU; the grid read is the same)."""
    from gtawid.io.batch import BatchResults

    speed = read_process(SPEED)
    proc = Process.from_dict(dict(speed.to_dict(), search={"max_delay": 4, "max_order": 3},
                                  name="small_grid"))
    store = tmp_path / "s.h5"
    write_experiments(store, [_experiment(proc, "1", 60, 3, TRUTH),
                              _experiment(proc, "2", 60, 4, TRUTH)])
    assert gtawid("fit", store, "-o", tmp_path / "b.h5", "--jobs", "1").exit_code == 0
    with BatchResults(tmp_path / "b.h5") as b:
        settings = b.attr("settings")
    assert (settings["max_delay"], settings["max_order"]) == (4, 3)


def test_control_refuses_a_dead_time_beyond_the_run(noiseless3, tmp_path):
    tmp, _, models = noiseless3
    late = _write(tmp_path, SPEED.read_text().replace("\ndead_time = 10.5 ",
                                                      "\ndead_time = 150.0 "))
    doc = json.loads(models.read_text())
    doc["process"] = read_process(late).to_dict()
    (tmp_path / "late.json").write_text(json.dumps(doc))
    r = gtawid("control", "--models", tmp_path / "late.json", "--plant", "general")
    assert r.exit_code == 2 and "the loop would never close" in r.stderr, r.output


def test_control_names_a_wrong_count_of_rate_limits(noiseless3):
    _, _, models = noiseless3
    r = gtawid("control", "--models", models, "--plant", "general", "--rate", "1,1")
    assert r.exit_code == 2 and "need 3 values, one per input" in r.stderr, r.output


def test_excite_warns_at_another_period_than_the_process(tmp_path):
    r = gtawid("excite", "--process", "travel_speed", "--period", "1.0",
               "--csv", tmp_path / "d.csv")
    assert r.exit_code == 0 and "--period 1 s is not the period of process " \
        "'travel_speed', 0.5 s" in r.stderr, r.output


def test_control_warns_of_a_setpoint_the_ranges_cannot_reach():
    """h = 30 pixel_y, b = 300 pixel_x is far above every Table 2 level: with Eq. 8's
    gains (all under 0.3 pixel_y/A and 4.2 pixel_x/mm) it needs more than the 15 A and
    2 mm the ranges leave above the operating point."""
    import re

    r = gtawid("-q", "control", "--setpoint", "30,300", "--noiseless")
    assert r.exit_code == 0, r.output
    assert "warning: setpoint [30.0, 300.0]" in r.stderr, r.stderr
    need = [float(x) for x in re.search(r"with inputs \[([^]]+)\]", r.stderr)[1].split(",")]
    assert need[0] > 135 or need[1] > 5
    assert "warning" not in gtawid("-q", "control", "--noiseless").stderr


def test_an_unknown_process_takes_the_papers_constants_in_one_place(tmp_path):
    """``constants_process``: a process is its own constants, an unknown one (None) the
    paper's. So ``rga`` of models of the paper's channels about another operating point
    (the file resolves to no process) scales the inputs by the paper's half ranges,
    (135 - 105) / 2 = 15 A and (5 - 1) / 2 = 2 mm (experiments/paper1996.toml), and
    states no units."""
    from gtawid import workflows
    from gtawid.core.model import Channel, MAModel, ModelSet, OutputModel
    from gtawid.io.models import read_models, write_models
    from gtawid.io.process import constants_process

    other = read_process(one_input_process(tmp_path / "one.toml"))
    assert constants_process(None) is paper_process()
    assert constants_process(other) is other
    out = lambda a, b: OutputModel({"current": Channel(1, 1, (a,)),
                                    "arc_length": Channel(2, 1, (b,))}, 1.0, sigma=0.5)
    models = ModelSet({"hand": MAModel({"depression": out(0.1, -0.3),
                                        "width": out(0.3, 4.0)})},
                      {"current": 130.0, "arc_length": 3.0})
    path = write_models(tmp_path / "m.json", models.to_dict())
    assert read_models(path).process is None
    rga = workflows.run_rga(path).to_dict()
    assert rga["normalization"]["input_scale"] == [15.0, 2.0]
    assert "units" not in rga
