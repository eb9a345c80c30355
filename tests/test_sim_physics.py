"""Tests of the physics plant (gtawid/sim/physics.py, physics_field.py, io/physics_params.py).

Oracles: the quasi-steady moving-frame integral by scipy's adaptive quad (an independent
path from the plant's Gauss nodes), Rosenthal's thin-plate line source with scipy's K0,
the energy delivered (Q t) against a brute-force volume integral of the field, and
widths computed separately, by another author, for the physics design notes (b, bb at
Q = 500-758 W, sigma = 1.16 mm).
"""

from __future__ import annotations

import numpy as np
import pytest

from helpers import assert_user_error, run

from gtawid.errors import DataFileError, PlantError
from gtawid.io.physics_params import load_physics
from gtawid.io.store import read_experiments, write_experiments
from gtawid.sim.physics import (PhysicsPlant, arc_state, no_disturbance, pool_outline,
                                simulate_physics, step_change)
from gtawid.sim.physics_field import field_rise, quasi_steady_rise, rosenthal_thin_plate

P = load_physics()


_STEADY: dict[str, np.ndarray] = {}


def steady(current: float = 120.0, arc_length: float = 3.0, n: int = 70, **kw) -> np.ndarray:
    """Noise-free outputs after n samples at constant inputs (h pixel_y, b, bb pixel_x).

    Noise-free runs are deterministic, so a run with scalar options (a condition, scalar
    disturbances) is kept whole and a copy of its column n - 1 returned to the tests that
    ask again for as many samples or fewer: a sample does not depend on how long the run
    goes on (a plant's steps are its batch, test_step_and_batch_...), so it is the last
    sample of an n-sample run. 120 A, 3 mm and 120 A, 4 mm are asked by several tests,
    and the width-rise test's 50-sample runs at 2, 3 and 4 mm are the 70-sample runs of
    the gains test (~0.3 s of CPU each)."""
    simple = all(isinstance(v, (str, int, float)) or (isinstance(v, dict) and all(
        isinstance(x, (int, float)) for x in v.values())) for v in kw.values())
    key = repr((float(current), float(arc_length), sorted(kw.items()))) if simple else None
    run = _STEADY.get(key)
    if run is None or run.shape[1] < n:
        plant = PhysicsPlant(noise=False, n_samples=n, **kw)
        run = plant.simulate(np.tile([[current], [arc_length]], n))
        if key is None:
            return run[:, -1]
        _STEADY[key] = run
    return run[:, n - 1].copy()


def current_for(power: float, params=P) -> float:
    """The current (A) that gives net power ``power`` (W) at 3 mm without disturbance
    (Q rises faster than I when the voltage rises with current: solved by brentq)."""
    from scipy.optimize import brentq

    none = no_disturbance(params)
    return brentq(lambda i: float(arc_state(i, 3.0, none, params)["power"]) - power,
                  1.0, 400.0, xtol=1e-10)


def test_transient_field_equals_quasi_steady_after_a_long_constant_input():
    n, t = 200, 100.0
    q, s, back = np.full(n, 700.0), np.full(n, 1.16e-3), np.zeros(n)
    torch = P.torch_speed * 1e-3 * t
    xi = np.array([1.0, 0.0, -2.0, -5.0, -8.0]) * 1e-3
    y = np.array([0.0, 2.0, 3.4]) * 1e-3
    z = np.array([0.0, 1.5e-3, 3e-3])
    got = field_rise(q, s, back, t, torch + xi, y, z, P)
    want = np.array([[[quasi_steady_rise(700.0, 1.16e-3, a, b, c, P) for b in y]
                      for a in xi] for c in z])
    # the plant drops sources older than `history` (40 s): < 0.5 K of 1000-4700 K on the
    # faces the plant reads; mid-plane the newest instants' sharp z-profile costs < 1e-3
    np.testing.assert_allclose(got[[0, 2]], want[[0, 2]], atol=0.5, rtol=0)
    np.testing.assert_allclose(got[1], want[1], rtol=1e-3)


def test_rosenthal_thin_plate_in_the_far_field():
    point = 1e-4   # a near point source (sigma 0.1 mm): far away, only the line source is left
    for xi, y in [(-20e-3, 0.0), (0.0, 15e-3), (-10e-3, 15e-3), (10e-3, 10e-3)]:
        want = rosenthal_thin_plate(700.0, xi, y, P)
        for z in (0.0, 3e-3):
            assert quasi_steady_rise(700.0, point, xi, y, z, P) == pytest.approx(want,
                                                                                 rel=1e-3)
    # and the transient plant field, with a history long enough for 20 mm behind
    long = P.replace(history=120.0)
    n, t = 400, 200.0
    got = field_rise(np.full(n, 700.0), np.full(n, point), np.zeros(n), t,
                     np.array([P.torch_speed * 1e-3 * t - 20e-3]), np.array([0.0, 5e-3]),
                     np.array([0.0]), long)[0, 0]
    want = rosenthal_thin_plate(700.0, -20e-3, np.array([0.0, 5e-3]), P)
    np.testing.assert_allclose(got, want, rtol=2e-3)


def test_energy_balance_heat_in_the_plate_equals_the_power_delivered():
    # 3 s at 700 W from a cold plate (insulated faces: nothing leaves), integrated over a
    # box wide enough for the heat to stay in it (diffusion length sqrt(4 alpha t) = 8 mm)
    n, t = 6, 3.0
    q = np.array([700.0, 700.0, 400.0, 400.0, 900.0, 900.0])
    x = np.arange(-25.0, 31.0, 0.25) * 1e-3
    y = np.arange(-25.0, 25.01, 0.25) * 1e-3
    z = np.linspace(0.0, 3e-3, 61)
    for back in (np.zeros(n), np.array([0.0, 0.0, 0.3, 0.3, 0.1, 0.1])):  # gap: some at z = d
        rise = field_rise(q, np.full(n, 1.16e-3), back, t, x, y, z, P)
        heat = P.rho_c * np.trapezoid(np.trapezoid(np.trapezoid(rise, y, axis=2), x, axis=1),
                                      z)
        assert heat == pytest.approx(q.sum() * P.period, rel=5e-3)


