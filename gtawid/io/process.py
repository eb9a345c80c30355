"""Process files: read a process definition (TOML) and the paper's default.

A process file is a TOML whose ``[process]`` table follows the schema of
:mod:`gtawid.core.process`, with ``format = "gtawid.process/1"`` at the top; the paper's
data file (``gtawid.paper/1``, ``experiments/paper1996.toml``) is one too, and its
``[process]`` table is the default process of every command. :func:`process_file_problems`
lists every problem of a file (``gtawid process check``); :func:`read_process` raises the
first (a :class:`~gtawid.core.process.ProcessError`, exit 2 at the command line).
"""

from __future__ import annotations

import functools
import os
import re
import tomllib
from pathlib import Path
from typing import Any

from gtawid.core.process import PROCESS_FORMAT, Process, ProcessError, process_problems
from gtawid.io.shipped import PAPER_FORMAT, data_file

FORMATS = (PROCESS_FORMAT, PAPER_FORMAT)
"""The ``format`` values of a file that holds a process."""

FIELD_PREFIX = "process."
"""Problems name fields by their TOML path: ``process.inputs[0] (current): unit ...``."""

PAPER_PROCESS = "paper1996.toml"
"""The data file (``experiments/``, package data of a wheel) of the default process."""


_HEADER = re.compile(r"^[ \t]*\[\[?[ \t]*(\S[^\]]*?)[ \t]*\]", re.M)
"""A table header line and its name."""


def _process_head(text: str) -> str | None:
    """The text of a TOML document up to its first table that is neither ``[process]``
    nor one of its subtables, when every ``[process...]`` header comes before it (TOML
    lets a subtable come later); None otherwise. The paper's file holds its process
    first: its top, at 1/40 of the whole file's parse."""
    names = [(m.start(), m.group(1)) for m in _HEADER.finditer(text)]
    own = [n == "process" or n.startswith("process.") for _, n in names]
    if all(own) or not any(own):
        return None
    first_other = own.index(False)
    return None if any(own[first_other:]) else text[:names[first_other][0]]


def _table(path: Path, process_only: bool = False) -> tuple[Any, list[str]]:
    """The ``[process]`` table of a file, or None and the problems that prevent reading it.
    ``process_only``: parse the file's top alone when it holds the whole process table
    (:func:`_process_head`; the whole file when that part does not parse), and check
    nothing of the other tables (a paper file's: for :func:`paper_process`)."""
    if not path.is_file():
        return None, [f"no such file (expected a process TOML, format {PROCESS_FORMAT!r})"]
    try:
        text = path.read_text(encoding="utf-8")
        head = _process_head(text) if process_only else None
        try:
            doc = tomllib.loads(text if head is None else head)
        except tomllib.TOMLDecodeError:
            if head is None:
                raise
            doc = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        return None, [f"not valid TOML ({e})"]
    problems = []
    if doc.get("format") not in FORMATS:
        problems.append(f"format must be {PROCESS_FORMAT!r}, got {doc.get('format')!r}")
    if doc.get("format") == PROCESS_FORMAT:       # a paper file carries its other tables
        problems += [f"{k} is not a table of a process file (only format and [process]; "
                     f"did you mean [process.{k}]?)" for k in doc
                     if k not in ("format", "process")]
    if "process" not in doc:
        return None, problems + ["[process] is missing (the process definition)"]
    if not isinstance(doc["process"], dict):
        return None, problems + [f"process must be a table ([process]), got "
                                 f"{doc['process']!r}"]
    return doc["process"], problems


SHIPPED = ("paper1996", "travel_speed")
"""Processes shipped with gtawid (``experiments/NAME.toml``, package data of a wheel):
``--process NAME`` finds them from any folder."""


def resolve(path: str | os.PathLike) -> Path:
    """The file of ``--process``: the path itself, or a shipped process by its name
    (:data:`SHIPPED`) when no such file exists.

    Examples
    --------
    >>> resolve("travel_speed").name
    'travel_speed.toml'
    """
    p = Path(path)
    if not p.exists() and str(path) in SHIPPED:
        return data_file(f"{path}.toml")
    return p


