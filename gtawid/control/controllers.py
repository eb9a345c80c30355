"""The controllers of ``gtawid control``: adaptive GPC with predictive decoupling, and baselines.

Every controller has the same one-sample API: ``update(y) -> u`` takes the outputs
measured at sample k (pixel; NaN before the first measurement) and returns the absolute
inputs u(k) (A, mm) to apply over the next interval; ``reset()`` starts again. Until the
outputs are measured the inputs stay at the a priori initial values (open loop).

- ``adaptive-decoupling`` (the paper's scheme, Sections 6 and 8): the real-time model of
  Eq. 10, ``y_o(k) = b0_o + lambda_o y'_o(k)`` with ``y'_o`` the general model's dynamic
  part, its ``(b0_o, lambda_o)`` updated every sample by an on-line estimator
  (:func:`gtawid.online.estimators.make_estimator`), and GPC on it with predictive
  decoupling (one loop per input on the RGA pairing, :func:`~gtawid.control.predictive.
  plan_moves`). The offset is the estimated ``b0`` (no extra ``d(k)``), and the forced
  response is scaled by the estimated ``lambda``, so the gain follows it every sample.
- ``adaptive-mimo``: the same estimator, full MIMO GPC.
- ``fixed``: the general model as it is, with the DMC offset ``d(k) = y(k) - y_m(k)``.
- ``full-rls``: every parameter of the general model's structure (b0 and all taps)
  estimated on-line by the same estimator, GPC with predictive decoupling (Fig. 11).
- ``pi``: a decentralized PI pair on the pairing, tuned by the SIMC rule (Skogestad 2003)
  on a first-order-plus-delay fit of each paired channel's step response.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace

import numpy as np
from scipy.optimize import least_squares

from gtawid import INPUTS, OUTPUTS, defaults
from gtawid.control.gate import MeasurementGate
from gtawid.control.predictive import (Constraints, FIRModel, Horizons, costed,
                                       dynamic_matrix, plan_moves, reference)
from gtawid.errors import ControlError
from gtawid.online.estimators import make_estimator

CONTROLLERS: tuple[str, ...] = defaults.CONTROLLERS
"""The controllers, in the order of the results tables."""

PAPER_INPUT_WEIGHT: tuple[float, float] = (0.02, 2.0)
"""``lambda`` of the paper's inputs (per A^2, per mm^2), chosen by simulation (:class:`Settings`)."""

NORMALIZED_INPUT_WEIGHT = 4.5
"""``lambda`` of an input of another process per squared half permitted range: the
paper's current weight, 0.02 A^-2 x (15 A)^2 (so ``lambda_c = 4.5 / r_c^2``, ``r_c`` the
half range in the input's unit)."""

DEFAULT_ALPHA = 0.7
"""Reference smoothing of every output when none is given."""

GPC_VARIANTS: dict[str, tuple[str, bool]] = {
    "adaptive-decoupling": ("realtime", True), "adaptive-mimo": ("realtime", False),
    "fixed": ("none", True), "full-rls": ("full", True)}
"""The GPC controllers (:data:`CONTROLLERS` but ``pi``): name -> (``adapt``,
``decoupled``) of :class:`GPC`."""

_GPCS = tuple(GPC_VARIANTS)
_ADAPTIVE = tuple(c for c, (adapt, _) in GPC_VARIANTS.items() if adapt != "none")
_DECOUPLED = tuple(c for c, (_, decoupled) in GPC_VARIANTS.items() if decoupled)
_FIXED = tuple(c for c, (adapt, _) in GPC_VARIANTS.items() if adapt == "none")

SETTING_USERS: dict[str, tuple[tuple[str, ...], str]] = {
    **{k: (_GPCS, "a SIMC PI loop per pair") for k in
       ("first", "horizon", "control_horizon", "input_weight", "alpha")},
    "t_filter": (_FIXED, "only fixed has a T-filter, on its DMC offset"),
    **{k: (_DECOUPLED, "only the decoupled GPCs " + ", ".join(_DECOUPLED) + " have loops")
       for k in ("loop_cost", "iterations")},
    **{k: (_ADAPTIVE, "no on-line estimator: only " + ", ".join(_ADAPTIVE) + " have one")
       for k in ("estimator", "forgetting")},
}
"""The :class:`Settings` fields only some controllers read: field -> (those controllers,
why the others do not). Every controller reads ``constraint`` and ``rate``."""


