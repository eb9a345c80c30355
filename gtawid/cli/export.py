"""``gtawid export``: write the experiments of a store as CSV files."""

from __future__ import annotations

import click

from gtawid.cli import (CliError, either, experiment_names, experiments_option, library_errors,
                        main, out_option, status)


@main.command()
@click.argument("store", type=click.Path(dir_okay=False))
@click.argument("directory", required=False, type=click.Path(file_okay=False))
@out_option("Folder to write <name>.csv into (or give it as DIRECTORY)", file_okay=False,
            default="DIRECTORY; one of them is required (export prints nothing)")
@experiments_option()
@click.option("--force", is_flag=True, default=False, show_default=True,
              help="Overwrite existing CSV files.")
def export(store: str, directory: str | None, out: str | None, experiments: str | None,
           force: bool) -> None:
    """Write DIRECTORY/<name>.csv for each experiment of STORE (the format `load` reads).

    Times and inputs are written with full precision; missing outputs as empty cells,
    so `gtawid load` of the files gives back the same data. Nothing is written when a
    name is unknown or a file exists without --force.

    \b
      gtawid export store.h5 logs
      gtawid export store.h5 --out logs --experiments 1,4
    """
    from gtawid import workflows

    folder = either(out, directory, "--out", "DIRECTORY")
    if folder is None:
        raise CliError("export needs a folder to write into: DIRECTORY or --out")
    with library_errors():
        paths = workflows.export(store, folder, names=experiment_names(experiments),
                                 force=force)
    for p in paths:
        status(f"wrote {p}")