def test_pressure_laws_scale_with_current_as_written():
    # oracle: the formulas by hand; [DA21] exp(c0 + c1 I + c2 L) and the I^2 pinch law
    c0, c1, c2 = P.pressure_coefficients
    none = no_disturbance(P)
    exponential = P.replace(pressure_law="exponential")
    expo = [float(arc_state(i, 3.0, none, exponential)["pressure"]) for i in (105.0, 135.0)]
    assert expo[1] / expo[0] == pytest.approx(np.exp(c1 * 30.0))
    assert expo[0] == pytest.approx(P.pressure_fraction * np.exp(c0 + c1 * 105 + c2 * 3e-3))
    square = P.replace(pressure_law="square")
    sq = [float(arc_state(i, 3.0, none, square)["pressure"]) for i in (105.0, 120.0, 135.0)]
    assert sq[2] / sq[0] == pytest.approx((135 / 105) ** 2)
    assert sq[1] == pytest.approx(P.pressure_fraction * np.exp(c0 + c1 * 120 + c2 * 3e-3))


def test_steady_widths_match_the_notes_computed_table():
    # note 5.2 (computed): Q (W) -> top b, back bb (mm) at d = 3 mm, v = 2 mm/s, sigma 1.16
    table = {500: (5.09, 0.0), 550: (5.53, 2.75), 600: (5.97, 4.15), 642: (6.35, 5.04),
             700: (6.91, 6.10), 758: (7.52, 7.04)}
    # sigma 1.16 mm at any current; the note's plate has insulated faces (no heat sink)
    flat = {"sigma_current": 0.0, "pressure_fraction": 0.5, "contact_conductance": 0.0}
    plant_params = P.replace(**flat)
    for power, (b, bb) in table.items():
        h_, top, back = steady(current_for(power), params=plant_params, n=90)
        assert top * P.pixel_x == pytest.approx(b, abs=0.08), power
        assert back * P.pixel_x == pytest.approx(bb, abs=0.12), power


def test_pool_geometry_matches_the_notes_delay_check():
    # note 5.2 (computed) at 700 W: widest top width 2.0 mm, widest back width 3.25 mm and
    # the pool tail 8 mm behind the arc
    pool = pool_outline(P.replace(sigma_current=0.0, contact_conductance=0.0),
                        current_for(700.0), 3.0)
    melt = P.melting_temperature - P.ambient_temperature
    at = pool["behind"]
    assert at[np.argmax(pool["top"])] == pytest.approx(2.0, abs=0.15)
    assert at[np.argmax(pool["back"])] == pytest.approx(3.25, abs=0.15)
    assert at[pool["centre"] >= melt].max() == pytest.approx(8.0, abs=0.2)
    assert 2 * pool["top"].max() == pytest.approx(6.91, abs=0.08)


def test_no_penetration_at_low_power_gives_zero_back_width_and_depression():
    # 480 W (68 A): the back face does not melt, the top does (a pool over 3 mm wide)
    h, b, bb = steady(current_for(480.0))
    assert bb == 0.0 and h == 0.0 and b > 60.0


def test_the_steady_gains_have_the_signs_of_the_general_model_of_table_2():
    # oracle: the signs of Eq. 8's static gains as experiments/paper1996.toml prints them
    # (h, b up with current; b up, h down with arc length); bb falls with l as h does
    from gtawid.io.paper import load_paper

    phi = load_paper().printed_static_gain          # [[h<-i, h<-l], [b<-i, b<-l]]
    by_current = np.array([steady(i) for i in (105.0, 120.0, 135.0)])
    by_length = np.array([steady(120.0, length) for length in (2.0, 3.0, 4.0)])
    for j in range(2):
        for k, grid in enumerate((by_current, by_length)):
            assert np.all(np.sign(np.diff(grid[:, j])) == np.sign(phi[j, k])), (j, k)
    assert np.all(np.diff(by_current[:, 2]) > 0) and np.all(np.diff(by_length[:, 2]) < 0)


def test_a_current_step_shows_after_the_delays_of_the_pool_geometry():
    # note 5.2 (computed): the top width is fixed ~2 mm behind the arc, so seen ~18 samples
    # after its cause; the depression where the pool ends, the conduction tail ~8 mm behind
    # plus solidification_lag (1.25 s = 2.5 mm): ~11 samples, in Table 2's d11 range 7-10
    # +- 2 (the tolerance for every delay)
    from gtawid.io.paper import load_paper

    paper = load_paper()
    d11 = [paper.table2_row("depression", e).delay["current"] for e in paper.conditions]
    n, k0 = 60, 30
    u = np.tile([[120.0], [3.0]], n)
    stepped = u.copy()
    stepped[0, k0:] = 130.0
    a = PhysicsPlant(noise=False, n_samples=n).simulate(u)
    b = PhysicsPlant(noise=False, n_samples=n).simulate(stepped)
    change = b - a                     # column m is measured (m + 1 - k0) samples after
    first = [int(np.argmax(np.abs(c[k0:]) > 1e-9)) + 1 for c in change]
    assert min(d11) - 2 <= first[0] - 1 <= max(d11) + 2   # depression: d shows at d + 1
    assert first[1] in (17, 18, 19)    # width
    assert first[2] <= first[1]        # the back width forms no earlier than the top's max
    assert (change[:, k0 + 20:] > 0).all()
    np.testing.assert_array_equal(step_change(P, "current", 10.0, n=n, k0=k0),
                                  change[:, k0 - 1:])