def unused_settings(controllers: Sequence[str]) -> dict[str, str]:
    """The :data:`SETTING_USERS` fields none of ``controllers`` reads, with the reason.

    >>> sorted(unused_settings(["adaptive-mimo"]))
    ['iterations', 'loop_cost', 't_filter']
    >>> list(unused_settings(["pi", "fixed"]))
    ['estimator', 'forgetting']
    """
    return {k: why for k, (users, why) in SETTING_USERS.items()
            if not set(users) & set(controllers)}


@dataclass(frozen=True)
class Settings:
    """Settings of the predictive controllers (per output: depression, width; per input:
    current, arc length). ``None`` picks the default written beside it. The defaults
    were chosen by simulation on the six individual plants (scenarios none and gas-step,
    2 replicates; a coarse one-at-a-time sweep), as the paper chose its own (Sec. 8.2).

    Attributes
    ----------
    first : tuple of int, optional
        ``N1`` per output; default the smallest channel delay + 1 (h: 10, b: 16 for Eq. 8).
    horizon : tuple of int, optional
        ``N2`` per output; default the longest lag of the output's channels + 5 samples.
    control_horizon : int, default 2
        ``Nu`` moves per input.
    input_weight : tuple of float, optional
        ``lambda`` per input, per A^2 and per mm^2 (in the units of the output weights);
        default (:meth:`resolved`) :data:`PAPER_INPUT_WEIGHT` for the paper's inputs,
        else :data:`NORMALIZED_INPUT_WEIGHT` / (half permitted range)^2 per input.
    output_weight : tuple of float, optional
        ``q`` per output; default ``1 / sigma^2`` of the general model (per pixel^2).
    alpha : tuple of float, optional
        Reference smoothing per output, ``w(k+j) = alpha^j y(k) + (1 - alpha^j) r``;
        default :data:`DEFAULT_ALPHA` for every output.
    constraint : {"qp", "clip", "none"}, default "qp"
        How the permitted ranges (and ``rate``) are imposed; the PI loop clips for
        ``qp`` and ``clip`` alike; ``none``: unbounded (then ``rate`` must be None).
    rate : tuple of float, optional
        Rate limits ``|Delta u|`` per sample (A, mm); default none.
    iterations : int, default 2
        Gauss-Seidel sweeps of the decoupled loops.
    loop_cost : {"paired", "all"}, default "paired"
        Outputs in a decoupled loop's cost.
    estimator : {"directional", "rls", "window"}, default "directional"
        On-line estimator of the adaptive controllers.
    forgetting : float, default 0.95
        Its forgetting factor (``window``: ``window`` samples instead).
    window : int, default 40
        Samples of the ``window`` estimator.
    scale_bounds : tuple of float, default (0.3, 3.0)
        Bounds of the real-time model's ``lambda``.
    t_filter : float, default 0.9
        ``c`` of the T-filter ``C = 1 - c q^-1`` of the ``fixed`` controller's CARIMA
        disturbance. On an FIR model GPC with this filter is DMC with the offset
        ``d(k) = y(k) - y_m(k)`` smoothed as ``d^(k) = (1 - c) d(k) + c d^(k-1)`` (the
        IMA(1,1) forecast; the tests check the identity against the polynomial GPC).
        ``d^`` starts at the first measured ``d``; 0: no filter.
    """

    first: tuple[int, ...] | None = None
    horizon: tuple[int, ...] | None = None
    control_horizon: int = defaults.CONTROL_HORIZON
    input_weight: tuple[float, ...] | None = None
    output_weight: tuple[float, ...] | None = None
    alpha: tuple[float, ...] | None = None
    constraint: str = defaults.CONTROL_CONSTRAINT
    rate: tuple[float, ...] | None = None
    iterations: int = defaults.CONTROL_ITERATIONS
    loop_cost: str = defaults.CONTROL_LOOP_COST
    estimator: str = defaults.CONTROL_ESTIMATOR
    forgetting: float = defaults.CONTROL_FORGETTING
    window: int = defaults.CONTROL_WINDOW
    scale_bounds: tuple[float, float] = (0.3, 3.0)
    t_filter: float = defaults.CONTROL_T_FILTER

    def to_dict(self) -> dict:
        return asdict(self)

    def resolved(self, lower: Sequence[float], upper: Sequence[float], n_outputs: int,
                 paper: bool = False, names: Sequence[str] = ()) -> "Settings":
        """These settings with ``input_weight`` and ``alpha`` filled in (see the
        attributes) for inputs of permitted ranges ``[lower, upper]`` and ``n_outputs``
        outputs; ``paper``: the paper's two inputs. A given value of the wrong length is
        a :class:`ControlError` naming the inputs (``names``) or the count."""
        lo, hi = np.asarray(lower, float), np.asarray(upper, float)
        weight = self.input_weight
        if weight is None:
            weight = (PAPER_INPUT_WEIGHT if paper else
                      tuple(float(NORMALIZED_INPUT_WEIGHT / r ** 2) for r in (hi - lo) / 2))
        alpha = (DEFAULT_ALPHA,) * n_outputs if self.alpha is None else self.alpha
        which = f" ({', '.join(names)})" if names else ""
        if len(weight) != lo.size:
            raise ControlError(f"input_weight (--weights) needs {lo.size} values, one per "
                               f"input{which}; got {list(weight)}")
        if not np.all(np.asarray(weight, float) >= 0):
            raise ControlError(f"input_weight (--weights) must be >= 0 per input{which}; "
                               f"got {list(weight)}")
        a = np.asarray(alpha, float)
        if not np.all((a >= 0) & (a < 1)):
            raise ControlError(f"alpha (--alpha) must be in [0, 1) per output; got "
                               f"{list(alpha)}")
        return replace(self, input_weight=tuple(weight), alpha=tuple(alpha))


