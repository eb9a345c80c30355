"""``gtawid physics``: the physics plant's welds and their fitted models beside the paper."""

from __future__ import annotations

import json

import click

from gtawid import defaults
from gtawid.cli import library_errors, main, status
from gtawid.cli.progress import progress_bar


@main.command("physics")
@click.argument("store", type=click.Path(dir_okay=False))
@click.option("--models", required=True, type=click.Path(dir_okay=False),
              help="models.json fitted on STORE (gtawid fit STORE --out models.json).")
@click.option("--out", "-o", type=click.Path(dir_okay=False), default=None,
              help="Markdown report to write. Default: none (print only).")
@click.option("--plot", type=click.Path(dir_okay=False), default=None,
              help="Also draw the pool outline and the step responses here (png, pdf, "
                   "svg; needs matplotlib). Default: none.")
@click.option("--physics-params", type=click.Path(dir_okay=False), default=None,
              show_default="experiments/physics.toml",
              help="The plant's constants file (format gtawid.physics/1), as simulated.")
@click.option("--format", "fmt", type=click.Choice(["md", "json"]), default="md",
              show_default=True, help="How the results are printed on stdout.")
@click.option("--seeds", type=click.IntRange(min=1), default=defaults.PHYSICS_SEEDS,
              show_default=True,
              metavar="K",
              help="How many seeds (a count, not a seed) the Table 2 check is repeated "
                   "on: the store's seed S (with MODELS) and S+1 .. S+K-1, each seed's "
                   "welds (the store's conditions) simulated and fitted afresh as `gtawid "
                   "fit --top 3` (about 2 s of CPU per seed). 1: the store's seed "
                   "alone, no section \"Across seeds\".")
@click.option("--jobs", type=click.IntRange(min=1), default=defaults.STUDY_JOBS, show_default=True,
              metavar="N",
              help="Forked processes for those seeds (the same results for any number).")
@click.option("--force", is_flag=True,
              help="Overwrite existing --out and --plot files.")
def physics(store: str, models: str, out: str | None, plot: str | None,
            physics_params: str | None, fmt: str, seeds: int, jobs: int,
            force: bool) -> None:
    """Physics-plant welds beside the paper: steady state against the calibration targets,
    the fitted MA models against Table 2 (gains in its ranges with the general model's
    signs, delays in its ranges +- 2 samples) and on held-out welds, bb from (h, b), and the
    gains and delays fitted before and after each scenario's disturbance.

    STORE holds welds of `gtawid simulate --plant physics`; held-out welds repeat each
    condition with the excitation and noise of the store's seed + 1; the disturbance
    welds (condition 1 before and after each scenario of experiments/scenarios.toml) take
    those of seed + 2 (28 welds in all, each about 1.5 s on an idle core, plus their fits).
    With --seeds K > 1 the Table 2 check is repeated on the seeds after the store's (the
    section "Across seeds", its count the first finding) beside Table 2 against itself
    (each of its six rows against the other five's ranges); a progress bar of the seeds is
    drawn on standard error when it is a terminal (not with -q).

    \b
      gtawid simulate --plant physics --out p.h5
      gtawid fit p.h5 --out pm.json
      gtawid physics p.h5 --models pm.json --out physics.md
    """
    from gtawid import workflows

    with library_errors(), progress_bar("seeds", ("seeds refitted",)) as progress:
        done = workflows.physics_study(store, models, out=out, plot=plot,
                                       params=physics_params, force=force, seeds=seeds,
                                       jobs=jobs, progress=progress)
    text = (done.result.to_markdown() if fmt == "md"
            else json.dumps(done.result.to_dict(), indent=1, default=float))
    click.echo(text)
    for f in done.files:
        status(f"wrote {f}")
