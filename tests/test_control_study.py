"""``control --all``: its progress, and the same result whatever ``--jobs``.

Oracles: the table of one process against the table of two (the same rows, the same
bytes of the report), and the progress calls counted against the cells run.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from helpers import constructed_control_table as _constructed, run

from gtawid.control.study import Models, control_table
from gtawid.io.paper import load_paper

PAPER = load_paper()
MODELS = Models.from_paper(PAPER)
CELLS = [("individual:1", "none"), ("individual:2", "gas-step"), ("general", "none")]


def test_progress_counts_the_runs_and_jobs_do_not_change_the_table():
    calls = {1: [], 2: []}
    tables = {j: control_table(paper=PAPER, process=PAPER.process,
                               models=MODELS, cells=CELLS, controllers=["pi"],
                               seeds=2, jobs=j, progress=lambda d, t, j=j: calls[j].append((d, t)))
              for j in (1, 2)}
    assert calls[1] == [(2, 6), (4, 6), (6, 6)]
    assert calls[2] == calls[1]              # counted as the cells finish, in any order
    pd.testing.assert_frame_equal(tables[1], tables[2])


def test_jobs_give_the_same_report_bytes(tmp_path):
    args = ("control", "--all", "--plants", "individual:1,general", "--scenarios", "none",
            "--controllers", "pi,fixed", "--seeds", "1", "--format", "md")
    a = run(*args, "--jobs", "1", "--out", tmp_path / "a.md")
    b = run(*args, "--jobs", "2", "--out", tmp_path / "b.md")
    assert a.exit_code == b.exit_code == 0, a.output + b.output
    strip = lambda p: p.read_text().split("\n", 3)[3]     # noqa: E731  (the command line)
    assert strip(tmp_path / "a.md") == strip(tmp_path / "b.md")


# ---------------------------------------------------------------- reach
def test_a_cell_with_every_controller_at_a_bound_is_out_of_reach():
    """Constructed runs: in cell (p, far) every controller sits at an input bound on 20 or
    12 % of its closed-loop samples (> 10 %), in (p, near) one controller on 5 %: (p, far)
    names no best and is listed, (p, near) names the controller of lowest mean score."""
    from gtawid.report.control_report import control_markdown

    table = _constructed((("near", {"a": 0.3, "b": 0.05}), ("far", {"a": 0.2, "b": 0.12})))
    best = table.best().set_index("scenario")
    assert best.loc["near", "best"] == "a" and best.loc["near", "reach"] == "in reach"
    assert best.loc["far", "best"] == "out of reach"
    assert best.loc["far", "reach"] == "out of reach" and np.isnan(best.loc["far", "score"])
    assert table.out_of_reach() == [("p", "far")]
    reach = table.reach().set_index("scenario")
    assert reach.loc["far", "least_at_bound"] == pytest.approx(0.12)
    assert reach.loc["near", "controller"] == "b"
    md = control_markdown(table)
    assert "Out of reach: p far (least share at a bound 12 %, b)." in md
    assert "a: 1 (cells won of 1 in reach; 1 out of reach)" in md


def test_the_json_names_each_saturated_controller():
    """The constructed cells above: shares 30 and 5 % (near), 20 and 12 % (far); the
    JSON of the table marks a controller saturated exactly where its share is above 10 %."""
    table = _constructed((("near", {"a": 0.3, "b": 0.05}), ("far", {"a": 0.2, "b": 0.12})))
    marks = {(r["scenario"], r["controller"]): r["saturated"]
             for r in table.to_dict()["saturation"]}
    assert marks == {("near", "a"): True, ("near", "b"): False,
                     ("far", "a"): True, ("far", "b"): True}


def test_a_share_of_exactly_the_limit_is_within_it():
    """Three runs at 19 of 190 samples at a bound: a share of 10 % each, whose mean
    floating point makes 0.10000000000000002. The rule says at most 10 %: within reach,
    not saturated. One sample more (20 of 190 in one run, mean 10.18 %) is above it."""
    from gtawid.control.study import REACH, reach, saturation

    at = [19 / 190] * 3
    assert sum(at) / 3 > REACH                         # the rounding the rule must absorb
    for shares, above in ((at, False), ([20 / 190] + at[1:], True)):
        runs = pd.DataFrame({"scenario": "s", "controller": "a", "at_bound": shares})
        assert bool(reach(runs).within_reach.iloc[0]) is not above
        assert bool(saturation(runs).saturated.iloc[0]) is above


def test_the_open_loop_row_is_a_direct_simulation_with_the_a_priori_inputs():
    """control_table's open-loop row (individual:3, gas-step, replicate 0) against the
    plant stepped by hand at the a priori inputs, with no controller: rms_h, rms_b, iae_h
    from its noise-free outputs after the first measurement (10.5 s, sample 21), at the
    a priori setpoints; tv 0. It is no candidate for best."""
    from gtawid.control.study import (a_priori_inputs, best_controllers, input_bounds,
                                      make_plant, replicate_seed, rga_pairing)
    from gtawid.sim.scenarios import scenario as get_scenario

    proc = PAPER.process
    table = control_table(paper=PAPER, models=MODELS, cells=[("individual:3", "gas-step")],
                          controllers=["fixed"], seeds=1, process=proc, open_loop=True)
    row = table[table.controller == "open-loop"].iloc[0]
    fir, _ = MODELS.prior()
    sp = fir.intercept
    op = np.array([proc.operating_point[i] for i in proc.input_names])
    lo, hi = (np.array(b) for b in input_bounds(proc))
    sc = get_scenario("gas-step")
    manip = [proc.input_names.index(m) for m in sc.manipulated]
    u0 = a_priori_inputs(fir, sp, op, lo, hi, manip, rga_pairing(MODELS.general))
    n = PAPER.samples
    pl = make_plant("individual:3", MODELS, PAPER, sc, seed=replicate_seed(0, 0),
                    n_samples=n, process=proc)
    pl.reset()
    for _ in range(n - 1):
        pl.step(*u0)
    clean = np.asarray(pl.clean)[:, 21:n]
    e = clean[:2] - sp[:, None]
    assert row.rms_h == pytest.approx(np.sqrt(np.mean(e[0] ** 2)), rel=1e-12)
    assert row.rms_b == pytest.approx(np.sqrt(np.mean(e[1] ** 2)), rel=1e-12)
    assert row.iae_h == pytest.approx(np.abs(e[0]).sum() * 0.5, rel=1e-12)
    assert row.tv_current == 0 and row.tv_arc_length == 0
    assert row.rms_h > 0.1                  # the gas step moves h: not a trivial zero
    assert best_controllers(table)["best"].tolist() == ["fixed"]
