"""``gtawid control``: the closed loop of Section 8 (adaptive GPC with predictive decoupling)."""

from __future__ import annotations

import contextlib
import math
import sys

import click

from gtawid import defaults
from gtawid.cli import (CliError, given_by_name, library_errors, main, process_option,
                        refuse_unused, status)
from gtawid.cli.progress import progress_bar

CONTROLLERS = defaults.CONTROLLERS


def _numbers(value: str | None, name: str, cast=float) -> tuple | None:
    """Comma-separated numbers, one per input or output of the process (the library
    checks the count against the process)."""
    if value is None:
        return None
    try:
        out = tuple(cast(v) for v in value.split(","))
    except ValueError:
        raise CliError(f"{name} must be comma-separated numbers (one per input or "
                       f"output), got {value!r}") from None
    if not all(math.isfinite(v) for v in out):
        raise CliError(f"{name} must be comma-separated finite numbers, got {value!r}")
    return out


def _names(value: str | None, option: str) -> list[str] | None:
    """Comma-separated names; an empty list (``''``, ``','``) is refused."""
    if value is None:
        return None
    names = [v.strip() for v in value.split(",") if v.strip()]
    if not names:
        raise CliError(f"{option} names none: give comma-separated names, got {value!r}")
    return names


SETTING_OPTIONS = {"input_weight": "weights"}
"""The :class:`~gtawid.control.controllers.Settings` fields whose option parameter has
another name (the others have the field's)."""


@main.command("control")
@click.option("--plant", default=defaults.PLANT, show_default=True,
              help="The plant: individual:N (experiment N's model), general[:N] (the "
                   "general model, mean or experiment N's intercepts), physics[:N] (the "
                   "physics plant under welding condition N; the paper's process only) or "
                   "blend:A>B@T1-T2 (experiment A's model blended into B's between T1 and "
                   "T2 s).")
@click.option("--scenario", default="none", show_default=True, metavar="NAME",
              help="A scenario of experiments/scenarios.toml (listed above).")
@click.option("--controller", type=click.Choice(CONTROLLERS), default=defaults.CONTROLLER,
              show_default=True, metavar="NAME", help="A controller (listed above).")
@click.option("--models", type=click.Path(dir_okay=False), default=None,
              show_default="the paper's Table 2 and Eq. 8",
              help="models.json (gtawid fit) with the individual models and 'general'.")
@click.option("--out", "-o", type=click.Path(dir_okay=False), default=None,
              help="One run: the HDF5 series file to write (run.h5). With --all: the "
                   "report (Markdown with --format md). Default: none.")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Noise seed (int >= 0); replicate r draws from "
                   "SeedSequence(seed).spawn(r + 1)[r]. Not with --noiseless (it draws "
                   "only the noise).")
@click.option("--plot", type=click.Path(file_okay=False), default=None,
              help="Directory for the figures (run.png; with --all Figs. 10/11 and one "
                   "per scenario). Default: none.")
@click.option("--format", "fmt", type=click.Choice(["text", "md", "json"]), default="text",
              show_default=True, help="Output format of the printed results.")
@click.option("--all", "all_runs", is_flag=True, default=False,
              help="Every controller on every plant and scenario, --seeds replicates.")
@click.option("--paper-set", "paper_set", is_flag=True, default=False,
              help="With --all: the paper's comparison instead of every plant x scenario: "
                   "each individual plant without disturbance (Figs. 10-11), then every "
                   "scenario on --plant (Figs. 13-19).")
@click.option("--seeds", type=int, default=defaults.CONTROL_SEEDS, show_default=True,
              help="With --all: noise replicates per plant, scenario and controller.")
@click.option("--plants", default=None, metavar="LIST",
              help="With --all: comma-separated plants. Default: every individual "
                   "model, general, and physics when installed. Not with --paper-set "
                   "(its plants are fixed).")
