"""Tests of gtawid.sim.welds, welds simulated on a true moving-average model of any process
(``gtawid simulate --process``, whose runs are tests/test_process_sim.py's).

Oracles: a one-input process and a two-tap model whose welds are written out by hand
(y(k) = b0 + 2 u'(k-2) + 0.5 u'(k-3), u' the deviation from the operating point, NaN
before the dead time); a pooled model's intercepts, one per weld name; the weld numbers
after a store's names counted by hand; hand-made bad models, each a PlantError.
"""

from __future__ import annotations

import numpy as np
import pytest

from gtawid.core.model import Channel, MAModel, OutputModel
from gtawid.core.process import Process
from gtawid.errors import PlantError
from gtawid.sim.welds import next_weld, simulate_welds, weld_model

PROCESS = Process.from_table({
    "name": "one", "period": 1.0, "dead_time": 2.0,
    "inputs": [{"name": "u", "symbol": "u", "unit": "V", "description": "drive"}],
    "outputs": [{"name": "y", "symbol": "y", "unit": "mm", "description": "gap"}],
    "operating_point": {"u": 2.0}, "permitted_range": {"u": [0.0, 5.0]}})
U = np.array([[2.0, 3.0, 3.0, 1.0, 1.0, 2.0, 4.0]])


def _model(intercept, sigma=None) -> MAModel:
    return MAModel({"y": OutputModel({"u": Channel(1, 2, (2.0, 0.5))}, intercept=intercept,
                                     sigma=sigma)})


def test_noiseless_welds_are_the_model_written_out_by_hand():
    """u' = 0, 1, 1, -1, -1, 0, 2; y(k) = 10 + 2 u'(k-2) + 0.5 u'(k-3), k >= 2 measured:
    k=2: 10 + 0 = 10; k=3: 10 + 2 + 0 = 12; k=4: 10 + 2 + 0.5 = 12.5;
    k=5: 10 - 2 + 0.5 = 8.5; k=6: 10 - 2 - 0.5 = 7.5."""
    welds = simulate_welds(PROCESS, _model(10.0), U, welds=2, noise=False, first=3)
    assert [w.name for w in welds] == ["3", "4"]
    for w in welds:
        np.testing.assert_array_equal(w.measured[0], [False, False] + [True] * 5)
        assert np.isnan(w.outputs[0, :2]).all()
        np.testing.assert_allclose(w.outputs[0, 2:], [10.0, 12.0, 12.5, 8.5, 7.5],
                                   rtol=0, atol=1e-12)
        np.testing.assert_array_equal(w.inputs, U)
        assert w.attrs["noise"] is False and w.attrs["weld"] == int(w.name)
        assert w.t.tolist() == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]


def test_a_pooled_models_welds_take_their_own_intercept():
    pooled = _model({"3": 10.0, "4": 13.0})
    assert weld_model(pooled, "4").outputs["y"].intercept == 13.0
    a, b = simulate_welds(PROCESS, pooled, U, welds=2, noise=False, first=3)
    np.testing.assert_allclose(b.outputs[0, 2:] - a.outputs[0, 2:], 3.0, atol=1e-12)
    with pytest.raises(PlantError, match="none for weld '5'"):
        simulate_welds(PROCESS, pooled, U, welds=3, noise=False, first=3)


def test_noise_needs_a_sigma_and_has_it():
    with pytest.raises(PlantError, match="output 'y' has no sigma"):
        simulate_welds(PROCESS, _model(10.0), U, welds=1)
    (w,) = simulate_welds(PROCESS, _model(10.0, sigma=0.5), U, welds=1, seed=4)
    clean = simulate_welds(PROCESS, _model(10.0), U, welds=1, noise=False)[0]
    noise = w.outputs[0, 2:] - clean.outputs[0, 2:]
    assert np.all(noise != 0) and w.attrs["noise_sigma"] == {"y": 0.5}


@pytest.mark.parametrize("model, kwargs, fragment", [
    (MAModel({"y": OutputModel({"v": Channel(1, 1, (1.0,))}, intercept=0.0)}), {},
     r"inputs \['v'\] .* not those of process 'one'"),
    (_model(10.0), {"welds": 0}, "welds must be an int >= 1"),
    (_model(10.0), {"seed": -1}, "seed must be an int >= 0"),
])
def test_bad_models_and_arguments_are_plant_errors(model, kwargs, fragment):
    with pytest.raises(PlantError, match=fragment):
        simulate_welds(PROCESS, model, U, noise=False, **{"welds": 1, **kwargs})


def test_the_next_weld_follows_the_largest_number():
    assert next_weld(["3", "10", "x7", "007", "2b"]) == 11
    assert next_weld(["excitation"]) == 1 and next_weld([]) == 1
