"""``gtawid info``: what an experiment store holds."""

from __future__ import annotations

import click

from gtawid.cli import format_option, library_errors, main, print_table


@main.command()
@click.argument("store", type=click.Path(dir_okay=False))
@format_option()
def info(store: str, fmt: str) -> None:
    """List the experiments of STORE: one row per experiment.

    Columns: name, samples, period (s), measured (samples with every output measured),
    condition (key=value) and source (the CSV it came from, or "simulated").
    """
    from gtawid.io.store import store_info

    with library_errors():
        result = store_info(store)
    print_table(result.to_frame(), fmt, as_json=result.to_dict())
