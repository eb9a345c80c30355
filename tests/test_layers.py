"""The layering rules of the package, checked in fresh interpreters.

``gtawid.core`` does no I/O and imports no h5py, pandas or matplotlib; only
``gtawid.report`` imports matplotlib; ``analysis/`` and ``sim/`` open no files (they
import no reader of :mod:`gtawid.io` and no h5py).
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "gtawid"


def _loaded_after(statement: str) -> set[str]:
    code = f"{statement}; import sys; print(' '.join(sorted(sys.modules)))"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, check=True).stdout.split()
    return {m.split(".")[0] for m in out}


def test_core_imports_no_h5py_pandas_or_matplotlib():
    loaded = _loaded_after("import gtawid.core, gtawid.core.model, gtawid.core.experiment, "
                           "gtawid.core.regressors")
    assert not {"h5py", "pandas", "matplotlib"} & loaded, loaded
    assert "numpy" in loaded                      # the check itself can see modules


def test_the_check_would_see_a_heavy_import():
    assert "pandas" in _loaded_after("import gtawid.core, pandas")


def _imports(path: Path, top_level: bool = False) -> set[str]:
    """The module names a file imports: at import time (``top_level``) or anywhere."""
    tree = ast.parse(path.read_text())
    nodes = tree.body if top_level else ast.walk(tree)
    names = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def _code(path: Path) -> str:
    """The source without doctest lines (examples may load the paper)."""
    return "\n".join(line for line in path.read_text().splitlines()
                     if not line.lstrip().startswith((">>>", "...")))


def _modules(room: str) -> list[Path]:
    return sorted((PACKAGE / room).glob("*.py"))


@pytest.mark.parametrize("path", [p for r in ("core", "ident", "analysis", "sim", "io",
                                              "studies") for p in _modules(r)],
                         ids=lambda p: f"{p.parent.name}/{p.name}")
def test_only_report_imports_matplotlib(path):
    assert not {m for m in _imports(path) if m.split(".")[0] == "matplotlib"}


@pytest.mark.parametrize("path", _modules("analysis") + _modules("sim"),
                         ids=lambda p: f"{p.parent.name}/{p.name}")
def test_analysis_and_sim_open_no_files(path):
    readers = {"h5py", "gtawid.io.store", "gtawid.io.logs", "gtawid.io.models",
               "gtawid.io.files", "gtawid.workflows"}
    bad = _imports(path) & readers
    assert not bad, f"{path.name} imports {bad}"
    code = _code(path)
    for call in ("open(", "read_text(", "read_experiments(", "read_csv("):
        assert call not in code, f"{path.name} calls {call}"
    # the packaged constants (the paper's, the physics plant's) may be the default of a
    # parameter, read without a path; a file the user names is read by gtawid.io/workflows
    for loader in ("load_paper(", "load_physics("):
        assert code.count(loader) == code.count(f"{loader})"), \
            f"{path.name} calls {loader}PATH)"


@pytest.mark.parametrize("room, below", [
    ("core", {"core"}), ("ident", {"core", "ident"}),
    ("sim", {"core", "sim", "io.paper", "io.physics_params"}),   # packaged constants
    ("analysis", {"core", "ident", "analysis"}),
    ("online", {"core", "ident", "analysis", "sim", "online"}),
    # the controllers' estimators and innovation gate are the on-line identification's
    ("control", {"core", "ident", "analysis", "sim", "online", "control",
                 "io.paper", "io.process"}),                       # packaged constants
])
def test_rooms_import_only_from_below(room, below):
    """At import time; a few documented convenience methods (``ModelSet.load``/``save``,
    ``AnalysisReport.markdown``/``write_figures``, ``Identification.save``, the results'
    ``summary()``, a batch task reading its own chunk of the store) import the
    room that does the work inside the method."""
    for path in _modules(room):
        for m in _imports(path, top_level=True):
            if m.startswith("gtawid.") and m != "gtawid.errors":
                sub = m[len("gtawid."):]
                assert any(sub == b or sub.startswith(b + ".") for b in below), \
                    f"{room}/{path.name} imports {m}"


@pytest.mark.parametrize("path", sorted(PACKAGE.rglob("*.py")),
                         ids=lambda p: str(p.relative_to(PACKAGE)))
def test_every_module_says_what_it_owns(path):
    doc = ast.get_docstring(ast.parse(path.read_text()))
    assert doc and len(doc.split()) >= 5, f"{path} has no module docstring"