def default_horizons(fir: FIRModel, settings: Settings) -> Horizons:
    """The horizons of ``settings`` with the defaults filled in from the model's delays."""
    d = fir.delays
    nz = np.abs(fir.kernels) > 0
    last_lag = np.array([np.nonzero(nz[o].any(axis=0))[0].max() for o in range(d.shape[0])])
    first = settings.first or tuple(int(x) + 1 for x in d.min(axis=1))
    last = settings.horizon or tuple(int(x) + 5 for x in last_lag)
    return Horizons(tuple(first), tuple(last), settings.control_horizon)


class _Base:
    """Input bookkeeping shared by every controller."""

    name = ""
    innovation_scale = 1.0
    """The one-step prediction's innovation sd in sigmas of the outputs (the gate's
    initial scale)."""

    def __init__(self, *, setpoint: Sequence[float], u0: Sequence[float],
                 operating_point: Sequence[float], constraints: Constraints,
                 manipulated: Sequence[int], pairing: Sequence[int], n_samples: int,
                 sigma: Sequence[float], names: Sequence[str] = INPUTS,
                 output_names: Sequence[str] = OUTPUTS) -> None:
        self.setpoint = np.asarray(setpoint, float)
        self.sigma = np.asarray(sigma, float)
        self.gate = MeasurementGate(self.sigma * self.innovation_scale)
        self.u0 = np.asarray(u0, float)
        self.op = np.asarray(operating_point, float)
        self.constraints = constraints
        self.manipulated = list(manipulated)
        self.pairing = list(pairing)
        self.n_samples = int(n_samples)
        self.output_names = tuple(output_names)
        constraints.check_start(self.u0, names)
        if not self.manipulated:
            raise ControlError("a controller needs at least one manipulated input")

    def reset(self) -> None:
        self.k = 0
        self.u = np.zeros((self.u0.size, self.n_samples))
        self.u_prev = self.u0.copy()
        self.gate.reset()
        self._dyn0 = None

    def _fresh(self, y: np.ndarray, dyn0: np.ndarray) -> np.ndarray:
        """``y`` unless the gate finds it a stale frame (NaN then): a repeat of the last
        frame although the model's output ``dyn0`` (its dynamic part at k) has moved."""
        moved = self._dyn0 is not None and (dyn0.shape != self._dyn0.shape
                                            or bool((dyn0 != self._dyn0).any()))
        self._dyn0 = dyn0
        return self.gate.fresh(y, moved)

    def _screen(self, y: np.ndarray, predicted: np.ndarray | None
                ) -> tuple[np.ndarray, np.ndarray]:
        """The measured ``y`` screened by the gate (:mod:`gtawid.control.gate`): the
        outputs for the estimator (NaN where rejected) and for the control law (the
        prediction where rejected)."""
        ok = self.gate.screen(y, predicted)
        if ok.all():
            return y, y
        return np.where(ok, y, np.nan), np.where(ok, y, predicted)

    def _apply(self, u: np.ndarray) -> np.ndarray:
        self.u[:, self.k] = u
        self.u_prev = u
        self.k += 1
        return u.copy()

    def estimates(self) -> dict[str, np.ndarray]:
        """Arrays of the on-line estimates per sample (empty for fixed controllers)."""
        return {}

    def counts(self) -> dict[str, int]:
        """Event counts of the run for the metrics, the same keys for every controller:
        ``sweep_fallbacks``, the samples at which the decoupled loops' sweeps would not
        converge and the full MIMO plan was applied instead (0 for the others);
        ``stale_frames`` and ``gated_<output>``, the measurements the gate found stale or
        rejected (:class:`~gtawid.control.gate.MeasurementGate`)."""
        return {"sweep_fallbacks": int(getattr(self, "_fallbacks", 0)),
                "stale_frames": int(self.gate.stale),
                **{f"gated_{o}": int(n) for o, n in zip(self.output_names, self.gate.gated)}}


