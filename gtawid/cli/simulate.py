"""``gtawid simulate``: emulate the paper's six experiments, or welds of any process on a
true model, into an HDF5 store."""

from __future__ import annotations

import click

from gtawid import defaults
from gtawid.cli import (PAPER, CliError, experiment_names, experiments_option,
                        library_errors, main, out_option, process_option, refuse_unused,
                        store_write_options)



@main.command()
@out_option("The HDF5 store to write", required=True, dir_okay=False)
@click.option("--seed", type=int, default=0, show_default=True,
              help="Seed (int >= 0) of the noise and of the designed excitation; refused "
                   "with --excitation and --noiseless, where it does nothing (but with "
                   "--plant physics: the store records it, and gtawid physics draws its "
                   "held-out welds from it).")
@experiments_option("Comma-separated Table 1 experiments to emulate, e.g. 1,4")
@click.option("--plant", type=click.Choice(defaults.PLANTS + ("physics",)), default=defaults.SIMULATE_PLANT,
              show_default=True,
              help="Each experiment's Table 2 model, the general model (Eq. 8) with its "
                   "Table 2 intercepts, or the physics plant (a moving arc on a 3 mm "
                   "plate, adding the output back_width in pixel_x).")
@click.option("--condition", default=None, metavar="LIST",
              help="Physics plant: comma-separated Table 1 conditions to weld (their gap, "
                   "argon flow, heat transfer, tip angle as physics). Default: "
                   "--experiments.")
@click.option("--disturbance", "disturbance", multiple=True, metavar="NAME=VALUE",
              help="Physics plant, repeatable: a constant disturbance replacing the "
                   "condition's: argon_flow (l/min), gap (mm), heat_loss (the extra share of "
                   "the net power to the fixture, 1; 0 = normal), tip_angle (deg), "
                   "arc_length_drift (mm). Default: none (the condition's).")
@click.option("--physics-params", type=click.Path(dir_okay=False), default=None,
              show_default="experiments/physics.toml",
              help="Physics plant: the constants file (format gtawid.physics/1).")
@click.option("--no-seam", "no_seam", is_flag=True, default=False, show_default=True,
              help="Leave out the seam variations of experiments 4 (argon flow) and 5 "
                   f"(heat transfer), assumed in {PAPER} (the Table 2 plants; with "
                   "--plant physics, --disturbance replaces a condition's).")
@click.option("--noiseless", is_flag=True, default=False, show_default=True,
              help="No output noise (default: white, with the Table 2 sigma in pixel; "
                   "with --models each output's sigma, its unit).")
@click.option("--excitation", type=click.Path(dir_okay=False), default=None,
              show_default="designed: gtawid excite --seed SEED; with --models one "
                           "design per weld",
              help="Inputs of every weld, absolute, at the process's period (the paper's: "
                   "current A, arc length mm, 0.5 s) from a store (its experiment "
                   "'excitation', else the first) or a .csv with columns t and the inputs "
                   "(as gtawid excite [--process FILE] --csv writes it).")
@click.option("--strict", is_flag=True, default=False, show_default=True,
              help="Make --excitation outside the permitted range (the paper's, A and "
                   f"mm, {PAPER}; with --models the process's) an error instead of a "
                   "warning (a designed excitation is inside).")
@process_option
@click.option("--models", "model_file", type=click.Path(dir_okay=False), default=None,
              metavar="TRUTH.json",
              help="Weld the process (--process, else the one the file records) on a true "
                   "model: a models.json (gtawid.models/1) in the process's channels, each "
                   "output's sigma the noise. Default: none (the paper's Table 1 plants).")
@click.option("--model", "truth_model", default=None, metavar="NAME",
              show_default="general, else the file's only model",
              help="With --models: the model of the file to weld on.")
@click.option("--welds", type=int, default=None, metavar="N", show_default="6",
              help="With --models: how many welds, named 1..N; with --append (no "
                   "--force) numbered on after the store's largest integer name (1..6 "
                   "there: 7..12). Weld k's design (the process's [process.excitation] "
                   "defaults, unless --excitation gives the inputs of all) and noise are "
                   "drawn from --seed and k.")
