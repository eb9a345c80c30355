"""The multi-input moving-average (FIR) model with per-channel delays, and models.json.

One output ``y`` of the process is modelled (the paper's Eqs. 6-7) as::

    y(k) = b0 + sum_c sum_{j=1..M_c} coefficients_c[j-1] * u_c(k - d_c - j) + e(k)

with ``u_c`` the input ``c`` in deviation from the operating point (A, mm), ``d_c`` the
channel's delay (samples) and ``M_c`` its order (the effect interval, samples). An ARX
output (model class ``arx``, :data:`MODEL_CLASSES`) adds ``na`` output lags::

    y(k) = b0 + sum_{i=1..na} ar[i-1] * y(k-i) + (the channels, as above) + e(k)

so that each channel's transfer function is ``q^-d B(q) / A(q)``, ``A(q) = 1 - sum_i
ar[i-1] q^-i``, and its static gain ``B(1) / A(1)``. The first lag that acts is ``d_c + 1``:
``d_c >= 0`` (lag >= 1, MATLAB's ``nk = d + 1 >= 1``) unless a fit allowed a same-sample
term (``fit --min-lag 0``), when ``d_c = -1`` (:data:`FEEDTHROUGH_DELAY`) says the first lag
is 0, ``u_c(k)`` acting on ``y(k)`` (``nk = 0``, direct feedthrough). This module owns these types
(:class:`Channel`, :class:`OutputModel`, :class:`MAModel`), their simulation, and the
dict form of ``models.json`` (:class:`ModelSet`, ``gtawid.models/1``), and the names
a fit's settings are checked against (:data:`MODEL_CLASSES`, :data:`ESTIMATORS`,
:func:`check_max_na`); reading and writing the file is :mod:`gtawid.io.models`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gtawid import defaults
from gtawid.core.validate import check_int, check_real
from gtawid.errors import DataFileError, GtawidError, SearchError

MODELS_FORMAT = "gtawid.models/1"

MODEL_CLASSES = defaults.MODEL_CLASSES
"""The model classes ``gtawid fit --model-class`` identifies: moving average (the paper's),
ARX (output lags, :mod:`gtawid.ident.arx_search`), the kernel-regularized FIR and the
output-error model (:mod:`gtawid.ident.oe`) and the subspace-initialised common-denominator
model (:mod:`gtawid.ident.subspace`), both recorded in the ARX form."""

RATIONAL_CLASSES = ("arx", "oe", "subspace")
"""The classes whose outputs carry output lags (``ar``: the ARX form ``q^-d B / A``)."""

KERNELS = defaults.KERNELS
"""The kernels of the kernel-regularized FIR (:mod:`gtawid.ident.kernel`): tuned/correlated,
diagonal/correlated and stable spline."""

ESTIMATORS = defaults.FIT_ESTIMATORS
"""``gtawid fit --estimator``: least squares, or a kernel-regularized FIR."""


def check_max_na(max_na: int) -> int:
    """``max_na`` (the rational classes' largest output-lag order) as an int >= 0.

    Raises
    ------
    SearchError
        Not a whole number, or negative.
    """
    return check_int(max_na, "max_na", 0, whole=True, error=SearchError)

ARX_SETTLE = 1e-6
"""An ARX impulse response is kept until its slowest pole has decayed to this share."""
ARX_MAX_LENGTH = 5000
"""Longest ARX impulse response kept (samples; an unstable or very slow denominator)."""

A1_ZERO = 1e-12
"""``|A(1)|`` at most this times ``sum |a_i|`` is a pole at z = 1 (an integrator): the
coefficients of ``ar = (0.3, 0.7)`` sum to 5.6e-17, not 0, in floating point."""

FEEDTHROUGH_DELAY = -1
"""The smallest channel delay: ``-1``, the first lag that acts is 0 (a same-sample,
direct-feedthrough term, MATLAB's ``nk = 0``); written only by fits that allow it."""

GENERAL = "general"
"""The name of the pooled (general) model of a :class:`ModelSet`, beside the experiments'."""


def _need(d: Mapping, key: str, where: str) -> Any:
    if not isinstance(d, Mapping):
        raise DataFileError(f"{where}: expected an object, got {type(d).__name__}")
    if key not in d:
        raise DataFileError(f"{where}: missing key {key!r}")
    return d[key]


def _number(x: Any, where: str) -> float:
    return check_real(x, where, error=DataFileError)


def _nonnegative(x: Any, where: str) -> float:
    return check_real(x, where, 0, error=DataFileError)


def _count(x: Any, where: str) -> int:
    return check_int(x, where, 0, error=DataFileError)


@dataclass(frozen=True)
class Channel:
    """One input channel of an output: delay ``d``, order ``M`` and ``M`` coefficients.

    Parameters
    ----------
    delay : int
        Subdelay d >= 0 in samples: the first lag that acts is ``d + 1``; ``-1``
        (:data:`FEEDTHROUGH_DELAY`): the first lag is 0 (direct feedthrough).
    order : int
        Suborder M >= 1 in samples (the effect interval).
    coefficients : tuple of float
        ``c_1 .. c_M`` in output units per input unit (e.g. pixel per A).
    """

    delay: int
    order: int
    coefficients: tuple[float, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "delay", check_int(self.delay, "delay",
                                                    FEEDTHROUGH_DELAY, whole=True,
                                                    error=ValueError))
        object.__setattr__(self, "order", check_int(self.order, "order", 1, whole=True,
                                                          error=ValueError))
        object.__setattr__(self, "coefficients", tuple(float(c) for c in self.coefficients))
        if len(self.coefficients) != self.order:
            raise ValueError(f"a channel of order {self.order} needs {self.order} "
                             f"coefficients, got {len(self.coefficients)}")

    @property
    def static_gain(self) -> float:
        """The static gain phi: the sum of the coefficients (output unit per input unit)."""
        return float(math.fsum(self.coefficients))

    @property
    def lags(self) -> range:
        """The lags that act, ``d+1 .. d+M`` (samples)."""
        return range(self.delay + 1, self.delay + self.order + 1)

    def impulse_response(self) -> np.ndarray:
        """The kernel ``g`` with ``g[m]`` the weight of ``u(k-m)``, length ``d+M+1``."""
        g = np.zeros(self.delay + self.order + 1)
        g[self.delay + 1:] = self.coefficients
        return g

    def to_dict(self) -> dict[str, Any]:
        return {"delay": self.delay, "order": self.order,
                "coefficients": list(self.coefficients)}

    @classmethod
    def from_dict(cls, d: Mapping, where: str = "channel") -> "Channel":
        coefs = _need(d, "coefficients", where)
        if not isinstance(coefs, list):
            raise DataFileError(f"{where}.coefficients: expected a list of numbers")
        try:
            return cls(delay=_need(d, "delay", where), order=_need(d, "order", where),
                       coefficients=tuple(_number(c, f"{where}.coefficients")
                                          for c in coefs))
        except (ValueError, TypeError) as e:
            raise DataFileError(f"{where}: {e}") from None


@dataclass(frozen=True)
class OutputModel:
    """The model of one output: its channels (one per input) and intercept ``b0``.

    Parameters
    ----------
    channels : mapping of str to Channel
        Keyed by input name, in input order.
    intercept : float or mapping of str to float
        ``b0`` in output units; for a pooled (general) model one per experiment.
    sigma : float, optional
        Residual standard deviation (the paper's root variance), output units.
    n_samples : int, optional
        Samples the model was fitted on.
    criterion : str, optional
        How the structure was chosen (``"bic"``, ``"ftest"``, ``"paper"``, ...).
    ar : tuple of float, optional
        ARX only: ``a_1 .. a_na``, the weights of ``y(k-1) .. y(k-na)`` (module
        docstring); None for a moving-average output (``()``: an ARX output with
        ``na = 0``).
    """

    channels: Mapping[str, Channel]
    intercept: float | Mapping[str, float] = 0.0
    sigma: float | None = None
    n_samples: int | None = None
    criterion: str | None = None
    ar: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if self.ar is not None:
            object.__setattr__(self, "ar", tuple(float(a) for a in self.ar))

    @property
    def inputs(self) -> tuple[str, ...]:
        return tuple(self.channels)

    @property
    def structure(self) -> dict[str, tuple[int, int]]:
        """``{input: (delay d, order M)}`` of every channel: the structure
        :func:`gtawid.ident.fit.fit_lagged` fits (:attr:`OutputFit.structure`'s form)."""
        return {i: (c.delay, c.order) for i, c in self.channels.items()}

    @property
    def na(self) -> int:
        """Output lags (0 for a moving-average output)."""
        return len(self.ar or ())

    @property
    def denominator(self) -> np.ndarray:
        """``A(q)`` as coefficients of ``q^0, q^-1, ..``: ``[1, -a_1, .., -a_na]``."""
        return np.r_[1.0, -np.asarray(self.ar or (), dtype=float)]

    def gain(self, input: str) -> float:
        """The static gain of the channel ``input``: ``B(1) / A(1)`` (the sum of the
        coefficients for a moving-average output), output unit per input unit."""
        return self.channels[input].static_gain / self._a_at_1()

    def pole_radius(self) -> float:
        """The largest magnitude of a root of ``A(q)`` (:attr:`denominator`): the free
        run diverges when it is >= 1; 0 for a moving average (no output lags)."""
        if not self.na:
            return 0.0
        return float(np.max(np.abs(np.roots(self.denominator))))

    def response_length(self) -> int:
        """Samples of the truncated impulse responses of an ARX output
        (:meth:`as_fir`): its longest channel lag + 1 plus the time its slowest pole
        ``rho = max |p|`` takes to decay to :data:`ARX_SETTLE` (``ln ARX_SETTLE / ln
        rho``), at most :data:`ARX_MAX_LENGTH`."""
        base = max(c.delay + c.order for c in self.channels.values()) + 1
        if not self.na:
            return base
        rho = self.pole_radius()
        if rho >= 1:
            return ARX_MAX_LENGTH
        tail = 0 if rho == 0 else int(math.ceil(math.log(ARX_SETTLE) / math.log(rho)))
        return int(min(ARX_MAX_LENGTH, base + tail))

    def as_fir(self) -> "OutputModel":
        """The moving-average form of this output: itself when it has no output lags;
        for ARX the impulse responses of ``q^-d B / A`` truncated at
        :meth:`response_length` samples (each channel keeps its delay), the intercept
        ``b0 / A(1)`` (the output level at the operating point) and ``sigma`` the
        standard deviation of the ARX noise ``e / A`` (white: its colour is lost)."""
        if not self.na:
            return self if self.ar is None else dataclasses.replace(self, ar=None)
        from scipy.signal import lfilter

        den, n = self.denominator, self.response_length()
        pulse = np.r_[1.0, np.zeros(n - 1)]
        chans = {}
        for u, ch in self.channels.items():
            h = lfilter(ch.impulse_response(), den, pulse)
            chans[u] = Channel(ch.delay, n - ch.delay - 1, tuple(h[ch.delay + 1:]))
        a1 = self._a_at_1()
        icpt = ({k: v / a1 for k, v in self.intercept.items()}
                if isinstance(self.intercept, Mapping) else float(self.intercept) / a1)
        sigma = (None if self.sigma is None else
                 float(self.sigma * np.sqrt(np.sum(lfilter([1.0], den, pulse) ** 2))))
        return OutputModel(chans, icpt, sigma, self.n_samples, self.criterion)

    @property
    def min_delay(self) -> int:
        """The smallest channel delay (samples): -1 when a channel acts at lag 0."""
        return min(c.delay for c in self.channels.values())

    @property
    def max_lag(self) -> int:
        """The longest lag of any channel, or of the output lags (samples)."""
        return max([c.delay + c.order for c in self.channels.values()] + [self.na])

    def intercept_for(self, experiment: str | None = None) -> float:
        """``b0`` for ``experiment`` (the only one when the intercept is a number)."""
        if isinstance(self.intercept, Mapping):
            if experiment not in self.intercept:
                raise GtawidError(f"no intercept for experiment {experiment!r}; "
                                  f"have {sorted(self.intercept)}")
            return float(self.intercept[experiment])
        return float(self.intercept)

    def level_for(self, experiment: str | None = None) -> float:
        """The output at the operating point (all input deviations 0): ``b0`` for
        ``experiment`` (:meth:`intercept_for`), over ``A(1)`` for ARX."""
        return self.intercept_for(experiment) / self._a_at_1()

    def _a_at_1(self) -> float:
        """``A(1)``, the sum of the denominator's coefficients (1 for a moving average).

        Raises
        ------
        GtawidError
            ``A(1) = 0`` (to :data:`A1_ZERO` of the coefficients' size): a pole at 1
            (an integrator) has no steady state.
        """
        if self.integrates():
            raise GtawidError("the model has a pole at z = 1 (an integrator, A(1) = 0): "
                              "it has no steady state (no static gain, no level at the "
                              "operating point to start a simulation from)")
        return float(math.fsum(self.denominator))

    def integrates(self) -> bool:
        """Whether ``A(1) = 0`` up to rounding (:data:`A1_ZERO` of the coefficients'
        size): a pole at z = 1, an integrator, with no steady state (False for a moving
        average)."""
        den = self.denominator
        return abs(math.fsum(den)) <= A1_ZERO * float(np.abs(den).sum())

    def predict(self, inputs: np.ndarray, intercept: float | None = None) -> np.ndarray:
        """Noise-free output for input deviations ``inputs`` of shape (n_inputs, n).

        Inputs before the first sample are taken at the operating point (deviation 0).

        Returns
        -------
        ndarray, shape (n,)
            Output in output units.
        """
        u = np.asarray(inputs, dtype=float)
        if u.ndim != 2 or u.shape[0] != len(self.channels):
            raise ValueError(f"inputs must have shape ({len(self.channels)}, n); "
                             f"got {u.shape}")
        if self.na:             # ARX: from the steady state b0 / A(1) of zero inputs
            from scipy.signal import lfilter

            den = self.denominator
            b0 = self.intercept_for(None) if intercept is None else intercept
            y = np.full(u.shape[1], float(b0) / self._a_at_1())
            for row, ch in zip(u, self.channels.values()):
                y += lfilter(ch.impulse_response(), den, row)
            return y
        return self.input_terms(u, intercept)

    def input_terms(self, u: np.ndarray, intercept: float | None) -> np.ndarray:
        """``b0 + sum_j B_j(q) u_j``: the intercept and every input channel's convolution
        (the moving average's output; the known part of an ARX equation).

        Parameters
        ----------
        u : ndarray, shape (n_inputs, n)
            Input deviations from the operating point (input units; zero before the
            first sample).
        intercept : float or None
            ``b0`` (output units); None: the model's.

        Returns
        -------
        ndarray, shape (n,)
            The terms in output units (no output lags applied).
        """
        n = u.shape[1]
        b0 = self.intercept_for(None) if intercept is None else intercept
        y = np.full(n, float(b0))
        for row, ch in zip(u, self.channels.values()):
            y += np.convolve(row, ch.impulse_response())[:n]
        return y

    def predict_ahead(self, inputs: np.ndarray, outputs: np.ndarray, k: int,
                      intercept: float | None = None) -> np.ndarray:
        """The ``k``-step-ahead prediction of the output from the measured ``outputs`` up
        to ``k`` samples before (ARX; a moving average's is its :meth:`predict`).

        Where a past output it needs precedes the record or is not measured (NaN), the
        prediction is the free run (:meth:`predict`).

        Parameters
        ----------
        inputs : ndarray, shape (n_inputs, n)
            Input deviations from the operating point (input units).
        outputs : ndarray, shape (n,)
            The measured output (output units; NaN where not measured).
        k : int >= 1
            Horizon (samples).
        intercept : float, optional
            ``b0`` (output units); default the model's.

        Returns
        -------
        ndarray, shape (n,)
        """
        free = self.predict(inputs, intercept)
        if not self.na:
            return free
        u = np.asarray(inputs, dtype=float)
        known = self.input_terms(u, intercept)
        targets = np.arange(k + self.na - 1, u.shape[1])
        out = free.copy()
        ahead = arx_kstep(np.asarray(outputs, dtype=float), known, np.asarray(self.ar),
                          targets, k)
        ok = np.isfinite(ahead)
        out[targets[ok]] = ahead[ok]
        return out

    def to_dict(self) -> dict[str, Any]:
        icpt = (dict(self.intercept) if isinstance(self.intercept, Mapping)
                else float(self.intercept))
        out = {"criterion": self.criterion, "n_samples": self.n_samples,
               "sigma": self.sigma, "intercept": icpt,
               "channels": {k: c.to_dict() for k, c in self.channels.items()}}
        if self.ar is not None:
            out["ar"] = {"na": self.na, "coefficients": list(self.ar)}
        return out

    @classmethod
    def from_dict(cls, d: Mapping, where: str = "output") -> "OutputModel":
        chans = _need(d, "channels", where)
        if not isinstance(chans, Mapping) or not chans:
            raise DataFileError(f"{where}.channels: expected a non-empty object")
        icpt = _need(d, "intercept", where)
        if isinstance(icpt, Mapping):
            icpt = {str(k): _number(v, f"{where}.intercept.{k}") for k, v in icpt.items()}
        else:
            icpt = _number(icpt, f"{where}.intercept")
        sigma = d.get("sigma")
        n = d.get("n_samples")
        return cls(channels={k: Channel.from_dict(v, f"{where}.channels.{k}")
                             for k, v in chans.items()},
                   intercept=icpt,
                   sigma=None if sigma is None else _nonnegative(sigma, f"{where}.sigma"),
                   n_samples=None if n is None else _count(n, f"{where}.n_samples"),
                   criterion=d.get("criterion"), ar=_ar(d, where))


def _ar(d: Mapping, where: str) -> tuple[float, ...] | None:
    """The output's ``ar`` entry ``{"na": n, "coefficients": [a_1 .. a_n]}``, or None."""
    if "ar" not in d:
        return None
    ar = d["ar"]
    coefs = _need(ar, "coefficients", f"{where}.ar")
    if not isinstance(coefs, list):
        raise DataFileError(f"{where}.ar.coefficients: expected a list of numbers")
    na = _count(_need(ar, "na", f"{where}.ar"), f"{where}.ar.na")
    if na != len(coefs):
        raise DataFileError(f"{where}.ar: na is {na} but {len(coefs)} coefficients given")
    return tuple(_number(c, f"{where}.ar.coefficients") for c in coefs)



def arx_kstep(y: np.ndarray, known: np.ndarray, a: np.ndarray, targets: np.ndarray,
              k: int, path: bool = False) -> np.ndarray:
    """k-step-ahead ARX predictions of ``y`` at ``targets``, feeding back predictions.

    Parameters
    ----------
    y : ndarray, shape (n,)
        The measured output.
    known : ndarray, shape (n,)
        The part known in advance at every sample: intercept plus the input terms.
    a : ndarray, shape (na,)
        Autoregressive coefficients (``a[i-1]`` multiplies ``y(k-i)``).
    targets : ndarray of int
        Samples ``s`` predicted from the origin ``s - k`` (needs ``s - k - na + 1 >= 0``).
    k : int
        Horizon (>= 1).
    path : bool, default False
        Also return the predictions on the way: of ``s - k + h`` for h = 1..k.

    Returns
    -------
    ndarray, shape (len(targets),), or (len(targets), k) with ``path``
        With ``path``, column ``h - 1`` is the ``h``-step prediction from the origin
        ``s - k`` (the last column the targets').

    Examples
    --------
    >>> y = np.array([1.0, 0.0, 0.0, 0.0])
    >>> arx_kstep(y, np.zeros(4), np.array([0.5]), np.array([3]), 3).tolist()
    [0.125]
    """
    origin = np.asarray(targets, dtype=int) - k
    if not a.size:                      # no output lags: the known part alone
        ahead = known[origin[:, None] + np.arange(1, k + 1)[None, :]]
        return ahead if path else ahead[:, -1]
    buf = y[origin[:, None] - np.arange(a.size)[None, :]]   # y(t), ..., y(t-na+1)
    ahead = []
    for h in range(1, k + 1):
        buf = np.column_stack([known[origin + h] + buf @ a, buf[:, :-1]])
        ahead.append(buf[:, 0])
    return np.column_stack(ahead) if path else ahead[-1]


@dataclass(frozen=True)
class MAModel:
    """A multi-output moving-average model: one :class:`OutputModel` per output.

    Parameters
    ----------
    outputs : mapping of str to OutputModel
        Keyed by output name (``depression``, ``width``); all share the same inputs.
    experiments : tuple of str
        The experiments it was fitted on (or describes).
    model_class : {"ma", "arx", "fir-kernel", "oe", "subspace"}
        The class (:data:`MODEL_CLASSES`); an ``arx`` or ``oe`` model's outputs carry
        ``ar`` (:data:`RATIONAL_CLASSES`; outputs without it get ``na = 0``), the others'
        do not.
    """

    outputs: Mapping[str, OutputModel]
    experiments: tuple[str, ...] = ()
    model_class: str = "ma"

    def __post_init__(self) -> None:
        if not self.outputs:
            raise ValueError("a model needs at least one output")
        ins = {m.inputs for m in self.outputs.values()}
        if len(ins) != 1:
            raise ValueError(f"all outputs must have the same inputs, got {sorted(ins)}")
        object.__setattr__(self, "experiments", tuple(self.experiments))
        if self.model_class not in MODEL_CLASSES:
            raise ValueError(f"model_class must be one of {', '.join(MODEL_CLASSES)}, "
                             f"got {self.model_class!r}")
        if self.model_class in RATIONAL_CLASSES:
            object.__setattr__(self, "outputs", {
                k: m if m.ar is not None else dataclasses.replace(m, ar=())
                for k, m in self.outputs.items()})
        else:
            bad = [k for k, m in self.outputs.items() if m.ar is not None]
            if bad:
                raise ValueError(f"output {bad[0]!r} has output lags (ar) but the model "
                                 f"class is {self.model_class!r}, not 'arx' or 'oe'")

    @property
    def inputs(self) -> tuple[str, ...]:
        return next(iter(self.outputs.values())).inputs

    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(self.outputs)

    def as_fir(self) -> "MAModel":
        """The moving-average form (:meth:`OutputModel.as_fir`) of every output: the model
        itself unless it is ARX (or OE or subspace, in the ARX form). What the plant simulation and
        the predictive controller (DMC, which is GPC on ``A, B`` with the disturbance
        filter ``T = A``) run on."""
        if self.model_class not in RATIONAL_CLASSES:
            return self
        return MAModel({k: m.as_fir() for k, m in self.outputs.items()}, self.experiments)

    def check_sampled_loop(self, who: str) -> None:
        """Refuse a model with a same-sample channel (delay -1, :data:`FEEDTHROUGH_DELAY`)
        for ``who``, a sampled loop (a controller, a recursive estimator on the
        controller's regressors): the input of sample ``k`` is decided from the outputs
        up to ``k``, so it cannot act on ``y(k)``; GPC needs every delay >= 0 (first lag
        >= 1).

        Raises
        ------
        GtawidError
            One line naming the output and input of a lag-0 channel.
        """
        for o, m in self.outputs.items():
            for u, ch in m.channels.items():
                if ch.delay < 0:
                    raise GtawidError(
                        f"{who}: channel {o} <- {u} acts at lag 0 (delay -1, a same-sample "
                        "term); a sampled loop cannot act on the same sample (GPC needs "
                        "delay >= 0, the first lag >= 1): fit the model without --min-lag 0")

    def static_gain(self) -> np.ndarray:
        """The static gain matrix Phi, shape (n_outputs, n_inputs), output per input unit
        (``B(1) / A(1)`` for ARX)."""
        return np.array([[m.gain(i) for i in self.inputs]
                         for m in self.outputs.values()])

    def predict(self, inputs: np.ndarray, experiment: str | None = None) -> np.ndarray:
        """Noise-free outputs, shape (n_outputs, n), for input deviations (n_inputs, n)."""
        return np.vstack([m.predict(inputs, m.intercept_for(experiment))
                          for m in self.outputs.values()])

    def to_dict(self) -> dict[str, Any]:
        out = {"experiments": list(self.experiments),
               "outputs": {k: m.to_dict() for k, m in self.outputs.items()}}
        if self.model_class != "ma":            # absent: "ma" (files written before)
            out["model_class"] = self.model_class
        return out

    @classmethod
    def from_dict(cls, d: Mapping, where: str = "model") -> "MAModel":
        outs = _need(d, "outputs", where)
        if not isinstance(outs, Mapping) or not outs:
            raise DataFileError(f"{where}.outputs: expected a non-empty object")
        exps = d.get("experiments", [])
        if not isinstance(exps, list):
            raise DataFileError(f"{where}.experiments: expected a list of names, got {exps!r}")
        try:
            return cls(outputs={k: OutputModel.from_dict(v, f"{where}.outputs.{k}")
                                for k, v in outs.items()},
                       experiments=tuple(str(e) for e in exps),
                       model_class=d.get("model_class", "ma"))
        except ValueError as e:
            raise DataFileError(f"{where}: {e}") from None


@dataclass(frozen=True)
class ModelSet:
    """The content of ``models.json``: named models and the operating point.

    Parameters
    ----------
    models : mapping of str to MAModel
        One per experiment (its name) and ``general`` for the pooled model.
    operating_point : mapping of str to float
        Input values the deviations refer to, e.g. ``{"current": 120.0, "arc_length": 3.0}``.
    extra : mapping
        Further keys kept as they are (diagnostics, search settings).
    """

    models: Mapping[str, MAModel]
    operating_point: Mapping[str, float]
    extra: Mapping[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        out = {"format": MODELS_FORMAT, "operating_point": dict(self.operating_point),
               "models": {k: m.to_dict() for k, m in self.models.items()}}
        out.update(self.extra)
        return out

    @classmethod
    def from_dict(cls, d: Mapping, where: str = "models.json") -> "ModelSet":
        fmt = _need(d, "format", where)
        if fmt != MODELS_FORMAT:
            raise DataFileError(f"{where}: format is {fmt!r}, expected {MODELS_FORMAT!r}")
        op = _need(d, "operating_point", where)
        if not isinstance(op, Mapping):
            raise DataFileError(f"{where}.operating_point: expected an object")
        models = _need(d, "models", where)
        if not isinstance(models, Mapping) or not models:
            raise DataFileError(f"{where}.models: expected a non-empty object")
        extra = {k: v for k, v in d.items()
                 if k not in ("format", "operating_point", "models")}
        return cls(models={k: MAModel.from_dict(v, f"{where}: models.{k}")
                           for k, v in models.items()},
                   operating_point={k: _number(v, f"{where}.operating_point.{k}")
                                    for k, v in op.items()},
                   extra=extra)
