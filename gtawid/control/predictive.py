"""Multivariable GPC on the moving-average model (= DMC), constraints, predictive decoupling.

For the paper's FIR model with the CARIMA disturbance ``C = 1`` GPC is dynamic matrix
control (:mod:`gtawid.control.gpc` shows the identity). This module owns that form for
``n_out`` outputs and ``n_in`` inputs:

- :class:`FIRModel`: kernels ``g[o, c, m]``, the weight of input deviation ``u_c(k-m)`` on
  output ``y_o(k)``; the dynamic part with the inputs frozen from ``k`` on (the free
  response before the offset) and the step responses ``S[o, c, m] = sum_{l<=m} g[o, c, l]``.
- :func:`dynamic_matrix`: the stacked forced-response matrix of the costed rows
  ``j = N1_o..N2_o`` of every output and the moves ``Delta u_c(k+i)``, ``i < Nu``.
- :func:`plan_moves`: the receding-horizon optimum of::

      J = sum_o q_o sum_{j=N1_o..N2_o} (y^_o(k+j) - w_o(k+j))^2 + sum_c lambda_c sum_{i<Nu} Delta u_c(k+i)^2

  unconstrained (least squares), with the permitted ranges as bounds (an exact bounded
  least-squares problem in the future absolute inputs, ``scipy.optimize.lsq_linear``,
  method ``bvls``), with rate limits too (a QP solved exactly by DAQP, a dual active-set
  solver for embedded MPC), or by clipping the
  unconstrained law; jointly (full MIMO GPC) or loop by loop (predictive decoupling).

Predictive decoupling: each input has its own loop, paired with one output (the RGA
pairing, i -> h and l -> b). A loop optimises its own moves with the other loops' latest
planned moves inside its prediction, and the loops are iterated (Gauss-Seidel). With
``loop_cost="all"`` each loop's cost holds every output, so the iteration is block
coordinate descent on J and converges to the full MIMO optimum; with
``loop_cost="paired"`` (the default of the decoupling controller) each loop costs only its
own output and the iteration reaches the point where no loop can improve its own output
(a Nash point), which differs from the MIMO optimum when the cross gains matter.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import daqp
import numpy as np

from gtawid import defaults
from gtawid.control.gpc import check_horizons
from gtawid.core import smalllinalg
from gtawid.core.model import MAModel
from gtawid.errors import ControlError
from gtawid.sim.plants import kernels

CONSTRAINT_MODES = defaults.CONSTRAINT_MODES
"""How the permitted ranges and rate limits are imposed on the moves."""

LOOP_COSTS = defaults.LOOP_COSTS
"""What a decoupled loop costs: its paired output only, or every output."""

MAX_ITERATIONS = 1000
"""The most Gauss-Seidel sweeps of the decoupled loops per sample: they converge at the
rate of the sweep's spectral radius (below 1, else the block solve is used), so 1,000
sweeps leave 0.9^1000 of the first error; 100,000 were once taken and ran for minutes."""


@dataclass(frozen=True, eq=False)
class FIRModel:
    """A multi-input moving-average model as kernels (the paper's Eqs. 6-8).

    Attributes
    ----------
    kernels : ndarray, shape (n_out, n_in, L)
        ``kernels[o, c, m]`` weighs ``u_c(k - m)`` (deviation from the operating point,
        A or mm) in ``y_o(k)`` (pixel); ``kernels[..., 0] == 0`` for an MA model.
    intercept : ndarray, shape (n_out,)
        ``b0`` per output (pixel).
    """

    kernels: np.ndarray
    intercept: np.ndarray

    @classmethod
    def from_model(cls, model: MAModel, experiment: str | None = None,
                   length: int | None = None) -> "FIRModel":
        """The kernels of ``model`` (its outputs and inputs in their own order).

        ``experiment`` picks the intercept of a pooled model (default: the mean of its
        intercepts); ``length`` pads the kernels (default the longest lag + 1). An ARX
        model enters in its moving-average form (:meth:`MAModel.as_fir`: the impulse
        responses of ``B/A`` until settled, intercepts ``b0 / A(1)``), so that the
        controller is GPC on ``A, B`` with the disturbance filter ``T = A``.
        """
        g = kernels(model)
        if length is not None and length > g.shape[2]:
            g = np.pad(g, ((0, 0), (0, 0), (0, length - g.shape[2])))
        outs = list(model.as_fir().outputs.values())
        b0 = []
        for m in outs:
            if experiment is None and not isinstance(m.intercept, (int, float)):
                b0.append(float(np.mean(list(m.intercept.values()))))
            else:
                b0.append(m.intercept_for(experiment))
        return cls(kernels=g, intercept=np.array(b0))

    @property
    def shape(self) -> tuple[int, int]:
        return self.kernels.shape[0], self.kernels.shape[1]

    @property
    def delays(self) -> np.ndarray:
        """The MA delay ``d`` of every channel, shape (n_out, n_in): first lag - 1."""
        nz = np.abs(self.kernels) > 0
        first = np.where(nz.any(axis=2), nz.argmax(axis=2), self.kernels.shape[2])
        return first - 1

    def step_responses(self, horizon: int) -> np.ndarray:
        """``S[o, c, m]`` for ``m = 0..horizon``: the response at ``k+m`` to a unit step at k."""
        g = self.kernels
        if g.shape[2] < horizon + 1:      # zeros after the last lag (np.pad's, cheaper)
            padded = np.zeros(g.shape[:2] + (horizon + 1,), g.dtype)
            padded[:, :, :g.shape[2]] = g
            g = padded
        return np.cumsum(g[:, :, :horizon + 1], axis=2)

    def static_gain(self) -> np.ndarray:
        """The static gain matrix Phi, shape (n_out, n_in): the final value of each step
        response, output per input unit (:meth:`gtawid.core.model.MAModel.static_gain`)."""
        return self.step_responses(self.kernels.shape[2])[:, :, -1]

    def free_dynamic(self, past: np.ndarray, horizon: int) -> np.ndarray:
        """The dynamic part (intercept excluded) at ``k, k+1, .., k+horizon`` with the
        inputs frozen at their last value, shape (n_out, horizon + 1).

        Parameters
        ----------
        past : ndarray, shape (n_in, k)
            Input deviations ``u(0..k-1)``; inputs before 0 are 0 (operating point).

        Examples
        --------
        >>> g = np.zeros((1, 1, 3)); g[0, 0, 1:] = [0.5, 0.25]   # y(k) = .5u(k-1) + .25u(k-2)
        >>> FIRModel(g, np.zeros(1)).free_dynamic(np.array([[2.0]]), 2).tolist()
        [[1.0, 1.5, 1.5]]
        """
        L = self.kernels.shape[2]
        n_in = self.kernels.shape[1]
        past = np.asarray(past, dtype=float).reshape(n_in, -1)
        tail = past[:, -L:]
        last = tail[:, -1:] if tail.shape[1] else np.zeros((n_in, 1))
        seq = np.concatenate([np.zeros((n_in, L - tail.shape[1])), tail,
                              np.repeat(last, horizon + 1, axis=1)], axis=1)
        # seq[:, i] is u(k - L + i); y(k + j) weighs u(k + j - m) = seq[:, L + j - m]
        return np.einsum("cjm,ocm->oj", seq[:, _hankel(L, horizon)], self.kernels)


@functools.lru_cache(maxsize=64)
def _hankel(L: int, horizon: int) -> np.ndarray:
    return L + np.arange(horizon + 1)[:, None] - np.arange(L)[None, :]


@dataclass(frozen=True)
class Horizons:
    """Costing horizons per output and the control horizon (samples).

    Attributes
    ----------
    first, last : tuple of int
        ``N1_o`` and ``N2_o`` per output.
    control : int
        ``Nu``, moves per input.
    """

    first: tuple[int, ...]
    last: tuple[int, ...]
    control: int

    def check(self, fir: FIRModel, names: Sequence[str] = ()) -> None:
        """Each output's ``N2`` must pass the smallest delay of its channels."""
        n_out = fir.shape[0]
        if len(self.first) != n_out or len(self.last) != n_out:
            raise ControlError(f"horizons need one first/last per output ({n_out}), got "
                               f"{len(self.first)}/{len(self.last)}")
        d = fir.delays.min(axis=1)
        for o in range(n_out):
            name = names[o] if o < len(names) else str(o)
            check_horizons(self.first[o], self.last[o], self.control, delay=int(d[o]),
                           where=f"{name}: ")

    @property
    def longest(self) -> int:
        return max(self.last)


@dataclass(frozen=True)
class Constraints:
    """Permitted ranges and rate limits of the inputs, and how they are imposed.

    Attributes
    ----------
    lower, upper : ndarray, shape (n_in,)
        Absolute bounds (A, mm); ``-inf``/``inf`` for none.
    rate : ndarray, shape (n_in,) or None
        Largest ``|Delta u|`` per sample (A, mm); None for no rate limit.
    mode : {"qp", "clip", "none"}
        Exact QP, clipping of the unconstrained first move, or unconstrained (then
        ``rate`` must be None: it would not be imposed).
    """

    lower: np.ndarray
    upper: np.ndarray
    rate: np.ndarray | None = None
    mode: str = "qp"

    def __post_init__(self) -> None:
        lo = np.asarray(self.lower, float)
        hi = np.asarray(self.upper, float)
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)
        if self.mode not in CONSTRAINT_MODES:
            raise ControlError(f"constraint mode must be one of "
                               f"{', '.join(CONSTRAINT_MODES)}, got {self.mode!r}")
        if lo.shape != hi.shape or np.any(np.isnan(lo)) or np.any(np.isnan(hi)) \
                or np.any(lo >= hi):
            raise ControlError(f"infeasible constraint: permitted range lower {lo.tolist()} "
                               f"must be below upper {hi.tolist()}")
        if self.rate is not None:
            r = np.asarray(self.rate, float)
            if r.shape != lo.shape:
                raise ControlError(f"rate limits (--rate) need {lo.size} values, one per "
                                   f"input; got {r.tolist()}")
            if not np.all(r > 0):
                raise ControlError(f"infeasible constraint: rate limits must be > 0 per "
                                   f"input, got {r.tolist()}")
            if self.mode == "none":
                raise ControlError(f"rate limits (--rate) {r.tolist()} are not imposed "
                                   f"with constraint mode 'none'; use qp or clip")
            object.__setattr__(self, "rate", r)

    def limits(self, idx: Sequence[int] | slice = slice(None)) -> "_Limits":
        """The limits of the inputs ``idx`` (unchecked, for the solver's inner loops)."""
        return _Limits(self.lower[idx], self.upper[idx],
                       None if self.rate is None else self.rate[idx], self.mode)

    def loop_limits(self) -> list["_Limits"]:
        """:meth:`limits` of each input alone (the decoupled loops'), made once."""
        known = self.__dict__.get("_loop_limits")
        if known is None:
            known = [self.limits(slice(c, c + 1)) for c in range(self.lower.size)]
            object.__setattr__(self, "_loop_limits", known)
        return known

    def check_start(self, u: np.ndarray, names: Sequence[str]) -> None:
        """The initial inputs must lie in the permitted range (else no move is feasible)."""
        for c, v in enumerate(np.asarray(u, float)):
            if not self.lower[c] <= v <= self.upper[c]:
                raise ControlError(f"infeasible constraint: initial {names[c]} {v:g} is "
                                   f"outside the permitted range [{self.lower[c]:g}, "
                                   f"{self.upper[c]:g}]")


