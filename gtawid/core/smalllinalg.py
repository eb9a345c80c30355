"""Dense linear algebra on tiny float64 matrices at numpy's own per-call cost floor.

The controllers and the on-line estimators solve 2x2 .. 8x8 systems once or more per
sample; there ``np.linalg``'s argument handling (``_makearray``, ``_commonType``, the
dtype casts) costs several times the LAPACK call itself. These functions call the same
LAPACK kernels of numpy (``numpy.linalg._umath_linalg``, the gufuncs ``np.linalg`` calls)
under the same error state, so they return the very same bits and raise the same
:class:`numpy.linalg.LinAlgError`; they only skip the checks that hold by construction
for a 2-D float64 argument. Any other argument (another dtype, a stack, an empty side)
goes to ``np.linalg`` itself. ``tests/test_core_smalllinalg.py`` checks every function
against ``np.linalg`` to the bit.
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.linalg import LinAlgError

try:                                  # numpy's LAPACK gufuncs (numpy >= 2.0)
    from numpy.linalg import _umath_linalg as _ul
except ImportError:  # pragma: no cover - an older or a newer layout: np.linalg itself
    _ul = None

_F64 = np.dtype(np.float64)
_EPS = float(np.finfo(np.float64).eps)


def _singular(err, flag):
    raise LinAlgError("Singular matrix")


def _not_positive_definite(err, flag):
    raise LinAlgError("Matrix is not positive definite")


def _lstsq_failed(err, flag):
    raise LinAlgError("SVD did not converge in Linear Least Squares")


def _eig_failed(err, flag):
    raise LinAlgError("Eigenvalues did not converge")


def _kernel(gufunc: str, error, signature: str):
    """numpy's gufunc ``gufunc`` under the error state ``np.linalg`` calls it in (raise
    ``error`` where LAPACK fails; the decorator form of ``np.errstate``: no context
    object per call); None without numpy's gufuncs."""
    if _ul is None:  # pragma: no cover
        return None
    kernel = getattr(_ul, gufunc)

    @np.errstate(call=error, invalid="call", over="ignore", divide="ignore", under="ignore")
    def run(*args):
        return kernel(*args, signature=signature)

    return run


def _square(a: np.ndarray) -> bool:
    return (type(a) is np.ndarray and a.dtype == _F64 and a.ndim == 2
            and a.shape[0] == a.shape[1] and a.shape[0] > 0)


_solve1 = _kernel("solve1", _singular, "dd->d")
_eigvals = _kernel("eigvals", _eig_failed, "d->D")
_lstsq = _kernel("lstsq", _lstsq_failed, "ddd->ddid")


def solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.linalg.solve(a, b)`` for a square ``a`` and a vector ``b`` (float64)."""
    if _ul is None or not (_square(a) and type(b) is np.ndarray and b.dtype == _F64
                           and b.ndim == 1 and b.shape[0] == a.shape[0]):
        return np.linalg.solve(a, b)
    return _solve1(a, b)


def _unary(gufunc: str, numpy_function, error, doc: str):
    """``numpy_function`` (``np.linalg``'s) by its gufunc ``gufunc`` of signature
    ``d->d`` for a square float64 argument."""
    kernel = _kernel(gufunc, error, "d->d")

    def function(a: np.ndarray) -> np.ndarray:
        if kernel is None or not _square(a):
            return numpy_function(a)
        return kernel(a)

    function.__name__ = function.__qualname__ = numpy_function.__name__
    function.__doc__ = doc
    return function


inv = _unary("inv", np.linalg.inv, _singular,
             """``np.linalg.inv(a)`` for a square float64 ``a``.""")
cholesky = _unary("cholesky_lo", np.linalg.cholesky, _not_positive_definite,
                  """``np.linalg.cholesky(a)`` (the lower factor) for a square float64 ``a``.""")
eigvalsh = _unary("eigvalsh_lo", np.linalg.eigvalsh, _eig_failed,
                  """``np.linalg.eigvalsh(a)`` (the lower triangle) for a square float64 ``a``.""")


def eigvals(a: np.ndarray) -> np.ndarray:
    """``np.linalg.eigvals(a)`` for a square float64 ``a``: real when every imaginary
    part is 0, else complex."""
    if _ul is None or not _square(a):
        return np.linalg.eigvals(a)
    if not np.isfinite(a).all():
        raise LinAlgError("Array must not contain infs or NaNs")
    w = _eigvals(a)
    return w.real.copy() if (w.imag == 0).all() else w


def lstsq(a: np.ndarray, b: np.ndarray, rcond: float | None = None) -> np.ndarray:
    """The solution ``x`` of ``np.linalg.lstsq(a, b, rcond=rcond)`` for a float64 matrix
    ``a`` (m, n) and a float64 ``b`` (m,) or (m, k), m, n, k >= 1."""
    if _ul is None or not (type(a) is np.ndarray and type(b) is np.ndarray
                           and a.dtype == _F64 and b.dtype == _F64 and a.ndim == 2
                           and b.ndim in (1, 2) and a.shape[0] == b.shape[0]
                           and min(a.shape) > 0 and b.size > 0):
        return np.linalg.lstsq(a, b, rcond=rcond)[0]
    m, n = a.shape
    if rcond is None:
        rcond = _EPS * max(n, m)
    if b.ndim == 2:
        return _lstsq(a, b, rcond)[0]
    return _lstsq(a, b[:, None], rcond)[0][:, 0]


def bounded_lstsq(a: np.ndarray, b: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                  tol: float) -> np.ndarray:
    """The solution ``x`` of ``scipy.optimize.lsq_linear(a, b, bounds=(lower, upper),
    method="bvls", tol=tol)`` for a float64 matrix ``a``, float64 vectors ``b``,
    ``lower < upper`` (of ``a``'s columns), without its argument checks: the same
    unconstrained start (``lstsq``, ``rcond=-1``) and the same BVLS iterations."""
    bvls = bvls_solver()
    if bvls is None:  # pragma: no cover - another scipy layout: lsq_linear itself
        from scipy.optimize import lsq_linear
        return lsq_linear(a, b, bounds=(lower, upper), method="bvls", tol=tol).x
    x = lstsq(a, b, rcond=-1)
    if np.all((x >= lower) & (x <= upper)):
        return x
    return bvls(a, b, x, lower, upper, tol, None, 0).x


@functools.cache
def bvls_solver():
    """scipy's BVLS iterations, the function ``lsq_linear(method="bvls")`` calls (None
    if scipy moved it). Its import imports ``scipy.optimize``: a caller with a
    per-sample loop calls this once before it (never inside a sample)."""
    try:
        from scipy.optimize._lsq.bvls import bvls
    except ImportError:  # pragma: no cover
        return None
    return bvls
