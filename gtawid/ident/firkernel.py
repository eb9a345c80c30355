"""The ``fir-kernel`` model class: long kernel-regularized FIRs, no order to choose.

Each output ``y`` is modelled, per input channel ``c``, by an FIR of the lags
``d_c + 1 .. n`` (``n`` the taps, :data:`DEFAULT_TAPS` or fewer on short records,
:func:`choose_taps`), with one intercept per experiment (``joint`` offsets, partialled out
exactly as the MA fits do) and the lags built per experiment (no lag crosses a recording,
:func:`gtawid.core.regressors.stack`)::

    y(k) = b0_e + sum_c sum_{m = d_c+1 .. n} g_c[m] u_c(k - m) + e(k)

The taps have the Gaussian prior of :mod:`gtawid.ident.kernel` (TC, DC or stable-spline
kernel shifted by the delay); the hyperparameters (scale, decay rate, and for DC the
correlation) and the delays (over ``0 .. max_delay`` of the grid) maximise the marginal
likelihood, and the taps are the posterior mean, with the posterior covariance as
``cov_params()`` (:func:`gtawid.ident.kernel.kernel_fit` does the work). What this module
adds is the class: the number of taps, the checks that the record holds them, and the
result (:class:`FIRKernelFit`) whose :attr:`FIRKernelFit.fit` is an ordinary
:class:`~gtawid.ident.fit.OutputFit` with one MA channel ``(d_c, n - d_c)`` per input, so
that every reader of an MA model (gains, RGA, step responses, zeros and poles, k-step
prediction, online estimation, control) takes it as it is.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from gtawid.core.experiment import Experiment
from gtawid.core.regressors import LaggedData, stack
from gtawid.core.validate import check_int
from gtawid.errors import SearchError
from gtawid.ident.fit import OutputFit
from gtawid.ident.kernel import KERNELS, KernelFit, as_output_fit, kernel_fit, posterior_gains
from gtawid import defaults
from gtawid.ident.search import Grid

MODEL_CLASS = "fir-kernel"
"""The name of the class in ``models.json`` (``model_class``) and ``gtawid fit``."""
DEFAULT_TAPS = defaults.FIR_TAPS
""":data:`gtawid.defaults.FIR_TAPS`."""
RECORD_SHARE = 2
"""The taps are at most the shortest record over ``n_inputs + RECORD_SHARE`` (samples):
its scored rows (after the first ``n``) then outnumber the parameters."""
LAMBDA_STARTS = (0.95,)
"""The decay rate the hyperparameter search starts from (one BFGS run; long responses
decay slowly per sample)."""
DEFAULT_KERNEL = "tc"


def max_taps(experiments: Sequence[Experiment], n_inputs: int) -> int:
    """The most taps the shortest record of ``experiments`` allows (:data:`RECORD_SHARE`)."""
    return min(e.n for e in experiments) // (n_inputs + RECORD_SHARE)


def choose_taps(experiments: Sequence[Experiment], taps: int | None = None,
                max_delay: int = 0) -> int:
    """The taps per channel: ``taps``, or :data:`DEFAULT_TAPS` capped by :func:`max_taps`.

    Raises
    ------
    SearchError
        ``taps`` is not an int > ``max_delay`` (every channel keeps a tap after its
        delay), or the shortest record cannot hold it (the message gives the most it can).
    """
    if not experiments:
        raise SearchError("no experiments to fit")
    most = max_taps(experiments, len(experiments[0].input_names))
    n = min(DEFAULT_TAPS, most) if taps is None else check_int(
        taps, "taps", 1, whole=True, error=SearchError)
    if n <= max_delay:
        raise SearchError(f"taps must exceed max_delay {max_delay} (a tap after every "
                          f"delay), got {n}" + ("" if taps is not None else
                                                f" (the records allow at most {most})"))
    if n > most:
        shortest = min(experiments, key=lambda e: e.n)
        raise SearchError(f"taps {n} is too many for experiment {shortest.name!r} "
                          f"({shortest.n} samples): at most {most} (the record over "
                          f"n_inputs + {RECORD_SHARE})")
    return n


@dataclass(frozen=True, eq=False)
class FIRKernelFit:
    """A ``fir-kernel`` fit of one output.

    Attributes
    ----------
    kernel_fit : KernelFit
        The taps' posterior, hyperparameters and delays (:func:`kernel_fit`).
    fit : OutputFit
        The same model as an MA output: channels ``(d_c, taps - d_c)``, intercepts with a
        flat prior, ``cov_params()`` the joint posterior covariance.
    """

    kernel_fit: KernelFit
    fit: OutputFit

    @property
    def output(self) -> str:
        return self.fit.output

    @property
    def kernel(self) -> str:
        """The kernel's name: ``tc``, ``dc`` or ``ss``."""
        return self.kernel_fit.kernel

    @property
    def taps(self) -> int:
        """The longest lag of every channel (samples)."""
        return self.kernel_fit.max_lag

    @property
    def delays(self) -> dict[str, int]:
        return dict(self.kernel_fit.delays)

    @property
    def hyperparameters(self) -> dict[str, dict[str, float]]:
        """Per input ``{"scale", "lambda"(, "rho")}`` (scale in (output per input unit)^2)."""
        return self.kernel_fit.hyperparameters

    @property
    def params(self) -> np.ndarray:
        """Intercepts, then each channel's posterior-mean taps (``param_names``)."""
        return self.fit.params

    @property
    def param_names(self) -> tuple[str, ...]:
        return self.fit.param_names

    def cov_params(self) -> np.ndarray:
        """The posterior covariance of :attr:`params`."""
        return self.fit.cov_params()

    @property
    def bse(self) -> np.ndarray:
        """Posterior standard deviations of :attr:`params`."""
        return np.sqrt(np.diag(self.cov_params()))

    @property
    def static_gain(self) -> np.ndarray:
        """Posterior-mean gain of each input (the sum of its taps)."""
        return self.kernel_fit.static_gain

    def impulse_response(self, name: str) -> np.ndarray:
        """``g[m]``, the weight of ``u(k-m)`` for ``m = 0..taps`` (``g[0] = 0``)."""
        return self.fit.model.channels[name].impulse_response()

    def gains_record(self, level: float = defaults.GAIN_LEVEL) -> dict:
        """The posterior gain intervals as ``gtawid fit`` records them (``gain_intervals``,
        method ``posterior``; :func:`gtawid.ident.average.as_record`)."""
        from gtawid.ident.average import as_record

        return as_record(posterior_gains(self.kernel_fit, level))

    def to_dict(self) -> dict:
        """The ``kernel`` entry of the output in ``models.json`` (docs/models-json.md)."""
        kf = self.kernel_fit
        return {"name": kf.kernel, "taps": kf.max_lag, "delays": dict(kf.delays),
                "hyperparameters": {k: dict(v) for k, v in kf.hyperparameters.items()},
                "neg_log_marginal": kf.nll, "sigma": kf.sigma, "n_samples": kf.n_samples}

    def summary(self) -> str:
        """A short text: kernel, taps, and per input the delay, hyperparameters and gain
        with its posterior standard deviation."""
        kf = self.kernel_fit
        lines = [f"fir-kernel fit of {self.output}: kernel {kf.kernel}, lags up to "
                 f"{kf.max_lag}, sigma {kf.sigma:.4g}, -log marginal likelihood "
                 f"{kf.nll:.4g}, {kf.n_samples} samples"]
        for name, g, se in zip(kf.inputs, kf.static_gain, kf.static_gain_se):
            hp = ", ".join(f"{k} {v:.4g}" for k, v in kf.hyperparameters[name].items())
            lines.append(f"  {name}: delay {kf.delays[name]}, {hp}; static gain {g:.4g} "
                         f"(sd {se:.2g})")
        return "\n".join(lines)


