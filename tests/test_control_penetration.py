"""The back-side width in the loop (gtawid.control.penetration): the bb model against
statsmodels OLS, the bb metrics, the setpoint line and the outer loop against hand-computed
cases, and the CLI's refusals. No physics-plant run (seconds each). The study
(its design file, Holm, the winners) is tested in test_studies_penetration.py, its report in
test_report_penetration.py, the blended plants in test_sim_blended.py."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from gtawid.control.closed_loop import back_width_metrics
from gtawid.control.penetration import (BackWidthLoop, BackWidthModel, OpenLoop,
                                        SetpointLine, design_rows, moving_average)
from gtawid.errors import ControlError
from gtawid.studies.penetration import reach
from helpers import assert_user_error, run
from helpers import bb_data as _xy, penetration_runs as _fake_runs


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


@pytest.mark.parametrize("doc, facts", [
    ([1, 2], ("m.json", "not a bb model", "a JSON list", "bb_model.json")),
    ({"terms": 5}, ("m.json", "no key 'params', 'cov', 'sigma', 'nobs', 'smooth'",)),
    ({"models": {}}, ("m.json", "no key 'terms'",)),
    ("cov", ("m.json", "cov must be 3 x 3 finite numbers")),
    ("nobs", ("m.json", "nobs must be an integer >= 1", "2.5")),
])
def test_a_file_that_is_no_bb_model_is_named_with_what_is_wrong(doc, facts):
    """--bb-model of another file (a list, a models.json, a damaged bb_model.json) is one
    ControlError naming the file and the key at fault (it once quoted Python's own
    words: "list indices must be integers or slices, not str")."""
    good = BackWidthModel.fit(*_xy(), smooth=4).to_dict()
    if doc == "cov":
        doc = {**good, "cov": [[1.0, 0.0], [0.0, 1.0]]}
    elif doc == "nobs":
        doc = {**good, "nobs": 2.5}
    with pytest.raises(ControlError) as e:
        BackWidthModel.from_dict(doc, "m.json")
    assert all(f in str(e.value) for f in facts), str(e.value)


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


def test_reach_takes_the_least_share_over_closed_loop_controllers():
    r = reach(_fake_runs(), 0.1).set_index("scenario")
    assert r.loc["none", "within_reach"] and r.loc["gap", "within_reach"]
    assert r.loc["gap", "controller"] == "full-rls"
    r2 = reach(_fake_runs().assign(at_bound=0.3), 0.1).set_index("scenario")
    assert not r2.within_reach.any()


def test_cli_refuses_back_width_options_where_unread():
    assert_user_error(run("control", "--bb-target", "5"), "--bb-target",
                      "without --objective back-width")
    assert_user_error(run("control", "--all", "--objective", "back-width"), "--objective",
                      "with --all")
    assert_user_error(run("control", "--objective", "back-width", "--setpoint", "9,140"),
                      "--setpoint is not read with --objective back-width")
    assert_user_error(run("control", "--objective", "back-width", "--bb-model",
                          "no-such.json"), "--bb-model no-such.json")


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


def test_back_width_metrics_start_later_than_the_loop():
    bb = np.array([np.nan, 50.0, 100.0, 110.0, 0.0, 125.0])
    r = _run(bb)
    r.t = np.arange(bb.size) * 0.5
    m = back_width_metrics(r, target=100.0, pixel_x=0.05, start=1.5)   # samples 3..5
    e = np.array([10.0, -100.0, 25.0])
    assert m["bb_rms_mm"] == pytest.approx(np.sqrt(np.mean(e ** 2)) * 0.05)
    assert m["bb_full"] == pytest.approx(2 / 3)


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
