"""The back-side width bb in the loop: its model bb = f(h, b), the setpoints it gives, the
back-width objective and the open loop.

The paper's premise (Sec. 1, its ref. [1]) is that the top-side geometry indicates the
penetration: bb is not measured on line, h and b are. This module owns

- :class:`BackWidthModel`: ``bb = c0 + c_h h + c_b b`` (pixel_x; h in pixel_y, b in
  pixel_x) fitted by ordinary least squares on welds with full penetration (bb > 0), on
  causal moving averages of the measured h and b (``smooth`` samples: the regressors are
  noisy, sigma 1.2 pixel_y and 9.2 pixel_x, and an average shrinks the attenuation of the
  slopes that noise in a regressor causes);
- :class:`SetpointLine`: the setpoints (h*, b*) for a bb target, on the a priori model's
  steady state with the arc length at its operating point and the current moved
  (the current is the input that moves bb most per unit of the permitted range);
- :class:`BackWidthLoop` (``--objective back-width``): an outer integral loop that moves the
  inner controller's setpoints along that line until the on-line estimate
  ``bb^ = f(h, b)`` meets the target; ``measure_every`` > 0 also corrects the model's c0 by
  scalar RLS with forgetting from a bb measured every that many samples (an off-line
  cross-section or a slow back-side sensor), 0 uses the model only;
- :class:`OpenLoop`: the a priori inputs held (the row "open loop" of every table);
- :func:`scale_pi`: the PI gains times a factor (the tuning grid's PI axis).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pandas as pd

from gtawid import defaults
from gtawid.errors import ControlError

TERMS: tuple[str, ...] = ("const", "depression", "width")
"""The regressors of :class:`BackWidthModel`, in the order of its params."""


def moving_average(x: np.ndarray, n: int) -> np.ndarray:
    """Causal mean of the last ``n`` finite values of ``x`` (NaN while there is none).

    >>> moving_average(np.array([np.nan, 1.0, 3.0, 5.0]), 2).tolist()
    [nan, 1.0, 2.0, 4.0]
    """
    x = np.asarray(x, float)
    ok = np.isfinite(x)
    c = np.concatenate([[0.0], np.cumsum(np.where(ok, x, 0.0))])
    m = np.concatenate([[0], np.cumsum(ok)])
    idx = np.arange(x.size)
    lo = np.maximum(idx + 1 - int(n), 0)
    cnt = m[idx + 1] - m[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(cnt > 0, (c[idx + 1] - c[lo]) / np.maximum(cnt, 1), np.nan)


def design_rows(outputs: np.ndarray, smooth: int) -> tuple[np.ndarray, np.ndarray]:
    """The regressors ``[1, h~, b~]`` and bb of one weld's outputs (rows h, b, bb): h~, b~
    the :func:`moving_average` over ``smooth`` samples; the rows where all are measured
    and the back face melted (bb > 0)."""
    h, b, bb = (np.asarray(r, float) for r in outputs[:3])
    hs, bs = moving_average(h, smooth), moving_average(b, smooth)
    ok = np.isfinite(h) & np.isfinite(b) & np.isfinite(bb) & (bb > 0)
    return np.column_stack([np.ones(ok.sum()), hs[ok], bs[ok]]), bb[ok]


@dataclass(frozen=True, eq=False)
class BackWidthModel:
    """``bb = c0 + c_h h + c_b b`` fitted by OLS (the module docstring).

    Attributes
    ----------
    params : ndarray, shape (3,)
        c0 (pixel_x), c_h (pixel_x per pixel_y), c_b (1), in the order of :data:`TERMS`.
    cov : ndarray, shape (3, 3)
        Their covariance, ``s^2 (X'X)^-1``.
    sigma : float
        Residual standard deviation s (pixel_x, ``nobs - 3`` degrees of freedom).
    nobs : int
        Samples fitted.
    smooth : int
        Samples of the moving average of h and b.
    heldout_rms : float or None
        RMS error (pixel_x) on held-out welds, where :meth:`with_heldout` measured it.
    heldout_nobs : int
        Its samples.
    """

    params: np.ndarray
    cov: np.ndarray
    sigma: float
    nobs: int
    smooth: int = 1
    heldout_rms: float | None = None
    heldout_nobs: int = 0

    @classmethod
    def fit(cls, X: np.ndarray, bb: np.ndarray, smooth: int = 1) -> "BackWidthModel":
        """OLS of ``bb`` on the design ``X`` (columns :data:`TERMS`, :func:`design_rows`)."""
        X, bb = np.asarray(X, float), np.asarray(bb, float)
        if X.ndim != 2 or X.shape[1] != len(TERMS) or X.shape[0] != bb.size:
            raise ControlError(f"the bb model needs a design of {len(TERMS)} columns and "
                               f"one bb per row; got {X.shape} and {bb.shape}")
        if bb.size <= len(TERMS):
            raise ControlError(f"the bb model needs more than {len(TERMS)} samples with "
                               f"full penetration, got {bb.size}")
        coef, _, rank, _ = np.linalg.lstsq(X, bb, rcond=None)
        if rank < len(TERMS):
            raise ControlError("the bb model's regressors h, b are collinear (no excitation)")
        r = bb - X @ coef
        s2 = float(r @ r / (bb.size - len(TERMS)))
        cov = s2 * np.linalg.inv(X.T @ X)
        return cls(coef, cov, float(np.sqrt(s2)), int(bb.size), int(smooth))

    @classmethod
    def from_welds(cls, welds: Sequence[Any], smooth: int = 5) -> "BackWidthModel":
        """:meth:`fit` on physics-plant welds (``outputs`` rows h, b, bb)."""
        X, y = (np.concatenate(a) for a in zip(*(design_rows(e.outputs, smooth)
                                                for e in welds)))
        return cls.fit(X, y, smooth)

    def with_heldout(self, welds: Sequence[Any]) -> "BackWidthModel":
        """This model with its RMS error on the held-out ``welds`` (bb > 0 samples)."""
        X, y = (np.concatenate(a) for a in zip(*(design_rows(e.outputs, self.smooth)
                                                for e in welds)))
        return replace(self, heldout_rms=float(np.sqrt(np.mean((X @ self.params - y) ** 2))),
                       heldout_nobs=int(y.size))

    def predict(self, h, b) -> np.ndarray:
        """bb (pixel_x) at depression ``h`` (pixel_y) and width ``b`` (pixel_x)."""
        c0, ch, cb = self.params
        return c0 + ch * np.asarray(h, float) + cb * np.asarray(b, float)

    @property
    def bse(self) -> np.ndarray:
        return np.sqrt(np.diag(self.cov))

    def cov_params(self) -> pd.DataFrame:
        return pd.DataFrame(self.cov, index=TERMS, columns=TERMS)

    def conf_int(self, alpha: float = 0.05) -> pd.DataFrame:
        """Student-t intervals ``params -+ t(1 - alpha/2, nobs - 3) bse``."""
        from scipy.stats import t

        q = t.ppf(1 - alpha / 2, self.nobs - len(TERMS))
        return pd.DataFrame({0: self.params - q * self.bse, 1: self.params + q * self.bse},
                            index=TERMS)

    def to_frame(self) -> pd.DataFrame:
        ci = self.conf_int()
        return pd.DataFrame({"coef": self.params, "std err": self.bse,
                             "[0.025": ci[0], "0.975]": ci[1]}, index=list(TERMS))

    def summary(self) -> str:
        from gtawid.report.tables import render

        held = ("" if self.heldout_rms is None else
                f", held-out RMS {self.heldout_rms:.3g} pixel_x ({self.heldout_nobs} samples)")
        return (f"bb = c0 + c_h h + c_b b (pixel_x), OLS on {self.nobs} samples, moving "
                f"average {self.smooth}; s = {self.sigma:.3g} pixel_x{held}\n"
                + render(self.to_frame().reset_index(names="term"), "text"))

    def to_dict(self) -> dict[str, Any]:
        return {"terms": list(TERMS), "params": self.params.tolist(),
                "cov": self.cov.tolist(), "sigma": self.sigma, "nobs": self.nobs,
                "smooth": self.smooth, "heldout_rms": self.heldout_rms,
                "heldout_nobs": self.heldout_nobs}

    @classmethod
    def from_dict(cls, d: Any, where: str = "the bb model") -> "BackWidthModel":
        """The model of :meth:`to_dict` (``bb_model.json`` of ``gtawid penetration
        --plot``); a :class:`ControlError` naming ``where`` and the key at fault."""
        what = ("expected the bb_model.json gtawid penetration --plot writes "
                "(keys terms, params, cov, sigma, nobs, smooth)")
        if not isinstance(d, dict):
            raise ControlError(f"{where}: not a bb model: a JSON {type(d).__name__}, "
                               f"{what}")
        missing = [k for k in ("terms", "params", "cov", "sigma", "nobs", "smooth")
                   if k not in d]
        if missing:
            raise ControlError(f"{where}: not a bb model: no key "
                               f"{', '.join(map(repr, missing))}; {what}")
        if d["terms"] != list(TERMS):
            raise ControlError(f"{where}: terms must be {list(TERMS)}, got {d['terms']!r}")

        def array(key, shape):
            try:
                a = np.asarray(d[key], float)
            except (TypeError, ValueError):
                a = None
            if a is None or a.shape != shape or not np.all(np.isfinite(a)):
                raise ControlError(f"{where}: {key} must be {' x '.join(map(str, shape))} "
                                   f"finite numbers, got {d[key]!r:.60}")
            return a

        def number(key, kind, low):
            v = d[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v >= low \
                    or (kind is int and v != int(v)) or not np.isfinite(v):
                noun = "an integer" if kind is int else "a number"
                raise ControlError(f"{where}: {key} must be {noun} >= {low}, got {v!r}")
            return kind(v)

        held = d.get("heldout_rms")
        if held is not None:
            held = number("heldout_rms", float, 0)
        return cls(array("params", (3,)), array("cov", (3, 3)), number("sigma", float, 0),
                   number("nobs", int, 1), number("smooth", int, 1), held,
                   number("heldout_nobs", int, 0) if "heldout_nobs" in d else 0)


@dataclass(frozen=True)
class SetpointLine:
    """Steady states of the a priori model with the arc length at its operating point:
    ``y*(i) = b0 + phi[:, current] (i - i0)`` (h in pixel_y, b in pixel_x).

    Attributes
    ----------
    intercept : ndarray, shape (2,)
        b0 of h and b at the operating point.
    gain : ndarray, shape (2,)
        phi of h and b on the current (per A).
    current0, lower, upper : float
        The operating point and the permitted range of the current (A).
    """

    intercept: np.ndarray
    gain: np.ndarray
    current0: float
    lower: float
    upper: float

    @classmethod
    def from_fir(cls, fir, op: Sequence[float], lo: Sequence[float], hi: Sequence[float],
                 current: int = 0) -> "SetpointLine":
        phi = fir.static_gain()
        return cls(np.asarray(fir.intercept, float)[:2], phi[:2, current], float(op[current]),
                   float(lo[current]), float(hi[current]))

    def at(self, current: float) -> np.ndarray:
        """(h*, b*) at the current ``current`` (A)."""
        return self.intercept + self.gain * (float(current) - self.current0)

    def slope(self, model: BackWidthModel) -> float:
        """d bb / d i along the line (pixel_x/A)."""
        return float(model.params[1:] @ self.gain)

    def current_for(self, model: BackWidthModel, target: float) -> float:
        """The current (A) whose steady state the model puts at bb = ``target`` (pixel_x);
        it may lie outside the permitted range (:meth:`reachable`)."""
        s = self.slope(model)
        if s == 0:
            raise ControlError("the bb model and the a priori model give bb no current gain")
        return self.current0 + (target - float(model.predict(*self.intercept))) / s

    def reachable(self, current: float) -> bool:
        return self.lower <= current <= self.upper


class OpenLoop:
    """The a priori inputs held over the whole seam (``update`` ignores the outputs)."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.setpoint = inner.setpoint
        self.reset()

    def reset(self) -> None:
        self.inner.reset()

    def update(self, y) -> np.ndarray:
        return self.inner.u0.copy()

    def estimates(self) -> dict[str, np.ndarray]:
        return {}


class BackWidthLoop:
    """The back-width objective around an inner controller (module docstring).

    Parameters
    ----------
    inner : controller
        ``update(y) -> u`` with a ``setpoint`` attribute (h*, b*) it reads each sample.
    model : BackWidthModel
    line : SetpointLine
    target : float
        bb target (pixel_x).
    gain : float
        Integral gain of the outer loop: per sample the line's current moves by
        ``gain (target - bb^) / slope`` A (0 < gain <= 1).
    measure_every : int
        Samples between the bb measurements that correct c0 (0: the model only).
    forgetting : float
        Of the scalar RLS on c0 (per measurement), 0 < f <= 1.
    """

    def __init__(self, inner, model: BackWidthModel, line: SetpointLine, target: float, *,
                 gain: float = 0.03, measure_every: int = 0,
                 forgetting: float = defaults.BB_FORGETTING) -> None:
        if not 0 < gain <= 1:
            raise ControlError(f"the outer gain must be in (0, 1], got {gain!r}")
        if not 0 < forgetting <= 1:
            raise ControlError(f"the bb forgetting must be in (0, 1], got {forgetting!r}")
        if isinstance(measure_every, bool) or int(measure_every) != measure_every \
                or measure_every < 0:
            raise ControlError(f"measure_every must be an int >= 0, got {measure_every!r}")
        self.inner, self.model, self.line = inner, model, line
        self.target, self.gain = float(target), float(gain)
        self.measure_every, self.forgetting = int(measure_every), float(forgetting)
        self._slope = line.slope(model)
        self.current_star = line.current_for(model, self.target)
        self.reset()

    @property
    def u0(self) -> np.ndarray:
        return self.inner.u0

    def reset(self) -> None:
        self.inner.reset()
        self.k = 0
        self.c0 = float(self.model.params[0])
        self.P = 1.0
        self.current = float(np.clip(self.current_star, self.line.lower, self.line.upper))
        self.setpoint = self.line.at(self.current)
        self.inner.setpoint = self.setpoint.copy()
        n = self.inner.n_samples
        self._h, self._b = np.full(n, np.nan), np.full(n, np.nan)
        self.log = {k: np.full(n, np.nan) for k in ("bb_estimate", "c0", "setpoint_h",
                                                    "setpoint_b", "line_current")}

    def update(self, y) -> np.ndarray:
        y = np.asarray(y, float)
        k = self.k
        if k < self._h.size:
            self._h[k], self._b[k] = y[0], y[1]
        n = self.model.smooth
        h = self._h[max(0, k - n + 1):k + 1]
        b = self._b[max(0, k - n + 1):k + 1]
        if np.isfinite(h).any() and np.isfinite(b).any():
            hs, bs = float(np.nanmean(h)), float(np.nanmean(b))
            ch, cb = self.model.params[1:]
            if (self.measure_every and y.size > 2 and np.isfinite(y[2]) and y[2] > 0
                    and k % self.measure_every == 0):
                f = self.forgetting                       # scalar RLS, regressor 1
                K = self.P / (f + self.P)
                self.c0 += K * (y[2] - (self.c0 + ch * hs + cb * bs))
                self.P = (1 - K) * self.P / f
            est = self.c0 + ch * hs + cb * bs
            self.current = float(np.clip(self.current + self.gain * (self.target - est)
                                         / self._slope, self.line.lower, self.line.upper))
            self.setpoint = self.line.at(self.current)
            self.inner.setpoint = self.setpoint.copy()
            if k < self._h.size:
                self.log["bb_estimate"][k] = est
        if k < self._h.size:
            self.log["c0"][k] = self.c0
            self.log["setpoint_h"][k], self.log["setpoint_b"][k] = self.setpoint
            self.log["line_current"][k] = self.current
        self.k += 1
        return self.inner.update(y)

    def estimates(self) -> dict[str, np.ndarray]:
        return {**self.inner.estimates(), **self.log}


def scale_pi(ctrl, factor: float):
    """``ctrl`` (a :class:`~gtawid.control.controllers.PI`) with every loop's gain times
    ``factor`` (its integral time kept); other controllers unchanged."""
    if hasattr(ctrl, "tuning"):
        ctrl.tuning = [replace(t, gain=t.gain * float(factor)) for t in ctrl.tuning]
    return ctrl