_SCALARS = (bool, int, float, str, type(None), np.generic)


def frozen(v) -> bool:
    """Whether ``v`` cannot change: a scalar, an array that cannot be written, a tuple of
    those."""
    return (isinstance(v, _SCALARS) or (isinstance(v, np.ndarray) and not v.flags.writeable)
            or (isinstance(v, tuple) and all(map(frozen, v))))


def in_common(a, b, path: str) -> list[str]:
    """Where ``a`` and ``b`` hold the same mutable object: an array sharing memory that can
    be written, a dict, list or set, or any other object that is not a scalar or a tuple
    of them (the paths, from ``path``)."""
    if isinstance(a, np.ndarray):
        return [path] if a.flags.writeable and np.shares_memory(a, b) else []
    if frozen(a):
        return []
    found = [path] if a is b else []
    if isinstance(a, dict):
        found += [p for k in a for p in in_common(a[k], b[k], f"{path}[{k!r}]")]
    elif isinstance(a, (list, tuple)):
        found += [p for i, (x, y) in enumerate(zip(a, b)) for p in in_common(x, y,
                                                                           f"{path}[{i}]")]
    return found


def test_a_fork_shares_no_mutable_state_with_its_plant():
    """step_change's fork: stepping it leaves its plant's next outputs and state those of a
    plant never forked; it has no mutable object of the plant's (an attribute the plant
    gained after it was made too), but the read-only ones PhysicsPlant._SHARED names."""
    import dataclasses

    n, split = 23, 19                  # outputs are measured from step 20 (0-based) on
    plant, alone = (PhysicsPlant(n_samples=n, seed=2) for _ in range(2))
    for k in range(split):
        plant.step(120.0, 3.0)
        alone.step(120.0, 3.0)
    plant._later = {"grid": [np.zeros(2)], "seen": {"a"}}      # not in the class's code
    twin = plant._fork()
    assert sorted(twin.__dict__) == sorted(plant.__dict__)
    shared = [p for name in plant.__dict__ if name not in PhysicsPlant._SHARED
              for p in in_common(getattr(twin, name), getattr(plant, name), name)]
    assert shared == []
    assert twin._later["grid"][0] is not plant._later["grid"][0]
    # what it does share cannot change: frozen dataclasses of frozen values
    for name in PhysicsPlant._SHARED:
        obj = getattr(plant, name)
        assert type(obj).__dataclass_params__.frozen, name
        assert all(frozen(getattr(obj, f.name)) for f in dataclasses.fields(obj)), name
    got, want = [], []
    for k in range(split, n):
        twin.step(150.0, 2.0)          # hotter
        twin._later["grid"][0][:] = 1.0
        twin._later["seen"].add(str(k))
        got.append(plant.step(120.0, 3.0))
        want.append(alone.step(120.0, 3.0))
    assert np.isfinite(want[-1]).all()
    np.testing.assert_array_equal(got, want)
    assert plant._later["grid"][0].tolist() == [0.0, 0.0] and plant._later["seen"] == {"a"}
    for name, value in alone.__dict__.items():
        mine = getattr(plant, name)
        if isinstance(value, dict):
            assert value.keys() == mine.keys() and all(
                np.array_equal(value[k], mine[k]) for k in value), name
        elif isinstance(value, np.ndarray):
            assert np.array_equal(value, mine), name
        elif name not in PhysicsPlant._SHARED:
            assert value == mine, name
    assert not np.array_equal(twin._peak, plant._peak)      # the twin did weld hotter


def test_step_and_batch_give_the_same_numbers_and_the_seed_decides_the_noise():
    rng = np.random.default_rng(5)
    n = 40
    u = np.vstack([rng.uniform(105, 135, n), rng.uniform(1, 5, n)])
    plant = PhysicsPlant(condition="4", n_samples=n, seed=3)
    batch = plant.simulate(u)
    plant.reset()
    steps = np.column_stack([plant.step(float(i), float(l)) for i, l in u.T])
    np.testing.assert_array_equal(batch, steps)
    np.testing.assert_array_equal(PhysicsPlant(condition="4", n_samples=n, seed=3)
                                  .simulate(u), batch)
    other = PhysicsPlant(condition="4", n_samples=n, seed=4).simulate(u)
    assert not np.array_equal(other[:, -1], batch[:, -1])
    assert np.isnan(batch[:, :20]).all() and np.isfinite(batch[:, 20:]).all()


def test_disturbances_act_in_the_directions_of_section_8_3():
    base = steady()
    hotter = steady(disturbances={"heat_loss": -0.08})    # less loss to the fixture
    assert (hotter > base).all()
    blunt = steady(disturbances={"tip_angle": 60.0})
    assert blunt[0] < base[0]                              # h much smaller at 60 deg
    gap = steady(disturbances={"gap": 0.5})
    assert gap[0] > base[0]                                # drop-through into the gap
    drift = steady(disturbances={"arc_length_drift": 1.0})
    np.testing.assert_allclose(drift, steady(120.0, 4.0))
    less_argon = steady(disturbances={"argon_flow": 5.0})  # Sec. 8.3: the arc decentralizes,
    assert less_argon[0] < 0.95 * base[0]                  # the depression decreases and
    assert base[1] < less_argon[1] < 1.02 * base[1]        # the width increases slightly


