"""The controllers' measurement screen: the innovation gate per output, a frozen-frame check.

A camera's faults (:mod:`gtawid.sim.scenarios`: dropout, spike, frozen frame) must not
reach the on-line estimator or the control law. :class:`MeasurementGate` screens each
sample's measurements before the controller uses them:

- a frame equal to the previous one in every output, to the last bit, while the
  controller's model says the outputs have moved since (the inputs changed in time to
  reach them), is stale (a hung frame grabber repeats itself; a weld whose inputs moved
  does not): the sample counts as not measured;
- the innovation ``e_o = y_o(k) - y^_o(k|k-1)`` of output o against the controller's
  one-step prediction goes through the one innovation gate of the package,
  :class:`gtawid.online.gate.InnovationGate` (the rule, its defaults and why they are
  what they are are documented there), one gate per output, on the scale a controller
  has: :class:`~gtawid.online.gate.RMSScale`, the innovation's RMS started from the a
  priori sigma. A rejected measurement is skipped by the estimator and the control law
  uses the prediction instead (:meth:`gtawid.control.controllers._Base._screen`).

What is control's own here: the vector of outputs, the stale-frame check and the
substitution of the prediction; the admit/reject decision is not.
"""

from __future__ import annotations

import numpy as np

from gtawid.online.gate import (FORGETTING, PATIENCE, PRIOR_K_SIGMA, PRIOR_WARMUP,
                                InnovationGate, RMSScale)


class MeasurementGate:
    """Screen the measurements of ``len(sigma)`` outputs (module docstring).

    Parameters
    ----------
    sigma : sequence of float
        The innovation's a priori sigma per output (the a priori model's residual sigma,
        pixel): the start of each output's RMS scale.
    threshold : float, default :data:`~gtawid.online.gate.PRIOR_K_SIGMA`
        In RMS of the innovation.
    max_run : int, default :data:`~gtawid.online.gate.PATIENCE`
        Rejections in a row after which the gate opens (the gate's ``patience``).
    warmup : int, default :data:`~gtawid.online.gate.PRIOR_WARMUP`
        Innovations seen before the gate acts.
    forgetting : float, default :data:`~gtawid.online.gate.FORGETTING`
        Of the RMS scale's mean square.

    Attributes
    ----------
    gates : list of InnovationGate
        One per output.
    gated : ndarray of int, shape (n_out,)
        Measurements rejected per output so far.
    stale : int
        Frames found stale so far.

    Examples
    --------
    >>> g = MeasurementGate([1.0], warmup=0)
    >>> [bool(g.screen(np.array([v]), np.array([0.0]))[0]) for v in (0.5, 9.0, 0.2)]
    [True, False, True]
    >>> g.gated.tolist()
    [1]
    """

    def __init__(self, sigma, threshold: float = PRIOR_K_SIGMA, max_run: int = PATIENCE,
                 warmup: int = PRIOR_WARMUP, forgetting: float = FORGETTING) -> None:
        self.sigma = np.asarray(sigma, float)
        self.gates = [InnovationGate(float(threshold), warmup=int(warmup),
                                     patience=int(max_run), scale=RMSScale(s, forgetting))
                      for s in self.sigma]
        self.reset()

    def reset(self) -> None:
        for g in self.gates:
            g.reset()
        self.stale = 0
        self._previous: np.ndarray | None = None

    @property
    def gated(self) -> np.ndarray:
        return np.array([g.n_rejected for g in self.gates], int)

    def fresh(self, y: np.ndarray, moved: bool = True) -> np.ndarray:
        """``y`` itself, or NaN everywhere when it repeats the previous frame exactly
        although the outputs should have ``moved`` (the model's prediction changed)."""
        y = np.asarray(y, float)
        prev, self._previous = self._previous, y.copy()
        if (moved and prev is not None and prev.shape == y.shape and np.isfinite(y).all()
                and (y == prev).all()):
            self.stale += 1
            return np.full_like(y, np.nan)
        return y

    def screen(self, y: np.ndarray, predicted: np.ndarray | None) -> np.ndarray:
        """Which outputs of the measured ``y`` to accept against ``predicted`` (None: no
        prediction yet, accept all; a NaN prediction of an output accepts that output), a
        boolean mask; counts the rejections."""
        if predicted is None:
            return np.ones(len(self.gates), bool)
        e = np.asarray(y, float) - predicted
        return np.array([True if np.isnan(x) else g.admit(x)
                         for g, x in zip(self.gates, e)], bool)
