"""Tests of gtawid.studies.penetration: the back-side-width study's design file, its runs (each
cell once on its plant, the progress counted), the paired comparisons with Holm's correction
and the winners per cell and metric.

Oracles: the paired t test by hand and against scipy.stats.ttest_rel, Holm's step-down by
its definition; the runs counted by hand; each cell's least mean found by numpy.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from gtawid.errors import ControlError, DataFileError
from gtawid.studies.penetration import comparisons, load_design
from helpers import penetration_runs as _fake_runs
from helpers import small_penetration_study as _small_study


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


def test_tune_chooses_each_controllers_point_of_least_mean_bb_rms(monkeypatch):
    """tune's point per controller against numpy's argmin, over the grid, of the mean bb
    RMS of its tuning runs (two scenarios, two replicates), with metrics made to depend
    on the point: a bowl in move_scale, offset_memory and alpha (outer_gain for the
    back-width controller) whose bottom differs per controller, plus a replicate's
    common level and noise; the tuning table's means are the same numpy means."""
    from dataclasses import replace

    import gtawid.studies.penetration as P

    d = replace(load_design(), seeds=1, scenarios=("none",),
                tuning_scenarios=("none", "gas-step"), replicates=2, first_replicate=0,
                move_scale=(0.5, 1.0, 2.0), offset_memory=(0.8, 0.95), alpha=(0.5, 0.9),
                outer_gain=(0.1, 0.2, 0.4),
                controllers=("open-loop", "pi", "fixed", "adaptive-decoupling",
                             "back-width"))
    bottom = {"pi": {"move_scale": 2.0}, "fixed": {"move_scale": 0.5, "offset_memory": 0.95,
                                                    "alpha": 0.5},
              "adaptive-decoupling": {"move_scale": 1.0, "offset_memory": 0.8, "alpha": 0.9},
              "back-width": {"outer_gain": 0.2}}

    def bowl(c, point):
        return sum((np.log(v) - np.log(bottom[c][k])) ** 2 for k, v in point.items())

    def fake_run(ctx, c, point, s, r, inner=None, plant=None):
        return SimpleNamespace(t=np.arange(3.0), outputs=np.zeros((3, 3)), close=0,
                               events=(), key=(c, dict(point), s, r))

    def fake_metrics(ctx, run):
        c, point, s, r = run.key
        noise = np.random.default_rng([r, len(s), len(c)]).normal(0, 0.01)
        bb = 1.0 + 0.2 * r + 0.05 * (s == "gas-step") + bowl(c, point) + noise
        return {"bb_rms_mm": bb, "score": 2 * bb, "at_bound": 0.0}

    monkeypatch.setattr(P, "run_one", fake_run)
    monkeypatch.setattr(P, "_metrics", fake_metrics)
    ctx = P._Context(None, None, d, None, None, None)
    chosen, table = P.tune(ctx, 1)
    for c in bottom:
        points = P.grid(d, c)
        means = [np.mean([fake_metrics(None, fake_run(None, c, p, s, r))["bb_rms_mm"]
                          for s in d.tuning_scenarios for r in range(2)]) for p in points]
        assert chosen[c] == points[int(np.argmin(means))] == bottom[c]
        rows = table[table.controller == c]
        np.testing.assert_allclose(rows.bb_rms_mm, means, rtol=1e-12)
        assert rows.chosen.sum() == 1
        assert rows.bb_rms_mm[rows.chosen].iloc[0] == pytest.approx(min(means), rel=1e-12)
    assert chosen["open-loop"] == {}


@pytest.mark.parametrize("edit, facts", [
    (("move_scale = [", "move_scale = [] #"), ("tuning.move_scale", "non-empty", "[]")),
    (('plant = "physics"', 'plant = "individual:3"'), ("study.plant", "physics",
                                                      "'individual:3'")),
    (("move_scale = [1.0, 3.0]", "move_scale = [1.0, -1.0]"), ("tuning.move_scale",
                                                              "> 0", "-1")),
    (("offset_memory = [0.9]", "offset_memory = [1.5]"), ("tuning.offset_memory",
                                                          "(0, 1)", "1.5")),
    (("[objective]", "[objective]\nbogus = 1"), ("[objective]", "unknown key 'bogus'",
                                                "bb_target_mm")),
    (("\n[full]\n", "\n[full]\nseedz = 3\n"), ("[full]", "unknown key 'seedz'",)),
    (("\n[study]\n", "\n[studdy]\nx = 1\n[study]\n"), ("unknown key 'studdy'",)),
])
def test_a_design_that_cannot_be_studied_is_refused_on_reading(tmp_path, edit, facts):
    """An empty tuning grid and a plant that measures no bb are refused when the design
    is read, in one line naming the key (they once ended in pandas tracebacks after
    the tuning runs); so are a key the design does not have (a typo once left its
    setting at the default, silently) and a tuning value the controllers cannot take
    (it was named by the controllers' option, "input_weight (--weights)")."""
    text = open(load_design.__globals__["DEFAULT_DESIGN"]).read()
    assert edit[0] in text
    mine = tmp_path / "d.toml"
    mine.write_text(text.replace(edit[0], edit[1], 1))
    with pytest.raises((ControlError, DataFileError)) as e:
        load_design(mine)
    assert all(f in str(e.value) for f in facts), str(e.value)


def test_tuning_runs_that_score_no_bb_are_one_error(monkeypatch):
    """When no tuning run of a controller scores bb (objective.score_from after the runs'
    end), tune stops with one ControlError naming score_from, not pandas' idxmin of an
    all-NaN column."""
    from dataclasses import replace

    import gtawid.studies.penetration as P

    d = replace(load_design(), tuning_scenarios=("none",), replicates=1,
                move_scale=(1.0,), controllers=("open-loop", "pi"), score_from=1e9)
    monkeypatch.setattr(P, "run_one", lambda *a, **k: SimpleNamespace(
        t=np.arange(3.0), outputs=np.zeros((3, 3)), close=0, events=()))
    monkeypatch.setattr(P, "_metrics", lambda ctx, run: {"bb_rms_mm": np.nan,
                                                        "score": 1.0, "at_bound": 0.0})
    with pytest.raises(ControlError, match="score_from 1e\\+09 s"):
        P.tune(P._Context(None, None, d, None, None, None), 1)


def test_score_and_at_bound_by_hand():
    """The study's score is the mean of rms / sigma over the outputs (rms_h 2, rms_b 6,
    sigma (1, 3): (2 + 2) / 2 = 2) and at_bound the share of the closed-loop samples at
    a bound (30 of the 200 - 40 samples after the closing: 0.1875)."""
    from gtawid.control.study import at_bound, score

    assert score({"rms_h": 2.0, "rms_b": 6.0}, (1.0, 3.0)) == pytest.approx(2.0, abs=1e-15)
    assert score({"rms_h": 1.0, "rms_b": 1.0}, (0.5, 4.0)) == pytest.approx(1.125, abs=1e-15)
    run = SimpleNamespace(metrics={"at_constraint": 30}, t=np.arange(200) * 0.5, close=40)
    assert at_bound(run) == pytest.approx(30 / 160, abs=1e-15)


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


# ---------------------------------------------------------------- issue 22: who wins where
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
