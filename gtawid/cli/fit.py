"""``gtawid fit``: delay/order search and least-squares fits into ``models.json``."""

from __future__ import annotations

import click

from gtawid import defaults
from gtawid.cli import (experiment_names, experiments_option, format_option,
                        given_by_name, grid_options, library_errors, load_workflows, main,
                        out_option, print_table, process_option, status)
from gtawid.cli.progress import progress_bar

CRITERIA, MODEL_CLASSES = defaults.CRITERIA, defaults.MODEL_CLASSES
ESTIMATORS, DEFAULT_CRITERION = defaults.FIT_ESTIMATORS, defaults.FIT_CRITERION
WELD_PASSES = ("welds", "general model, 2nd pass")
"""The progress bar's labels: the welds, then the general model's second pass."""
_LIBRARY_NAME = {"plot_dir": "plot"}
"""The option parameters whose name in :func:`gtawid.workflows.run_fit` differs."""
EXIT_WELDS_FAILED = 3
"""Exit status of a batch in which some welds (or all) failed and were reported: the
batch file is written and records each failure; not 2 (the batch ran) nor 1 (a bug)."""


class HeldOut(click.ParamType):
    """``--validate``: a number (a fraction to hold out, checked by the library) or the
    path of an existing file of held-out welds."""

    name = "fraction|file"

    def convert(self, value, param, ctx):
        if isinstance(value, (float, int)):
            return float(value)
        try:
            return float(value)
        except ValueError:
            pass
        import os
        if os.path.isfile(value):
            return value
        self.fail(f"{value!r} is neither a fraction nor an existing file of held-out "
                  "welds (a store or a CSV log)", param, ctx)


@main.command()
@click.argument("store", type=click.Path(dir_okay=False))
@out_option("models.json to write (format gtawid.models/1, docs/models-json.md); a name ending in "
            ".h5 writes a batch results file instead (gtawid.batch/1: bounded memory for "
            "thousands of welds, docs/formats.md)", required=True, dir_okay=False)
@click.option("--criterion", type=click.Choice(CRITERIA), default=DEFAULT_CRITERION,
              show_default=True,
              help="Structure selection: bic = n ln(RSS/n) + p ln n; aic = ... + 2p; ftest = "
                   "the classical order test, grown from single lags with a look-ahead (docs/methods.md).")
@grid_options
@click.option("--grid", "grid_mode", type=click.Choice(defaults.GRID_MODES), default=None,
              help="auto: on the store's first 12 welds (all of a smaller store), while a "
                   "chosen delay or order is the grid's largest (or an arx na is "
                   "max-na), double that dimension and search again, within the record length (>= 4 scored "
                   "samples per parameter), the excitation's persistence order and 5e6 "
                   "structures per output; then fit the store once on that grid (a choice "
                   "still at its edge is said, not searched again). Each extension is "
                   "said and recorded in models.json settings.grid_auto. fixed: the grid "
                   "as given. Default: auto, unless --max-delay or --max-order is given or "
                   "--out is a batch.")
@click.option("--general/--no-general", default=True, show_default=True,
              help="Also fit the pooled general model of all experiments (Eq. 8).")
@click.option("--offsets", type=click.Choice(defaults.OFFSET_MODES),
              default=defaults.FIT_OFFSETS,
              show_default=True,
              help="General model offsets: joint = one intercept per experiment estimated "
                   "with the shared coefficients; individual = subtract each experiment's "
                   "own b0 first (the paper's two-stage way). Not with --no-general.")
@click.option("--validate", type=HeldOut(), default=None, metavar="FRACTION|FILE",
              help="A number: hold out this fraction of each experiment's end and report "
                   "k-step-ahead RMS prediction errors (k = 1..20) on it. A file (a store, "
                   "or a CSV log, of held-out welds of the same process): score every "
                   "fitted model on it as MATLAB's compare does, free-run and k = 1, 5, 10 "
                   "step fit % = 100 (1 - |y - yhat| / |y - mean y|) per output, printed "
                   "and kept in models.json under validation. Without --model-class, "
                   "also choose the class: fit ma, arx, fir-kernel, oe (the arx fit "
                   "refitted by free-run error) and subspace (a common denominator on "
                   "the arx fit's delays) and keep per output the one of the best "
                   "free-run fit % on the file (all scored on the same samples, a class "
                   "whose lags leave less than half of the file to score left out; an "
                   "unstable ARX, OE or subspace model is scored from its fitted initial "
                   "state and may be chosen, said, but never with --initial-state "
                   "offset; validation.class_choice). Default: none.")
