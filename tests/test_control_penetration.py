"""The back-side width in the loop: the bb model against statsmodels OLS, the bb metrics,
the setpoint line and the outer loop against hand-computed cases, Holm against its
definition, the design file and the CLI's refusals. No physics-plant run (seconds each)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from gtawid.control.closed_loop import back_width_metrics
from gtawid.control.penetration import (BackWidthLoop, BackWidthModel, OpenLoop,
                                        SetpointLine, design_rows, moving_average)
from gtawid.errors import ControlError, DataFileError
from gtawid.studies.penetration import comparisons, load_design, reach
from helpers import assert_user_error, run


def _xy(n=120, seed=3):
    rng = np.random.default_rng(seed)
    h = rng.normal(9, 2, n)
    b = rng.normal(140, 10, n)
    bb = -30 + 1.7 * h + 0.9 * b + rng.normal(0, 5, n)
    return np.column_stack([np.ones(n), h, b]), bb


def test_bb_model_matches_statsmodels_ols():
    from statsmodels.regression.linear_model import OLS
    X, y = _xy()
    mine = BackWidthModel.fit(X, y)
    ref = OLS(y, X).fit()
    np.testing.assert_allclose(mine.params, ref.params, rtol=1e-10)
    np.testing.assert_allclose(mine.bse, ref.bse, rtol=1e-10)
    np.testing.assert_allclose(mine.cov_params().to_numpy(), ref.cov_params(), rtol=1e-10)
    np.testing.assert_allclose(mine.conf_int().to_numpy(), ref.conf_int(), rtol=1e-10)
    assert mine.sigma == pytest.approx(math.sqrt(ref.scale), rel=1e-12)
    assert mine.nobs == int(ref.nobs)
    assert "depression" in mine.summary() and list(mine.to_frame().index)[0] == "const"


def test_bb_model_round_trips_and_refuses_bad_input():
    X, y = _xy()
    m = BackWidthModel.fit(X, y, smooth=4)
    back = BackWidthModel.from_dict(m.to_dict())
    np.testing.assert_array_equal(back.params, m.params)
    assert back.smooth == 4
    with pytest.raises(ControlError, match="not a bb model"):
        BackWidthModel.from_dict({"terms": ["const"]})
    with pytest.raises(ControlError, match="collinear"):
        BackWidthModel.fit(np.column_stack([np.ones(10), np.arange(10), np.arange(10)]),
                           np.arange(10.0))
    with pytest.raises(ControlError, match="more than 3"):
        BackWidthModel.fit(X[:3], y[:3])


def test_moving_average_against_a_loop():
    rng = np.random.default_rng(0)
    x = rng.normal(size=30)
    x[[0, 4, 5, 17]] = np.nan
    got = moving_average(x, 4)
    for k in range(x.size):
        w = x[max(0, k - 3):k + 1]
        w = w[np.isfinite(w)]
        want = w.mean() if w.size else np.nan
        assert (np.isnan(got[k]) and np.isnan(want)) or got[k] == pytest.approx(want)


def test_design_rows_keep_full_penetration_only():
    out = np.array([[np.nan, 8.0, 10.0, 12.0, 9.0],
                    [np.nan, 140.0, 150.0, 160.0, 130.0],
                    [np.nan, 110.0, 0.0, 125.0, 100.0]])
    X, bb = design_rows(out, 2)
    np.testing.assert_allclose(bb, [110.0, 125.0, 100.0])
    np.testing.assert_allclose(X[:, 1], [8.0, 11.0, 10.5])       # mean of the last two h
    np.testing.assert_allclose(X[:, 2], [140.0, 155.0, 145.0])


def test_heldout_error_is_the_rms_on_the_other_welds():
    X, y = _xy(seed=1)
    m = BackWidthModel.fit(X, y, smooth=1)
    weld = SimpleNamespace(outputs=np.vstack([X[:, 1], X[:, 2], y]))
    held = m.with_heldout([weld])
    assert held.heldout_rms == pytest.approx(np.sqrt(np.mean((X @ m.params - y) ** 2)))
    assert held.heldout_nobs == y.size


def _run(bb, close=2):
    n = bb.size
    return SimpleNamespace(measured=("depression", "width", "back_width"), t=np.arange(n) * 0.5,
                           output_names=("depression", "width"), close=close,
                           outputs=np.vstack([np.zeros(n), np.zeros(n), bb]))


def test_back_width_metrics_hand_computed():
    bb = np.array([np.nan, 50.0, 100.0, 110.0, 0.0, 125.0])
    m = back_width_metrics(_run(bb), target=100.0, pixel_x=0.05)
    e = np.array([0.0, 10.0, -100.0, 25.0])                 # samples 2..5
    assert m["bb_rms_mm"] == pytest.approx(np.sqrt(np.mean(e ** 2)) * 0.05)
    assert m["bb_within"] == pytest.approx(2 / 4)             # 100 and 110 within 10 %
    assert m["bb_full"] == pytest.approx(3 / 4)
    assert m["bb_mean_mm"] == pytest.approx(335 / 4 * 0.05)
    assert back_width_metrics(SimpleNamespace(measured=("depression", "width"),
                                              output_names=("depression", "width"),
                                              close=0, outputs=np.zeros((2, 3))),
                              100.0, 0.05) == {}
    with pytest.raises(ValueError):
        back_width_metrics(_run(bb), target=0.0, pixel_x=0.05)


def _line():
    return SetpointLine(np.array([9.0, 140.0]), np.array([0.25, 1.2]), 120.0, 105.0, 135.0)


def _model(c0=-30.0):
    return BackWidthModel(np.array([c0, 2.0, 1.0]), np.eye(3), 1.0, 100, smooth=1)


def test_setpoint_line_hand_computed():
    line, m = _line(), _model()
    # bb(i) = -30 + 2 (9 + 0.25 di) + (140 + 1.2 di) = 128 + 1.7 di
    assert line.slope(m) == pytest.approx(1.7)
    assert line.current_for(m, 136.5) == pytest.approx(125.0)
    np.testing.assert_allclose(line.at(125.0), [10.25, 146.0])
    assert line.reachable(125.0) and not line.reachable(140.0)


class _Inner:
    """A stand-in controller: records the setpoints it is given, returns u0."""

    def __init__(self, n=50):
        self.setpoint = np.array([9.0, 140.0])
        self.u0 = np.array([120.0, 3.0])
        self.n_samples = n
        self.seen = []

    def reset(self):
        self.seen = []

    def update(self, y):
        self.seen.append(self.setpoint.copy())
        return self.u0.copy()

    def estimates(self):
        return {}


def test_outer_loop_integrates_the_estimate_error():
    line, m = _line(), _model()
    loop = BackWidthLoop(_Inner(), m, line, target=128.0, gain=0.5)
    assert loop.current == pytest.approx(120.0)
    # measured h, b that the model puts 3.4 pixel_x below the target
    y = np.array([9.0 - 1.7, 140.0, np.nan])
    loop.update(y)
    # current += 0.5 * 3.4 / 1.7 = 1 A; setpoints on the line at 121 A
    assert loop.current == pytest.approx(121.0)
    np.testing.assert_allclose(loop.inner.seen[-1], line.at(121.0))
    for _ in range(200):
        loop.update(np.array([12.0, 160.0, np.nan]))        # est far above: down to 105
    assert loop.current == pytest.approx(105.0)


def test_outer_loop_rls_on_c0_is_a_running_mean_without_forgetting():
    line, m = _line(), _model(c0=0.0)
    loop = BackWidthLoop(_Inner(), m, line, target=100.0, gain=0.01, measure_every=1,
                         forgetting=1.0)
    h, b = 9.0, 140.0
    r = 12.0                                    # true bb = f(h, b) + r
    for n in range(1, 6):
        loop.update(np.array([h, b, 2 * h + b + r]))
        # prior of weight 1 at 0 and n measurements of r: c0 = n r / (n + 1)
        assert loop.c0 == pytest.approx(n * r / (n + 1))
    loop.reset()
    assert loop.c0 == 0.0 and loop.inner.setpoint is not None


def test_outer_loop_refuses_bad_settings():
    with pytest.raises(ControlError, match="outer gain"):
        BackWidthLoop(_Inner(), _model(), _line(), 128.0, gain=0.0)
    with pytest.raises(ControlError, match="measure_every"):
        BackWidthLoop(_Inner(), _model(), _line(), 128.0, measure_every=-1)


def test_open_loop_holds_the_a_priori_inputs():
    from gtawid.control.study import Models, control_run
    from gtawid.io.paper import load_paper

    paper = load_paper()
    r = control_run("general", "gas-step", "fixed", paper=paper, process=paper.process,
                    models=Models.from_paper(paper), setpoint=[9.5, 145.0], wrap=OpenLoop)
    assert np.all(r.inputs == r.inputs[:, :1])
    lo, hi = (105.0, 1.0), (135.0, 5.0)
    assert np.all((r.inputs[:, 0] >= lo) & (r.inputs[:, 0] <= hi))


def _fake_runs():
    rows = []
    rng = np.random.default_rng(2)
    for s in ("none", "gap"):
        for r in range(5):
            base = rng.normal(1.0, 0.1)
            for c, shift in (("adaptive-decoupling", 0.0), ("fixed", 0.2 if s == "gap" else 0.0),
                             ("full-rls", 0.01), ("open-loop", 0.5)):
                rows.append({"scenario": s, "controller": c, "replicate": r,
                             "bb_rms_mm": base + shift + rng.normal(0, 0.01),
                             "score": base + rng.normal(0, 0.05),
                             "at_bound": 0.2 if s == "gap" and c != "full-rls" else 0.05})
    return pd.DataFrame(rows)


def test_comparisons_paired_t_and_holm_by_hand():
    runs = _fake_runs()
    c = comparisons(runs)
    row = c[(c.scenario == "gap") & (c.a == "adaptive-decoupling") & (c.b == "fixed")
            & (c.metric == "bb_rms_mm")].iloc[0]
    g = runs[runs.scenario == "gap"]
    d = (g[g.controller == "adaptive-decoupling"].bb_rms_mm.to_numpy()
         - g[g.controller == "fixed"].bb_rms_mm.to_numpy())
    t = d.mean() / (d.std(ddof=1) / math.sqrt(d.size))
    from scipy.stats import t as tdist

    assert row["diff"] == pytest.approx(d.mean())
    assert row.p == pytest.approx(2 * tdist.sf(abs(t), d.size - 1))
    # Holm by its definition: sorted p times (m - i), running maximum, capped at 1
    p = c.p.to_numpy()
    order = np.argsort(p)
    adj = np.minimum(1, np.maximum.accumulate((len(p) - np.arange(len(p))) * p[order]))
    want = np.empty_like(adj)
    want[order] = adj
    np.testing.assert_allclose(c.p_holm, want, rtol=1e-12)
    assert row.verdict == "a better"


def test_reach_takes_the_least_share_over_closed_loop_controllers():
    r = reach(_fake_runs(), 0.1).set_index("scenario")
    assert r.loc["none", "within_reach"] and r.loc["gap", "within_reach"]
    assert r.loc["gap", "controller"] == "full-rls"
    r2 = reach(_fake_runs().assign(at_bound=0.3), 0.1).set_index("scenario")
    assert not r2.within_reach.any()


def test_design_reads_and_refuses(tmp_path):
    d = load_design()
    assert d.target == pytest.approx(d.bb_target_mm / d.pixel_x)
    full = load_design(full=True)
    assert full.seeds > d.seeds and len(full.scenarios) >= len(d.scenarios)
    text = open(load_design.__globals__["DEFAULT_DESIGN"]).read()
    bad = tmp_path / "d.toml"
    bad.write_text(text.replace("first_replicate = 1000", "first_replicate = 1"))
    with pytest.raises(ControlError, match="overlap"):
        load_design(bad)
    bad.write_text(text.replace('bb_target_mm = 6.0', 'bb_target_mm = "six"'))
    with pytest.raises(DataFileError, match="bb_target_mm"):
        load_design(bad)
    with pytest.raises(ControlError, match="seeds"):
        load_design(seeds=1)


def test_full_overrides_controllers_and_blends(tmp_path):
    """[full] sets the study's controllers and blended plants too (make reproduce's small
    [study] leaves pi and the back-width objective to it)."""
    text = open(load_design.__globals__["DEFAULT_DESIGN"]).read()
    small, full = load_design(), load_design(full=True)
    assert set(small.controllers) < set(full.controllers)
    assert {"pi", "back-width", "back-width-measured"} <= set(full.controllers)
    mine = tmp_path / "d.toml"
    mine.write_text(text.split("\n[full]\n")[0] + '\n[full]\ncontrollers = ["open-loop", "pi"]\n'
                    'blend_plants = ["blend:2>5@50-50"]\n')
    d = load_design(mine, full=True)
    assert d.controllers == ("open-loop", "pi") and d.blend_plants == ("blend:2>5@50-50",)
    assert load_design(mine).controllers == small.controllers


def test_report_says_which_comparisons_a_design_leaves_out():
    """A design without the back-width controllers says so in the verdict, not "not run"
    beside numbers; the claims it ran are reported."""
    from dataclasses import replace

    from gtawid.report.penetration import _claim

    runs = _fake_runs()
    study = SimpleNamespace(design=replace(load_design(), controllers=(
        "open-loop", "fixed", "adaptive-decoupling", "full-rls")), comparisons=comparisons(runs))
    assert _claim(study, "back-width", "adaptive-decoupling", ["none", "gap"]) \
        == "not in this design (back-width not run)"
    assert _claim(study, "adaptive-decoupling", "fixed", ["gap"]).startswith(
        "bb RMS: adaptive-decoupling better in 1, worse in 0")


def test_cli_refuses_back_width_options_where_unread():
    assert_user_error(run("control", "--bb-target", "5"), "--bb-target",
                      "without --objective back-width")
    assert_user_error(run("control", "--all", "--objective", "back-width"), "--objective",
                      "with --all")
    assert_user_error(run("control", "--objective", "back-width", "--setpoint", "9,140"),
                      "--setpoint is not read with --objective back-width")
    assert_user_error(run("control", "--objective", "back-width", "--bb-model",
                          "no-such.json"), "--bb-model no-such.json")


def test_blended_plant_is_the_weighted_sum_of_its_two_models():
    from gtawid.control.study import Models, make_plant
    from gtawid.io.paper import load_paper
    from gtawid.sim.plants import MAPlant
    from gtawid.sim.scenarios import scenario

    paper = load_paper()
    models = Models.from_paper(paper)
    n = 120
    plant = make_plant("blend:1>6@20-40", models, paper, scenario("none"), seed=5,
                       n_samples=n, noise=False, process=paper.process)
    rng = np.random.default_rng(1)
    u = np.column_stack([rng.uniform(105, 135, n), rng.uniform(1, 5, n)])
    alone = []
    for e in ("1", "6"):
        p = MAPlant(models.individual[e], paper, n_samples=n, noise=False,
                    process=paper.process)
        alone.append(np.array([p.step(*row)[:2] for row in u[:-1]]))
    got = np.array([plant.step(*row)[:2] for row in u[:-1]])
    t = np.arange(1, n) * paper.period
    w = np.clip((t - 20) / 20, 0, 1)[:, None]
    ok = np.isfinite(got[:, 0])
    np.testing.assert_allclose(got[ok], ((1 - w) * alone[0] + w * alone[1])[ok], rtol=1e-12)
    assert ok.sum() > 0 and w[ok].min() == 0 and w[ok].max() == 1
    noisy = make_plant("blend:1>6@20-40", models, paper, scenario("none"), seed=5,
                       n_samples=n, process=paper.process)
    resid = np.array([noisy.step(*row)[:2] for row in u[:-1]]) - got
    sd0 = models.individual["1"].outputs["depression"].sigma
    assert np.nanstd(resid[t < 20, 0]) == pytest.approx(sd0, rel=0.4)


@pytest.mark.parametrize("bad", ["1>6", "1>6@40-20", "1@40-60"])
def test_blend_names_are_checked(bad):
    from gtawid.sim.blended import parse_blend

    with pytest.raises(ControlError, match="blend"):
        parse_blend(bad)


def test_cli_back_width_objective_moves_the_setpoints(tmp_path):
    import json

    import h5py

    X, y = _xy()
    path = tmp_path / "bb_model.json"
    path.write_text(json.dumps(BackWidthModel.fit(X, y, smooth=5).to_dict()))
    out = tmp_path / "run.h5"
    r = run("control", "--plant", "general", "--scenario", "gas-step", "--objective",
            "back-width", "--bb-target", "6.5", "--bb-model", path, "--out", out,
            "--format", "json")
    assert r.exit_code == 0, r.output
    metrics = json.loads(r.stdout)["metrics"]
    assert np.isfinite(metrics["rms_h"]) and "bb_rms_mm" not in metrics   # no bb on MA
    with h5py.File(out) as f:
        u = f["run/inputs"][()]
        current = f["run/estimate_line_current"][()]
        sp_h = f["run/estimate_setpoint_h"][()]
    assert np.all(np.isfinite(u)) and (u[0] >= 105).all() and (u[0] <= 135).all()
    closed = np.isfinite(current) & (np.arange(current.size) >= 21)
    assert np.ptp(current[closed]) > 0          # the outer loop moved the line's current
    assert np.all(np.isfinite(sp_h[closed]))


def test_evaluate_runs_each_cell_once_on_its_plant(monkeypatch):
    """Every (cell, controller, replicate) once, a blended plant's runs on that plant and
    labelled by it (the forked jobs once lost their plant field, zipped off by the shorter
    tuples of the other cells: every blend ran on physics)."""
    from dataclasses import replace

    import gtawid.studies.penetration as P

    d = replace(load_design(), seeds=2, scenarios=("none",),
                controllers=("open-loop", "fixed", "back-width"),
                blend_plants=("blend:1>6@40-60",))
    def fake_run(ctx, c, point, s, r, inner=None, plant=None):
        return SimpleNamespace(t=np.arange(3.0), outputs=np.zeros((3, 3)), close=0,
                               events=())

    monkeypatch.setattr(P, "run_one", fake_run)
    monkeypatch.setattr(P, "_metrics", lambda ctx, run: {"bb_rms_mm": 1.0, "score": 1.0,
                                                        "at_bound": 0.0})
    ctx = P._Context(None, None, d, None, None, None)
    runs = P.evaluate(ctx, {"open-loop": {}, "fixed": {}, "back-width": {}}, jobs=2)
    assert len(runs) == 2 * 3 + 2 * 2                     # no back-width on a blend
    blend = runs[runs.plant == "blend:1>6@40-60"]
    assert set(blend.scenario) == {"blend:1>6@40-60"} and len(blend) == 4
    assert not runs.duplicated(["scenario", "controller", "replicate"]).any()
    comparisons(runs)                                      # paired: no duplicate replicate


def test_back_width_metrics_start_later_than_the_loop():
    bb = np.array([np.nan, 50.0, 100.0, 110.0, 0.0, 125.0])
    r = _run(bb)
    r.t = np.arange(bb.size) * 0.5
    m = back_width_metrics(r, target=100.0, pixel_x=0.05, start=1.5)   # samples 3..5
    e = np.array([10.0, -100.0, 25.0])
    assert m["bb_rms_mm"] == pytest.approx(np.sqrt(np.mean(e ** 2)) * 0.05)
    assert m["bb_full"] == pytest.approx(2 / 3)


def test_progress_counts_every_run_of_tuning_and_evaluation(monkeypatch):
    """``penetration --progress``'s total (:func:`n_runs`) is the number of runs the study
    makes: the last tick of tuning then evaluation is (total, total), counted by hand."""
    from dataclasses import replace

    import gtawid.studies.penetration as P

    d = replace(load_design(), seeds=2, scenarios=("none", "gas-step"),
                tuning_scenarios=("none",), replicates=1, move_scale=(0.5, 1.0),
                offset_memory=(0.9,), alpha=(0.7,), outer_gain=(0.1, 0.2, 0.3),
                controllers=("open-loop", "pi", "fixed", "back-width"),
                blend_plants=("blend:1>6@40-60",))
    monkeypatch.setattr(P, "run_one", lambda *a, **k: SimpleNamespace(
        t=np.arange(3.0), outputs=np.zeros((3, 3)), close=0, events=()))
    monkeypatch.setattr(P, "_metrics", lambda ctx, run: {"bb_rms_mm": 1.0, "score": 1.0,
                                                        "at_bound": 0.0})
    # tuning: pi 2 points + fixed 2 + back-width 3, one scenario, one replicate = 7;
    # evaluation: 2 scenarios x 4 controllers x 2 seeds + 1 blend x 3 x 2 = 22
    assert P.n_runs(d) == 7 + 22
    ticks = []
    tally = P._Tally(lambda done, total: ticks.append((done, total)), P.n_runs(d))
    ctx = P._Context(None, None, d, None, None, None)
    chosen, _ = P.tune(ctx, 1, tally)
    runs = P.evaluate(ctx, chosen, 1, tally)
    assert len(runs) == 22 and ticks[-1] == (29, 29)
    assert [n for n, _ in ticks] == list(range(1, 30))


def test_the_reports_figure_links_name_the_plot_folder_from_the_report():
    """The report links its figures where ``--plot`` wrote them, relative to the report's
    own folder (results/penetration_full.md linked penetration/ before): hand-written
    paths, and no figure list without --plot."""
    from pathlib import Path

    from gtawid.workflows import _link_from

    assert _link_from("results/penetration_full.md", Path("results/penetration_full")) \
        == "penetration_full"
    assert _link_from("results/penetration.md", Path("results/penetration")) == "penetration"
    assert _link_from("/a/b/report.md", Path("/a/c/figs")) == "../c/figs"
    assert _link_from("/a/report.md", Path("/a")) == "."
    assert _link_from("/a/report.md", None) is None


# ---------------------------------------------------------------- issue 22: who wins where
def _small_study(monkeypatch, controllers=("open-loop", "fixed", "adaptive-decoupling",
                                           "adaptive-mimo", "full-rls")):
    """A small study through tune and evaluate (3 replicates, two scenarios and a blended
    plant), each run's metrics drawn from a generator seeded by its cell, controller and
    replicate (no closed loop run): the runs and the PenetrationStudy on them."""
    from dataclasses import replace

    import gtawid.studies.penetration as P

    d = replace(load_design(), seeds=3, scenarios=("none", "gap-ramp"),
                tuning_scenarios=("none",), replicates=1, move_scale=(1.0,),
                offset_memory=(0.9,), alpha=(0.7,), controllers=controllers,
                blend_plants=("blend:1>6@40-60",))
    shift = {c: 0.05 * i for i, c in enumerate(controllers)}

    def fake_run(ctx, c, point, s, r, inner=None, plant=None):
        return SimpleNamespace(t=np.arange(3.0), outputs=np.zeros((3, 3)), close=0,
                               events=(), key=(c, plant or s, r))

    def fake_metrics(ctx, run):
        c, s, r = run.key
        rng = np.random.default_rng([len(c), len(s), r, sum(map(ord, c + s))])
        base = 1.0 + 0.1 * r                       # common noise: the replicate's level
        bb = np.nan if s.startswith("blend") else base + shift[c] * (s == "gap-ramp") \
            + rng.normal(0, 0.02)
        return {"bb_rms_mm": bb, "score": base + rng.normal(0, 0.03),
                "at_bound": 0.3 if c == "fixed" and s == "gap-ramp" else 0.02}

    monkeypatch.setattr(P, "run_one", fake_run)
    monkeypatch.setattr(P, "_metrics", fake_metrics)
    ctx = P._Context(None, None, d, None, None, None)
    chosen, tuning = P.tune(ctx, 1)
    runs = P.evaluate(ctx, chosen, 1)
    study = P.PenetrationStudy(d, None, np.zeros(2), 120.0, True, chosen, tuning, runs,
                               comparisons(runs), reach(runs, d.reach))
    return runs, study


def test_winners_are_the_least_means_and_their_tests_those_of_scipy(monkeypatch):
    """The winner of each cell and metric against numpy's argmin of the per-controller
    means computed from the runs; best - runner-up, its standard error and p against
    scipy.stats.ttest_rel on the per-replicate values; blends have no bb row."""
    from scipy.stats import ttest_rel

    runs, study = _small_study(monkeypatch)
    win = study.winners()
    names = list(study.design.controllers)
    assert list(zip(win.scenario, win.metric)) == [
        ("none", "bb_rms_mm"), ("none", "score"), ("gap-ramp", "bb_rms_mm"),
        ("gap-ramp", "score"), ("blend:1>6@40-60", "score")]
    for _, w in win.iterrows():
        per = {c: runs[(runs.scenario == w.scenario) & (runs.controller == c)]
               .sort_values("replicate")[w.metric].to_numpy() for c in names}
        means = np.array([per[c].mean() for c in names])
        order = np.argsort(means, kind="stable")
        assert w.best == names[int(np.argmin(means))] and w.runner_up == names[order[1]]
        assert w.mean_best == pytest.approx(means[order[0]], rel=1e-12)
        assert w.mean_runner_up == pytest.approx(means[order[1]], rel=1e-12)
        a, b = per[w.best], per[w.runner_up]
        assert w["diff"] == pytest.approx(np.mean(a - b), rel=1e-12) and w["diff"] <= 0
        assert w.se == pytest.approx(np.std(a - b, ddof=1) / math.sqrt(3), rel=1e-12)
        assert w.p == pytest.approx(ttest_rel(a, b).pvalue, rel=1e-10)
        assert w.open_loop == pytest.approx(per["open-loop"].mean(), rel=1e-12)
        assert w.verdict == ("wins" if w.p_holm < 0.05 else f"tie with {w.runner_up}")
    # the gap ramp's bb: open-loop's shift is 0, the others' 0.05 .. 0.2: open loop first
    assert win.set_index(["scenario", "metric"]).loc[("gap-ramp", "bb_rms_mm"), "best"] \
        == "open-loop"


def test_winners_holm_by_hand_on_three_p_values(monkeypatch):
    """Three rows (the h-b score of three cells): Holm's adjusted p by hand, sorted p
    times 3, 2, 1, the running maximum, capped at 1; a cell out of reach names no best
    and leaves Holm's family."""
    from gtawid.control.study import OUT_OF_REACH
    from gtawid.studies.penetration import winners

    runs, _ = _small_study(monkeypatch)
    win = winners(runs, metrics=("score",))
    p = win.p.to_numpy()
    assert len(p) == 3 and np.all((p > 0) & (p < 1))
    i, j, k = np.argsort(p)
    want = np.empty(3)
    want[i] = min(1.0, 3 * p[i])
    want[j] = min(1.0, max(want[i], 2 * p[j]))
    want[k] = min(1.0, max(want[j], p[k]))
    np.testing.assert_allclose(win.p_holm, want, rtol=1e-12)
    two = winners(runs, {"gap-ramp": False}, metrics=("score",)).set_index("scenario")
    assert two.loc["gap-ramp", "best"] == OUT_OF_REACH == two.loc["gap-ramp", "verdict"]
    assert np.isnan(two.loc["gap-ramp", "p_holm"])
    rest = p[win.scenario != "gap-ramp"]
    lo, hi = sorted(rest)
    np.testing.assert_allclose(sorted(two.p_holm.dropna()),
                               [min(1, 2 * lo), min(1, max(2 * lo, hi))], rtol=1e-12)


