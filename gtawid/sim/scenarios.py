"""Closed-loop scenarios (``experiments/scenarios.toml``): disturbances along the seam.

A :class:`Scenario` is a named list of :class:`Disturbance` profiles after the paper's
Figs. 13-19 (``gas-step``, ``gap-ramp``, ``heat-transfer``, ``arc-drift-gas-step``,
``tip-angle``, ``none``). Each profile is piecewise linear in time (s). For the
moving-average plants a disturbance becomes a :class:`~gtawid.io.paper.SeamProfile` and
acts through :func:`gtawid.sim.ma_plant.seam_effect` (a shift of b0 and a scale of the
moving-average part), or is added to an input (``adds_to``); the physics plant takes the
values themselves (:meth:`Scenario.physics_disturbances`). The sensitivities are
ASSUMPTIONS, documented in the TOML.

Camera faults (the TOML's ``[faults]``) are options of any scenario
(:meth:`Scenario.with_faults`): a :class:`Fault` corrupts what the controller is given,
not the weld; :class:`FaultySensor` applies a scenario's faults to the measurements
sample by sample: ``dropout`` (no measurement: NaN), ``spike`` (the measurement
``size`` sigma off) and ``frozen`` (the camera repeats its last frame).
"""

from __future__ import annotations

import functools
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import numpy as np

from gtawid import INPUTS, OUTPUTS
from gtawid.errors import ControlError
from gtawid.io.paper import SeamProfile, Sensitivity, Fields, read_toml, data_file

SCENARIOS_FORMAT = "gtawid.scenarios/1"
DEFAULT_PATH = data_file("scenarios.toml")


@dataclass(frozen=True)
class Disturbance:
    """One welding condition varying along the seam (ASSUMPTION, see the TOML).

    Attributes
    ----------
    variable, unit : str
        The physics plant's name of the condition and its unit.
    reference : float
        The value at which the moving-average plant is unchanged.
    time, value : tuple of float
        The profile's points (s, unit), held before the first and past the last.
    sensitivity : mapping of str to Sensitivity, or None
        Per output: b0 shift and relative gain change per unit of ``value - reference``.
    adds_to : str or None
        An input the value is added to (MA plants), e.g. ``"arc_length"``.
    """

    variable: str
    unit: str
    reference: float
    time: tuple[float, ...]
    value: tuple[float, ...]
    sensitivity: Mapping[str, Sensitivity] | None = None
    adds_to: str | None = None

    def at(self, t: np.ndarray) -> np.ndarray:
        """The value at times ``t`` (s)."""
        return np.interp(np.asarray(t, float), self.time, self.value)

    def seam_profile(self, torch_speed: float) -> SeamProfile:
        """The profile as a seam profile over travel distance (mm) for the MA plant."""
        dist = tuple(torch_speed * t for t in self.time)
        if len(dist) == 1:
            dist, val = (dist[0], dist[0] + 1.0), (self.value[0], self.value[0])
        else:
            val = self.value
        return SeamProfile(experiment="scenario", variable=self.variable, unit=self.unit,
                           reference=self.reference, distance=dist, value=val,
                           sensitivity=self.sensitivity, note="")

    def to_dict(self) -> dict:
        return {"variable": self.variable, "unit": self.unit, "reference": self.reference,
                "time": list(self.time), "value": list(self.value),
                "sensitivity": None if self.sensitivity is None else
                {k: vars(s) for k, s in self.sensitivity.items()},
                "adds_to": self.adds_to}


FAULT_KINDS = ("dropout", "spike", "frozen")
"""The camera faults :class:`Fault` knows."""