def fir_kernel_fit(data: LaggedData, taps: int, max_delay: int = 0,
                   kernel: str = DEFAULT_KERNEL, *, offsets: str = defaults.FIT_OFFSETS,
                   base: Mapping[str, float] | None = None,
                   criterion: str | None = None) -> FIRKernelFit:
    """Fit one output's ``fir-kernel`` model (module docstring).

    Parameters
    ----------
    data : LaggedData
        One output's stacked regressors with ``max_lag >= taps``.
    taps : int
        The longest lag of every channel, > ``max_delay`` (samples).
    max_delay : int
        Delays searched by marginal likelihood: ``0 .. max_delay`` (samples).
    kernel : {"tc", "dc", "ss"}
    offsets, base
        Intercept handling, as in :func:`gtawid.ident.fit.fit_output`.
    criterion : str, optional
        Recorded in the model (default ``fir-kernel-<kernel>``).

    Returns
    -------
    FIRKernelFit

    Examples
    --------
    >>> import numpy as np
    >>> from gtawid.core.experiment import Experiment
    >>> rng = np.random.default_rng(0)
    >>> u = np.sign(rng.normal(size=(1, 400)))
    >>> y = np.convolve(u[0], [0, 0, 0.5, 0.3, 0.1])[:400] + 0.01 * rng.normal(size=400)
    >>> e = Experiment("a", 0.5, u, y[None], np.ones((1, 400), bool), np.arange(400) * 0.5,
    ...                input_names=("current",), output_names=("width",),
    ...                operating_point={"current": 0.0})
    >>> f = fir_kernel_fit(stack([e], "width", 30), 30, 3)
    >>> f.delays, round(float(f.static_gain[0]), 2)
    ({'current': 1}, 0.9)
    """
    if kernel not in KERNELS:
        raise SearchError(f"kernel must be one of {', '.join(KERNELS)}, got {kernel!r}")
    max_delay = check_int(max_delay, "max_delay", 0, whole=True, error=SearchError)
    taps = check_int(taps, "taps", max_delay + 1, whole=True, error=SearchError)
    n_par = len(data.inputs) * taps + (len(data.experiments) if offsets == "joint" else 0)
    if data.n <= n_par:
        raise SearchError(f"{data.output}: {data.n} scored samples for {n_par} parameters "
                          f"({taps} taps per input): give fewer taps")
    kf = kernel_fit(data, Grid(max_delay, taps - max_delay), kernel, offsets=offsets,
                    base=base, lambda_starts=LAMBDA_STARTS)
    fit = as_output_fit(kf, data, offsets=offsets, base=base,
                        criterion=criterion or f"{MODEL_CLASS}-{kernel}")
    return FIRKernelFit(kf, fit)


def fit_experiments(experiments: Sequence[Experiment], output: str, taps: int | None = None,
                    max_delay: int = 0, kernel: str = DEFAULT_KERNEL, *,
                    offsets: str = defaults.FIT_OFFSETS, base: Mapping[str, float] | None = None
                    ) -> FIRKernelFit:
    """:func:`fir_kernel_fit` of ``output`` over ``experiments`` stacked (one intercept per
    experiment), with the taps of :func:`choose_taps`."""
    experiments = list(experiments)
    n = choose_taps(experiments, taps, max_delay)
    return fir_kernel_fit(stack(experiments, output, n), n, max_delay, kernel,
                          offsets=offsets, base=base)