def test_the_width_rises_about_linearly_over_the_permitted_arc_lengths():
    # the designed excitation switches l between the permitted range's ends (1 <-> 5 mm,
    # experiments/paper1996.toml), so the chord (b(5) - b(1)) / 4 is what a fit sees: it
    # lies in the range of Table 2's six printed b<-l gains, h's chord has the general
    # model's sign (negative) inside the printed h<-l range; b's rise per mm stays within
    # half to 1.5 times the chord (no arc length where b stops widening)
    from gtawid.io.paper import load_paper

    paper = load_paper()
    lo, hi = paper.process.permitted_range["arc_length"]
    lengths = np.linspace(lo, hi, 5)
    grid = np.array([steady(120.0, length, n=50) for length in lengths])
    for j, output in enumerate(("depression", "width")):
        rows = [paper.table2_row(output, e) for e in paper.conditions]
        gains = [r.printed_static_gain["arc_length"] for r in rows]
        chord = (grid[-1, j] - grid[0, j]) / (hi - lo)
        assert np.sign(chord) == np.sign(paper.printed_static_gain[j, 1]), output
        assert min(gains) <= chord <= max(gains), (output, chord)
    rise = np.diff(grid[:, 1]) / np.diff(lengths)
    chord = (grid[-1, 1] - grid[0, 1]) / (hi - lo)
    assert np.all(rise > 0.5 * chord) and np.all(rise < 1.5 * chord), rise / chord


def test_the_width_still_rises_with_arc_length_under_drift_and_less_argon():
    # arc-drift-gas-step's disturbed state (l 4 mm, argon 5 l/min, tip 45 deg): a longer
    # arc still widens b, the sign of Table 2's b<-l (Eq. 8)
    from gtawid.io.paper import load_paper

    after = {"argon_flow": 5.0, "tip_angle": 45.0, "arc_length_drift": 1.0}
    b4, b5 = (steady(120.0, length, n=50, disturbances=after)[1] for length in (3.0, 4.0))
    assert np.sign(b5 - b4) == np.sign(load_paper().printed_static_gain[1, 1])


def test_simulate_physics_stores_six_conditions_with_back_width(tmp_path):
    u = np.tile([[120.0], [3.0]], 40)
    exps = simulate_physics(u, seed=1, conditions=["1", "3"])
    assert [e.name for e in exps] == ["1", "3"]
    e = exps[0]
    assert e.output_names == ("depression", "width", "back_width")
    assert np.isnan(e.outputs[:, :21]).all() and e.measured[:, 21:].all()
    assert e.attrs["plant"] == "physics" and e.attrs["params"]["material"]["thickness"] == 3.0
    back = read_experiments(write_experiments(tmp_path / "s.h5", exps))
    np.testing.assert_array_equal(back[1].outputs, exps[1].outputs)
    assert back[1].attrs["disturbances"]["gap"][0] == 0.5
    # condition 3 alone draws the same noise as in the set of all
    alone, = simulate_physics(u, seed=1, conditions=["3"])
    np.testing.assert_array_equal(alone.outputs, exps[1].outputs)


@pytest.mark.parametrize("kwargs, fragment", [
    ({"disturbances": {"wind": 1.0}}, "unknown disturbance 'wind'"),
    ({"disturbances": {"gap": -0.1}}, "gap must be >= 0 mm"),
    ({"disturbances": {"argon_flow": np.ones(3)}}, "array of 10 finite numbers"),
    ({"condition": "9"}, "condition must be one of"),
    ({"seed": -1}, "seed must be"),
])
def test_bad_plant_arguments_are_plant_errors(kwargs, fragment):
    with pytest.raises(PlantError, match=fragment):
        PhysicsPlant(n_samples=10, **kwargs)


def test_bad_inputs_and_parameters_are_plant_errors():
    with pytest.raises(PlantError, match=r"heat_loss must be >= -0.2 \(no conduction"):
        PhysicsPlant(n_samples=3, disturbances={"heat_loss": -0.5})
    too_long = P.reference_arc_length - 2.0 / P.efficiency_arc_length   # eta = -eta0 there
    with pytest.raises(PlantError, match="net power must be > 0 W"):
        PhysicsPlant(n_samples=3).step(120.0, too_long)
    with pytest.raises(PlantError, match="current must be > 0 A"):
        PhysicsPlant(n_samples=3).step(-5.0, 3.0)
    with pytest.raises(PlantError, match="thickness must be a number > 0, got -1.0"):
        P.replace(thickness=-1.0)
    with pytest.raises(PlantError, match=r"1 <= n <= 3; got \(2, 4\)"):
        PhysicsPlant(n_samples=3, noise=False).simulate(np.ones((2, 4)))


def test_cli_bad_parameters_are_one_line_exit_2(tmp_path):
    out = tmp_path / "s.h5"
    assert_user_error(run("simulate", "--plant", "physics", "--out", out, "--condition",
                          "1", "--disturbance", "wind=2"), "unknown disturbance 'wind'")
    assert_user_error(run("simulate", "--plant", "physics", "--out", out, "--condition",
                          "1", "--disturbance", "heat_loss=-0.5"), "heat_loss must be >= -0.2")
    bad = tmp_path / "p.toml"
    bad.write_text(load_physics.__globals__["DEFAULT_PATH"].read_text()
                   .replace("thickness = 3.0", "thickness = -0.5"))
    assert_user_error(run("simulate", "--plant", "physics", "--out", out,
                          "--physics-params", bad), "material.thickness must be a number > 0")
    assert_user_error(run("simulate", "--out", out, "--disturbance", "gap=1"),
                      "need --plant physics")
    assert not out.exists()


