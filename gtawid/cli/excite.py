"""``gtawid excite``: design the input sequences of an identification weld (Fig. 5)."""

from __future__ import annotations

import click

from gtawid import defaults
from gtawid.cli import (library_errors, lock_timeout_option, main, print_table,
                        process_option, refuse_unused, status)

KINDS = defaults.EXCITATION_KINDS


def _default(value: str) -> str:
    """How the help states a default taken from the process's ``[process.excitation]``."""
    return f"the process's, else {value}"


@main.command()
@process_option
@click.option("--kind", type=click.Choice(KINDS), default=None, show_default=_default("gbn"),
              help="Sequence: random multilevel steps, PRBS (m-sequence) or GBN.")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Seed of the random draws (int >= 0).")
@click.option("--samples", type=int, default=None, show_default=_default("200"),
              help="Record length in samples (>= 20).")
@click.option("--period", type=float, default=None, show_default="the process's",
              help="Sampling period T in s.")
@click.option("--min-hold", type=float, default=None,
              show_default=_default("the T95/T rule: t95_ratio[0] * period"),
              help="Shortest hold of a level in s, rounded up to whole samples (GBN: the "
                   "mean hold).")
@click.option("--levels", type=int, default=None, show_default=_default("5"),
              help="Number of evenly spaced levels of --kind multilevel (>= 2).")
@click.option("--amplitude", type=float, default=None, show_default=_default("1.0"),
              help="Fraction (0 < A <= 1) of each side of the permitted range used.")
@click.option("--max-xcorr", type=float, default=None, show_default=_default("0.3"),
              help="Bound on |cross-correlation| of every pair of inputs (the paper's: "
                   "current and arc length; 0 < X <= 1).")
@click.option("--max-lag", type=int, default=None, show_default=_default("20"),
              help="Lags -N..N (samples) at which --max-xcorr is checked.")
@click.option("--max-draws", type=int, default=None, show_default="1000",
              help="Draws tried before giving up on --max-xcorr.")
@click.option("-o", "--out", type=click.Path(dir_okay=False), default=None,
              help="HDF5 store to write the design into (outputs unmeasured; it records "
                   "the process). Default: none.")
@click.option("--csv", "csv_path", type=click.Path(dir_okay=False), default=None,
              help="CSV to write: t (s) and the process's inputs (the paper's: current A, "
                   "arc_length mm), absolute, full precision. Default: none.")
@click.option("--plot", "plot_path", type=click.Path(dir_okay=False), default=None,
              help="Figure to draw like Fig. 5 (needs matplotlib). Default: none.")
@click.option("--xcorr", "xcorr_path", type=click.Path(dir_okay=False), default=None,
              help="CSV of the cross-correlation at lags -max-lag..max-lag: columns lag "
                   "[samples], xcorr (the worst pair of inputs) and, with three or more "
                   "inputs, one column A:B per pair. Default: none.")
@click.option("--name", default="excitation", show_default=True,
              help="Experiment name in the --out store.")
@click.option("--append", is_flag=True, default=False, show_default=True,
              help="Add to an existing --out store, keeping its experiments.")
@click.option("--force", is_flag=True, default=False, show_default=True,
              help="Overwrite existing files (with --append: an experiment of that name).")
@lock_timeout_option
def excite(process_file: str | None, kind: str | None, seed: int, samples: int | None,
           period: float | None, min_hold: float | None, levels: int | None,
           amplitude: float | None, max_xcorr: float | None, max_lag: int | None,
           max_draws: int | None, out: str | None, csv_path: str | None, plot_path: str | None,
           xcorr_path: str | None, name: str, append: bool, force: bool,
           lock_timeout: float) -> None:
    """Design excitation of every input of the process inside its permitted range.

    The sequences (the paper's: current in A and arc length in mm) step around the
    operating point, hold each level at least --min-hold s and are redrawn
    (deterministically from --seed) until the cross-correlation of every pair stays
    within --max-xcorr. Options not given take the process's [process.excitation]
    defaults. Prints one row per input (range, levels, switches, mean hold, persistence
    order) and the largest |xcorr|; writes only what --out, --csv, --plot and --xcorr ask
    for, never over an existing file without --force.

    \b
      gtawid excite
      gtawid excite --kind prbs --seed 3 --csv prbs.csv --plot prbs.png
      gtawid excite --out store.h5 --name design1
      gtawid excite --process experiments/travel_speed.toml --csv design3.csv
    """
    from gtawid import workflows

    if out is None:
        refuse_unused({"name": "without --out (it names the experiment in the store)",
                       "lock_timeout": "without --out (no store is written)"})
    with library_errors():
        done = workflows.excite(
            kind=kind, seed=seed, samples=samples, period=period, min_hold=min_hold,
            levels=levels, amplitude=amplitude, max_xcorr=max_xcorr, max_lag=max_lag,
            max_draws=max_draws, out=out, csv=csv_path, plot=plot_path, xcorr=xcorr_path,
            name=name, append=append, force=force, lock_timeout=lock_timeout,
            process_file=process_file)
    exc, spec = done.result, done.result.spec
    from gtawid.report.tables import as_table

    print_table(as_table(exc.summary_rows()), "text")
    tail = (f"joint PE order {exc.pe_order['joint']} (checked to {exc.pe_max_order}); "
            f"{exc.draws} draw(s)")
    if exc.xcorr_pair is None:
        click.echo(f"one input ({exc.input_names[0]}): no pair, no cross-correlation to "
                   f"bound; {tail}")
    else:
        a, b = exc.xcorr_pair
        worst = ", the worst pair" if len(exc.pair_xcorr) > 1 else ""
        click.echo(f"max |xcorr({a}, {b})| = {exc.max_abs_xcorr:.3g} at lag "
                   f"{exc.max_xcorr_lag} (lags -{spec.max_lag}..{spec.max_lag}, bound "
                   f"{spec.max_xcorr:g}{worst}); {tail}")
    for path in done.files:
        status(f"wrote {path}")
