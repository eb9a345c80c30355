"""``gtawid analyze``: inertia, delays, zeros, coupling and MA vs ARX (Section 7)."""

from __future__ import annotations

import click

from gtawid.cli import (REPORT_FORMATS, either, emit, format_option, hidden_alias,
                        library_errors, main, model_option, out_option, process_option,
                        status, to_json)


@main.command()
@click.argument("models", type=click.Path())
@click.argument("store", required=False, type=click.Path())
@hidden_alias("--store", "STORE")
@model_option
@format_option(REPORT_FORMATS,
               help="Output format: text or md (both the same Markdown report), or json "
                    "(the same values, machine-readable).")
@click.option("--plot", "plot_dir", type=click.Path(), default=None,
              help="Directory for step_responses.png, zeros.png and (with STORE) "
                   "prediction_error.png. Default: none.")
@process_option
@out_option("File to write the report to instead of standard output")
@click.option("--force", is_flag=True, default=False, show_default=True,
              help="Overwrite an existing --out file or figures.")
def analyze(models: str, store: str | None, store_alias: str | None,
            model_name: str | None, fmt: str, plot_dir: str | None,
            process_file: str | None, out: str | None, force: bool) -> None:
    """Process characteristics of fitted models (the paper's Section 7).

    Per model, output and input: the order M and the step response's 63 % / 95 %
    settling times (s; the time until it enters and stays within 37 % / 5 % of its final
    value) beside the paper's time constants; the delay d in samples, s and mm of torch
    travel and its spread over the experiments; the zeros of the FIR polynomial and
    whether any lies outside the unit circle (nonminimum phase); the relative gains.

    STORE (optional) is the HDF5 store the models were fitted on: it gives T and the
    torch speed (default: the process's T, the paper's 0.5 s and 2 mm/s) and adds the
    k-step-ahead RMS prediction error (k = 1..20 samples) of the MA model vs an ARX
    model of the same size fitted to the same data. The text and md formats are the
    same Markdown report.

    Any number of inputs and outputs: the process is the one MODELS.json records
    (checked against --process and STORE). For another process than the paper's, the
    report names it, takes T from STORE or the process, and leaves out what only the
    paper's process has: its printed time constants and, unless STORE records a torch
    speed, the delays in mm.

    \b
      gtawid analyze models.json
      gtawid analyze models.json store.h5 --model all --plot figures --out report.md
      gtawid analyze models.json --format json
      gtawid analyze models.json store.h5 --process experiments/travel_speed.toml
    """
    from gtawid.workflows import run_analyze

    store = either(store, store_alias, "STORE", "--store")
    with library_errors():
        done = run_analyze(models, store=store, model=model_name, plot=plot_dir,
                           force=force, process_file=process_file, out=out,
                           markdown=fmt != "json")
        text = to_json(done.result.to_dict()) if fmt == "json" else done.text
    emit(text, out, force)
    for f in done.files:
        status(f"wrote {f}")
