"""``gtawid report``: Table 2 and Eq. 8 reproduced beside the paper's printed values."""

from __future__ import annotations

import click

from gtawid.cli import (either, experiment_names, hidden_alias, library_errors, main,
                        out_option, process_option, status)


@main.command()
@click.argument("models", type=click.Path(dir_okay=False))
@out_option("Folder to write table2_<output>.csv/.md/.tex and reproduction.md into",
            file_okay=False)
@hidden_alias("--out-dir", "--out")
@click.option("--model", "model_names", default=None, metavar="A,B,...",
              help="Only these models of MODELS (of a batch results file, only these are "
                   "read). Default: all.")
@process_option
@click.option("--force", is_flag=True, help="Overwrite existing files in the --out folder.")
def report(models: str, out: str | None, out_dir_alias: str | None, model_names: str | None,
           process_file: str | None, force: bool) -> None:
    """Set the fitted models of MODELS (models.json) beside Table 2 and Eq. 8.

    Prints reproduction.md (Markdown); with --out also writes the tables. Experiments
    must be named 1..6 as in Table 1 (as `gtawid simulate` names them). Units: static
    gains phi in pixel/A and pixel/mm, b0 and sigma in pixel. The comparison is the
    paper's: models of another process are refused (use rga, analyze, batch-report).

    \b
      gtawid report models.json
      gtawid report models.json --out results
    """
    from gtawid import workflows

    out = either(out, out_dir_alias, "--out", "--out-dir")
    with library_errors():
        done = workflows.report(models, out, force,
                                names=experiment_names(model_names, "--model"),
                                process_file=process_file)
    click.echo(done.result.to_markdown(), nl=False)
    for p in done.files:
        status(f"wrote {p}")
