"""Kernel-regularized FIR estimation: TC, DC and stable-spline priors, shifted by a delay.

Every input channel ``c`` gets the taps ``d_c+1 .. L`` (``L`` the grid's longest lag,
``d_c`` a delay of the grid) with a Gaussian prior ``theta_c ~ N(0, c_c K_c)`` and unit
indices ``i, j = 1 .. L - d_c`` counted from the delay::

    tc  K(i, j) = lambda^max(i, j)
    dc  K(i, j) = lambda^((i+j)/2) rho^|i-j|
    ss  K(i, j) = lambda^(i+j+max(i, j)) / 2 - lambda^(3 max(i, j)) / 6   (stable spline)

With the intercepts partialled out (:func:`gtawid.ident.search.centred`: a flat prior on
them) and ``Y = Phi theta + e``, ``e ~ N(0, sigma^2 I)``, the marginal likelihood is that of
``Y ~ N(0, S)``, ``S = Phi P Phi' + sigma^2 I`` with ``P`` block diagonal over channels. It
is evaluated on the ``p x p`` Gram matrix ``G = Phi'Phi``, ``b = Phi'Y`` (no ``n x n``
matrix, and ``P`` is never inverted)::

    A = sigma^2 I + G P                       (p x p)
    Y'S^-1 Y   = (Y'Y - b' P A^-1 b) / sigma^2
    log det S  = (n - p) log sigma^2 + log det A
    posterior mean        theta = P A^-1 b = M^-1 Phi'Y,   M = Phi'Phi + sigma^2 P^-1
    posterior covariance  sigma^2 P A^-1 = sigma^2 M^-1

(the push-through identity ``(sigma^2 I + Phi P Phi')^-1 = (I - Phi P A^-1 Phi')/sigma^2``).
``A`` is never formed: with a factor ``F F' = P`` (:func:`kernel_factor`), ``det A = det W``
and ``P A^-1 = F W^-1 F'`` for the symmetric ``W = sigma^2 I + F' G F`` (eigenvalues
``>= sigma^2`` however ill-conditioned ``P`` is), and one Cholesky factorisation of ``W``
gives both (:func:`_factorise`).
The hyperparameters ``c_c, lambda_c (, rho_c)`` minimise the negative log marginal likelihood
with ``sigma^2`` profiled out (``sigma^2 = Y'(Phi P~ Phi' + I)^-1 Y / n`` for ``P = sigma^2
P~``), by BFGS with the analytic gradient (:func:`_profiled`) on log scale, logit lambda
(and artanh rho), clipped to :data:`BOUNDS`, from the starts :data:`LAMBDA_STARTS`
(scipy.optimize), stopped also when an iteration gains no more than :data:`FTOL`.
The delays are chosen by marginal likelihood over the grid's delays, one channel at a time,
starting from the given delays (the structure search's), at most
:data:`ROUNDS` times round: every delay of a channel is scored at the current
hyperparameters, then the hyperparameters are fitted again at the delays chosen. For tc,
every delay's ``T'GT`` comes from one set of running sums of the whole Gram matrix
(:func:`_tc_prefix`, :func:`_tc_gram`: no submatrix copied and summed again per trial).

Where it is unsuitable: the kernels decay from the first tap after the delay, so an impulse
response that rises before it decays (the depression-current channels) or a single tap (the
arc-length channels) is shrunk toward the wrong shape; the benchmark
(:mod:`gtawid.studies.intervals`) measures the cost.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from gtawid import defaults
from gtawid.core.model import ESTIMATORS, KERNELS  # noqa: F401 (ESTIMATORS: re-exported)
from gtawid.core.regressors import LaggedData
from gtawid.errors import SearchError
from gtawid.ident.fit import OutputFit, offset_design, output_model, target
from gtawid.ident.search import Grid, trim, centred

LAMBDA_STARTS = (0.5, 0.8, 0.95)
"""Starting decay rates of the multi-start hyperparameter search."""
ROUNDS = 2
"""Rounds of the coordinate delay search."""
BOUNDS = [(-40.0, 40.0), (-7.0, 7.0), (-3.0, 3.0)]
"""Of log scale, logit lambda (lambda in 0.001 .. 0.999) and artanh rho, per channel."""
FTOL = 2.220446049250313e-09
"""A BFGS run also stops after an iteration that lowers the NLL by at most
``FTOL * max(|f_k|, |f_k+1|, 1)`` (L-BFGS-B's default ``ftol`` and test): at a bound or in a
flat direction the gradient test (``gtol``) can fail in rounding noise, and the line search
then re-evaluates the same optimum (43 of 85 evaluations of one CD player output, one
thread)."""


def kernel_matrix(kind: str, n: int, lam: float, rho: float = 0.0) -> np.ndarray:
    """The unit-scale kernel ``K`` (n x n) of ``kind`` (module docstring).

    Examples
    --------
    >>> kernel_matrix("tc", 3, 0.5).tolist()
    [[0.5, 0.25, 0.125], [0.25, 0.25, 0.125], [0.125, 0.125, 0.125]]
    """
    if kind not in KERNELS:
        raise SearchError(f"kernel must be one of {', '.join(KERNELS)}, got {kind!r}")
    mx, sm, df = _index_grids(n)
    if kind == "tc":
        return _powers(lam, n)[mx]
    if kind == "dc":
        return _powers(np.sqrt(lam), 2 * n)[sm] * _powers(rho, n)[df]
    pw = _powers(lam, 3 * n)
    return pw[sm + mx] / 2 - pw[3 * mx] / 6


def _powers(x: float, n: int) -> np.ndarray:
    """``x^k`` for ``k = 0 .. n`` (the kernels' entries are integer powers, looked up)."""
    return x ** np.arange(n + 1, dtype=float)


def kernel_derivatives(kind: str, n: int, lam: float, rho: float = 0.0) -> list[np.ndarray]:
    """``dK/d logit(lambda)`` (and ``dK/d artanh(rho)`` for dc) of :func:`kernel_matrix`."""
    mx, sm, df = _index_grids(n)
    if kind == "tc":
        k = np.arange(n + 1, dtype=float)
        return [(k * _powers(lam, n) * (1 - lam))[mx]]
    if kind == "dc":
        half = _powers(np.sqrt(lam), 2 * n)[sm]
        k = np.arange(n + 1, dtype=float)
        drho = (k * _powers(rho, n + 1)[np.maximum(k.astype(int) - 1, 0)])[df] * (1 - rho ** 2)
        return [sm / 2 * (1 - lam) * half * _powers(rho, n)[df], half * drho]
    k = np.arange(3 * n + 1, dtype=float)
    pw = k * _powers(lam, 3 * n)
    return [(1 - lam) * (pw[sm + mx] / 2 - pw[3 * mx] / 6)]


@functools.lru_cache(maxsize=256)
def _index_grids(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``max(i, j)``, ``i + j`` and ``|i - j|`` for ``i, j = 1..n`` (read-only)."""
    i = np.arange(1, n + 1)
    out = (np.maximum(i[:, None], i[None, :]), i[:, None] + i[None, :],
           np.abs(i[:, None] - i[None, :]))
    for a in out:
        a.setflags(write=False)
    return out


def kernel_factor(kind: str, n: int, lam: float, rho: float = 0.0) -> np.ndarray:
    """A factor ``F`` (n x n) with ``F F' = K`` of :func:`kernel_matrix`.

    tc: ``theta_i = sum_{k >= i} w_k`` with independent ``w_k`` of variance
    ``lambda^k (1 - lambda)`` (``lambda^n`` for the last), so ``F`` is the upper triangle of
    ones times their standard deviations; dc: ``diag(lambda^(i/2)) R`` with ``R`` the
    Cholesky factor of the AR(1) correlation ``rho^|i-j|`` (``R[i, j] = rho^(i-j)``, times
    ``sqrt(1 - rho^2)`` after the first column); ss: the pivoted Cholesky factorisation
    (:func:`_psd_factor`). Exact where ``K`` underflows (a zero column then).
    """
    if kind == "tc":
        i = np.arange(1, n + 1, dtype=float)
        var = lam ** i * (1 - lam)
        var[-1] = lam ** n
        return np.triu(np.ones((n, n))) * np.sqrt(var)
    if kind == "dc":
        _, sm, df = _index_grids(n)
        low = np.tril(np.power(rho, np.tril(df)))
        low[:, 1:] *= np.sqrt(1 - rho ** 2)
        return lam ** (np.arange(1, n + 1) / 2)[:, None] * low
    return _psd_factor(kernel_matrix(kind, n, lam, rho))


def _psd_factor(prior: np.ndarray) -> np.ndarray:
    """``F`` (square) with ``F F' = prior`` for a symmetric positive semidefinite
    ``prior``: the Cholesky factorisation with pivoting (LAPACK ``pstrf``), which stops at
    the numerical rank and is accurate entry by entry relative to ``sqrt(P_ii P_jj)``
    (the kernels' tails are many orders below their heads)."""
    from scipy.linalg.lapack import dpstrf

    n = prior.shape[0]
    u, piv, rank, info = dpstrf(np.array((prior + prior.T) / 2, order="F"),
                               tol=np.finfo(float).tiny)
    if info < 0:
        raise SearchError("the prior covariance is not a finite symmetric matrix")
    out = np.zeros((n, n))
    out[piv - 1, :rank] = np.triu(u)[:rank].T
    return out


Blocks = list
"""A block-diagonal factor: ``[(slice, F_c), ...]`` over consecutive channels, ``F_c`` a
matrix or, for the tc kernel, the vector ``c`` of ``F_c = T diag(c)`` (``T`` the upper
triangle of ones, :func:`kernel_factor`), applied by cumulative sums in O(p^2)."""


def _whole(prior: np.ndarray) -> Blocks:
    """A dense prior's factor as one block."""
    return [(slice(0, prior.shape[0]), _psd_factor(prior))]


def _block_factor(kind: str, sizes: Sequence[int], hyper: Sequence[tuple]) -> Blocks:
    """The factor of the block-diagonal prior of ``sizes`` channels (block ``s`` x
    :func:`kernel_matrix`), block by block (:func:`kernel_factor`)."""
    out, at = [], 0
    for m, (s, lam, rho) in zip(sizes, hyper):
        if kind == "tc":
            var = lam ** np.arange(1, m + 1, dtype=float) * (1 - lam)
            var[-1] = lam ** m
            out.append((slice(at, at + m), np.sqrt(s * var)))
        else:
            out.append((slice(at, at + m), np.sqrt(s) * kernel_factor(kind, m, lam, rho)))
        at += m
    return out


def _times(blocks: Blocks, x: np.ndarray, transpose: bool = False) -> np.ndarray:
    """``F x`` (or ``F' x``) for the leading axis of ``x``."""
    out = np.empty_like(x)
    for blk, f in blocks:
        if f.ndim == 2:
            out[blk] = (f.T if transpose else f) @ x[blk]
        elif transpose:                                    # diag(c) T' x
            out[blk] = (f if x.ndim == 1 else f[:, None]) * np.cumsum(x[blk], axis=0)
        else:                                              # T diag(c) x
            y = (f if x.ndim == 1 else f[:, None]) * x[blk]
            out[blk] = np.cumsum(y[::-1], axis=0)[::-1]
    return out


def neg_log_marginal(gram: np.ndarray, b: np.ndarray, yy: float, n: int, prior: np.ndarray,
                     sigma2: float | None = None) -> tuple[float, float]:
    """``1/2 Y'S^-1 Y + 1/2 log det S + n/2 log 2 pi`` from the Gram matrix, and sigma^2.

    Parameters
    ----------
    gram, b, yy : ndarray, ndarray, float
        ``Phi'Phi``, ``Phi'Y`` and ``Y'Y``.
    n : int
        Rows of ``Phi``.
    prior : ndarray (p, p)
        ``P``; with ``sigma2=None`` it is ``P / sigma^2`` and sigma^2 is profiled out.
    sigma2 : float, optional
        The noise variance (output units squared).

    Returns
    -------
    (float, float)
        The negative log marginal likelihood and the sigma^2 it used.
    """
    return _marginal(gram, b, yy, n, _whole(prior), sigma2)[:2]


@dataclass(frozen=True)
class _Solve:
    """One factorisation: ``F`` (``F F' = P``), ``GF = G F``, the upper Cholesky factor
    ``R`` of ``W = s2 I + F' G F``, ``log det W``, the posterior mean ``theta = F W^-1 F'b``
    and ``v = A^-1 b = (b - G theta) / s2``."""

    factor: Blocks
    gf: np.ndarray
    chol: np.ndarray
    logdet: float
    theta: np.ndarray
    v: np.ndarray


def _tc_products(gram: np.ndarray, b: np.ndarray, sizes: Sequence[int]
                 ) -> tuple[np.ndarray, np.ndarray]:
    """``T'GT`` and ``T'b`` for tc blocks of ``sizes``: with them ``F'GF = c c' * T'GT``
    and ``F'b = c * T'b`` for every ``c``, so the hyperparameter search forms them once."""
    ones, at = [], 0
    for m in sizes:
        ones.append((slice(at, at + m), np.ones(m)))
        at += m
    return _times(ones, _times(ones, gram, True).T, True), _times(ones, b, True)


def _factorise(gram: np.ndarray, b: np.ndarray, factor: Blocks, s2: float,
               pre: tuple | None = None) -> _Solve | None:
    """One Cholesky factorisation of the symmetric ``W = s2 I + F' G F`` (eigenvalues
    ``>= s2``, however ill-conditioned ``P = F F'`` is) gives both the determinant
    (``det A = det W`` for ``A = s2 I + G P``, Sylvester) and the solve
    (``P A^-1 = F W^-1 F'``, push-through); no inverse is formed. None if not finite.
    ``pre``: :func:`_tc_products` of a tc factor (then ``GF`` is not formed: None);
    ``gram`` None with it: ``v`` is not formed either (None; the delay search's score)."""
    from scipy.linalg import LinAlgError, cho_factor, cho_solve

    if pre is None:
        gf = _times(factor, gram, transpose=True).T       # G F = (F'G)', G symmetric
        w = _times(factor, gf, transpose=True)
    else:
        c = np.concatenate([f for _, f in factor])
        gf, w = None, c[:, None] * pre[0] * c[None, :]
    w[np.diag_indices(w.shape[0])] += s2
    try:
        chol = cho_factor(w, lower=False, check_finite=True)[0]
    except (LinAlgError, ValueError):
        return None
    theta = _times(factor, cho_solve((chol, False), _times(factor, b, True),
                                     check_finite=False))
    logdet = 2.0 * float(np.sum(np.log(np.diag(chol))))
    return _Solve(factor, gf, chol, logdet, theta,
                  None if gram is None else (b - gram @ theta) / s2)


def _tc_prefix(gram: np.ndarray, n_inputs: int, max_lag: int) -> np.ndarray:
    """The running sums that give ``T'GT`` of the tc blocks of any delays
    (:func:`_tc_gram`): of the Gram matrix of the lags ``1 .. max_lag`` of every channel,
    over each pair of channel blocks in both directions, ``q[c, i, c', j] = sum_{i' < i,
    j' < j} G[(c, i'), (c', j')]`` (a leading 0 in each)."""
    L = max_lag
    q = np.zeros((n_inputs, L + 1, n_inputs, L + 1))
    q[:, 1:, :, 1:] = np.cumsum(np.cumsum(gram.reshape(n_inputs, L, n_inputs, L), axis=1),
                                axis=3)
    return q


def _tc_gram(q: np.ndarray, delays: Sequence[int], max_lag: int) -> np.ndarray:
    """``T'GT`` (:func:`_tc_products`' first) of the tc blocks of ``delays`` from the
    running sums ``q`` (:func:`_tc_prefix`) of the whole Gram matrix: the block ``(c,
    c')`` is ``q[d+1:, d'+1:] - q[d, d'+1:] - q[d+1:, d'] + q[d, d']`` (the Gram matrix
    from the delays on, summed from the delay), so that the delay search copies and sums
    no submatrix per trial."""
    sizes = [max_lag - d for d in delays]
    at = np.cumsum([0] + sizes)
    out = np.empty((at[-1], at[-1]))
    for i, di in enumerate(delays):
        for j, dj in enumerate(delays):
            out[at[i]:at[i + 1], at[j]:at[j + 1]] = (
                q[i, di + 1:, j, dj + 1:] - q[i, di, j, dj + 1:][None, :]
                - q[i, di + 1:, j, dj][:, None] + q[i, di, j, dj])
    return out


def _marginal(gram: np.ndarray, b: np.ndarray, yy: float, n: int, factor: Blocks,
              sigma2: float | None, pre: tuple | None = None) -> tuple:
    """:func:`neg_log_marginal` for ``P = F F'`` (``factor``), with its :class:`_Solve`
    and ``q = Y'Y - b' P A^-1 b`` (None, None when not finite); ``gram`` may be None
    with ``pre`` (:func:`_factorise`)."""
    p = b.shape[0]
    s2 = 1.0 if sigma2 is None else float(sigma2)
    sol = _factorise(gram, b, factor, s2, pre)
    q = np.nan if sol is None else yy - float(b @ sol.theta)
    if sol is None or not (np.isfinite(sol.logdet) and np.isfinite(q)) or q <= 0:
        return np.inf, s2, None, None
    if sigma2 is None:                        # profile: S = s2 (Phi P~ Phi' + I)
        s2 = q / n
        nll = 0.5 * (n * np.log(s2) + sol.logdet + n + n * np.log(2 * np.pi))
    else:
        nll = 0.5 * (q / s2 + (n - p) * np.log(s2) + sol.logdet + n * np.log(2 * np.pi))
    return float(nll), s2, sol, q


def posterior_mean_cov(gram: np.ndarray, b: np.ndarray, prior: np.ndarray, sigma2: float
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Posterior mean and covariance of the taps.

    With ``prior`` ``P~ = P / sigma^2 = F F'`` and ``W = I + F' G F = R'R``: the mean is
    ``F W^-1 F'b`` and the covariance ``sigma^2 F W^-1 F' = sigma^2 M^-1``,
    ``M = G + sigma^2 P^-1`` (formed as ``(F R^-1)(F R^-1)'``, symmetric). ``P`` is never
    inverted.
    """
    return _posterior(_factorise(gram, b, _whole(prior), 1.0), sigma2)


def _posterior(sol: _Solve | None, sigma2: float) -> tuple[np.ndarray, np.ndarray]:
    """Mean and covariance of :func:`posterior_mean_cov` from its factorisation."""
    from scipy.linalg import solve_triangular

    if sol is None:
        raise SearchError("the posterior's system is not positive definite")
    p = sol.chol.shape[0]
    half = solve_triangular(sol.chol, _times(sol.factor, np.eye(p), True), trans="T",
                            check_finite=False)
    return sol.theta, sigma2 * (half.T @ half)


def _unpack(kind: str, z: np.ndarray) -> list[tuple[float, float, float]]:
    """Per channel (scale, lambda, rho) from unconstrained parameters."""
    k = 3 if kind == "dc" else 2
    out = []
    for c in range(len(z) // k):
        s, lam = np.exp(z[k * c]), 1 / (1 + np.exp(-z[k * c + 1]))
        out.append((float(s), float(lam), float(np.tanh(z[k * c + 2])) if k == 3 else 0.0))
    return out


@dataclass(frozen=True, eq=False)
class KernelFit:
    """A kernel-regularized FIR fit of one output.

    Attributes
    ----------
    output : str
    inputs : tuple of str
    kernel : str
        ``tc``, ``dc`` or ``ss``.
    delays : dict of str to int
        The delay of each channel; its taps are lags ``d+1 .. max_lag``.
    max_lag : int
        The longest lag fitted (samples).
    hyperparameters : dict of str to dict
        Per channel ``{"scale", "lambda"(, "rho")}``; scale in (output unit per input
        unit) squared.
    sigma : float
        Noise standard deviation (ML, output units).
    params : ndarray
        Posterior mean of the taps, channel after channel.
    cov_params_ : ndarray
        Posterior covariance ``sigma^2 M^-1``.
    nll : float
        Negative log marginal likelihood at the optimum.
    n_samples : int
    """

    output: str
    inputs: tuple[str, ...]
    kernel: str
    delays: dict[str, int]
    max_lag: int
    hyperparameters: dict[str, dict[str, float]]
    sigma: float
    params: np.ndarray
    cov_params_: np.ndarray
    nll: float
    n_samples: int

    def cov_params(self) -> np.ndarray:
        return self.cov_params_

    @property
    def bse(self) -> np.ndarray:
        return np.sqrt(np.diag(self.cov_params_))

    def gain_selector(self) -> np.ndarray:
        """(n_inputs, p): rows sum each channel's taps."""
        s, at = np.zeros((len(self.inputs), self.params.size)), 0
        for c, name in enumerate(self.inputs):
            m = self.max_lag - self.delays[name]
            s[c, at:at + m] = 1.0
            at += m
        return s

    @property
    def static_gain(self) -> np.ndarray:
        """Posterior mean of each channel's gain (output unit per input unit)."""
        return self.gain_selector() @ self.params

    @property
    def static_gain_se(self) -> np.ndarray:
        """Posterior standard deviation of each gain, ``sqrt(sigma^2 a' M^-1 a)``."""
        a = self.gain_selector()
        return np.sqrt(np.clip(np.einsum("ip,pq,iq->i", a, self.cov_params_, a), 0, None))


def posterior_gains(kf: KernelFit, level: float = defaults.GAIN_LEVEL):
    """The :class:`gtawid.ident.average.OutputGains` of the gains' posterior,
    ``a'theta +- z sqrt(sigma^2 a' M^-1 a)`` (method ``posterior``)."""
    from gtawid.ident.average import OutputGains

    a = kf.gain_selector()
    return OutputGains(kf.output, kf.inputs, "posterior", kf.static_gain,
                       a @ kf.cov_params() @ a.T, level,
                       {"kernel": kf.kernel, "delays": dict(kf.delays), "sigma": kf.sigma})


def _gram(data: LaggedData, offsets: str, base: Mapping[str, float] | None):
    x, y = centred(data, offsets, base)
    return x.T @ x, x.T @ y, float(y @ y)


def _index(delays: Sequence[int], max_lag: int) -> np.ndarray:
    return np.concatenate([c * max_lag + np.arange(d, max_lag) for c, d in enumerate(delays)])


def _profiled(kind: str, z: np.ndarray, g: np.ndarray, b: np.ndarray, yy: float, n: int,
              sizes: Sequence[int], pre: tuple | None = None) -> tuple[float, np.ndarray]:
    """The profiled negative log marginal likelihood and its gradient in ``z``.

    With ``A = I + G P~``, ``v = A^-1 b`` and ``q = Y'Y - b' P~ v``:
    ``d NLL = -(n/2) v' dP~ v / q + 1/2 tr(A^-1 G dP~)``, where the diagonal blocks of
    ``A^-1 G = G - (GF) W^-1 (GF)'`` come from one triangular solve with the Cholesky
    factor of ``W`` (:func:`_factorise`). For tc, with ``F = T diag(c)`` and
    ``dF = F diag(d log c)``: ``d log det W = 2 sum_i (1 - (W^-1)_ii) d log c_i`` and
    ``v' dP~ v = 2 sum_i (c_i (T'v)_i)^2 d log c_i`` (:func:`_tc_gradient`), which needs
    only the diagonal of ``W^-1``.
    """
    from scipy.linalg import solve_triangular

    hyper = _unpack(kind, z)
    nll, _, sol, q = _marginal(g, b, yy, n, _block_factor(kind, sizes, hyper), None,
                               pre if kind == "tc" else None)
    if sol is None:
        return np.inf, np.zeros_like(z)
    if kind == "tc":
        return float(nll), _tc_gradient(sol, hyper, n, q)
    x = solve_triangular(sol.chol, sol.gf.T, trans="T", check_finite=False)
    grad = []
    for (blk, _), m, (sc, lam, rho) in zip(sol.factor, sizes, hyper):
        vb, tb = sol.v[blk], g[blk, blk] - x[:, blk].T @ x[:, blk]
        ders = [sc * kernel_matrix(kind, m, lam, rho)] + [
            sc * d for d in kernel_derivatives(kind, m, lam, rho)]
        grad += [-0.5 * n * (vb @ d @ vb) / q + 0.5 * float(np.sum(tb * d.T)) for d in ders]
    return float(nll), np.array(grad)


def _tc_gradient(sol: _Solve, hyper: Sequence[tuple], n: int, q: float) -> np.ndarray:
    """The gradient of :func:`_profiled` for tc in (log scale, logit lambda) per channel,
    from the diagonal of ``W^-1`` (the rows of ``R^-1``, LAPACK ``trtri``)."""
    from scipy.linalg.lapack import dtrtri

    rinv, info = dtrtri(sol.chol, lower=0)
    rinv = np.triu(rinv)                     # cho_factor leaves W below the diagonal
    if info:
        return np.zeros(2 * len(hyper))
    # per tap: 1 - (W^-1)_ii - n (c_i (T'v)_i)^2 / q, summed with each d log c_i
    u = _times(sol.factor, sol.v, transpose=True)          # c * T'v
    weight = 1.0 - np.einsum("ij,ij->i", rinv, rinv) - n * u ** 2 / q
    grad = []
    for (blk, _), (_, lam, _) in zip(sol.factor, hyper):
        m = blk.stop - blk.start
        dlam = 0.5 * (np.arange(1, m + 1) * (1 - lam) - lam)   # d log c_i / d logit lambda
        dlam[-1] = 0.5 * m * (1 - lam)
        grad += [0.5 * float(np.sum(weight[blk])), float(weight[blk] @ dlam)]
    return np.array(grad)


def _stalled():
    """A BFGS callback that stops the run (StopIteration, scipy keeps the current point)
    after an iteration that lowers the objective by at most :data:`FTOL` relative."""
    last = [np.inf]

    def callback(intermediate_result):
        f = float(intermediate_result.fun)
        if np.isfinite(last[0]) and last[0] - f <= FTOL * max(abs(last[0]), abs(f), 1.0):
            raise StopIteration
        last[0] = f
    return callback


def _optimise(kind, gram, b, yy, n, delays, max_lag, starts):
    """Minimise the profiled NLL over the hyperparameters (BFGS with the analytic
    gradient, from each start, stopped by ``gtol`` or :func:`_stalled`; the best optimum)."""
    from scipy.optimize import minimize

    idx = _index(delays, max_lag)
    g, bb = gram[np.ix_(idx, idx)], b[idx]
    sizes = [max_lag - d for d in delays]
    k = 3 if kind == "dc" else 2
    lo, hi = (np.array([bd[j] for bd in BOUNDS[:k]] * len(delays)) for j in (0, 1))
    pre = _tc_products(g, bb, sizes) if kind == "tc" else None
    best = None
    for z0 in starts:
        def f(z):
            zc = np.clip(z, lo, hi)
            val, grad = _profiled(kind, zc, g, bb, yy, n, sizes, pre)
            return val, np.where((z == zc), grad, 0.0)
        res = minimize(f, np.clip(np.asarray(z0, dtype=float), lo, hi), jac=True,
                       method="BFGS", options={"gtol": 1e-5}, callback=_stalled())
        z = np.clip(res.x, lo, hi)
        val = _profiled(kind, z, g, bb, yy, n, sizes, pre)[0]
        if best is None or val < best[0]:
            best = (val, z)
    return best


def _starts(kind: str, gram, delays, max_lag, n, lambdas: Sequence[float] = LAMBDA_STARTS
            ) -> list[np.ndarray]:
    """One start per decay rate of ``lambdas``: scales that give the prior output
    variance about that of the data (``trace(G P~) / n = 1``, split over the channels)."""
    out = []
    for lam in lambdas:
        z = []
        for c, d in enumerate(delays):
            m = max_lag - d
            ix = c * max_lag + np.arange(d, max_lag)
            t = float(np.trace(gram[np.ix_(ix, ix)] @ kernel_matrix(kind, m, lam, 0.5)))
            z += [np.log(n / max(t, 1e-300) / len(delays)), np.log(lam / (1 - lam))]
            if kind == "dc":
                z.append(np.arctanh(0.5))
        out.append(np.array(z))
    return out


def kernel_fit(data: LaggedData, grid: Grid = Grid(), kernel: str = "tc", *,
               offsets: str = defaults.FIT_OFFSETS, base: Mapping[str, float] | None = None,
               delays: Mapping[str, int] | None = None,
               start: Mapping[str, int] | None = None, shift: bool = True,
               lambda_starts: Sequence[float] = LAMBDA_STARTS) -> KernelFit:
    """Kernel-regularized FIR fit of one output (module docstring).

    Parameters
    ----------
    data : LaggedData
        Stacked regressors with ``max_lag >= grid.max_lag``.
    grid : Grid
        Taps up to lag ``grid.max_lag``; delays searched over ``0 .. grid.max_delay``.
    kernel : {"tc", "dc", "ss"}
    offsets, base
        Intercept handling, as in :func:`gtawid.ident.fit.fit_output`.
    delays : mapping, optional
        Fixed delays per input (no delay search).
    start : mapping, optional
        Delays to start the delay search from (e.g. the structure search's); default 0.
    shift : bool
        Choose the delays by marginal likelihood (default); False: every delay 0 (the
        plain kernel FIR of ``max_lag`` taps).
    lambda_starts : sequence of float
        The decay rates the hyperparameter search starts from (one BFGS run each).

    Returns
    -------
    KernelFit
    """
    if kernel not in KERNELS:
        raise SearchError(f"estimator kernel must be one of {', '.join(KERNELS)}, "
                          f"got {kernel!r}")
    if data.max_lag < grid.max_lag:
        raise SearchError(f"the data were built for lags up to {data.max_lag}, "
                          f"the grid needs {grid.max_lag}")
    L, nin = grid.max_lag, len(data.inputs)
    if data.max_lag != L:
        data = trim(data, L)
    gram, b, yy = _gram(data, offsets, base)
    n = data.n
    given = delays if delays is not None else start if shift else None
    ds = [0] * nin if given is None else [int(given[i]) for i in data.inputs]
    for i, d in zip(data.inputs, ds):
        if not 0 <= d <= grid.max_delay:
            raise SearchError(f"delay of {i!r} must be in 0..{grid.max_delay}, got {d}")
    val, z = _optimise(kernel, gram, b, yy, n, ds, L,
                       _starts(kernel, gram, ds, L, n, lambda_starts))
    if shift and delays is None:
        prefix = _tc_prefix(gram, nin, L) if kernel == "tc" else None
        for _ in range(ROUNDS):
            moved, hyper = False, _unpack(kernel, z)
            for c in range(nin):
                scores = []
                for d in range(grid.max_delay + 1):
                    trial = list(ds)
                    trial[c] = d
                    idx = _index(trial, L)
                    fac = _block_factor(kernel, [L - t for t in trial], hyper)
                    if prefix is None:
                        score = _marginal(gram[np.ix_(idx, idx)], b[idx], yy, n, fac, None)
                    else:
                        score = _marginal(None, b[idx], yy, n, fac, None,
                                          (_tc_gram(prefix, trial, L), None))
                    scores.append(score[0])
                d = int(np.argmin(scores))
                moved |= d != ds[c]
                ds[c] = d
            if not moved:
                break
            val, z = _optimise(kernel, gram, b, yy, n, ds, L, [z])
    idx = _index(ds, L)
    g, bb = gram[np.ix_(idx, idx)], b[idx]
    sizes = [L - d for d in ds]
    hyper = _unpack(kernel, z)
    nll, s2, sol, _ = _marginal(g, bb, yy, n, _block_factor(kernel, sizes, hyper), None)
    theta, cov = _posterior(sol, s2)
    names = ("scale", "lambda", "rho") if kernel == "dc" else ("scale", "lambda")
    hp = {i: dict(zip(names, (float(h[0] * s2), h[1], h[2])))
          for i, h in zip(data.inputs, hyper)}
    return KernelFit(output=data.output, inputs=data.inputs, kernel=kernel,
                     delays=dict(zip(data.inputs, ds)), max_lag=L, hyperparameters=hp,
                     sigma=float(np.sqrt(s2)), params=theta, cov_params_=cov,
                     nll=float(nll), n_samples=n)


def as_output_fit(kf: KernelFit, data: LaggedData, *, offsets: str = defaults.FIT_OFFSETS,
                  base: Mapping[str, float] | None = None,
                  criterion: str | None = None) -> OutputFit:
    """The kernel fit as an :class:`gtawid.ident.fit.OutputFit` (for ``models.json``).

    The structure is ``(d_c, max_lag - d_c)`` per channel with the posterior mean as
    coefficients. The intercepts have a flat prior: ``b0_e = mean(y_e) - mean(x_e) theta``
    with variance ``sigma^2 / n_e + mean(x_e)' C mean(x_e)`` (C the posterior covariance of
    the taps). ``criterion`` (the structure search's, whose delays started the kernel's
    delay search) is recorded in the model.
    """
    structure = {i: (kf.delays[i], kf.max_lag - kf.delays[i]) for i in kf.inputs}
    if data.max_lag != kf.max_lag:
        data = trim(data, kf.max_lag)
    x = data.columns(structure)
    y = target(data, offsets, base)
    z, znames = offset_design(data, offsets)
    s2 = kf.sigma ** 2
    nz, p = z.shape[1], kf.params.size
    cov = np.zeros((nz + p, nz + p))
    cov[nz:, nz:] = kf.cov_params_
    b0 = np.zeros(nz)
    for e in range(nz):
        rows = data.group == e if nz > 1 else np.ones(data.n, bool)
        xm = x[rows].mean(axis=0)
        b0[e] = y[rows].mean() - xm @ kf.params
        cov[e, nz:] = cov[nz:, e] = -xm @ kf.cov_params_
        cov[e, e] = s2 / rows.sum() + xm @ kf.cov_params_ @ xm
    beta = np.concatenate([b0, kf.params])
    design = np.hstack([z, x])
    fitted = design @ beta
    resid = y - fitted
    model = output_model(data, structure, beta, nz, offsets=offsets, base=base,
                         sigma=kf.sigma, criterion=criterion)
    names = znames + [f"{i}[{j}]" for i in kf.inputs for j in range(1, structure[i][1] + 1)]
    rss = float(resid @ resid)
    scale = rss / (design.shape[0] - design.shape[1])   # OutputFit.scale: cov_params() = cov
    return OutputFit(output=data.output, structure=structure, model=model, params=beta,
                     param_names=tuple(names), normalized_cov_params=cov / scale,
                     sigma=kf.sigma, rss=rss, residuals=resid, fitted=fitted, y=y,
                     design=design, experiment_of_row=np.array(data.experiments)[data.group],
                     sample_index=data.rows)
