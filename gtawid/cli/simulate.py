"""``gtawid simulate``: emulate the paper's six experiments into an HDF5 store."""

from __future__ import annotations

import click

from gtawid.cli import CliError, library_errors, main, store_write_options
from gtawid import workflows
from gtawid.sim.ma_plant import PLANTS, summary_frame
from gtawid.io.store import UNITS

PAPER = "experiments/paper1996.toml"


@main.command()
@click.option("--out", "-o", required=True, type=click.Path(dir_okay=False),
              help="The HDF5 store to write (required).")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Seed (int >= 0) of the noise and of the designed excitation.")
@click.option("--experiments", default="all", show_default=True, metavar="LIST",
              help="Comma-separated Table 1 experiments to emulate, e.g. 1,4.")
@click.option("--plant", type=click.Choice(PLANTS + ("physics",)), default="individual",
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
                   "condition's: argon_flow (l/min), gap (mm), heat_loss (1, 0 = none), "
                   "tip_angle (deg), arc_length_drift (mm). Default: none (the condition's).")
@click.option("--physics-params", type=click.Path(dir_okay=False), default=None,
              show_default="experiments/physics.toml",
              help="Physics plant: the constants file (format gtawid.physics/1).")
@click.option("--no-seam", "no_seam", is_flag=True, default=False, show_default=True,
              help="Leave out the seam variations of experiments 4 (argon flow) and 5 "
                   f"(heat transfer), assumed in {PAPER}.")
@click.option("--noiseless", is_flag=True, default=False, show_default=True,
              help="No output noise (default: white, with the Table 2 sigma in pixel).")
@click.option("--excitation", type=click.Path(dir_okay=False), default=None,
              show_default="designed: gtawid excite --seed SEED",
              help="Inputs (current A, arc length mm, absolute, period 0.5 s) from a store "
                   "(its experiment 'excitation', else the first) or a .csv with columns "
                   "t, current, arc_length (as gtawid excite --csv writes it).")
@store_write_options
def simulate(out: str, seed: int, experiments: str, plant: str, condition: str | None,
             disturbance: tuple[str, ...], physics_params: str | None, no_seam: bool,
             noiseless: bool, excitation: str | None, append: bool, force: bool) -> None:
    """Emulate the welds of Table 1 and write them to a store (Section 8.2).

    Each experiment's plant (its Table 2 model, or Eq. 8) is driven by one excitation;
    noise with the Table 2 sigma is added, and outputs are unmeasured until the laser
    stripe, 20 mm behind the torch, reaches the bead (t >= 10.5 s). Prints one line per
    experiment: condition, samples, measured samples and the output ranges.

    \b
      gtawid simulate --out store.h5
      gtawid simulate --out store.h5 --experiments 1,4 --noiseless --no-seam
      gtawid excite --csv design.csv && gtawid simulate --excitation design.csv --out s.h5
      gtawid simulate --plant physics --condition 1,3 --disturbance tip_angle=45 --out p.h5
    """
    names = None if experiments.strip() == "all" else experiments.split(",")
    with library_errors():
        if plant == "physics":
            conditions = names if condition is None else condition.split(",")
            done = workflows.simulate_physics(
                out, excitation=excitation, seed=seed, conditions=conditions,
                disturbances=_disturbances(disturbance), params=physics_params,
                noise=not noiseless, append=append, force=force)
        else:
            if condition is not None or disturbance or physics_params is not None:
                raise CliError("--condition, --disturbance and --physics-params need "
                               "--plant physics")
            done = workflows.simulate(out, excitation=excitation, seed=seed,
                                      experiments=names, plant=plant, seam=not no_seam,
                                      noise=not noiseless, append=append, force=force)
    exps, written = done.result, done.files[0]
    for row in summary_frame(exps).to_dict("records"):
        ranges = ", ".join(f"{o} {row[f'{o}_min']:.4g}..{row[f'{o}_max']:.4g} {UNITS[o]}"
                           for o in exps[0].output_names)
        click.echo(f"{row['experiment']}: {row['condition']}; {row['samples']} samples, "
                   f"{row['measured']} measured; {ranges} -> {written}")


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
