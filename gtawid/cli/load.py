"""``gtawid load``: import CSV logs into an HDF5 experiment store."""

from __future__ import annotations

import click

from gtawid import CSV_COLUMNS, defaults
from gtawid.cli import (CliError, library_errors, main, out_option, process_option,
                        store_write_options)


def _parse_columns(pairs: tuple[str, ...]) -> dict[str, str]:
    out = {}
    for pair in pairs:
        canon, sep, col = pair.partition("=")
        if not sep or not canon.strip() or not col.strip():
            raise CliError(f"--column must be CANONICAL=FILE_COLUMN (e.g. current=I_A), "
                           f"got {pair!r}")
        out[canon.strip()] = col.strip()
    return out


@main.command()
@click.argument("csv_files", nargs=-1, required=True, metavar="CSV...",
                type=click.Path(dir_okay=False))
@out_option("The HDF5 store to write", required=True, dir_okay=False)
@store_write_options
@process_option
@click.option("--strict", is_flag=True, default=False, show_default=True,
              help="Make inputs outside the process's permitted range (the paper's: "
                   "105-135 A, 1-5 mm) an error instead of a warning.")
@click.option("--column", "columns", multiple=True, metavar="NAME=COLUMN",
              help=f"File column for a canonical one (the paper's: {', '.join(CSV_COLUMNS)};"
                   f" with --process, t and its inputs and outputs); repeatable. Default: "
                   f"the canonical names.")
@click.option("--tolerance", type=float, default=defaults.LOAD_TOLERANCE, show_default=True,
              help="Allowed relative deviation of a sampling interval from the period.")
@click.option("--period", type=float, default=None, show_default=True,
              help="Sampling period in s. Default: the median interval of the t column; "
                   "without a t column, the process's period (samples one period apart "
                   "from t = 0).")
@click.option("--fill", type=click.Choice(defaults.FILLS), default=None, show_default=True,
              help="Fill missing rows instead of refusing the file: a row whose input "
                   "cells are empty (a dropped row) holds the inputs of the row before "
                   "it, and a gap in t of k whole periods gets its k - 1 rows, inputs "
                   "held, outputs not measured. Default: such a row is an error.")
@click.option("--min-samples", type=int, default=defaults.LOAD_MIN_SAMPLES, show_default=True,
              help="Fewest samples (rows) accepted per file.")
def load(csv_files: tuple[str, ...], out: str, force: bool, append: bool,
         lock_timeout: float, process_file: str | None, strict: bool,
         columns: tuple[str, ...], tolerance: float, period: float | None,
         fill: str | None, min_samples: int) -> None:
    """Import CSV logs (one experiment per file, named by the file stem) into a store.

    Each CSV has a header and the columns t (s, optional given the period) and the
    process's inputs and outputs; the paper's process: current (A), arc_length (mm),
    depression (pixel_y) and width (pixel_x). An empty or NaN output cell is a missing
    measurement; a dropped row (empty inputs) or a gap in t is an error unless --fill. Inputs are taken
    in deviation from the process's operating point, and the store records the process.
    All files are checked before anything is written.

    \b
      gtawid load w1.csv w2.csv --out store.h5
      gtawid load run.csv --out store.h5 --append --column current=I_A
      gtawid load s*.csv --out speed.h5 --process experiments/travel_speed.toml
      gtawid load gappy.csv --out store.h5 --fill hold
    """
    from gtawid import workflows

    mapping = _parse_columns(columns)
    with library_errors():
        exps = workflows.load(csv_files, out, process_file=process_file, force=force,
                              append=append, columns=mapping, period=period,
                              tolerance=tolerance, min_samples=min_samples, strict=strict,
                              fill=fill,
                              lock_timeout=lock_timeout).result
    for e in exps:
        filled = e.attrs.get("filled_rows")
        click.echo(f"{e.name}: {e.n} samples, period {e.period:g} s, "
                   f"{e.n_measured} measured" + (f", {filled} filled" if filled else "")
                   + f" -> {out}")
