"""The layering rules of the package, checked in fresh interpreters.

``gtawid.core`` does no I/O and imports no h5py, pandas or matplotlib; only
``gtawid.report`` imports matplotlib (no other room, cli/ and workflows.py included);
``analysis/``, ``sim/``, ``online/`` and ``control/`` open no files (they import no reader
of :mod:`gtawid.io` and no h5py); every module imports only the rooms its row of
CONTRIBUTING.md's table allows, and no private name of another module (neither imported,
``from m import _x``, nor used as an attribute, ``obj._x``); no code outside ``io`` reads
no process as the paper's; a command module uses one function of :mod:`gtawid.workflows`.
"""

from __future__ import annotations

import ast
import functools
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import NamedTuple

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "gtawid"


@pytest.fixture(scope="module")
def loaded() -> list[set[str]]:
    """The top-level packages in ``sys.modules`` of one fresh interpreter after it imports
    the core modules, then after it imports h5py too (the second listing shows that the
    check would see a heavy import: h5py, one of the three, ~0.25 s of CPU where pandas
    took ~0.7; one start-up serves both, ~0.3 s of CPU each)."""
    show = "print(' '.join(sorted(sys.modules)))"
    code = ("import sys; import gtawid.core, gtawid.core.model, gtawid.core.experiment, "
            f"gtawid.core.regressors; {show}; import h5py; {show}")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, check=True, timeout=60).stdout.splitlines()
    assert len(out) == 2, out
    return [{m.split(".")[0] for m in line.split()} for line in out]


def test_core_imports_no_h5py_pandas_or_matplotlib(loaded):
    core = loaded[0]
    assert not {"h5py", "pandas", "matplotlib"} & core, core
    assert "numpy" in core                        # the check itself can see modules


def test_the_check_would_see_a_heavy_import(loaded):
    assert "h5py" in loaded[1]


class _Parsed(NamedTuple):
    """What the tests read of a module's syntax tree."""

    doc: str | None
    imports: set[str]
    gtawid_imports: list[tuple[str, list[str], int]]
    no_process: list[tuple[int, str]]
    private_attributes: list[tuple[int, str]]


@functools.cache
def _parsed(path: Path) -> _Parsed:
    """A file's syntax tree, parsed once per process and read once: five tests of this
    file read each module (parsing them all is ~0.5 s of CPU; the trees themselves are not
    kept: ~200,000 nodes that every later full garbage collection of the worker would
    walk)."""
    tree = ast.parse(path.read_text())
    nodes = _import_nodes(tree)
    return _Parsed(ast.get_docstring(tree), _imports_in(nodes), _gtawid_imports(path, nodes),
                   _no_process_places(tree), _private_attributes(tree))


def _import_nodes(tree: ast.Module) -> list[ast.Import | ast.ImportFrom]:
    """Every import statement of a syntax tree, at import time or in a function."""
    return [node for node in ast.walk(tree) if isinstance(node, (ast.Import, ast.ImportFrom))]


def _imports_in(nodes: list[ast.Import | ast.ImportFrom]) -> set[str]:
    """The module names import statements import."""
    names = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def _imports(path: Path) -> set[str]:
    """The module names a file imports, anywhere."""
    return _parsed(path).imports


def _code(path: Path, source: str | None = None) -> str:
    """The source (of ``path``, or ``source``) without doctest lines (examples may load
    the paper)."""
    text = path.read_text() if source is None else source
    return "\n".join(line for line in text.splitlines()
                     if not line.lstrip().startswith((">>>", "...")))


def _modules(room: str) -> list[Path]:
    return sorted((PACKAGE / room).glob("*.py"))


MODULES = sorted(PACKAGE.rglob("*.py"))


PACKAGE_ROOMS = sorted({p.parent.relative_to(PACKAGE).as_posix() for p in MODULES})


def _in_room(room: str) -> list[Path]:
    """The modules of gtawid/<room>/ (``.``: the package's own)."""
    return [p for p in MODULES if p.parent.relative_to(PACKAGE).as_posix() == room]