class GPC(_Base):
    """GPC on an FIR model, full MIMO (``pairing=None`` in the solver) or decoupled.

    Parameters
    ----------
    fir : FIRModel
        The a priori (general) model; its intercept is the prior b0.
    settings : Settings
    adapt : {"none", "realtime", "full"}
        Fixed model with the DMC offset, the real-time model (b0, lambda) or every
        parameter estimated on-line.
    decoupled : bool
        Predictive decoupling (one loop per manipulated input) or full MIMO GPC.
    **kw
        Of :class:`_Base` (setpoint, u0, operating_point, constraints, manipulated,
        pairing, n_samples, sigma: the residual sigma of each output of the a priori
        model, pixel, for the default output weights, the estimators' priors and the
        measurement gate).
    """

    def __init__(self, fir: FIRModel, settings: Settings, *, adapt: str, decoupled: bool,
                 **kw) -> None:
        super().__init__(**kw)
        c = self.constraints
        settings = settings.resolved(c.lower, c.upper, fir.shape[0])
        self.fir = fir
        self.settings = settings
        self.adapt = adapt
        self.decoupled = decoupled
        self.horizons = default_horizons(fir, settings)
        self.horizons.check(fir, self.output_names)
        n_out = fir.shape[0]
        self.q = (np.asarray(settings.output_weight, float) if settings.output_weight
                  else 1.0 / self.sigma ** 2)
        self.lam = np.asarray(settings.input_weight, float)[self.manipulated]
        self.alpha = np.asarray(settings.alpha, float)
        for name, v, n in (("output_weight", self.q, n_out), ("alpha", self.alpha, n_out)):
            if v.shape != (n_out,):
                raise ControlError(f"{name} needs {n_out} values, got {v.tolist()}")
        if not 0 <= settings.t_filter < 1:
            raise ControlError(f"t_filter must be in [0, 1), got {settings.t_filter!r}")
        if not np.all(self.q >= 0):
            raise ControlError(f"output_weight must be >= 0 per output, got {self.q.tolist()}")
        self._step = fir.step_responses(self.horizons.longest)
        self._G = dynamic_matrix(self._step, self.horizons, inputs=self.manipulated)
        self._owner = np.concatenate([np.full(b - a + 1, o) for o, (a, b) in
                                      enumerate(zip(self.horizons.first, self.horizons.last))])
        m = self.manipulated
        c = self.constraints
        self._cons = Constraints(c.lower[m], c.upper[m], None if c.rate is None else c.rate[m],
                                 settings.constraint)
        self._structure = np.abs(fir.kernels) > 0
        self._info: dict = {}
        self.reset()

    # -- estimators --------------------------------------------------------------------
    def _make_estimators(self) -> list:
        s = self.settings
        ests = []
        for o in range(self.fir.shape[0]):
            if self.adapt == "realtime":
                theta0 = [self.fir.intercept[o], 1.0]
                sd = np.array([2.0 * self.sigma[o], 0.5])
                bounds = [None, tuple(s.scale_bounds)]
            else:
                taps = self.fir.kernels[o][self._structure[o]]
                theta0 = np.concatenate([[self.fir.intercept[o]], taps])
                sd = np.concatenate([[2.0 * self.sigma[o]],
                                     np.concatenate([np.full(int(m.sum()),
                                                             max(np.abs(row[m]).max(), 1e-6))
                                                     for row, m in zip(self.fir.kernels[o],
                                                                       self._structure[o])
                                                     if m.any()])])
                bounds = None
            P0 = np.diag((sd / self.sigma[o]) ** 2)
            ests.append(make_estimator(s.estimator, theta0, P0,
                                       forgetting=None if s.estimator == "window"
                                       else s.forgetting,
                                       window=s.window if s.estimator == "window" else None,
                                       bounds=bounds))
        return ests

    def reset(self) -> None:
        super().reset()
        n_out = self.fir.shape[0]
        self.estimators = self._make_estimators() if self.adapt != "none" else []
        self._theta_log = [np.full((len(e.theta), self.n_samples), np.nan)
                           for e in self.estimators]
        self.offset_log = np.full((n_out, self.n_samples), np.nan)
        self._plan = None
        self._dhat = None
        self._fallbacks = 0
        self.radius_log = np.full(self.n_samples, np.nan)

    def _model(self) -> FIRModel:
        if self.adapt != "full":
            return self.fir
        g = np.zeros_like(self.fir.kernels)
        for o, e in enumerate(self.estimators):
            g[o][self._structure[o]] = e.theta[1:]
        return FIRModel(g, np.array([e.theta[0] for e in self.estimators]))

    def _predicted(self, model: FIRModel, dyn: np.ndarray) -> np.ndarray | None:
        """The one-step prediction ``y^(k|k-1)`` of the outputs (None before any)."""
        if self.adapt == "none":
            return None if self._dhat is None else self._dhat + dyn[:, 0]
        if self.adapt == "realtime":
            th = np.array([e.theta for e in self.estimators])
            return th[:, 0] + th[:, 1] * dyn[:, 0]
        return model.intercept + dyn[:, 0]

    def update(self, y: Sequence[float]) -> np.ndarray:
        """u(k) for the outputs ``y(k)`` (see the module docstring)."""
        k = self.k
        past = self.u[:, :k] - self.op[:, None]
        model = self._model()
        dyn = model.free_dynamic(past, self.horizons.longest)
        y = self._fresh(np.asarray(y, float)[:self.fir.shape[0]], dyn[:, 0])
        measured = bool(np.isfinite(y).all())
        y_est = y
        if measured:
            y_est, y = self._screen(y, self._predicted(model, dyn))
        if self.adapt == "full" and measured:
            lagged = np.zeros(self._structure.shape[1:])        # the same for every output
            L = lagged.shape[1]
            tail = past[:, max(0, k - L):][:, ::-1]               # u(k-1), u(k-2), ...
            lagged[:, 1:1 + tail.shape[1]] = tail[:, :L - 1]
            for o, e in enumerate(self.estimators):
                e.update(np.concatenate([[1.0], lagged[self._structure[o]]]), y_est[o])
            model = self._model()
            dyn = model.free_dynamic(past, self.horizons.longest)
        if self.adapt == "realtime" and measured:
            for o, e in enumerate(self.estimators):
                e.update(np.array([1.0, dyn[o, 0]]), y_est[o])
        for o, e in enumerate(self.estimators):
            self._theta_log[o][:, k] = e.theta
        if not measured:
            return self._apply(self.u_prev.copy())
        if self.adapt == "none":
            d = y - dyn[:, 0]                                          # DMC: d(k) = y - y_m
            c = self.settings.t_filter
            self._dhat = d if self._dhat is None else (1 - c) * d + c * self._dhat
            offset, scale = self._dhat, np.ones(len(y))
            G = self._G
        elif self.adapt == "realtime":
            th = np.array([e.theta for e in self.estimators])
            offset, scale = th[:, 0], th[:, 1]
            G = scale[self._owner][:, None] * self._G
        else:
            offset, scale = model.intercept, np.ones(len(y))
            G = dynamic_matrix(model.step_responses(self.horizons.longest), self.horizons,
                               inputs=self.manipulated)
        self.offset_log[:, k] = offset
        free = costed(offset[:, None] + scale[:, None] * dyn, self.horizons)
        w = reference(y, self.setpoint, self.alpha, self.horizons)
        start = None
        if self._plan is not None:
            start = np.hstack([self._plan[:, 1:], np.zeros((self._plan.shape[0], 1))])
        m = self.manipulated
        cons = self._cons
        plan = plan_moves(G, free, w, output_weight=self.q, input_weight=self.lam,
                          horizons=self.horizons, u_prev=self.u_prev[m], constraints=cons,
                          pairing=[self.pairing[c] for c in m] if self.decoupled else None,
                          loop_cost=self.settings.loop_cost,
                          iterations=self.settings.iterations, start=start,
                          info=self._info)
        self._plan = plan
        self.radius_log[k] = self._info["radius"]
        self._fallbacks += bool(self._info["fallback"])
        u = self.u_prev.copy()
        u[m] = u[m] + plan[:, 0]
        if self.settings.constraint != "none":   # guard rounding of the solvers only
            u[m] = np.clip(u[m], cons.lower, cons.upper)
        return self._apply(u)

    def estimates(self) -> dict[str, np.ndarray]:
        out = {"offset": self.offset_log}
        if self.decoupled:
            out["sweep_radius"] = self.radius_log
        if self.adapt == "realtime":
            th = np.array(self._theta_log)            # (n_out, 2, n)
            out.update(b0=th[:, 0], scale=th[:, 1])
        elif self.adapt == "full":
            out["b0"] = np.array([t[0] for t in self._theta_log])
            gains = np.zeros((len(self._theta_log), self._structure.shape[1],
                              self.n_samples))
            for o, t in enumerate(self._theta_log):
                idx = np.cumsum([0] + [int(m.sum()) for m in self._structure[o]])
                for c in range(self._structure.shape[1]):
                    gains[o, c] = t[1 + idx[c]:1 + idx[c + 1]].sum(axis=0)
            out["static_gain"] = gains
        return out


