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


def shifted(x: np.ndarray, first: int, count: int) -> np.ndarray:
    """The columns ``x(k - first - j)``, ``j = 0 .. count - 1``, of one recording, zero
    before its first sample (a free run from rest): shape ``(len(x), count)``.

    >>> shifted(np.arange(1.0, 4.0), 1, 2)
    array([[0., 0.],
           [1., 0.],
           [2., 1.]])
    """
    n = len(x)
    return np.column_stack([np.r_[np.zeros(min(first + j, n)), x[:max(n - first - j, 0)]]
                            for j in range(count)]) if count else np.zeros((n, 0))


def _records(experiments: Sequence[Experiment], output: str):
    """Per recording: its input deviations and its measured output (NaN unmeasured)."""
    recs = []
    for e in experiments:
        j = e.output_names.index(output)
        recs.append((e.input_deviations(), np.where(e.measured[j], e.outputs[j], np.nan)))
    return recs


@dataclass(frozen=True, eq=False)
class FreeRunTargets:
    """The samples a free-run (output-error) fit of one output minimises over, shared by
    the ``oe`` and ``subspace`` classes: per recording its inputs and output
    (``recs``), the rows fitted (``idx``), the target ``y`` (after any ``base``), each
    row's recording (``group``) and the levels fitted (``n_lev``: one per recording for
    ``joint`` offsets, else 0)."""

    output: str
    names: tuple[str, ...]
    recs: list
    idx: list
    y: np.ndarray
    group: np.ndarray
    n_lev: int
    offsets: str
    base: Mapping[str, float] | None

    @classmethod
    def of(cls, experiments: Sequence[Experiment], output: str,
           rows: Mapping[str, np.ndarray], offsets: str,
           base: Mapping[str, float] | None) -> "FreeRunTargets":
        """The targets of ``output`` on ``rows`` (per experiment name, the samples).

        Raises
        ------
        SearchError
            An unmeasured output among ``rows``; ``individual`` offsets without a
            ``base`` level for every experiment.
        """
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
        return cls(output, tuple(names), recs, idx, y, group,
                   len(names) if offsets == "joint" else 0, offsets, base)

    def check_size(self, p: int) -> None:
        """Refuse ``p`` parameters on no more samples (SearchError)."""
        if len(self.y) <= p:
            raise SearchError(f"{self.output}: {len(self.y)} samples cannot fit {p} "
                              "parameters")

    @property
    def level_names(self) -> list[str]:
        """The names of the fitted levels (``b0``, or ``b0[<exp>]`` of several)."""
        if not self.n_lev:
            return []
        return ["b0"] if len(self.names) == 1 else [f"b0[{n}]" for n in self.names]

    def record(self, theta: np.ndarray, jac: np.ndarray, resid: np.ndarray,
               inputs: Sequence[str], structure: Mapping[str, tuple[int, int]],
               to_arx, criterion: str | None, what: str) -> tuple[OutputFit, np.ndarray]:
        """The :class:`~gtawid.ident.fit.OutputFit` in the ARX form of a free-run fit.

        Parameters
        ----------
        theta : ndarray
            The fit's parameters, the levels first (output units).
        jac : ndarray, shape (n, p)
            The free-run errors' Jacobian at ``theta``.
        resid : ndarray, shape (n,)
            ``y`` minus the free run.
        to_arx : callable
            ``theta -> (ar, channels)``: the ARX form (multilinear in the parameters,
            so that central differences give its derivative exactly).
        what : str
            The class, for the rank message.

        Returns
        -------
        (OutputFit, ndarray)
            The record, its covariance the delta method's ``G (J'J)^-1 G' sigma^2``
            (``G`` the ARX form's derivative); and ``(J'J)^-1`` in ``theta``.

        Raises
        ------
        SearchError
            A Jacobian of deficient rank.
        """
        p = len(theta)
        rss = float(resid @ resid)
        s2 = rss / (len(self.y) - p)
        _, r = np.linalg.qr(jac)
        if np.min(np.abs(np.diag(r))) <= 1e-10 * np.max(np.abs(np.diag(r))):
            raise SearchError(f"{self.output}: the {what} Jacobian is of deficient rank "
                              f"for windows {dict(structure)}")
        rinv = np.linalg.solve(r, np.eye(p))
        cov = rinv @ rinv.T
        n_lev = self.n_lev

        def record(th):                 # the ARX form's parameters (fit_lagged's order)
            ar, chans = to_arx(th)
            a1 = 1.0 - float(np.sum(ar))
            return np.r_[th[:n_lev] * a1, ar, np.concatenate([c.coefficients
                                                              for c in chans])]

        step = 1e-6
        grad = np.column_stack([(record(theta + step * e) - record(theta - step * e))
                                / (2 * step) for e in np.eye(p)])
        ar, chans = to_arx(theta)
        a1 = 1.0 - float(np.sum(ar))
        levels = dict(zip(self.names, theta[:n_lev] * a1))
        if self.offsets == "joint":
            icpt = float(levels[self.names[0]]) if len(self.names) == 1 else levels
        elif self.offsets == "individual":
            icpt = {n: float(self.base[n]) * a1 for n in self.names}
        else:
            icpt = 0.0
        model = OutputModel(dict(zip(inputs, chans)), icpt, float(np.sqrt(s2)),
                            len(self.y), criterion, ar=ar)
        names = (self.level_names + [f"{self.output}[{i}]" for i in range(1, len(ar) + 1)]
                 + [f"{i}[{j}]" for i, c in zip(inputs, chans)
                    for j in range(1, c.order + 1)])
        fit = OutputFit(output=self.output, structure=dict(structure), model=model,
                        params=record(theta), param_names=tuple(names),
                        normalized_cov_params=(gr := grad @ rinv) @ gr.T,   # PSD
                        sigma=float(np.sqrt(s2)), rss=rss, residuals=resid,
                        fitted=self.y - resid, y=self.y, design=jac,
                        experiment_of_row=np.array(self.names)[self.group],
                        sample_index=np.concatenate(self.idx))
        return fit, cov


