"""Tests of gtawid.core.process: the process definition's identifiers and the problems it names.

Oracles: hand-written expectations (the identifier each name maps to, the problem each bad
field gives). The process file's reading and checking are tested in test_io_process.py.
"""

from __future__ import annotations


from gtawid.core.process import identifier, process_problems


def test_identifiers_and_the_problems_left():
    assert identifier("Heater power") == "Heater_power"
    assert identifier("  flow (l/min) ") == "flow_l_min"
    table = {"name": "x", "period": 1.0, "dead_time": 0.0,
             "inputs": [{"name": "a b"}, {"name": "a-b"}], "outputs": [{"name": "%%"}],
             "operating_point": {"a b": 0.0, "a_b": 1.0},
             "permitted_range": {"a b": [1.0, -1.0]}}
    problems = process_problems(table)
    assert any("name 'a_b' is used twice" in x for x in problems), problems
    assert any("outputs[0] (%%): name must hold an ASCII letter or digit, and" in x for x in problems)
    assert any("permitted_range.a b must be [low, high]" in x for x in problems)
