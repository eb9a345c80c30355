"""The closed loop: offset-free tracking, the run file, the CLI.

Oracles: for tracking, the static gain of the plant (on a plant other than the
controllers' model, the steady state the inputs must reach is the solution of the
plant's Phi du = r - b0, numpy) and the open loop (the offset feedback must remove). The stepping MA plant is tested in
test_sim_plants.py.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from helpers import assert_user_error, run

from gtawid import INPUTS, OUTPUTS
from gtawid.control.controllers import CONTROLLERS, Settings, fit_fopdt, PITuning
from gtawid.control.study import Models, control_run, make_plant, replicate_seed
from gtawid.errors import ControlError
from gtawid.io.models import write_models
from gtawid.io.paper import load_paper
from gtawid.io.series import read_series
from gtawid.sim.scenarios import load_scenarios

PAPER = load_paper()
MODELS = Models.from_paper(PAPER)


MISMATCHED = "individual:2"
"""A plant other than the model the controllers hold (the general model): its a priori
inputs leave an offset, which only feedback removes."""

STEP = np.array([0.8, -6.0])
"""The setpoints' distance from the a priori model's b0 (pixel_y, pixel_x)."""


def _tracking_run(controller: str, wrap=None):
    """The setpoint and a noise-free run of ``controller`` on :data:`MISMATCHED`."""
    sp = MODELS.prior()[0].intercept + STEP
    return sp, control_run(MISMATCHED, "none", controller, paper=PAPER,
                           process=PAPER.process, models=MODELS, setpoint=sp, noise=False,
                           wrap=wrap)


@pytest.fixture(scope="module")
def open_loop_offset() -> np.ndarray:
    """The offset the a priori inputs alone leave on :data:`MISMATCHED` (the open loop's
    final error, pixel_y and pixel_x): about [1.66, 9.65]."""
    sp, r = _tracking_run("open-loop")
    return np.abs(r.clean[:, -1] - sp)


def _plant_inputs(sp: np.ndarray) -> np.ndarray:
    """The inputs (A, mm) at which the plant itself reaches ``sp`` in steady state:
    ``Phi_2 du = r - b0_2`` with experiment 2's static gain and b0 (numpy)."""
    plant = MODELS.individual[MISMATCHED.partition(":")[2]]
    b0 = np.array([plant.outputs[o].intercept_for(None) for o in plant.output_names])
    return np.array([120.0, 3.0]) + np.linalg.solve(plant.static_gain(), sp - b0)


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_each_controller_removes_the_offset_of_a_mismatched_plant(controller,
                                                                  open_loop_offset):
    """Controllers holding the general model on experiment 2's plant, no noise: the a
    priori inputs leave an offset (the open loop, above 1 pixel_y and 5 pixel_x); after
    the 200 samples every controller is within 2 % of that offset of the setpoints
    (measured: below 0.9 %), and its inputs are the plant's own static solution (numpy,
    :func:`_plant_inputs`) to 0.1 A and 0.03 mm (measured: 0.04 A, 0.015 mm)."""
    assert np.all(open_loop_offset > [1.0, 5.0])       # there is an offset to remove
    sp, r = _tracking_run(controller)
    assert np.all(np.abs(r.clean[:, -1] - sp) < 0.02 * open_loop_offset)
    assert np.all(np.abs(r.inputs[:, -1] - _plant_inputs(sp)) < [0.1, 0.03])


def test_pi_integrates_the_error_away(open_loop_offset):
    """On the mismatched plant the PI's integral term removes the offset (within 2 % of
    the open loop's) where the same loops without it (tau_I = 1e9 s: proportional only)
    keep most of it (above 80 %; measured 96 %)."""
    def proportional_only(controller):
        controller.tuning = [replace(t, integral_time=1e9) for t in controller.tuning]
        return controller

    sp, pi = _tracking_run("pi")
    _, p = _tracking_run("pi", wrap=proportional_only)
    assert np.all(np.abs(pi.clean[:, -1] - sp) < 0.02 * open_loop_offset)
    assert np.all(np.abs(p.clean[:, -1] - sp) > 0.8 * open_loop_offset)


def test_inputs_stay_in_the_permitted_range_under_a_hard_setpoint():
    sp = MODELS.prior()[0].intercept + np.array([6.0, 40.0])    # beyond 135 A
    from gtawid.errors import GtawidWarning

    with pytest.warns(GtawidWarning, match="outside the permitted range"):
        r = control_run("individual:2", "none", "adaptive-decoupling", paper=PAPER,
                        process=PAPER.process, models=MODELS, setpoint=sp)
    assert r.inputs[0].max() <= 135.0 + 1e-9 and r.inputs[1].max() <= 5.0 + 1e-9
    assert r.inputs[0].max() == pytest.approx(135.0) and r.metrics["at_constraint"] > 50


