"""Tests of gtawid.report.process, the text and Markdown of a process definition (``gtawid
process show``, whose command is tests/test_cli_process.py's).

Oracle: a one-input process file written here (helpers.one_input_process) with known
names, units, operating point, range, period and dead time, and its optional search and
excitation tables: each row and line expected is written out by hand from those values.
"""

from __future__ import annotations

from pathlib import Path

from helpers import one_input_process

from gtawid.io.process import read_process
from gtawid.report.process import process_rows, process_text

TABLES = '[process.search]\nmax_delay = 4\nmax_order = 2\n[process.excitation]\nkind = "prbs"\n'


def _process(tmp_path: Path, extra: str = ""):
    return read_process(one_input_process(tmp_path / "one.toml", operating_point=450.0,
                                          permitted_range=(400.0, 650.0), period=0.5,
                                          dead_time=10.5, extra=extra))


def test_one_row_per_input_and_output_with_the_inputs_range(tmp_path):
    assert process_rows(_process(tmp_path)) == [
        {"role": "input", "name": "power", "symbol": "P", "unit": "W",
         "operating_point": 450.0, "low": 400.0, "high": 650.0, "description": "the input"},
        {"role": "output", "name": "gap", "symbol": "g", "unit": "mm",
         "operating_point": None, "low": None, "high": None, "description": "the output"}]


def test_markdown_has_the_heading_the_timing_the_rows_and_the_tables(tmp_path):
    p = _process(tmp_path, TABLES)
    lines = process_text(p, markdown=True).splitlines()
    assert lines[0] == f"# Process `one` ({p.digest})"
    assert "period T = 0.5 s; dead time before the first measurement 10.5 s" in lines
    assert "| input | power | P | W | 450 | 400 | 650 | the input |" in lines
    assert "| output | gap | g | mm | - | - | - | the output |" in lines
    assert lines[-2:] == ["", "search grid: max_delay = 4, max_order = 2"]
    assert "excitation defaults: kind = prbs" in lines


def test_text_names_the_process_and_leaves_out_absent_tables(tmp_path):
    p = _process(tmp_path)
    text = process_text(p)
    lines = text.splitlines()
    assert lines[0] == f"process one ({p.digest})"          # no description: no ": "
    assert lines[2] == "period T = 0.5 s; dead time before the first measurement 10.5 s"
    assert [ln.split() for ln in lines if ln.split()[:1] in (["input"], ["output"])] == [
        ["input", "power", "P", "W", "450", "400", "650", "the", "input"],
        ["output", "gap", "g", "mm", "-", "-", "-", "the", "output"]]
    assert "search grid" not in text and "excitation defaults" not in text
    assert text.endswith("\n") and not text.endswith("\n\n")