class _Limits(NamedTuple):
    lower: np.ndarray
    upper: np.ndarray
    rate: np.ndarray | None
    mode: str


def dynamic_matrix(step: np.ndarray, horizons: Horizons, scale: np.ndarray | None = None,
                   inputs: Sequence[int] | None = None) -> np.ndarray:
    """The forced-response matrix of the costed rows and the moves.

    Parameters
    ----------
    step : ndarray, shape (n_out, n_in, >= N2 + 1)
        Step responses (:meth:`FIRModel.step_responses`).
    horizons : Horizons
    scale : ndarray, shape (n_out,), optional
        Multiplies each output's rows (the real-time model's lambda).
    inputs : sequence of int, optional
        The manipulated inputs (columns), default all.

    Returns
    -------
    ndarray, shape (sum_o (N2_o - N1_o + 1), len(inputs) * Nu)
        Row ``(o, j)``, column ``(c, i)``: ``scale_o * S[o, c, j - i]`` (0 for j < i).
    """
    n_out, n_in = step.shape[:2]
    cols = list(range(n_in)) if inputs is None else list(inputs)
    sc = np.ones(n_out) if scale is None else np.asarray(scale, float)
    blocks = []
    for o, (lag, at, ahead) in enumerate(_lags(horizons)):
        vals = step[o][cols][:, at]                              # (n_c, rows, nu)
        vals = np.where(ahead, vals, 0.0)
        blocks.append(sc[o] * vals.transpose(1, 0, 2).reshape(lag.shape[0], -1))
    return np.vstack(blocks)


