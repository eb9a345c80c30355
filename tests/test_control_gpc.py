"""GPC against textbook numbers, and the GPC = DMC identity for an FIR plant.

Reference values (worked textbook cases, with the sources named in each):
- B1 (billtubbs/mpc-code test_gpc_eqn.m, GEL-7029 hw 6): A = 1 - 0.8 q^-1, B = 0.4, C = 1,
  delay 2, Hp = 4, Hc = 1, lambda = 0.1.
- B2 (GEL-7029 exercise 6.6): A = 1 - 0.9 q^-1, B = -0.6, C = 1 - 0.7 q^-1, delay 1,
  N = Nu = 1, lambda = 0.1; moves with the exact (unrounded) coefficients.
"""

from __future__ import annotations

import numpy as np
import pytest

from gtawid.control.gpc import diophantine, siso_gpc, simulate_siso, step_response
from gtawid.control.predictive import FIRModel
from gtawid.errors import ControlError


def test_b1_step_response_free_response_rows_and_gain():
    assert step_response([1, -0.8], [0.4], 4) == pytest.approx([0.4, 0.72, 0.976, 1.1808])
    g = siso_gpc([1, -0.8], [0.4], delay=2, horizon=4, control_horizon=1, weight=0.1,
                 first=1)
    assert g.F == pytest.approx(np.array([[1.8, -0.8], [2.44, -1.44], [2.952, -1.952],
                                          [3.3616, -2.3616]]), abs=1e-12)
    assert g.G[:, 0] == pytest.approx([0, 0.4, 0.72, 0.976])
    assert g.K1 == pytest.approx([0, 0.231084, 0.415950, 0.563844], abs=5e-7)
    # the hand formula of the note: K1 = column / (lambda + sum of squares)
    assert g.K1 == pytest.approx(np.array([0, 0.4, 0.72, 0.976]) / (0.1 + 1.630976))


def test_b2_t_filter_gain_and_moves():
    g = siso_gpc([1, -0.9], [-0.6], delay=1, horizon=1, control_horizon=1, weight=0.1,
                 c=[1, -0.7])
    assert g.F[0] == pytest.approx([1.2, -0.9])
    assert g.gamma[0, 0] == pytest.approx(-0.42)
    assert g.K1[0] == pytest.approx(-0.6 / 0.46)
    assert g.K1[0] == pytest.approx(-1.3043478, abs=1e-7)
    du = simulate_siso(g, 1.0, 4)
    assert du == pytest.approx([-1.304348, 0.635161, 0.517547, 0.089499], abs=1e-6)


def test_diophantine_identity_holds():
    """C = E_j A~ + q^-j F_j, checked by polynomial multiplication."""
    at = np.convolve([1, -0.9, 0.2], [1, -1])
    c = [1, -0.5]
    E, F = diophantine(at, c, 5)
    for j in range(1, 6):
        lhs = np.convolve(E[j - 1, :j], at)
        rhs = np.zeros(max(lhs.size, j + F.shape[1]))
        rhs[:lhs.size] += lhs
        rhs[j:j + F.shape[1]] += F[j - 1]
        want = np.zeros(rhs.size)
        want[:2] = c
        assert rhs == pytest.approx(want, abs=1e-12)


def test_fir_gpc_free_response_equals_dmc():
    rng = np.random.default_rng(4)
    d, taps = 3, rng.normal(size=9)
    n2 = 8
    g = siso_gpc([1.0], taps, delay=d + 1, horizon=n2, control_horizon=2, weight=0.3,
                 first=1)
    u = rng.normal(size=40)
    du = np.diff(np.concatenate([[0.0], u]))
    y_k = 2.5                       # any measured output
    gpc = g.free_response([y_k], du[::-1])
    kern = np.zeros((1, 1, d + 1 + taps.size))
    kern[0, 0, d + 1:] = taps
    fir = FIRModel(kern, np.zeros(1))
    dyn = fir.free_dynamic(u[None, :], n2)[0]
    dmc = y_k + dyn[1:] - dyn[0]
    assert np.max(np.abs(gpc - dmc)) < 1e-12
    # and the step responses agree with the dynamic matrix column
    assert g.G[:, 0] == pytest.approx(fir.step_responses(n2)[0, 0, 1:], abs=1e-12)


@pytest.mark.parametrize("kw, frag", [
    (dict(delay=3, horizon=2), "not longer than the delay"),
    (dict(delay=0, horizon=2), "delay must be"),
    (dict(delay=1, horizon=3, control_horizon=4), "control_horizon"),
    (dict(delay=1, horizon=3, weight=-1.0), "weight"),
])
def test_bad_designs(kw, frag):
    with pytest.raises(ControlError, match=frag):
        siso_gpc([1, -0.5], [1.0], **kw)


def test_t_filter_on_an_fir_plant_is_dmc_with_a_smoothed_offset():
    """GPC with C = 1 - c q^-1 on an FIR plant = DMC with d^ = EWMA(y - y_m), factor c
    (the identity the ``fixed`` controller's t_filter relies on)."""
    from scipy.signal import lfilter

    rng = np.random.default_rng(1)
    d, taps, c, n2 = 2, rng.normal(size=5), 0.7, 6
    g = siso_gpc([1.0], taps, delay=d + 1, horizon=n2, c=[1, -c], first=1)
    u, y = rng.normal(size=30), rng.normal(size=31)          # u(0..29), y(0..30), k = 30
    du = np.diff(np.concatenate([[0.0], u]))
    gpc = g.free_response(lfilter([1], [1, -c], y)[::-1], lfilter([1], [1, -c], du)[::-1])
    kern = np.zeros((1, 1, d + 1 + taps.size))
    kern[0, 0, d + 1:] = taps
    fir = FIRModel(kern, np.zeros(1))
    y_m = np.array([fir.free_dynamic(u[None, :t], 0)[0, 0] for t in range(31)])
    d_hat = lfilter([1 - c], [1, -c], y - y_m)[-1]
    dmc = fir.free_dynamic(u[None, :], n2)[0, 1:] + d_hat
    assert np.max(np.abs(gpc - dmc)) < 1e-12
