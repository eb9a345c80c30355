"""The ``oe`` model class (:mod:`gtawid.ident.oe`): output-error models by free-run
prediction error, recorded in the ARX form.

Oracles: a simulated OE plant (its impulse responses written in closed form, ``b p^k``)
whose poles and numerators the fit recovers; the minimum of the sum of squared free-run
errors found by ``scipy.optimize.minimize`` on a simulation written out as the
difference equations (a loop, no lfilter); the ARX form's polynomials multiplied out by
hand; ``gtawid fit --model-class oe`` read back by models.json's readers (static gains
against the plant's ``B(1) / F(1)``).
"""

from __future__ import annotations


import numpy as np
import pytest
from conftest import synthetic_experiment
from helpers import fit_one_class, rows_after
from scipy.optimize import minimize

from gtawid.core.model import Channel, MAModel, OutputModel
from gtawid.ident.oe import arx_form, fit_oe

WINDOWS = {"current": (0, 2), "arc_length": (1, 1)}
POLES = {"current": 0.8, "arc_length": 0.5}
NUMERATORS = {"current": (0.5, 0.2), "arc_length": (-0.3,)}
TAPS = 80                                   # 0.8^80 ~ 2e-8: the truncation is invisible


def _truth() -> MAModel:
    """The OE plant ``q^-d B / (1 - p q^-1)`` per input as its impulse responses in
    closed form: ``h(d + j) = sum_i b_i p^(j - i)`` for ``j >= i``."""
    chans = {}
    for u, (d, _) in WINDOWS.items():
        p, b = POLES[u], NUMERATORS[u]
        h = [sum(bi * p ** (j - i) for i, bi in enumerate(b) if j >= i) for j in range(TAPS)]
        chans[u] = Channel(d, TAPS, tuple(h))
    return MAModel({"depression": OutputModel(chans, 1.0)})


def _experiment(sigma: float, n: int = 400, seed: int = 11):
    return synthetic_experiment("1", _truth(), n, seed=seed, sigma=sigma, hold=6)


def _rows(exp, start: int = 3) -> dict:
    return rows_after(exp, start)


def test_the_fit_recovers_the_poles_and_numerators_of_an_oe_plant():
    exp = _experiment(sigma=0.02)
    oe = fit_oe([exp], "depression", WINDOWS, _rows(exp))
    got = dict(zip(oe.param_names, oe.params))
    assert got["b0"] == pytest.approx(1.0, abs=0.02)
    for u in WINDOWS:
        assert -got[f"F:{u}"] == pytest.approx(POLES[u], abs=0.01)
        for j, b in enumerate(NUMERATORS[u], 1):
            assert got[f"{u}[{j}]"] == pytest.approx(b, abs=0.02)
    # the truth within 4 Gauss-Newton standard errors
    truth = [1.0, -0.8, 0.5, 0.2, -0.5, -0.3]
    assert np.all(np.abs(oe.params - truth) < 4 * oe.bse)
    assert oe.fit.sigma == pytest.approx(0.02, rel=0.15)
    # the record in the ARX form: A = (1 - 0.8 q^-1)(1 - 0.5 q^-1), b0 = level A(1)
    rec = dict(zip(oe.fit.param_names, oe.fit.params))
    assert (rec["depression[1]"], rec["depression[2]"]) == pytest.approx((1.3, -0.4),
                                                                          abs=0.02)
    assert rec["b0"] == pytest.approx(got["b0"] * (1 - 1.3 + 0.4), abs=0.01)
    assert oe.fit.bse.shape == oe.fit.params.shape and np.all(np.isfinite(oe.fit.bse))


def _loop_sse(theta: np.ndarray, exp, rows: np.ndarray) -> float:
    """The sum of squared free-run errors, the difference equations written out:
    ``x_c(k) = -f_c x_c(k-1) + sum_j b_cj u_c(k - d_c - j)``."""
    u = exp.input_deviations()
    level, f1, b11, b12, f2, b21 = theta
    x1 = np.zeros(exp.n)
    x2 = np.zeros(exp.n)
    for k in range(exp.n):
        x1[k] = (-f1 * (x1[k - 1] if k >= 1 else 0.0)
                 + b11 * (u[0, k - 1] if k >= 1 else 0.0)
                 + b12 * (u[0, k - 2] if k >= 2 else 0.0))
        x2[k] = -f2 * (x2[k - 1] if k >= 1 else 0.0) + b21 * (u[1, k - 2] if k >= 2 else 0.0)
    e = exp.outputs[0][rows] - level - x1[rows] - x2[rows]
    return float(e @ e)