def test_cli_writes_a_physics_store(tmp_path):
    """On the first 40 samples of the committed design (--excitation; the designed
    excitation's default path is the next test's, at the full 200 samples)."""
    from pathlib import Path

    design = Path(__file__).resolve().parents[1] / "results" / "excitation.csv"
    short = tmp_path / "x.csv"
    short.write_text("".join(design.read_text().splitlines(keepends=True)[:41]))
    out = tmp_path / "s.h5"
    r = run("simulate", "--plant", "physics", "--condition", "6", "--noiseless",
            "--disturbance", "argon_flow=10", "--excitation", short, "--out", out)
    assert r.exit_code == 0, r.output
    assert "back_width" in r.stdout
    e, = read_experiments(out)
    assert e.output_names[-1] == "back_width" and e.n == 40
    assert e.attrs["disturbances"]["argon_flow"][0] == 10.0
    assert e.attrs["disturbances"]["tip_angle"][0] == 45.0


def test_soft_sensor_maps_are_the_least_squares_fits_statsmodels_finds():
    """Every row of the soft-sensor table (both maps, measured and noise-free inputs): the
    coefficients are statsmodels OLS on the designs [1, b, h] and [1, b, sqrt(max(h, 0))]
    built here from the outputs by name (h depression, b width, bb back_width) on the
    samples where all three are measured; the held-out RMS of the prediction clipped at
    bb >= 0 (a width), in pixel_x and mm (P.pixel_x), numpy's std of the held-out bb and
    their count. A few samples are marked unmeasured in one output only (their values
    kept, finite), one h made negative and one held-out b made 20 pixel_x (both maps
    then predict bb < 0 there), so a wrong mask, a sqrt or a prediction without its clip
    shows; the noise-free pair is fitted on an input other than its held-out one."""
    import dataclasses

    import statsmodels.api as sm

    from gtawid.studies.physics import _soft_sensor_table

    def edited(e, unmeasured=(), **values):
        m, y = e.measured.copy(), e.outputs.copy()
        for row, k in unmeasured:
            m[e.output_names.index(row), k] = False
        for row, (k, value) in values.items():
            y[e.output_names.index(row), k] = value
        return dataclasses.replace(e, measured=m, outputs=y)

    u = np.tile([[120.0], [3.0]], 40)
    u[0, 25:] = 128.0
    v = u.copy()
    v[0, 25:], v[1, 32:] = 114.0, 3.6
    t1, t2 = simulate_physics(u, seed=2, conditions=["1", "2"])
    train = [edited(t1, [("back_width", 30)], depression=(26, -0.4)),
             edited(t2, [("depression", 33), ("width", 35)])]
    h1, h2 = simulate_physics(u, seed=3, conditions=["1", "2"])
    held = [edited(h1, [("back_width", 28)]), edited(h2, width=(22, 20.0))]
    train_clean = simulate_physics(u, conditions=["1", "2"], noise=False)
    held_clean = simulate_physics(v, conditions=["1", "2"], noise=False)
    table = _soft_sensor_table(train, held, train_clean, held_clean, P)

    def design(exps, kind):
        xs, ys = [], []
        for e in exps:
            ok = e.measured[0] & e.measured[1] & e.measured[2]
            h, b, bb = (e.outputs[e.output_names.index(n), ok]
                        for n in ("depression", "width", "back_width"))
            hx = h if kind == "linear" else np.sqrt(np.where(h > 0, h, 0.0))
            xs.append(np.column_stack([np.ones(h.size), b, hx]))
            ys.append(bb)
        return np.vstack(xs), np.concatenate(ys)

    assert design(train, "linear")[1].size == 2 * 19 - 3     # the edits did take
    expected = [("bb = c0 + c1 b + c2 h", "measured (noisy h, b)", "linear", train, held),
                ("bb = c0 + c1 b + c2 h", "noise-free h, b", "linear", train_clean,
                 held_clean),
                ("bb = c0 + c1 b + c2 sqrt(h)", "measured (noisy h, b)", "sqrt", train, held),
                ("bb = c0 + c1 b + c2 sqrt(h)", "noise-free h, b", "sqrt", train_clean,
                 held_clean)]
    assert len(table) == len(expected)
    for row, (formula, label, kind, fit_on, test_on) in zip(table.itertuples(), expected):
        assert (row.map, row.inputs) == (formula, label)
        ols = sm.OLS(*design(fit_on, kind)[::-1]).fit()
        np.testing.assert_allclose([row.c0, row.c1, row.c2], ols.params, rtol=1e-8)
        xt, yt = design(test_on, kind)
        rms = np.sqrt(np.mean((np.maximum(ols.predict(xt), 0.0) - yt) ** 2))
        assert row.rms_pixel_x == pytest.approx(rms, rel=1e-8)
        assert row.rms_mm == pytest.approx(rms * P.pixel_x, rel=1e-8)
        assert row.bb_std_pixel_x == pytest.approx(np.std(yt), rel=1e-12)
        assert row.test_samples == yt.size


def test_the_stored_condition_names_the_disturbances_that_replace_it(tmp_path):
    out = tmp_path / "d.h5"
    r = run("simulate", "--plant", "physics", "--condition", "1", "--noiseless",
            "--disturbance", "tip_angle=45", "--disturbance", "gap=0.2",
            "--disturbance", "heat_loss=0.1", "--out", out)
    assert r.exit_code == 0, r.output
    assert "gap=0.2 mm" in r.stdout and "tip_angle=45" in r.stdout
    e, = read_experiments(out)
    assert e.condition["tip_angle"] == 45.0 and e.condition["gap"] == "0.2 mm"
    assert e.condition["heat_loss"] == 0.1 and e.condition["position"] == "bead-on-plate"
    n = 40
    varying, = simulate_physics(np.tile([[120.0], [3.0]], n), conditions=["1"], noise=False,
                                disturbances={"argon_flow": np.linspace(10, 15, n)})
    assert varying.condition["argon_flow"] == "varying"


