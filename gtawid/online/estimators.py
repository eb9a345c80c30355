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
``P`` is always sigma-free (the covariance of the estimate is ``sigma^2 P``).

Bounds are a constraint on the *estimate*, never a change of the state. Every estimator
keeps its unconstrained state (:attr:`~_Recursive.state`, with ``P``), which is exactly
the recursion above; with ``bounds`` the estimate it reports (:attr:`theta`, what
``update`` returns) is the state's projection into the box *in the metric of P^-1*::

    theta = argmin (t - state)' P^-1 (t - state)   subject to   low <= t <= high

(:func:`scipy.optimize.lsq_linear`'s BVLS, only when the state is outside the box). ``P^-1`` is
the Hessian of the estimator's own (exponentially, directionally or window-weighted)
least-squares cost, so ``theta`` is the minimiser of that cost within the box: with
``forgetting=1`` and a flat prior, the box-constrained batch least squares, and the
unconstrained batch least squares whenever that lies inside the box.

Divergence. ``max_variance`` bounds the largest eigenvalue of ``P`` (exponential
forgetting under a regressor that stops moving winds ``P`` up as ``mu**-k``): where a step
takes it above, the eigenvalues above are set to the bound (the eigenvectors kept) and
:attr:`~_Recursive.n_bounded` counts the step. A step after which ``state'state +
trace(P)`` exceeds :data:`DIVERGED` (1e200) or is not finite restores the prior instead,
before anything overflows, and counts in :attr:`~_Recursive.n_resets`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from gtawid.core import smalllinalg
from gtawid.defaults import DIRECTIONAL_FORGETTING, ESTIMATOR_KINDS, RLS_FORGETTING
from gtawid.errors import OnlineError

Bounds = Sequence["tuple[float | None, float | None] | None"] | None

KINDS: tuple[str, ...] = ESTIMATOR_KINDS
"""The estimator kinds :func:`make_estimator` knows."""


@runtime_checkable
class RecursiveEstimator(Protocol):
    """The one-step API every estimator offers.

    Attributes
    ----------
    theta : ndarray, shape (p,)
        The current estimate (within the bounds, if any).
    P : ndarray, shape (p, p)
        The current sigma-free covariance of the estimate.
    n_bounded, n_resets : int
        Steps where the covariance bound acted; divergences that restored the prior.
    """

    theta: np.ndarray
    P: np.ndarray
    n_bounded: int
    n_resets: int

    def update(self, phi: np.ndarray, y: float) -> np.ndarray:
        """Take one sample; return a copy of the new estimate (unchanged if NaN)."""

    def reset(self) -> None:
        """Go back to the prior."""

    def quadratic(self, phi: np.ndarray) -> float:
        """``phi' P phi``."""

    def variances(self) -> np.ndarray:
        """``diag(P)``."""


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


DIVERGED = 1e200
"""``state'state + trace(P)`` above this (or not finite) is a divergence: the prior is
restored before anything can overflow."""


def _max_variance(value: float | None) -> float | None:
    if value is None:
        return None
    v = float(value)
    if not v > 0.0:          # NaN too; inf is allowed (no bound)
        raise OnlineError(f"max_variance must be a number > 0 or None, got {value!r}")
    return v if math.isfinite(v) else None


def _forgetting(forgetting: float) -> float:
    try:
        mu = float(forgetting)
    except (TypeError, ValueError):
        raise OnlineError(f"forgetting must be a number in (0, 1], got {forgetting!r}") from None
    if not 0.0 < mu <= 1.0:
        raise OnlineError(f"forgetting must be in (0, 1], got {forgetting!r}")
    return mu


class _Recursive:
    """State and plumbing shared by the estimators: prior, bounds, NaN skipping, the
    covariance bound and the divergence reset.

    Attributes
    ----------
    state : ndarray, shape (p,)
        The unconstrained estimate the recursion carries (never projected).
    theta : ndarray, shape (p,)
        The reported estimate: ``state``, or its projection into the bounds.
    n_updates, n_bounded, n_resets : int
        Samples taken; steps where ``max_variance`` acted; divergences (prior restored).
    """

    def __init__(self, theta0, P0, bounds: Bounds = None,
                 max_variance: float | None = None) -> None:
        self._theta0, self._P0 = _prior(theta0, P0)
        self._box = _bounds(bounds, self._theta0.size)
        self._limits = [] if self._box is None else [       # the bounded coordinates
            (i, float(lo), float(hi)) for i, (lo, hi) in enumerate(zip(*self._box))
            if math.isfinite(lo) or math.isfinite(hi)]
        self.max_variance = _max_variance(max_variance)
        if self._limits:        # imported now, before a loop: never inside a sample
            smalllinalg.bvls_solver()
        self.reset()
        self.n_bounded = self.n_resets = 0

    @property
    def n_params(self) -> int:
        """The number of parameters p."""
        return self._theta0.size

    def reset(self) -> None:
        """Go back to the prior ``(theta0, P0)``; forget every sample (the counters of
        bound and divergence events are kept)."""
        self._restart()
        self.n_updates = 0

    def _restart(self) -> None:
        self.state = self._theta0.copy()
        self.P = self._P0.copy()
        self.theta = self._estimate()

    def _estimate(self) -> np.ndarray:
        """The reported estimate: the state projected into the box in the P^-1 metric."""
        x = self.state
        if not self._limits:
            return x.copy()
        v = x.tolist()                        # Python floats: the same comparisons, cheaper
        if all(lo <= v[i] <= hi for i, lo, hi in self._limits):
            return x.copy()
        low, high = self._box
        try:                                  # A'A = P^-1: min |A (t - state)|
            A = smalllinalg.inv(smalllinalg.cholesky(self.P))
        except np.linalg.LinAlgError:          # P singular: no metric, the nearest point
            return np.minimum(np.maximum(x, low), high)
        t = smalllinalg.bounded_lstsq(A, A @ x, low, high, tol=1e-12)  # lsq_linear's bvls
        return np.minimum(np.maximum(t, low), high)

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
        if not (type(phi) is np.ndarray and phi.dtype == np.float64 and phi.ndim == 1):
            phi = np.asarray(phi, dtype=float).reshape(-1)
        if phi.size != self.n_params:
            raise OnlineError(f"phi must have {self.n_params} elements, got {phi.size}")
        y = float(y)
        # ndarray.dot: the same BLAS products as @ (the same bits), about half numpy's
        # per-call cost on these few-element vectors (the step runs once per sample)
        if math.isfinite(y) and math.isfinite(phi.dot(phi)):   # NaN or inf anywhere: skip
            self._step(phi, y)
            trace = self._trace()
            state = self.state
            size = float(state.dot(state)) + trace
            if not size <= DIVERGED:           # huge, inf or NaN in the state or P
                self._restart()                # diverged: back to the prior, counted
                self.n_resets += 1
            elif (self.max_variance is not None and trace > self.max_variance
                  and self._bound_variance(self.max_variance)):
                self.n_bounded += 1
            self.theta = self._estimate()
            self.n_updates += 1
        return self.theta.copy()

    def _trace(self) -> float:
        """``trace(P)``: at least P's largest eigenvalue (the covariance bound looks
        closer only when it exceeds the bound); not finite if an element is not."""
        return float(np.trace(self.P))

    def quadratic(self, phi: np.ndarray) -> float:
        """``phi' P phi`` (the estimate's variance along ``phi``, sigma-free)."""
        return float(phi.dot(self.P.dot(phi)))

    def variances(self) -> np.ndarray:
        """``diag(P)``, shape (p,)."""
        return self.P.diagonal().copy()

    def _bound_variance(self, bound: float) -> bool:
        """Set the eigenvalues of P above ``bound`` to it; True if any was."""
        ev, V = np.linalg.eigh(self.P)
        if ev[-1] <= bound:
            return False
        self.P = (V * np.minimum(ev, bound)) @ V.T
        return True

    def _step(self, phi: np.ndarray, y: float) -> None:  # pragma: no cover - abstract
        raise NotImplementedError


class _SquareRoot(_Recursive):
    """Keeps a square-root factor ``S`` of the covariance, ``P = S S'`` (Potter's form).

    A rank-one change ``P (I - c w w') P`` with ``w = S' phi`` is applied as
    ``S <- S (I - a w w')`` with ``2a - a^2 w'w = c``, so ``P`` stays symmetric and
    positive semi-definite by construction, and a flat prior loses no precision.
    """

    def __init__(self, theta0, P0, forgetting: float, bounds: Bounds = None,
                 max_variance: float | None = None) -> None:
        self.forgetting = _forgetting(forgetting)
        super().__init__(theta0, P0, bounds, max_variance)

    def _step(self, phi: np.ndarray, y: float) -> None:
        S = self._S
        w = S.T.dot(phi)
        xi = float(w.dot(w))
        if not math.isfinite(xi):
            self.state = self.state * math.nan          # overflow: a divergence
            return
        Sw = S.dot(w)                         # = P phi
        self.state = self.state + Sw * ((y - float(phi.dot(self.state)))
                                        / self._denominator(xi))
        if xi > 0.0:
            self._S = S - self._root(xi) * (Sw[:, None] * w)
        self._after()

    def _trace(self) -> float:
        s = self._S.ravel()                       # trace(P) = |S|_F^2
        return float(s.dot(s))

    def quadratic(self, phi: np.ndarray) -> float:
        w = self._S.T.dot(phi)                    # O(p^2): P = S S' is never formed
        return float(w.dot(w))

    def variances(self) -> np.ndarray:
        return np.einsum("ij,ij->i", self._S, self._S)

    def _bound_variance(self, bound: float) -> bool:
        U, s, _ = np.linalg.svd(self._S)          # P = U diag(s^2) U'
        if s[0] * s[0] <= bound:
            return False
        self._S = U * np.minimum(s, math.sqrt(bound))
        return True

    def _denominator(self, xi: float) -> float:  # pragma: no cover - abstract
        raise NotImplementedError

    def _root(self, xi: float) -> float:  # pragma: no cover - abstract
        raise NotImplementedError

    def _after(self) -> None:
        """A change of ``S`` after the rank-one update (exponential forgetting)."""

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
        Per-parameter intervals the reported estimate is projected into, in the metric of
        ``P^-1`` (None: unbounded); the state stays unconstrained.
    max_variance : float > 0, optional
        The largest eigenvalue ``P`` may take (sigma-free; None: no bound).

    Examples
    --------
    >>> est = RLS([0.0, 0.0], 1e6, forgetting=1.0)
    >>> for x in range(5):
    ...     _ = est.update([1.0, x], 2.0 + 0.5 * x)
    >>> np.round(est.theta, 4).tolist()
    [2.0, 0.5]
    """

    def __init__(self, theta0, P0, forgetting: float = RLS_FORGETTING, bounds: Bounds = None,
                 max_variance: float | None = None) -> None:
        super().__init__(theta0, P0, forgetting, bounds, max_variance)

    def _denominator(self, xi: float) -> float:
        return self.forgetting + xi

    def _root(self, xi: float) -> float:  # P <- P - P phi phi' P / (mu + xi)
        return -math.expm1(0.5 * math.log(self.forgetting / (self.forgetting + xi))) / xi

    def _after(self) -> None:                 # ... then P <- P / mu
        if self.forgetting < 1.0:
            self._S = self._S * (1.0 / math.sqrt(self.forgetting))


class DirectionalRLS(_SquareRoot):
    """Recursive least squares with Kulhavy's directional forgetting.

    Parameters
    ----------
    theta0, P0, bounds, max_variance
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

    def __init__(self, theta0, P0, forgetting: float = DIRECTIONAL_FORGETTING,
                 bounds: Bounds = None,
                 max_variance: float | None = None) -> None:
        super().__init__(theta0, P0, forgetting, bounds, max_variance)

    def _denominator(self, xi: float) -> float:
        return 1.0 + xi

    def _root(self, xi: float) -> float:  # P <- P - eps / (mu (1 + xi)) P phi phi' P
        return -math.expm1(-0.5 * (math.log(self.forgetting) + math.log1p(xi))) / xi


class WindowLS(_Recursive):
    """Least squares on the last ``window`` samples (finite memory).

    Parameters
    ----------
    theta0, P0, bounds, max_variance
        As for :class:`RLS`; the prior regularises the estimate only until the window is
        full and its regressors have full rank.
    window : int >= p
        The number of most recent measured samples used.

    Examples
    --------
    >>> est = WindowLS([0.0, 0.0], 1e6, window=3)
    >>> for x, y in [(0, 9.0), (1, 1.0), (2, 2.0), (3, 3.0)]:
    ...     _ = est.update([1.0, x], y)
    >>> [round(float(x), 6) + 0.0 for x in est.theta]   # x = 1, 2, 3 -> y = x
    [0.0, 1.0]
    """

    def __init__(self, theta0, P0, window: int, bounds: Bounds = None,
                 max_variance: float | None = None) -> None:
        p = np.asarray(theta0).size
        if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < p:
            raise OnlineError(f"window must be an int >= {p} (the number of parameters), "
                              f"got {window!r}")
        self.window = int(window)
        super().__init__(theta0, P0, bounds, max_variance)

    def _restart(self) -> None:
        super()._restart()
        p = self.n_params
        self._X, self._y = np.zeros((self.window, p)), np.zeros(self.window)
        self._filled = 0
        self._info0 = np.linalg.inv(self._P0)

    def _step(self, phi: np.ndarray, y: float) -> None:
        # a ring buffer of the last N samples; the sums are formed afresh every step (no
        # downdating, so a large sample leaving the window cancels nothing)
        slot = self.n_updates % self.window
        self._X[slot], self._y[slot] = phi, y
        self._filled = min(self._filled + 1, self.window)
        X, Y = self._X[:self._filled], self._y[:self._filled]
        info, rhs = X.T.dot(X), X.T.dot(Y)
        # the eigenvalues only once the window is full (before, the prior joins anyway)
        if self._filled < self.window or (
                (ev := smalllinalg.eigvalsh(info))[0] <= 1e-10 * max(ev[-1], 1e-300)):
            info = info + self._info0
            rhs = rhs + self._info0.dot(self._theta0)
        P = smalllinalg.inv(info)
        self.P = 0.5 * (P + P.T)
        self.state = self.P.dot(rhs)


def make_estimator(kind: str, theta0, P0, *, forgetting: float | None = None,
                   window: int | None = None, bounds: Bounds = None,
                   max_variance: float | None = None) -> RecursiveEstimator:
    """Build an estimator by name.

    Parameters
    ----------
    kind : {"rls", "directional", "window"}
        :class:`RLS`, :class:`DirectionalRLS` or :class:`WindowLS`.
    theta0, P0, bounds, max_variance
        The prior, the optional per-parameter bounds and covariance bound.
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
        return RLS(theta0, P0, RLS_FORGETTING if forgetting is None else forgetting,
                   bounds, max_variance)
    if kind == "directional":
        return DirectionalRLS(theta0, P0, DIRECTIONAL_FORGETTING if forgetting is None
                              else forgetting, bounds, max_variance)
    if kind == "window":
        if window is None:
            raise OnlineError("window must be given for the window estimator")
        return WindowLS(theta0, P0, window, bounds, max_variance)
    raise OnlineError(f"estimator must be one of {', '.join(KINDS)}; got {kind!r}")
