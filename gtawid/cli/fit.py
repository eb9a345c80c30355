"""``gtawid fit``: delay/order search and least-squares fits into ``models.json``."""

from __future__ import annotations

import click

from gtawid.cli import (experiment_names, experiments_option, format_option, grid_options,
                        library_errors, main, out_option, print_table, status)

CRITERIA = ("bic", "aic", "ftest")      # gtawid.ident.search.CRITERIA (a test checks)
DEFAULT_CRITERION = "bic"               # gtawid.ident.search.DEFAULT_CRITERION


@main.command()
@click.argument("store", type=click.Path(dir_okay=False))
@out_option("models.json to write (format gtawid.models/1, see README)", required=True,
            dir_okay=False)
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
                   "own b0 first (the paper's two-stage way).")
@click.option("--validate", type=float, default=None, metavar="FRACTION",
              help="Hold out this fraction of each experiment's end and report k-step-ahead "
                   "prediction errors (k = 1..20) on it. Default: no hold-out.")
@experiments_option("Fit only these experiments of the store")
@click.option("--top", type=int, default=10, show_default=True,
              help="Ranked candidate structures kept per output in models.json.")
@click.option("--jobs", type=int, default=2, show_default=True,
              help="Worker processes for the searches (1: in this process).")
@click.option("--estimator", type=click.Choice(["ls", "tc", "dc", "ss"]), default="ls",
              show_default=True,
              help="ls = least squares on the chosen structure; tc, dc, ss = kernel-"
                   "regularized FIR (tuned/correlated, diagonal/correlated, stable spline) "
                   "from a marginal-likelihood delay to lag max-delay + max-order, "
                   "posterior mean and covariance (README: Gain intervals and model "
                   "selection).")
@click.option("--report", "report_path", type=click.Path(dir_okay=False), default=None,
              help="Also write the diagnostics and the ranked candidates as Markdown here. "
                   "Default: none.")
@format_option()
@click.option("--force", is_flag=True, help="Overwrite existing --out / --report files.")
def fit(store: str, out: str, criterion: str, alpha: float, max_delay: int, max_order: int,
        general: bool, offsets: str, validate: float | None, experiments: str | None,
        top: int, jobs: int, estimator: str, report_path: str | None, fmt: str,
        force: bool) -> None:
    """Find each output's delay and order per input, fit individual and general models.

    Every structure of the grid (a delay 0..max-delay and an order 1..max-order for
    each input channel: 152,100 per output by default) is scored on the same samples,
    from shared factorizations; the chosen one is fitted by least squares. Inputs enter
    in deviation from the operating point (A, mm).

    \b
      gtawid fit store.h5 --out models.json
      gtawid fit store.h5 --out models.json --criterion ftest --offsets individual
    """
    from gtawid import workflows
    from gtawid.ident.identify import Settings
    from gtawid.ident.search import Grid

    with library_errors():
        settings = Settings(grid=Grid(max_delay, max_order), criterion=criterion,
                            alpha=alpha, general=general, offsets=offsets,
                            validate=validate, top=top, jobs=jobs, estimator=estimator)
        result = workflows.fit(store, out, settings, experiments=experiment_names(experiments),
                               report=report_path, force=force).result
    print_table(result.to_rows(), fmt)          # rows, not a DataFrame: no pandas import
    status(f"{result.n_structures:,} structures scored in {result.seconds:.2f} s -> {out}")
