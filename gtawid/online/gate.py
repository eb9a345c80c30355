"""The one innovation gate: a sample whose innovation is an outlier does not update an estimate.

One spike (a width of 1e6 pixel_x, a sensor glitch) taken by recursive least squares moves
the estimate by ``K e`` and spoils it for the rest of the weld; the gate refuses it. The
rule, for the innovations ``e(k)`` one estimator sees of one output::

    reject e(k)  if  |e(k)| > k_sigma * sigma(k)      (sigma(k): from e(0) .. e(k-1) only)

- no gating before ``warmup`` innovations are seen;
- after ``patience`` rejections in a row the gate opens (admits) until an innovation falls
  inside it again: a change that persists is the process, not a spike;
- a zero ``sigma`` gates nothing; a NaN innovation (not measured) is neither admitted
  nor counted.

The scale ``sigma(k)`` is the one choice that differs between the two uses, because one has
an a priori sigma and the other has none:

- :class:`MADScale` (the on-line identification, :mod:`gtawid.online.realtime`: no prior,
  the innovations normalised to a common variance, ``e / sqrt(1 + phi' P phi)``)::

      sigma(k) = 1.4826 * median(|e(k-W)| .. |e(k-1)|)   (the MAD of the last W = 50)

  every innovation, admitted or not, joins the window (the median ignores a few outliers;
  a real change of the noise level widens the gate). It needs :data:`WARMUP` = 30
  innovations before it means anything (``docs/online.md`` says why 30);
- :class:`RMSScale` (the controllers, :mod:`gtawid.control.gate`: the a priori model's
  residual sigma ``s0`` is known, and a controller must gate from its first samples)::

      s2 <- (1 - w) s2 + w e^2    from s2 = s0^2,   w = max(1 - forgetting, 1 / (n + 2))

  after n admitted innovations: their mean square with the prior counted as one sample,
  until the forgetting (:data:`FORGETTING` = 0.98, a memory of about 50) takes over. Only
  admitted innovations join it (a mean square, unlike a median, would be spoilt by one
  spike); so that a plant noisier than the model or a loop in a transient is not gated,
  the threshold is :data:`PRIOR_K_SIGMA` = 6 RMS and it arms after
  :data:`PRIOR_WARMUP` = 5 innovations.

:class:`InnovationGate` owns the rule and its counts; a scale is passed to it (default: a
:class:`MADScale`)::

    gate = InnovationGate()                                     # on-line identification
    gate = InnovationGate(PRIOR_K_SIGMA, warmup=PRIOR_WARMUP,    # a controller's output
                          scale=RMSScale(s0))
    if gate.admit(e):
        estimator.update(phi, y)

:class:`gtawid.control.gate.MeasurementGate` holds one such gate per output.
"""

from __future__ import annotations

import math
from bisect import bisect_left, insort
from collections import deque

import numpy as np

from gtawid.defaults import GATE_SIGMAS
from gtawid.errors import OnlineError

K_SIGMA = GATE_SIGMAS
"""Default threshold of the on-line identification's gate, in robust (MAD) sigmas of the
innovation (dimensionless: the innovation's own unit cancels;
:data:`gtawid.defaults.GATE_SIGMAS`)."""

WINDOW = 50
"""Number of recent innovations (samples) the robust sigma is the MAD of."""

WARMUP = 30
"""Innovations (samples) seen before the MAD-scaled gate acts."""

PATIENCE = 3
"""Rejections in a row (samples) after which any gate opens; the same for both uses."""

PRIOR_K_SIGMA = 6.0
"""Threshold of a gate on an RMS started from an a priori sigma (the controllers), in
RMS of the innovation (a Gaussian innovation exceeds it once in 500 million samples; the
RMS is an estimate, so less rarely)."""

PRIOR_WARMUP = 5
"""Innovations (samples) seen before the RMS-scaled gate acts (the prior model may be far
off when the loop closes)."""

FORGETTING = 0.98
"""Forgetting factor per sample of the RMS scale's mean square (a memory of about 50
samples); dimensionless, in (0, 1]."""

MAD_TO_SIGMA = 1.482602218505602
"""``1 / Phi^-1(3/4)``: the MAD of a normal sample times this is its sigma."""


class MADScale:
    """The robust sigma of the last ``window`` innovations (no prior; module docstring).

    Every innovation joins the window, admitted or not. A non-finite one counts as 1e300.
    """

    def __init__(self, window: int = WINDOW) -> None:
        if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 3:
            raise OnlineError(f"window must be an int >= 3, got {window!r}")
        self.window = int(window)
        self.reset()

    def reset(self) -> None:
        """Forget every innovation."""
        self._recent: deque[float] = deque()
        self._sorted: list[float] = []       # the same values, sorted: the median in O(1)

    @property
    def value(self) -> float:
        """The robust sigma of the recent innovations (NaN before any)."""
        v, n = self._sorted, len(self._sorted)
        if not n:
            return math.nan
        median = v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2])
        return MAD_TO_SIGMA * median

    def observe(self, e: float, admitted: bool) -> None:
        """Take the innovation's magnitude ``e`` (>= 0) into the window."""
        e = e if math.isfinite(e) else 1e300
        if len(self._recent) == self.window:
            del self._sorted[bisect_left(self._sorted, self._recent.popleft())]
        self._recent.append(e)
        insort(self._sorted, e)