@dataclass(frozen=True)
class FOPDT:
    """A first-order-plus-delay fit ``K (1 - exp(-(t - theta)/tau))`` of a step response."""

    gain: float
    delay: float
    time_constant: float


def fit_fopdt(step: np.ndarray, period: float) -> FOPDT:
    """Fit ``delay`` and ``time_constant`` (s) to a step response (``step[m]`` at
    ``t = m * period``); ``gain`` is its final value. Least squares (scipy); cached, as
    every PI run of a table tunes on the same a priori model."""
    return _fit_fopdt(tuple(float(v) for v in step), float(period))


@functools.lru_cache(maxsize=32)
def _fit_fopdt(step_values: tuple[float, ...], period: float) -> FOPDT:
    step = np.array(step_values)
    t = np.arange(step.size) * period
    K = float(step[-1])
    if K == 0:
        raise ControlError("cannot tune a PI loop on a channel of zero static gain")

    def resid(p):
        th, tau = p
        return np.where(t > th, K * (1 - np.exp(-(t - th) / tau)), 0.0) - step

    first = float(np.argmax(np.abs(step) > 0) * period)
    res = least_squares(resid, x0=[max(first - period, 0.0), 2.0],
                        bounds=([0.0, 1e-3], [t[-1], 100.0]))
    return FOPDT(K, float(res.x[0]), float(res.x[1]))


