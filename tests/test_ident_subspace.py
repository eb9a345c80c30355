"""The ``subspace`` model class (:mod:`gtawid.ident.subspace`): one common denominator
per output, its poles from PO-MOESP, refined by free-run prediction error, recorded in
the ARX form.

Oracles: a simulated plant of known poles and numerators (its impulse responses from the
partial-fraction closed form ``sum_r c_r p_r^k``, not a filter); the subspace poles of a
noiseless record against those poles; the BIC of each order recomputed from regressors
built by the difference equations written out (a loop) and ``numpy.linalg.lstsq``; the
minimum of the free-run errors found by ``scipy.optimize.minimize`` (BFGS) on the loop
simulation; ``gtawid fit --model-class subspace`` read back by models.json's readers
(static gains against ``B(1) / A(1)`` of the plant).
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from conftest import synthetic_experiment
from helpers import fit_one_class, rows_after, run
from scipy.optimize import minimize

from gtawid.core.model import Channel, MAModel, OutputModel
from gtawid.ident.subspace import fit_subspace, moesp_poles
from gtawid.io.store import write_experiments

POLES = (0.85, 0.5)                     # A(q) = (1 - 0.85 q^-1)(1 - 0.5 q^-1)
NUMERATORS = {"current": (0.4, 0.1), "arc_length": (-0.3, 0.2)}
DELAYS = {"current": 0, "arc_length": 2}
TAPS = 150                              # 0.85^150 ~ 3e-11: the truncation is invisible


def _impulse(b) -> np.ndarray:
    """``h(j)``, j = 1.. TAPS, of ``(b1 q^-1 + b2 q^-2) / A(q)`` in closed form: the
    partial fractions ``1 / A = sum_r c_r / (1 - p_r q^-1)``, ``c_r = p_r / (p_r - p_s)``,
    so ``g(k) = sum_r c_r p_r^k`` is the impulse response of ``1 / A``."""
    p1, p2 = POLES
    k = np.arange(TAPS)
    g = (p1 / (p1 - p2)) * p1 ** k + (p2 / (p2 - p1)) * p2 ** k
    h = b[0] * g + b[1] * np.r_[0.0, g[:-1]]
    return h


def _truth() -> MAModel:
    chans = {u: Channel(DELAYS[u], TAPS, tuple(_impulse(NUMERATORS[u]))) for u in DELAYS}
    return MAModel({"depression": OutputModel(chans, 1.0)})


def _gain(u: str) -> float:
    return sum(NUMERATORS[u]) / ((1 - POLES[0]) * (1 - POLES[1]))


def _experiment(sigma: float, n: int = 500, seed: int = 21):
    return synthetic_experiment("1", _truth(), n, seed=seed, sigma=sigma, hold=3)


def _rows(exp, start: int = 4) -> dict:
    return rows_after(exp, start)


def _shifted(exp) -> np.ndarray:
    """The input deviations, each shifted by its channel's delay (numpy, by hand)."""
    u = exp.input_deviations()
    return np.stack([np.r_[np.zeros(DELAYS[c]), u[i, :exp.n - DELAYS[c]]]
                     for i, c in enumerate(exp.input_names)])


def test_the_subspace_poles_of_a_noiseless_record_are_the_plants():
    exp = _experiment(sigma=0.0)
    poles = moesp_poles([(_shifted(exp), exp.outputs[0])], [2, 3])
    assert np.sort(poles[2].real) == pytest.approx(sorted(POLES), abs=1e-6)
    assert np.max(np.abs(poles[2].imag)) < 1e-6