@click.option("--scenarios", default=None, metavar="LIST",
              help="With --all: comma-separated scenarios. Default: all.")
@click.option("--controllers", default=None, metavar="LIST",
              help="With --all: comma-separated controllers. Default: all.")
@click.option("--setpoint", default=None, metavar="Y1,Y2,...",
              help="Setpoints, one per output of the process, in its units (the paper's: "
                   "h* in pixel_y, b* in pixel_x). Default: the general model at the "
                   "operating point. A setpoint more than 10 spans beyond the range the "
                   "general model reaches within the permitted inputs is refused.")
@click.option("--horizon", default=None, metavar="N2,...",
              help="Last costed step N2, one per output, samples. Default: longest lag "
                   "+ 5.")
@click.option("--first", default=None, metavar="N1,...",
              help="First costed step N1, one per output, samples. Default: smallest "
                   "delay + 1.")
@click.option("--control-horizon", type=int, default=defaults.CONTROL_HORIZON, show_default=True,
              help="Nu, moves per input.")
@click.option("--weights", default=None, metavar="W1,W2,...",
              help="Control weights lambda, one per input, per its unit squared (the "
                   "paper's: per A^2, per mm^2; outputs weighted by 1/sigma^2). Default: "
                   "0.02,2.0 for the paper's process; for another, 4.5 / r^2 per input, r "
                   "its half permitted range.")
@click.option("--alpha", default=None, metavar="ALPHA,...",
              help="Reference smoothing, one per output, 0 <= alpha < 1. Default: 0.7 "
                   "each.")
@click.option("--constraint", type=click.Choice(defaults.CONSTRAINT_MODES),
              default=defaults.CONTROL_CONSTRAINT,
              show_default=True,
              help="Permitted ranges of the process's inputs (the paper's: 105-135 A, 1-5 "
                   "mm) and --rate: exact QP, clipping, or none. pi clips for qp and "
                   "clip alike.")
@click.option("--rate", default=None, metavar="R1,R2,...",
              help="Rate limits |delta u| per sample, one per input, in its unit (the "
                   "paper's: A, mm). Default: none. Not with --constraint none.")
@click.option("--loop-cost", type=click.Choice(defaults.LOOP_COSTS),
              default=defaults.CONTROL_LOOP_COST,
              show_default=True,
              help="Decoupled loops (adaptive-decoupling, fixed, full-rls): cost the "
                   "paired output only, or every output (then the loops converge to the "
                   "MIMO optimum).")
@click.option("--iterations", type=int, default=defaults.CONTROL_ITERATIONS, show_default=True,
              help="Gauss-Seidel sweeps of the decoupled loops per sample "
                   "(adaptive-decoupling, fixed, full-rls).")
@click.option("--estimator", type=click.Choice(defaults.ESTIMATOR_KINDS),
              default=defaults.CONTROL_ESTIMATOR, show_default=True,
              help="On-line estimator of the adaptive controllers.")
@click.option("--forgetting", type=float, default=defaults.CONTROL_FORGETTING, show_default=True,
              help="Its forgetting factor, 0 < f <= 1. Not with --estimator window.")
@click.option("--t-filter", "t_filter", type=float, default=defaults.CONTROL_T_FILTER,
              show_default=True,
              help="fixed: c of the T-filter C = 1 - c q^-1 (smooths the DMC offset), "
                   "0 <= c < 1.")
@click.option("--jobs", type=int, default=defaults.STUDY_JOBS, show_default=True,
              help="With --all: processes for the (plant, scenario) cells (the same "
                   "result for any number).")
@click.option("--fault", "faults", multiple=True, metavar="NAME",
              help="A camera fault of experiments/scenarios.toml [faults] added to the "
                   "scenario (repeatable; with --all to every run): dropout (no "
                   "measurement 40-44 s), spike (one width 10 sigma off at 60 s), frozen "
                   "(the last frame repeated 30-35 s). The paper's process only. Default: "
                   "none.")
