"""``gtawid control`` at the command line and the control study's checks (findings 2, 4,
10-15, 20, 33, 34 of the 2026-12-16 review).

- empty ``--plants``/``--scenarios``/``--controllers`` lists are one-line errors (no
  crash, no silent "every controller");
- an implausible ``--setpoint`` (1e300) is refused before the run (no inf in the metrics);
- a setting that none of the controllers run reads is refused: ``--t-filter`` (fixed
  only), ``--loop-cost``/``--iterations`` (the decoupled GPCs), ``--forgetting`` with the
  window estimator, ``--rate`` with ``--constraint none``, ``--seed`` with ``--noiseless``,
  ``--plants`` with ``--paper-set``; with ``--all`` the controllers run decide;
- ``--controller pi --constraint none`` is honoured (no clipping), and ``at_constraint``
  counts only the constraints imposed;
- ``--weights``/``--alpha`` errors name the bad option;
- ``--all`` checks its output file and every figure target before the table is run.

Oracles: the static gains of the paper's general model (:meth:`MAModel.static_gain`, the
analysis code, not the FIR step responses the check uses) for the reachable range; the
SIMC velocity-form PI law written out by hand for the unclipped PI; the filesystem (what
exists after a refused command); a table run that must not happen (patched to fail).
"""

from __future__ import annotations

import functools
import json

import numpy as np
import pytest

from helpers import assert_user_error, run

from gtawid.control.controllers import PITuning, Settings, fit_fopdt
from gtawid.control.predictive import Constraints
from gtawid.control.study import (SETPOINT_REACH, Models, check_setpoint, control_run,
                                  control_table)
from gtawid.errors import ControlError
from gtawid.io.paper import load_paper
from gtawid.io.process import paper_process

PAPER = load_paper()
MODELS = Models.from_paper(PAPER)
SMALL = ("--plants", "individual:1", "--scenarios", "none", "--seeds", "1")
OP, LO, HI = np.array([120.0, 3.0]), np.array([105.0, 1.0]), np.array([135.0, 5.0])


# ---------------------------------------------------------------- 2. empty lists
@pytest.mark.parametrize("args, option", [
    (("--plants", ""), "--plants"),
    (("--plants", ","), "--plants"),
    (("--scenarios", ""), "--scenarios"),
    (("--scenarios", " , "), "--scenarios"),
    (("--controllers", "", "--plants", "individual:1", "--scenarios", "none"),
     "--controllers"),
])
def test_empty_lists_are_refused(args, option):
    assert_user_error(run("control", "--all", "--seeds", "1", *args), option, "names none")


def test_library_refuses_an_empty_table():
    kw = dict(paper=PAPER, models=MODELS, seeds=1, process=PAPER.process)
    with pytest.raises(ControlError, match="no controller"):
        control_table(plants=["individual:1"], scenarios=["none"], controllers=[], **kw)
    with pytest.raises(ControlError, match="no \\(plant, scenario\\) cell"):
        control_table(plants=[], scenarios=["none"], **kw)


# ---------------------------------------------------------------- 4. implausible setpoints
def test_huge_setpoint_is_refused_before_the_run():
    res = run("control", "--setpoint", "1e300,1e300", "--format", "json")
    assert_user_error(res, "--setpoint", "1e+300", "implausible", "depression")


def test_setpoint_limit_is_the_reachable_range_widened_by_its_span():
    """Reach of output o: b0_o + sum_c Phi_oc (u_c - op_c) over the permitted box, its
    ends from the signs of the static gains (Eq. 8: h 3.89..14.02 pixel_y)."""
    fir, _ = MODELS.prior()
    phi = MODELS.general.static_gain()
    half = (HI - LO) / 2
    low = fir.intercept - np.abs(phi) @ half
    high = fir.intercept + np.abs(phi) @ half
    assert low[0] == pytest.approx(3.89, abs=0.01) and high[0] == pytest.approx(14.02, abs=0.01)
    span = high - low
    proc = paper_process()
    for o in range(2):
        for end, sign in ((high[o] + SETPOINT_REACH * span[o], 1),
                          (low[o] - SETPOINT_REACH * span[o], -1)):
            sp = fir.intercept.copy()
            sp[o] = end - sign * 1e-6 * span[o]
            check_setpoint(fir, sp, OP, LO, HI, [0, 1], proc)       # just inside: runs
            sp[o] = end + sign * 1e-6 * span[o]
            with pytest.raises(ControlError, match="implausible"):
                check_setpoint(fir, sp, OP, LO, HI, [0, 1], proc)


