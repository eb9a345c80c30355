"""Tests of gtawid.sim.plants: the stepping MA plant of the closed loop and its scenarios.

Oracles: :func:`gtawid.sim.ma_plant.simulate_experiment` (the open-loop plant, computed by
convolution) for the stepping plant; the seam formula and the drift ramp by hand.
"""

from __future__ import annotations

import numpy as np
import pytest

from gtawid.io.paper import load_paper
from gtawid.sim.ma_plant import simulate_experiment
from gtawid.sim.plants import MAPlant
from gtawid.sim.scenarios import load_scenarios

PAPER = load_paper()


def test_stepping_plant_matches_the_open_loop_simulation():
    rng = np.random.default_rng(0)
    u = np.vstack([rng.uniform(105, 135, 200), rng.uniform(1, 5, 200)])
    for e in ("1", "6"):
        want = simulate_experiment(PAPER, e, u, plant="individual", seam=False,
                                   noise=False).outputs
        pl = MAPlant(PAPER.individual[e], PAPER, noise=False, process=PAPER.process)
        got = np.array([pl.step(*u[:, k]) for k in range(199)]).T
        assert np.isnan(got[2]).all()
        m = np.isfinite(want[:, 1:])
        assert np.array_equal(np.isfinite(got[:2]), m)
        assert np.abs(got[:2][m] - want[:, 1:][m]).max() < 1e-12


def test_scenario_effect_follows_the_seam_formula():
    sc = load_scenarios()["gas-step"]
    pl = MAPlant(PAPER.individual["1"], PAPER, scenario=sc, noise=False,
                 process=PAPER.process)
    for _ in range(199):
        y = pl.step(130.0, 3.0)
    # at the end: dv = 5 - 10 = -5 l/min; h = b0 + 0.4 dv + (1 + 0.02 dv) * 10 A * phi11
    m = PAPER.individual["1"].outputs["depression"]
    phi = m.channels["current"].static_gain
    assert y[0] == pytest.approx(m.intercept_for(None) - 2.0 + 0.9 * 10 * phi, abs=1e-12)


def test_drift_adds_to_the_arc_length():
    sc = load_scenarios()["arc-drift-gas-step"]
    pl = MAPlant(PAPER.individual["2"], PAPER, scenario=sc, noise=False,
                 process=PAPER.process)
    assert pl.input_offset[1, 100] == pytest.approx(0.5)        # 50 s of a 100 s ramp
