"""Tests of gtawid.sim.ma_plant: the emulated experiments of Section 8.2.

Oracles: the model's own simulation (exact equality without seam and noise), a brute-force
double loop over Eq. 6-7 written here, the Table 2 sigmas (TRANSCRIPTION.md) for the noise,
and hand-computed seam shifts from the sensitivities in experiments/paper1996.toml.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_array_equal

from gtawid import INPUTS, OUTPUTS
from gtawid.errors import GtawidWarning
from gtawid.sim.excitation import ExcitationSpec, design_excitation
from gtawid.io.paper import load_paper
from gtawid.sim.ma_plant import (PlantError, plant_model, seam_effect, simulate_experiments,
                          summary_frame)

# TRANSCRIPTION.md Table 2: sigma of the depression and width residuals per experiment
TABLE2_SIGMA = {"1": (1.29, 10.33), "2": (1.46, 13.06), "3": (1.62, 16.09),
                "4": (1.12, 9.19), "5": (1.33, 11.34), "6": (1.76, 13.44)}


@pytest.fixture(scope="module")
def paper():
    return load_paper()


@pytest.fixture(scope="module")
def excitation(paper):
    return design_excitation(ExcitationSpec(seed=6), paper).inputs


def brute_force(model, u: np.ndarray) -> np.ndarray:
    """Eq. 6-7 term by term: y(k) = b0 + sum_c sum_j b_c(j) u_c(k - d_c - j)."""
    n = u.shape[1]
    y = np.zeros((len(model.outputs), n))
    for r, m in enumerate(model.outputs.values()):
        for k in range(n):
            y[r, k] = m.intercept
            for c, ch in enumerate(m.channels.values()):
                for j, b in enumerate(ch.coefficients, start=1):
                    if k - ch.delay - j >= 0:
                        y[r, k] += b * u[c, k - ch.delay - j]
    return y


@pytest.mark.parametrize("plant", ["individual", "general"])
def test_noiseless_without_seam_is_exactly_the_true_model(paper, excitation, plant):
    exps = simulate_experiments(paper, excitation, plant=plant, seam=False, noise=False)
    assert [e.name for e in exps] == list("123456")
    for e in exps:
        want = e.true_model.predict(e.input_deviations())
        assert_array_equal(e.outputs[e.measured], want[e.measured])
        np.testing.assert_allclose(e.outputs[e.measured],
                                   brute_force(e.true_model, e.input_deviations())[e.measured],
                                   rtol=1e-12)


def test_true_model_is_table2_or_general_with_table2_offsets(paper, excitation):
    ind = simulate_experiments(paper, excitation, experiments=["3"], noise=False)[0]
    assert ind.true_model is paper.individual["3"]
    gen = simulate_experiments(paper, excitation, experiments=["3"], plant="general",
                               noise=False)[0]
    np.testing.assert_array_equal(gen.true_model.static_gain(), paper.general.static_gain())
    assert [m.intercept for m in gen.true_model.outputs.values()] == [9.24, 150.6]
    assert [m.sigma for m in gen.true_model.outputs.values()] == list(TABLE2_SIGMA["3"])
    assert ind.condition == paper.conditions["3"].to_dict()
    assert ind.operating_point == {"current": 120.0, "arc_length": 3.0}
    assert ind.period == 0.5 and ind.t[1] == 0.5 and ind.n == 200


def test_mask_before_the_stripe_reaches_the_bead(paper, excitation):
    for e in simulate_experiments(paper, excitation):
        early = e.t < paper.unmeasured_start
        assert_array_equal(e.measured, np.broadcast_to(~early, e.measured.shape))
        assert np.isnan(e.outputs[:, early]).all()
        assert np.isfinite(e.outputs[:, ~early]).all()
        assert e.n_measured == 200 - 21  # t = 0 .. 10 s unmeasured, 10.5 s the first


def test_noise_sigma_matches_table2_on_a_long_record(paper):
    n = 20000  # std of a sample std ~ sigma / sqrt(2 n) = 0.5 % of sigma
    u = np.tile([[paper.operating_point["current"]], [paper.operating_point["arc_length"]]], n)
    for e in simulate_experiments(paper, u, seed=11, seam=False):
        resid = e.outputs[:, e.measured[0]] - np.array(
            [m.intercept for m in e.true_model.outputs.values()])[:, None]
        np.testing.assert_allclose(resid.std(axis=1), TABLE2_SIGMA[e.name], rtol=0.03)
        assert np.abs(resid.mean(axis=1) / np.array(TABLE2_SIGMA[e.name])).max() < 0.05
        lag1 = [np.corrcoef(r[1:], r[:-1])[0, 1] for r in resid]
        assert max(map(abs, lag1)) < 0.05  # white
        assert e.attrs["noise_sigma"] == dict(zip(OUTPUTS, TABLE2_SIGMA[e.name]))


def test_seam_moves_b0_in_the_documented_direction(paper):
    # at the operating point the moving-average part is 0: y = b0 + shift exactly
    u = np.tile([[120.0], [3.0]], 200)
    on = {e.name: e for e in simulate_experiments(paper, u, noise=False)}
    off = {e.name: e for e in simulate_experiments(paper, u, noise=False, seam=False)}
    for k in "1236":
        assert_array_equal(on[k].outputs, off[k].outputs)
        assert on[k].attrs["seam"] is False and "seam_profile" not in on[k].attrs
    t = on["4"].t
    low_flow = np.flatnonzero((t >= 40) & (t <= 60))       # 80..120 mm: 5 l/min
    d4 = on["4"].outputs - off["4"].outputs
    # hand-computed: dv = 5 - 15 = -10 l/min; 0.10 pixel_y and -0.30 pixel_x per l/min
    np.testing.assert_allclose(d4[:, low_flow], [[-1.0], [3.0]] * np.ones(low_flow.size))
    assert (d4[0, on["4"].measured[0]] <= 1e-12).all()    # less argon: never deeper
    assert (d4[1, on["4"].measured[1]] >= -1e-12).all()   # ... and never narrower
    hole = np.flatnonzero(t == 30.0)                       # 60 mm: heat_loss 0.6
    d5 = on["5"].outputs - off["5"].outputs
    np.testing.assert_allclose(d5[:, hole].ravel(), [1.6, 10.0])  # -4, -25 per unit * -0.4
    assert (d5[:, on["5"].measured[0]] >= -1e-12).all()   # less heat loss: larger h and b
    assert on["4"].attrs["seam_profile"]["profile"]["variable"] == "argon_flow"
    assert len(on["5"].attrs["seam_profile"]["value"]) == 200


def test_seam_scales_the_moving_average_part(paper, excitation):
    """Experiment 4 along the seam, with the excitation: the profile of
    experiments/paper1996.toml [seam.4] written out by hand (x = 2 mm/s t; argon 15 l/min
    to 30 mm, down linearly to 5 at 80 mm, held to 120 mm, back to 15 at 170 mm;
    reference 15; depression +0.10 pixel_y and +0.02 relative gain per l/min, width -0.30
    pixel_x and no gain change), applied as the file's comment says: y = b0 + s_i dv +
    (1 + s_g dv) (y_seamless - b0), b0 Table 2's intercepts of experiment 4."""
    on, = simulate_experiments(paper, excitation, experiments=["4"], noise=False)
    off, = simulate_experiments(paper, excitation, experiments=["4"], noise=False, seam=False)
    x = 2.0 * on.t
    flow = np.select([x <= 30.0, x <= 80.0, x <= 120.0, x <= 170.0],
                     [15.0, 15.0 - 10.0 * (x - 30.0) / 50.0, 5.0,
                      5.0 + 10.0 * (x - 120.0) / 50.0], 15.0)
    dv = flow - 15.0
    shift = np.vstack([0.10 * dv, -0.30 * dv])
    scale = np.vstack([1.0 + 0.02 * dv, np.ones_like(dv)])
    b0 = np.array([paper.individual["4"].outputs[o].intercept for o in OUTPUTS])[:, None]
    want = b0 + shift + scale * (off.outputs - b0)
    assert np.ptp(dv) == 10.0 and (np.abs(off.outputs - b0)[on.measured] > 1e-3).mean() > 0.5
    np.testing.assert_allclose(on.outputs[on.measured], want[on.measured], rtol=1e-12)
    eff = seam_effect(paper.seam["4"], on.t, paper.torch_speed)
    np.testing.assert_allclose(eff.intercept_shift, shift, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(eff.gain_scale, scale, rtol=1e-12)
    assert_array_equal(eff.distance, x)


def test_seeds_reproducible_and_selection_independent(paper, excitation):
    a = simulate_experiments(paper, excitation, seed=5)
    b = simulate_experiments(paper, excitation, seed=5)
    c = simulate_experiments(paper, excitation, seed=6)
    for x, y, z in zip(a, b, c):
        assert_array_equal(x.outputs, y.outputs)
        assert not np.allclose(x.outputs[x.measured], z.outputs[z.measured])
    some = simulate_experiments(paper, excitation, seed=5, experiments=["4", 1])
    assert [e.name for e in some] == ["4", "1"]
    assert_array_equal(some[0].outputs, a[3].outputs)
    assert_array_equal(some[1].outputs, a[0].outputs)


def test_default_excitation_is_designed_from_the_seed(paper):
    e, = simulate_experiments(paper, seed=2, experiments=["1"], noise=False)
    want = design_excitation(ExcitationSpec(seed=2), paper).inputs
    assert_array_equal(e.inputs, want)
    for name, row in zip(INPUTS, e.inputs):
        lo, hi = paper.permitted_range[name]
        assert lo <= row.min() and row.max() <= hi


def test_global_random_state_untouched(paper, excitation):
    before = np.random.get_state()[1].copy()
    simulate_experiments(paper, excitation, seed=1)
    assert_array_equal(np.random.get_state()[1], before)


@pytest.mark.parametrize("kwargs, message", [
    ({"experiments": ["7"]}, "experiments must be names from 1, 2, 3, 4, 5, 6; got '7'"),
    ({"experiments": ["x"]}, "got 'x'"),
    ({"experiments": ["1", "1"]}, "experiments must not repeat; '1' is given twice"),
    ({"experiments": []}, "experiments must name at least one"),
    ({"plant": "arx"}, "plant must be one of individual, general, got 'arx'"),
    ({"seed": -1}, "seed must be an int >= 0, got -1"),
    ({"seed": 1.5}, "seed must be an int >= 0, got 1.5"),
])
def test_bad_arguments(paper, excitation, kwargs, message):
    with pytest.raises(PlantError) as err:
        simulate_experiments(paper, excitation, **kwargs)
    assert message in str(err.value)


def test_bad_excitation(paper, excitation):
    with pytest.raises(PlantError, match=r"must have shape \(2, n\) .*got \(200, 2\)"):
        simulate_experiments(paper, excitation.T)
    bad = excitation.copy()
    bad[1, 7] = np.nan
    with pytest.raises(PlantError, match="arc_length is not finite at sample 7"):
        simulate_experiments(paper, bad)
    wide = excitation.copy()
    wide[0, :3] = 150.0
    with pytest.warns(GtawidWarning, match=r"current spans .* outside the permitted range "
                                           r"\[105, 135\] at 3 sample"):
        simulate_experiments(paper, wide, experiments=["1"])


def test_summary_frame(paper, excitation):
    exps = simulate_experiments(paper, excitation, experiments=["1", "5"], noise=False)
    df = summary_frame(exps)
    assert list(df["experiment"]) == ["1", "5"] and list(df["measured"]) == [179, 179]
    assert df.loc[0, "depression_min"] == np.nanmin(exps[0].outputs[0])
    assert df.loc[1, "width_max"] == np.nanmax(exps[1].outputs[1])
    assert "heat_transfer=disturbed" in df.loc[1, "condition"]


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**16), n=st.integers(30, 120), which=st.sampled_from("123456"),
       plant=st.sampled_from(["individual", "general"]))