def process_file_problems(path: str | os.PathLike) -> list[str]:
    """Every problem of a process file, one line each, prefixed with the file's name.

    Examples
    --------
    >>> process_file_problems(data_file(PAPER_PROCESS))
    []
    """
    p = resolve(path)
    return [f"{p}: {x}" for x in _checked(p)[1]]


def read_process(path: str | os.PathLike | None = None) -> Process:
    """The process of a file, or of a shipped process by name (:func:`resolve`); default
    the paper's (cached).

    Raises
    ------
    ProcessError
        The file is missing, not TOML, of another format, or its process has problems;
        the message is the first, with the count of the others.

    Examples
    --------
    >>> p = read_process()
    >>> p.name, p.input_names, p.output_names, p.units["current"]
    ('paper1996', ('current', 'arc_length'), ('depression', 'width'), 'A')
    """
    if path is None:
        return paper_process()
    return _read(resolve(path))


@functools.lru_cache(maxsize=1)
def paper_process() -> Process:
    """The paper's process, the ``[process]`` table of ``experiments/paper1996.toml``
    (cached), read as any process file's: the paper's other tables are not built (a
    command that needs only the default process, ``gtawid fit``, starts quicker).
    :func:`gtawid.io.paper.load_paper` checks the whole file; its ``process`` is equal.
    Only the file's top, which holds the process, is parsed (:func:`_process_head`)."""
    return _read(data_file(PAPER_PROCESS), process_only=True)


def _checked(p: Path, process_only: bool = False) -> tuple[Any, list[str]]:
    """The ``[process]`` table of a file and every problem of the file and the table
    (``process_only`` as for :func:`_table`)."""
    table, problems = _table(p, process_only)
    if table is not None:
        problems += [FIELD_PREFIX + x for x in process_problems(table)]
    return table, problems


def _read(p: Path, process_only: bool = False) -> Process:
    table, problems = _checked(p, process_only)
    if problems:
        raise ProcessError(problems, str(p))
    return Process.from_table(table, str(p))


def process_source(path: str | os.PathLike | None) -> str:
    """How messages name where a process came from: the file, or the default."""
    return str(path) if path is not None else f"the default ({PAPER_PROCESS})"


def is_default_process(process: Process | None) -> bool:
    """True for the paper's process, which stores and models files record by leaving the
    ``process`` key out (so the paper's outputs are those of versions before processes);
    False for None (an unknown process, :func:`default_process_for`)."""
    return process == paper_process()


def is_other_process(process: Process | None) -> bool:
    """True for a process that outputs must record: one given that is not the paper's
    (the paper's, and None, are recorded by leaving the ``process`` key out)."""
    return process is not None and not is_default_process(process)


def process_entry(process: Process | None) -> dict[str, Any]:
    """``{"process": definition}`` (:meth:`~gtawid.core.process.Process.to_dict`, the
    form of the key ``process`` of models.json, batch files, stores and series files) for
    a process other than the paper's; ``{}`` for the paper's or None.

    >>> process_entry(paper_process())
    {}
    >>> sorted(process_entry(read_process("travel_speed"))["process"])[:3]
    ['dead_time', 'description', 'excitation']
    """
    return {"process": process.to_dict()} if is_other_process(process) else {}


def constants_process(process: Process | None) -> Process:
    """The process whose constants a computation on data of ``process`` takes: the
    process itself, or for data of an unknown process (None) the paper's, as the versions
    before processes did (its permitted ranges scale the inputs of its names, its period
    and time constants). The one place outside a file's own key where an unknown process
    is read as the paper's (``process`` stays None, unknown, for what a file records and
    the units a table states)."""
    return paper_process() if process is None else process


def default_process_for(inputs, outputs) -> Process | None:
    """The process of data that records none: the paper's when the channels are its
    (``inputs``, ``outputs`` as sequences of names), else None (unknown)."""
    paper = paper_process()
    if (tuple(inputs), tuple(outputs)) == (paper.input_names, paper.output_names):
        return paper
    return None