# The checks of every module run one test per room, each naming every module that fails
# (the ~300 modules x checks were a test each: pytest's own cost per test, ~1.5 ms in one
# process and more through pytest-xdist, was most of what they cost).

def _matplotlib_imports(paths: list[Path]) -> dict[str, list[str]]:
    """The matplotlib modules each file of ``paths`` imports (anywhere), if any."""
    bad = {str(p.relative_to(ROOT)): sorted(m for m in _imports(p)
                                            if m.split(".")[0] == "matplotlib")
           for p in paths}
    return {k: v for k, v in bad.items() if v}


@pytest.mark.parametrize("room", sorted(set(PACKAGE_ROOMS) - {"report"}))
def test_only_report_imports_matplotlib(room):
    """Every room but report/ (the package's own modules, workflows.py among them, cli/,
    online/, control/ too)."""
    assert not _matplotlib_imports(_in_room(room))


def test_of_report_only_its_figures_import_matplotlib():
    """report.tables is a leaf room of its own (results' ``summary()`` use it): no
    matplotlib; the figure modules of report/ do import it (so the check sees one)."""
    report = _matplotlib_imports(_in_room("report"))
    assert "gtawid/report/plots.py" in report, report
    assert not {k for k in report if _room(_module_name(ROOT / k)) != "report"}, report


def _opens_files(path: Path, source: str | None = None) -> list[str]:
    """What of a module of a room without I/O (analysis/, sim/, online/, control/) reads
    a file: an import of a reader, a call that opens one, a packaged-constants loader
    given a path."""
    readers = {"h5py", "gtawid.io.store", "gtawid.io.logs", "gtawid.io.models",
               "gtawid.io.files", "gtawid.io.series", "gtawid.io.batch", "gtawid.workflows"}
    if source is None:
        imports = _imports(path) | {m for m, _, _ in _gtawid_imports(path)}
        code = _code(path)
    else:
        nodes = _import_nodes(ast.parse(source))
        imports = _imports_in(nodes) | {m for m, _, _ in _gtawid_imports(path, nodes)}
        code = _code(path, source)
    bad = [f"{path.name} imports {m}" for m in sorted(imports & readers)]
    bad += [f"{path.name} calls {call}" for call in ("open(", "read_text(",
                                                     "read_experiments(", "read_csv(")
            if call in code]
    # the packaged constants (the paper's, the physics plant's) may be the default of a
    # parameter, read without a path; a file the user names is read by gtawid.io/workflows
    bad += [f"{path.name} calls {loader}PATH)" for loader in ("load_paper(", "load_physics(")
            if code.count(loader) != code.count(f"{loader})")]
    return bad


@pytest.mark.parametrize("room", ["analysis", "sim", "online", "control"])
def test_rooms_without_io_open_no_files(room):
    """CONTRIBUTING.md: analysis/ and sim/ take objects and open no file, online/ and
    control/ do no I/O (the packaged constants, read without a path, they may)."""
    bad = [b for p in _modules(room) for b in _opens_files(p)]
    assert not bad, bad


def test_the_io_check_sees_each_form():
    src = ("import h5py\nfrom gtawid.io import store\nfrom ..io.logs import read_log\n\n"
           "def f(p):\n    return open(p), load_paper(p), load_paper()\n")
    bad = _opens_files(PACKAGE / "online" / "fake.py", src)
    assert bad == ["fake.py imports gtawid.io.logs", "fake.py imports gtawid.io.store",
                   "fake.py imports h5py", "fake.py calls open(",
                   "fake.py calls load_paper(PATH)"], bad


# --- the table of rooms (CONTRIBUTING.md) -------------------------------------------------

