"""``gtawid fit``: delay/order search and least-squares fits into ``models.json``."""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Callable, Iterator

import click

from gtawid.cli import (CliError, experiment_names, experiments_option, format_option,
                        grid_options, library_errors, main, out_option, print_table,
                        process_option, quiet, refuse_unused, status)

CRITERIA = ("bic", "aic", "ftest")      # gtawid.ident.search.CRITERIA (a test checks)
DEFAULT_CRITERION = "bic"               # gtawid.ident.search.DEFAULT_CRITERION
EXIT_WELDS_FAILED = 3
"""Exit status of a batch in which some welds (or all) failed and were reported: the
batch file is written and records each failure; not 2 (the batch ran) nor 1 (a bug)."""


@main.command()
@click.argument("store", type=click.Path(dir_okay=False))
@out_option("models.json to write (format gtawid.models/1, see README); a name ending in "
            ".h5 writes a batch results file instead (gtawid.batch/1: bounded memory for "
            "thousands of welds, see README)", required=True, dir_okay=False)
@click.option("--criterion", type=click.Choice(CRITERIA), default=DEFAULT_CRITERION,
              show_default=True,
              help="Structure selection: bic = n ln(RSS/n) + p ln n; aic = ... + 2p; ftest = "
                   "the classical order test, grown from single lags with a look-ahead (README).")
@grid_options
@click.option("--general/--no-general", default=True, show_default=True,
              help="Also fit the pooled general model of all experiments (Eq. 8).")
@click.option("--offsets", type=click.Choice(["joint", "individual"]), default="joint",
              show_default=True,
              help="General model offsets: joint = one intercept per experiment estimated "
                   "with the shared coefficients; individual = subtract each experiment's "
                   "own b0 first (the paper's two-stage way). Not with --no-general.")
@click.option("--validate", type=float, default=None, metavar="FRACTION",
              help="Hold out this fraction of each experiment's end and report k-step-ahead "
                   "prediction errors (k = 1..20) on it. Default: no hold-out.")
@experiments_option("Fit only these experiments of the store")
@click.option("--top", type=int, default=10, show_default=True,
              help="Ranked candidate structures kept per output in models.json.")
@click.option("--jobs", type=int, default=2, show_default=True,
              help="Worker processes for the searches (1: in this process); with "
                   "--executor dask, the LocalCluster's workers.")
@click.option("--estimator", type=click.Choice(["ls", "tc", "dc", "ss"]), default="ls",
              show_default=True,
              help="ls = least squares on the chosen structure; tc, dc, ss = kernel-"
                   "regularized FIR (tuned/correlated, diagonal/correlated, stable spline) "
                   "from a marginal-likelihood delay to lag max-delay + max-order, "
                   "posterior mean and covariance (README: Gain intervals and model "
                   "selection).")
@click.option("--model-class", type=click.Choice(["ma", "fir-kernel"]), default="ma",
              show_default=True,
              help="ma = the searched delay/order MA model; fir-kernel = no search: per "
                   "input a kernel-regularized FIR of --taps lags, delays 0..max-delay and "
                   "the kernel's hyperparameters by marginal likelihood, kernel "
                   "--estimator (ls: tc) (docs/methods.md).")
@click.option("--taps", type=int, default=None,
              help="fir-kernel: the longest lag per input (samples). Default 200, at most "
                   "the shortest record / (inputs + 2).")