@click.option("--initial-state", type=click.Choice(defaults.INITIAL_STATES),
              default=defaults.INITIAL_STATE, show_default=True,
              help="With --validate FILE: how each free run starts. estimate = for a "
                   "model with output lags (arx, oe, subspace) from its initial state "
                   "(the na outputs before the first scored sample), fitted with the "
                   "output offset by least squares on the scored samples, as MATLAB's "
                   "compare does by default; the class choice then scores an unstable "
                   "model too and may keep it (said; e.g. an integrating plant). offset "
                   "= from the operating point, only an output offset fitted; an "
                   "unstable model is never chosen. ma and fir-kernel: the offset alone.")
@click.option("--plot", "plot_dir", type=click.Path(file_okay=False), default=None,
              help="With --validate FILE: a directory for validation_<weld>.png, the "
                   "measured vs simulated (free-run) outputs of each held-out weld "
                   "(needs matplotlib). Default: none.")
@experiments_option("Fit only these experiments of the store")
@click.option("--top", type=int, default=defaults.FIT_TOP, show_default=True,
              help="Ranked candidate structures kept per output in models.json.")
@click.option("--jobs", type=int, default=defaults.FIT_JOBS, show_default=True,
              help="Worker processes for the searches, at most (1: in this process): a "
                   "models.json fit starts one per 2.5 million structures scored (the "
                   "paper's six experiments, 2.1 million: none); with --executor dask, "
                   "the LocalCluster's workers.")
@click.option("--estimator", type=click.Choice(ESTIMATORS), default=defaults.FIT_ESTIMATOR,
              show_default=True,
              help="ls = least squares on the chosen structure; tc, dc, ss = kernel-"
                   "regularized FIR (tuned/correlated, diagonal/correlated, stable spline) "
                   "from a marginal-likelihood delay to lag max-delay + max-order, "
                   "posterior mean and covariance (docs/methods.md, \"Gain intervals and "
                   "model selection\").")
@click.option("--model-class", type=click.Choice(MODEL_CLASSES), default=None,
              help="ma = the paper's moving-average model; arx = also na = 0..max-na "
                   "output lags, searched exhaustively with the inputs' delays and orders "
                   "(docs/methods.md); fir-kernel = kernel-regularized FIR; oe = output error, "
                   "one first-order denominator per input on the arx search's windows, "
                   "fitted by free-run prediction error; subspace = one common "
                   "denominator per output (MATLAB's ssest: poles by PO-MOESP, order "
                   "1..10 by BIC, refined by free-run prediction error) on the arx "
                   "search's delays (docs/methods.md). Default: "
                   "the process's [process.search] model_class, else ma.")
@click.option("--max-na", type=int, default=None, metavar="NA",
              help="Largest number of output lags of the arx search (also the one oe "
                   "and subspace start from; the subspace order is 1..10 whatever it "
                   "is). Default: the "
                   f"process's [process.search] max_na, else {defaults.ARX_MAX_NA}.")
@click.option("--min-lag", type=click.IntRange(0, 1), default=None, metavar="0|1",
              help="The first lag an input may act from: 1 = delays 0..max-delay (the "
                   "paper's; the first lag d + 1 >= 1); 0 = also a same-sample term u(k) "
                   "in y(k) (delay -1, MATLAB's nk = 0: direct feedthrough; models.json "
                   "only, not for control). Default: the process's [process.search] "
                   "min_lag, else 1.")
@click.option("--taps", type=int, default=None,
              help=f"fir-kernel (also the fir-kernel candidate of --validate FILE "
                   f"without --model-class): the longest lag per input (samples). Default: "
                   f"{defaults.FIR_TAPS}, at most the shortest record / (inputs + 2).")
@click.option("--executor", type=click.Choice(defaults.EXECUTORS), default=defaults.EXECUTOR,
              show_default=True,
              help="Batch (--out X.h5) only: processes = a local pool; dask = Dask tasks "
                   "on a LocalCluster, or on --scheduler (needs gtawid[dask]).")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="Dask scheduler of an existing cluster, e.g. tcp://host:8786. Default: "
                   "$DASK_SCHEDULER_ADDRESS, else a LocalCluster of --jobs workers.")
@click.option("--fail-fast", is_flag=True,
              help="Batch only: stop at the first weld that fails (exit 2, nothing "
                   "written) instead of reporting it and going on (the batch file records "
                   "it; exit 3 at the end).")
