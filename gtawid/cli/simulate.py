"""``gtawid simulate``: emulate the paper's six experiments into an HDF5 store."""

from __future__ import annotations

import click

from gtawid.cli import library_errors, main, store_write_options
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
@click.option("--plant", type=click.Choice(PLANTS), default="individual", show_default=True,
              help="Each experiment's Table 2 model, or the general model (Eq. 8) with "
                   "its Table 2 intercepts.")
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
@click.option("--strict", is_flag=True, default=False, show_default=True,
              help="Make excitation outside the paper's permitted range (A, mm; "
                   f"{PAPER}) an error instead of a warning.")
@store_write_options
def simulate(out: str, seed: int, experiments: str, plant: str, no_seam: bool,
             noiseless: bool, excitation: str | None, strict: bool, append: bool,
             force: bool, lock_timeout: float) -> None:
    """Emulate the welds of Table 1 and write them to a store (Section 8.2).

    Each experiment's plant (its Table 2 model, or Eq. 8) is driven by one excitation;
    noise with the Table 2 sigma is added, and outputs are unmeasured until the laser
    stripe, 20 mm behind the torch, reaches the bead (t >= 10.5 s). Prints one line per
    experiment: condition, samples, measured samples and the output ranges.

    \b
      gtawid simulate --out store.h5
      gtawid simulate --out store.h5 --experiments 1,4 --noiseless --no-seam
      gtawid excite --csv design.csv && gtawid simulate --excitation design.csv --out s.h5
    """
    names = None if experiments.strip() == "all" else experiments.split(",")
    with library_errors():
        done = workflows.simulate(out, excitation=excitation, seed=seed, experiments=names,
                                  plant=plant, seam=not no_seam, noise=not noiseless,
                                  append=append, force=force, strict=strict,
                                  lock_timeout=lock_timeout)
    exps, written = done.result, done.files[0]
    for row in summary_frame(exps).to_dict("records"):
        ranges = ", ".join(f"{o} {row[f'{o}_min']:.4g}..{row[f'{o}_max']:.4g} {UNITS[o]}"
                           for o in exps[0].output_names)
        click.echo(f"{row['experiment']}: {row['condition']}; {row['samples']} samples, "
                   f"{row['measured']} measured; {ranges} -> {written}")
