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


def _settle_by_hand(r, o: int) -> float:
    """The settling time of output ``o`` of a run without events, brute force: the
    error of the true output where measured; the band twice the RMS of its last 20
    errors from the closing; at each sample k the RMS of errors k-4..k; the first
    sample from which every later one is inside, in seconds after the closing."""
    err = np.where(np.isfinite(r.outputs[o]), r.clean[o] - r.setpoint[o], np.nan)
    tail = [e for e in err[r.close:] if np.isfinite(e)][-20:]
    band = 2 * np.sqrt(np.mean(np.square(tail)))
    inside = [k >= 4 and all(np.isfinite(err[k - 4:k + 1]))
              and np.sqrt(np.mean(err[k - 4:k + 1] ** 2)) <= band
              for k in range(r.close, err.size)]
    assert inside[-1]
    last_out = max((i for i, ok in enumerate(inside) if not ok), default=-1)
    return (last_out + 1) * T


def test_settling_time_varies_across_controllers():
    """On one noisy run per controller: ``settle_b`` equals the brute-force settling
    time (:func:`_settle_by_hand`) and is not pinned to a floor (the two controllers
    differ, both above 2 s), where ``t10_b`` is at its floor: the first full 5-sample
    window ends 4 samples (2.0 s) after the closing (in every run of
    results/control.md)."""
    paper = load_paper()
    models = Models.from_paper(paper)
    runs = {c: control_run("individual:3", "none", c, paper=paper, process=paper.process,
                           models=models, seed=1) for c in ("adaptive-decoupling", "pi")}
    got = {c: r.metrics for c, r in runs.items()}
    assert got["adaptive-decoupling"]["t10_b"] == got["pi"]["t10_b"] == (5 - 1) * T
    for c, r in runs.items():
        assert got[c]["settle_b"] == pytest.approx(_settle_by_hand(r, 1), abs=1e-12)
        assert got[c]["settle_h"] == pytest.approx(_settle_by_hand(r, 0), abs=1e-12)
    settle = [m["settle_b"] for m in got.values()]
    assert len(set(settle)) == 2 and min(settle) > 2.0