def _table(marker: str) -> list[list[list[str]]]:
    """The rows of the Markdown table after ``<!-- marker`` in CONTRIBUTING.md: per cell,
    the names it writes in backquotes (not those of a remark in parentheses or after a
    colon)."""
    text = (ROOT / "CONTRIBUTING.md").read_text()
    body = text.split(f"<!-- {marker}", 1)[1].split("<!-- /", 1)[0]
    rows = [line for line in body.splitlines() if line.startswith("|")][2:]
    return [[re.findall(r"`([^`]+)`", re.sub(r"\(.*?\)|: .*", "", cell))
             for cell in row.strip().strip("|").split("|")] for row in rows]


def _rooms() -> dict[str, set[str]]:
    rooms = {}
    for cells in _table("layers:"):
        for room in cells[0]:
            rooms[room] = set(cells[1])
    return rooms


ROOMS = _rooms()
EXCEPTIONS = {(cells[0][0], cells[1][0]) for cells in _table("layer exceptions:")}


def _module_name(path: Path) -> str:
    """``gtawid.io.paper`` of gtawid/io/paper.py, ``gtawid.io`` of its ``__init__``."""
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _room(module: str) -> str | None:
    """The longest room of the table that names ``module`` (``gtawid`` for the package's
    own names)."""
    if module == "gtawid":
        return "gtawid"
    sub = module[len("gtawid."):]
    names = [r for r in ROOMS if r != "*" and (sub == r or sub.startswith(r + "."))]
    return max(names, key=len) if names else None


@functools.cache
def _is_module(name: str) -> bool:
    rel = Path(*name.split("."))
    return (ROOT / rel).with_suffix(".py").is_file() or (ROOT / rel / "__init__.py").is_file()


