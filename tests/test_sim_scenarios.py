"""experiments/scenarios.toml: the named scenarios, their profiles and validation."""

from __future__ import annotations

import numpy as np
import pytest

from gtawid.errors import ControlError, DataFileError
from gtawid.sim.scenarios import load_scenarios, scenario

NAMES = ("none", "gas-step", "gap-ramp", "heat-transfer", "arc-drift-gas-step", "tip-angle")
PHYSICS_NAMES = {"argon_flow", "gap", "heat_loss", "tip_angle", "arc_length_drift"}


def test_every_issue_scenario_is_there_with_physics_names():
    sc = load_scenarios()
    assert tuple(sc) == NAMES
    for s in sc.values():
        for d in s.disturbances:
            assert d.variable in PHYSICS_NAMES
    gas = {d.variable: d for d in sc["gas-step"].disturbances}["argon_flow"]
    # Fig. 13: 10 -> 5 l/min at 53 s
    assert gas.at(np.array([52.9, 53.0, 60.0])).tolist() == [10.0, 10.0, 5.0]
    assert sc["arc-drift-gas-step"].manipulated == ("current",)
    drift = sc["arc-drift-gas-step"].physics_disturbances(200, 0.5)["arc_length_drift"]
    assert drift[0] == 0.0 and drift[-1] == pytest.approx(0.995)


def test_unknown_scenario_names_the_choices():
    with pytest.raises(ControlError, match="scenario must be one of none, gas-step"):
        scenario("earthquake")


@pytest.mark.parametrize("body, frag", [
    ('format = "gtawid.scenarios/1"\n[scenarios.x]\ndescription = "d"\nfigure = "1"\n'
     '[[scenarios.x.disturbances]]\nvariable = "gap"\nunit = "mm"\nreference = 0.0\n'
     'time = [0.0, 10.0]\nvalue = [0.0]\n', "value must be a list of numbers of length 2"),
    ('format = "gtawid.scenarios/1"\n[scenarios.x]\ndescription = "d"\nfigure = "1"\n'
     'manipulated = ["voltage"]\n', "manipulated"),
    ('format = "other/1"\n', "format"),
    ('format = "gtawid.scenarios/1"\n[scenarios.x]\ndescription = "d"\nfigure = "1"\n'
     '[[scenarios.x.disturbances]]\nvariable = "gap"\nunit = "mm"\nreference = 0.0\n'
     'time = [5.0, 1.0]\nvalue = [0.0, 1.0]\n', "strictly increasing"),
])
def test_malformed_files_name_the_field(tmp_path, body, frag):
    p = tmp_path / "s.toml"
    p.write_text(body)
    with pytest.raises(DataFileError, match=frag):
        load_scenarios(p)


def test_the_physics_plant_takes_every_scenario():
    """Each scenario's values are valid physics-plant disturbances (names, units, range;
    checked over all 200 samples when the plant is made), and the plant's outputs stay
    finite under them. It steps until the profile's last point plus twice the plant's
    ``history`` (sources older than that are dropped, so later samples repeat the held
    state), at most 199 steps: the constant scenarios (none, tip-angle) take 160 steps,
    not 199; the others all 199."""
    from gtawid.control.study import Models, make_plant
    from gtawid.io.paper import load_paper
    from gtawid.io.physics_params import load_physics
    from gtawid.sim.physics import PhysicsPlant

    paper, history = load_paper(), load_physics().history
    for sc in load_scenarios().values():
        plant = make_plant("physics", Models.from_paper(paper), paper, sc, seed=0,
                           n_samples=200, noise=False, process=paper.process)
        assert isinstance(plant, PhysicsPlant), sc.name
        last = max((max(d.time) for d in sc.disturbances), default=0.0)
        for _ in range(min(199, int(np.ceil((last + 2 * history) / paper.period)))):
            y = plant.step(120.0, 3.0)
        assert np.isfinite(y).all(), sc.name