def test_heat_sink_matches_rosenthals_thin_plate_with_surface_losses():
    # oracle: Rosenthal's thin plate with surface losses, Q/(2 pi k d) exp(-v xi/2a)
    # K0(r sqrt(v^2/4a^2 + beta/a)) (scipy's K0), against the plant's quadrature (quad)
    beta, point = 0.1, 1e-4
    for xi, y in [(-20e-3, 0.0), (0.0, 15e-3), (-10e-3, 12e-3)]:
        want = rosenthal_thin_plate(700.0, xi, y, P, sink=beta)
        assert want < 0.9 * rosenthal_thin_plate(700.0, xi, y, P)      # the sink matters
        assert quasi_steady_rise(700.0, point, xi, y, 0.0, P, sink=beta) == \
            pytest.approx(want, rel=1e-3)
    # the transient field with a sink per interval, after a long constant input
    n, t = 200, 100.0
    xi = np.array([0.0, -4.0]) * 1e-3
    got = field_rise(np.full(n, 700.0), np.full(n, 1.16e-3), np.zeros(n), t,
                     P.torch_speed * 1e-3 * t + xi, np.array([0.0, 2e-3]), np.array([0.0]),
                     P, sink=np.full(n, beta))[0]
    want = np.array([[quasi_steady_rise(700.0, 1.16e-3, a, b, 0.0, P, sink=beta)
                      for b in (0.0, 2e-3)] for a in xi])
    np.testing.assert_allclose(got, want, rtol=1e-4)


def test_depression_solves_the_two_surface_balance_written_out():
    # oracle: the two equations of the docstring solved by numpy for (dt, db), by hand
    from gtawid.sim.physics import depression

    rho_g_d = P.density * P.gravity * P.thickness * 1e-3
    for top, back, pressure, gap in [(7.0, 6.0, 130.0, 0.0), (6.5, 5.0, 80.0, 0.5),
                                     (7.2, 7.2, 0.0, 0.05)]:
        b, w, g, d = top * 1e-3, back * 1e-3, gap * 1e-3, P.thickness * 1e-3
        a = np.array([[8 * P.surface_tension / b ** 2, 8 * P.surface_tension / w ** 2],
                      [2 / 3 * b, -2 / 3 * w]])
        dt, db = np.linalg.solve(a, [pressure + rho_g_d, g * d])
        assert depression(top, back, pressure, gap, P) == pytest.approx(2 / 3 * dt * 1e3,
                                                                        rel=1e-12)
    # without a gap and with equal widths: (2/3) (P + rho g d) w^2 / (16 gamma)
    assert depression(7.0, 7.0, 100.0, 0.0, P) == pytest.approx(
        2 / 3 * (100.0 + rho_g_d) * 7e-3 ** 2 / (16 * P.surface_tension) * 1e3)
    assert depression(7.0, 0.0, 100.0, 0.5, P) == 0.0   # not penetrated: no sag


def test_arc_length_acts_through_efficiency_voltage_spread_and_pressure():
    # by hand from the TOML's constants: Q = eta0 (1 + e_l (l - l0)) (V0 + E_c l + R_I (I -
    # 120 A)) I
    none = no_disturbance(P)
    for length in (1.0, 3.0, 5.0):
        for current in (105.0, 120.0, 135.0):
            s = arc_state(current, length, none, P)
            eta = P.efficiency * (1 + P.efficiency_arc_length * (length - 3.0))
            volts = (P.voltage_offset + P.voltage_gradient * length
                     + P.voltage_current * (current - 120.0))
            assert float(s["power"]) == pytest.approx(eta * volts * current)
    states = [arc_state(120.0, length, none, P) for length in (1.0, 3.0, 5.0)]
    eff = [float(s["power"]) / (120.0 * (P.voltage_offset + P.voltage_gradient * length))
           for s, length in zip(states, (1.0, 3.0, 5.0))]
    assert eff[0] > eff[1] > eff[2] and 0.36 <= eff[2] and eff[0] <= 0.90   # [STB] range
    power = [float(s["power"]) for s in states]
    assert max(power) / min(power) < 1.03            # Q about constant in l [TE85]
    assert np.all(np.diff([float(s["sigma"]) for s in states]) > 0)
    assert np.all(np.diff([float(s["pressure"]) for s in states]) < 0)


def test_heat_loss_scales_the_fixtures_heat_sink():
    # beta = H / (rho c d) (1 + heat_loss / fixture_fraction), by hand
    dist = dict(no_disturbance(P), heat_loss=-0.08)
    beta = P.contact_conductance / (P.density * P.specific_heat * P.thickness * 1e-3)
    assert float(arc_state(120.0, 3.0, dist, P)["sink"]) == pytest.approx(
        beta * (1 - 0.08 / P.fixture_fraction))
    assert float(arc_state(120.0, 3.0, no_disturbance(P), P)["sink"]) == pytest.approx(beta)


