"""``gtawid rga``: static gains, relative gains, pairing and their uncertainty."""

from __future__ import annotations

import json

import click

from gtawid.cli import library_errors, main
from gtawid.io.files import check_writable, write_text
from gtawid.workflows import run_rga


def emit(text: str, out: str | None, force: bool) -> None:
    """Write ``text`` to ``out`` (atomically, never over a file without ``force``) and
    say so, or print it when ``out`` is None."""
    if out is None:
        click.echo(text, nl=False)
        return
    with library_errors():
        write_text(out, text, force)
    click.echo(f"wrote {out}")


@main.command()
@click.argument("models", required=False, type=click.Path())
@click.option("--model", "model_name", default="general", show_default=True,
              help="Model of MODELS.json: general, an experiment's name, or all (one row "
                   "per model).")
@click.option("--phi", default=None, metavar="A,B;C,D",
              help="A static gain matrix instead of MODELS.json: rows depression "
                   "(pixel_y), width (pixel_x); columns current (pixel/A), arc_length "
                   "(pixel/mm). Default: none.")
@click.option("--format", "fmt", type=click.Choice(["text", "md", "csv", "json"]),
              default="text", show_default=True, help="Output format.")
@click.option("--level", type=float, default=0.95, show_default=True,
              help="Confidence level of the intervals (0 < level < 1).")
@click.option("--bootstrap", type=int, default=0, show_default=True,
              help="Residual-bootstrap replicates (0: none); needs --store.")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Seed (int >= 0) of the bootstrap's random draws; each model draws "
                   "from its own stream of (seed, model name).")
@click.option("--store", type=click.Path(), default=None,
              help="HDF5 store the models were fitted on (for --bootstrap). Default: none.")
@click.option("--out", type=click.Path(), default=None,
              help="File to write instead of standard output. Default: none.")
@click.option("--force", is_flag=True, default=False, show_default=True,
              help="Overwrite an existing --out file.")
def rga(models: str | None, model_name: str, phi: str | None, fmt: str, level: float,
        bootstrap: int, seed: int, store: str | None, out: str | None,
        force: bool) -> None:
    """Static gains Phi, Bristol's relative gain array and the recommended pairing.

    Phi[i, j] is the sum of the coefficients of output i's channel j (pixel per A or
    mm); Lambda = Phi * (Phi^-1)^T. The pairing takes, over all one-to-one assignments,
    the one with positive relative gains closest to 1; the Niederlinski index and the
    coupling (largest off-pairing relative gain) are reported with it. Delta-method
    intervals come from the parameter covariance in MODELS.json (written by gtawid
    fit) and assume the outputs independent; --bootstrap refits every output on the
    --store data (the training part, if fitted with --validate) with resampled,
    rescaled residuals and reports percentile intervals and how often the pairing is
    chosen again.

    \b
      gtawid rga models.json
      gtawid rga models.json --model all --format md
      gtawid rga --phi "0.0984,-0.3845;0.4060,4.17"
      gtawid rga models.json --bootstrap 500 --seed 1 --store store.h5
    """
    with library_errors():
        if out is not None:
            check_writable(out, force)
        result = run_rga(models, model=model_name, phi=phi, level=level,
                         bootstrap=bootstrap, seed=seed, store=store)
        text = (json.dumps(result.to_dict(), indent=2, allow_nan=False) + "\n"
                if fmt == "json" else result.summary(fmt))
    emit(text, out, force)