# ---------------------------------------------------------------- 10-15, 20: unused options
@pytest.mark.parametrize("args, frag", [
    (("--controller", "adaptive-decoupling", "--t-filter", "0.3"),
     "--t-filter does nothing with --controller adaptive-decoupling"),
    (("--controller", "adaptive-mimo", "--t-filter", "0.3"),
     "--t-filter does nothing with --controller adaptive-mimo"),
    (("--controller", "full-rls", "--t-filter", "0.3"),
     "--t-filter does nothing with --controller full-rls"),
    (("--controller", "adaptive-mimo", "--loop-cost", "all"),
     "--loop-cost does nothing with --controller adaptive-mimo"),
    (("--controller", "adaptive-mimo", "--iterations", "7"),
     "--iterations does nothing with --controller adaptive-mimo"),
    (("--estimator", "window", "--forgetting", "0.5"),
     "--forgetting does nothing with --estimator window"),
    (("--controller", "full-rls", "--estimator", "window", "--forgetting", "0.5"),
     "--forgetting does nothing with --estimator window"),
    (("--constraint", "none", "--rate", "0.1,0.01"),
     "--rate does nothing with --constraint none"),
    (("--controller", "pi", "--constraint", "none", "--rate", "1,0.1"),
     "--rate does nothing with --constraint none"),
    (("--noiseless", "--seed", "4"), "--seed does nothing with --noiseless"),
    (("--all", "--paper-set", "--seeds", "1", "--controllers", "pi", "--scenarios", "none",
      "--plants", "general"), "--plants does nothing with --paper-set"),
    (("--all", *SMALL, "--controllers", "pi,adaptive-mimo", "--t-filter", "0.5"),
     "--t-filter does nothing with --controllers pi,adaptive-mimo"),
    (("--all", *SMALL, "--controllers", "fixed,pi", "--estimator", "rls"),
     "--estimator does nothing with --controllers fixed,pi"),
])
def test_options_no_controller_reads_are_refused(args, frag):
    assert_user_error(run("control", *args), frag)


def test_with_all_the_controllers_run_decide():
    """Every setting is read by one of the controllers run: nothing is refused."""
    res = run("control", "--all", *SMALL, "--controllers", "fixed,adaptive-mimo",
              "--t-filter", "0.5", "--loop-cost", "all", "--estimator", "rls",
              "--format", "json")
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["settings"]["t_filter"] == 0.5


def test_the_settings_kept_are_used():
    """--t-filter moves fixed, --loop-cost moves adaptive-decoupling (not decorative)."""
    def metrics(*args):
        res = run("control", "--format", "json", "--scenario", "gas-step", *args)
        assert res.exit_code == 0, res.output
        return json.loads(res.stdout)["metrics"]

    assert metrics("--controller", "fixed") != metrics("--controller", "fixed",
                                                       "--t-filter", "0.3")
    assert metrics() != metrics("--loop-cost", "all")


def test_library_refuses_a_rate_limit_that_would_not_be_imposed():
    with pytest.raises(ControlError, match="not imposed with constraint mode 'none'"):
        Constraints(LO, HI, np.array([1.0, 0.1]), "none")


# ---------------------------------------------------------------- 13, 14: constraint none
HARD = MODELS.prior()[0].intercept + np.array([6.0, 40.0])      # needs more than 135 A