@click.option("--report", "report_path", type=click.Path(dir_okay=False), default=None,
              help="Also write the diagnostics and the ranked candidates as Markdown here. "
                   "Default: none.")
@format_option()
@process_option
@click.option("--force", is_flag=True, help="Overwrite existing --out / --report files.")
def fit(store: str, out: str, criterion: str, alpha: float, max_delay: int | None,
        max_order: int | None, grid_mode: str | None, general: bool, offsets: str,
        validate: float | str | None, initial_state: str, plot_dir: str | None,
        experiments: str | None, top: int,
        jobs: int, estimator: str, model_class: str | None, max_na: int | None,
        min_lag: int | None, taps: int | None, executor: str,
        scheduler: str | None, fail_fast: bool, report_path: str | None, fmt: str,
        process_file: str | None, force: bool) -> None:
    """Find each output's delay and order per input, fit individual and general models.

    Every structure of the grid (a delay 0..max-delay and an order 1..max-order for
    each input channel: for the paper's two inputs 152,100 per output by default) is
    scored on the same samples, from shared factorizations; the chosen one is fitted by
    least squares. Inputs enter in deviation from the process's operating point (in
    their units; the paper's A, mm). A choice at the grid's edge widens the grid and the
    search runs again on the first 12 welds, then the store is fitted once (--grid auto,
    the default unless --max-delay or --max-order is given).

    \b
      gtawid fit store.h5 --out models.json
      gtawid fit store.h5 --out models.json --criterion ftest --offsets individual
      gtawid fit store.h5 --out models.json --validate held.h5 --plot figures
      gtawid fit welds.h5 --out results.h5 --executor dask --jobs 4
    """
    workflows = load_workflows()       # its imports left out of the collections
    names = experiment_names(experiments)
    fields = dict(criterion=criterion, alpha=alpha, general=general, offsets=offsets,
                  top=top, jobs=jobs, estimator=estimator, taps=taps, min_lag=min_lag)
    given = given_by_name(_LIBRARY_NAME)
    with library_errors(), progress_bar("welds", WELD_PASSES) as progress:
        done = workflows.run_fit(store, out, fields, given=given, validate=validate,
                                 experiments=names, force=force,
                                 process_file=process_file, max_delay=max_delay,
                                 max_order=max_order, model_class=model_class,
                                 max_na=max_na, executor=executor, scheduler=scheduler,
                                 fail_fast=fail_fast, progress=progress,
                                 report=report_path, plot=plot_dir, grid=grid_mode,
                                 initial_state=initial_state)
    batch = hasattr(done.result, "failed")      # a BatchResult names its failed welds
    if batch:
        return _batch_summary(done.result, out, fmt)
    result = done.result
    for line in done.notes:
        click.echo(line, err=True)
    print_table(result.to_rows(), fmt)          # rows, not a DataFrame: no pandas import
    edge = result.edge_summary(fmt) if fmt in ("text", "md") else ""
    if edge:                                    # the table's at_edge in words
        click.echo("\n" + edge)
    lag_zero = result.lag_zero_summary(fmt) if fmt in ("text", "md") else ""
    if lag_zero:                                # a same-sample effect the fit cannot use
        click.echo("\n" + lag_zero)
    if fmt in ("text", "md") and result.validation is not None:
        v = result.validation
        click.echo(f"\nValidation on {v.source} ({len(v.experiments)} held-out weld(s), "
                   f"{v.starts()}). Criterion: {v.criterion}.\n")
        print_table(v.to_rows(), fmt)
        if v.choice is not None:
            click.echo("\n" + "\n".join(v.choice.lines()))
    for f in done.files[1 + (report_path is not None):]:     # the figures
        status(f"wrote {f}")
    what = ("fir-kernel models fitted" if result.settings.fir_kernel
            else f"{result.n_structures:,} structures scored")
    status(f"{what} in {result.seconds:.2f} s -> {out}")


def _batch_summary(result, out: str, fmt: str) -> None:
    """``gtawid fit STORE --out X.h5``: the streamed batch's summary; the general model's
    table in ``fmt`` (JSON: its rows, ``[]`` without a general model)."""
    if result.general or fmt == "json":
        print_table(result.to_rows(), fmt)       # rows: the batch prints without pandas
    status(f"{result.summary()}\n{result.n_structures:,} structures scored -> {out}")
    if result.failed:
        click.get_current_context().exit(EXIT_WELDS_FAILED)


