"""``gtawid export``: write the experiments of a store as CSV files."""

from __future__ import annotations

import click

from gtawid.cli import experiment_names, library_errors, main, status


@main.command()
@click.argument("store", type=click.Path(dir_okay=False))
@click.argument("directory", type=click.Path(file_okay=False))
@click.option("--experiments", default=None, show_default=True, metavar="A,B,...",
              help="Comma-separated experiment names. Default: all, in store order.")
@click.option("--force", is_flag=True, default=False, show_default=True,
              help="Overwrite existing CSV files.")
def export(store: str, directory: str, experiments: str | None, force: bool) -> None:
    """Write DIRECTORY/<name>.csv for each experiment of STORE (the format `load` reads).

    Times and inputs are written with full precision; missing outputs as empty cells,
    so `gtawid load` of the files gives back the same data. Nothing is written when a
    name is unknown or a file exists without --force.
    """
    from gtawid.io.logs import export_store

    with library_errors():
        paths = export_store(store, directory, names=experiment_names(experiments),
                             force=force)
    for p in paths:
        status(f"wrote {p}")
