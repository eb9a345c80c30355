"""Tests of gtawid.online.follow, a growing CSV log read line by line into an on-line
stream (``gtawid online --follow``, whose command is tests/test_cli_online.py's).

Oracles: a second OnlineStream fed by hand the numbers written in the log (NaN where an
output cell is empty), which the followed stream must match step by step; the 1-based
line numbers and times counted by hand in the log; hand-made faults (a time that does not
increase, a short line, a cut last line, a cell that is no number, a missing column, no
header), each a one-line DataFileError naming the source and the line.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from gtawid.core.model import Channel, MAModel, OutputModel
from gtawid.errors import DataFileError, GtawidWarning
from gtawid.online.follow import follow
from gtawid.online.realtime import OnlineSettings, OnlineStream

MODEL = MAModel({"y": OutputModel({"u": Channel(1, 2, (2.0, 0.5))}, intercept=1.0)})


def _stream() -> OnlineStream:
    return OnlineStream(MODEL, {"u": 3.0}, "rls", OnlineSettings("rls", horizon=3))


def test_each_line_feeds_the_stream_as_the_numbers_written_would():
    """Columns in another order and one more ignored, a BOM, a blank line, a missing
    output: (t, line) and every step equal a stream fed (u, y) by hand."""
    lines = ["\ufeffnote,y,t,u\n", "a,,0.0,3.5\n", "b,1.2,0.5,2.0\n", "\n",
             "c,4.0,1.0,3.0\n", "d,2.5,1.5,4.0\n"]
    got = list(follow(lines, _stream(), "log.csv", period=0.5))
    assert [(s.t, s.line) for s in got] == [(0.0, 2), (0.5, 3), (1.0, 5), (1.5, 6)]
    by_hand = _stream()
    for s, (u, y) in zip(got, [(3.5, math.nan), (2.0, 1.2), (3.0, 4.0), (4.0, 2.5)]):
        want = by_hand.step([u], [y])
        assert s.step.k == want.k and dict(s.step.measured) == dict(want.measured)
        np.testing.assert_array_equal(s.step.params["y"], want.params["y"])
        np.testing.assert_array_equal(s.step.predictions["y"], want.predictions["y"])
    assert [s.step.measured["y"] for s in got] == [False, True, True, True]


@pytest.mark.parametrize("lines, fragment", [
    (["t,u,y\n", "0,3,1\n", "0.5,3,1\n", "0.5,3,1\n"],
     "log.csv line 4: time 0.5 s is not greater than the previous 0.5 s"),
    (["t,u,y\n", "0,3,1\n", "0.5,3\n"], "log.csv line 3: 2 fields, the header has 3 "
                                        "(truncated line?)"),
    (["t,u,y\n", "0,3,1\n", "0.5,3,1.2"], "log.csv line 3: input ended before the end of "
                                          "this line"),
    (["t,u,y\n", "0,3,1\n", "0.5,three,1\n"], "log.csv line 3: column 'u'"),
    (["t,y\n", "0,1\n"], "log.csv line 1: no column 'u'"),
    ([], "log.csv: empty input"),
])
def test_a_bad_log_is_one_line_naming_the_source_and_line(lines, fragment):
    with pytest.raises(DataFileError) as err:
        list(follow(lines, _stream(), "log.csv"))
    assert fragment in str(err.value) and "\n" not in str(err.value)


def test_the_samples_before_a_fault_have_been_fed():
    steps = follow(["t,u,y\n", "0,3,1\n", "0.5,3,1\n", "0.4,3,1\n"], _stream(), "log.csv")
    assert [next(steps).line, next(steps).line] == [2, 3]
    with pytest.raises(DataFileError, match="line 4"):
        next(steps)


def test_another_period_warns_once():
    lines = ["t,u,y\n"] + [f"{t},3,1\n" for t in (0.0, 1.0, 2.0, 3.0)]     # at 1 s, not 0.5
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert len(list(follow(lines, _stream(), "log.csv", period=0.5))) == 4
    said = [str(w.message) for w in caught if issubclass(w.category, GtawidWarning)]
    assert len(said) == 1 and said[0].startswith("log.csv line 3: sampled 1 s after")


def test_columns_other_than_the_models_are_refused():
    with pytest.raises(DataFileError, match="not the model's inputs and outputs u, y"):
        list(follow(["t,v,y\n"], _stream(), "log.csv", columns=("v", "y")))