class RMSScale:
    """The RMS of the admitted innovations, started from an a priori sigma (module docstring).

    Parameters
    ----------
    sigma : float >= 0
        The a priori sigma of the innovation, in the innovation's unit (pixel).
    forgetting : float in (0, 1], default :data:`FORGETTING`
    """

    def __init__(self, sigma: float, forgetting: float = FORGETTING) -> None:
        if not (math.isfinite(sigma) and sigma >= 0):
            raise OnlineError(f"sigma must be a finite number >= 0, got {sigma!r}")
        if not 0 < forgetting <= 1:
            raise OnlineError(f"forgetting must be in (0, 1], got {forgetting!r}")
        self.sigma, self.forgetting = float(sigma), float(forgetting)
        self.reset()

    def reset(self) -> None:
        """Back to the a priori sigma."""
        self.mean_square = self.sigma ** 2
        self.n = 0

    @property
    def value(self) -> float:
        """The current RMS."""
        return math.sqrt(self.mean_square)

    def observe(self, e: float, admitted: bool) -> None:
        """Fold an admitted, finite innovation magnitude ``e`` into the mean square."""
        if admitted and math.isfinite(e):
            w = max(1.0 - self.forgetting, 1.0 / (self.n + 2))
            self.mean_square = (1.0 - w) * self.mean_square + w * e * e
            self.n += 1


class InnovationGate:
    """Refuses outlying innovations (see the module docstring for the rule).

    Parameters
    ----------
    k_sigma : float > 0, default 5
        Threshold in sigmas of the scale.
    window : int >= 3, default 50
        Innovations the robust sigma is estimated from (the default :class:`MADScale`;
        unused when ``scale`` is given).
    warmup : int >= 3, default 30
        Innovations seen before any is refused (with the MAD scale at most ``window``).
    patience : int >= 1, default 3
        Rejections in a row after which the gate opens until an innovation is inside.
    scale : MADScale or RMSScale, optional
        The scale estimator; default ``MADScale(window)``.

    Attributes
    ----------
    n_seen, n_rejected, n_opened : int
        Innovations seen; refused; times the gate opened after ``patience`` refusals.

    Examples
    --------
    >>> gate = InnovationGate()
    >>> noise = np.random.default_rng(0).normal(size=40)
    >>> all(gate.admit(e) for e in noise), gate.admit(1e6), gate.admit(0.3)
    (True, False, True)
    >>> gate.n_rejected
    1
    >>> g = InnovationGate(PRIOR_K_SIGMA, warmup=0, scale=RMSScale(1.0))
    >>> g.admit(0.5), g.admit(9.0), g.admit(0.2)
    (True, False, True)
    """

    def __init__(self, k_sigma: float = K_SIGMA, window: int = WINDOW, warmup: int = WARMUP,
                 patience: int = PATIENCE, scale: MADScale | RMSScale | None = None) -> None:
        if not (isinstance(k_sigma, (int, float)) and not isinstance(k_sigma, bool)
                and math.isfinite(k_sigma) and k_sigma > 0):
            raise OnlineError(f"k_sigma must be a number > 0 (robust sigmas), got {k_sigma!r}")
        for name, v, low in (("warmup", warmup, 0 if scale is not None else 3),
                             ("patience", patience, 1)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
                raise OnlineError(f"{name} must be an int >= {low}, got {v!r}")
        if scale is None:
            scale = MADScale(window)
            if warmup > window:
                raise OnlineError(f"warmup must be at most window ({window}), got {warmup!r}")
        self.k_sigma, self.scale = float(k_sigma), scale
        self.warmup, self.patience = int(warmup), int(patience)
        self.reset()

    def reset(self) -> None:
        """Forget every innovation and count."""
        self.scale.reset()
        self._streak = 0
        self.n_seen = self.n_rejected = self.n_opened = 0

    @property
    def sigma(self) -> float:
        """The scale's current sigma (NaN before any innovation with the MAD scale)."""
        return self.scale.value

    def admit(self, innovation: float) -> bool:
        """Whether the sample with this innovation may update the estimate.

        A NaN innovation (not measured) is neither admitted nor counted: False.
        """
        e = abs(float(innovation))
        if math.isnan(e):
            return False
        sigma = self.scale.value
        inside = self.n_seen < self.warmup or e <= self.k_sigma * sigma or sigma == 0.0
        self.n_seen += 1
        if inside:
            self._streak = 0
            admitted = True
        else:
            self._streak += 1
            admitted = self._streak > self.patience
            if not admitted:
                self.n_rejected += 1
            elif self._streak == self.patience + 1:
                self.n_opened += 1
        self.scale.observe(e, admitted)
        return admitted