@dataclass(frozen=True)
class PITuning:
    """SIMC PI tuning of one loop: ``Kc = tau / (K (tau_c + theta))``,
    ``tau_I = min(tau, 4 (tau_c + theta))``, with ``tau_c = theta`` (tight control)."""

    fopdt: FOPDT
    gain: float
    integral_time: float

    @classmethod
    def simc(cls, fopdt: FOPDT, tau_c: float | None = None) -> "PITuning":
        tc = fopdt.delay if tau_c is None else tau_c
        kc = fopdt.time_constant / (fopdt.gain * (tc + fopdt.delay))
        return cls(fopdt, kc, min(fopdt.time_constant, 4 * (tc + fopdt.delay)))


class PI(_Base):
    """Decentralized PI (velocity form) on the pairing, SIMC-tuned on the a priori model.

    ``Delta u_c(k) = Kc (e(k) - e(k-1)) + Kc T / tau_I e(k)``, ``e = r - y`` of the paired
    output; the inputs are clipped to the permitted range (and rate limits), for the
    constraint modes ``qp`` and ``clip`` alike; ``none`` leaves them unbounded.
    """

    innovation_scale = math.sqrt(2.0)
    """Its prediction is the last measurement: the innovation of white noise is
    sqrt(2) sigma."""

    def __init__(self, fir: FIRModel, period: float, **kw) -> None:
        super().__init__(**kw)
        self.fir = fir
        self.period = period
        step = fir.step_responses(fir.kernels.shape[2] + 20)
        self.tuning = [PITuning.simc(fit_fopdt(step[self.pairing[c], c], period))
                       for c in range(fir.shape[1])]
        self.reset()

    def reset(self) -> None:
        super().reset()
        self._e_prev = None

    def update(self, y: Sequence[float]) -> np.ndarray:
        past = self.u[:, :self.k] - self.op[:, None]
        y = self._fresh(np.asarray(y, float)[:len(self.setpoint)],
                        self.fir.free_dynamic(past, 0)[:, 0])
        if not np.all(np.isfinite(y)):
            return self._apply(self.u_prev.copy())
        # the one-step prediction of a PI loop: the last measurement it accepted
        y = self._screen(y, None if self._e_prev is None else self.setpoint - self._e_prev)[1]
        e = self.setpoint - y
        e_prev = e if self._e_prev is None else self._e_prev
        self._e_prev = e
        u = self.u_prev.copy()
        cons = self.constraints
        for c in self.manipulated:
            tu, o = self.tuning[c], self.pairing[c]
            du = tu.gain * (e[o] - e_prev[o]) + tu.gain * self.period / tu.integral_time * e[o]
            if cons.mode == "none":
                u[c] = u[c] + du
                continue
            if cons.rate is not None:
                du = float(np.clip(du, -cons.rate[c], cons.rate[c]))
            u[c] = float(np.clip(u[c] + du, cons.lower[c], cons.upper[c]))
        return self._apply(u)


def make_controller(name: str, fir: FIRModel, settings: Settings, *, sigma, period: float,
                    **kw) -> _Base:
    """A controller by name (:data:`CONTROLLERS`); ``kw`` as for :class:`GPC`."""
    if name == "pi":
        return PI(fir, period, sigma=sigma, **kw)
    if name not in GPC_VARIANTS:
        raise ControlError(f"controller must be one of {', '.join(CONTROLLERS)}, "
                           f"got {name!r}")
    adapt, decoupled = GPC_VARIANTS[name]
    ctrl = GPC(fir, settings, adapt=adapt, decoupled=decoupled, sigma=sigma, **kw)
    ctrl.name = name
    return ctrl
