"""The innovation gate: a sample whose innovation is an outlier does not update an estimate.

One spike (a width of 1e6 pixel_x, a sensor glitch) taken by recursive least squares moves
the estimate by ``K e`` and spoils it for the rest of the weld; the gate refuses it. The
rule, for the innovations ``e(k)`` an estimator sees (normalised to a common variance: the
on-line identification passes ``e / sqrt(1 + phi' P phi)``)::

    sigma(k) = 1.4826 * median(|e(k-W)| .. |e(k-1)|)        (the MAD of the last W)
    reject e(k)  if  |e(k)| > k_sigma * sigma(k)

with the defaults :data:`K_SIGMA` = 5 sigma, :data:`WINDOW` = 50 innovations,
:data:`WARMUP` = 30 (no gating before 30 innovations are seen) and :data:`PATIENCE` = 3:
after three rejections in a row the gate opens (admits) until an innovation falls inside
it again, since a change that persists is the process, not a spike. Every innovation,
admitted or not, joins the window (the median ignores a few outliers, and a real change
of the noise level widens the gate). A zero ``sigma`` (a noise-free record) gates
nothing.

:class:`InnovationGate` owns the rule and its counts; :mod:`gtawid.online.realtime` gates
every identifying method with it, and a controller can gate its own estimator the same
way::

    gate = InnovationGate()
    if gate.admit(e / math.sqrt(1 + phi @ P @ phi)):
        estimator.update(phi, y)
"""

from __future__ import annotations

import math
from bisect import bisect_left, insort
from collections import deque

import numpy as np

from gtawid.defaults import GATE_SIGMAS
from gtawid.errors import OnlineError

K_SIGMA = GATE_SIGMAS
"""Default threshold, in robust sigmas."""

WINDOW = 50
"""Default number of recent innovations the robust sigma is the MAD of."""

WARMUP = 30
"""Default number of innovations seen before the gate acts."""

PATIENCE = 3
"""Default number of rejections in a row after which the gate opens."""

MAD_TO_SIGMA = 1.482602218505602
"""``1 / Phi^-1(3/4)``: the MAD of a normal sample times this is its sigma."""


class InnovationGate:
    """Refuses outlying innovations (see the module docstring for the rule).

    Parameters
    ----------
    k_sigma : float > 0, default 5
        Threshold in robust sigmas.
    window : int >= 3, default 50
        Innovations the robust sigma is estimated from.
    warmup : int >= 3, default 30
        Innovations seen before any is refused (at most ``window``).
    patience : int >= 1, default 3
        Rejections in a row after which the gate opens until an innovation is inside.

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
    """

    def __init__(self, k_sigma: float = K_SIGMA, window: int = WINDOW, warmup: int = WARMUP,
                 patience: int = PATIENCE) -> None:
        if not (isinstance(k_sigma, (int, float)) and not isinstance(k_sigma, bool)
                and math.isfinite(k_sigma) and k_sigma > 0):
            raise OnlineError(f"k_sigma must be a number > 0 (robust sigmas), got {k_sigma!r}")
        for name, v, low in (("window", window, 3), ("warmup", warmup, 3),
                             ("patience", patience, 1)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
                raise OnlineError(f"{name} must be an int >= {low}, got {v!r}")
        if warmup > window:
            raise OnlineError(f"warmup must be at most window ({window}), got {warmup!r}")
        self.k_sigma, self.window = float(k_sigma), int(window)
        self.warmup, self.patience = int(warmup), int(patience)
        self.reset()

    def reset(self) -> None:
        """Forget every innovation and count."""
        self._recent: deque[float] = deque()
        self._sorted: list[float] = []       # the same values, sorted: the median in O(1)
        self._streak = 0
        self.n_seen = self.n_rejected = self.n_opened = 0

    @property
    def sigma(self) -> float:
        """The robust sigma of the recent innovations (NaN before any)."""
        v, n = self._sorted, len(self._sorted)
        if not n:
            return math.nan
        median = v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2])
        return MAD_TO_SIGMA * median

    def admit(self, innovation: float) -> bool:
        """Whether the sample with this innovation may update the estimate.

        A NaN innovation (not measured) is neither admitted nor counted: False.
        """
        e = abs(float(innovation))
        if math.isnan(e):
            return False
        inside = (len(self._recent) < self.warmup or e <= self.k_sigma * self.sigma
                  or self.sigma == 0.0)
        self._remember(e if math.isfinite(e) else 1e300)
        self.n_seen += 1
        if inside:
            self._streak = 0
            return True
        self._streak += 1
        if self._streak <= self.patience:
            self.n_rejected += 1
            return False
        if self._streak == self.patience + 1:
            self.n_opened += 1
        return True

    def _remember(self, e: float) -> None:
        if len(self._recent) == self.window:
            del self._sorted[bisect_left(self._sorted, self._recent.popleft())]
        self._recent.append(e)
        insort(self._sorted, e)