@click.option("--timing", is_flag=True, default=False,
              help="One run: record the controller's compute per sample in the --out "
                   "file (compute_seconds: wall clock and CPU, s; attribute timing). The "
                   "machine's, so the file's bytes then vary from run to run. Default: "
                   "off (the times are printed on standard error either way).")
@click.option("--noiseless", is_flag=True, default=False, help="No measurement noise.")
@click.option("--objective", type=click.Choice(defaults.OBJECTIVES),
              default=defaults.CONTROL_OBJECTIVE,
              show_default=True,
              help="One run: hold the setpoints h*, b* (the paper), or the back-side width "
                   "bb: h*, b* from the bb model for --bb-target, moved on line by an outer "
                   "loop until bb = f(h, b) estimated from the measured h, b meets it "
                   "(docs/penetration.md). The paper's process only.")
@click.option("--bb-target", type=float, default=None, metavar="MM",
              show_default="6 mm (experiments/penetration.toml)",
              help="With --objective back-width: the bb target, mm.")
@click.option("--bb-every", type=click.IntRange(min=0), default=0, show_default=True,
              help="With --objective back-width: samples between bb measurements that "
                   "correct the bb model's offset (0: the model only; the physics plant "
                   "measures bb).")
@click.option("--bb-model", type=click.Path(dir_okay=False), default=None,
              show_default="identified on physics welds (~10 s)",
              help="With --objective back-width: bb_model.json of gtawid penetration.")
