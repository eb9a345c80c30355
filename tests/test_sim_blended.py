"""Tests of gtawid.sim.blended: a blended plant is the weighted sum of its two models' plants
over its ramp, with the first model's noise before it, and its name is checked.

Oracles: the two MA plants stepped alone and weighted by hand; the first model's sigma.
"""

from __future__ import annotations

import pytest

from gtawid.errors import ControlError
import numpy as np


@pytest.mark.parametrize("bad", ["1>6", "1>6@40-20", "1@40-60"])
def test_blend_names_are_checked(bad):
    from gtawid.sim.blended import parse_blend

    with pytest.raises(ControlError, match="blend"):
        parse_blend(bad)


def test_blended_plant_is_the_weighted_sum_of_its_two_models():
    from gtawid.control.study import Models, make_plant
    from gtawid.io.paper import load_paper
    from gtawid.sim.plants import MAPlant
    from gtawid.sim.scenarios import scenario

    paper = load_paper()
    models = Models.from_paper(paper)
    n = 120
    plant = make_plant("blend:1>6@20-40", models, paper, scenario("none"), seed=5,
                       n_samples=n, noise=False, process=paper.process)
    rng = np.random.default_rng(1)
    u = np.column_stack([rng.uniform(105, 135, n), rng.uniform(1, 5, n)])
    alone = []
    for e in ("1", "6"):
        p = MAPlant(models.individual[e], paper, n_samples=n, noise=False,
                    process=paper.process)
        alone.append(np.array([p.step(*row)[:2] for row in u[:-1]]))
    got = np.array([plant.step(*row)[:2] for row in u[:-1]])
    t = np.arange(1, n) * paper.period
    w = np.clip((t - 20) / 20, 0, 1)[:, None]
    ok = np.isfinite(got[:, 0])
    np.testing.assert_allclose(got[ok], ((1 - w) * alone[0] + w * alone[1])[ok], rtol=1e-12)
    assert ok.sum() > 0 and w[ok].min() == 0 and w[ok].max() == 1
    noisy = make_plant("blend:1>6@20-40", models, paper, scenario("none"), seed=5,
                       n_samples=n, process=paper.process)
    resid = np.array([noisy.step(*row)[:2] for row in u[:-1]]) - got
    sd0 = models.individual["1"].outputs["depression"].sigma
    assert np.nanstd(resid[t < 20, 0]) == pytest.approx(sd0, rel=0.4)


def test_a_blend_of_an_experiment_there_is_not_names_the_blend():
    """blend:1>9@40-60 names the plant typed and the missing model, not the
    'individual:9' the blend builds inside."""
    from gtawid.control.study import Models, make_plant
    from gtawid.io.paper import load_paper
    from gtawid.sim.scenarios import load_scenarios

    paper = load_paper()
    with pytest.raises(ControlError, match=r"plant 'blend:1>9@40-60': no individual model "
                                           r"'9' .* to blend"):
        make_plant("blend:1>9@40-60", Models.from_paper(paper), paper,
                   load_scenarios()["none"], seed=0, n_samples=200, process=paper.process)
