"""The documentation stays true: the CLI reference is today's ``--help``, README is a
front door whose links resolve, and every Markdown link inside docs/ points at a file
and heading that exist."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from gtawid.cli.reference import cli_reference

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md", ROOT / "CONTRIBUTING.md"]


def test_the_cli_reference_is_todays_help():
    committed = (ROOT / "docs" / "cli-reference.md").read_text()
    assert committed == cli_reference(), "docs/cli-reference.md has drifted: run `make docs`"


def _anchors(path: Path) -> set[str]:
    out, fence = set(), False
    for line in path.read_text().splitlines():
        if line.startswith("```"):
            fence = not fence
        elif not fence and line.startswith("#"):
            t = re.sub(r"[^\w\- ]", "", line.lstrip("#").strip().lower())
            out.add(t.replace(" ", "-"))
    return out


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_link_resolves(doc):
    text = re.sub(r"```.*?```", "", doc.read_text(), flags=re.S)
    bad = []
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"https?:", target):
            continue
        file, _, anchor = target.partition("#")
        path = (doc.parent / file).resolve() if file else doc
        if not path.exists() or ROOT not in path.parents and path != ROOT:
            bad.append(target)
        elif anchor and path.suffix == ".md" and anchor not in _anchors(path):
            bad.append(target)
    assert not bad, f"{doc.name}: links that do not resolve inside the repository: {bad}"


def test_readme_is_a_front_door():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 200


# ------------------------------------------------------------------ CONTRIBUTING's layout

def _layout_modules() -> set[str]:
    """The modules CONTRIBUTING.md's layout tree names, as paths under gtawid/: the
    tree is the first fenced block; an entry starts its line, a folder (``core/``) or
    comma-separated modules (``a.py, b.py``, a trailing comma going on the next line),
    nested by indentation."""
    text = (ROOT / "CONTRIBUTING.md").read_text()
    tree = re.search(r"```\n(.*?)```", text, flags=re.S).group(1)
    stack: list[tuple[int, str]] = []             # (indent, folder) of the open folders
    named = set()
    for line in tree.splitlines():
        indent = len(line) - len(line.lstrip())
        entry = re.match(r"((?:\w+\.py, )*\w+\.py,?|\w+/)(?:\s|$)", line.strip())
        if not entry:
            continue                              # a description's second line
        names = [n for n in entry.group(1).split(", ") if n]
        is_dir = names[0].endswith("/")
        while stack and stack[-1][0] >= indent:
            stack.pop()
        parent = "".join(folder for _, folder in stack)
        if is_dir:
            stack.append((indent, names[0]))
        else:
            named.update(parent + n for n in names)
    return {n.removeprefix("gtawid/") for n in named if n.startswith("gtawid/")}


def test_contributing_layout_names_every_module():
    package = ROOT / "gtawid"
    modules = {p.relative_to(package).as_posix() for p in package.rglob("*.py")
               if p.name != "__init__.py" or p.parent.name == "cli"}
    named = _layout_modules()
    assert "core/experiment.py" in named and "cli/fit.py" in named   # the parser reads it
    assert not modules - named, f"CONTRIBUTING.md's layout omits {sorted(modules - named)}"
    assert not named - modules, f"CONTRIBUTING.md's layout names {sorted(named - modules)}, " \
        "which do not exist"


# ------------------------------------------------------- pointers a reader can follow

TEXTS = DOCS + [ROOT / "CHANGELOG.md"]
OUTSIDE = re.compile(r"(?<![\w.])(?:/work/|/tmp/)|(?<![\w./(])\.\./")


def _outside_paths(text: str) -> list[str]:
    """Paths in ``text`` that leave the repository: /work/, /tmp/, or a ``../`` that is
    not a Markdown link's target. A plain-text path in these files is read from the
    repository's root (as ``experiments/paper1996.toml`` is), so its ``../`` is outside;
    a link ``](../X)`` is read from the file's folder, and test_every_link_resolves
    checks that it stays inside."""
    return [f"{n}: {line[m.start():m.start() + 40]}"
            for n, line in enumerate(text.splitlines(), 1) for m in OUTSIDE.finditer(line)]


@pytest.mark.parametrize("doc", TEXTS, ids=lambda p: p.name)
def test_no_path_outside_the_repository(doc):
    bad = _outside_paths(doc.read_text())
    assert not bad, f"{doc.name}: paths outside the repository: {bad}"


def _docstrings(path: Path) -> list[str]:
    """The module, class and function docstrings of a Python file."""
    import ast

    tree = ast.parse(path.read_text())
    kinds = (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)
    return [d for n in ast.walk(tree) if isinstance(n, kinds)
            if (d := ast.get_docstring(n))]


SOURCES = sorted(p for folder in ("gtawid", "tests", "benchmarks")
                 for p in (ROOT / folder).rglob("*.py") if p != Path(__file__).resolve())


def test_no_docstring_or_data_file_points_outside_the_repository():
    """Docstrings (of the package, the tests and the benchmarks) and the data files of
    experiments/ name where things are inside the repository: an oracle typed from a
    paper names the paper, not a path on the machine that typed it."""
    bad = [f"{p.relative_to(ROOT)}: {b}" for p in SOURCES for d in _docstrings(p)
           for b in _outside_paths(d)]
    bad += [f"{p.relative_to(ROOT)}: {b}" for p in sorted((ROOT / "experiments").glob("*"))
            if p.suffix in (".toml", ".json") for b in _outside_paths(p.read_text())]
    assert not bad, f"paths outside the repository: {bad}"


def test_the_outside_path_check_can_fail():
    text = ("in ../shared/notes, section 1.7; see /work/main (abc)\nand /tmp/x.h5; "
            "[ok](../CHANGELOG.md), experiments/a.toml, results/figures/x.png\n")
    assert [b[:11] for b in _outside_paths(text)] == ["1: ../share", "1: /work/ma",
                                                       "2: /tmp/x.h"]


def _readme_pointers(text: str) -> list[str]:
    """``README, "Section"`` / ``README: Section`` / ``see README`` pointers whose section
    is not a heading of README.md (a bare ``see README`` or ``(README)`` always fails: it
    names no section)."""
    headings = {re.sub(r"\s+", " ", h).strip().lower() for h in
                re.findall(r"^#+ (.*)$", (ROOT / "README.md").read_text(), flags=re.M)}
    text = re.sub(r"\s+", " ", text)
    bad = [m.group(0) for m in re.finditer(r"\bsee README\b(?![.\w/#])|\(README\)", text)]
    for m in re.finditer(r"\bREADME(?:, \"([^\"]+)\"|: ([A-Z][\w -]+?)[).;,])", text):
        section = (m.group(1) or m.group(2)).strip().lower()
        if section not in headings:
            bad.append(m.group(0))
    return bad


@pytest.mark.parametrize("doc", TEXTS, ids=lambda p: p.name)
def test_readme_pointers_name_a_readme_heading(doc):
    bad = _readme_pointers(doc.read_text())
    assert not bad, f"{doc.name}: pointers to README sections that do not exist: {bad}"


def test_help_points_at_no_vanished_readme_section():
    bad = _readme_pointers(cli_reference())
    assert not bad, f"--help points at README sections that do not exist: {bad}"


def test_the_readme_pointer_check_can_fail():
    assert _readme_pointers('(format x, see README); README, "Process definitions"; '
                            "(README: Gain intervals and model selection). (README)") == [
        "see README", "(README)", 'README, "Process definitions"',
        "README: Gain intervals and model selection)"]
    assert _readme_pointers('README, "Install and the two commands"') == []


# ------------------------------------------------------------ no history in the docs

HISTORY = re.compile(r"\bissues? \d+|\bthe issue's|\bround \d|this session|other sessions",
                     re.I)


def _history(text: str) -> list[str]:
    return [m.group(0) for m in HISTORY.finditer(re.sub(r"\s+", " ", text))]


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_the_docs_say_what_is_not_how_it_came(doc):
    bad = _history(doc.read_text())
    assert not bad, f"{doc.name}: history wording (CHANGELOG.md is the history): {bad}"


def test_the_history_check_can_fail():
    assert _history("before issue 21's change; round 2 (Issue\n20); other sessions; "
                    "issues 21, 22; at the issue's 2x; this session") == [
        "issue 21", "round 2", "Issue 20", "other sessions", "issues 21", "the issue's",
        "this session"]
    assert _history("the tissue 3 rounds; around 5 s; the issue tracker") == []


# --------------------------------- the generated pages: results.md and performance.md

from gtawid.cli import docs_pages  # noqa: E402  (beside the reference's import above)


def test_results_md_is_todays_results():
    committed = (ROOT / "docs" / "results.md").read_text()
    assert committed == docs_pages.results_page(), \
        "docs/results.md has drifted from results/: run `make docs`"


def test_performance_md_carries_todays_bench_summary():
    committed = (ROOT / "docs" / "performance.md").read_text()
    assert committed == docs_pages.performance_page(), \
        "docs/performance.md has drifted from results/bench.md: run `make docs`"
