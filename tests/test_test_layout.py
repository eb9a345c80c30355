"""The tests are named by what they test (CONTRIBUTING.md, "Tests: where the tests of X are").

Every module of ``gtawid/`` (but ``__init__.py`` and ``__main__.py``) has a test module of
its name: ``tests/test_<room>_<module>*.py`` for ``gtawid/<room>/<module>.py`` (so
``tests/test_cli_<cmd>*.py`` for the command ``gtawid/cli/<cmd>.py``) and
``tests/test_<module>*.py`` for a top-level ``gtawid/<module>.py``, unless
:data:`NO_TEST_MODULE` says why not. Every ``tests/test_*.py`` names a module that way, or
a subject across modules listed in :data:`CROSS_CUTTING`. Both tables only shrink: an
entry whose module gained a test module, or that no longer matches a file, fails too.
The oracle of the checks themselves is a small made-up tree whose faults are known.
"""

from __future__ import annotations

from fnmatch import fnmatch
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# gtawid/<path> -> why it has no tests/test_<room>_<module>*.py (yet).
NO_TEST_MODULE: dict[str, str] = {}

# tests/<pattern> -> the subject across modules that it tests.
CROSS_CUTTING = {
    "test_cli_main.py": "the gtawid group (gtawid/cli/__init__.py): version, every help",
    "test_cli_boundary.py": "the command line's boundary: library errors, -q/-v",
    "test_cli_defaults.py": "the defaults a user takes without options, across commands",
    "test_cli_intervals.py": "rga --intervals and fit --estimator, end to end",
    "test_cli_lagzero.py": "fit --min-lag 0 and every reader of a lag-0 models.json",
    "test_cli_quiet.py": "status lines on stderr, silenced by gtawid -q",
    "test_cli_refusals_*.py": "bad input refused in one line, exit 2, across commands",
    "test_cli_startup.py": "what a command imports at start-up",
    "test_cli_vocabulary.py": "the same words for the same options in every command",
    "test_process_*.py": "one step (sim, analysis, loop, cli, real data) under any process",
    "test_online_robust.py": "on-line estimation that cannot be corrupted: estimators, "
                             "gate and the command together",
    "test_realdata_baselines.py": "benchmarks/realdata.py (make realdata)",
    "test_packaging.py": "the wheel and the installed package",
    "test_full_disk.py": "a full disk is a one-line message, in every writer",
    "test_workers_exit.py": "workers never outlive their command",
    "test_reproducible.py": "the same command twice writes the same bytes",
    "test_docs.py": "docs/ and README match the code",
    "test_docs_tutorial.py": "docs/tutorial.md prints what the commands print",
    "test_layers.py": "CONTRIBUTING.md's layering rules",
    "test_test_layout.py": "the tests' names (this file)",
}


def _prefix(module: Path, package: Path) -> str:
    """``test_<room>_<module>`` of ``gtawid/<room>/<module>.py``."""
    return "test_" + "_".join(module.relative_to(package).with_suffix("").parts)


def _modules(package: Path) -> list[Path]:
    return sorted(p for p in package.rglob("*.py")
                  if p.name not in ("__init__.py", "__main__.py"))


def _names(prefix: str, stem: str) -> bool:
    return stem == prefix or stem.startswith(prefix + "_")


def layout_problems(package: Path, tests: Path, no_test_module: dict[str, str],
                    cross_cutting: dict[str, str]) -> list[str]:
    """Every fault of the layout, one line each (empty: the layout holds)."""
    stems = sorted(p.stem for p in tests.glob("test_*.py"))
    prefixes = {}
    for m in _modules(package):
        prefixes[m.relative_to(package).as_posix()] = _prefix(m, package)
    problems = []
    for rel, prefix in prefixes.items():
        has = any(_names(prefix, s) for s in stems)
        if not has and rel not in no_test_module:
            problems.append(f"gtawid/{rel} has no tests/{prefix}*.py (move its tests there, "
                            "or say why in NO_TEST_MODULE)")
        if has and rel in no_test_module:
            problems.append(f"gtawid/{rel} has tests/{prefix}*.py now: remove it from "
                            "NO_TEST_MODULE")
    for rel in sorted(set(no_test_module) - set(prefixes)):
        problems.append(f"NO_TEST_MODULE lists gtawid/{rel}, which does not exist")
    for s in stems:
        if not any(_names(p, s) for p in prefixes.values()) \
                and not any(fnmatch(s + ".py", pat) for pat in cross_cutting):
            problems.append(f"tests/{s}.py names no module of gtawid/ and no subject of "
                            "CROSS_CUTTING")
    for pat in cross_cutting:
        if not any(fnmatch(s + ".py", pat) for s in stems):
            problems.append(f"CROSS_CUTTING lists tests/{pat}, which matches no file")
    return problems


def test_every_module_has_a_test_module_of_its_name_and_every_test_module_a_subject():
    problems = layout_problems(ROOT / "gtawid", ROOT / "tests", NO_TEST_MODULE,
                               CROSS_CUTTING)
    assert not problems, "\n".join(problems)


def test_the_check_finds_each_fault_of_a_made_up_tree(tmp_path):
    """A package with a room module, a command and a top-level module, and tests naming
    two of them, one aspect, one listed subject and one stray file: the faults found are
    exactly those built in."""
    pkg, tests = tmp_path / "gtawid", tmp_path / "tests"
    for rel in ("__init__.py", "__main__.py", "core/__init__.py", "core/model.py",
                "cli/__init__.py", "cli/fit.py", "workflows.py", "errors.py"):
        (pkg / rel).parent.mkdir(parents=True, exist_ok=True)
        (pkg / rel).write_text("")
    tests.mkdir()
    for name in ("test_core_model.py", "test_core_model_io.py", "test_workflows_x.py",
                 "test_full_disk.py", "test_leftovers.py", "test_core_mode.py"):
        (tests / name).write_text("")
    listed = {"errors.py": "classes only", "core/model.py": "stale", "sim/gone.py": "gone"}
    subjects = {"test_full_disk.py": "a subject", "test_never_*.py": "matches nothing"}
    assert layout_problems(pkg, tests, listed, subjects) == [
        "gtawid/cli/fit.py has no tests/test_cli_fit*.py (move its tests there, or say why "
        "in NO_TEST_MODULE)",
        "gtawid/core/model.py has tests/test_core_model*.py now: remove it from "
        "NO_TEST_MODULE",
        "NO_TEST_MODULE lists gtawid/sim/gone.py, which does not exist",
        "tests/test_core_mode.py names no module of gtawid/ and no subject of CROSS_CUTTING",
        "tests/test_leftovers.py names no module of gtawid/ and no subject of CROSS_CUTTING",
        "CROSS_CUTTING lists tests/test_never_*.py, which matches no file",
    ]