@click.option("--force", is_flag=True, default=False, help="Overwrite existing files.")
@process_option
def control(plant, scenario, controller, models, out, seed, plot, fmt, all_runs, paper_set,
            seeds,
            plants, scenarios, controllers, setpoint, horizon, first, control_horizon,
            weights, alpha, constraint, rate, loop_cost, iterations, estimator, forgetting,
            t_filter, jobs, faults, timing, noiseless, objective, bb_target, bb_every,
            bb_model, force, process_file) -> None:
    """Closed-loop control of a process's outputs by its inputs: the paper's h and b by
    current and arc length (Section 8), or any square process (--process, or the
    --models file's).

    The a priori model is the general model; the plant an individual model, the general
    model or the physics plant, under a scenario of disturbances along the seam. Open
    loop until the first measurement (the process's dead_time; the paper's 10.5 s), then
    the controller. Prints the metrics (and, on standard error, the controller's compute
    per sample: first closed-loop sample, median, p99, max, in ms and % of the period);
    --all prints the table of every controller on every plant and scenario. Another
    process (square: as many inputs as outputs) runs the MA plants individual:N and
    general[:N] of its --models under scenario none only: the physics plant and the
    scenarios are the paper's weld. Metrics are named by the process's symbols and
    inputs (rms_<symbol>, iae_<symbol>, t10_<symbol>, tv_<input>).

    \b
    Controllers (--controller):
      adaptive-decoupling  GPC (= DMC on the MA model) on the real-time model
                           h = b10 + lambda1 h', b = b20 + lambda2 b', adapted on
                           line, with predictive decoupling (the paper's scheme)
      adaptive-mimo        the same with full MIMO GPC
      fixed                GPC on the fixed general model (DMC offset, T-filter)
      full-rls             GPC with every model parameter adapted by RLS
      pi                   a SIMC-tuned decentralized PI pair
    Scenarios (--scenario): none, gas-step, gap-ramp, heat-transfer,
      arc-drift-gas-step, tip-angle.

    \b
      gtawid control --plant individual:3 --scenario gas-step --out run.h5 --plot figs
      gtawid control --all --seeds 10 --format md --out results/control.md
      gtawid control --plant physics --fault spike --fault dropout --out run.h5

    With --all a progress bar (runs done, rate, time left) is drawn on standard error
    when it is a terminal, unless -q.
    """
    from gtawid import workflows

    with library_errors():
        if not all_runs:
            refuse_unused({k: "without --all (one run)" for k in
                           ("paper_set", "seeds", "plants", "scenarios", "controllers",
                            "jobs")})
            if out is None:
                refuse_unused({"timing": "without --out (it records the times in run.h5)"})
        if all_runs or objective == "heights":
            why = ("with --all (the table holds h*, b*; gtawid penetration runs the "
                   "back-width study)" if all_runs else "without --objective back-width")
            refuse_unused({k: why for k in ("bb_target", "bb_every", "bb_model")}
                          | ({"objective": why} if all_runs else {}))
        if all_runs:
            refuse_unused({"scenario": "with --all (--scenarios selects)",
                           "controller": "with --all (--controllers selects)",
                           "setpoint": "with --all (every run holds the default setpoints)",
                           "noiseless": "with --all (every replicate draws its noise)",
                           "timing": "with --all (the tables leave the machine's times out)",
                           **({"plants": "with --paper-set (its cells: every individual "
                                         "plant, then --plant under --scenarios)"}
                              if paper_set else
                              {"plant": "with --all but without --paper-set (--plants "
                                        "selects)"})})
        given = given_by_name({v: k for k, v in SETTING_OPTIONS.items()})  # -> field
        plant_list, scenario_list, controller_list = (
            _names(plants, "--plants"), _names(scenarios, "--scenarios"),
            _names(controllers, "--controllers"))
        settings = dict(
            first=_numbers(first, "--first", int), horizon=_numbers(horizon, "--horizon", int),
            control_horizon=control_horizon, input_weight=_numbers(weights, "--weights"),
            alpha=_numbers(alpha, "--alpha"), constraint=constraint,
            rate=_numbers(rate, "--rate"), iterations=iterations, loop_cost=loop_cost,
            estimator=estimator, forgetting=forgetting, t_filter=t_filter)
        with (progress_bar("runs", ("closed-loop runs",)) if all_runs
              else contextlib.nullcontext()) as progress:
            done = workflows.run_control(
                fmt=fmt, given=given, settings=settings, plant=plant, scenario=scenario,
                controller=controller, models=models, out=out, seed=seed, plot=plot,
                setpoint=_numbers(setpoint, "--setpoint"), noise=not noiseless,
                all_runs=all_runs, plants=plant_list, scenarios=scenario_list,
                controllers=controller_list, seeds=seeds, jobs=jobs, paper_set=paper_set,
                command="gtawid " + " ".join(sys.argv[1:]) if all_runs else "",
                force=force, process_file=process_file, objective=objective,
                bb_target=bb_target, bb_every=bb_every, bb_model=bb_model, faults=faults,
                timing=timing, progress=progress)
    for f in done.files:
        status(f"wrote {f}")
    if not all_runs:
        _run_status(done.result, fmt)
    if done.text is not None:
        click.echo(done.text, nl=False)


def _run_status(run, fmt: str) -> None:
    """The status lines of one run on standard error: the controller's compute per sample
    and (not with ``json``) where the loop closed."""
    tm = run.timing()          # the machine's, so on stderr: stdout stays reproducible
    if tm:
        status(f"controller compute per sample: first closed-loop sample "
               f"{1e3 * tm['first_s']:.3g} ms, median {1e3 * tm['median_s']:.3g} ms, p99 "
               f"{1e3 * tm['p99_s']:.3g} ms ({100 * tm['p99_period']:.2g} % of the "
               f"{run.t[1] - run.t[0]:g} s period), max {1e3 * tm['max_s']:.3g} ms; CPU "
               f"p99 {1e3 * tm['cpu_p99_s']:.3g} ms")
    if fmt != "json":
        status(f"{run.attrs['controller']} on {run.attrs['plant']}, scenario "
               f"{run.attrs['scenario']['name']}, seed {run.attrs['seed']}: loop closed "
               f"at t = {run.t[min(run.close, run.t.size - 1)]:g} s")