@functools.cache
def _hard(controller, constraint):
    """The run toward :data:`HARD` (made once: two tests read the pi runs, none mutates)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")       # "outside the permitted range" (a priori)
        return control_run("general", "none", controller, paper=PAPER, process=PAPER.process,
                           models=MODELS,
                           setpoint=HARD, noise=False,
                           settings=Settings(constraint=constraint))


def test_pi_without_constraint_follows_the_unclipped_simc_law():
    """u(k) = u(k-1) + Kc (e(k) - e(k-1)) + Kc T / tau_I e(k), e = r - y of the paired
    output (i -> h, l -> b), Kc = tau / (2 K theta), tau_I = min(tau, 8 theta), written out
    here; the current leaves the permitted range, as nothing bounds it."""
    r = _hard("pi", "none")
    fir, _ = MODELS.prior()
    step = fir.step_responses(fir.kernels.shape[2] + 20)
    e = HARD[:, None] - r.outputs[:2]
    k0 = r.close
    want = np.empty_like(r.inputs)
    want[:, :k0] = r.inputs[:, :k0]
    for c in range(2):
        f = fit_fopdt(step[c, c], PAPER.period)
        kc = f.time_constant / (f.gain * 2 * f.delay)
        ti = min(f.time_constant, 8 * f.delay)
        assert PITuning.simc(f).gain == pytest.approx(kc)
        de = np.diff(e[c, k0 - 1:])
        de[0] = 0.0                                          # e(k0 - 1) is taken as e(k0)
        du = kc * de + kc * PAPER.period / ti * e[c, k0:]
        want[c, k0:] = r.inputs[c, k0 - 1] + np.cumsum(du)
    assert r.inputs == pytest.approx(want, rel=1e-9, abs=1e-9)
    assert r.inputs[0].max() > 136.0
    clipped = _hard("pi", "qp")
    assert clipped.inputs[0].max() <= 135.0 + 1e-9
    assert _hard("pi", "clip").inputs.tolist() == clipped.inputs.tolist()


@pytest.mark.parametrize("controller", ["pi", "adaptive-decoupling"])
def test_at_constraint_counts_only_imposed_constraints(controller):
    free, bounded = _hard(controller, "none"), _hard(controller, "qp")
    assert free.inputs[0].max() > 135.0 + 1e-6             # beyond the range, not bounded
    assert free.metrics["at_constraint"] == 0
    assert bounded.metrics["at_constraint"] > 50


# ---------------------------------------------------------------- 33. name the bad option
@pytest.mark.parametrize("args, frags", [
    (("--weights", "-1,1"), ("--weights", "-1.0")),
    (("--weights", "1,-0.5"), ("--weights", "-0.5")),
    (("--alpha", "1,0.5"), ("--alpha", "[0, 1)", "1.0")),
    (("--alpha", "0.5,-0.1"), ("--alpha", "-0.1")),
])
def test_bad_weight_or_alpha_names_the_option(args, frags):
    res = run("control", *args)
    assert_user_error(res, *frags)
    other = "--alpha" if args[0] == "--weights" else "--weights"
    assert other not in res.stderr


def test_iterations_beyond_the_bound_are_one_line():
    """--iterations above gtawid.control.predictive.MAX_ITERATIONS (1,000) is refused in
    one line (100,000 sweeps per sample once ran for minutes); the bound itself runs."""
    assert_user_error(run("control", "--iterations", "100000"), "iterations", "1..1000",
                      "100000")
    assert run("control", "--iterations", "1000", "--noiseless").exit_code == 0


@pytest.mark.parametrize("fmt", ["text", "json"])
def test_all_says_what_it_wrote(tmp_path, fmt):
    """control --all -o F prints "wrote F" as every writer does (it printed nothing)."""
    out = tmp_path / f"t.{fmt}"
    res = run("control", "--all", *SMALL, "--controllers", "pi", "--format", fmt,
              "--out", out)
    assert res.exit_code == 0, res.output
    assert f"wrote {out}" in res.stderr and out.read_text().strip()


# ---------------------------------------------------------------- 34. outputs checked first
@pytest.fixture
def no_table(monkeypatch):
    """The table must not be run: the command has to fail before it."""
    import gtawid.control.study as study

    def fail(**kw):
        raise AssertionError("the table was run before the outputs were checked")

    monkeypatch.setattr(study, "control_table", fail)


@pytest.mark.parametrize("fmt", ["text", "json"])
def test_all_existing_out_is_refused_before_the_table(tmp_path, no_table, fmt):
    out = tmp_path / "exist.json"
    out.write_text("keep")
    res = run("control", "--all", *SMALL, "--controllers", "pi", "--format", fmt,
              "--out", out)
    assert_user_error(res, str(out), "--force")
    assert out.read_text() == "keep"


def test_all_plot_checks_every_figure_before_writing_any(tmp_path, no_table):
    figs = tmp_path / "figs"
    figs.mkdir()
    (figs / "scenario_gas-step.png").write_text("keep")
    res = run("control", "--all", "--plants", "individual:1", "--scenarios", "none,gas-step",
              "--seeds", "1", "--controllers", "pi", "--plot", figs)
    assert_user_error(res, "scenario_gas-step.png", "--force")
    assert sorted(p.name for p in figs.iterdir()) == ["scenario_gas-step.png"]


def test_one_run_checks_the_figure_before_writing_the_run(tmp_path):
    figs = tmp_path / "figs"
    figs.mkdir()
    (figs / "run.png").write_text("keep")
    res = run("control", "--out", tmp_path / "run.h5", "--plot", figs)
    assert_user_error(res, "run.png", "--force")
    assert not (tmp_path / "run.h5").exists()


# ---------------------------------------------------------------- bb on physics
def test_a_physics_run_reports_the_bb_metrics_numpy_computes(tmp_path):
    """``control --plant physics`` (heights objective) reports bb_rms_mm, bb_within and
    bb_full against experiments/penetration.toml's target (6 mm = 120 pixel_x at 0.05
    mm/pixel_x), band (+-10 %) and start (20 s), in the JSON and in run.h5; the oracle
    recomputes them with numpy from the bb row of the run's outputs."""
    from gtawid.io.series import read_series

    out = tmp_path / "run.h5"
    r = run("control", "--plant", "physics", "--controller", "fixed", "--seed", "1",
            "--format", "json", "--out", out)
    assert r.exit_code == 0, r.output
    metrics = json.loads(r.stdout)["metrics"]
    g = read_series(out, "gtawid.control/1").groups["run"]
    t, y, close = g.data["t"], g.data["outputs"], int(g.attrs["close"])
    names, stored = list(g.attrs["outputs"]), g.attrs["metrics"]
    bb = y[names.index("back_width")]
    first = max(close, int(np.argmax(t >= 20.0)))
    bb = bb[first:][np.isfinite(bb[first:])]
    target = 6.0 / 0.05
    want = {"bb_rms_mm": np.sqrt(np.mean((bb - target) ** 2)) * 0.05,
            "bb_within": np.mean(np.abs(bb - target) <= 0.1 * target),
            "bb_full": np.mean(bb > 0)}
    for k, v in want.items():
        assert metrics[k] == pytest.approx(v, rel=1e-12), k
        assert stored[k] == pytest.approx(v, rel=1e-12), k
    assert {"bb_mean", "bb_std", "rms_h", "rms_b"} <= set(metrics)      # kept
    assert 0 < metrics["bb_within"] < 1 and metrics["bb_rms_mm"] > 0     # not degenerate