def test_rate_limits_hold_in_closed_loop():
    st = Settings(rate=(1.0, 0.1))
    r = control_run("individual:4", "gas-step", "adaptive-mimo", paper=PAPER, process=PAPER.process,
                    models=MODELS, settings=st)
    assert np.abs(np.diff(r.inputs[0])).max() <= 1.0 + 1e-6
    assert np.abs(np.diff(r.inputs[1])).max() <= 0.1 + 1e-6


def test_arc_length_not_manipulated_in_the_drift_scenario():
    r = control_run("individual:5", "arc-drift-gas-step", "adaptive-decoupling",
                    paper=PAPER, process=PAPER.process, models=MODELS)
    assert np.all(r.inputs[1] == 3.0) and np.ptp(r.inputs[0]) > 1.0


def test_same_seed_same_run_and_common_noise_across_controllers():
    a = control_run("individual:1", "gas-step", "fixed", paper=PAPER, process=PAPER.process,
                    models=MODELS, seed=3)
    b = control_run("individual:1", "gas-step", "fixed", paper=PAPER, process=PAPER.process,
                    models=MODELS, seed=3)
    assert np.array_equal(a.outputs, b.outputs, equal_nan=True)
    pl = [make_plant("individual:1", MODELS, PAPER, load_scenarios()["none"],
                     seed=replicate_seed(3, r), n_samples=200, process=PAPER.process)
          for r in (0, 1)]
    assert not np.array_equal(pl[0]._noise, pl[1]._noise)


def test_fopdt_fit_and_simc_rule_by_hand():
    t = np.arange(200) * 0.5
    step = np.where(t > 2.0, 3.0 * (1 - np.exp(-(t - 2.0) / 4.0)), 0.0)
    f = fit_fopdt(step, 0.5)
    assert (f.gain, f.delay, f.time_constant) == pytest.approx((step[-1], 2.0, 4.0), rel=1e-3)
    tu = PITuning.simc(f)
    # SIMC, tau_c = theta: Kc = tau / (K (2 theta)), tau_I = min(tau, 8 theta)
    assert tu.gain == pytest.approx(4.0 / (step[-1] * 4.0), rel=1e-3)
    assert tu.integral_time == pytest.approx(4.0, rel=1e-3)


@pytest.mark.parametrize("args, frag", [
    (("--plant", "bogus:1"), "plant must be"),
    (("--plant", "individual:9"), "no individual model '9'"),
    (("--plant", "general:99"), "no intercepts of experiment '99'"),
    (("--scenario", "earthquake"), "scenario must be one of"),
    (("--controller", "lqr"), "lqr"),
    (("--horizon", "5,30"), "not longer than the delay"),
    (("--seed", "-1"), "seed must be"),
    (("--rate", "0,1"), "infeasible constraint"),
    (("--weights", "a,b"), "--weights"),
])
def test_cli_bad_input_is_one_line(args, frag):
    assert_user_error(run("control", *args), frag)


@pytest.mark.parametrize("args, frag", [
    (("--setpoint", "1,2"), "--setpoint does nothing with --all"),
    (("--noiseless",), "--noiseless does nothing with --all"),
    (("--scenario", "gas-step"), "--scenario does nothing with --all (--scenarios"),
    (("--controller", "pi"), "--controller does nothing with --all (--controllers"),
    (("--plant", "individual:2"), "--plant does nothing with --all but without --paper-set"),
])
def test_all_refuses_the_one_run_options(args, frag):
    """--all runs the table at the default setpoints with noise: one-run options would
    do nothing and are refused (--plant is the --paper-set plant)."""
    assert_user_error(run("control", "--all", "--seeds", "1", *args), frag)


def test_cli_writes_run_h5_and_prints_json(tmp_path):
    out = tmp_path / "run.h5"
    res = run("control", "--plant", "individual:3", "--scenario", "gas-step", "--out", out,
              "--format", "json", "--seed", "2")
    assert res.exit_code == 0, res.output
    printed = json.loads(res.stdout)
    f = read_series(out, "gtawid.control/1")
    g = f.groups["run"]
    assert g.data["outputs"].shape == (3, 200) and g.data["inputs"].shape == (2, 200)
    assert g.attrs["metrics"]["rms_h"] == pytest.approx(printed["metrics"]["rms_h"])
    assert g.attrs["scenario"]["name"] == "gas-step" and "estimate_b0" in g.data
    again = run("control", "--plant", "individual:3", "--out", out)
    assert_user_error(again, str(out))


def test_cli_all_small_table(tmp_path):
    out = tmp_path / "control.md"
    res = run("control", "--all", "--plants", "individual:1,general", "--scenarios",
              "none", "--controllers", "fixed,pi", "--seeds", "2", "--format", "md",
              "--out", out)
    assert res.exit_code == 0, res.output
    text = out.read_text()
    assert "## Best controller per plant and scenario" in text
    assert text.count("| individual:1 | none |") >= 2


def test_cli_choices_match_the_library():
    from gtawid.cli.control import CONTROLLERS as CLI

    assert CLI == CONTROLLERS


