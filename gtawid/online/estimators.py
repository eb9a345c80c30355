"""Recursive estimators of a linear regression ``y(k) = phi(k)' theta + e(k)``, one sample at a time.

Every estimator keeps its state inside and offers the same one-step API
(:class:`RecursiveEstimator`): ``update(phi, y)`` takes one regressor row and one measured
output and returns the new estimate; a NaN anywhere (an output not measured yet) leaves
the state untouched. The CLI, the real-time model (:mod:`gtawid.online.realtime`), the
tests and the adaptive controller use them the same way.

- :class:`RLS`: recursive least squares with exponential forgetting ``mu`` (1 = none)::

      e = y - phi' theta,   K = P phi / (mu + phi' P phi),   theta += K e
      P = (P - K phi' P) / mu

- :class:`DirectionalRLS`: Kulhavy's directional forgetting (Bobal et al. 2005, eqs.
  3.41-3.48; the SID toolbox ``sid.m``): information is forgotten only in the direction of
  the current regressor, so ``P`` stays bounded when the regressor stops moving::

      xi = phi' P phi,   theta += P phi e / (1 + xi)
      eps = mu - (1 - mu) / xi  (xi > 0),   P -= eps / (mu (1 + xi)) * (P phi)(P phi)'

  (the last line is ``P - P phi phi' P / (1/eps + xi)`` written without dividing by
  ``eps``; ``1 + eps xi = mu (1 + xi) > 0`` keeps ``P`` positive definite.)

- :class:`WindowLS`: least squares on the last ``N`` samples. Until the window holds
  ``N`` samples (or while the window's regressors are rank deficient) the prior is kept as
  a regulariser, ``theta = (P0^-1 + Phi'Phi)^-1 (P0^-1 theta0 + Phi'y)``; afterwards it is
  plain least squares on the window and ``P = (Phi'Phi)^-1``.

:class:`RLS` and :class:`DirectionalRLS` keep a square-root factor ``P = S S'`` and apply
each rank-one change to ``S`` (Potter's square-root form), so ``P`` is symmetric positive
semi-definite by construction and a flat prior (``P0 = 1e8 I``) loses no precision.
``P`` is always sigma-free (the covariance of the estimate is ``sigma^2 P``). Optional
``bounds`` project the estimate into per-parameter intervals after every update.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from gtawid.errors import OnlineError

Bounds = Sequence["tuple[float | None, float | None] | None"] | None

KINDS: tuple[str, ...] = ("rls", "directional", "window")
"""The estimator kinds :func:`make_estimator` knows."""


@runtime_checkable
class RecursiveEstimator(Protocol):
    """The one-step API every estimator offers.

    Attributes
    ----------
    theta : ndarray, shape (p,)
        The current estimate.
    P : ndarray, shape (p, p)
        The current sigma-free covariance of the estimate.
    """

    theta: np.ndarray
    P: np.ndarray

    def update(self, phi: np.ndarray, y: float) -> np.ndarray:
        """Take one sample; return a copy of the new estimate (unchanged if NaN)."""

    def reset(self) -> None:
        """Go back to the prior."""


def _prior(theta0, P0) -> tuple[np.ndarray, np.ndarray]:
    theta = np.array(theta0, dtype=float).reshape(-1)
    p = theta.size
    if p == 0 or not np.all(np.isfinite(theta)):
        raise OnlineError(f"theta0 must be a non-empty finite vector, got {theta0!r}")
    P = np.array(P0, dtype=float)
    if P.ndim == 0:
        P = P * np.eye(p)
    elif P.ndim == 1 and P.size == p:
        P = np.diag(P)
    if P.shape != (p, p):
        raise OnlineError(f"P0 must have shape ({p}, {p}) (or be a scalar or a diagonal); "
                          f"got {P.shape}")
    if not np.all(np.isfinite(P)) or not np.allclose(P, P.T, rtol=1e-12, atol=0.0):
        raise OnlineError("P0 must be a finite symmetric matrix")
    try:
        np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        raise OnlineError("P0 must be positive definite") from None
    return theta, P


def _bounds(bounds: Bounds, p: int) -> tuple[np.ndarray, np.ndarray] | None:
    if bounds is None:
        return None
    if len(bounds) != p:
        raise OnlineError(f"bounds must give {p} (low, high) pairs or None, got {len(bounds)}")
    low, high = np.full(p, -np.inf), np.full(p, np.inf)
    for i, b in enumerate(bounds):
        if b is None:
            continue
        lo, hi = b
        low[i] = -np.inf if lo is None else float(lo)
        high[i] = np.inf if hi is None else float(hi)
        if not low[i] <= high[i]:
            raise OnlineError(f"bounds[{i}] must have low <= high, got {b!r}")
    return low, high


def _forgetting(forgetting: float) -> float:
    try:
        mu = float(forgetting)
    except (TypeError, ValueError):
        raise OnlineError(f"forgetting must be a number in (0, 1], got {forgetting!r}") from None
    if not 0.0 < mu <= 1.0:
        raise OnlineError(f"forgetting must be in (0, 1], got {forgetting!r}")
    return mu


class _Recursive:
    """State and plumbing shared by the estimators: prior, bounds, NaN skipping."""

    def __init__(self, theta0, P0, bounds: Bounds = None) -> None:
        self._theta0, self._P0 = _prior(theta0, P0)
        self._box = _bounds(bounds, self._theta0.size)
        self.reset()

    @property
    def n_params(self) -> int:
        """The number of parameters p."""
        return self._theta0.size

    def reset(self) -> None:
        """Go back to the prior ``(theta0, P0)``; forget every sample."""
        self.theta = self._project(self._theta0.copy())
        self.P = self._P0.copy()
        self.n_updates = 0

    def _project(self, theta: np.ndarray) -> np.ndarray:
        if self._box is not None:
            np.clip(theta, self._box[0], self._box[1], out=theta)
        return theta

    def update(self, phi: np.ndarray, y: float) -> np.ndarray:
        """Take one sample.

        Parameters
        ----------
        phi : ndarray, shape (p,)
            The regressor row.
        y : float
            The measured output; NaN (or a NaN in ``phi``) means no update.

        Returns
        -------
        ndarray, shape (p,)
            A copy of the current estimate.
        """
        phi = np.asarray(phi, dtype=float).reshape(-1)
        if phi.size != self.n_params:
            raise OnlineError(f"phi must have {self.n_params} elements, got {phi.size}")
        y = float(y)
        if np.isfinite(y) and np.all(np.isfinite(phi)):
            self._step(phi, y)
            self.theta = self._project(self.theta)
            self.n_updates += 1
        return self.theta.copy()

    def _step(self, phi: np.ndarray, y: float) -> None:  # pragma: no cover - abstract
        raise NotImplementedError


class _SquareRoot(_Recursive):
    """Keeps a square-root factor ``S`` of the covariance, ``P = S S'`` (Potter's form).

    A rank-one change ``P (I - c w w') P`` with ``w = S' phi`` is applied as
    ``S <- S (I - a w w')`` with ``2a - a^2 w'w = c``, so ``P`` stays symmetric and
    positive semi-definite by construction, and a flat prior loses no precision.
    """

    def reset(self) -> None:
        super().reset()
        self._S = np.linalg.cholesky(self._P0)

    @property
    def P(self) -> np.ndarray:
        """The sigma-free covariance of the estimate, ``S S'``, shape (p, p)."""
        return self._S @ self._S.T

    @P.setter
    def P(self, value: np.ndarray) -> None:
        self._S = np.linalg.cholesky(np.asarray(value, dtype=float))


class RLS(_SquareRoot):
    """Recursive least squares with exponential forgetting.

    Parameters
    ----------
    theta0 : array_like, shape (p,)
        The prior estimate.
    P0 : array_like, shape (p, p), (p,) or scalar
        The prior sigma-free covariance (a diagonal or a multiple of the identity).
    forgetting : float in (0, 1], default 1
        The forgetting factor ``mu``: a sample ``n`` steps old weighs ``mu**n``;
        the memory is about ``1 / (1 - mu)`` samples.
    bounds : sequence of (low, high) or None, optional
        Per-parameter intervals the estimate is projected into (None: unbounded).

    Examples
    --------
    >>> est = RLS([0.0, 0.0], 1e6, forgetting=1.0)
    >>> for x in range(5):
    ...     _ = est.update([1.0, x], 2.0 + 0.5 * x)
    >>> np.round(est.theta, 4).tolist()
    [2.0, 0.5]
    """

    def __init__(self, theta0, P0, forgetting: float = 1.0, bounds: Bounds = None) -> None:
        self.forgetting = _forgetting(forgetting)
        super().__init__(theta0, P0, bounds)

    def _step(self, phi: np.ndarray, y: float) -> None:
        mu = self.forgetting
        w = self._S.T @ phi
        xi = float(w @ w)
        Sw = self._S @ w                      # = P phi
        self.theta = self.theta + Sw * ((y - phi @ self.theta) / (mu + xi))
        if xi > 0.0:                          # P <- (P - P phi phi' P / (mu + xi)) / mu
            a = -np.expm1(0.5 * np.log(mu / (mu + xi))) / xi
            self._S = self._S - a * np.outer(Sw, w)
        if mu < 1.0:
            self._S = self._S / np.sqrt(mu)


class DirectionalRLS(_SquareRoot):
    """Recursive least squares with Kulhavy's directional forgetting.

    Parameters
    ----------
    theta0, P0, bounds
        As for :class:`RLS`.
    forgetting : float in (0, 1], default 0.98
        The forgetting factor ``mu`` applied in the excited direction only. With a
        constant regressor ``phi'P phi`` settles at ``(1 - mu) / mu`` and ``P`` stays
        bounded, where :class:`RLS` grows it as ``mu**-k``.

    Examples
    --------
    >>> est = DirectionalRLS([0.0, 0.0], 1.0, forgetting=0.9)
    >>> for _ in range(1000):
    ...     _ = est.update([1.0, 2.0], 3.0)
    >>> round(float(np.linalg.eigvalsh(est.P).max()), 9)   # P0 = I: bounded by it
    1.0
    >>> round(float(np.array([1.0, 2.0]) @ est.P @ [1.0, 2.0]), 9)   # (1 - mu) / mu
    0.111111111
    """

    def __init__(self, theta0, P0, forgetting: float = 0.98, bounds: Bounds = None) -> None:
        self.forgetting = _forgetting(forgetting)
        super().__init__(theta0, P0, bounds)

    def _step(self, phi: np.ndarray, y: float) -> None:
        mu = self.forgetting
        w = self._S.T @ phi
        xi = float(w @ w)
        Sw = self._S @ w                      # = P phi
        self.theta = self.theta + Sw * ((y - phi @ self.theta) / (1.0 + xi))
        if xi > 0.0:                          # P <- P - eps / (mu (1 + xi)) P phi phi' P
            a = -np.expm1(-0.5 * (np.log(mu) + np.log1p(xi))) / xi
            self._S = self._S - a * np.outer(Sw, w)


class WindowLS(_Recursive):
    """Least squares on the last ``window`` samples (finite memory).

    Parameters
    ----------
    theta0, P0, bounds
        As for :class:`RLS`; the prior regularises the estimate only until the window is
        full and its regressors have full rank.
    window : int >= p
        The number of most recent measured samples used.

    Examples
    --------
    >>> est = WindowLS([0.0, 0.0], 1e6, window=3)
    >>> for x, y in [(0, 9.0), (1, 1.0), (2, 2.0), (3, 3.0)]:
    ...     _ = est.update([1.0, x], y)
    >>> np.round(est.theta, 6).tolist()
    [0.0, 1.0]
    """

    def __init__(self, theta0, P0, window: int, bounds: Bounds = None) -> None:
        p = np.asarray(theta0).size
        if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < p:
            raise OnlineError(f"window must be an int >= {p} (the number of parameters), "
                              f"got {window!r}")
        self.window = int(window)
        super().__init__(theta0, P0, bounds)

    def reset(self) -> None:
        super().reset()
        self._rows: deque[np.ndarray] = deque(maxlen=self.window)
        self._ys: deque[float] = deque(maxlen=self.window)

    def _step(self, phi: np.ndarray, y: float) -> None:
        self._rows.append(phi)
        self._ys.append(y)
        X = np.array(self._rows)
        Y = np.array(self._ys)
        info = X.T @ X
        rhs = X.T @ Y
        if len(Y) < self.window or np.linalg.matrix_rank(info) < self.n_params:
            info0 = np.linalg.inv(self._P0)
            info = info + info0
            rhs = rhs + info0 @ self._theta0
        P = np.linalg.inv(info)
        self.P = 0.5 * (P + P.T)
        self.theta = np.linalg.solve(info, rhs)


def make_estimator(kind: str, theta0, P0, *, forgetting: float | None = None,
                   window: int | None = None, bounds: Bounds = None) -> RecursiveEstimator:
    """Build an estimator by name.

    Parameters
    ----------
    kind : {"rls", "directional", "window"}
        :class:`RLS`, :class:`DirectionalRLS` or :class:`WindowLS`.
    theta0, P0, bounds
        The prior and the optional per-parameter bounds.
    forgetting : float in (0, 1], optional
        For ``rls`` (default 1) and ``directional`` (default 0.98).
    window : int, optional
        For ``window`` (required, >= p).

    Raises
    ------
    OnlineError
        An unknown kind, a forgetting factor outside (0, 1], a missing or too short window.

    Examples
    --------
    >>> type(make_estimator("directional", [9.0, 1.0], 10.0, forgetting=0.95)).__name__
    'DirectionalRLS'
    """
    if kind == "rls":
        return RLS(theta0, P0, 1.0 if forgetting is None else forgetting, bounds)
    if kind == "directional":
        return DirectionalRLS(theta0, P0, 0.98 if forgetting is None else forgetting, bounds)
    if kind == "window":
        if window is None:
            raise OnlineError("window must be given for the window estimator")
        return WindowLS(theta0, P0, window, bounds)
    raise OnlineError(f"estimator must be one of {', '.join(KINDS)}; got {kind!r}")
