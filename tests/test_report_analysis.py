"""Tests of gtawid.report.analysis, the Markdown of the Section 7 analysis (``gtawid
analyze``; the analysis itself is tests/test_analysis_dynamics.py's).

Oracle: two models.json files written here whose every number is worked out by hand in
the docstrings: a 2x2 model of the paper's process (T = 0.5 s, v = 2 mm/s) and a 1x1
model of another process (T = 1 s), each row of the Markdown tables read off from them.
"""

from __future__ import annotations

import pytest
from helpers import one_input_process

from gtawid.core.model import Channel, MAModel, ModelSet, OutputModel
from gtawid.io.models import write_models
from gtawid.io.process import read_process
from gtawid.report.analysis import analysis_markdown
from gtawid.workflows import analyze


def _lines(md: str) -> list[str]:
    return md.splitlines()


@pytest.fixture(scope="module")
def paper_md(tmp_path_factory) -> str:
    ms = ModelSet({"general": MAModel({
        "depression": OutputModel({"current": Channel(3, 2, (1.0, 2.0)),
                                   "arc_length": Channel(1, 1, (-0.5,))}),
        "width": OutputModel({"current": Channel(2, 2, (2.0, 1.0)),
                              "arc_length": Channel(-1, 1, (3.0,))})})},
        operating_point={"current": 120.0, "arc_length": 3.0})
    path = write_models(tmp_path_factory.mktemp("a") / "m.json", ms.to_dict())
    return analysis_markdown(analyze(path))


def test_the_sections_in_order_and_no_store_no_why_ma(paper_md):
    heads = [ln for ln in _lines(paper_md) if ln.startswith("#")]
    assert heads == ["# Process analysis", "## Inertia", "## Delays", "## Nonminimum phase",
                     "## Coupling", "## Why MA"]
    assert "Sampling period T = 0.5 s, torch speed v = 2 mm/s (from the paper)." in paper_md
    assert paper_md.endswith("give STORE (gtawid analyze MODELS STORE).\n")


def test_delays_in_samples_seconds_and_mm_with_the_feed_through_note(paper_md):
    """delay_s = d T, delay_mm = d T v: 3 -> 1.5 s, 3 mm; 1 -> 0.5 s, 1 mm; 2 -> 1 s, 2 mm;
    -1 (a direct feed-through) -> 0 s, 0 mm, and the note says so."""
    lines = _lines(paper_md)
    for row in ("| general | depression | current | 3 | 1.5 | 3 |",
                "| general | depression | arc_length | 1 | 0.5 | 1 |",
                "| general | width | current | 2 | 1 | 2 |",
                "| general | width | arc_length | -1 | 0 | 0 |"):
        assert row in lines, row
    assert any(ln.startswith("A delay of -1 is a direct feed-through") for ln in lines)


def test_settling_times_and_zeros_read_off_the_taps(paper_md):
    """depression <- current, d 3, taps 1, 2: the step response is 1 at lag 4 (1/3 of 3)
    and 3 at lag 5, so t63 = t95 = 5 T = 2.5 s, less d T = 1.5 s: 1 s. width <- current,
    d 2, taps 2, 1: 2/3 at lag 3 (>= 0.63), 1 at lag 4: t63 1.5 s, t95 2 s; 0.5, 1 after.
    Zeros: 1 + 2 z^-1 = 0 at z = -2 (outside: nonminimum phase, and so its output);
    2 + z^-1 at z = -0.5 (inside)."""
    lines = _lines(paper_md)
    assert any(ln.startswith("| general | depression | current | 2 | 2.5 | 2.5 | 1 | 1 |")
               for ln in lines)
    assert any(ln.startswith("| general | width | current | 2 | 1.5 | 2 | 0.5 | 1 |")
               for ln in lines)
    assert "| general | depression | current | 2 | 2 | yes | yes |" in lines
    assert "| general | depression | arc_length | 1 | - | no | yes |" in lines
    assert "| general | width | current | 2 | - | no | no |" in lines


def test_coupling_gains_rga_and_niederlinski_by_hand(paper_md):
    """G = [[3, -0.5], [3, 3]] (the sums of the taps); lambda_11 = 1 / (1 - g12 g21 /
    (g11 g22)) = 1 / (1 + 1/6) = 6/7 = 0.8571; Niederlinski det G / (g11 g22) = 10.5 / 9
    = 1.167; pairing the diagonal."""
    row = next(ln for ln in _lines(paper_md.split("## Coupling")[1]) if ln.startswith("| general"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1:5] == ["3", "-0.5", "3", "3"]
    assert cells[5:9] == ["0.8571", "0.1429", "0.1429", "0.8571"]
    assert cells[9:11] == ["current->depression, arc_length->width", "1.167"]


def test_another_process_names_itself_and_leaves_out_the_papers_quantities(tmp_path):
    """T = 1 s, dead time 2 s; taps 1, 1, 1 at d 1: 2/3 at lag 3 (t63 3 s), 1 at lag 4
    (t95 4 s), less d T = 1 s: 2 and 3 s; no delay_mm, no paper time constant."""
    proc = read_process(one_input_process(tmp_path / "one.toml", inputs=("u", "u", "V"),
                                          outputs=("y", "y", "mm"), operating_point=2.0,
                                          permitted_range=(0.0, 5.0)))
    ms = ModelSet({"general": MAModel({"y": OutputModel({"u": Channel(1, 3, (1.0,) * 3)})})},
                  operating_point={"u": 2.0})
    path = write_models(tmp_path / "m.json", {**ms.to_dict(), "process": proc.to_dict()})
    md = analysis_markdown(analyze(path))
    lines = _lines(md)
    assert lines[2] == f"Process {proc.describe()}.  "
    assert "Sampling period T = 1 s (from the process definition); outputs measured from 2 s" \
        in md
    assert "| general | y | u | 3 | 3 | 4 | 2 | 3 |" in lines
    assert "| general | y | u | 1 | 1 |" in lines
    assert "delay_mm" not in md and "paper_time_constant_s" not in md
    assert "phi y/u (mm/V)" in md