@dataclass(frozen=True)
class Fault:
    """A fault of the camera from ``start`` for ``duration`` seconds (see the TOML).

    Attributes
    ----------
    name, kind, description : str
        ``kind`` one of :data:`FAULT_KINDS`.
    start, duration : float
        Seconds; the samples with ``start <= t < start + duration`` are faulty.
    outputs : tuple of str
        The outputs it corrupts (a dropout or a frozen frame: every output).
    size : float
        ``spike``: the offset in sigmas of the output's measurement noise (0 otherwise).
    """

    name: str
    kind: str
    description: str
    start: float
    duration: float
    outputs: tuple[str, ...] = OUTPUTS
    size: float = 0.0

    @property
    def end(self) -> float:
        return self.start + self.duration

    def samples(self, t: np.ndarray) -> np.ndarray:
        """The faulty samples of the times ``t`` (s), a boolean mask."""
        t = np.asarray(t, float)
        return (t >= self.start) & (t < self.end)

    def to_dict(self) -> dict:
        return {"name": self.name, "kind": self.kind, "description": self.description,
                "start": self.start, "duration": self.duration,
                "outputs": list(self.outputs), "size": self.size}


class FaultySensor:
    """The measurements as a faulty camera gives them: :meth:`read` takes the plant's
    measurement at sample k and returns what the controller sees.

    Parameters
    ----------
    faults : sequence of Fault
    period : float
        Sampling period (s).
    sigma : sequence of float
        Noise sigma per output of ``names`` (the size unit of a spike).
    names : sequence of str
        The rows of the measurement (outputs a fault names that are not rows are ignored).
    """

    def __init__(self, faults, period: float, sigma, names=OUTPUTS) -> None:
        self.faults = tuple(faults)
        self.period = float(period)
        self.sigma = np.asarray(sigma, float)
        self.names = tuple(names)
        self.reset()

    def reset(self) -> None:
        self._last: np.ndarray | None = None
        self.counts = {f.kind: 0 for f in self.faults}

    def read(self, k: int, y: np.ndarray) -> np.ndarray:
        y = np.array(y, float)
        t = k * self.period
        frame = y.copy()
        for f in self.faults:
            if not f.samples(t):
                continue
            rows = [self.names.index(o) for o in f.outputs if o in self.names]
            self.counts[f.kind] += 1
            if f.kind == "dropout":
                frame[rows] = np.nan
            elif f.kind == "frozen":
                frame[:] = np.nan if self._last is None else self._last
            else:
                frame[rows] = frame[rows] + f.size * self.sigma[rows]
        self._last = frame.copy()
        return frame


@dataclass(frozen=True)
class Scenario:
    """A closed-loop scenario: its disturbances, manipulated inputs, event times and
    camera faults (none unless :meth:`with_faults` adds them)."""

    name: str
    description: str
    figure: str
    disturbances: tuple[Disturbance, ...] = ()
    manipulated: tuple[str, ...] = INPUTS
    events: tuple[float, ...] = ()
    faults: tuple[Fault, ...] = ()

    def with_faults(self, names, faults: Mapping[str, Fault] | None = None) -> "Scenario":
        """This scenario with the camera faults called ``names`` (:func:`load_faults`);
        an unknown name is a :class:`ControlError`."""
        faults = load_faults() if faults is None else faults
        bad = [n for n in names if n not in faults]
        if bad:
            raise ControlError(f"fault must be one of {', '.join(faults)}, got {bad[0]!r}")
        from dataclasses import replace

        return replace(self, faults=self.faults + tuple(faults[n] for n in names))

    def physics_disturbances(self, n: int, period: float) -> dict[str, np.ndarray]:
        """Per-sample values ``{variable: array (n,)}`` for the physics plant."""
        t = np.arange(n) * period
        return {d.variable: d.at(t) for d in self.disturbances}

    def to_dict(self) -> dict:
        return {"name": self.name, "description": self.description, "figure": self.figure,
                "manipulated": list(self.manipulated), "events": list(self.events),
                "disturbances": [d.to_dict() for d in self.disturbances],
                "faults": [f.to_dict() for f in self.faults]}


def load_scenarios(path: str | os.PathLike | None = None) -> Mapping[str, Scenario]:
    """Read and validate the scenarios TOML (default ``experiments/scenarios.toml``).

    Raises
    ------
    DataFileError
        Missing file, bad TOML, or a field of the wrong type (the message names it).

    Examples
    --------
    >>> sc = load_scenarios()
    >>> list(sc)[:3], sc["gas-step"].events
    (['none', 'gas-step', 'gap-ramp'], (53.0,))
    """
    if path is None:
        return _default()
    return _load(Path(path))


