"""``gtawid process show|check``: print a process definition, or validate a process file
in one line per problem (exit 2 if any).

Oracles: the paper's printed process (TRANSCRIPTION.md, Sections 2 and 4), the shipped
experiments/travel_speed.toml read back by gtawid.io.process, and hand-written bad files
(one bad field each, the message each one must name).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gtawid.core.process import Process
from gtawid.io.process import read_process
from helpers import one_input_process_text, run as gtawid, write_file as _write

ROOT = Path(__file__).resolve().parents[1]
SPEED = ROOT / "experiments" / "travel_speed.toml"

GOOD = one_input_process_text()


def test_process_show_prints_the_definition_and_json_round_trips(tmp_path):
    r = gtawid("process", "show")
    assert r.exit_code == 0, r.output
    for text in ("paper1996", "current", "arc_length", "pixel_y", "105", "135", "10.5 s"):
        assert text in r.stdout, text
    r = gtawid("process", "show", str(SPEED), "--format", "json")
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert [v["name"] for v in doc["inputs"]] == ["current", "arc_length", "travel_speed"]
    assert Process.from_dict(doc) == read_process(SPEED)


@pytest.mark.parametrize("edit, needle", [
    (lambda t: t.replace('unit = "W"\n', 'unit = 5\n'),
     "process.inputs[0] (power): unit must be a string, got 5"),
    (lambda t: t.replace("power = 500.0", "power = 700.0"),
     "process.operating_point.power = 700 is outside permitted_range.power [400, 600]"),
    (lambda t: t.replace('name = "gap"', 'name = "power"'),
     "process.outputs[0]: name 'power' is used twice (inputs[0] too)"),
    (lambda t: t.replace("period = 1.0", "period = 0"), "process.period must be a number > 0"),
    (lambda t: t.replace("power = [400.0, 600.0]", "power = [600.0, 400.0]"),
     "process.permitted_range.power must be [low, high] with low < high"),
    (lambda t: t.replace("dead_time = 2.0", "dead_tme = 2.0"), "process.dead_time is missing"),
])
def test_one_bad_field_is_one_line_exit_2(tmp_path, edit, needle):
    p = _write(tmp_path, edit(GOOD))
    r = gtawid("process", "check", str(p))
    assert r.exit_code == 2
    lines = r.stderr.strip().splitlines()
    assert any(needle in line for line in lines), r.stderr
    assert all(line.startswith(f"Error: {p}: process.") for line in lines), r.stderr
    assert "Traceback" not in r.output


def test_three_problems_are_three_lines(tmp_path):
    text = (GOOD.replace('unit = "W"\n', "unit = 5\n").replace("power = 500.0", "power = 700.0")
            .replace('name = "gap"', 'name = "power"'))
    p = _write(tmp_path, text)
    r = gtawid("process", "check", str(p))
    assert r.exit_code == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 3, r.stderr
    assert ["unit must be a string" in lines[0], "used twice" in lines[1],
            "is outside permitted_range" in lines[2]] == [True] * 3
    # a command given the file stops at the first, in one line, and points to check
    r = gtawid("process", "show", str(p))
    assert r.exit_code == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "2 more problems" in r.stderr and "gtawid process check" in r.stderr


@pytest.mark.parametrize("edit, needle", [
    (lambda t: t.replace('symbol = "g"', 'symbol = "P"'),
     "process.outputs[0]: symbol 'P' is used twice (inputs[0] too)"),
    (lambda t: t.replace('unit = "W"', 'unit = "US$ per h"'), "unit must not contain '$'"),
    (lambda t: t + "[excitation]\nsamples = 400\n",
     "excitation is not a table of a process file (only format and [process]; did you "
     "mean [process.excitation]?)"),
    (lambda t: t.replace("power", "t"), "not t or measured, got 't'"),
])
def test_more_bad_fields_are_one_line_each(tmp_path, edit, needle):
    p = _write(tmp_path, edit(GOOD))
    r = gtawid("process", "check", p)
    lines = r.stderr.strip().splitlines()
    assert r.exit_code == 2 and len(lines) == 1 and needle in lines[0], r.stderr
