"""``gtawid info``: what an experiment store holds."""

from __future__ import annotations

import click

from gtawid.cli import FORMATS, library_errors, main


@main.command()
@click.argument("store", type=click.Path(dir_okay=False))
@click.option("--format", "fmt", type=click.Choice(FORMATS), default="text",
              show_default=True, help="Table format.")
def info(store: str, fmt: str) -> None:
    """List the experiments of STORE: one row per experiment.

    Columns: name, samples, period (s), measured (samples with every output measured),
    condition (key=value) and source (the CSV it came from, or "simulated").
    """
    from gtawid.io.store import store_info
    from gtawid.report.tables import render

    with library_errors():
        result = store_info(store)
    click.echo(render(result.to_frame(), fmt), nl=False)