@store_write_options
def simulate(out: str, seed: int, experiments: str | None, plant: str,
             condition: str | None, disturbance: tuple[str, ...],
             physics_params: str | None, no_seam: bool, noiseless: bool,
             excitation: str | None, strict: bool, process_file: str | None,
             model_file: str | None, truth_model: str | None, welds: int | None,
             append: bool, force: bool, lock_timeout: float) -> None:
    """Emulate the welds of Table 1, or of any process on a true model, into a store.

    The paper's (Section 8.2): each experiment's plant (its Table 2 model, or Eq. 8) is
    driven by one excitation; noise with the Table 2 sigma is added, and outputs are
    unmeasured until the laser stripe, 20 mm behind the torch, reaches the bead
    (t >= 10.5 s). With --models: --welds welds of the process on the true model, its
    sigma the noise, outputs unmeasured before the process's dead_time; the store records
    the process. Prints one line per weld: condition, samples, measured samples and the
    output ranges.

    \b
      gtawid simulate --out store.h5
      gtawid simulate --out store.h5 --experiments 1,4 --noiseless --no-seam
      gtawid excite --csv design.csv && gtawid simulate --excitation design.csv --out s.h5
      gtawid simulate --plant physics --condition 1,3 --disturbance tip_angle=45 --out p.h5
      gtawid simulate --process experiments/travel_speed.toml \\
        --models experiments/travel_speed_truth.json --out welds3.h5
    """
    from gtawid import workflows

    names = experiment_names(experiments)
    if excitation is None:
        refuse_unused({"strict": "without --excitation (a designed excitation stays "
                                 "inside the permitted range)"})
    elif noiseless and plant != "physics":
        refuse_unused({"seed": "with --excitation and --noiseless (it seeds the designed "
                               "excitation and the noise)"})
    with library_errors():
        if model_file is not None:
            refuse_unused({k: "with --models: it is an option of the paper's plants "
                              "(welds on a true model; use --welds)" for k in PAPER_OPTIONS})
            conditions = None
        elif plant == "physics":
            if process_file is not None or truth_model is not None or welds is not None:
                raise CliError("--process, --model and --welds need --models, not "
                               "--plant physics")
            refuse_unused({"no_seam": "with --plant physics (its conditions 4 and 5 "
                                      "vary along the seam as Table 1 says; --disturbance "
                                      "argon_flow=... or heat_loss=0 replaces them)"})
            if condition is not None and experiments is not None:
                raise CliError("--experiments and --condition both name the welds of "
                               "--plant physics: give --condition alone")
            conditions = names if condition is None else experiment_names(condition,
                                                                           "--condition")
        else:
            if condition is not None or disturbance or physics_params is not None:
                raise CliError("--condition, --disturbance and --physics-params need "
                               "--plant physics")
            conditions = None
        done = workflows.run_simulate(
            out, plant=plant, model=model_file, excitation=excitation, seed=seed,
            noise=not noiseless, append=append, force=force, strict=strict,
            lock_timeout=lock_timeout, process_file=process_file, truth_model=truth_model,
            welds=welds, experiments=names, seam=not no_seam, conditions=conditions,
            disturbances=_disturbances(disturbance), params=physics_params,
            conditions_from="--experiments" if condition is None else "--condition")
    for line in done.notes:
        click.echo(line)


def _disturbances(items: tuple[str, ...]) -> dict[str, float]:
    """``NAME=VALUE`` pairs of ``--disturbance`` (names are checked by the plant)."""
    out: dict[str, float] = {}
    for item in items:
        name, eq, value = item.partition("=")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            eq = ""
        if not eq:
            raise CliError(f"--disturbance must be NAME=VALUE with a number, got {item!r}")
    return out


PAPER_OPTIONS = ("experiments", "plant", "condition", "disturbance", "physics_params",
                 "no_seam")
"""Options of the paper's plants, which a true-model simulation (--models) has not."""
