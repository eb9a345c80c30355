"""The ``gtawid`` command line: a click group whose commands are thin library calls.

Each command module in this package parses options, makes one library call and prints or
writes the result; a new module ``gtawid/cli/foo.py`` that does ``@main.command()`` is
registered by itself (imported when its command is first wanted, :class:`_Main`). The
boundary between the user and the library is here, in one place (:class:`Group`, around
every command):

- a library error (:class:`gtawid.errors.GtawidError`) or an operating-system error
  (:class:`OSError`, e.g. a full disk) is one line, ``Error: <message>``, exit code 2;
- a usage error (a bad option value, a missing argument) is one line too, exit code 2;
- a standard output (or error) whose reader has gone (``gtawid ... | head -1``) ends
  the command quietly, exit code 141 (:data:`EXIT_READER_GONE`), nothing printed;
- anything else is a bug and surfaces as a traceback, exit code 1;
- warnings of class :class:`gtawid.errors.GtawidWarning` become ``warning: ...`` lines.

Results go to standard output; status lines (``wrote x``) go to standard error through
:func:`status`, which ``-q`` silences; ``-v`` / ``-vv`` show the library's log at INFO /
DEBUG. Command modules import the library inside their functions, so that ``gtawid
--help`` starts without numpy, pandas, scipy or h5py.
"""

from __future__ import annotations

import os

# Every matrix gtawid factors is small (<= a few hundred columns): BLAS threads only spin
# and fight the worker processes of `gtawid fit --jobs`. The command line owns its process,
# so it sets one BLAS thread unless the user chose otherwise. Set before numpy is imported.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import contextlib  # noqa: E402
import functools  # noqa: E402
import logging  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from collections.abc import Iterator, Mapping  # noqa: E402

import click  # noqa: E402

from gtawid import __version__, defaults  # noqa: E402
from gtawid.errors import GtawidError, GtawidWarning  # noqa: E402

log = logging.getLogger("gtawid")

PAPER = "experiments/paper1996.toml"
"""The paper's constants (operating point, permitted range, period, Table 1 and 2)."""

FORMATS = defaults.RENDER_FORMATS
"""The table renderings (:data:`gtawid.report.tables.FORMATS`)."""

TABLE_FORMATS = FORMATS + ("json",)
"""``--format`` of a command that prints a table: a rendering, or the rows as JSON."""

REPORT_FORMATS = ("text", "md", "json")
"""``--format`` of a command that prints a report (text and Markdown, or its JSON)."""


class CliError(click.ClickException):
    """A user error: printed as ``Error: <message>``, exit code 2."""

    exit_code = 2


def os_error_message(err: OSError) -> str:
    """``<path>: [Errno N] <cause>`` for an OSError that names a path, else ``str(err)``.

    >>> os_error_message(OSError(28, "No space left on device", "out.json"))
    'out.json: [Errno 28] No space left on device'
    >>> os_error_message(FileNotFoundError(2, "No such file or directory", "a", None, "b"))
    'a -> b: [Errno 2] No such file or directory'
    """
    if err.filename is None:
        return str(err)
    where = str(err.filename) + ("" if err.filename2 is None else f" -> {err.filename2}")
    cause = err.strerror if err.errno is None else f"[Errno {err.errno}] {err.strerror}"
    return f"{where}: {cause}"


EXIT_READER_GONE = 141
"""Exit status when standard output's reader has gone (``gtawid ... | head -1``): 128 +
SIGPIPE, what the shell reports for a C tool the signal ended, so that ``set -o pipefail``
and ``${PIPESTATUS[@]}`` see it alike; not 2 (nothing the user gave was wrong) nor 1
(a bug)."""


def _reader_gone() -> bool:
    """Standard output or error is a pipe (or socket) whose reader has closed it: poll
    reports an error or hang-up on it. A broken pipe elsewhere (an output file on a
    FIFO) is an OS error like any other."""
    try:
        import select

        poller = select.poll()
    except (ImportError, AttributeError):     # no poll (Windows): take it for ours
        return True
    for stream in (sys.stdout, sys.stderr):
        try:
            poller.register(stream.fileno(), select.POLLOUT)
        except (AttributeError, OSError, ValueError):   # no descriptor (CliRunner)
            continue
    return any(events & (select.POLLERR | select.POLLHUP)
               for _, events in poller.poll(0))