def _gtawid_imports(path: Path, nodes: list[ast.Import | ast.ImportFrom] | None = None
                    ) -> list[tuple[str, list[str], int]]:
    """``(module, names, line)`` of every import of the package in a file (or of its
    import statements ``nodes``, read as that file's), at import time or inside a
    function; relative imports resolved, ``from gtawid import workflows`` read as the
    module ``gtawid.workflows``."""
    if nodes is None:
        return _parsed(path).gtawid_imports
    here = _module_name(path)
    package = here if path.name == "__init__.py" else here.rpartition(".")[0]
    out = []
    for node in nodes:
        if isinstance(node, ast.Import):
            out += [(a.name, [], node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            module = node.module or ""
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([module] if module else []))
            names = [a.name for a in node.names]
            subs = [n for n in names if _is_module(f"{module}.{n}")]
            out += [(f"{module}.{n}", [], node.lineno) for n in subs]
            rest = [n for n in names if n not in subs]
            if rest or not subs:
                out.append((module, rest, node.lineno))
    return [(m, n, line) for m, n, line in out if m == "gtawid" or m.startswith("gtawid.")]


def _violations(path: Path, source: str | None = None) -> list[str]:
    here = _module_name(path)
    room = _room(here)
    allowed = {room} | ROOMS.get(room, set()) | ROOMS["*"]
    bad = []
    nodes = None if source is None else _import_nodes(ast.parse(source))
    for module, names, line in _gtawid_imports(path, nodes):
        key = (str(path.relative_to(PACKAGE)), module[len("gtawid."):])
        if _room(module) not in allowed and key not in EXCEPTIONS:
            bad.append(f"{path.relative_to(ROOT)}:{line}: room {room!r} imports {module} "
                       f"(room {_room(module)!r})")
        private = [n for n in names if n.startswith("_") and not n.startswith("__")]
        if private and module != here:
            bad.append(f"{path.relative_to(ROOT)}:{line}: imports the private "
                       f"{', '.join(private)} of {module}")
    return bad


@pytest.mark.parametrize("room", PACKAGE_ROOMS)
def test_every_module_imports_only_what_its_room_may(room):
    lost = [str(p.relative_to(ROOT)) for p in _in_room(room)
            if _room(_module_name(p)) not in ROOMS]
    assert not lost, f"{lost}: in no room of CONTRIBUTING.md's table"
    bad = [v for p in _in_room(room) for v in _violations(p)]
    assert not bad, "\n".join(bad)


def test_the_rooms_form_no_circle():
    graph = {r: ROOMS[r] - {r} - ROOMS["*"] for r in ROOMS if r != "*"}
    assert set().union(*graph.values()) <= set(graph), "the table names an unknown room"
    done: set[str] = set()

    def visit(room: str, path: tuple[str, ...]) -> None:
        assert room not in path, f"circle: {' -> '.join(path + (room,))}"
        if room not in done:
            for r in graph[room]:
                visit(r, path + (room,))
            done.add(room)

    for room in graph:
        visit(room, ())


def test_every_exception_is_still_needed():
    seen = {(str(p.relative_to(PACKAGE)), m[len("gtawid."):])
            for p in MODULES for m, _, _ in _gtawid_imports(p)}
    assert not EXCEPTIONS - seen, f"no longer imported: {EXCEPTIONS - seen}"


def _is_private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def _private_attributes(source: str | ast.Module) -> list[tuple[int, str]]:
    """``(line, expression)`` of every use of a private attribute (``obj._name``: one
    leading underscore, not a dunder) that the module does not define itself, other than
    on ``self``, ``cls`` or ``super()``. A module defines the names of its functions,
    classes and methods, of what it assigns (``_x = ...``, ``self._x = ...``, a class's
    ``_x: int``) and of ``setattr(self, "_x", ...)`` / ``object.__setattr__``: so
    ``model._input_terms(...)`` in a module that did not define ``_input_terms`` is
    seen, whichever module's it is (gtawid's or a third party's)."""
    tree = ast.parse(source) if isinstance(source, str) else source
    defined: set[str] = set()
    uses = []
    own = ("self", "cls")
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            defined.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign, ast.AugAssign)):
            for target in (node.targets if isinstance(node, ast.Assign) else [node.target]):
                for part in ast.walk(target):
                    if isinstance(part, ast.Name):
                        defined.add(part.id)
                    elif (isinstance(part, ast.Attribute) and isinstance(part.value, ast.Name)
                          and part.value.id in own):
                        defined.add(part.attr)
        elif (isinstance(node, ast.Call) and len(node.args) >= 2
              and isinstance(node.args[1], ast.Constant) and isinstance(node.args[1].value, str)
              and (isinstance(node.func, ast.Name) and node.func.id == "setattr"
                   or isinstance(node.func, ast.Attribute) and node.func.attr == "__setattr__")):
            defined.add(node.args[1].value)
        if isinstance(node, ast.Attribute) and _is_private(node.attr) and not (
                isinstance(node.value, ast.Name) and node.value.id in own
                or isinstance(node.value, ast.Call) and isinstance(node.value.func, ast.Name)
                and node.value.func.id == "super"):
            uses.append((node.lineno, node.col_offset, node.attr, ast.unparse(node.value)))
    return [(line, f"{value}.{name}") for line, _, name, value in sorted(uses)
            if name not in defined]


# Private attributes of a third party that a module may use, each with why: none of them
# is gtawid's (a private name of gtawid is used only in the module that defines it).
PRIVATE_ATTRIBUTES_ALLOWED = {
    # os._exit is the documented exit without clean-up, for a worker whose parent died
    ("ident/executor.py", "os._exit"),
    # Dask's own flag that its forkserver preload list is set (so it keeps gtawid's)
    ("ident/executor.py", "distributed.utils._forkserver_preload_set"),
}


@pytest.mark.parametrize("room", PACKAGE_ROOMS)
def test_no_module_uses_a_private_attribute_of_another(room):
    bad = [f"{p.relative_to(ROOT)}:{line}: {expr}" for p in _in_room(room)
           for line, expr in _parsed(p).private_attributes
           if (p.relative_to(PACKAGE).as_posix(), expr) not in PRIVATE_ATTRIBUTES_ALLOWED]
    assert not bad, ("a private name used as an attribute outside the module that "
                     "defines it (make it public, or list a third party's with why): "
                     + ", ".join(bad))