def test_models_file_gives_the_same_runs_as_the_paper(tmp_path):
    """--models with Table 2 + Eq. 8 written as models.json (helpers.paper_model_set)."""
    from helpers import paper_model_set

    path = write_models(tmp_path / "models.json", paper_model_set(PAPER).to_dict())
    a = run("control", "--plant", "individual:4", "--scenario", "gap-ramp", "--format",
            "json", "--models", path)
    b = run("control", "--plant", "individual:4", "--scenario", "gap-ramp", "--format",
            "json")
    assert a.exit_code == 0 and a.stdout == b.stdout
    assert_user_error(run("control", "--models", tmp_path / "none.json"), "none.json")


def test_all_paper_set_rows_are_those_of_its_cells_run_alone(tmp_path):
    """The --paper-set table: its seven cells (each individual plant without disturbance,
    then the scenario on --plant), and the rows of two of them, the second and the last,
    the same bytes as a table of those two cells alone: a cell gives the same numbers
    whatever ran before it, in this table or another (the adaptive controller, whose
    estimator carries state from sample to sample; pi in --all is run by
    test_cli_all_small_table and tests/test_cli_control.py). The paper set twice, all
    its rows compared, was 14 runs (3.1 s); this is 9."""
    common = ("control", "--all", "--controllers", "adaptive-decoupling", "--seeds", "1",
              "--format", "md")
    paper, alone = tmp_path / "paper.md", tmp_path / "alone.md"
    a = run(*common, "--paper-set", "--plant", "individual:2", "--scenarios", "gas-step",
            "--out", paper)
    b = run(*common, "--plants", "individual:2", "--scenarios", "none,gas-step", "--out",
            alone)
    assert a.exit_code == b.exit_code == 0, a.output + b.output
    text = paper.read_text()
    scores = text.split("## Score per plant and scenario")[1].split("## Best")[0]
    cells = [" | ".join(ln.split(" | ")[:2]) for ln in scores.splitlines()
             if ln.startswith("| individual:")]      # plant | scenario (then open-loop, ...)
    assert sorted(cells) == sorted([f"| individual:{k} | none" for k in "123456"]
                                   + ["| individual:2 | gas-step"]), cells

    def rows(t: str) -> list[str]:
        return [ln for ln in t.splitlines()
                if ln.startswith(("| individual:2 |", "| gas-step |"))]

    # 2 score rows, 2 best rows, the gas-step metrics rows of the open loop and the controller
    assert len(rows(text)) == 6 and rows(text) == rows(alone.read_text())


def test_a_priori_inputs_reach_the_setpoint_on_the_model():
    """Plant = model, no noise: the a priori inputs already hold the setpoint, so the
    controller barely moves them (only the smoothed reference, which starts from the
    output still in its start transient at the loop closing, asks for a trace)."""
    fir = MODELS.prior()[0]
    sp = fir.intercept + np.array([0.5, -4.0])
    r = control_run("general", "none", "fixed", paper=PAPER, process=PAPER.process,
                    models=MODELS, setpoint=sp,
                    noise=False)
    du = np.linalg.solve(MODELS.general.static_gain(), sp - fir.intercept)
    assert r.inputs[:, 0] == pytest.approx(np.array([120.0, 3.0]) + du)
    assert r.clean[:, -1] == pytest.approx(sp, abs=1e-6)
    assert np.ptp(r.inputs, axis=1) == pytest.approx([0.0, 0.0], abs=1e-3)


def test_physics_plant_in_closed_loop(tmp_path):
    """--plant physics (gtawid.sim.physics): the back-side width is measured and scored.
    The loop closes at the plant's first measurement (first_measurement / period = 10.5 s
    / 0.5 s = sample 21 of the physics parameters; NaN before); bb_mean and bb_std are
    numpy's mean and (population) std of the stored back-side width from there on."""
    from gtawid.io.physics_params import load_physics
    from gtawid.sim.physics import OUTPUTS_PHYSICS

    params = load_physics()
    out = tmp_path / "run.h5"
    res = run("control", "--plant", "physics", "--scenario", "tip-angle", "--controller",
              "fixed", "--format", "json", "--out", out)
    assert res.exit_code == 0, res.output
    m = json.loads(res.stdout)["metrics"]
    g = read_series(out, "gtawid.control/1").groups["run"]
    close = round(params.first_measurement / params.period)
    y = g.data["outputs"]
    assert np.isnan(y[:, :close]).all() and np.isfinite(y[:, close:]).all()
    assert g.attrs["close"] == close
    bb = y[OUTPUTS_PHYSICS.index("back_width"), close:]
    assert m["bb_mean"] == pytest.approx(np.mean(bb), rel=1e-12)
    assert m["bb_std"] == pytest.approx(np.std(bb), rel=1e-12) and np.std(bb) > 0
    assert "clean" not in g.data
    assert np.all((g.data["inputs"][0] >= 105) & (g.data["inputs"][0] <= 135))
