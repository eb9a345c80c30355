"""``gtawid penetration``: does a controller hold the back-side width bb?
(``results/penetration.md``)"""

from __future__ import annotations

import sys

import click

from gtawid import defaults
from gtawid.cli import library_errors, main, status
from gtawid.cli.progress import progress_bar


@main.command("penetration")
@click.option("--out", "-o", type=click.Path(dir_okay=False), default=None,
              help="The Markdown report to write (results/penetration.md). Default: print it.")
@click.option("--plot", type=click.Path(file_okay=False), default=None,
              help="Directory for bb_<scenario>.png (bb along the seam, like panel (d) of "
                   "Figs. 13-19) and bb_model.json (for control --bb-model). Default: none.")
@click.option("--design", type=click.Path(dir_okay=False), default=None,
              show_default="experiments/penetration.toml",
              help="The study's design: bb target, bb model welds, scenarios, controllers, "
                   "seeds, tuning grids (format gtawid.penetration/1).")
@click.option("--full", is_flag=True, default=False,
              help="With the design's [full] overrides (more seeds, tuning scenarios and "
                   "grid points; minutes of CPU).")
@click.option("--seeds", type=int, default=None, show_default="the design's",
              help="Evaluation replicates per scenario and controller (>= 2).")
@click.option("--jobs", type=click.IntRange(min=1), default=defaults.STUDY_JOBS, show_default=True,
              help="Forked processes for the runs (the same results for any number).")
@click.option("--force", is_flag=True, default=False, help="Overwrite existing files.")
def penetration(out, plot, design, full, seeds, jobs, force) -> None:
    """Hold full penetration: identify bb = f(h, b) on physics welds (error on held-out
    welds), set h*, b* for the bb target, tune every controller by one grid procedure on
    training replicates, evaluate each (and the open loop with the a priori inputs) on
    the physics plant under every scenario, and compare pairs with Holm's correction.

    \b
    Metrics: bb RMS error (mm) against the target, share of the seam within +-10 % of it,
    share with full penetration, h and b RMS (pixel), share of samples at an input bound.
    Scenarios where every closed-loop controller sits at an input bound for more than
    10 % of the samples are reported out of reach. A progress bar of the runs (done,
    rate, time left) is drawn on standard error when it is a terminal (not with -q).

    \b
      gtawid penetration --out results/penetration.md --plot results/penetration --jobs 2
    """
    from gtawid import workflows

    with library_errors(), progress_bar("runs", ("closed-loop runs",)) as progress:
        done = workflows.penetration(out=out, plot=plot, design=design, full=full,
                                     seeds=seeds, jobs=jobs, force=force, progress=progress,
                                     command="gtawid " + " ".join(sys.argv[1:]))
    if out is None:
        click.echo(done.text)
    for f in done.files:
        status(f"wrote {f}")