def test_every_allowed_private_attribute_is_still_used():
    seen = {(p.relative_to(PACKAGE).as_posix(), expr)
            for p in MODULES for _, expr in _parsed(p).private_attributes}
    assert not PRIVATE_ATTRIBUTES_ALLOWED - seen, PRIVATE_ATTRIBUTES_ALLOWED - seen


def test_the_private_attribute_check_sees_each_form():
    src = ("class A:\n"
           "    _n: int = 0\n"
           "    def _own(self):\n"
           "        self._cache = 1\n"
           "        return self._cache, cls._n, super()._own(), other._own()\n"
           "def f(model, b):\n"
           "    b._n = 2\n"
           "    return model._input_terms(1), store._lock, b._n, model.__class__\n")
    assert _private_attributes(src) == [(8, "model._input_terms"), (8, "store._lock")]


def test_the_check_sees_a_violation():
    """A core module importing io, a function importing a private name: both seen."""
    fake = PACKAGE / "core" / "model.py"
    src = ("def f():\n    from gtawid.io.models import read_models\n"
           "    from gtawid.ident.search import _trim\n")
    bad = _violations(fake, src)
    assert len(bad) == 3 and "room 'core' imports gtawid.io.models" in bad[0], bad
    assert "private _trim" in bad[2], bad


@pytest.mark.parametrize("room", PACKAGE_ROOMS)
def test_every_module_says_what_it_owns(room):
    bad = [str(p) for p in _in_room(room)
           if not (_parsed(p).doc and len(_parsed(p).doc.split()) >= 5)]
    assert not bad, f"no module docstring: {bad}"


# --- no process means unknown, never the paper's (CONTRIBUTING.md) -------------------------

def _names_process(node: ast.AST) -> bool:
    """``process``, ``proc``, ``x.process`` or ``x["process"]``."""
    if isinstance(node, ast.Name):
        return node.id in ("process", "proc")
    if isinstance(node, ast.Attribute):
        return node.attr == "process"
    return (isinstance(node, ast.Subscript) and isinstance(node.slice, ast.Constant)
            and node.slice.value == "process")


def _is_papers(node: ast.AST) -> bool:
    """``paper_process()``, ``paper.process`` or ``load_paper().process``."""
    if isinstance(node, ast.Call):
        return isinstance(node.func, ast.Name) and node.func.id == "paper_process"
    return isinstance(node, ast.Attribute) and node.attr == "process" and (
        isinstance(node.value, ast.Name) and node.value.id == "paper"
        or isinstance(node.value, ast.Call) and isinstance(node.value.func, ast.Name)
        and node.value.func.id == "load_paper")


def _is_none(node: ast.AST) -> bool:
    return isinstance(node, ast.Constant) and node.value is None


PROCESS_TESTS = ("is_default_process", "is_other_process", "constants_process")
"""The functions of gtawid.io.process that test a process against the paper's (None is
neither) or give the paper's for None: each call outside io is a place of the table."""


def _tests_process(node: ast.AST) -> bool:
    """A call of one of :data:`PROCESS_TESTS` (by name or as ``module.name``)."""
    if not isinstance(node, ast.Call):
        return False
    f = node.func
    return (f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute)
            else None) in PROCESS_TESTS