def test_the_fit_recovers_the_denominator_and_numerators():
    exp = _experiment(sigma=0.01)
    sf = fit_subspace([exp], "depression", DELAYS, _rows(exp))
    assert sf.states == 2 and sf.refined
    m = sf.fit.model
    a = np.poly(POLES)                          # [1, -1.35, 0.425]
    assert m.ar == pytest.approx(tuple(-a[1:]), abs=2e-3)
    for u in DELAYS:
        ch = m.channels[u]
        assert (ch.delay, ch.order) == (DELAYS[u], 2)
        assert ch.coefficients == pytest.approx(NUMERATORS[u], abs=5e-3)
        assert m.gain(u) == pytest.approx(_gain(u), rel=1e-2)
    # the intercept is b0 = level A(1): the level 1.0
    assert m.intercept == pytest.approx(np.sum(a), abs=2e-3)
    # the truth within 4 standard errors of the ARX-form record
    rec = dict(zip(sf.fit.param_names, sf.fit.params))
    bse = dict(zip(sf.fit.param_names, sf.fit.bse))
    truth = {"depression[1]": -a[1], "depression[2]": -a[2], "current[1]": 0.4,
             "current[2]": 0.1, "arc_length[1]": -0.3, "arc_length[2]": 0.2}
    for k, v in truth.items():
        assert abs(rec[k] - v) < 4 * bse[k], k


def _loop(theta, exp, n_states: int):
    """The free run ``A(q) x = sum_c q^-d_c B_c(q) u_c`` as the difference equations
    (a loop): ``x(k) = -sum_i a_i x(k-i) + sum_c sum_j b_cj u_c(k - d_c - j)``;
    ``theta = [level, a_1..a_n, b_current, b_arc_length]``."""
    u = exp.input_deviations()
    level, a = theta[0], theta[1:1 + n_states]
    b = [theta[1 + n_states:1 + 2 * n_states], theta[1 + 2 * n_states:1 + 3 * n_states]]
    x = np.zeros(exp.n)
    for k in range(exp.n):
        acc = -sum(a[i - 1] * x[k - i] for i in range(1, n_states + 1) if k - i >= 0)
        for c, name in enumerate(exp.input_names):
            d = DELAYS[name]
            acc += sum(b[c][j - 1] * u[c, k - d - j] for j in range(1, n_states + 1)
                       if k - d - j >= 0)
        x[k] = acc
    return level + x


def test_the_fit_is_the_minimum_of_the_free_run_errors():
    exp = _experiment(sigma=0.3, n=160, seed=5)
    rows = _rows(exp)["1"]
    sf = fit_subspace([exp], "depression", DELAYS, {"1": rows}, max_states=2)
    m = sf.fit.model
    a1 = 1.0 - sum(m.ar)
    theta = np.r_[m.intercept / a1, -np.asarray(m.ar),
                  m.channels["current"].coefficients, m.channels["arc_length"].coefficients]

    def sse(th):
        e = exp.outputs[0][rows] - _loop(th, exp, 2)[rows]
        return float(e @ e)

    assert sf.fit.rss == pytest.approx(sse(theta), rel=1e-9)
    best = minimize(sse, theta + 0.01, method="BFGS", options={"gtol": 1e-8})
    assert best.fun >= sf.fit.rss * (1 - 1e-6)
    assert theta == pytest.approx(best.x, abs=5e-3)


def test_the_order_is_the_least_bic_of_the_least_squares_models_on_the_subspace_poles():
    exp = _experiment(sigma=0.1, n=300, seed=8)
    rows = _rows(exp, 20)["1"]
    sf = fit_subspace([exp], "depression", DELAYS, {"1": rows}, max_states=4)
    u = exp.input_deviations()
    poles = moesp_poles([(_shifted(exp), exp.outputs[0])], [1, 2, 3, 4], 15)
    y = exp.outputs[0][rows]
    for n, p in poles.items():
        a = np.real(np.poly(p))
        cols = [np.ones(exp.n)]
        for c, name in enumerate(exp.input_names):      # u_c / A by the recursion
            f = np.zeros(exp.n)
            for k in range(exp.n):
                f[k] = u[c, k] - sum(a[i] * f[k - i] for i in range(1, n + 1) if k >= i)
            d = DELAYS[name]
            cols += [np.r_[np.zeros(d + j), f[:exp.n - d - j]] for j in range(1, n + 1)]
        x = np.column_stack(cols)[rows]
        rss = float(np.sum((y - x @ np.linalg.lstsq(x, y, rcond=None)[0]) ** 2))
        k = 1 + 3 * n
        assert sf.bic["output", n] == pytest.approx(len(y) * np.log(rss / len(y)) + k * np.log(len(y)),
                                          rel=1e-8)
    assert (sf.poles_from, sf.states) == min(sf.bic, key=sf.bic.get)


