"""The paper's real-time model (Section 6, Eq. 10), identified sample by sample, and its
k-step-ahead predictions; full-parameter recursive identification as the comparison.

For each output (h the depression, b the width) the real-time model is::

    h(k) = b10 + lambda1 * h'(k)              b(k) = b20 + lambda2 * b'(k)

with ``h'``, ``b'`` the off-line (general) model's dynamic part, the moving-average sum
of Eq. 8 *without* its offset, driven by the measured input deviations from the operating
point (A, mm). The regressor per output is ``phi(k) = [1, h'(k)]`` and ``theta = (b10,
lambda1)`` is estimated by any :mod:`gtawid.online.estimators` estimator from the prior
``theta0 = (offset, 1)``: the experiment's own general-model offset where the model has
one, else the mean of its offsets. Where an output is not measured (the first ~10.5 s of a
weld, or NaN) nothing is updated. Every identifying method's samples pass an innovation
gate (:class:`~gtawid.online.gate.InnovationGate`, :attr:`OnlineSettings.gate`) and its
covariance is bounded (:attr:`OnlineSettings.p_max`); both are counted per output
(:data:`EVENTS`). The gain bounds constrain the reported estimate only
(:mod:`gtawid.online.estimators`).

Methods (:data:`METHODS`): ``rls``, ``directional``, ``window`` (the real-time model with
that estimator); ``full``: RLS over all coefficients of the model's structure plus b0
(the paper's "modify all the parameters on-line", started from the model's values);
``general``: no identification, the offset known a priori (the PRTM of Eq. 9 with the
Table 2 offsets). An ARX model (``model_class`` arx) enters every method but ``full`` in
its moving-average form (:func:`moving_average_form`); ``full`` runs the same RLS over
its ARX regressors ``[1, u columns, y(k-1) .. y(k-na)]`` (the past outputs measured, or
where not measured or gated the estimate's prediction of them) and predicts k steps
ahead by :func:`~gtawid.core.model.arx_kstep`, its predictions fed back.

Predictions. At sample k (after the update with y(k)) the inputs known are ``u(..k-1)``
(u(k) is being chosen). ``y(k+m)`` needs ``u(k+m-d-j)``, j >= 1, so every horizon ``m <=
d_min`` (the output's smallest channel delay) is exact; beyond it the inputs not yet
applied are held at ``u(k-1)`` (:attr:`OutputTrack.exact` says up to which horizon
predictions are exact). All of it is linear in the *held regressor*
``X[k, m] = [1, u_c(k+m-lag) for each channel c and lag d_c+1..d_c+M_c]`` (held inputs
substituted), which :func:`held_regressors` builds from the input history: the batch run
(:func:`run_online`) and the live stream (:class:`OnlineStream`) share it.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any

import numpy as np

from gtawid import defaults
from gtawid.core.experiment import Experiment
from gtawid.core.model import RATIONAL_CLASSES
from gtawid.core.model import MAModel, OutputModel, arx_kstep
from gtawid.errors import OnlineError
from gtawid.online.estimators import RecursiveEstimator, make_estimator
from gtawid.online.gate import K_SIGMA, InnovationGate

ESTIMATORS: tuple[str, ...] = defaults.ONLINE_ESTIMATORS
"""The methods that identify on-line (the ``--estimator`` choices): the real-time model
per estimator kind, ``full``."""

METHODS: tuple[str, ...] = ("general",) + ESTIMATORS
"""``general`` (the fixed model) and the :data:`ESTIMATORS`."""

DEFAULT_FORGETTING: Mapping[str, float] = MappingProxyType(defaults.ONLINE_FORGETTING)
"""Forgetting factor per method when none is given (chosen by ``results/online.md``)."""

PRIORS: tuple[str, ...] = defaults.ONLINE_PRIORS
"""Where the prior offset comes from (:func:`prior_offset`)."""

DEFAULT_WINDOW = defaults.ONLINE_WINDOW
"""Window length (samples) of the ``window`` estimator when none is given."""

DEFAULT_P_MAX = defaults.ONLINE_P_MAX
"""The largest eigenvalue of P, as a multiple of ``p0``, when none is given."""

P0_MAX = 1e12
"""The largest ``p0`` taken (``online --p0``): the RLS update of the paper's real-time
model (``1 + phi' P phi`` with ``P = p0 I``) keeps its digits to 1e15 and loses them from
1e16 (a singular matrix on results/store.h5); 1e12 leaves three digits of margin and is
still a flat prior (docs/online.md checks batch least squares at 1e8 and 1e10)."""

EVENTS: tuple[str, ...] = ("gated", "covariance_bounded", "resets")
"""What :attr:`OutputTrack.events` and the live output count, per output: samples the
innovation gate refused, steps where the covariance bound acted, divergences that
restored the prior."""


@dataclass(frozen=True)
class OnlineSettings:
    """How the on-line identification runs.

    Parameters
    ----------
    estimator : {"rls", "directional", "window", "full"}, default "directional"
        The real-time model's estimator, or ``full`` (full-parameter RLS).
    forgetting : float in (0, 1], optional
        Forgetting factor; default :data:`DEFAULT_FORGETTING` of the estimator.
    window : int, optional
        Window (samples) of ``window``; default :data:`DEFAULT_WINDOW`.
    horizon : int >= 1, default 15
        Largest prediction horizon K (samples).
    p0 : float > 0, default 0.01
        Prior sigma-free covariance ``P0 = p0 * I``.
    gain_bounds : (float, float) or None, default (0.2, 5)
        Interval the gain modification coefficient lambda is projected into.
    prior : {"own", "mean"}, default "own"
        The prior offset: the experiment's own offset in the model where it has one
        (the welding condition is known), or the mean of the model's offsets (unknown).
    gate : float > 0 or None, default 5
        The innovation gate's threshold in robust sigmas
        (:class:`~gtawid.online.gate.InnovationGate`; None: no gate).
    p_max : float > 0 or None, default 1e4
        The covariance bound: the largest eigenvalue of P is kept at most ``p_max * p0``
        (None: no bound).
    """

    estimator: str = defaults.ONLINE_ESTIMATOR
    forgetting: float | None = None
    window: int | None = None
    horizon: int = defaults.ONLINE_HORIZON
    p0: float = defaults.ONLINE_P0
    gain_bounds: tuple[float, float] | None = (0.2, 5.0)
    prior: str = defaults.ONLINE_PRIOR
    gate: float | None = K_SIGMA
    p_max: float | None = DEFAULT_P_MAX

    def __post_init__(self) -> None:
        if self.prior not in PRIORS:
            raise OnlineError(f"prior must be one of {', '.join(PRIORS)}; got {self.prior!r}")
        if self.estimator not in ESTIMATORS:
            raise OnlineError(f"estimator must be one of {', '.join(ESTIMATORS)}; got "
                              f"{self.estimator!r}")
        h = self.horizon
        if isinstance(h, bool) or not isinstance(h, (int, np.integer)) or h < 1:
            raise OnlineError(f"horizon must be an int >= 1 (samples), got {h!r}")
        if not (isinstance(self.p0, (int, float)) and math.isfinite(self.p0)
                and 0 < self.p0 <= P0_MAX):
            raise OnlineError(f"p0 must be a number > 0 and <= {P0_MAX:g} "
                              f"(a larger prior covariance loses the update to rounding), "
                              f"got {self.p0!r}")
        for name in ("gate", "p_max"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, float)) and not isinstance(v, bool)
                                      and v > 0 and not math.isnan(v)):
                raise OnlineError(f"{name} must be a number > 0 or None, got {v!r}")
        # checked now, so a bad value fails before any work
        make_estimator("rls" if self.estimator == "full" else self.estimator, [0.0, 1.0],
                       1.0, forgetting=self.forgetting_for(self.estimator),
                       window=self.window_length)

    @property
    def max_variance(self) -> float | None:
        """The covariance bound ``p_max * p0`` (sigma-free), None for no bound."""
        return None if self.p_max is None else self.p_max * self.p0

    def make_gate(self) -> InnovationGate | None:
        """A fresh innovation gate of these settings (None: no gate)."""
        return None if self.gate is None else InnovationGate(self.gate)

    @property
    def window_length(self) -> int:
        return DEFAULT_WINDOW if self.window is None else self.window

    def forgetting_for(self, method: str) -> float | None:
        """The forgetting factor ``method`` uses (None for ``window`` and ``general``)."""
        if method in ("window", "general"):
            return None
        if self.forgetting is not None and method == self.estimator:
            return self.forgetting
        return DEFAULT_FORGETTING[method]

    def for_method(self, method: str) -> "OnlineSettings":
        """These settings with ``method`` as the estimator (its own default forgetting
        unless it is the chosen estimator)."""
        if method == "general":
            return self
        return replace(self, estimator=method, forgetting=self.forgetting_for(method))

    def to_dict(self) -> dict[str, Any]:
        return {"estimator": self.estimator,
                "forgetting": self.forgetting_for(self.estimator),
                # the window estimator's N; with another estimator only a given one
                # (the summary's window rows use it), so the default records None
                "window": self.window_length if self.estimator == "window" else self.window,
                "horizon": int(self.horizon), "p0": float(self.p0),
                "gain_bounds": None if self.gain_bounds is None else list(self.gain_bounds),
                "prior": self.prior, "gate": self.gate, "p_max": self.p_max}


# ------------------------------------------------------------------- held regressors
def _columns(model: OutputModel) -> tuple[list[int], list[int]]:
    """Input index and lag of every coefficient column, in channel then lag order."""
    inputs, lags = [], []
    for c, ch in enumerate(model.channels.values()):
        inputs += [c] * ch.order
        lags += list(ch.lags)
    return inputs, lags


def parameter_names(model: OutputModel, method: str) -> tuple[str, ...]:
    """``("b0", "lambda")`` for the real-time model, else b0, the ``input[j]`` columns
    and, for an ARX output, its output lags ``a[1] .. a[na]``."""
    if method != "full":
        return ("b0", "lambda")
    return (("b0",) + tuple(f"{name}[{j}]" for name, ch in model.channels.items()
                            for j in range(1, ch.order + 1))
            + tuple(f"a[{i}]" for i in range(1, model.na + 1)))


def history(u: np.ndarray, length: int) -> np.ndarray:
    """The past inputs at each sample: ``hist[c, k, i] = u[c, k-1-i]`` (0 before the start).

    Parameters
    ----------
    u : ndarray, shape (n_inputs, n)
        Input deviations (A, mm).
    length : int
        How far back (samples): the model's longest lag.

    Returns
    -------
    ndarray, shape (n_inputs, n, length)
    """
    n_in, n = u.shape
    padded = np.concatenate([np.zeros((n_in, length)), u], axis=1)
    win = np.lib.stride_tricks.sliding_window_view(padded, length, axis=1)[:, :n]
    return win[..., ::-1]


def held_regressors(model: OutputModel, hist: np.ndarray, horizon: int) -> np.ndarray:
    """The regressor rows of ``y(k+m)`` for m = 0..K, inputs after ``u(k-1)`` held.

    Parameters
    ----------
    model : OutputModel
        Gives the structure (delays, orders) of the columns.
    hist : ndarray, shape (n_inputs, n, L)
        From :func:`history` with ``L >= model.max_lag``.
    horizon : int
        K.

    Returns
    -------
    ndarray, shape (n, K+1, 1 + sum of orders)
        ``X[k, m] = [1, u_c(k+m-lag) ...]`` with ``u(j) = u(k-1)`` for ``j >= k``;
        ``X[k, 0]`` is the regressor of ``y(k)`` itself (exact: every lag >= 1).
    """
    inputs, lags = _columns(model)
    m = np.arange(horizon + 1)[:, None]
    idx = np.maximum(np.asarray(lags)[None, :] - m - 1, 0)     # (K+1, p-1)
    X = hist[np.asarray(inputs)[None, :], :, idx]              # (K+1, p-1, n)
    X = np.moveaxis(X, 2, 0)
    return np.concatenate([np.ones(X.shape[:2] + (1,)), X], axis=2)


def _coefficients(model: OutputModel) -> np.ndarray:
    return np.concatenate([np.asarray(ch.coefficients) for ch in model.channels.values()])


def prior_offset(model: OutputModel, experiment: str | None,
                 prior: str = defaults.ONLINE_PRIOR) -> float:
    """The prior offset: with ``prior="own"`` the experiment's own offset of ``model``
    where it has one, else (or with ``prior="mean"``) the mean of its offsets."""
    icpt = model.intercept
    if isinstance(icpt, Mapping):
        if prior == "own" and experiment in icpt:
            return float(icpt[experiment])
        return float(np.mean(list(icpt.values())))
    return float(icpt)


# ---------------------------------------------------------------- one output, one method
class _Tracker:
    """One output's on-line identification: estimator, prior, the regressor map.

    ``full`` on an ARX output also keeps the output's last ``na`` values (measured, or
    where not measured or gated the estimate's prediction of them; before the first
    sample the prior's level ``b0 / A(1)``): they complete its regressors and start its
    k-step predictions."""

    def __init__(self, model: OutputModel, method: str, settings: OnlineSettings,
                 offset: float) -> None:
        self.method = method
        self.coef = _coefficients(model)
        self.na = model.na if method == "full" else 0
        self.past = np.full(self.na, offset / float(model.denominator.sum()))
        s = settings.for_method(method)
        if method == "full":
            theta0 = np.concatenate([[offset], self.coef, model.ar or ()])
            self.estimator: RecursiveEstimator | None = make_estimator(
                "rls", theta0, settings.p0, forgetting=s.forgetting_for("full"),
                max_variance=s.max_variance)
        elif method == "general":
            self.estimator = None
            self.theta = np.array([offset, 1.0])
        else:
            bounds = None if s.gain_bounds is None else [None, tuple(s.gain_bounds)]
            self.estimator = make_estimator(method, [offset, 1.0], settings.p0,
                                            forgetting=s.forgetting_for(method),
                                            window=s.window_length, bounds=bounds,
                                            max_variance=s.max_variance)
        self.gate = None if self.estimator is None else s.make_gate()
        p = len(self.coef) + 1 + self.na if method == "full" else 2
        self.p = p
        self.ssq, self.n = 0.0, 0
        self.gated = False                     # the last sample was refused by the gate

    def rows(self, X: np.ndarray) -> np.ndarray:
        """The estimator's regressors (..., p) from held regressors (..., p_full)."""
        if self.method == "full":
            return X
        return np.stack([np.ones(X.shape[:-1]), X[..., 1:] @ self.coef], axis=-1)

    def events(self) -> dict[str, int]:
        """The counts of :data:`EVENTS` so far."""
        est = self.estimator
        if est is None:
            return dict.fromkeys(EVENTS, 0)
        return {"gated": 0 if self.gate is None else self.gate.n_rejected,
                "covariance_bounded": est.n_bounded, "resets": est.n_resets}

    def step(self, phi: np.ndarray, y: float) -> tuple[np.ndarray, np.ndarray]:
        """Update with one sample (unless the gate refuses it); return (theta, bse).

        ``phi`` is the row of :meth:`rows`; an ARX output's past values join it here."""
        est = self.estimator
        self.gated = False
        if est is None:
            return self.theta, np.zeros(2)
        if self.na:
            phi = np.concatenate([phi, self.past])
            fill = float(phi @ est.state)        # where y(k) is not measured or is gated
        if math.isfinite(y):
            # the innovation of the unconstrained state, normalised to variance sigma^2;
            # the gate sees it where the estimate's own uncertainty along phi is below
            # the noise's (phi'P phi <= 1): before, it measures the prior, not the sample
            # (a flat prior's first innovations are ~0 and would shrink the gate's sigma)
            xi = est.quadratic(phi)
            e = (y - float(phi.dot(est.state))) / math.sqrt(1.0 + xi)
            if self.gate is not None and xi <= 1.0 and not self.gate.admit(e):
                self.gated = True
                y = math.nan                             # refused: no update
            else:
                self.ssq += e * e
                self.n += 1
        theta = est.update(phi, y)
        if self.na:
            self.past = np.r_[y if math.isfinite(y) else fill, self.past[:-1]]
        s2 = self.ssq / max(self.n - self.p, 1) if self.n else math.nan
        return theta, np.sqrt(est.variances() * s2)      # P is positive semi-definite

    def predict(self, Z: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """The predictions of ``y(k+1) .. y(k+K)`` after sample k from its rows ``Z``
        (K, p_rows) and the estimate ``theta``; an ARX output's by
        :func:`~gtawid.core.model.arx_kstep` from its last values, predictions fed back."""
        if not self.na:
            return Z @ theta
        q = Z.shape[1]
        K = Z.shape[0]
        y = np.r_[self.past[::-1], np.full(K, np.nan)]       # y(k-na+1) .. y(k), then
        known = np.r_[np.zeros(self.na), Z @ theta[:q]]      # the known part of k+1..k+K
        return arx_kstep(y, known, theta[q:], np.array([self.na - 1 + K]), K, path=True)[0]


# ----------------------------------------------------------------------- batch results
@dataclass(frozen=True, eq=False)
class OutputTrack:
    """One output of one weld identified on-line by one method.

    Attributes
    ----------
    output : str
        Output name (``depression`` pixel_y, ``width`` pixel_x).
    method : str
        One of :data:`METHODS`.
    param_names : tuple of str
        ``("b0", "lambda")`` or, for ``full``, b0 and the coefficient columns (and an
        ARX output's ``a[1] .. a[na]``).
    params : ndarray, shape (n, p)
        The estimate after sample k (output units; lambda dimensionless).
    bse : ndarray, shape (n, p)
        Its standard deviation ``sqrt(s^2 diag P)``, ``s^2`` the mean squared normalised
        innovation so far (NaN before the first measurement; 0 for ``general``).
    predictions : ndarray, shape (n, K)
        ``predictions[k, m-1]`` = the prediction of ``y(k+m)`` made at sample k.
    errors : ndarray, shape (n, K)
        ``y(k+m) - predictions[k, m-1]`` where ``y(k+m)`` is measured, else NaN.
    exact : int
        Horizons ``1..exact`` need no input after ``u(k-1)`` (the smallest delay);
        beyond, the last input is held.
    gated : ndarray of bool, shape (n,)
        The samples the innovation gate refused (measured, not used).
    events : mapping of str to int
        The counts of :data:`EVENTS` over the weld.
    """

    output: str
    method: str
    param_names: tuple[str, ...]
    params: np.ndarray
    bse: np.ndarray
    predictions: np.ndarray
    errors: np.ndarray
    exact: int
    gated: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    events: Mapping[str, int] = field(default_factory=lambda: dict.fromkeys(EVENTS, 0))

    @property
    def horizon(self) -> int:
        return int(self.predictions.shape[1])

    def rms(self) -> np.ndarray:
        """RMS prediction error per horizon 1..K over the measured targets (output units)."""
        return rms_by_horizon(self.errors)


def rms_by_horizon(errors: np.ndarray) -> np.ndarray:
    """RMS over the rows of ``errors`` (n, K), NaN (no measured target) left out."""
    with np.errstate(invalid="ignore"):
        return np.sqrt(np.nanmean(np.asarray(errors) ** 2, axis=0))


@dataclass(frozen=True, eq=False)
class OnlineRun:
    """One weld identified on-line: one :class:`OutputTrack` per output.

    Attributes
    ----------
    experiment : str
    method : str
    t : ndarray, shape (n,)
        Time from arc start (s).
    outputs : ndarray, shape (n_outputs, n)
        The measured outputs (NaN where not measured).
    tracks : mapping of str to OutputTrack
        Keyed by output name, in the model's output order.
    noise_sigma : mapping of str to float
        The simulated plant's noise sigma per output, where the store knows it.
    """

    experiment: str
    method: str
    t: np.ndarray
    outputs: np.ndarray
    tracks: Mapping[str, OutputTrack]
    noise_sigma: Mapping[str, float] = field(default_factory=dict)


def _deviations(experiment: Experiment, model: MAModel,
                operating_point: Mapping[str, float]) -> np.ndarray:
    rows = []
    for name in model.inputs:
        if name not in experiment.input_names:
            raise OnlineError(f"experiment {experiment.name!r} has no input {name!r} the "
                              f"model needs (inputs: {', '.join(experiment.input_names)})")
        if name not in operating_point:
            raise OnlineError(f"the models' operating point has no value for input {name!r}")
        rows.append(experiment.inputs[experiment.input_names.index(name)]
                    - operating_point[name])
    return np.vstack(rows)


def check_outputs(experiment: Experiment, model: MAModel) -> None:
    """Raise :class:`OnlineError` when ``experiment`` lacks an output of ``model``."""
    for o in model.output_names:
        if o not in experiment.output_names:
            raise OnlineError(f"experiment {experiment.name!r} has no output {o!r} the "
                              f"model needs (outputs: {', '.join(experiment.output_names)})")


def _errors(y: np.ndarray, predictions: np.ndarray) -> np.ndarray:
    n, K = predictions.shape
    target = np.full((n, K), np.nan)
    for m in range(1, min(K, n) + 1):         # a horizon past the weld's end has no target
        target[:n - m, m - 1] = y[m:]
    return target - predictions


def moving_average_form(model: MAModel, method: str) -> MAModel:
    """The model ``method`` tracks: an ARX model in its moving-average form
    (:meth:`~gtawid.core.model.MAModel.as_fir`: the impulse responses of ``B/A`` until
    settled, offsets ``b0 / A(1)``), whose offset and gain scale ``rls``,
    ``directional``, ``window`` and ``general`` follow as for MA; ``full`` takes it as it
    is (it re-estimates ``b0``, ``B`` and ``A`` over the ARX regressors)."""
    if model.model_class not in RATIONAL_CLASSES or method == "full":
        return model
    return model.as_fir()


def run_online(experiment: Experiment, model: MAModel, operating_point: Mapping[str, float],
               method: str, settings: OnlineSettings = OnlineSettings()) -> OnlineRun:
    """Identify ``experiment`` on-line, sample by sample, with ``method``.

    Parameters
    ----------
    experiment : Experiment
        Absolute inputs (A, mm) and outputs; unmeasured samples are NaN or masked.
    model : MAModel
        The off-line model (the general model of ``models.json``): its dynamic parts and
        offsets.
    operating_point : mapping of str to float
        The input values the model's deviations refer to (A, mm).
    method : str
        One of :data:`METHODS`.
    settings : OnlineSettings
        Forgetting, window, horizon, prior.

    Returns
    -------
    OnlineRun

    Raises
    ------
    OnlineError
        The experiment lacks an input or output of the model; bad settings.

    Examples
    --------
    >>> from gtawid.core.model import Channel
    >>> m = MAModel({"y": OutputModel({"u": Channel(1, 1, (2.0,))}, intercept=1.0)})
    >>> u = np.array([[0.0, 1.0, 0.0, 0.0, 1.0, 1.0]])
    >>> e = Experiment("a", 0.5, u, m.predict(u), np.ones((1, 6), bool), np.arange(6) * 0.5,
    ...                input_names=("u",), output_names=("y",))
    >>> run = run_online(e, m, {"u": 0.0}, "rls", OnlineSettings("rls", horizon=2))
    >>> run.tracks["y"].exact, run.tracks["y"].predictions[3].tolist()
    (1, [1.0, 1.0])
    """
    if method not in METHODS:
        raise OnlineError(f"method must be one of {', '.join(METHODS)}; got {method!r}")
    model = moving_average_form(model, method)
    check_outputs(experiment, model)
    u = _deviations(experiment, model, operating_point)
    K = int(settings.horizon)
    L = max(m.max_lag for m in model.outputs.values())
    hist = history(u, L)
    measured = np.asarray(experiment.measured, dtype=bool)
    tracks, ys = {}, []
    for name, om in model.outputs.items():
        row = experiment.output_names.index(name)
        y = np.where(measured[row], experiment.outputs[row], np.nan)
        ys.append(y)
        tr = _Tracker(om, method, settings, prior_offset(om, experiment.name, settings.prior))
        Z = tr.rows(held_regressors(om, hist, K))           # (n, K+1, p)
        n = y.size
        params, bse = np.empty((n, tr.p)), np.empty((n, tr.p))
        gated = np.zeros(n, bool)
        pred = np.empty((n, K)) if tr.na else None
        for k in range(n):
            params[k], bse[k] = tr.step(Z[k, 0], y[k])
            gated[k] = tr.gated
            if tr.na:                    # ARX full: from the outputs up to y(k)
                pred[k] = tr.predict(Z[k, 1:], params[k])
        if pred is None:
            pred = np.einsum("kmp,kp->km", Z[:, 1:], params)
        tracks[name] = OutputTrack(name, method, parameter_names(om, method), params, bse,
                                   pred, _errors(y, pred),
                                   min(ch.delay for ch in om.channels.values()),
                                   gated, tr.events())
    sigma = experiment.attrs.get("noise_sigma") or {}
    return OnlineRun(experiment.name, method, np.asarray(experiment.t, dtype=float),
                     np.vstack(ys), tracks,
                     {o: float(sigma[o]) for o in model.output_names
                      if sigma.get(o) is not None})


# --------------------------------------------------------------------------- live use
@dataclass(frozen=True)
class StreamStep:
    """What :meth:`OnlineStream.step` returns for one sample.

    Attributes
    ----------
    k : int
        Sample index (0-based).
    measured : mapping of str to bool
        Whether each output was measured (and so updated) at this sample.
    params, bse : mapping of str to ndarray
        Per output, the estimate after the sample and its standard deviation.
    predictions : mapping of str to ndarray, shape (K,)
        Per output, the predictions of ``y(k+1) .. y(k+K)``.
    exact : mapping of str to int
        Per output, horizons ``1..exact`` are exact; beyond, the last input is held.
    param_names : mapping of str to tuple of str
        Per output, the names of ``params``.
    gated : mapping of str to bool
        Per output, whether the innovation gate refused this sample (measured, not used).
    events : mapping of str to mapping of str to int
        Per output, the counts of :data:`EVENTS` so far.
    """

    k: int
    measured: Mapping[str, bool]
    params: Mapping[str, np.ndarray]
    bse: Mapping[str, np.ndarray]
    predictions: Mapping[str, np.ndarray]
    exact: Mapping[str, int]
    param_names: Mapping[str, tuple[str, ...]]
    gated: Mapping[str, bool] = field(default_factory=dict)
    events: Mapping[str, Mapping[str, int]] = field(default_factory=dict)


class OnlineStream:
    """The on-line identification fed one sample at a time (live use, the controller).

    Parameters
    ----------
    model, operating_point, method, settings
        As for :func:`run_online`.
    experiment : str, optional
        Name whose offset is the prior (else the mean of the model's offsets).

    Examples
    --------
    >>> from gtawid.core.model import Channel
    >>> m = MAModel({"y": OutputModel({"u": Channel(1, 1, (2.0,))}, intercept=1.0)})
    >>> s = OnlineStream(m, {"u": 0.0}, "rls", OnlineSettings("rls", horizon=2))
    >>> [s.step([u], [y]).predictions["y"].tolist() for u, y in [(1.0, 1.0), (0.0, 1.0)]]
    [[1.0, 1.0], [3.0, 3.0]]
    """

    def __init__(self, model: MAModel, operating_point: Mapping[str, float], method: str,
                 settings: OnlineSettings = OnlineSettings(),
                 experiment: str | None = None) -> None:
        if method not in METHODS:
            raise OnlineError(f"method must be one of {', '.join(METHODS)}; got {method!r}")
        model = moving_average_form(model, method)
        for name in model.inputs:
            if name not in operating_point:
                raise OnlineError(f"the models' operating point has no value for input "
                                  f"{name!r}")
        self.model, self.method, self.settings = model, method, settings
        self._op = np.array([operating_point[i] for i in model.inputs])
        self._L = max(m.max_lag for m in model.outputs.values())
        self._past: deque[np.ndarray] = deque([np.zeros(len(self._op))] * self._L,
                                              maxlen=self._L)
        self._trackers = {o: _Tracker(om, method, settings,
                                      prior_offset(om, experiment, settings.prior))
                          for o, om in model.outputs.items()}
        self._exact = {o: min(ch.delay for ch in om.channels.values())
                       for o, om in model.outputs.items()}
        self._names = {o: parameter_names(om, method) for o, om in model.outputs.items()}
        self.k = 0

    def step(self, inputs: Sequence[float], outputs: Sequence[float]) -> StreamStep:
        """Take sample k: absolute inputs u(k) (A, mm) in the model's input order and
        outputs y(k) in its output order (NaN: not measured).

        The update uses y(k); the predictions use inputs up to u(k-1); u(k) then joins
        the history.
        """
        u = np.asarray(inputs, dtype=float) - self._op
        hist = np.array(self._past)[::-1].T[:, None, :]        # (n_inputs, 1, L)
        params, bse, pred, meas, gated, events = {}, {}, {}, {}, {}, {}
        for (o, om), y in zip(self.model.outputs.items(), outputs):
            tr = self._trackers[o]
            Z = tr.rows(held_regressors(om, hist, self.settings.horizon))[0]
            y = float(y)
            params[o], bse[o] = tr.step(Z[0], y)
            pred[o] = tr.predict(Z[1:], params[o])
            meas[o] = math.isfinite(y)
            gated[o], events[o] = tr.gated, tr.events()
        self._past.append(u)
        step = StreamStep(self.k, meas, params, bse, pred, self._exact, self._names, gated,
                          events)
        self.k += 1
        return step