@click.option("--executor", type=click.Choice(["processes", "dask"]), default="processes",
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
        max_order: int | None, general: bool, offsets: str, validate: float | None,
        experiments: str | None, top: int, jobs: int, estimator: str, model_class: str,
        taps: int | None, executor: str,
        scheduler: str | None, fail_fast: bool, report_path: str | None, fmt: str,
        process_file: str | None, force: bool) -> None:
    """Find each output's delay and order per input, fit individual and general models.

    Every structure of the grid (a delay 0..max-delay and an order 1..max-order for
    each input channel: for the paper's two inputs 152,100 per output by default) is
    scored on the same samples, from shared factorizations; the chosen one is fitted by
    least squares. Inputs enter in deviation from the process's operating point (in
    their units; the paper's A, mm).

    \b
      gtawid fit store.h5 --out models.json
      gtawid fit store.h5 --out models.json --criterion ftest --offsets individual
      gtawid fit welds.h5 --out results.h5 --executor dask --jobs 4
    """
    from gtawid import workflows
    from gtawid.ident.identify import Settings
    from gtawid.ident.search import Grid
    from gtawid.io.batch import is_batch_path

    batch = is_batch_path(out)
    if batch and report_path is not None:
        raise CliError("--report is for models.json; for a batch use gtawid batch-report")
    if batch and (estimator != "ls" or model_class != "ma"):
        raise CliError("--estimator and --model-class are for models.json; a batch fits "
                       "MA models by least squares")
    if not batch and (executor != "processes" or scheduler is not None or fail_fast):
        raise CliError("--executor, --scheduler and --fail-fast are for a batch: give "
                       "--out a name ending in .h5 (README, batch identification)")
    with library_errors():
        grid = Grid() if max_delay is None or max_order is None else Grid(max_delay,
                                                                          max_order)
        settings = Settings(grid=grid, criterion=criterion,
                            alpha=alpha, general=general, offsets=offsets,
                            validate=validate, top=top, jobs=jobs, estimator=estimator,
                            model_class=model_class, taps=taps)
        names = experiment_names(experiments)
    unused = {}                 # after the values are checked, before any work
    if criterion != "ftest":
        unused["alpha"] = (f"with --criterion {criterion}: only ftest uses a significance "
                           f"level")
    if taps is not None and model_class != "fir-kernel":
        unused["taps"] = "without --model-class fir-kernel: only a fir-kernel has taps"
    if not general:
        unused["offsets"] = "with --no-general: it sets the general model's offsets"
    refuse_unused(unused)
    if batch:
        return _fit_batch(store, out, settings, names, executor=executor,
                          scheduler=scheduler, fail_fast=fail_fast, force=force,
                          process_file=process_file, grid=(max_delay, max_order), fmt=fmt)
    with library_errors():
        result = workflows.fit(store, out, settings, experiments=names,
                               report=report_path, force=force, process_file=process_file,
                               max_delay=max_delay, max_order=max_order).result
    print_table(result.to_rows(), fmt)          # rows, not a DataFrame: no pandas import
    if fmt in ("text", "md") and result.edge_notes():   # the table's at_edge in words
        click.echo("\n" + result.edge_summary(fmt))
    done = ("fir-kernel models fitted" if settings.fir_kernel
            else f"{result.n_structures:,} structures scored")
    status(f"{done} in {result.seconds:.2f} s -> {out}")


def _fit_batch(store: str, out: str, settings, experiments: list[str] | None, *,
               executor: str, scheduler: str | None, fail_fast: bool, force: bool,
               process_file: str | None = None,
               grid: tuple[int | None, int | None] = (None, None), fmt: str = "text") -> None:
    """``gtawid fit STORE --out X.h5``: the streamed batch, its progress and summary; the
    general model's table in ``fmt`` (JSON: its rows, ``[]`` without a general model)."""
    from gtawid import workflows

    with library_errors(), progress_bar() as progress:
        result = workflows.fit_batch(store, out, settings, experiments=experiments,
                                     executor=executor, scheduler=scheduler,
                                     fail_fast=fail_fast, force=force,
                                     progress=progress, process_file=process_file,
                                     max_delay=grid[0], max_order=grid[1]).result
    if result.general or fmt == "json":
        print_table(result.to_frame(), fmt)
    status(f"{result.summary()}\n{result.n_structures:,} structures scored -> {out}")
    if result.failed:
        click.get_current_context().exit(EXIT_WELDS_FAILED)


@contextlib.contextmanager
def progress_bar() -> Iterator[Callable[[int, int], None] | None]:
    """A ``progress(done, total)`` callback drawing welds done, rate and time left on
    stderr when it is a terminal and ``-q`` is not given; else None (silent)."""
    stream = sys.stderr
    if quiet() or not stream.isatty():
        yield None
        return
    state: dict = {"last": time.monotonic()}

    def progress(done: int, total: int) -> None:
        # the welds, then (total grows) the general model's second pass over them: one
        # bar each, so that DONE/TOTAL counts welds, not passes
        first = state.setdefault("welds", total)
        offset = 0 if total == first else first
        if state.get("offset") != offset:
            if "bar" in state:
                state["bar"].__exit__(None, None, None)
            label = "welds" if offset == 0 else "general model, 2nd pass"
            state.update(offset=offset, t0=state["last"], bar=click.progressbar(
                length=total - offset, label=label, file=stream, show_pos=True,
                show_eta=True, item_show_func=lambda rate: rate))
            state["bar"].__enter__()
        bar, state["last"] = state["bar"], time.monotonic()
        rate = (done - offset) / max(state["last"] - state["t0"], 1e-9)
        bar.update(done - offset - bar.pos, f"{rate:.1f} welds/s")

    try:
        yield progress
    finally:
        if "bar" in state:
            state["bar"].__exit__(None, None, None)
