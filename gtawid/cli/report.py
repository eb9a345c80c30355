"""``gtawid report``: Table 2 and Eq. 8 reproduced beside the paper's printed values."""

from __future__ import annotations

import click

from gtawid.cli import experiment_names, library_errors, main
from gtawid import workflows


@main.command()
@click.argument("models", type=click.Path(dir_okay=False))
@click.option("--out-dir", type=click.Path(file_okay=False), default=None,
              help="Write table2_<output>.csv/.md/.tex and reproduction.md here. Default: none "
                   "(print only).")
@click.option("--model", "model_names", default=None, metavar="A,B,...",
              help="Only these models of MODELS (of a batch results file, only these are "
                   "read). Default: all.")
@click.option("--force", is_flag=True, help="Overwrite existing files in --out-dir.")
def report(models: str, out_dir: str | None, model_names: str | None, force: bool) -> None:
    """Set the fitted models of MODELS (models.json) beside Table 2 and Eq. 8.

    Experiments must be named 1..6 as in Table 1 (as `gtawid simulate` names them).
    Units: static gains phi in pixel/A and pixel/mm, b0 and sigma in pixel.
    """
    with library_errors():
        done = workflows.report(models, out_dir, force,
                                names=experiment_names(model_names, "--model"))
    click.echo(done.result.to_markdown(), nl=False)
    for p in done.files:
        click.echo(f"wrote {p}", err=True)