def test_saturation_marks_a_controllers_own_share_above_the_limit():
    """Hand-built runs: per cell and controller the mean share at a bound and the mark
    (strictly above the limit; the open loop marked like the rest)."""
    from gtawid.control.study import saturation

    runs = pd.DataFrame({"scenario": ["a"] * 6 + ["b"] * 2,
                         "controller": ["x", "x", "y", "y", "open-loop", "open-loop",
                                        "x", "y"],
                         "at_bound": [0.05, 0.25, 0.1, 0.1, 0.0, 0.4, 0.0, 0.11]})
    s = saturation(runs, 0.1)
    assert list(zip(s.scenario, s.controller)) == [("a", "x"), ("a", "y"),
                                                   ("a", "open-loop"), ("b", "x"), ("b", "y")]
    np.testing.assert_allclose(s.at_bound, [0.15, 0.1, 0.2, 0.0, 0.11])
    assert s.saturated.tolist() == [True, False, True, False, True]


def test_report_marks_saturated_rows_and_counts_them(monkeypatch):
    """fixed sits at a bound on 30 % of the gap ramp's samples in the small study: its row
    of the bb table is marked, the verdict counts 1 of 15 scored rows, and the winner
    table is in the report."""
    from gtawid.report.penetration import penetration_markdown

    runs, study = _small_study(monkeypatch)
    runs = runs.assign(bb_within=0.5, bb_full=1.0, bb_mean_mm=6.0, rms_h=1.0, rms_b=2.0)
    X, y = _xy()
    model = BackWidthModel.fit(X, y, smooth=5).with_heldout(
        [SimpleNamespace(outputs=np.vstack([X[:, 1], X[:, 2], y]))])
    from dataclasses import replace

    study = replace(study, runs=runs, model=model)
    md = penetration_markdown(study)
    rows = [line for line in md.splitlines() if line.startswith("| gap-ramp | fixed |")]
    assert len(rows) == 1 and rows[0].endswith("| 0.3 | in reach | yes |")
    assert sum(line.endswith("| in reach | yes |") for line in md.splitlines()) == 1
    assert ("1 of the 15 scored rows (cell, controller), in 1 of 3 cells: gap-ramp "
            "(fixed 30 %)") in md
    assert "## Which controller wins where" in md
    assert "bb RMS, least mean in 2 cells: " in md
