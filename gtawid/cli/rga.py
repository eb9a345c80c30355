"""``gtawid rga``: static gains, relative gains, pairing and their uncertainty."""

from __future__ import annotations

import click

from gtawid import defaults
from gtawid.cli import (either, emit, format_option, given_options, hidden_alias,
                        library_errors, main, model_option, out_option, process_option,
                        to_json)

INTERVALS = defaults.INTERVAL_METHODS
DEFAULT_INTERVAL, DEFAULT_PAD = defaults.INTERVAL_METHOD, defaults.INTERVAL_PAD


@main.command()
@click.argument("models", required=False, type=click.Path())
@click.argument("store", required=False, type=click.Path())
@hidden_alias("--store", "STORE")
@model_option
@click.option("--phi", default=None, metavar="A,B;C,D",
              help="A static gain matrix of any size instead of MODELS.json, rows "
                   "separated by ';' (non-square: pseudo-inverse), in output unit per "
                   "input unit. A matrix with a column per input of the process (--process,"
                   " default the paper's: current, arc_length) and at most a row per "
                   "output takes its names. Default: none.")
@click.option("--inputs", "input_names", default=None, metavar="NAME,...",
              help="With --phi: the column names. Default: the process's when the "
                   "columns are its inputs, else u1,u2,...")
@click.option("--outputs", "output_names", default=None, metavar="NAME,...",
              help="With --phi: the row names. Default: the process's when the "
                   "columns are its inputs, else y1,y2,...")
@format_option(("text", "md", "csv", "json"))
@click.option("--level", type=float, default=defaults.GAIN_LEVEL, show_default=True,
              help="Confidence level of the intervals (0 < level < 1); not with --phi.")
@click.option("--bootstrap", type=int, default=defaults.BOOTSTRAP, show_default=True,
              help="Residual-bootstrap replicates (0: none); needs STORE.")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Seed (int >= 0) of the bootstrap's random draws; each model draws "
                   "from its own stream of (seed, model name). With --bootstrap or "
                   "--intervals bootstrap only.")
@click.option("--intervals", "intervals", multiple=True, type=click.Choice(INTERVALS),
              help="Interval method of the static gains (repeatable). delta: the "
                   "selected structure taken as known (too narrow after selection; only "
                   "when asked). window-pad: the selected windows widened by --pad lags, "
                   "LS and delta. average: BIC weight model averaging with Buckland's SE, "
                   "centred on the averaged gain; average-aic, average-hq, average-aicc: "
                   "Akaike, Hannan-Quinn or small-sample Akaike (AICc) weights; -mixture: the quantiles of the weighted "
                   "mixture instead of gain +- z SE. posterior: TC kernel FIR, delays by "
                   "marginal likelihood. bootstrap: residual bootstrap of the fixed "
                   f"structure (--bootstrap N, or {defaults.INTERVAL_BOOTSTRAP}). All but "
                   "delta and bootstrap refit "
                   "on STORE, except the method gtawid fit recorded in MODELS.json. "
                   f"Default: the recorded ones ({DEFAULT_INTERVAL} since gtawid fit "
                   f"records them), else {DEFAULT_INTERVAL} refitted on STORE, else none "
                   "(docs/intervals.md).")
@click.option("--pad", type=int, default=None,
              help="Lags (samples, >= 0) that window-pad adds on each side of every "
                   f"selected window (with --intervals window-pad only). Default: "
                   f"{DEFAULT_PAD}.")
@process_option
@out_option("File to write instead of standard output")
@click.option("--force", is_flag=True, default=False, show_default=True,
              help="Overwrite an existing --out file.")
def rga(models: str | None, store: str | None, store_alias: str | None, model_name: str,
        phi: str | None, input_names: str | None, output_names: str | None, fmt: str,
        level: float, bootstrap: int, seed: int, intervals: tuple[str, ...], pad: int,
        process_file: str | None, out: str | None, force: bool) -> None:
    """Static gains Phi, Bristol's relative gain array and the recommended pairing.

    Phi[i, j] is the sum of the coefficients of output i's channel j (output unit per
    input unit; the paper's: pixel per A or mm); Lambda = Phi * (Phi^-1)^T, for any
    number of inputs and outputs. The pairing takes, over all one-to-one assignments,
    the one with positive relative gains closest to 1; the Niederlinski index and the
    coupling (largest off-pairing relative gain) are reported with it. The process
    (recorded in MODELS.json, checked against --process and STORE) gives the input
    ranges of the normalized gains and, for another process than the paper's, the unit
    of every gain in the tables. The default intervals are those gtawid fit recorded
    in MODELS.json (key gain_intervals: model-averaged gains over the searched grid,
    which account for the structure having been chosen from the data); all intervals
    assume the outputs independent. Delta-method intervals (--intervals delta) come
    from the parameter covariance in MODELS.json; --bootstrap refits every output on the
    data of STORE (the HDF5 store the models were fitted on; the training part, if
    fitted with --validate) with resampled, rescaled residuals and reports percentile
    intervals and how often the pairing is chosen again. Delta and bootstrap take the
    selected structure as known and are too narrow after selection; --intervals
    window-pad|average|average-aic|posterior account for it.

    \b
      gtawid rga models.json
      gtawid rga models.json --model all --format md
      gtawid rga --phi "0.0984,-0.3845;0.4060,4.17"
      gtawid rga models.json store.h5 --bootstrap 500 --seed 1
      gtawid rga --phi "1,0.2,0.1;0.3,2,0.4;0.1,0.5,3" --inputs a,b,c
      gtawid rga models.json store.h5 --intervals window-pad --pad 2
      gtawid rga models.json --process experiments/travel_speed.toml
    """
    from gtawid.workflows import run_rga

    store = either(store, store_alias, "STORE", "--store")
    with library_errors():
        names = {k: None if v is None else [n.strip() for n in v.split(",")]
                 for k, v in (("inputs", input_names), ("outputs", output_names))}
        result = run_rga(models, model=model_name, phi=phi, level=level,
                         bootstrap=bootstrap, seed=seed, store=store, **names,
                         intervals=intervals, pad=pad, process_file=process_file,
                         fmt=fmt, out=out, force=force,
                         given=given_options("model_name", "level", "seed"))
        text = to_json(result.to_dict()) if fmt == "json" else result.summary(fmt)
    emit(text, out, force)
