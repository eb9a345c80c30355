"""The per-sample shortcuts of the controllers and the estimators give numpy's bits.

:mod:`gtawid.core.smalllinalg` calls numpy's LAPACK gufuncs without ``np.linalg``'s
argument handling; the oracle is ``np.linalg`` itself, compared to the bit (and the same
error on a singular matrix), on well- and ill-conditioned, rank-deficient and non-square
cases of the sizes the controllers use.
"""

import numpy as np
import pytest

from gtawid.core import smalllinalg


def _cases():
    rng = np.random.default_rng(20261224)
    for n in (1, 2, 3, 4, 6):
        a = rng.normal(size=(n, n))
        yield a
        yield a @ a.T + 1e-12 * np.eye(n)          # symmetric, nearly singular
        yield a.T.copy()                            # not C-contiguous after .T: a copy
        yield np.asfortranarray(a)


def _same(x, y):
    x, y = np.asarray(x), np.asarray(y)
    assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes()


@pytest.mark.parametrize("a", list(_cases()))
def test_square_functions_give_numpys_bits(a):
    b = np.arange(1.0, a.shape[0] + 1)
    _same(smalllinalg.solve(a, b), np.linalg.solve(a, b))
    _same(smalllinalg.inv(a), np.linalg.inv(a))
    _same(smalllinalg.eigvalsh(a), np.linalg.eigvalsh(a))
    _same(smalllinalg.eigvals(a), np.linalg.eigvals(a))
    spd = a @ a.T + np.eye(a.shape[0])
    _same(smalllinalg.cholesky(spd), np.linalg.cholesky(spd))


def test_eigvals_of_a_rotation_are_complex_as_numpys():
    r = np.array([[0.0, -1.0], [1.0, 0.0]])
    _same(smalllinalg.eigvals(r), np.linalg.eigvals(r))
    assert np.iscomplexobj(smalllinalg.eigvals(r))


@pytest.mark.parametrize("shape", [(20, 2), (7, 3), (2, 5), (9, 1)])
def test_lstsq_gives_numpys_solution(shape):
    rng = np.random.default_rng(shape[0] * 10 + shape[1])
    a = rng.normal(size=shape)
    a[:, -1] = a[:, 0] if shape[1] > 1 else a[:, -1]     # rank-deficient where it can be
    b = rng.normal(size=(shape[0], 3))
    _same(smalllinalg.lstsq(a, b), np.linalg.lstsq(a, b, rcond=None)[0])
    _same(smalllinalg.lstsq(a, b[:, :0]), np.linalg.lstsq(a, b[:, :0], rcond=None)[0])


def test_singular_and_non_finite_raise_numpys_error():
    z = np.zeros((2, 2))
    for f in (lambda: smalllinalg.solve(z, np.ones(2)), lambda: smalllinalg.inv(z)):
        with pytest.raises(np.linalg.LinAlgError, match="Singular matrix"):
            f()
    with pytest.raises(np.linalg.LinAlgError, match="not positive definite"):
        smalllinalg.cholesky(-np.eye(2))
    with pytest.raises(np.linalg.LinAlgError):
        smalllinalg.eigvals(np.array([[np.nan, 0.0], [0.0, 1.0]]))


def test_other_arguments_go_to_numpy():
    a = [[2.0, 1.0], [1.0, 3.0]]                      # a list, an int vector
    _same(smalllinalg.solve(np.asarray(a), np.array([1, 2])),
          np.linalg.solve(a, [1, 2]))
    _same(smalllinalg.inv(np.asarray(a, np.float32)), np.linalg.inv(np.asarray(a, np.float32)))


@pytest.mark.parametrize("seed", range(6))
def test_bounded_lstsq_gives_lsq_linears_bits(seed):
    from scipy.optimize import lsq_linear
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(12, 4))
    b = rng.normal(size=12) * 3
    lo, hi = -np.full(4, 0.2 + 0.3 * (seed % 3)), np.full(4, 0.5)   # seed 2, 5: roomier
    want = lsq_linear(a, b, bounds=(lo, hi), method="bvls", tol=1e-12).x
    _same(smalllinalg.bounded_lstsq(a, b, lo, hi, tol=1e-12), want)
    wide = np.full(4, 1e9)                                             # the free optimum
    _same(smalllinalg.bounded_lstsq(a, b, -wide, wide, tol=1e-12),
          lsq_linear(a, b, bounds=(-wide, wide), method="bvls", tol=1e-12).x)
    _same(smalllinalg.lstsq(a, b), np.linalg.lstsq(a, b, rcond=None)[0])
