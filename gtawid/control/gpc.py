"""SISO generalized predictive control (Clarke, Mohtadi & Tuffs 1987) on a CARIMA model.

This module owns the polynomial form of GPC: the Diophantine recursion, the T-filter, the
free response and the gain row of the receding-horizon law. The CARIMA model is::

    A(q^-1) y(k) = B(q^-1) u(k - delay) + C(q^-1) xi(k) / Delta,    Delta = 1 - q^-1

with ``A`` and ``C`` monic, ``delay >= 1`` samples and ``C`` the T-filter (a controller
parameter). Writing ``A~ = Delta A`` and ``B' = q^-(delay-1) B``, the recursion solves for
``j = 1..N2``::

    C = E_j A~ + q^-j F_j,        E_j B' = G_j C + q^-j Gamma_j        (deg G_j = j - 1)

and the j-step prediction is ``y^(k+j) = G_j Delta u(k+j-1) + Gamma_j Delta u_f(k-1) +
F_j y_f(k)`` with the filtered signals ``y_f = y / C`` and ``Delta u_f = Delta u / C``.
The coefficients of ``G_j`` are the step response of ``B' / A``; the first two terms with
the future moves left out are the free response ``y0``. With the cost
``sum_{j=N1..N2} (y^(k+j) - w(k+j))^2 + lambda sum_{j<Nu} Delta u(k+j)^2`` the applied move
is ``Delta u(k) = K1 (w - y0)``, ``K1`` the first row of ``(G'G + lambda I)^-1 G'``.

For the moving-average models of the paper (``A = 1``, ``C = 1``) this is dynamic matrix
control; :mod:`gtawid.control.predictive` implements that form for several inputs and
outputs, and the tests check that both give the same free response.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from gtawid.errors import ControlError


def _poly(p: Sequence[float], name: str, monic: bool = False) -> np.ndarray:
    try:
        a = np.atleast_1d(np.asarray(p, dtype=float))
    except (TypeError, ValueError):
        raise ControlError(f"{name} must be a sequence of numbers, got {p!r}") from None
    if a.ndim != 1 or a.size == 0 or not np.all(np.isfinite(a)):
        raise ControlError(f"{name} must be a non-empty 1-d sequence of finite numbers, "
                           f"got {p!r}")
    if monic and a[0] != 1.0:
        raise ControlError(f"{name} must be monic (first coefficient 1), got {a[0]!r}")
    return a


def diophantine(a_tilde: Sequence[float], c: Sequence[float], horizon: int
                ) -> tuple[np.ndarray, np.ndarray]:
    """Solve ``C = E_j A~ + q^-j F_j`` for ``j = 1..horizon`` by the standard recursion.

    Parameters
    ----------
    a_tilde, c : sequence of float
        Monic polynomials in ``q^-1`` (coefficients of ``q^0, q^-1, ...``).
    horizon : int
        Largest ``j`` (>= 1).

    Returns
    -------
    E : ndarray, shape (horizon, horizon)
        Row ``j-1`` holds ``E_j`` (degree ``j-1``), zero-padded.
    F : ndarray, shape (horizon, nf)
        Row ``j-1`` holds ``F_j``, ``nf = max(len(a_tilde), len(c)) - 1``.

    Examples
    --------
    >>> E, F = diophantine([1.0, -1.8, 0.8], [1.0], 2)
    >>> F.round(4).tolist()
    [[1.8, -0.8], [2.44, -1.44]]
    """
    at = _poly(a_tilde, "a_tilde", monic=True)
    cc = _poly(c, "c", monic=True)
    n = max(at.size, cc.size)
    at = np.pad(at, (0, n - at.size + 1))
    cc = np.pad(cc, (0, n - cc.size + 1))
    E = np.zeros((horizon, horizon))
    F = np.zeros((horizon, n - 1))
    f = cc[1:n] - at[1:n]            # F_1 = q (C - A~), E_1 = 1
    E[0, 0] = 1.0
    F[0] = f
    for j in range(1, horizon):
        e = f[0]                      # e_j = f_{j,0}
        E[j, :j] = E[j - 1, :j]
        E[j, j] = e
        f = np.append(f[1:], 0.0) - e * at[1:n]
        F[j] = f
    return E, F


def step_response(a: Sequence[float], b: Sequence[float], n: int) -> np.ndarray:
    """The first ``n`` samples of the unit-step response of ``B(q^-1) / A(q^-1)``.

    Examples
    --------
    >>> step_response([1.0, -0.8], [0.4], 4).round(4).tolist()
    [0.4, 0.72, 0.976, 1.1808]
    """
    from scipy.signal import lfilter

    return lfilter(_poly(b, "b"), _poly(a, "a", monic=True), np.ones(n))


def _series_divide(p: np.ndarray, c: np.ndarray, n: int) -> np.ndarray:
    """The first ``n`` coefficients of the power series ``p / c`` (``c`` monic)."""
    from scipy.signal import lfilter

    x = np.zeros(n)
    x[:min(n, p.size)] = p[:n]
    return lfilter([1.0], c, x)


@dataclass(frozen=True, eq=False)
class SISOGPC:
    """A GPC design for one input and one output (see the module docstring).

    Attributes
    ----------
    a, b, c : ndarray
        The CARIMA polynomials (``c`` the T-filter; ``[1.0]`` for none).
    delay : int
        Samples from ``u`` to the first effect on ``y`` (>= 1).
    first, horizon, control_horizon : int
        ``N1``, ``N2``, ``Nu``.
    weight : float
        ``lambda`` (>= 0), per squared input unit.
    F : ndarray, shape (N2, nf)
        Row ``j-1``: ``F_j``, weights of ``y_f(k), y_f(k-1), ...``.
    gamma : ndarray, shape (N2, ng)
        Row ``j-1``: ``Gamma_j``, weights of ``Delta u_f(k-1), Delta u_f(k-2), ...``.
    G : ndarray, shape (N2 - N1 + 1, Nu)
        Forced-response (dynamic) matrix of rows ``j = N1..N2``.
    gain : ndarray, shape (Nu, N2 - N1 + 1)
        ``(G'G + lambda I)^-1 G'``; its first row ``K1`` gives the applied move.
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    delay: int
    first: int
    horizon: int
    control_horizon: int
    weight: float
    F: np.ndarray
    gamma: np.ndarray
    G: np.ndarray
    gain: np.ndarray

    @property
    def K1(self) -> np.ndarray:
        """The gain row of the applied move ``Delta u(k) = K1 (w - y0)``."""
        return self.gain[0]

    def free_response(self, yf: Sequence[float], duf: Sequence[float]) -> np.ndarray:
        """``y0(k+j)``, ``j = N1..N2``: the prediction with no future moves.

        Parameters
        ----------
        yf : sequence of float
            Filtered outputs ``y_f(k), y_f(k-1), ...`` (newest first; missing ones 0).
        duf : sequence of float
            Filtered moves ``Delta u_f(k-1), Delta u_f(k-2), ...`` (newest first).
        """
        y = np.zeros(self.F.shape[1])
        d = np.zeros(self.gamma.shape[1])
        yv, dv = np.asarray(yf, float)[:y.size], np.asarray(duf, float)[:d.size]
        y[:yv.size], d[:dv.size] = yv, dv
        return (self.F @ y + self.gamma @ d)[self.first - 1:]


def siso_gpc(a: Sequence[float], b: Sequence[float], *, delay: int, horizon: int,
             control_horizon: int = 1, weight: float = 0.0,
             c: Sequence[float] = (1.0,), first: int | None = None) -> SISOGPC:
    """Design a SISO GPC: Diophantine recursion, free-response and forced-response terms.

    Parameters
    ----------
    a, b : sequence of float
        ``A`` (monic) and ``B`` of ``A y(k) = B u(k - delay)``.
    delay : int
        Samples before the input acts (>= 1).
    horizon : int
        ``N2``, the last costed step (>= ``first``).
    control_horizon : int, default 1
        ``Nu`` moves (1 <= Nu <= N2).
    weight : float, default 0
        ``lambda`` on the squared moves.
    c : sequence of float, default (1,)
        The T-filter, monic.
    first : int, optional
        ``N1``, default ``delay`` (the first step the current move reaches).

    Raises
    ------
    ControlError
        Bad polynomials, a horizon shorter than the delay, bad weights.

    Examples
    --------
    >>> g = siso_gpc([1, -0.8], [0.4], delay=2, horizon=4, weight=0.1, first=1)
    >>> g.K1.round(6).tolist()
    [0.0, 0.231084, 0.41595, 0.563844]
    """
    a_ = _poly(a, "a", monic=True)
    b_ = _poly(b, "b")
    c_ = _poly(c, "c", monic=True)
    if isinstance(delay, bool) or not isinstance(delay, (int, np.integer)) or delay < 1:
        raise ControlError(f"delay must be an int >= 1 (samples), got {delay!r}")
    n1 = int(delay) if first is None else first
    check_horizons(n1, horizon, control_horizon, delay=int(delay) - 1)
    if not np.isfinite(weight) or weight < 0:
        raise ControlError(f"weight (lambda) must be a finite number >= 0, got {weight!r}")
    a_tilde = np.convolve(a_, [1.0, -1.0])
    E, F = diophantine(a_tilde, c_, horizon)
    b_prime = np.concatenate([np.zeros(int(delay) - 1), b_])
    ng = max(b_prime.size - 1, c_.size - 1, 1)
    gamma = np.zeros((horizon, ng))
    g = _series_divide(np.convolve(E[-1], b_prime), c_, horizon)  # step-response coefs
    for j in range(1, horizon + 1):
        p = np.convolve(E[j - 1, :j], b_prime)
        gj = _series_divide(p, c_, j)
        prod = np.convolve(gj, c_)
        rest = np.zeros(max(p.size, prod.size))
        rest[:p.size] += p
        rest[:prod.size] -= prod
        tail = rest[j:]
        gamma[j - 1, :min(ng, tail.size)] = tail[:ng]
    rows = np.arange(n1, horizon + 1)
    G = np.array([[g[j - 1 - i] if j - 1 - i >= 0 else 0.0 for i in range(control_horizon)]
                  for j in rows])
    gain = np.linalg.solve(G.T @ G + weight * np.eye(control_horizon), G.T)
    return SISOGPC(a=a_, b=b_, c=c_, delay=int(delay), first=n1, horizon=int(horizon),
                   control_horizon=int(control_horizon), weight=float(weight), F=F,
                   gamma=gamma, G=G, gain=gain)


def check_horizons(first: int, horizon: int, control_horizon: int, *, delay: int,
                   where: str = "") -> None:
    """Check ``N1 <= N2``, ``1 <= Nu <= N2`` and that ``N2`` reaches past the ``delay``.

    ``delay`` is the model's dead time in the moving-average sense: the input first acts
    ``delay + 1`` samples later, so a horizon ``N2 <= delay`` sees no effect of any move.
    """
    for name, v in (("first (N1)", first), ("horizon (N2)", horizon),
                    ("control_horizon (Nu)", control_horizon)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise ControlError(f"{where}{name} must be an int >= 1, got {v!r}")
    if horizon <= delay:
        raise ControlError(f"{where}horizon (N2) = {horizon} is not longer than the delay "
                           f"({delay} samples; the input first acts at {delay + 1}): no move "
                           f"would reach the costed outputs")
    if horizon < first:
        raise ControlError(f"{where}horizon (N2) = {horizon} must be >= first (N1) = {first}")
    if control_horizon > horizon:
        raise ControlError(f"{where}control_horizon (Nu) = {control_horizon} must be <= "
                           f"horizon (N2) = {horizon}")


def simulate_siso(design: SISOGPC, setpoint: float, n: int,
                  plant: tuple[Sequence[float], Sequence[float]] | None = None) -> np.ndarray:
    """The moves ``Delta u(0..n-1)`` of the noise-free loop with a constant setpoint.

    The plant is ``A y(k) = B u(k - delay)`` (the design's own polynomials unless
    ``plant = (A, B)``), at rest at zero before ``k = 0``; ``w(k+j) = setpoint``.

    Examples
    --------
    >>> g = siso_gpc([1, -0.9], [-0.6], delay=1, horizon=1, weight=0.1, c=[1, -0.7])
    >>> simulate_siso(g, 1.0, 3).round(6).tolist()
    [-1.304348, 0.635161, 0.517547]
    """
    from scipy.signal import lfilter

    a, b = (design.a, design.b) if plant is None else (_poly(plant[0], "plant A", True),
                                                         _poly(plant[1], "plant B"))
    num = np.concatenate([np.zeros(design.delay), b])
    y = np.zeros(n + 1)
    u = np.zeros(n)
    du = np.zeros(n)
    w = np.full(design.horizon - design.first + 1, float(setpoint))
    for k in range(n):
        y[:k + 1] = lfilter(num, a, np.concatenate([u[:k], [0.0]]))[:k + 1]
        yf = lfilter([1.0], design.c, y[:k + 1])[::-1]
        duf = lfilter([1.0], design.c, du[:k])[::-1]
        du[k] = design.K1 @ (w - design.free_response(yf, duf))
        u[k] = (u[k - 1] if k else 0.0) + du[k]
    return du