def _no_process_places(source: str | ast.Module) -> list[tuple[int, str]]:
    """``(line, function)`` of every test of a process for None (``process is None``,
    ``is not None``, a call's ``process=None``), every ``process or paper_process()`` and
    every call of :data:`PROCESS_TESTS` in a source text or syntax tree, the function
    named as ``Class.method`` (``<module>`` at the top)."""
    out = []

    def visit(node: ast.AST, scope: tuple[str, ...]) -> None:
        for child in ast.iter_child_nodes(node):
            inner = scope
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                inner = scope + (child.name,)
            if (isinstance(child, ast.Compare) and _names_process(child.left)
                    and all(isinstance(o, (ast.Is, ast.IsNot)) for o in child.ops)
                    and all(map(_is_none, child.comparators))
                    or isinstance(child, ast.BoolOp) and isinstance(child.op, ast.Or)
                    and any(map(_names_process, child.values[:-1]))
                    and _is_papers(child.values[-1])
                    or isinstance(child, ast.keyword) and child.arg == "process"
                    and _is_none(child.value)
                    or _tests_process(child)):
                out.append((child.lineno, ".".join(scope) or "<module>"))
            visit(child, inner)

    visit(ast.parse(source) if isinstance(source, str) else source, ())
    return out


NO_PROCESS = {(cells[0][0], cells[1][0]) for cells in _table("no-process places:")}


def test_no_code_outside_io_reads_no_process_as_the_papers():
    """Outside gtawid/io a process is resolved (the paper's is a Process io reads) or None
    meaning unknown, at the places CONTRIBUTING.md lists with what None means there."""
    found: dict[tuple[str, str], list[int]] = {}
    for path in MODULES:
        rel = path.relative_to(PACKAGE)
        if rel.parts[0] != "io":
            for line, function in _parsed(path).no_process:
                found.setdefault((rel.as_posix(), function), []).append(line)
    new = [f"gtawid/{f}:{lines[0]} ({fn})" for (f, fn), lines in sorted(found.items())
           if (f, fn) not in NO_PROCESS]
    assert not new, ("a test for no process outside gtawid/io (let io resolve the file's "
                     "process, or pass the Process in; else list the place with what None "
                     "means there in CONTRIBUTING.md): " + ", ".join(new))
    stale = sorted(NO_PROCESS - set(found))
    assert not stale, f"no longer tests for no process; remove from CONTRIBUTING.md: {stale}"


def test_the_no_process_check_sees_each_form():
    src = ("def f(process, e, ctx):\n"
           "    a = None if e.process is None else 1\n"
           "    b = process or paper_process()\n"
           "    class C:\n"
           "        def g(self):\n"
           "            return self.process is not None, ctx['process'] or paper.process\n"
           "    read(process=None)\n"
           "    x = is_other_process(process), io.is_default_process(e.process)\n"
           "    y = constants_process(process), is_process(process)\n"
           "    return process is e, process == None, process or other()\n")
    assert _no_process_places(src) == [(2, "f"), (3, "f"), (6, "f.C.g"), (6, "f.C.g"),
                                       (7, "f"), (8, "f"), (8, "f"), (9, "f")]


# --- a command calls one function of workflows (CONTRIBUTING.md: cli/) ---------------------

def _workflow_names(path: Path) -> set[str]:
    """The names of :mod:`gtawid.workflows` a module uses: ``workflows.X`` and ``from
    gtawid.workflows import X``."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                and node.value.id == "workflows"):
            names.add(node.attr)
        elif isinstance(node, ast.ImportFrom) and node.module == "gtawid.workflows":
            names |= {a.name for a in node.names}
    return names


SEVERAL_WORKFLOW_CALLS = {
    "__init__.py": {"write_text",                        # emit: a file instead of stdout
                    "check_distinct_paths"},             # Command: no output is an input
    "chain.py": {"check_writable", "write_text"},        # the reproduction chain's steps
    "process.py": {"process_check", "run_process_show"},  # 2 commands, one call each
}
"""The command modules that still use more than one name of workflows (the list only
shrinks: a module that uses one, or other names, fails until it is updated)."""


def test_every_command_calls_one_workflow_function():
    found = {p.name: _workflow_names(p) for p in _in_room("cli")}
    several = {k: v for k, v in found.items() if len(v) > 1 or k in SEVERAL_WORKFLOW_CALLS}
    assert several == SEVERAL_WORKFLOW_CALLS, several
    assert found["control.py"] == {"run_control"}
