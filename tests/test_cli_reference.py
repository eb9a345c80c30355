"""Tests of gtawid.cli.reference, the command-line reference made from ``--help``
(docs/cli-reference.md; that the committed file is today's is tests/test_docs.py's).

Oracle: the gtawid group's own list of commands, each of which must have its section.
"""

from __future__ import annotations

from gtawid.cli.reference import cli_reference


def test_the_reference_has_every_command():
    text = cli_reference()
    from gtawid.cli import main
    for name in main.list_commands(None):
        assert f"## `gtawid {name}`" in text
