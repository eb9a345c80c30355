"""Closed-loop scenarios (``experiments/scenarios.toml``): disturbances along the seam.

A :class:`Scenario` is a named list of :class:`Disturbance` profiles after the paper's
Figs. 13-19 (``gas-step``, ``gap-ramp``, ``heat-transfer``, ``arc-drift-gas-step``,
``tip-angle``, ``none``). Each profile is piecewise linear in time (s). For the
moving-average plants a disturbance becomes a :class:`~gtawid.io.paper.SeamProfile` and
acts through :func:`gtawid.sim.ma_plant.seam_effect` (a shift of b0 and a scale of the
moving-average part), or is added to an input (``adds_to``); the physics plant takes the
values themselves (:meth:`Scenario.physics_disturbances`). The sensitivities are
ASSUMPTIONS, documented in the TOML.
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
from gtawid.io.paper import SeamProfile, Sensitivity, _Fields, read_toml, data_file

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


@dataclass(frozen=True)
class Scenario:
    """A closed-loop scenario: its disturbances, manipulated inputs and event times."""

    name: str
    description: str
    figure: str
    disturbances: tuple[Disturbance, ...] = ()
    manipulated: tuple[str, ...] = INPUTS
    events: tuple[float, ...] = ()

    def physics_disturbances(self, n: int, period: float) -> dict[str, np.ndarray]:
        """Per-sample values ``{variable: array (n,)}`` for the physics plant."""
        t = np.arange(n) * period
        return {d.variable: d.at(t) for d in self.disturbances}

    def to_dict(self) -> dict:
        return {"name": self.name, "description": self.description, "figure": self.figure,
                "manipulated": list(self.manipulated), "events": list(self.events),
                "disturbances": [d.to_dict() for d in self.disturbances]}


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


def _load(p: Path) -> Mapping[str, Scenario]:
    top = read_toml(p, SCENARIOS_FORMAT, "the scenarios TOML")
    sec = top.sub("scenarios")
    return MappingProxyType({name: _scenario(sec.sub(name), name) for name in sec.table})


def _scenario(s: _Fields, name: str) -> Scenario:
    manipulated = tuple(s.table.get("manipulated", INPUTS))
    if not manipulated or any(m not in INPUTS for m in manipulated):
        raise s.fail("manipulated", f"a non-empty list of {', '.join(INPUTS)}",
                     list(manipulated))
    dist = tuple(_disturbance(f) for f in s.rows("disturbances")) \
        if "disturbances" in s.table else ()
    events = s.numbers("events") if "events" in s.table else ()
    return Scenario(name=name, description=s.text("description"), figure=s.text("figure"),
                    disturbances=dist, manipulated=manipulated, events=events)


def _disturbance(f: _Fields) -> Disturbance:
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
