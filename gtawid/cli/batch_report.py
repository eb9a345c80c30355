"""``gtawid batch-report``: the population of a batch, and the welds that stand out."""

from __future__ import annotations

import json

import click

from gtawid import defaults
from gtawid.cli import emit, library_errors, main, status


@main.command("batch-report")
@click.argument("models", type=click.Path(dir_okay=False))
@click.option("--out", "-o", type=click.Path(dir_okay=False), default=None,
              help="Report file to write. Default: standard output.")
@click.option("--format", "fmt", type=click.Choice(["md", "json"]), default="md",
              show_default=True, help="Report format.")
@click.option("--plot", "plot_dir", type=click.Path(file_okay=False), default=None,
              help="Directory for the histograms delays.png, orders.png, static_gains.png "
                   "and sigma.png (needs gtawid[plot]). Default: none.")
@click.option("--fence", type=float, default=defaults.BATCH_FENCE, show_default=True,
              help="Robust range [Q1 - k IQR, Q3 + k IQR]: a weld outside it stands out "
                   "(0 < k <= 1000).")
@click.option("--alpha", type=float, default=defaults.BATCH_ALPHA, show_default=True,
              help="Whiteness test level over the population (Ljung-Box p < alpha / welds).")
@click.option("--force", is_flag=True, help="Overwrite an existing --out file or figures.")
def batch_report(models: str, out: str | None, fmt: str, plot_dir: str | None,
                 fence: float, alpha: float, force: bool) -> None:
    """Distributions of delays, orders, static gains and sigma over the welds of MODELS
    (a batch results file from `gtawid fit STORE -o X.h5`, read one model at a time, or a
    models.json), and the welds that stand out, each with its reason.

    \b
      gtawid batch-report results.h5 --out report.md --plot figures
    """
    from gtawid import workflows

    with library_errors():
        rep = workflows.batch_report(models, fence=fence, alpha=alpha, out=out, force=force)
        text = (json.dumps(rep.to_dict(), indent=2, allow_nan=False) + "\n"
                if fmt == "json" else rep.markdown())
        figures = [] if plot_dir is None else rep.write_figures(plot_dir, force)
    emit(text, out, force)
    for f in figures:
        status(f"wrote {f}")
