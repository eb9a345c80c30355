"""Settling and recovery times of the closed-loop metrics, against hand-computed cases.

Oracle: the arithmetic written beside each case (a 5-sample moving RMS, the band twice
the RMS of the last 20 samples).
"""

from __future__ import annotations

import numpy as np
import pytest

from gtawid.control.closed_loop import moving_rms, settling_metrics, settling_time
from gtawid.control.study import Models, control_run
from gtawid.io.paper import load_paper

T = 0.5


def case() -> tuple[np.ndarray, np.ndarray]:
    """Error 3 for k < 10, 0.5 after, a one-sample spike of 3 at k = 30; 60 samples."""
    e = np.full(60, 0.5)
    e[:10] = 3.0
    e[30] = 3.0
    return np.arange(60) * T, e


def test_moving_rms_by_hand():
    # window ending at k = 11: three 3s and two 0.5s -> sqrt((3*9 + 2*0.25)/5)
    r = moving_rms(case()[1])
    assert np.isnan(r[:4]).all()
    assert r[11] == pytest.approx(np.sqrt((3 * 9 + 2 * 0.25) / 5), abs=1e-12)
    assert r[14] == pytest.approx(0.5, abs=1e-12)


def test_settling_and_recovery_by_hand():
    t, e = case()
    # final RMS (k = 40..59) = 0.5, band 1.0: a window holding one 3 has mean square
    # >= (9 + 4 * 0.25) / 5 = 2 > 1, so the first window inside is k = 10..14: 7.0 s
    m = settling_metrics(t, e, close=0, events=(15.0,), symbol="x")
    assert m["settle_x"] == 7.0
    # the spike at k = 30 (t = 15 s, the event) is in the windows ending at 30..34;
    # k = 35 is the first inside again: 2.5 s after the event
    assert m["recovery_x_event1"] == 2.5
    # without the event the spike breaks the settling, which is then k = 35: 17.5 s
    assert settling_metrics(t, e, close=0, events=(), symbol="x")["settle_x"] == 17.5


def test_settling_time_zero_and_never():
    t = np.arange(20) * T
    e = np.ones(20)
    assert settling_time(t, e, 5.0, np.inf, band=1.0) == 0.0         # inside from the start
    e[-1] = 5.0
    assert np.isnan(settling_time(t, e, 0.0, np.inf, band=1.0))      # out at the end


def test_settling_time_varies_across_controllers():
    """Not pinned to a floor (t10_b is 2.0 s in every run of results/control.md)."""
    paper = load_paper()
    models = Models.from_paper(paper)
    got = {c: control_run("individual:3", "none", c, paper=paper, process=paper.process,
                          models=models,
                          seed=1).metrics for c in ("adaptive-decoupling", "pi")}
    assert got["adaptive-decoupling"]["t10_b"] == got["pi"]["t10_b"] == 2.0
    settle = [m["settle_b"] for m in got.values()]
    assert all(np.isfinite(settle)) and len(set(settle)) == 2 and min(settle) > 2.0