def test_the_fit_is_the_least_squares_minimum_of_the_free_run_errors():
    exp = _experiment(sigma=0.3, n=150, seed=12)
    rows = _rows(exp)
    oe = fit_oe([exp], "depression", WINDOWS, rows)
    best = minimize(_loop_sse, oe.params + 0.02, args=(exp, rows["1"]), method="BFGS",
                    options={"gtol": 1e-9})
    assert oe.params == pytest.approx(best.x, abs=2e-4)
    assert oe.fit.rss == pytest.approx(best.fun, rel=1e-7)
    assert oe.fit.rss == pytest.approx(_loop_sse(oe.params, exp, rows["1"]), rel=1e-10)


def test_the_arx_form_multiplies_the_denominators_out():
    # (1 - 0.8 q^-1)(1 - 0.5 q^-1) = 1 - 1.3 q^-1 + 0.4 q^-2: ar = (1.3, -0.4)
    ar, chans = arx_form([-0.8, -0.5], [np.array([0.5, 0.2]), np.array([-0.3])],
                         list(WINDOWS.values()))
    assert ar == pytest.approx((1.3, -0.4))
    # current: (0.5 q^-1 + 0.2 q^-2)(1 - 0.5 q^-1) = 0.5 q^-1 - 0.05 q^-2 - 0.1 q^-3
    assert (chans[0].delay, chans[0].order) == (0, 3)
    assert chans[0].coefficients == pytest.approx((0.5, -0.05, -0.1))
    # arc_length (delay 1): -0.3 q^-2 (1 - 0.8 q^-1) = -0.3 q^-2 + 0.24 q^-3
    assert (chans[1].delay, chans[1].order) == (1, 2)
    assert chans[1].coefficients == pytest.approx((-0.3, 0.24))


def test_the_recorded_model_simulates_as_the_oe_model():
    exp = _experiment(sigma=0.02)
    oe = fit_oe([exp], "depression", WINDOWS, _rows(exp))
    u = exp.input_deviations()
    free = oe.fit.model.predict(u)               # the ARX form, from rest
    got = dict(zip(oe.param_names, oe.params))
    theta = np.array([got[k] for k in ("b0", "F:current", "current[1]", "current[2]",
                                       "F:arc_length", "arc_length[1]")])
    rows = np.arange(exp.n)
    e = exp.outputs[0] - free
    assert float(e @ e) == pytest.approx(_loop_sse(theta, exp, rows), rel=1e-8)


def test_fit_model_class_oe_writes_a_model_every_arx_reader_reads(tmp_path):
    _, _, doc, m = fit_one_class(tmp_path, _experiment(sigma=0.02, n=300), "oe",
                                 "--max-delay", 1, "--max-order", 2, "--max-na", 2)
    assert doc["settings"]["max_na"] == 2
    assert m.model_class == "oe" and m.outputs["depression"].na == 2
    # B(1) / F(1): 0.7 / 0.2 = 3.5 and -0.3 / 0.5 = -0.6 (the truth), within noise
    assert m.static_gain()[0] == pytest.approx([3.5, -0.6], abs=0.05)


def test_an_oe_entry_is_not_at_the_na_edge_of_the_arx_search_it_started_from():
    # the oe record's na is one pole per input; the ARX search's na (here at max_na) is
    # not its own, so no "na = max_na (widen --max-na)" note; an ARX entry keeps its note
    from types import SimpleNamespace

    from gtawid.ident.identify import with_edges
    search = SimpleNamespace(na=4, max_na=4, at_edge=lambda: {"u": ()})
    entry = lambda na: {"channels": {"u": {}}, "ar": {"na": na}}  # noqa: E731
    # an oe entry: not at the edge, whatever its na (also 4, as many poles as the
    # ARX search's na); an ARX entry at max_na is
    assert with_edges(entry(2), search, na_searched=False)["ar"]["at_edge"] == []
    assert with_edges(entry(4), search, na_searched=False)["ar"]["at_edge"] == []
    assert with_edges(entry(4), search)["ar"]["at_edge"] == ["na"]