def test_a_record_too_short_for_the_subspace_estimate_is_a_search_error():
    from gtawid.errors import SearchError
    exp = _experiment(sigma=0.1, n=12)
    with pytest.raises(SearchError, match="depression: too few runs of consecutive "
                                          "measured samples for the subspace class"):
        fit_subspace([exp], "depression", DELAYS, _rows(exp))


def test_fit_model_class_subspace_writes_a_model_every_arx_reader_reads(tmp_path):
    _, _, doc, m = fit_one_class(tmp_path, _experiment(sigma=0.02, n=400), "subspace",
                                 "--max-delay", 3, "--max-order", 3, "--max-na", 2)
    assert m.model_class == "subspace" and m.outputs["depression"].na >= 2
    # the order is recorded beside the ARX form: the states are its na
    entry = doc["models"]["1"]["outputs"]["depression"]
    assert entry["subspace"]["states"] == entry["ar"]["na"] == m.outputs["depression"].na
    assert entry["subspace"]["max_states"] == 10 and entry["subspace"]["at_edge"] is False
    assert entry["subspace"]["poles_from"] == "output"
    assert m.static_gain()[0] == pytest.approx([_gain("current"), _gain("arc_length")],
                                               rel=0.03)


def test_the_class_choice_scores_the_subspace_class(tmp_path):
    train = _experiment(sigma=0.02, n=400, seed=3)
    held = _experiment(sigma=0.02, n=200, seed=4)
    store = write_experiments(tmp_path / "s.h5", [train])
    val = write_experiments(tmp_path / "v.h5", [held])
    out = tmp_path / "m.json"
    r = run("fit", store, "--out", out, "--validate", val, "--max-delay", 3,
            "--max-order", 4, "--max-na", 2, "--jobs", 1, "--no-general")
    assert r.exit_code == 0, r.output
    choice = json.loads(out.read_text())["validation"]["class_choice"]
    scored = {s["model_class"]: s["fit_free"] for s in choice["scores"]
              if s["output"] == "depression"}
    assert set(scored) == {"ma", "arx", "fir-kernel", "oe", "subspace"}
    # the plant is of the class: its free run fits the held-out weld best (to noise)
    assert scored["subspace"] >= max(v for v in scored.values() if v is not None) - 0.5
    assert scored["subspace"] > 95


def test_a_same_sample_channel_keeps_its_lag_zero():
    # current acts from lag 0 (delay -1: 0.4 u(k) + 0.1 u(k-1), over A)
    delays = {"current": -1, "arc_length": 2}
    chans = {u: Channel(delays[u], TAPS, tuple(_impulse(NUMERATORS[u]))) for u in delays}
    exp = synthetic_experiment("1", MAModel({"depression": OutputModel(chans, 1.0)}), 500,
                               seed=9, sigma=0.01, hold=3)
    sf = fit_subspace([exp], "depression", delays, _rows(exp))
    ch = sf.fit.model.channels["current"]
    assert (ch.delay, sf.states) == (-1, 2)
    assert ch.coefficients == pytest.approx(NUMERATORS["current"], abs=5e-3)
    assert sf.fit.model.gain("current") == pytest.approx(_gain("current"), rel=1e-2)


