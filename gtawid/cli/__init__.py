"""The ``gtawid`` command line: a click group whose commands are thin library calls.

Each command module in this package parses options, makes one library call and prints or
writes the result. Library errors (:class:`gtawid.errors.GtawidError`) become one line on
standard error and exit code 2 through :func:`library_errors`; warnings of class
:class:`gtawid.errors.GtawidWarning` become ``warning: ...`` lines.
"""

from __future__ import annotations

import os

# Every matrix gtawid factors is small (<= a few hundred columns): BLAS threads only spin
# and fight the worker processes of `gtawid fit --jobs`. The command line owns its process,
# so it sets one BLAS thread unless the user chose otherwise. Set before numpy is imported.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import contextlib  # noqa: E402
import logging  # noqa: E402
import sys  # noqa: E402
import warnings
from collections.abc import Iterator

import click  # noqa: E402

from gtawid import __version__
from gtawid.errors import GtawidError, GtawidWarning


class CliError(click.ClickException):
    """A user error: printed as ``Error: <message>``, exit code 2."""

    exit_code = 2


@contextlib.contextmanager
def library_errors() -> Iterator[None]:
    """Turn library errors into :class:`CliError` and warnings into stderr lines."""
    def show(message, category, filename, lineno, file=None, line=None):
        click.echo(f"warning: {message}", err=True)

    old = warnings.showwarning
    warnings.showwarning = show
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always", GtawidWarning)
            warnings.showwarning = show
            yield
    except GtawidError as e:
        raise CliError(str(e)) from None
    except (OSError, ValueError) as e:  # file system or validation errors from libraries
        raise CliError(f"{type(e).__name__}: {e}") from None
    finally:
        warnings.showwarning = old


def experiment_names(value: str | None, option: str = "--experiments") -> list[str] | None:
    """The names of an ``--experiments A,B,...`` option (None: all of the store)."""
    if value is None:
        return None
    names = [v.strip() for v in value.split(",") if v.strip()]
    if not names:
        raise CliError(f"{option} must name at least one experiment, got {value!r}")
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise CliError(f"{option} names {', '.join(map(repr, dup))} more than once")
    return names


def store_write_options(func):
    """The ``--append`` and ``--force`` options of every command that writes a store."""
    func = click.option("--force", is_flag=True, default=False, show_default=True,
                        help="Overwrite an existing store; with --append, replace "
                             "experiments of the same name.")(func)
    return click.option("--append", is_flag=True, default=False, show_default=True,
                        help="Add to an existing store, keeping its experiments.")(func)


def grid_options(func):
    """The search grid options ``--max-delay``, ``--max-order`` and ``--alpha``."""
    func = click.option("--alpha", type=float, default=0.05, show_default=True,
                        help="Significance level of the F-tests (criterion ftest).")(func)
    func = click.option("--max-order", type=int, default=15, show_default=True,
                        help="Largest order M per input channel, samples.")(func)
    return click.option("--max-delay", type=int, default=25, show_default=True,
                        help="Largest delay d per input channel, samples.")(func)


class OneLineErrors(click.Group):
    """A click group whose usage errors are one line too (``Error: ...``, exit code 2)."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True,
             **extra):
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, False, **extra)
        try:
            rv = super().main(args, prog_name, complete_var, False, **extra)
        except click.UsageError as e:
            where = f" (see '{e.ctx.command_path} --help')" if e.ctx is not None else ""
            msg = " ".join(e.format_message().split())
            click.echo(f"Error: {msg}{where}", err=True)
            sys.exit(e.exit_code)
        except click.ClickException as e:
            e.show()
            sys.exit(e.exit_code)
        except click.Abort:
            click.echo("Aborted!", err=True)
            sys.exit(1)
        sys.exit(rv if isinstance(rv, int) else 0)


@click.group(cls=OneLineErrors,
             context_settings={"help_option_names": ["-h", "--help"],
                               "max_content_width": 100})
@click.version_option(__version__, prog_name="gtawid")
@click.option("-v", "--verbose", count=True, help="More log output (repeat for debug).")
@click.option("-q", "--quiet", is_flag=True, help="Only errors and the results.")
def main(verbose: int, quiet: bool) -> None:
    """Dynamic identification of the GTAW process (Zhang, Kovacevic & Wu 1996).

    Inputs are welding current (A) and arc length (mm); outputs weld depression
    (pixel_y = 0.0436 mm) and top-side width (pixel_x = 0.05 mm). Typical flow:

    \b
      gtawid excite --csv design.csv          design the excitation
      gtawid simulate --excitation design.csv --out store.h5
                                              emulate the six experiments of Table 1
      gtawid load a.csv b.csv --out store.h5  or import real logs
      gtawid fit store.h5 --out models.json   delay/order search, individual + general
      gtawid rga models.json                  static gains, relative gains, pairing
      gtawid analyze models.json              inertia, delays, zeros, MA vs ARX
    """
    level = logging.WARNING if quiet else (logging.INFO if verbose == 1 else
                                           logging.DEBUG if verbose > 1 else logging.WARNING)
    logging.basicConfig(level=level, format="%(message)s", stream=sys.stderr)
    logging.getLogger("gtawid").setLevel(level)


def _register() -> None:
    """Import the command modules; each adds its command to :data:`main`."""
    import importlib
    import pkgutil

    for mod in sorted(m.name for m in pkgutil.iter_modules(__path__)):
        importlib.import_module(f"{__name__}.{mod}")


_register()
