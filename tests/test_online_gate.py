"""The one innovation gate (gtawid.online.gate) and its two users.

Oracles: hand-computed cases (a MAD and its threshold, an RMS started from a prior), and
the rule written out here as a plain loop with the scale computed by numpy from the
history (``np.median`` of the last window; the mean-square recursion from the prior),
through which the on-line identification's gate and the controllers' measurement gate
must give the same admit/reject decisions as their own code.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gtawid.control.gate import MeasurementGate
from gtawid.core.seeds import noise_stream
from gtawid.errors import GtawidError
from gtawid.online.gate import (FORGETTING, K_SIGMA, PATIENCE, PRIOR_K_SIGMA, PRIOR_WARMUP,
                                WARMUP, WINDOW, InnovationGate, RMSScale)
from gtawid.online.realtime import OnlineSettings


def _rule(es, k, warmup, patience, sigma_of):
    """The rule as written in the docs: decisions for the innovations ``es``."""
    seen, admitted, decisions, streak = [], [], [], 0
    for e in es:
        s = sigma_of(seen, admitted)
        if len(seen) < warmup or abs(e) <= k * s or s == 0:
            streak, ok = 0, True
        else:
            streak += 1
            ok = streak > patience
        seen.append(abs(e))
        if ok:
            admitted.append(abs(e))
        decisions.append(ok)
    return decisions


def _mad(window):
    return lambda seen, _: 1.482602218505602 * np.median(seen[-window:]) if seen else math.nan


def _rms(s0, f):
    def sigma(_, admitted):
        ms = s0 ** 2
        for n, a in enumerate(admitted):
            w = max(1 - f, 1 / (n + 2))
            ms = (1 - w) * ms + w * a * a
        return math.sqrt(ms)
    return sigma


def _innovations():
    """Noise with a spike, a run of 5 outliers and a level change."""
    e = noise_stream(7, 0).normal(size=160)
    e[60] = 1e6
    e[90:95] = 25.0
    e[130:] += 12.0
    return e


def test_a_mad_and_its_threshold_by_hand():
    gate = InnovationGate(k_sigma=5.0, window=5, warmup=3, patience=3)
    assert all(gate.admit(x) for x in (1.0, -2.0, 3.0, 4.0, -5.0))
    # |e| = 1 2 3 4 5: median 3, sigma 1.4826 x 3 = 4.44781, threshold 22.2390
    assert gate.sigma == pytest.approx(4.447806655516806, rel=1e-12)
    assert not gate.admit(22.24)          # refused, and it joins the window: 2 3 4 5 22.24
    assert gate.sigma == pytest.approx(1.482602218505602 * 4, rel=1e-12)   # 5.93041
    assert gate.admit(-29.65)             # inside 5 x 5.93041 = 29.652
    # window 3 4 5 22.24 29.65: median 5, sigma 7.41301, threshold 37.0651
    assert not gate.admit(37.07)
    assert (gate.n_seen, gate.n_rejected, gate.n_opened) == (8, 2, 0)


def test_an_rms_from_the_prior_by_hand():
    gate = InnovationGate(6.0, warmup=0, patience=3, scale=RMSScale(1.0, 0.98))
    assert gate.admit(0.5)                # w = 1/2: ms = 0.5 + 0.5 x 0.25 = 0.625
    assert gate.admit(-2.0)               # w = 1/3: ms = 0.625 x 2/3 + 4/3 = 1.75
    assert gate.sigma == pytest.approx(math.sqrt(1.75))
    assert not gate.admit(8.0)            # 8 > 6 sqrt(1.75) = 7.937; ms unchanged
    assert gate.sigma == pytest.approx(math.sqrt(1.75))
    assert gate.admit(7.9)                # w = 1/4: ms = 1.75 x 3/4 + 62.41 / 4 = 16.915
    assert gate.sigma == pytest.approx(math.sqrt(16.915))
    with pytest.raises(GtawidError, match="sigma must be a finite number >= 0"):
        RMSScale(math.nan)


def test_both_users_decide_by_the_one_rule():
    es = _innovations()
    online = OnlineSettings().make_gate()                   # the on-line identification's
    got_online = [online.admit(e) for e in es]
    assert got_online == _rule(es, K_SIGMA, WARMUP, PATIENCE, _mad(WINDOW))
    screen = MeasurementGate([1.0])                           # a controller's, one output
    got_control = [bool(screen.screen(np.array([e]), np.zeros(1))[0]) for e in es]
    assert got_control == _rule(es, PRIOR_K_SIGMA, PRIOR_WARMUP, PATIENCE,
                                _rms(1.0, FORGETTING))
    # the spike is refused by both and counted; a persisting change is let through
    for got, count in ((got_online, online.n_rejected), (got_control, screen.gated[0])):
        assert not got[60] and got[-1]
        assert count == got.count(False)
    # and the same gate, given the controller's scale, is the controller's decisions
    same = InnovationGate(PRIOR_K_SIGMA, warmup=PRIOR_WARMUP, scale=RMSScale(1.0))
    assert [same.admit(e) for e in es] == got_control


def test_the_screen_gates_each_output_on_its_own_scale():
    g = MeasurementGate([1.0, 10.0], warmup=0)
    ok = g.screen(np.array([9.0, 9.0]), np.zeros(2))        # 9 > 6 x 1, 9 < 6 x 10
    assert ok.tolist() == [False, True] and g.gated.tolist() == [1, 0]
    assert g.screen(np.array([0.0, 5.0]), None).all()         # no prediction: no innovation
    assert g.screen(np.array([np.inf, 0.0]), np.array([np.nan, 0.0])).all()
    assert g.gated.tolist() == [1, 0] and [x.n_seen for x in g.gates] == [1, 2]