@functools.lru_cache(maxsize=1)
def _default() -> Mapping[str, Scenario]:
    return _load(DEFAULT_PATH)


def scenario(name: str, scenarios: Mapping[str, Scenario] | None = None) -> Scenario:
    """The scenario called ``name``; an unknown name is a :class:`ControlError`."""
    scenarios = load_scenarios() if scenarios is None else scenarios
    if name not in scenarios:
        raise ControlError(f"scenario must be one of {', '.join(scenarios)}, got {name!r}")
    return scenarios[name]


def load_faults(path: str | os.PathLike | None = None) -> Mapping[str, Fault]:
    """The camera faults of the scenarios TOML (its ``[faults]`` table; none without one).

    >>> f = load_faults()
    >>> list(f), f["spike"].size
    (['dropout', 'spike', 'frozen'], 10.0)
    """
    top = read_toml(Path(path) if path is not None else DEFAULT_PATH, SCENARIOS_FORMAT,
                    "the scenarios TOML")
    if "faults" not in top.table:
        return MappingProxyType({})
    sec = top.sub("faults")
    return MappingProxyType({name: _fault(sec.sub(name), name) for name in sec.table})


def _fault(f: Fields, name: str) -> Fault:
    kind = f.text("kind")
    if kind not in FAULT_KINDS:
        raise f.fail("kind", f"one of {', '.join(FAULT_KINDS)}", kind)
    outputs = tuple(f.table.get("outputs", OUTPUTS))
    if not outputs or any(o not in OUTPUTS for o in outputs):
        raise f.fail("outputs", f"a non-empty list of {', '.join(OUTPUTS)}", list(outputs))
    if kind in ("dropout", "frozen") and outputs != OUTPUTS:
        raise f.fail("outputs", f"every output ({kind}: the camera gives no new frame)",
                     list(outputs))
    size = f.number("size") if kind == "spike" else 0.0
    return Fault(name=name, kind=kind, description=f.text("description"),
                 start=f.number("start"), duration=f.number("duration", positive=True),
                 outputs=outputs, size=size)


def _load(p: Path) -> Mapping[str, Scenario]:
    top = read_toml(p, SCENARIOS_FORMAT, "the scenarios TOML")
    sec = top.sub("scenarios")
    return MappingProxyType({name: _scenario(sec.sub(name), name) for name in sec.table})


def _scenario(s: Fields, name: str) -> Scenario:
    manipulated = tuple(s.table.get("manipulated", INPUTS))
    if not manipulated or any(m not in INPUTS for m in manipulated):
        raise s.fail("manipulated", f"a non-empty list of {', '.join(INPUTS)}",
                     list(manipulated))
    dist = tuple(_disturbance(f) for f in s.rows("disturbances")) \
        if "disturbances" in s.table else ()
    events = s.numbers("events") if "events" in s.table else ()
    return Scenario(name=name, description=s.text("description"), figure=s.text("figure"),
                    disturbances=dist, manipulated=manipulated, events=events)


def _disturbance(f: Fields) -> Disturbance:
    time = f.numbers("time")
    value = f.numbers("value", len(time))
    if not time or any(b <= a for a, b in zip(time, time[1:])):
        raise f.fail("time", "a non-empty list of strictly increasing times (s)", list(time))
    sens = None
    if "sensitivity" in f.table:
        sens = MappingProxyType({o: Sensitivity(**{k: f.sub("sensitivity").sub(o).number(k)
                                                   for k in ("intercept", "gain")})
                                 for o in OUTPUTS})
    adds_to = f.table.get("adds_to")
    if adds_to is not None and adds_to not in INPUTS:
        raise f.fail("adds_to", f"one of {', '.join(INPUTS)}", adds_to)
    return Disturbance(variable=f.text("variable"), unit=f.text("unit"),
                       reference=f.number("reference"), time=time, value=value,
                       sensitivity=sens, adds_to=adds_to)