def rows_of_fit(fit: OutputFit) -> dict[str, np.ndarray]:
    """The samples of a fit per experiment name (its common sample), in order."""
    return {n: fit.sample_index[fit.experiment_of_row == n] for n in
            dict.fromkeys(fit.experiment_of_row.tolist())}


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
    t = FreeRunTargets.of(experiments, output, rows, offsets, base)
    recs, idx, y, group, n_lev = t.recs, t.idx, t.y, t.group, t.n_lev
    sizes = [1 + w[1] for w in win]
    p = n_lev + sum(sizes)
    t.check_size(p)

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
                lagged = shifted(filt, d + 1, order)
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
    oe_names = list(t.level_names)
    for i, (_, order) in zip(inputs, win):
        oe_names += [f"F:{i}"] + [f"{i}[{j}]" for j in range(1, order + 1)]
    fit, oe_cov = t.record(theta, jacobian(theta), -res.fun, inputs, dict(zip(inputs, win)),
                           lambda th: arx_form(*unpack(th), win), criterion, "OE")
    s2 = fit.sigma ** 2
    return OEFit(fit, theta, tuple(oe_names), np.sqrt(s2 * np.diag(oe_cov)),
                 dict(zip(inputs, win)))


def oe_output(experiments: Sequence[Experiment], arx: OutputFit, *,
              offsets: str = defaults.FIT_OFFSETS,
              base: Mapping[str, float] | None = None) -> OutputFit:
    """The ARX-form record (:attr:`OEFit.fit`) of the OE fit of the output of an ARX
    fit ``arx`` on its samples and input windows (its structure), every pole started at
    the ARX denominator's largest real root (0.9 when it has none in ``[0, 1)``)."""
    rows = rows_of_fit(arx)
    roots = np.roots(arx.model.denominator) if arx.model.na else np.zeros(0)
    real = [float(r.real) for r in roots if abs(r.imag) < 1e-9 and 0 <= r.real < 1]
    return fit_oe([e for e in experiments if e.name in rows], arx.output, arx.structure,
                  rows, offsets=offsets, base=base, pole=max(real, default=0.9),
                  criterion=arx.model.criterion).fit