@functools.lru_cache(maxsize=64)
def _lags(horizons: Horizons) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per output: the lags ``j - i`` of its costed rows j and the moves i, the step
    response's index of each (0 for a negative lag) and where the lag is >= 0 (the
    full-parameter controller builds its dynamic matrix anew at every sample)."""
    out = []
    for first, last in zip(horizons.first, horizons.last):
        lag = np.arange(first, last + 1)[:, None] - np.arange(horizons.control)[None, :]
        out.append((lag, np.clip(lag, 0, None), lag >= 0))
    return out


def reference(y: np.ndarray, setpoint: np.ndarray, alpha: np.ndarray,
              horizons: Horizons) -> np.ndarray:
    """Smoothed reference ``w(k+j) = alpha^j y(k) + (1 - alpha^j) r`` of the costed rows."""
    parts = []
    alphas = tuple(float(alpha[o]) for o in range(len(setpoint)))
    for o, (a, rest) in enumerate(_powers(alphas, horizons)):
        parts.append(a * y[o] + rest * setpoint[o])
    return np.concatenate(parts)


@functools.lru_cache(maxsize=64)
def _powers(alpha: tuple[float, ...], horizons: Horizons) -> list[tuple[np.ndarray, ...]]:
    """Per output: ``alpha^j`` of its costed rows j and ``1 - alpha^j`` (a controller
    asks them of the same alpha and horizons at every sample)."""
    out = []
    for o, x in enumerate(alpha):
        a = x ** np.arange(horizons.first[o], horizons.last[o] + 1)
        out.append((a, 1 - a))
    return out


def costed(free: np.ndarray, horizons: Horizons) -> np.ndarray:
    """The costed rows ``j = N1_o..N2_o`` of a per-output response (n_out, >= N2 + 1)."""
    return np.concatenate([free[o, horizons.first[o]:horizons.last[o] + 1]
                           for o in range(free.shape[0])])


def _row_owner(horizons: Horizons) -> np.ndarray:
    return _owner_of(horizons)[0]


@functools.lru_cache(maxsize=64)
def _owner_of(horizons: Horizons) -> tuple[np.ndarray, tuple[int, ...]]:
    """The output of each costed row, as an array (read-only) and as a tuple (a cache
    key): a controller asks it of the same horizons at every sample."""
    owner = np.concatenate([np.full(b - a + 1, o) for o, (a, b)
                            in enumerate(zip(horizons.first, horizons.last))])
    owner.setflags(write=False)
    return owner, tuple(int(o) for o in owner)


def _least_squares(A: np.ndarray, rhs: np.ndarray, gram: np.ndarray | None = None
                   ) -> np.ndarray:
    """``argmin ||A x - rhs||`` (normal equations; lstsq if they are singular); ``gram``
    is ``A.T @ A`` when the caller has it (the same matrix for every right-hand side)."""
    try:
        return smalllinalg.solve(A.T @ A if gram is None else gram, A.T @ rhs)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(A, rhs, rcond=None)[0]


def _feasible(x: np.ndarray, n_blocks: int, nu: int, u_prev: np.ndarray,
              cons: _Limits) -> bool:
    """Whether the moves ``x`` keep every input in its range and within its rate limit.

    In Python floats (the plans are a few moves: numpy's per-call cost would dominate),
    with the same sums as ``u_prev + cumsum(moves)``, so the same answer to the bit."""
    moves = x.reshape(n_blocks, nu).tolist()
    lower, upper, prev = cons.lower.tolist(), cons.upper.tolist(), u_prev.tolist()
    rate = None if cons.rate is None else cons.rate.tolist()
    for c, row in enumerate(moves):
        total = 0.0
        for m in row:
            total += m
            u = prev[c] + total
            if u < lower[c] or u > upper[c] or (rate is not None and abs(m) > rate[c]):
                return False
    return True


def _solve_block(A: np.ndarray, rhs: np.ndarray, n_blocks: int, nu: int, u_prev: np.ndarray,
                 cons: _Limits | None, gram: np.ndarray | None = None) -> np.ndarray:
    """Minimise ``||A x - rhs||`` over the moves x (blocks of ``nu`` per input); ``gram``,
    if given, is ``A.T @ A``.

    With ``mode="qp"`` the unconstrained optimum is returned when it is feasible (the
    problem is convex, so it is then the constrained optimum too); otherwise the exact
    bounded least-squares (no rate limits) or the QP (rate limits) is solved.
    """
    x = _least_squares(A, rhs, gram)
    if cons is None or cons.mode == "none":
        return x
    if cons.mode == "clip":
        x = x.reshape(n_blocks, nu)
        first = x[:, 0]
        if cons.rate is not None:
            first = np.clip(first, -cons.rate, cons.rate)
        first = np.clip(u_prev + first, cons.lower, cons.upper) - u_prev
        x[:, 0] = first
        return x.ravel()
    if _feasible(x, n_blocks, nu, u_prev, cons):
        return x
    # absolute future inputs z: x = D z - e u_prev (D: first differences per input block)
    n = n_blocks * nu
    D = _differences(n_blocks, nu)
    e = np.zeros(n)
    e[::nu] = u_prev
    AD = A @ D
    b = rhs + A @ e
    lo = np.repeat(cons.lower, nu)
    hi = np.repeat(cons.upper, nu)
    if cons.rate is None:
        z = smalllinalg.bounded_lstsq(AD, b, lo, hi, tol=1e-12)   # lsq_linear's bvls
        return D @ z - e
    # rate limits: the QP in z, bounds lo <= z <= hi and -r <= D z - e <= r, solved
    # exactly by DAQP's dual active-set method (tens of microseconds at this size)
    r = np.repeat(cons.rate, nu)
    z, _, flag, _ = daqp.solve(AD.T @ AD, -(AD.T @ b), D, np.concatenate([hi, e + r]),
                               np.concatenate([lo, e - r]), np.zeros(2 * n, dtype=np.intc))
    if flag not in (1, 2):  # optimal, soft optimal
        raise ControlError(f"infeasible constraint: the QP with rate limits "
                           f"{cons.rate.tolist()} and ranges {cons.lower.tolist()}.."
                           f"{cons.upper.tolist()} has no solution (DAQP exit flag {flag})")
    return D @ z - e


@functools.lru_cache(maxsize=64)
def _differences(n_blocks: int, nu: int) -> np.ndarray:
    """The first differences ``D`` per input block of ``nu`` moves, shared by every
    solve: never written (not flagged read-only: DAQP takes a writable buffer)."""
    n = n_blocks * nu
    D = np.eye(n) - np.eye(n, k=-1)
    D[np.arange(nu, n, nu), np.arange(nu, n, nu) - 1] = 0.0
    return D


def plan_moves(G: np.ndarray, free: np.ndarray, w: np.ndarray, *, output_weight: np.ndarray,
               input_weight: np.ndarray, horizons: Horizons, u_prev: np.ndarray,
               constraints: Constraints | None = None, pairing: Sequence[int] | None = None,
               loop_cost: str = defaults.CONTROL_LOOP_COST,
               iterations: int = defaults.CONTROL_ITERATIONS,
               start: np.ndarray | None = None, info: dict | None = None) -> np.ndarray:
    """The planned moves ``Delta u_c(k+i)``, shape (n_manipulated, Nu).

    Parameters
    ----------
    G : ndarray
        :func:`dynamic_matrix` of the manipulated inputs.
    free, w : ndarray
        Free response and reference of the costed rows (:func:`costed`, :func:`reference`).
    output_weight : ndarray, shape (n_out,)
        ``q_o`` per output (per squared pixel).
    input_weight : ndarray, shape (n_manipulated,)
        ``lambda_c`` per input (per squared A or mm).
    horizons : Horizons
    u_prev : ndarray, shape (n_manipulated,)
        ``u(k-1)``, absolute (A, mm).
    constraints : Constraints, optional
        Of the manipulated inputs; None: unconstrained.
    pairing : sequence of int, optional
        The output of each manipulated input's loop: predictive decoupling. None: full
        MIMO GPC.
    loop_cost : {"paired", "all"}
        Outputs in a decoupled loop's cost (module docstring).
    iterations : int, default 2
        Gauss-Seidel sweeps over the loops.
    start : ndarray, shape (n_manipulated, Nu), optional
        Initial plan of the loops (default zero moves).
    info : dict, optional
        Filled with ``radius``, the spectral radius of one unconstrained Gauss-Seidel
        sweep of the loops (:func:`sweep_radius`; NaN without ``pairing``), and
        ``fallback``: True when it is >= 1, so the sweeps do not converge (the paired
        loops have no Nash point they reach) and the full MIMO plan is returned instead.
    """
    nu = horizons.control
    n_c = G.shape[1] // nu
    owner_key = _owner_of(horizons)[1]
    sq, lam_rows = _weight_rows(np.asarray(output_weight, float).tobytes(),
                                np.asarray(input_weight, float).tobytes(), nu, horizons)
    n_rows = G.shape[0]
    A = np.empty((n_rows + n_c * nu, G.shape[1]))   # [sq G; diag(sqrt(lambda))]
    np.multiply(sq[:, None], G, out=A[:n_rows])
    A[n_rows:] = lam_rows
    rhs = np.concatenate([sq * (w - free), np.zeros(n_c * nu)])
    info = {} if info is None else info
    info.update(radius=float("nan"), fallback=False)
    if pairing is None:
        lim = None if constraints is None else constraints.limits()
        return _solve_block(A, rhs, n_c, nu, u_prev, lim).reshape(n_c, nu)
    if loop_cost not in LOOP_COSTS:
        raise ControlError(f"loop_cost must be one of {', '.join(LOOP_COSTS)}, "
                           f"got {loop_cost!r}")
    if isinstance(iterations, bool) or not isinstance(iterations, int) \
            or not 1 <= iterations <= MAX_ITERATIONS:
        raise ControlError(f"decoupling iterations must be an int in 1..{MAX_ITERATIONS}, "
                           f"got {iterations!r}")
    x = np.zeros((n_c, nu)) if start is None else np.array(start, float).reshape(n_c, nu)
    key = (n_c, nu, G.shape[0], owner_key, tuple(int(p) for p in pairing), loop_cost)
    loops, radius = _known_loops(A.tobytes(), A.shape, key)
    info.update(radius=radius, fallback=not radius < 1.0)
    if info["fallback"]:
        lim = None if constraints is None else constraints.limits()
        return _solve_block(A, rhs, n_c, nu, u_prev, lim).reshape(n_c, nu)
    flat = x.ravel()                   # a view: each loop's solve updates it in place
    subs = [None] * n_c if constraints is None else constraints.loop_limits()
    prev = [u_prev[c:c + 1] for c in range(n_c)]
    for _ in range(iterations):
        for c, loop in enumerate(loops):
            x[c] = _solve_block(loop.own, rhs[loop.rows] - loop.cross @ flat[loop.other],
                                1, nu, prev[c], subs[c], loop.gram)
    return x


@functools.lru_cache(maxsize=64)
def _weight_rows(q: bytes, lam: bytes, nu: int, horizons: Horizons
                 ) -> tuple[np.ndarray, np.ndarray]:
    """``sqrt(q_o)`` of each costed row and the rows ``diag(sqrt(lambda_c))`` of the moves
    of the stacked least-squares matrix, from the weights' bytes (a controller asks them
    of the same weights at every sample)."""
    sq = np.sqrt(np.frombuffer(q))[_owner_of(horizons)[0]]
    rows = np.diag(np.sqrt(np.repeat(np.frombuffer(lam), nu)))
    sq.setflags(write=False)
    rows.setflags(write=False)
    return sq, rows


def sweep_radius(A: np.ndarray, loops: Sequence["_Loop"]) -> float:
    """The spectral radius of the linear part of one unconstrained Gauss-Seidel sweep.

    Loop c solves ``min ||A[rows_c][:, cols_c] x_c - (rhs - A[rows_c][:, other_c] x)||``,
    so ``x_c <- K_c (rhs_c - B_c x_other)`` with ``K_c`` the least-squares solution
    matrix; the sweep is affine in the plan, ``x <- M x + m``, and the sweeps converge
    from any start (to the fixed point: the Nash point of the paired loops, the MIMO
    optimum with every output costed) if and only if the spectral radius of ``M`` is
    below 1. ``M`` is built column by column by sweeping the unit plans with ``rhs = 0``;
    each :class:`_Loop` carries its blocks ``A[rows_c][:, cols_c]`` and ``[:, other_c]``.
    """
    parts = [(loop.cols, loop.other, smalllinalg.lstsq(loop.own, -loop.cross))
             for loop in loops]
    M = np.eye(A.shape[1])
    for cols, other, K in parts:      # the sweep applied to every column at once
        M[cols] = K @ M[other]
    return float(np.abs(smalllinalg.eigvals(M)).max())


class _Loop(NamedTuple):
    """One decoupled loop's part of the stacked least-squares matrix A: its rows and
    columns (indices), ``own = A[rows][:, cols]``, ``cross = A[rows][:, other]`` and the
    normal-equations matrix ``gram = own.T @ own`` its solves share."""

    cols: np.ndarray
    other: np.ndarray
    rows: np.ndarray
    own: np.ndarray
    cross: np.ndarray
    gram: np.ndarray


@functools.lru_cache(maxsize=256)
def _known_loops(a: bytes, shape: tuple[int, int], key: tuple) -> tuple[list[_Loop], float]:
    """The :class:`_Loop` parts of the matrix with bytes ``a`` for the loops of ``key``
    (:func:`_loop_masks`'s arguments) and its :func:`sweep_radius`: a controller whose
    model does not change (the fixed one) asks them of the same matrix at every sample,
    an adaptive one of a new matrix per sample, for every sweep of that sample."""
    A = np.frombuffer(a).reshape(shape)
    loops = []
    for cols, other, rows in _loop_index(*key):
        A_r = A[rows]
        own = A_r[:, cols]
        loops.append(_Loop(cols, other, rows, own, A_r[:, other], own.T @ own))
    return loops, sweep_radius(A, loops)


@functools.lru_cache(maxsize=64)
def _loop_index(*key) -> list[tuple[np.ndarray, ...]]:
    """:func:`_loop_masks` as index arrays (the same rows and columns, in order)."""
    return [tuple(np.flatnonzero(m) for m in loop) for loop in _loop_masks(*key)]


@functools.lru_cache(maxsize=64)
def _loop_masks(n_c: int, nu: int, n_rows: int, owner: tuple[int, ...],
                pairing: tuple[int, ...], loop_cost: str) -> list[tuple[np.ndarray, ...]]:
    """Per decoupled loop: its columns, the other loops' columns, the rows of its cost."""
    own = np.asarray(owner)
    loops = []
    for c in range(n_c):
        cols = np.zeros(n_c * nu, bool)
        cols[c * nu:(c + 1) * nu] = True
        rows = np.ones(n_rows + n_c * nu, bool)
        if loop_cost == "paired":
            rows[:n_rows] = own == pairing[c]
        rows[n_rows:] = cols
        loops.append((cols, ~cols, rows))
    return loops
