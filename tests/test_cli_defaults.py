"""The CLI's defaults: the paths a user takes without options.

- One default model: ``analyze`` and ``rga`` of a models file without ``--model`` take the
  general model, else the file's only model, else all. Oracle: the same command with the
  model named explicitly (``--model NAME``), which has always worked.
- ``analyze --plot`` without matplotlib: one line, exit 2, before any work. Oracle: the
  analysis itself is replaced by a function that fails the test if it is called.
- ``fit --max-order 90``: the grid-too-large message README shows, read from README;
  a hand count of the scored samples for a simulated store.
- ``rga`` of a non-square system: the Niederlinski index is said to be undefined (text),
  null with a reason (JSON); a square one keeps its hand-computed value.
- A chosen order at the edge of the grid: a simulated slow plant (true order 20) fitted
  on a grid of orders up to 6 is flagged ``at_edge: ["order"]`` in models.json and said
  in the fit table and diagnostics.

Every random draw comes from ``np.random.default_rng(seed)`` (through the helpers).
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import synthetic_experiment
from helpers import assert_user_error, run, simulate, simulated_case

from gtawid.core.model import Channel, MAModel, OutputModel
from gtawid.io.store import write_experiments

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    return simulated_case(tmp_path_factory.mktemp("defaults"))


def _variant(models: Path, tmp: Path, keep: list[str], rename: dict | None = None) -> Path:
    """``models`` cut to the models ``keep`` (renamed by ``rename``): a hand-made file."""
    doc = json.loads(models.read_text())
    doc["models"] = {(rename or {}).get(k, k): doc["models"][k] for k in keep}
    path = tmp / f"{'_'.join(keep)}.json"
    path.write_text(json.dumps(doc))
    return path


# ------------------------------------------------------------------- one default model

@pytest.mark.parametrize("keep, rename, expected", [
    (["1", "2", "general"], None, "general"),       # the general model, when there is one
    (["1"], {"1": "hand"}, "hand"),                 # else the only model
    (["1", "2"], None, "all")])                     # else all
def test_analyze_and_rga_default_to_one_rule(case, tmp_path, keep, rename, expected):
    _, models, _ = case
    path = _variant(models, tmp_path, keep, rename)
    for command in ("analyze", "rga"):
        default = run(command, path, "--format", "json")
        named = run(command, path, "--format", "json", "--model", expected)
        assert default.exit_code == 0, default.output
        assert named.exit_code == 0, named.output
        assert json.loads(default.stdout) == json.loads(named.stdout)
    rga = json.loads(run("rga", path, "--format", "json").stdout)
    names = [m["name"] for m in rga["models"]] if expected == "all" else [rga["name"]]
    assert names == ([n for n in keep] if expected == "all" else [expected])


def test_the_librarys_analyze_takes_the_same_default(case):
    from gtawid.workflows import analyze, run_rga

    _, models, _ = case       # 1, 2 and general: the general model, not all three
    assert list(analyze(models).models) == ["general"]
    assert run_rga(models).name == "general"


def test_help_states_the_rule():
    from gtawid import cli
    from gtawid.io.models import DEFAULT_MODEL_RULE

    assert cli.DEFAULT_MODEL_RULE == DEFAULT_MODEL_RULE
    for command in ("analyze", "rga"):
        text = " ".join(run(command, "--help").stdout.split())
        assert f"[default: ({DEFAULT_MODEL_RULE})]" in text, command


# ------------------------------------------------------------- --plot without matplotlib

def test_plot_without_matplotlib_is_one_line_before_any_work(case, tmp_path, monkeypatch):
    import gtawid.analysis.dynamics as dynamics

    store, models, _ = case
    monkeypatch.setitem(sys.modules, "matplotlib", None)     # import matplotlib fails
    monkeypatch.setattr(dynamics, "analyze_models",
                        lambda *a, **k: pytest.fail("analysed before --plot was checked"))
    figures = tmp_path / "figures"
    r = run("analyze", models, store, "--plot", figures)
    assert_user_error(r, "--plot needs matplotlib")
    assert not figures.exists()


# -------------------------------------------------------------------- the grid is checked

def test_grid_too_large_is_the_tutorials_message(tmp_path):
    readme = (ROOT / "docs" / "tutorial.md").read_text().splitlines()   # the tour
    command = next(i for i, line in enumerate(readme) if "--max-order 90" in line)
    assert readme[command].startswith("$ gtawid fit store.h5 --out m.json")
    r = run("fit", ROOT / "results" / "store.h5", "--out", tmp_path / "m.json",
            "--max-order", "90")
    assert_user_error(r)
    assert r.stderr.strip() == readme[command + 1]
    assert not (tmp_path / "m.json").exists()


def test_grid_is_checked_against_the_record_before_the_pooled_search(tmp_path):
    # 3 welds of 100 samples (6 unmeasured): a grid of delays 0..5 and orders 1..40
    # scores k >= 45, 55 samples per weld, fewer than 1 + 2 * 40 = 81 parameters; pooled
    # (165 samples) it would fit. By hand the largest feasible order m has
    # 100 - (5 + m) > 1 + 2 m, m <= 31; no delay fits with order 40 (60 - d > 81).
    rng = np.random.default_rng(3)
    store = write_experiments(tmp_path / "s.h5", [simulate(str(k), 100, rng)
                                                 for k in (1, 2, 3)])
    r = run("fit", store, "--out", tmp_path / "m.json", "--max-delay", "5",
            "--max-order", "40")
    assert_user_error(r)
    assert r.stderr.strip() == (
        "Error: grid too large for the data: output 'depression' has 55 scored samples "
        "but the largest candidate has 81 parameters; the largest feasible grid is "
        "max_order <= 31 (with max_delay 5)")
    # one weld shorter than the others: it is named (the streamed fit checks its first
    # weld before it starts and every other weld when it reaches it; the models file
    # is not left behind)
    short = write_experiments(tmp_path / "t.h5", [simulate("1", 100, rng),
                                                 simulate("2", 60, rng)])
    r = run("fit", short, "--out", tmp_path / "m.json", "--max-delay", "5",
            "--max-order", "20")
    assert r.exit_code == 2 and "Traceback" not in r.output
    assert "experiment '2': grid too large for the data" in r.stderr.strip().splitlines()[-1]
    assert not (tmp_path / "m.json").exists()


# --------------------------------------------------------------------------- Niederlinski

def test_niederlinski_of_a_non_square_system_is_said_undefined():
    phi = "1,0.2,0.1;0.3,2,0.4"
    text = run("rga", "--phi", phi).stdout
    line = next(ln for ln in text.splitlines() if ln.startswith("Niederlinski index"))
    assert line == ("Niederlinski index: not defined for a non-square system "
                    "(2 outputs, 3 inputs)")
    d = json.loads(run("rga", "--phi", phi, "--format", "json").stdout)
    assert d["niederlinski"] is None
    assert d["niederlinski_reason"] == ("not defined for a non-square system "
                                        "(2 outputs, 3 inputs)")


def test_niederlinski_of_a_square_system_is_its_value():
    # det / prod(diag) by hand: (0.0984 * 4.17 + 0.3845 * 0.4060) / (0.0984 * 4.17)
    d = json.loads(run("rga", "--phi", "0.0984,-0.3845;0.4060,4.17", "--format",
                       "json").stdout)
    assert d["niederlinski"] == pytest.approx(1 + 0.3845 * 0.4060 / (0.0984 * 4.17),
                                              rel=1e-12)
    assert "niederlinski_reason" not in d


# ------------------------------------------------------------------ the edge of the grid

SLOW = 20          # the true order of the slow channel, beyond the grid's 6


def _slow_plant() -> MAModel:
    """depression <- current: delay 1, order 20, 0.08 * 0.9^j (a slow first-order-like
    tail); the other channels fast and inside a grid of delays 0..4, orders 1..6."""
    slow = tuple(0.08 * 0.9 ** j for j in range(SLOW))
    return MAModel({
        "depression": OutputModel({"current": Channel(1, SLOW, slow),
                                   "arc_length": Channel(2, 1, (-0.3,))}, 9.0),
        "width": OutputModel({"current": Channel(1, 2, (0.2, 0.1)),
                              "arc_length": Channel(2, 1, (4.0,))}, 140.0)})


def test_an_order_at_the_edge_is_flagged_and_said(tmp_path):
    plant = _slow_plant()
    store = write_experiments(tmp_path / "slow.h5", [
        synthetic_experiment(str(k), plant, 300, seed=k, sigma=0.05) for k in (1, 2)])
    models, report = tmp_path / "m.json", tmp_path / "d.md"
    r = run("fit", store, "--out", models, "--report", report, "--max-delay", "4",
            "--max-order", "6")
    assert r.exit_code == 0, r.output
    doc = json.loads(models.read_text())
    for name, m in doc["models"].items():
        for o, entry in m["outputs"].items():
            for u, ch in entry["channels"].items():
                edges = [k for k, top in (("delay", 4), ("order", 6)) if ch[k] == top]
                assert ch["at_edge"] == edges, (name, o, u)
        slow = m["outputs"]["depression"]["channels"]["current"]
        assert slow["order"] == 6 and slow["at_edge"] == ["order"], name
        fast = m["outputs"]["width"]["channels"]
        assert all(c["at_edge"] == [] for c in fast.values()), name
    # the table: an at_edge column, and the channels in words after it
    head, *rows = [ln.split() for ln in r.stdout.split("\n\n")[0].splitlines()
                   if not ln.startswith("-")]
    assert head[-1] == "at_edge"
    flagged = {(row[0], row[1], row[2]) for row in rows if row[-1] == "order"}
    assert flagged == {(n, "depression", "current") for n in ("1", "2", "general")}
    for name in ("1", "2", "general"):
        said = f"model {name}, depression <- current: order 6 = max_order 6"
        assert said in r.stdout and f"- {said}" in report.read_text()
    assert re.search(r"widen --max-delay / --max-order", r.stdout)
