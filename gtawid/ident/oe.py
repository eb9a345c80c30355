"""The ``oe`` model class: output-error models fitted by free-run prediction error.

The output-error (OE) model of one output, one first-order denominator per input::

    y(k) = level + sum_c x_c(k) + e(k),   x_c(k) = q^-d_c B_c(q) / F_c(q) u_c(k)

with ``B_c(q) = sum_{j=1..M_c} b_cj q^-j`` (the channel's window ``(d_c, M_c)``, as for
MA and ARX), ``F_c(q) = 1 + f_c q^-1`` (the pole ``-f_c``, kept inside the unit circle:
``|f_c| <= POLE_BOUND``) and ``e`` white output noise. The noise is not modelled: the
parameters minimise the sum of squared free-run errors ``y - yhat`` (the simulation from
the inputs alone, each recording from rest at its operating point), what ``fit
--validate`` scores. The input windows are the ARX search's (:func:`oe_output`: the
search of :mod:`gtawid.ident.arx_search`, then this fit started from it), so the class
costs the ARX search plus one nonlinear least-squares fit per output
(``scipy.optimize.least_squares``, Levenberg-Marquardt on ``f_c = POLE_BOUND tanh(z_c)``,
the Jacobian analytic: the inputs filtered by ``1 / F_c`` and the channel responses
filtered once more).

The model is recorded in the ARX form of :mod:`gtawid.core.model` (``ar`` and
channels, :func:`arx_form`): ``A(q) = prod_c F_c(q)`` and channel ``c``'s numerator
``B_c(q) prod_{c' != c} F_c'(q)`` (its order ``M_c + n_inputs - 1``, its delay ``d_c``),
the intercept ``b0 = level A(1)``. Every command that reads an ARX model reads it (static
gains ``B(1) / A(1)``, poles, step responses, simulation, control); its free-run
prediction is the OE model's. Its one-step prediction is the ARX form's (it feeds back
the measured output through ``A``), not an OE predictor's (which has none); ``sigma`` is
the standard deviation of the output error ``e``.

This module owns the fit (:func:`fit_oe`, :func:`oe_output`), the simulation
(:func:`simulate`) and the conversion (:func:`arx_form`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from gtawid import defaults
from gtawid.core.experiment import Experiment
from gtawid.core.model import Channel, OutputModel
from gtawid.errors import SearchError
from gtawid.ident.fit import OutputFit

MODEL_CLASS = "oe"
"""The name of the class in ``models.json`` (``model_class``) and ``gtawid fit``."""

POLE_BOUND = 0.999
"""The largest pole magnitude an OE channel may take (``|f_c|``): the free run stays
stable."""


@dataclass(frozen=True, eq=False)
class OEFit:
    """An OE fit of one output.

    Attributes
    ----------
    fit : OutputFit
        The record in the ARX form (module docstring), what models.json keeps:
        ``params`` named as :func:`gtawid.ident.fit.fit_lagged` names an ARX fit's
        (``b0`` = level ``A(1)``, ``<output>[i]`` the ``a_i``, ``<input>[j]`` the
        numerators' coefficients), their covariance the delta method's ``G (J'J)^-1 G'
        sigma^2`` (``G`` the derivative of the ARX form in the OE parameters, ``J`` the
        free-run Jacobian, kept as ``design``).
    params : ndarray
        The OE parameters: the levels (``b0``, ``b0[<exp>]``, output units), then per
        input ``F:<input>`` (``f_c``) and ``<input>[j]`` (``b_cj``, output per input unit).
    param_names : tuple of str
    bse : ndarray
        Their Gauss-Newton standard errors ``sigma sqrt(diag (J'J)^-1)``.
    windows : dict of str to (int, int)
        ``{input: (delay, order)}`` of the numerators ``B_c``.
    """

    fit: OutputFit
    params: np.ndarray
    param_names: tuple[str, ...]
    bse: np.ndarray
    windows: dict[str, tuple[int, int]]

    def to_dict(self) -> dict:
        """The OE parameters by name, with their standard errors."""
        return {"windows": {k: list(v) for k, v in self.windows.items()},
                "params": dict(zip(self.param_names, map(float, self.params))),
                "bse": dict(zip(self.param_names, map(float, self.bse)))}


FTOL = 1e-6
"""The relative decrease of the sum of squares at which the fit stops (least_squares'
``ftol``): a tenth of a percent of fit % is far below what tells classes apart."""
MAX_NFEV = 30
"""The most evaluations of the free-run errors per fit (a slow pole near the bound may
otherwise take hundreds for a last digit)."""


def simulate(f: Sequence[float], b: Sequence[np.ndarray], windows: Sequence[tuple[int, int]],
             u: np.ndarray) -> np.ndarray:
    """The channel responses ``x_c = q^-d_c B_c / F_c u_c`` of one recording, from rest.

    Parameters
    ----------
    f : sequence of float
        ``f_c`` per input (``F_c = 1 + f_c q^-1``).
    b : sequence of ndarray
        ``b_c1 .. b_cM`` per input.
    windows : sequence of (int, int)
        ``(d_c, M_c)`` per input (samples).
    u : ndarray, shape (n_inputs, n)
        Input deviations from the operating point.

    Returns
    -------
    ndarray, shape (n_inputs, n)
        Each channel's response, output units.
    """
    from scipy.signal import lfilter

    out = np.empty(u.shape)
    for c, (fc, bc, (d, _)) in enumerate(zip(f, b, windows)):
        out[c] = lfilter(np.r_[np.zeros(d + 1), bc], [1.0, fc], u[c])
    return out


def arx_form(f: Sequence[float], b: Sequence[np.ndarray],
             windows: Sequence[tuple[int, int]]) -> tuple[tuple[float, ...], list[Channel]]:
    """The ARX form (module docstring) of per-input first-order OE channels: ``ar`` (the
    weights ``a_i`` of ``A(q) = 1 - sum a_i q^-i = prod F_c``) and one :class:`Channel`
    per input (its numerator times the other inputs' denominators)."""
    polys = [np.array([1.0, fc]) for fc in f]
    den = np.array([1.0])
    for p in polys:
        den = np.convolve(den, p)
    channels = []
    for c, (bc, (d, _)) in enumerate(zip(b, windows)):
        num = np.asarray(bc, dtype=float)
        for other, p in enumerate(polys):
            if other != c:
                num = np.convolve(num, p)
        channels.append(Channel(d, len(num), tuple(num)))
    return tuple(-den[1:]), channels


def _records(experiments: Sequence[Experiment], output: str):
    """Per recording: its input deviations and its measured output (NaN unmeasured)."""
    recs = []
    for e in experiments:
        j = e.output_names.index(output)
        recs.append((e.input_deviations(), np.where(e.measured[j], e.outputs[j], np.nan)))
    return recs


def fit_oe(experiments: Sequence[Experiment], output: str,
           windows: Mapping[str, tuple[int, int]], rows: Mapping[str, np.ndarray], *,
           offsets: str = defaults.FIT_OFFSETS, base: Mapping[str, float] | None = None,
           pole: float = 0.9, criterion: str | None = None) -> "OEFit":
    """Fit the OE model (module docstring) of ``output`` on the samples ``rows``.

    Parameters
    ----------
    experiments : sequence of Experiment
        The recordings (each simulated from its first sample).
    output : str
        The output fitted.
    windows : mapping of str to (int, int)
        ``{input: (delay, order)}`` (samples), every input of the experiments.
    rows : mapping of str to ndarray of int
        Per experiment name, the samples ``k`` whose free-run error is minimised (those
        of the ARX fit's common sample, where every lag exists and ``y`` is measured).
    offsets : {"joint", "individual", "none"}
        ``joint``: one level per experiment, fitted; ``individual``: each experiment's
        level ``base[name]`` subtracted, not fitted; ``none``: level 0.
    pole : float
        The starting pole of every channel (``f_c = -pole``, within ``[0, 0.99]``); the
        starting ``b_c`` are the least-squares ones given those poles (the inputs
        filtered by ``1 / F_c``).
    criterion : str, optional
        Recorded in the model.

    Returns
    -------
    OEFit
        The OE parameters and, as ``fit``, the record in the ARX form.

    Raises
    ------
    SearchError
        Fewer samples than parameters, an unmeasured output among ``rows``, or a
        Jacobian of deficient rank.
    """
    from scipy.optimize import least_squares
    from scipy.signal import lfilter

    inputs = experiments[0].input_names
    win = [(int(windows[i][0]), int(windows[i][1])) for i in inputs]
    names = [e.name for e in experiments]
    recs = _records(experiments, output)
    idx = [np.asarray(rows[n], dtype=int) for n in names]
    y = np.concatenate([r[1][k] for r, k in zip(recs, idx)])
    group = np.concatenate([np.full(len(k), g) for g, k in enumerate(idx)])
    if not np.all(np.isfinite(y)):
        raise SearchError(f"{output}: the rows fitted must have the output measured")
    if offsets == "individual":
        if base is None or any(n not in base for n in names):
            raise SearchError("offsets 'individual' needs each experiment's level b0")
        y = y - np.array([base[n] for n in names])[group]
    n_lev = len(names) if offsets == "joint" else 0
    sizes = [1 + w[1] for w in win]
    p = n_lev + sum(sizes)
    if len(y) <= p:
        raise SearchError(f"{output}: {len(y)} samples cannot fit {p} parameters")

    def unpack(theta):
        f, b, at = [], [], n_lev
        for s in sizes:
            f.append(theta[at])
            b.append(theta[at + 1:at + s])
            at += s
        return f, b

    def residual(theta):
        f, b = unpack(theta)
        sim = np.concatenate([simulate(f, b, win, u).sum(axis=0)[k]
                              for (u, _), k in zip(recs, idx)])
        return sim + (theta[:n_lev][group] if n_lev else 0.0) - y

    def jacobian(theta):
        f, _ = unpack(theta)
        blocks = []
        for (u, _), k in zip(recs, idx):
            x = simulate(*unpack(theta), win, u)
            cols = []
            for c, (fc, (d, order)) in enumerate(zip(f, win)):
                filt = lfilter([1.0], [1.0, fc], u[c])      # u_c / F_c
                lagged = np.stack([np.r_[np.zeros(d + j), filt[:len(filt) - d - j]]
                                   for j in range(1, order + 1)], axis=1)
                dxdf = -lfilter([1.0], [1.0, fc], np.r_[0.0, x[c][:-1]])
                cols += [dxdf[:, None], lagged]
            blocks.append(np.hstack(cols)[k])
        jac = np.vstack(blocks)
        if n_lev:
            jac = np.hstack([np.eye(n_lev)[group], jac])
        return jac

    poles = n_lev + np.cumsum([0] + sizes[:-1])       # the f_c among the parameters
    keep = np.ones(p, bool)
    keep[poles] = False

    def theta_of(z):                        # f_c = POLE_BOUND tanh(z_c): stable
        theta = z.copy()
        theta[poles] = POLE_BOUND * np.tanh(z[poles])
        return theta

    def jacobian_z(z):
        scale = np.ones(p)
        scale[poles] = POLE_BOUND * (1.0 - np.tanh(z[poles]) ** 2)
        return jacobian(theta_of(z)) * scale

    z0 = np.zeros(p)
    z0[poles] = np.arctanh(-float(np.clip(pole, 0.0, 0.99)) / POLE_BOUND)
    z0[keep] = np.linalg.lstsq(jacobian(theta_of(z0))[:, keep], y, rcond=None)[0]
    # Levenberg-Marquardt (MINPACK) on the unbounded z
    res = least_squares(lambda z: residual(theta_of(z)), z0, jac=jacobian_z, method="lm",
                        x_scale="jac", ftol=FTOL, max_nfev=MAX_NFEV)
    theta = theta_of(res.x)
    jac = jacobian(theta)
    resid = -res.fun
    rss = float(resid @ resid)
    s2 = rss / (len(y) - p)
    q, r = np.linalg.qr(jac)
    if np.min(np.abs(np.diag(r))) <= 1e-10 * np.max(np.abs(np.diag(r))):
        raise SearchError(f"{output}: the OE Jacobian is of deficient rank for windows "
                          f"{dict(zip(inputs, win))}")
    rinv = np.linalg.solve(r, np.eye(p))
    oe_cov = rinv @ rinv.T

    def record(theta):                      # the ARX form's parameters (fit_lagged's order)
        f, b = unpack(theta)
        ar, chans = arx_form(f, b, win)
        a1 = 1.0 - float(np.sum(ar))
        return np.r_[theta[:n_lev] * a1, ar, np.concatenate([c.coefficients for c in chans])]

    # the ARX form is multilinear in each f_c and linear in b: central differences exact
    step = 1e-6
    grad = np.column_stack([(record(theta + step * e) - record(theta - step * e)) / (2 * step)
                            for e in np.eye(p)])
    f, b = unpack(theta)
    ar, chans = arx_form(f, b, win)
    levels = dict(zip(names, theta[:n_lev] * (1.0 - float(np.sum(ar)))))
    if offsets == "joint":
        icpt = float(levels[names[0]]) if len(names) == 1 else levels
    elif offsets == "individual":
        icpt = {n: float(base[n]) * (1.0 - float(np.sum(ar))) for n in names}
    else:
        icpt = 0.0
    model = OutputModel(dict(zip(inputs, chans)), icpt, float(np.sqrt(s2)), len(y),
                        criterion, ar=ar)
    lev_names = ((["b0"] if len(names) == 1 else [f"b0[{n}]" for n in names])
                 if n_lev else [])
    arx_names = (lev_names + [f"{output}[{i}]" for i in range(1, len(ar) + 1)]
                 + [f"{i}[{j}]" for i, c in zip(inputs, chans) for j in range(1, c.order + 1)])
    oe_names = list(lev_names)
    for i, (_, order) in zip(inputs, win):
        oe_names += [f"F:{i}"] + [f"{i}[{j}]" for j in range(1, order + 1)]
    fit = OutputFit(output=output, structure=dict(zip(inputs, win)), model=model,
                    params=record(theta), param_names=tuple(arx_names),
                    normalized_cov_params=grad @ oe_cov @ grad.T, sigma=float(np.sqrt(s2)),
                    rss=rss, residuals=resid, fitted=y - resid, y=y, design=jac,
                    experiment_of_row=np.array(names)[group],
                    sample_index=np.concatenate(idx))
    return OEFit(fit, theta, tuple(oe_names), np.sqrt(s2 * np.diag(oe_cov)),
                 dict(zip(inputs, win)))


def oe_output(experiments: Sequence[Experiment], arx: OutputFit, *,
              offsets: str = defaults.FIT_OFFSETS,
              base: Mapping[str, float] | None = None) -> OutputFit:
    """The ARX-form record (:attr:`OEFit.fit`) of the OE fit of the output of an ARX
    fit ``arx`` on its samples and input windows (its structure), every pole started at
    the ARX denominator's largest real root (0.9 when it has none in ``[0, 1)``)."""
    rows = {n: arx.sample_index[arx.experiment_of_row == n] for n in
            dict.fromkeys(arx.experiment_of_row.tolist())}
    roots = np.roots(arx.model.denominator) if arx.model.na else np.zeros(0)
    real = [float(r.real) for r in roots if abs(r.imag) < 1e-9 and 0 <= r.real < 1]
    return fit_oe([e for e in experiments if e.name in rows], arx.output, arx.structure,
                  rows, offsets=offsets, base=base, pole=max(real, default=0.9),
                  criterion=arx.model.criterion).fit