@contextlib.contextmanager
def _quiet_when_reader_gone() -> Iterator[None]:
    """End with :data:`EXIT_READER_GONE` and nothing printed when a write fails because
    the reader of standard output (or error) has gone (the Python docs' "Note on SIGPIPE": standard
    output and error are pointed at devnull, so the final flush cannot fail again)."""
    try:
        yield
    except BrokenPipeError:
        if not _reader_gone():
            raise
        devnull = os.open(os.devnull, os.O_WRONLY)
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(AttributeError, OSError, ValueError):
                os.dup2(devnull, stream.fileno())
        os.close(devnull)
        raise click.exceptions.Exit(EXIT_READER_GONE) from None


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    click.echo(f"warning: {message}", err=True)


@contextlib.contextmanager
def library_errors() -> Iterator[None]:
    """Turn library and OS errors into :class:`CliError`, warnings into stderr lines.

    Only :class:`~gtawid.errors.GtawidError` and :class:`OSError` are user errors; any
    other exception is a bug and passes through unchanged (a traceback, exit code 1).
    A broken pipe on standard output (or error) is neither: the command ends quietly
    (:data:`EXIT_READER_GONE`). With ``-vv`` a user error is logged first with its class
    and traceback. :class:`Group` applies this around every command; a command may also
    use it itself.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("always", GtawidWarning)
        warnings.showwarning = _show_warning
        try:
            with _quiet_when_reader_gone():
                yield
        except GtawidError as e:
            log.debug("user error %s", type(e).__name__, exc_info=True)
            raise CliError(str(e)) from None
        except OSError as e:
            log.debug("user error %s", type(e).__name__, exc_info=True)
            raise CliError(os_error_message(e)) from None


class OneLineUsageError(click.UsageError):
    """A usage error shown as one line, ``Error: <message> (see 'CMD --help')``."""

    def show(self, file=None) -> None:
        where = f" (see '{self.ctx.command_path} --help')" if self.ctx is not None else ""
        msg = " ".join(self.format_message().split())
        click.echo(f"Error: {msg}{where}", err=True, file=file)


# `gtawid` alone prints the help (click >= 8.2 raises it as a usage error, exit code 2)
_HELP_AS_ERROR = getattr(click.exceptions, "NoArgsIsHelpError", ())


@contextlib.contextmanager
def _one_line_usage() -> Iterator[None]:
    try:
        yield
    except (OneLineUsageError, _HELP_AS_ERROR):
        raise
    except click.UsageError as e:
        raise OneLineUsageError(e.format_message(), e.ctx) from None


OUTPUT_PARAMS = frozenset({"out", "report", "report_path", "plot", "plot_dir", "plot_path",
                           "csv_path", "xcorr_path", "directory", "out_dir_alias"})
"""The path parameters (click's names) of the commands that name a file or folder the
command writes; every other path parameter names one it reads (:class:`Command`)."""

SAME_OUTPUT = {"directory": "out", "out_dir_alias": "out"}
"""Outputs that are two spellings of one (``export STORE DIR`` or ``--out DIR``;
``report --out-dir``): given equal, they are one output (:func:`either`)."""


class Command(click.Command):
    """A ``gtawid`` command: an empty path (``''``) given to a path argument or option
    (a :class:`click.Path`) is a usage error naming it, never taken for the current
    folder (``Path('')`` is ``.``); an output (:data:`OUTPUT_PARAMS`) that names an input
    or another output is refused before any work, even with ``--force``
    (:func:`gtawid.io.files.check_distinct_paths`)."""

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        rest = super().parse_args(ctx, args)
        outputs: dict[str, str] = {}
        inputs: dict[str, str] = {}
        for param in self.params:
            if not isinstance(param.type, click.Path):
                continue
            value = ctx.params.get(param.name)
            values = value if isinstance(value, (tuple, list)) else (value,)
            if any(v is not None and str(v) == "" for v in values):
                raise click.BadParameter("an empty path names no file or folder",
                                         ctx=ctx, param=param)
            name = (next((o for o in param.opts if o.startswith("--")), None)
                    or param.human_readable_name)
            kept = outputs if param.name in OUTPUT_PARAMS else inputs
            same = SAME_OUTPUT.get(param.name)
            if same is not None and value is not None and str(value) == str(
                    ctx.params.get(same)):
                continue                    # the other spelling of --out, given equal
            for i, v in enumerate(v for v in values if v is not None):
                kept[name if i == 0 else f"{name} ({i + 1})"] = v
        if outputs:
            from gtawid.workflows import check_distinct_paths

            if ctx.params.get("append") is True and "--out" in outputs:
                # a store added to, not replaced: it may also be read (simulate
                # --excitation S --append -o S); still no other output on it
                check_distinct_paths(outputs)
                check_distinct_paths({k: v for k, v in outputs.items() if k != "--out"},
                                     inputs)
            else:
                check_distinct_paths(outputs, inputs)
        return rest


class Group(click.Group):
    """The ``gtawid`` group: one-line usage errors, and the error boundary of
    :func:`library_errors` around every command. Its commands are of class
    :class:`Command` and its subgroups (``gtawid process``) of this class."""

    command_class = Command
    group_class = type

    def make_context(self, *args, **kwargs) -> click.Context:
        # errors in the group's own options; its --help and --version into a closed pipe
        with _one_line_usage(), _quiet_when_reader_gone():
            return super().make_context(*args, **kwargs)

    def invoke(self, ctx: click.Context):
        start = time.perf_counter()
        with _one_line_usage(), library_errors():    # a command's parsing and its run
            rv = super().invoke(ctx)
            sys.stdout.flush()              # a closed pipe fails here, not at exit
        log.debug("%s: %.3f s", ctx.invoked_subcommand, time.perf_counter() - start)
        return rv


class _Main(Group):
    """The ``gtawid`` group itself: a command's module is imported when the command is
    first wanted (each module adds its command to :data:`main`), as click's "lazily
    loading subcommands" pattern does with ``get_command`` and ``list_commands``. A look-up
    of one name imports the module of that name (``batch-report``: ``batch_report.py``)
    and, when that adds no such command, all of them; a listing (``gtawid --help``)
    imports all. So ``gtawid fit`` builds the fit command alone (a quick start-up). Read the
    commands through these two methods, not ``main.commands`` (filled as they load)."""

    group_class = Group             # a subgroup (``gtawid process``) loads nothing

    def _import(self, module: str | None = None) -> None:
        """Import the command module ``module``, or every module of this package."""
        import importlib
        import pkgutil

        names = sorted(m.name for m in pkgutil.iter_modules(__path__))
        for name in names if module is None else [n for n in names if n == module]:
            importlib.import_module(f"{__name__}.{name}")

    def get_command(self, ctx: click.Context | None, cmd_name: str):
        if cmd_name not in self.commands:
            self._import(cmd_name.replace("-", "_"))
        if cmd_name not in self.commands:
            self._import()
        return super().get_command(ctx, cmd_name)

    def list_commands(self, ctx: click.Context | None) -> list[str]:
        self._import()
        return super().list_commands(ctx)


def quiet() -> bool:
    """``gtawid -q`` was given (no status lines, no progress bar)."""
    ctx = click.get_current_context(silent=True)
    return ctx is not None and ctx.find_root().meta.get("gtawid.quiet", False)


def status(message: str) -> None:
    """Print a status line (``wrote x``) on standard error, unless ``gtawid -q``."""
    if not quiet():
        click.echo(message, err=True)


def emit(text: str, out: str | None, force: bool) -> None:
    """Print ``text`` on standard output, or write it to ``out`` (atomically, never over
    a file without ``force``) and say so in a status line."""
    if out is None:
        click.echo(text, nl=False)
        return
    from gtawid.workflows import write_text

    with library_errors():
        write_text(out, text, force)
    status(f"wrote {out}")


class _EchoHandler(logging.Handler):
    """Log records as lines on the current standard error (click's, so tests see them)."""

    def emit(self, record: logging.LogRecord) -> None:
        click.echo(self.format(record), err=True)


def experiment_names(value: str | None, option: str = "--experiments") -> list[str] | None:
    """The names of an ``--experiments A,B,...`` option (None or ``all``: all of the store)."""
    if value is None or value.strip() == "all":
        return None
    names = [v.strip() for v in value.split(",") if v.strip()]
    if not names:
        raise CliError(f"{option} must name at least one experiment, got {value!r}")
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise CliError(f"{option} names {', '.join(map(repr, dup))} more than once")
    return names


def experiments_option(what: str = "Comma-separated experiment names"):
    """The ``--experiments A,B,...`` option (parsed by :func:`experiment_names`)."""
    return click.option("--experiments", default=None, metavar="A,B,...",
                        help=f"{what}. Default: all, in store order.")


def out_option(what: str, required: bool = False, default: str = "none (print only)",
               **path):
    """The ``-o/--out`` option: the file (or folder) a command writes; ``default`` says
    in --help what happens without it."""
    more = " (required)." if required else f". Default: {default}."
    return click.option("-o", "--out", required=required, type=click.Path(**path),
                        help=what + more)


def hidden_alias(name: str, of: str):
    """An old spelling ``name`` of option ``of`` (e.g. ``--store`` of STORE), still
    accepted but not shown in --help: scripts that use it keep working."""
    dest = name.lstrip("-").replace("-", "_") + "_alias"
    return click.option(name, dest, default=None, hidden=True, type=click.Path(),
                        help=f"Old spelling of {of}.")


def either(value, alias, name: str, alias_name: str):
    """``value`` or its old spelling ``alias``; both given and different is an error."""
    if alias is not None and value is not None and str(alias) != str(value):
        raise CliError(f"{name} {value!r} and {alias_name} {alias!r} disagree: give one")
    return value if value is not None else alias


def given_by_name(rename: Mapping[str, str] | None = None) -> dict[str, str]:
    """``{parameter name: option}`` (``{"seed": "--seed"}``) of every parameter of the
    current command that the user set, on the command line or in a default map (not by
    its default), in the command's order; ``rename`` maps a parameter's name to the one
    the library knows it by (``{"plot_dir": "plot"}``)."""
    from click.core import ParameterSource

    ctx, rename = click.get_current_context(), rename or {}
    return {rename.get(p.name, p.name): next((o for o in p.opts if o.startswith("--")),
                                             p.opts[0])
            for p in ctx.command.params
            if ctx.get_parameter_source(p.name) not in (ParameterSource.DEFAULT, None)}


def given_options(*names: str) -> list[str]:
    """The options (``--seed``) of the parameters ``names`` (``seed``) that the user set
    (:func:`given_by_name`), in that order."""
    given = given_by_name()
    return [given[name] for name in names if name in given]


def refuse_unused(unused: dict[str, str]) -> None:
    """Refuse options given that would do nothing: ``unused`` maps a parameter name to
    why it does nothing here (``"--seeds"`` is read from its name). An option the user
    set counts (on the command line, or a default map), not its default."""
    given = given_by_name()      # (core's refuse_given is a room the CLI may not import)
    for name, why in unused.items():
        if name in given:
            raise CliError(f"{given[name]} does nothing {why}")


DEFAULT_MODEL_RULE = defaults.MODEL_RULE


def model_option(func):
    """The ``--model`` option: which model of a models.json (default: the file's,
    :func:`gtawid.io.models.default_model`)."""
    return click.option("--model", "model_name", default=None,
                        show_default=DEFAULT_MODEL_RULE,
                        help="Model of MODELS.json: general (the pooled model), an "
                             "experiment's name, or all (every model, in file order).")(func)


def format_option(choices: tuple[str, ...] = TABLE_FORMATS, default: str = "text",
                  help: str | None = None):
    """The ``--format`` option of what a command prints on standard output (``help``:
    instead of the list of the formats' usual meanings)."""
    return click.option("--format", "fmt", type=click.Choice(choices), default=default,
                        show_default=True,
                        help=help or "Output format: "
                        + ", ".join(_FORMAT_HELP[c] for c in choices) + ".")


_FORMAT_HELP = {"text": "text (aligned columns)", "md": "md (Markdown)",
                "csv": "csv", "latex": "latex (a booktabs table)",
                "json": "json (the same values, machine-readable)"}


def to_json(obj) -> str:
    """``obj`` as indented JSON (NaN as null; an infinity is a bug and raises):
    :func:`gtawid.report.json_text.json_text`."""
    from gtawid.report.json_text import json_text

    return json_text(obj)


def print_table(table, fmt: str, as_json=None) -> None:
    """Print a table (a DataFrame or a list of row dicts) as ``fmt``; for ``json`` print
    ``as_json`` if given (a result's ``to_dict()``), else the rows."""
    if fmt == "json":
        if as_json is None:
            as_json = table if isinstance(table, list) else table.to_dict(orient="records")
        click.echo(to_json(as_json), nl=False)
        return
    from gtawid.report.tables import render

    click.echo(render(table, fmt), nl=False)

def process_option(func):
    """The ``--process FILE`` option: the process definition (docs/formats.md,
    "Process definitions")."""
    return click.option("--process", "process_file", type=click.Path(dir_okay=False),
                        default=None, metavar="FILE",
                        help="Process definition (TOML, gtawid.process/1), or a shipped "
                             "one by name (paper1996, travel_speed): inputs and outputs "
                             "with units, operating point, permitted ranges, period. "
                             "Default: the one the data records, else the paper's (gtawid "
                             "process show). Data made under another is refused.")(func)


def lock_timeout_option(func):
    """The ``--lock-timeout`` option of every command that writes a store."""
    return click.option("--lock-timeout", type=click.FloatRange(min=0), default=60.0,
                        show_default=True, metavar="SECONDS",
                        help="Wait this long (s) for another gtawid writing the same "
                             "store (its lock .STORE.lock), then fail.")(func)


def store_write_options(func):
    """The ``--append``, ``--force`` and ``--lock-timeout`` options of every command
    that writes a store."""
    func = lock_timeout_option(func)
    func = click.option("--force", is_flag=True, default=False, show_default=True,
                        help="Overwrite an existing store; with --append, replace "
                             "experiments of the same name.")(func)
    return click.option("--append", is_flag=True, default=False, show_default=True,
                        help="Add to an existing store, keeping its experiments.")(func)


def grid_options(func=None, *, from_process: bool = True):
    """The search grid options ``--max-delay``, ``--max-order`` and ``--alpha``; with
    ``from_process`` their defaults are None (the process's ``[process.search]``, else
    :data:`gtawid.defaults.MAX_DELAY` and ``MAX_ORDER``, resolved by
    :func:`gtawid.workflows.with_grid`)."""
    if func is None:
        return lambda f: grid_options(f, from_process=from_process)
    func = click.option("--alpha", type=float, default=defaults.FTEST_ALPHA, show_default=True,
                        help="Significance level of the F-tests (criterion ftest).")(func)
    for name, what, default in (("--max-order", "Largest order M", defaults.MAX_ORDER),
                                ("--max-delay", "Largest delay d", defaults.MAX_DELAY)):
        more = (f" Default: the process's [process.search], else {default}."
                if from_process else "")
        func = click.option(name, type=int, default=None if from_process else default,
                            show_default=not from_process,
                            help=f"{what} per input channel, samples.{more}")(func)
    return func


MALLOC_HEAP_BYTES = 16 << 20
"""Arrays below this size (bytes) come from glibc's heap, not a mapping of their own
(``M_MMAP_THRESHOLD``; twice it, ``M_TRIM_THRESHOLD``, is the free heap kept):
:func:`_keep_heap`."""


@functools.cache
def _keep_heap() -> None:
    """Keep numpy's temporaries on the heap (glibc only; once per process).

    glibc maps each allocation of 128 kB or more (raised by its dynamic threshold) on
    its own and unmaps it when freed, so every array of a few MB (the search's tables,
    the gain intervals' stacks) page-faults its memory in again: about 18,000 of the
    six-experiment fit's 31,000 minor faults, 0.06 s of system time. With
    :data:`MALLOC_HEAP_BYTES` they are reused from the heap; peak memory stays the same
    (85 MB). A user's ``MALLOC_MMAP_THRESHOLD_`` or ``MALLOC_TRIM_THRESHOLD_`` wins;
    elsewhere than glibc nothing is done. The command line owns its process, as for the
    BLAS threads above.
    """
    if not sys.platform.startswith("linux") or any(
            v in os.environ for v in ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_")):
        return
    import ctypes

    try:
        libc = ctypes.CDLL(None)
        mallopt = libc.mallopt
    except (OSError, AttributeError):      # a C library without mallopt
        return
    m_trim_threshold, m_mmap_threshold = -1, -3          # glibc's malloc.h
    mallopt(m_mmap_threshold, MALLOC_HEAP_BYTES)
    mallopt(m_trim_threshold, 2 * MALLOC_HEAP_BYTES)


@functools.cache
def _no_collection_at_exit() -> None:
    """Let the interpreter's exit skip its garbage collections (once per process).

    At exit CPython collects every generation, more than once, while it tears the
    modules down: each pass traverses every object the process holds (numpy's, h5py's
    and click's modules, the command's results). After the six-experiment fit the exit
    took 63 ms of wall (min 45 of 9 fresh processes), 20 ms (min 16) with this, more
    than the fit's store reads. ``gc.freeze()`` run by ``atexit`` moves them out
    of the collector's reach first; they are still freed module by module as before, by
    their reference counts. Registered before the command imports the library, it runs
    after the exit functions the library registers (``atexit`` runs the last one first).
    The files a command writes are closed by then (every writer is a ``with`` block);
    objects left in reference cycles at exit are not collected (CPython does not promise
    ``__del__`` at exit anyway). The command line owns its process, as for the BLAS
    threads and :func:`_keep_heap`; a process that runs several commands (the tests)
    freezes once, when it ends.
    """
    import atexit
    import gc

    atexit.register(gc.freeze)


def load_workflows():
    """The library's :mod:`gtawid.workflows`, what a command calls, imported (the first
    time in this process) without the garbage collector, whose objects are then frozen
    (``gc.freeze``: the pattern the ``gc`` docs give for long-lived objects).

    Importing it builds numpy, the library's modules and their classes, about 10^5
    objects, and the collector, running every few hundred new objects, traverses those
    still young again and again: the six-experiment fit's collections took 13.6 ms of
    CPU (median of 16 fresh processes), 2.9 ms with this. What an import makes lives
    as long as the process (modules, classes, functions), so it is left out of every
    later collection; what the command makes afterwards is collected as usual. In a
    process that runs several commands (the tests) only the first import freezes.
    """
    import gc
    import importlib

    if "gtawid.workflows" in sys.modules:
        return sys.modules["gtawid.workflows"]
    enabled = gc.isenabled()
    gc.disable()
    try:
        return importlib.import_module("gtawid.workflows")
    finally:
        gc.freeze()
        if enabled:
            gc.enable()


@click.group(cls=_Main,
             context_settings={"help_option_names": ["-h", "--help"],
                               "max_content_width": 100})
@click.version_option(__version__, prog_name="gtawid")
@click.option("-v", "--verbose", count=True,
              help="Show the library's log: -v at INFO (what each step chose), -vv at DEBUG.")
@click.option("-q", "--quiet", is_flag=True,
              help="No status lines (wrote ..., timings); results, warnings and errors "
                   "still print.")
@click.pass_context
def main(ctx: click.Context, verbose: int, quiet: bool) -> None:
    """Dynamic identification of the GTAW process (Zhang, Kovacevic & Wu 1996).

    By default the paper's process: inputs welding current (A) and arc length (mm);
    outputs weld depression (pixel_y = 0.0436 mm) and top-side width (pixel_x = 0.05
    mm). Any other is a process file, given with --process (gtawid process --help).
    Typical flow:

    \b
      gtawid excite --csv design.csv          design the excitation
      gtawid simulate --excitation design.csv --out store.h5
                                              emulate the six experiments of Table 1
      gtawid load a.csv b.csv --out store.h5  or import real logs
      gtawid fit store.h5 --out models.json   delay/order search, individual + general
      gtawid rga models.json                  static gains, relative gains, pairing
      gtawid analyze models.json              inertia, delays, zeros, MA vs ARX
    """
    ctx.meta["gtawid.quiet"] = quiet
    _keep_heap()
    _no_collection_at_exit()
    level = (logging.WARNING, logging.INFO)[verbose] if verbose < 2 else logging.DEBUG
    handler = _EchoHandler()
    handler.setFormatter(logging.Formatter(
        "%(message)s" if verbose < 2 else "%(levelname)s %(name)s: %(message)s"))
    old_level = log.level
    log.addHandler(handler)
    log.setLevel(level)

    def restore() -> None:                  # a process may run several commands (tests)
        log.removeHandler(handler)
        log.setLevel(old_level)

    ctx.call_on_close(restore)