def test_property_noiseless_equals_brute_force(seed, n, which, plant):
    paper = load_paper()
    rng = np.random.default_rng(seed)
    u = np.array([rng.uniform(*paper.permitted_range[i], n) for i in INPUTS])
    e, = simulate_experiments(paper, u, experiments=[which], plant=plant, seam=False,
                              noise=False)
    assert e.true_model == plant_model(paper, which, plant)
    np.testing.assert_allclose(e.outputs[e.measured],
                               brute_force(e.true_model, e.input_deviations())[e.measured],
                               rtol=1e-12, atol=1e-9)


def test_seam_follows_each_output_by_name_not_position(paper, excitation):
    # A plant whose outputs are stored width-first: the seam shift and scale of the
    # depression must still act on the depression (they were applied by position).
    import dataclasses

    from gtawid.core.model import MAModel

    own = paper.individual["4"]
    flipped = MAModel(outputs={o: own.outputs[o] for o in reversed(OUTPUTS)},
                      experiments=own.experiments)
    other = dataclasses.replace(paper, individual={**paper.individual, "4": flipped})
    on, = simulate_experiments(paper, excitation, experiments=["4"], noise=False)
    swapped, = simulate_experiments(other, excitation, experiments=["4"], noise=False)
    assert swapped.output_names == tuple(reversed(OUTPUTS))
    for o in OUTPUTS:
        assert_array_equal(swapped.outputs[swapped.output_names.index(o)],
                           on.outputs[on.output_names.index(o)])
    assert swapped.attrs["noise_sigma"] == on.attrs["noise_sigma"]
