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


def test_the_reference_has_every_command():
    text = cli_reference()
    from gtawid.cli import main
    for name in main.list_commands(None):
        assert f"## `gtawid {name}`" in text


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
    assert len((ROOT / "README.md").read_text().splitlines()) <= 220