def test_condition_5s_seam_cuts_the_share_of_the_sink_its_toml_gives():
    # condition 5's heat-loss profile (paper1996.toml: 0.6 at 60 mm of travel, 1 at 0 and
    # 100 mm) scales the sink by 1 + seam_share (profile - 1), by hand; a TOML without the
    # key (older copies) loads with seam_share 1, the whole sink (the plant before)
    import tomllib
    from pathlib import Path

    from gtawid.io.physics_params import PhysicsParams
    from gtawid.sim.physics import condition_disturbances

    beta = P.contact_conductance / (P.density * P.specific_heat * P.thickness * 1e-3)
    dist = condition_disturbances("5", 200, P)     # sample k at k mm of travel
    sink = [float(arc_state(120.0, 3.0, {n: v[k] for n, v in dist.items()}, P)["sink"])
            for k in (0, 60, 100)]
    np.testing.assert_allclose(sink, [beta, beta * (1 - 0.4 * P.seam_heat_share), beta])
    assert 0 < P.seam_heat_share < 1
    doc = tomllib.loads(Path("experiments/physics.toml").read_text())
    del doc["disturbances"]["heat_loss"]["seam_share"]
    assert PhysicsParams.from_dict(doc).seam_heat_share == 1.0


def test_condition_3_depression_is_in_table_2s_b10_range():
    from gtawid.io.paper import load_paper

    paper = load_paper()
    b10 = [paper.table2_row("depression", e).intercept for e in paper.conditions]
    h3, h2 = steady(condition="3")[0], steady(condition="2")[0]
    assert min(b10) <= h3 <= max(b10) and h3 > h2    # the gap: more sag, within the paper's


def test_a_pool_that_bridges_the_gap_is_the_gap_wider():
    # the plate's halves stand the gap apart, each heated by the flux that falls on its
    # metal with its face at the gap insulated (by images, the continuous plate's field):
    # each half melts as far from its face as the field from the centreline, so the pool
    # over a 0.5 mm gap, its beads and the surfaces of its balance are 0.5 mm = 10 pixel_x
    # wider than the field's melt (gap_bridge 0, the plant before; a TOML without the key),
    # and h is the two-surface balance on those widths, by hand from the plain plant's b
    # and bb (the pool's widths when h froze are the bead's at the stripe under constant
    # inputs, to 0.1 %)
    import tomllib
    from pathlib import Path

    from gtawid.io.physics_params import PhysicsParams
    from gtawid.sim.physics import depression

    g, px = 0.5, P.pixel_x
    assert P.gap_bridge == 1.0
    plain = steady(params=P.replace(gap_bridge=0.0), disturbances={"gap": g})
    bridged = steady(disturbances={"gap": g})
    np.testing.assert_allclose(bridged[1:] - plain[1:], [g / px, g / px], atol=1e-9)
    pressure = float(arc_state(120.0, 3.0, dict(no_disturbance(P), gap=g), P)["pressure"])
    for share, got in ((0.0, plain), (1.0, bridged)):
        hand = depression(plain[1] * px + share * g, plain[2] * px + share * g, pressure,
                          g, P) / P.pixel_y
        assert got[0] == pytest.approx(hand, rel=3e-3)
    assert bridged[0] > 1.05 * plain[0]
    doc = tomllib.loads(Path("experiments/physics.toml").read_text())
    del doc["disturbances"]["gap"]["bridge"]
    assert PhysicsParams.from_dict(doc).gap_bridge == 0.0


def test_a_disturbance_changes_the_gains_not_only_the_offset():
    # a blunter tip (30 -> 60 deg): lower pressure and a wider arc make h less sensitive to
    # current and more to arc length (noise-free steps)
    base = step_change(P, "current", 10.0, n=64, k0=20)[0, -1]
    blunt = step_change(P, "current", 10.0, n=64, k0=20,
                        disturbances={"tip_angle": 60.0})[0, -1]
    assert blunt < 0.9 * base


_SMALL_FIT: dict = {}


def small_fit():
    """Condition 1 of seed 0 with Eq. 8's noise, fitted alone (one fit for the tests that
    read it): the model and the paper."""
    if not _SMALL_FIT:
        from gtawid.ident.identify import Settings, identify
        from gtawid.io.paper import load_paper

        weld, = simulate_physics(seed=0, conditions=["1"])
        _SMALL_FIT["model"] = identify([weld], Settings(general=False, jobs=1)
                                       ).model_set().models["1"]
        _SMALL_FIT["paper"] = load_paper()
    return _SMALL_FIT["model"], _SMALL_FIT["paper"]


def small_fit_check(output: str, input: str) -> tuple[bool, bool, bool]:
    """(sign, gain in range, delay in range +- 2) of one channel of :func:`small_fit`
    against Table 2 (experiments/paper1996.toml), as `gtawid physics` counts them."""
    from gtawid.studies.physics import SIGN_MARGIN

    model, paper = small_fit()
    j, k = ("depression", "width").index(output), ("current", "arc_length").index(input)
    ch = model.outputs[output].channels[input]
    rows = [paper.table2_row(output, e) for e in paper.conditions]
    gains = [r.printed_static_gain[input] for r in rows]
    delays = [r.delay[input] for r in rows]
    general = paper.printed_static_gain[j, k]
    sign = (np.sign(ch.static_gain) == np.sign(general)
            and abs(ch.static_gain) >= SIGN_MARGIN * abs(general))
    return (bool(sign), bool(min(gains) <= ch.static_gain <= max(gains)),
            bool(min(delays) - 2 <= ch.delay <= max(delays) + 2))


@pytest.mark.parametrize("output,input", [
    ("depression", "current"), ("depression", "arc_length"), ("width", "current"),
    ("width", "arc_length")])
def test_a_small_fit_on_a_physics_weld_has_table_2s_signs_and_delays(output, input):
    # the calibration check on one weld (condition 1, seed 0, Eq. 8's noise): the fitted
    # gain has the sign of Eq. 8's printed gain clearly away from zero and lies in the
    # range of the six printed phi of Table 2; its delay in Table 2's range +- 2
    assert small_fit_check(output, input) == (True, True, True)