def test_the_poles_of_several_outputs_are_estimated_together():
    # two outputs of one second-order state (A shared), a noiseless record: the joint
    # estimate (order 2) finds the plant's poles; each output's fit scores them too
    other = {"current": (0.2, -0.05), "arc_length": (0.1, 0.3)}
    outs = {"depression": OutputModel({u: Channel(DELAYS[u], TAPS,
                                                  tuple(_impulse(NUMERATORS[u])))
                                       for u in DELAYS}, 1.0),
            "width": OutputModel({u: Channel(DELAYS[u], TAPS, tuple(_impulse(other[u])))
                                  for u in DELAYS}, 2.0)}
    exp = synthetic_experiment("1", MAModel(outs), 500, seed=2, sigma=0.0, hold=3)
    u = exp.input_deviations()
    # two inputs over one A of order 2 (McMillan degree 4) and arc_length's delay 2
    # undelayed (2 states more): order 6, the poles 0.85 and 0.5 twice, 0 twice
    poles = moesp_poles([(u, exp.outputs)], [6])
    assert np.sort(np.abs(poles[6])) == pytest.approx([0, 0, 0.5, 0.5, 0.85, 0.85],
                                                      abs=1e-5)
    sf = fit_subspace([exp], "width", DELAYS, _rows(exp))
    assert {src for src, _ in sf.bic} == {"output", "outputs"}
    assert sf.fit.model.gain("current") == pytest.approx(
        sum(other["current"]) / ((1 - POLES[0]) * (1 - POLES[1])), rel=1e-3)


def _plant(den, nums, delays, taps):
    """An output over ``A = den`` from its numerators (on lags 1..), as truncated impulse
    responses simulated by scipy's lfilter (not gtawid's code)."""
    from scipy.signal import lfilter
    pulse = np.r_[1.0, np.zeros(taps - 1)]
    return OutputModel({u: Channel(delays[u], taps - 1,
                                   tuple(lfilter(np.r_[0.0, b], den, pulse)[1:]))
                        for u, b in nums.items()}, 0.5)


PLANTS = {  # name: (A(q), {input: B(q) on lags 1..}, {input: delay}, taps, hold, n)
    "first order, tau 2": (np.poly([np.exp(-1 / 2)]), {"current": (0.4,),
                                                        "arc_length": (-0.2,)},
                           {"current": 0, "arc_length": 1}, 60, 3, 400),
    "first order, tau 100": (np.poly([np.exp(-1 / 100)]), {"current": (0.01,),
                                                            "arc_length": (0.02,)},
                             {"current": 2, "arc_length": 0}, 2500, 60, 2000),
    "second order, nonminimum phase": (np.poly([0.9, 0.7]),
                                       {"current": (-0.3, 0.6),   # a zero at z = 2
                                        "arc_length": (0.2, 0.1)},
                                       {"current": 0, "arc_length": 3}, 300, 6, 800),
}


@pytest.mark.parametrize("name", list(PLANTS))
def test_slow_fast_and_nonminimum_phase_plants_are_recovered(name):
    den, nums, delays, taps, hold, n = PLANTS[name]
    exp = synthetic_experiment("1", MAModel({"depression": _plant(den, nums, delays, taps)}),
                               n, seed=13, sigma=0.002, hold=hold)
    sf = fit_subspace([exp], "depression", delays, _rows(exp))
    m = sf.fit.model
    assert sf.states == len(den) - 1
    poles = np.sort(np.abs(np.roots(m.denominator)))
    assert poles == pytest.approx(np.sort(np.abs(np.roots(den))), abs=5e-3)
    for u, b in nums.items():
        assert m.gain(u) == pytest.approx(sum(b) / np.sum(den), rel=1e-2)
    if "nonminimum" in name:                       # the zero outside the unit circle
        zero = np.roots(m.channels["current"].coefficients)
        assert np.abs(zero) == pytest.approx([2.0], rel=2e-2)


