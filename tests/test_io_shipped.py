"""Tests of gtawid.io.shipped: where the TOMLs shipped with gtawid are read from, and the
``format`` of the paper's data file (that the wheel carries them is tests/test_packaging.py's).

Oracles: a made-up tree, a package folder ``gtawid/io`` beside an ``experiments/`` folder,
with and without the wheel's copy in ``gtawid/data/``: the path expected is written out by
hand for each; the ``format`` key of experiments/paper1996.toml read with tomllib.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from gtawid.io import shipped

ROOT = Path(__file__).resolve().parents[1]


def test_the_wheels_copy_comes_first_else_the_checkouts(tmp_path, monkeypatch):
    (tmp_path / "gtawid" / "io").mkdir(parents=True)
    (tmp_path / "experiments").mkdir()
    (tmp_path / "experiments" / "a.toml").write_text("x = 1\n")
    monkeypatch.setattr(shipped, "__file__", str(tmp_path / "gtawid" / "io" / "shipped.py"))
    assert shipped.data_file("a.toml") == tmp_path / "experiments" / "a.toml"
    (tmp_path / "gtawid" / "data").mkdir()
    (tmp_path / "gtawid" / "data" / "a.toml").write_text("x = 2\n")
    assert shipped.data_file("a.toml") == tmp_path / "gtawid" / "data" / "a.toml"
    # a name the wheel does not carry is still looked for in the checkout
    assert shipped.data_file("b.toml") == tmp_path / "experiments" / "b.toml"


def test_in_the_checkout_every_shipped_toml_is_the_experiments_file():
    if (ROOT / "gtawid" / "data").exists():
        pytest.skip("a built gtawid/data/ in the checkout: its copies come first")
    names = sorted(p.name for p in (ROOT / "experiments").glob("*.toml"))
    assert "paper1996.toml" in names
    for name in names:
        assert shipped.data_file(name) == ROOT / "experiments" / name


def test_paper_format_is_the_format_of_the_papers_file():
    with open(ROOT / "experiments" / "paper1996.toml", "rb") as f:
        assert tomllib.load(f)["format"] == shipped.PAPER_FORMAT
