"""Camera faults in the closed loop: dropout, spike, frozen frame; the measurement gate.

Oracles: hand-made sequences for the sensor and the gate (the expected samples written
out); for the loop, the permitted ranges (105-135 A, 1-5 mm), the fault windows of
experiments/scenarios.toml (4 s dropout = 8 samples, 5 s frozen = 10, one spike) and the
same run without the fault (common random numbers: the same noise).
"""

from __future__ import annotations

import numpy as np
import pytest

from helpers import assert_user_error, run

from gtawid.control.controllers import CONTROLLERS
from gtawid.control.gate import MeasurementGate
from gtawid.control.study import Models, control_run
from gtawid.errors import ControlError
from gtawid.io.paper import load_paper
from gtawid.sim.scenarios import Fault, FaultySensor, load_faults, load_scenarios

PAPER = load_paper()
MODELS = Models.from_paper(PAPER)
ALL = ("frozen", "dropout", "spike")


def test_sensor_applies_each_fault_by_hand():
    faults = [Fault("d", "dropout", "", 1.0, 1.0), Fault("f", "frozen", "", 3.0, 1.0),
              Fault("s", "spike", "", 5.0, 0.5, ("width",), 10.0)]
    sensor = FaultySensor(faults, 0.5, [1.0, 2.0])
    y = np.array([[k, 10.0 * k] for k in range(12)], float)
    got = np.array([sensor.read(k, y[k]) for k in range(12)])
    assert np.isnan(got[2:4]).all()                          # 1.0 <= t < 2.0
    assert (got[6:8] == y[5]).all()                          # frozen at the frame of k = 5
    assert got[10].tolist() == [10.0, 100.0 + 10 * 2.0]      # +10 sigma of the width
    keep = [0, 1, 4, 5, 8, 9, 11]
    assert (got[keep] == y[keep]).all()
    assert sensor.counts == {"dropout": 2, "frozen": 2, "spike": 1}


def test_gate_rejects_a_spike_not_a_level_change():
    g = MeasurementGate([1.0], warmup=2, max_run=3)
    pred = np.zeros(1)
    seq = [0.3, -0.2, 8.0, 0.1, 9.0, 9.0, 9.0, 9.0, 9.1]
    ok = [bool(g.screen(np.array([v]), pred)[0]) for v in seq]
    # warm-up accepts the first two; 8 is gated; a run of 9s is gated 3 times, then let
    # through (and the scale grows with it: 9.1 then passes)
    assert ok == [True, True, False, True, False, False, False, True, True]
    assert g.gated.tolist() == [4]


def test_gate_finds_a_repeated_frame_stale():
    g = MeasurementGate([1.0, 1.0])
    a = np.array([1.0, 2.0])
    assert np.array_equal(g.fresh(a), a)
    assert np.isnan(g.fresh(a.copy())).all() and g.stale == 1
    assert np.array_equal(g.fresh(a + 1e-12), a + 1e-12)


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_every_fault_keeps_the_inputs_in_range_and_is_recorded(controller):
    r = control_run("individual:3", "gas-step", controller, paper=PAPER, process=PAPER.process,
                    models=MODELS,
                    seed=3, faults=ALL)
    assert np.isfinite(r.inputs).all()
    assert np.all((r.inputs[0] >= 105) & (r.inputs[0] <= 135))
    assert np.all((r.inputs[1] >= 1) & (r.inputs[1] <= 5))
    m = r.metrics
    assert (m["fault_dropout_samples"], m["fault_frozen_samples"],
            m["fault_spike_samples"]) == (8, 10, 1)
    assert m["gated_b"] >= 1 and m["stale_frames"] == 10
    assert [f["name"] for f in r.attrs["scenario"]["faults"]] == list(ALL)
    assert np.isnan(r.sensed[:2, 80:88]).all()               # the dropout, 40-44 s
    assert all(np.isfinite(m[f"recovery_{s}_fault3"]) for s in "hb")   # it recovers


def test_a_gated_spike_leaves_the_estimator_and_the_score_alone():
    kw = dict(paper=PAPER, models=MODELS, seed=3, process=PAPER.process)
    clean = control_run("individual:3", "gas-step", "adaptive-decoupling", **kw)
    spiked = control_run("individual:3", "gas-step", "adaptive-decoupling",
                         faults=("spike",), **kw)
    k = 120                                                   # the spike at 60 s
    assert spiked.sensed[1, k] - spiked.outputs[1, k] == pytest.approx(
        10 * PAPER.individual["3"].outputs["width"].sigma)
    assert spiked.metrics["gated_b"] == 1
    # ungated, the estimate of b0 would move by its gain times 161 pixel_x; gated it
    # only misses one ordinary sample
    d = np.abs(spiked.estimates["b0"][1, k:] - clean.estimates["b0"][1, k:]).max()
    assert d < 1.0
    assert spiked.metrics["rms_b"] == pytest.approx(clean.metrics["rms_b"], rel=0.02)


def test_unknown_fault_and_faults_file():
    with pytest.raises(ControlError, match="fault must be one of dropout, spike, frozen"):
        load_scenarios()["none"].with_faults(["smoke"])
    assert set(load_faults()) == {"dropout", "spike", "frozen"}
    assert_user_error(run("control", "--fault", "smoke"), "fault must be one of")


def test_cli_runs_a_fault(tmp_path):
    from gtawid.io.series import read_series

    res = run("control", "--plant", "general", "--fault", "spike", "--format", "json",
              "--out", tmp_path / "run.h5")
    assert res.exit_code == 0, res.output
    assert '"gated_b": 1' in res.stdout and '"fault_spike_samples": 1' in res.stdout
    g = read_series(tmp_path / "run.h5", "gtawid.control/1").groups["run"]
    d = g.data["sensed"] - g.data["outputs"]
    assert np.nonzero(np.nan_to_num(d[1]))[0].tolist() == [120]          # 60 s
    assert g.attrs["scenario"]["faults"][0]["kind"] == "spike"