def test_a_cross_coupled_three_by_three_is_recovered_output_by_output():
    # three inputs, three outputs, each over its own second-order A, every input acting
    # on every output (cross-coupling); each output fitted alone, the joint poles beside
    inputs = ("current", "arc_length", "speed")
    dens = [np.poly([0.8, 0.5]), np.poly([0.9, 0.3]), np.poly([0.7, 0.6])]
    rng = np.random.default_rng(4)
    nums = [{u: tuple(rng.uniform(-0.5, 0.5, 2)) for u in inputs} for _ in range(3)]
    delays = {"current": 0, "arc_length": 1, "speed": 2}
    outs = {f"y{j}": _plant(dens[j], nums[j], delays, 200) for j in range(3)}
    exp = synthetic_experiment("1", MAModel(outs), 900, seed=6, sigma=0.002, hold=4)
    for j in range(3):
        sf = fit_subspace([exp], f"y{j}", delays, _rows(exp))
        m = sf.fit.model
        assert np.sort(np.abs(np.roots(m.denominator))) == pytest.approx(
            np.sort(np.abs(np.roots(dens[j]))), abs=5e-3)
        for u in inputs:
            assert m.gain(u) == pytest.approx(sum(nums[j][u]) / np.sum(dens[j]), rel=1e-2,
                                              abs=1e-3)


def test_an_order_at_the_largest_considered_is_said():
    # a second-order plant with max_states 1: the one order considered is chosen, at
    # the edge; with 1..4 the plant's 2 is interior
    den, nums, delays, taps, hold, n = PLANTS["second order, nonminimum phase"]
    exp = synthetic_experiment("1", MAModel({"depression": _plant(den, nums, delays, taps)}),
                               n, seed=13, sigma=0.002, hold=hold)
    low = fit_subspace([exp], "depression", delays, _rows(exp), max_states=1)
    assert (low.states, low.max_states, low.at_edge) == (1, 1, True)
    four = fit_subspace([exp], "depression", delays, _rows(exp), max_states=4)
    assert (four.states, four.max_states, four.at_edge) == (2, 4, False)
    assert {n for _, n in four.bic} == {1, 2, 3, 4}


def test_records_of_other_levels_and_with_gaps_give_the_plants_poles():
    # noiseless: two recordings at levels 1 and 3 (one constant input each in the
    # Hankel matrices), and an output unmeasured at its first 21 samples and at every
    # 20th (a window with a gap is left out): the poles exactly, to 1e-6
    a = _experiment(sigma=0.0, seed=31)
    b = dataclasses.replace(_experiment(sigma=0.0, seed=32), name="2")
    b = dataclasses.replace(b, outputs=b.outputs + 2.0)
    gappy = np.ones(b.n, bool)
    gappy[:21] = False
    gappy[::20] = False
    b = dataclasses.replace(b, measured=gappy[None, :],
                            outputs=np.where(gappy, b.outputs, np.nan))
    poles = moesp_poles([(_shifted(e), e.outputs[0]) for e in (a, b)], [2], 8)
    assert np.sort(poles[2].real) == pytest.approx(sorted(POLES), abs=1e-6)
    # and the fit of both, each recording its own level (joint offsets)
    rows = {"1": np.arange(4, a.n), "2": np.flatnonzero(gappy & (np.arange(b.n) >= 4))}
    sf = fit_subspace([a, b], "depression", DELAYS, rows)
    m = sf.fit.model
    a1 = 1.0 - sum(m.ar)
    assert {k: v / a1 for k, v in m.intercept.items()} == pytest.approx({"1": 1.0, "2": 3.0},
                                                                        abs=1e-6)
    assert m.gain("current") == pytest.approx(_gain("current"), rel=1e-6)


def test_a_refinement_that_leaves_the_unit_circle_is_not_kept(monkeypatch):
    import scipy.optimize

    exp = _experiment(sigma=0.01)
    honest = fit_subspace([exp], "depression", DELAYS, _rows(exp))

    def unstable(fun, x0, **kw):            # a "refinement" with a pole at 1.5
        x = np.array(x0, dtype=float)
        x[1:3] = -np.poly([1.5, 0.5])[1:] * -1
        return scipy.optimize.OptimizeResult(x=x, cost=0.0)
    monkeypatch.setattr(scipy.optimize, "least_squares", unstable)
    sf = fit_subspace([exp], "depression", DELAYS, _rows(exp))
    assert not sf.refined and sf.fit.model.pole_radius() < 1
    # the start is kept: the least-squares numerators on the subspace poles, near the fit
    assert sf.fit.model.gain("current") == pytest.approx(honest.fit.model.gain("current"),
                                                         rel=2e-2)
