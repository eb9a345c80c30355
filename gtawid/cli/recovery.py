"""``gtawid recovery``: how often each criterion recovers the true structures."""

from __future__ import annotations

import click

from gtawid import defaults
from gtawid.cli import (format_option, grid_options, library_errors, main,
                        out_option, print_table, status, to_json)


@main.command()
@click.option("--seeds", type=click.IntRange(1), default=defaults.RECOVERY_SEEDS, show_default=True,
              help="Number of seeds (0..N-1); each draws its own excitation and noise.")
@grid_options(from_process=False)
@click.option("--intervals/--no-intervals", default=True, show_default=True,
              help="Also measure the 95 % gain intervals after BIC's choice (coverage, "
                   "width, RMSE per method and channel type).")
@out_option("Write the Markdown report here", dir_okay=False)
@format_option()
@click.option("--force", is_flag=True, help="Overwrite an existing --out file.")
def recovery(seeds: int, max_delay: int, max_order: int, alpha: float, intervals: bool,
             out: str | None, fmt: str, force: bool) -> None:
    """Simulate the six Table 2 models over SEEDS seeds and score every criterion.

    Reports, per excitation kind (gbn, the default; multilevel, the paper's) and per
    criterion (bic, aic, ftest, and the naive one-lag-at-a-time F-test for reference), the share of channels whose delay and
    order are recovered exactly, the share of exact delays, and the static gain error
    against least squares on the true structure. With --intervals (default) it also
    measures every gain interval method after BIC's choice: coverage of the true gain
    (with its Monte-Carlo SE), mean width and RMSE, per channel type and excitation.

    Printed: the criteria table, a line "best: CRITERION" and the intervals table (text,
    md, latex); one object with keys criteria, best, intervals, seeds, grid (json); the
    criteria table alone, best on standard error (csv, with --no-intervals only: one CSV
    holds one table).
    """
    from gtawid import workflows
    with library_errors():
        res = workflows.recovery(seeds=seeds, max_delay=max_delay, max_order=max_order,
                                 alpha=alpha, intervals=intervals, out=out,
                                 force=force, fmt=fmt).result
    if fmt == "json":
        click.echo(to_json(res.to_dict()), nl=False)
    else:
        print_table(res.to_frame(), fmt)
        if fmt == "csv":
            status(f"best: {res.best()}")
        else:
            click.echo(f"best: {res.best()}")
        if res.intervals is not None:
            print_table(res.intervals.overall(), fmt)
    if out:
        status(f"wrote {out}")
