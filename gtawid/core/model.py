"""The multi-input moving-average (FIR) model with per-channel delays, and models.json.

One output ``y`` of the process is modelled (the paper's Eqs. 6-7) as::

    y(k) = b0 + sum_c sum_{j=1..M_c} coefficients_c[j-1] * u_c(k - d_c - j) + e(k)

with ``u_c`` the input ``c`` in deviation from the operating point (A, mm), ``d_c`` the
channel's delay (samples) and ``M_c`` its order (the effect interval, samples). This
module owns these types (:class:`Channel`, :class:`OutputModel`, :class:`MAModel`), their
simulation, and the dict form of ``models.json`` (:class:`ModelSet`, ``gtawid.models/1``);
reading and writing the file is :mod:`gtawid.io.models`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gtawid.core.validate import check_int, check_real
from gtawid.errors import DataFileError, GtawidError

MODELS_FORMAT = "gtawid.models/1"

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
        Subdelay d >= 0 in samples: the first lag that acts is ``d + 1``.
    order : int
        Suborder M >= 1 in samples (the effect interval).
    coefficients : tuple of float
        ``c_1 .. c_M`` in output units per input unit (e.g. pixel per A).
    """

    delay: int
    order: int
    coefficients: tuple[float, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "delay", check_int(self.delay, "delay", 0, whole=True,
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
    """

    channels: Mapping[str, Channel]
    intercept: float | Mapping[str, float] = 0.0
    sigma: float | None = None
    n_samples: int | None = None
    criterion: str | None = None

    @property
    def inputs(self) -> tuple[str, ...]:
        return tuple(self.channels)

    @property
    def max_lag(self) -> int:
        """The longest lag of any channel (samples)."""
        return max(c.delay + c.order for c in self.channels.values())

    def intercept_for(self, experiment: str | None = None) -> float:
        """``b0`` for ``experiment`` (the only one when the intercept is a number)."""
        if isinstance(self.intercept, Mapping):
            if experiment not in self.intercept:
                raise GtawidError(f"no intercept for experiment {experiment!r}; "
                                  f"have {sorted(self.intercept)}")
            return float(self.intercept[experiment])
        return float(self.intercept)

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
        n = u.shape[1]
        b0 = self.intercept_for(None) if intercept is None else intercept
        y = np.full(n, float(b0))
        for row, ch in zip(u, self.channels.values()):
            y += np.convolve(row, ch.impulse_response())[:n]
        return y

    def to_dict(self) -> dict[str, Any]:
        icpt = (dict(self.intercept) if isinstance(self.intercept, Mapping)
                else float(self.intercept))
        return {"criterion": self.criterion, "n_samples": self.n_samples,
                "sigma": self.sigma, "intercept": icpt,
                "channels": {k: c.to_dict() for k, c in self.channels.items()}}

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
                   criterion=d.get("criterion"))


@dataclass(frozen=True)
class MAModel:
    """A multi-output moving-average model: one :class:`OutputModel` per output.

    Parameters
    ----------
    outputs : mapping of str to OutputModel
        Keyed by output name (``depression``, ``width``); all share the same inputs.
    experiments : tuple of str
        The experiments it was fitted on (or describes).
    """

    outputs: Mapping[str, OutputModel]
    experiments: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not self.outputs:
            raise ValueError("a model needs at least one output")
        ins = {m.inputs for m in self.outputs.values()}
        if len(ins) != 1:
            raise ValueError(f"all outputs must have the same inputs, got {sorted(ins)}")
        object.__setattr__(self, "experiments", tuple(self.experiments))

    @property
    def inputs(self) -> tuple[str, ...]:
        return next(iter(self.outputs.values())).inputs

    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(self.outputs)

    def static_gain(self) -> np.ndarray:
        """The static gain matrix Phi, shape (n_outputs, n_inputs), output per input unit."""
        return np.array([[m.channels[i].static_gain for i in self.inputs]
                         for m in self.outputs.values()])

    def predict(self, inputs: np.ndarray, experiment: str | None = None) -> np.ndarray:
        """Noise-free outputs, shape (n_outputs, n), for input deviations (n_inputs, n)."""
        return np.vstack([m.predict(inputs, m.intercept_for(experiment))
                          for m in self.outputs.values()])

    def to_dict(self) -> dict[str, Any]:
        return {"experiments": list(self.experiments),
                "outputs": {k: m.to_dict() for k, m in self.outputs.items()}}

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
                       experiments=tuple(str(e) for e in exps))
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
