"""``online`` and ``control`` under a process other than the paper's.

A synthetic 3-input, 3-output store of the worked example's process
(``experiments/travel_speed.toml``: current, arc length, travel speed -> depression, width,
back-side width) is written with numpy and identified with ``gtawid fit``. Then:

- ``online`` runs on it, and its one-step predictions and estimates of one output equal
  an independent recursive-least-squares loop written here (the oracle: the covariance
  form with exponential forgetting, the estimator's gain projection, and the
  held-input one-step regressor built by hand from the model's coefficients);
- ``control --plant general`` closes the 3x3 loop, inside the permitted ranges;
- a store, models file or ``--process`` of another process is refused in one line
  naming both (exit 2), as are the paper-only parts (``--seeds``, scenarios, physics);
- ``--process experiments/paper1996.toml`` changes no byte of the paper's outputs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from gtawid.cli import main
from gtawid.core.experiment import Experiment
from gtawid.io.models import read_models
from gtawid.io.process import read_process
from gtawid.io.series import read_series
from gtawid.io.store import write_experiments

from helpers import one_input_welds

ROOT = Path(__file__).resolve().parents[1]
THREE = ROOT / "experiments" / "travel_speed.toml"
PAPER = ROOT / "experiments" / "paper1996.toml"
STORE = ROOT / "results" / "store.h5"
MODELS = ROOT / "results" / "models.json"
PROCESS = read_process(THREE)

# the true plant: output -> input -> (delay, MA coefficients per sample); diagonal-dominant
# (current -> depression, arc length -> width, travel speed -> back-side width)
TRUE = {"depression": {"current": (1, [0.06, 0.04]), "arc_length": (2, [-0.2]),
                       "travel_speed": (1, [0.3, 0.2])},
        "width": {"current": (2, [0.02]), "arc_length": (1, [1.0, 0.5]),
                  "travel_speed": (2, [-0.5])},
        "back_width": {"current": (1, [0.03, 0.02]), "arc_length": (2, [-0.3]),
                       "travel_speed": (1, [-2.5, -1.5])}}
B0 = {"depression": 10.0, "width": 60.0, "back_width": 40.0}
SIGMA = 0.05


def _weld(name: str, seed: int, n: int = 200) -> Experiment:
    """Random two-level inputs (+-80 % of the half range, held 4 samples) through TRUE."""
    rng = np.random.default_rng(seed)
    p = PROCESS
    op = np.array([p.operating_point[i] for i in p.input_names])
    half = np.array([p.half_range(i) for i in p.input_names])
    dev = np.repeat(rng.choice([-0.8, 0.8], size=(3, n // 4)), 4, axis=1) * half[:, None]
    t = np.arange(n) * p.period
    ys = []
    for o in p.output_names:
        y = np.full(n, B0[o] + seed)
        for c, i in enumerate(p.input_names):
            d, coef = TRUE[o][i]
            for j, g in enumerate(coef, start=1):
                y[d + j:] += g * dev[c, :-(d + j)]
        ys.append(y + SIGMA * rng.standard_normal(n))
    measured = np.broadcast_to(t >= p.dead_time, (3, n)).copy()
    return Experiment(name, p.period, op[:, None] + dev,
                      np.where(measured, np.array(ys), np.nan), measured, t,
                      input_names=p.input_names, output_names=p.output_names,
                      operating_point=dict(p.operating_point), process=p)


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.fixture(scope="module")
def three(tmp_path_factory):
    """(store, models) of the 3x3 process."""
    d = tmp_path_factory.mktemp("three")
    store, models = d / "s3.h5", d / "m3.json"
    write_experiments(store, [_weld("a", 1), _weld("b", 2)])
    res = run("fit", store, "-o", models, "--max-delay", "4", "--max-order", "3",
              "--jobs", "1")
    assert res.exit_code == 0, res.output
    return store, models


def _one_line_error(res, *fragments):
    assert res.exit_code == 2, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: "), res.output
    for f in fragments:
        assert f in lines[0], (f, lines[0])


# ------------------------------------------------------------------------------- online
def _oracle_rls(u, y, coefficients, b0, mu=0.98, p0=0.01, bounds=(0.2, 5.0)):
    """Plain covariance-form RLS of (b0, lambda) on phi = [1, y'(k)] and the one-step
    prediction of y(k+1) made at k with the inputs after u(k-1) held; ``coefficients``
    is ``{input index: (delay, coefficients)}``. Written from the paper's Eq. 10 alone."""
    n = y.size

    def dynamic(k: int, held_from: int) -> float:
        """y'(k): sum of g_j u_c(k - d - j), the inputs from ``held_from`` on held at
        u(held_from - 1) (0 before the weld)."""
        total = 0.0
        for c, (d, g) in coefficients.items():
            for j, gj in enumerate(g, start=1):
                i = k - d - j
                if i >= held_from:
                    i = held_from - 1
                if i >= 0:
                    total += gj * u[c, i]
        return total

    theta, P = np.array([b0, 1.0]), p0 * np.eye(2)
    params, pred = np.empty((n, 2)), np.empty(n)
    for k in range(n):
        phi = np.array([1.0, dynamic(k, k)])          # y(k) needs u(k-1) and before
        if np.isfinite(y[k]):
            gain = P @ phi / (mu + phi @ P @ phi)
            theta = theta + gain * (y[k] - phi @ theta)
            P = (P - np.outer(gain, phi @ P)) / mu
            theta[1] = min(max(theta[1], bounds[0]), bounds[1])
        params[k] = theta
        pred[k] = np.array([1.0, dynamic(k + 1, k)]) @ theta
    return params, pred


def test_online_three_outputs_equal_a_numpy_rls_and_carry_the_process_labels(three,
                                                                             tmp_path):
    store, models = three
    out = tmp_path / "online.h5"
    res = run("online", store, "--models", models, "--out", out, "--estimator", "rls",
              "--forgetting", "0.98", "--p0", "0.01", "--horizon", "3",
              "--process", THREE)
    assert res.exit_code == 0, res.output
    assert "back_width" in res.stdout and "travel_speed" not in res.stdout
    f = read_series(out, "gtawid.online/1")
    assert f.attrs["labels"] == {"current": "i (A)", "arc_length": "l (mm)",
                                 "travel_speed": "v (mm/s)", "depression": "h (pixel_y)",
                                 "width": "b (pixel_x)", "back_width": "bb (pixel_x)"}
    assert f.attrs["process"]["name"] == "travel_speed"
    general = read_models(models).models.models["general"]
    weld = _weld("a", 1)
    u = weld.input_deviations()
    o = "back_width"
    om = general.outputs[o]
    coef = {c: (om.channels[i].delay, list(om.channels[i].coefficients))
            for c, i in enumerate(PROCESS.input_names)}
    b0 = om.intercept_for("a")
    params, pred = _oracle_rls(u, weld.outputs[2], coef, float(b0))
    g = f.groups["a"]
    np.testing.assert_allclose(g.data[f"{o}.params"], params, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(g.data[f"{o}.predictions"][:, 0], pred, rtol=1e-9,
                               atol=1e-10)
    # the real-time model predicts the synthetic welds to the noise: a check of the data
    errors = g.data[f"{o}.errors"][:, 0]
    assert np.sqrt(np.nanmean(errors ** 2)) < 2 * SIGMA


def test_online_figures_and_report_take_the_process_units(three, tmp_path):
    """On one of the two welds (the labels are the process's whatever the welds; both
    were twice the on-line runs and Fig. 9's panels)."""
    store, models = three
    res = run("online", store, "--models", models, "--out", tmp_path / "o.h5", "--plot",
              tmp_path / "fig", "--report", tmp_path / "o.md", "--experiments", "a")
    assert res.exit_code == 0, res.output
    md = (tmp_path / "o.md").read_text()
    assert "back_width (bb (pixel_x))" in md and "travel_speed (v (mm/s))" in md
    assert (tmp_path / "fig" / "fig8_online_estimates.png").stat().st_size > 0


def test_online_follow_reads_the_process_columns(three, tmp_path):
    store, models = three
    weld = _weld("a", 1)
    frame = weld.to_frame()
    log = tmp_path / "a.csv"
    frame.to_csv(log, index=False, na_rep="")
    res = run("online", "--models", models, "--follow", log, "--format", "json",
              "--process", THREE)
    assert res.exit_code == 0, res.output
    assert '"back_width"' in res.stdout
    frame.drop(columns="travel_speed").to_csv(log, index=False, na_rep="")
    _one_line_error(run("online", "--models", models, "--follow", log), "travel_speed")


def test_online_refuses_another_process_naming_both(three, tmp_path):
    store, models = three
    out = tmp_path / "o.h5"
    _one_line_error(run("online", STORE, "--models", models, "--out", out),
                    "paper1996", "travel_speed")
    _one_line_error(run("online", store, "--models", MODELS, "--out", out),
                    "paper1996", "travel_speed")
    _one_line_error(run("online", store, "--models", models, "--out", out,
                        "--process", PAPER), "paper1996", "travel_speed")
    _one_line_error(run("online", store, "--models", models, "--out", out, "--report",
                        tmp_path / "o.md", "--seeds", "1"), "--seeds", "travel_speed")
    assert not out.exists()


# ------------------------------------------------------------------------------ control
def test_control_closes_the_three_by_three_loop_inside_the_permitted_ranges(three,
                                                                           tmp_path):
    store, models = three
    out = tmp_path / "run.h5"
    res = run("control", "--process", THREE, "--models", models, "--plant", "general",
              "--out", out, "--noiseless")
    assert res.exit_code == 0, res.output
    g = read_series(out, "gtawid.control/1").groups["run"]
    assert g.attrs["outputs"] == list(PROCESS.output_names)
    assert g.attrs["inputs"] == list(PROCESS.input_names)
    u = g.data["inputs"]
    assert u.shape == (3, 200)
    for c, name in enumerate(PROCESS.input_names):
        lo, hi = PROCESS.permitted_range[name]
        assert np.all((u[c] >= lo - 1e-9) & (u[c] <= hi + 1e-9)), name
    m = g.attrs["metrics"]
    assert {"iae_h", "iae_b", "iae_bb", "tv_current", "tv_arc_length",
            "tv_travel_speed"} <= set(m)
    # a new setpoint inside the reachable set is reached: each output within 10 % of its
    # setpoint change by the end (noise-free plant = the a priori model's structure)
    sp = g.data["setpoint"] + np.array([0.5, 1.0, -1.0])
    res = run("control", "--models", models, "--plant", "general", "--noiseless",
              "--setpoint", ",".join(f"{v:.6g}" for v in sp), "--out", tmp_path / "r2.h5")
    assert res.exit_code == 0, res.output
    clean = read_series(tmp_path / "r2.h5", "gtawid.control/1").groups["run"].data["clean"]
    assert np.all(np.abs(clean[:, -1] - sp) <= 0.1 * np.array([0.5, 1.0, 1.0]))


def test_control_refuses_another_process_and_the_paper_only_parts(three):
    store, models = three
    _one_line_error(run("control", "--models", models, "--process", PAPER),
                    "paper1996", "travel_speed")
    _one_line_error(run("control", "--process", THREE), "paper1996", "travel_speed")
    _one_line_error(run("control", "--models", models, "--plant", "general",
                        "--scenario", "gas-step"), "gas-step", "travel_speed")
    _one_line_error(run("control", "--models", models, "--plant", "physics"),
                    "physics", "travel_speed")
    _one_line_error(run("control", "--models", models, "--weights", "1,2"),
                    "3 values", "travel_speed")


# ------------------------------------------------------------------- the paper unchanged
def test_the_paper_process_option_changes_no_byte(tmp_path):
    """On-line on experiment 4 (the one of the seam profile; each weld is run alike, and
    experiments 1 and 4 were 3x the CPU), and one closed-loop run."""
    a, b = tmp_path / "a", tmp_path / "b"
    for d, extra in ((a, ()), (b, ("--process", PAPER))):
        res = run("online", STORE, "--models", MODELS, "--out", d / "online.h5",
                  "--experiments", "4", *extra)
        assert res.exit_code == 0, res.output
        res = run("control", "--plant", "individual:3", "--scenario", "gas-step",
                  "--out", d / "run.h5", *extra)
        assert res.exit_code == 0, res.output
    for name in ("online.h5", "run.h5"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


# --------------------------------------------------------------- one input, one output


def test_a_one_input_one_output_process_runs_online_and_control(tmp_path):
    welds = one_input_welds(tmp_path / "one.toml")
    store, models = tmp_path / "s1.h5", tmp_path / "m1.json"
    write_experiments(store, welds)
    assert run("fit", store, "-o", models, "--max-delay", "4", "--max-order", "3",
               "--jobs", "1").exit_code == 0
    res = run("online", store, "--models", models, "--out", tmp_path / "o.h5")
    assert res.exit_code == 0, res.output
    assert read_series(tmp_path / "o.h5", "gtawid.online/1").attrs["labels"] == {
        "u": "u (V)", "y": "y (mm)"}
    res = run("control", "--models", models, "--plant", "general", "--controller", "pi",
              "--setpoint", "8", "--noiseless", "--out", tmp_path / "r.h5")
    assert res.exit_code == 0, res.output
    g = read_series(tmp_path / "r.h5", "gtawid.control/1").groups["run"]
    assert set(g.attrs["metrics"]) == {"rms_y", "iae_y", "t10_y", "settle_y", "tv_u",
                                       "at_constraint", "sweep_fallbacks", "stale_frames",
                                       "gated_y"}
    # the plant general: y = mean b0 + K (u - 2), K the sum of the fitted coefficients;
    # at the setpoint 8 the integral action settles at u = 2 + (8 - b0) / K (by hand)
    om = read_models(models).models.models["general"].outputs["y"]
    K = float(np.sum(om.channels["u"].coefficients))
    b0 = float(np.mean(list(om.intercept.values())))
    assert abs(g.data["clean"][0, -1] - 8.0) < 0.01
    assert g.data["inputs"][0, -1] == pytest.approx(2.0 + (8.0 - b0) / K, abs=0.01)
    assert 0.0 <= g.data["inputs"].min() and g.data["inputs"].max() <= 5.0