def test_the_widest_section_rule_keeps_the_steady_bead_and_reads_both_directions_at_once():
    # bead_width = "widest": the bead is as wide as the pool's widest section was when it
    # passed (the top; the back keeps the running maximum). Under constant inputs that is
    # the melt isotherm of each position's peak temperature ("peak", the running maximum,
    # computed on another path): the same top width within 0.5 %. After a step of arc
    # length the running maximum shows a lengthening (1 -> 5 mm) 2 samples before a
    # shortening (5 -> 1 mm); the widest
    # section shows both at the same sample. A TOML without the key loads "peak"; a bad
    # value is refused naming the key
    import tomllib
    from pathlib import Path

    from gtawid.io.physics_params import PhysicsParams

    widest, peak = P.replace(bead_width="widest"), P.replace(bead_width="peak")
    u = np.tile([[120.0], [3.0]], 50)
    a, b = (PhysicsPlant(q, noise=False, n_samples=50).simulate(u)[1, -1]
            for q in (widest, peak))
    assert b > 100 and abs(a - b) < 5e-3 * b

    def first(q, level, size):
        r = step_change(q, "arc_length", size, arc_length=level, n=54, k0=30)[1]
        return int(np.argmax(np.abs(r) > 0.05 * abs(r[-1])))

    assert first(peak, 5.0, -4.0) - first(peak, 1.0, 4.0) >= 2
    assert first(widest, 5.0, -4.0) == first(widest, 1.0, 4.0)
    doc = tomllib.loads(Path("experiments/physics.toml").read_text())
    assert PhysicsParams.from_dict(doc).bead_width == "widest"
    doc["material"]["bead_width"] = "widest!"
    with pytest.raises(DataFileError, match=r"material\.bead_width must be one of peak, widest"):
        PhysicsParams.from_dict(doc)
    del doc["material"]["bead_width"]
    assert PhysicsParams.from_dict(doc).bead_width == "peak"


def test_the_solidification_lag_delays_the_depressions_freeze_by_its_travel():
    # the depression is taken from the pool solidification_lag after the tail passed: a lag
    # of 1 s at 0.5 s per sample moves the step response of h about 2 samples earlier
    # (within 10 % of its final change: the tail is not exactly 2 mm longer at 1 s later),
    # and a file without the key (older copies of the TOML) loads with no lag
    import tomllib
    from pathlib import Path

    from gtawid.io.physics_params import PhysicsParams

    none, one = (step_change(P.replace(solidification_lag=lag), "current", 10.0, n=50,
                             k0=24)[0] for lag in (0.0, 1.0))
    assert np.abs(one[:-2] - none[2:]).max() < 0.1 * none[-1]
    assert np.argmax(one > 1e-9) < np.argmax(none > 1e-9)
    doc = tomllib.loads(Path("experiments/physics.toml").read_text())
    del doc["material"]["solidification_lag"]
    assert PhysicsParams.from_dict(doc).solidification_lag == 0.0


def test_the_voltage_rises_with_current_below_the_iec_load_line():
    # the arc voltage rises with current at a fixed arc length, by R_I per A, no more than
    # IEC 60974-1's conventional TIG load line (U = 10 V + 0.04 V/A I); zero at 120 A, so
    # the net power there is as without it; a TOML without the key loads with R_I = 0 (the
    # plant before), whose Q is proportional to I
    import tomllib
    from pathlib import Path

    from gtawid.io.physics_params import PhysicsParams

    assert 0.0 < P.voltage_current <= 0.04
    none = no_disturbance(P)
    flat = P.replace(voltage_current=0.0)
    q = {i: float(arc_state(i, 3.0, none, P)["power"]) for i in (105.0, 120.0, 135.0)}
    q0 = {i: float(arc_state(i, 3.0, none, flat)["power"]) for i in (105.0, 120.0, 135.0)}
    assert q[120.0] == pytest.approx(q0[120.0])
    assert q0[135.0] / q0[105.0] == pytest.approx(135.0 / 105.0)
    volts = P.voltage_offset + 3.0 * P.voltage_gradient
    assert q[135.0] / q[105.0] == pytest.approx(
        135.0 * (volts + 15.0 * P.voltage_current) / (105.0 * (volts - 15.0 * P.voltage_current)))
    doc = tomllib.loads(Path("experiments/physics.toml").read_text())
    del doc["arc"]["voltage_current"]
    assert PhysicsParams.from_dict(doc).voltage_current == 0.0


def test_the_noise_free_step_gains_lie_in_table_2s_ranges():
    # proxy of a full fit's gains-in-range check (a full fit per test is too slow): the noise-free
    # static gains of condition 1 over the designed excitation's levels (the chords a fit
    # sees: 105 -> 135 A at 3 mm, 1 -> 5 mm at 120 A) inside the range of Table
    # 2's six printed phi (experiments/paper1996.toml) with Eq. 8's sign, clearly away from
    # zero (studies.physics.SIGN_MARGIN); tolerance: none beyond the printed range
    from gtawid.io.paper import load_paper
    from gtawid.studies.physics import SIGN_MARGIN

    paper = load_paper()
    for k, (input, start, size) in enumerate((("current", 105.0, 30.0),
                                              ("arc_length", 1.0, 4.0))):
        gain = step_change(P, input, size, n=70, k0=24, **{input: start})[:2, -1] / size
        for j, output in enumerate(("depression", "width")):
            printed = [paper.table2_row(output, e).printed_static_gain[input]
                       for e in paper.conditions]
            general = paper.printed_static_gain[j, k]
            assert np.sign(gain[j]) == np.sign(general), (output, input)
            assert abs(gain[j]) >= SIGN_MARGIN * abs(general), (output, input)
            assert min(printed) <= gain[j] <= max(printed), (output, input, gain[j])
