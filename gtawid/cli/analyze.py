"""``gtawid analyze``: inertia, delays, zeros, coupling and MA vs ARX (Section 7)."""

from __future__ import annotations

import json

import click

from gtawid.cli import library_errors, main
from gtawid.workflows import HORIZONS, analyze as run_analysis
from gtawid.io.files import check_writable
from gtawid.cli.rga import emit


@main.command()
@click.argument("models", type=click.Path())
@click.option("--store", type=click.Path(), default=None,
              help="HDF5 store the models were fitted on: gives T and the torch speed "
                   "and enables the MA vs ARX comparison. Default: none (the paper's "
                   "T = 0.5 s, 2 mm/s).")
@click.option("--model", "model_name", default="all", show_default=True,
              help="Model of MODELS.json: all, general or an experiment's name.")
@click.option("--format", "fmt", type=click.Choice(["md", "json"]), default="md",
              show_default=True, help="Report format.")
@click.option("--plot", "plot_dir", type=click.Path(), default=None,
              help="Directory for step_responses.png, zeros.png and (with --store) "
                   "prediction_error.png. Default: none.")
@click.option("--out", type=click.Path(), default=None,
              help="File to write instead of standard output. Default: none.")
@click.option("--force", is_flag=True, default=False, show_default=True,
              help="Overwrite an existing --out file or figures.")
def analyze(models: str, store: str | None, model_name: str, fmt: str,
            plot_dir: str | None, out: str | None, force: bool) -> None:
    """Process characteristics of fitted models (the paper's Section 7).

    Per model, output and input: the order M and the step response's 63 % / 95 %
    settling times (s; the time until it enters and stays within 37 % / 5 % of its final
    value) beside the paper's time constants; the delay d in samples, s and mm of torch
    travel and its spread over the experiments; the zeros of the FIR polynomial and
    whether any lies outside the unit circle (nonminimum phase); the relative gains.
    With --store, the k-step-ahead RMS prediction error (k = 1..20 samples) of the MA
    model vs an ARX model of the same size fitted to the same data.

    \b
      gtawid analyze models.json
      gtawid analyze models.json --store store.h5 --plot figures --out report.md
      gtawid analyze models.json --model general --format json
    """
    with library_errors():
        if out is not None:
            check_writable(out, force)
        report = run_analysis(models, store=store, model=model_name, horizons=HORIZONS)
        text = (json.dumps(report.to_dict(), indent=2, allow_nan=False) + "\n"
                if fmt == "json" else report.markdown())
        figures = [] if plot_dir is None else report.write_figures(plot_dir, force)
    emit(text, out, force)
    for f in figures:
        click.echo(f"wrote {f}")
