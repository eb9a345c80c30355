"""The physics plant's constants as data: ``experiments/physics.toml`` into :class:`PhysicsParams`.

Every constant of :mod:`gtawid.sim.physics` (material, arc, process, noise, numerics and the
disturbance sensitivities) lives in the TOML with its source or reason written beside it;
this module reads it into one frozen dataclass and checks every field. A wrong field read
from a file raises :class:`~gtawid.errors.DataFileError` naming the file and the key
(``material.thickness must be a number > 0, got -1.0``); the same check on a dataclass
built in code (``dataclasses.replace(params, thickness=-1.0)``) raises
:class:`~gtawid.errors.PlantError` naming the field.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path
from collections.abc import Mapping
from typing import Any

from gtawid.errors import DataFileError, PlantError
from gtawid.io.paper import data_file

PHYSICS_FORMAT = "gtawid.physics/1"
DEFAULT_PATH = data_file("physics.toml")
"""The physics plant's TOML (package data of a wheel, else the checkout's, as the paper's)."""

PRESSURE_LAWS: tuple[str, ...] = ("exponential", "square")
BEAD_WIDTHS: tuple[str, ...] = ("peak", "widest")
"""How a bead's width is read from the field (:mod:`gtawid.sim.physics`): ``peak`` the
melt isotherm of each position's peak temperature (the running maximum), ``widest`` the
pool's widest section as it passed the position."""

# field -> (TOML section, TOML key, kind); kinds: "pos" number > 0, "nonneg" number >= 0,
# "num" any finite number, "int" int >= 1, "law" one of PRESSURE_LAWS, "bead" one of
# BEAD_WIDTHS, "grid" increasing
# numbers > 0, "posgrid" numbers > 0, "coef3" three numbers
_SCHEMA: dict[str, tuple[str, str, str]] = {
    "thickness": ("material", "thickness", "pos"),
    "conductivity": ("material", "conductivity", "pos"),
    "density": ("material", "density", "pos"),
    "specific_heat": ("material", "specific_heat", "pos"),
    "melting_temperature": ("material", "melting_temperature", "pos"),
    "solidification_lag": ("material", "solidification_lag", "nonneg"),
    "bead_width": ("material", "bead_width", "bead"),
    "ambient_temperature": ("material", "ambient_temperature", "pos"),
    "surface_tension": ("material", "surface_tension", "pos"),
    "gravity": ("material", "gravity", "nonneg"),
    "reference_current": ("arc", "reference_current", "pos"),
    "efficiency": ("arc", "efficiency", "pos"),
    "reference_arc_length": ("arc", "reference_arc_length", "pos"),
    "efficiency_arc_length": ("arc", "efficiency_arc_length", "num"),
    "voltage_offset": ("arc", "voltage_offset", "pos"),
    "voltage_gradient": ("arc", "voltage_gradient", "nonneg"),
    "voltage_current": ("arc", "voltage_current", "nonneg"),
    "sigma_arc_length": ("arc", "sigma_arc_length", "grid"),
    "sigma": ("arc", "sigma", "posgrid"),
    "sigma_current": ("arc", "sigma_current", "num"),
    "pressure_law": ("arc", "pressure_law", "law"),
    "pressure_coefficients": ("arc", "pressure_coefficients", "coef3"),
    "pressure_fraction": ("arc", "pressure_fraction", "nonneg"),
    "torch_speed": ("process", "torch_speed", "pos"),
    "period": ("process", "period", "pos"),
    "stripe_distance": ("process", "stripe_distance", "pos"),
    "first_measurement": ("process", "first_measurement", "nonneg"),
    "pixel_x": ("process", "pixel_x", "pos"),
    "pixel_y": ("process", "pixel_y", "pos"),
    "noise_depression": ("noise", "depression", "nonneg"),
    "noise_width": ("noise", "width", "nonneg"),
    "noise_back_width": ("noise", "back_width", "nonneg"),
    "history": ("numerics", "history", "pos"),
    "substeps": ("numerics", "substeps", "int"),
    "y_max": ("numerics", "y_max", "pos"),
    "y_step": ("numerics", "y_step", "pos"),
    "window_ahead": ("numerics", "window_ahead", "nonneg"),
    "window_behind": ("numerics", "window_behind", "pos"),
    "nodes_recent": ("numerics", "nodes_recent", "int"),
    "recent": ("numerics", "recent", "nonneg"),
    "nodes_middle": ("numerics", "nodes_middle", "int"),
    "middle": ("numerics", "middle", "nonneg"),
    "nodes_old": ("numerics", "nodes_old", "int"),
    "argon_reference": ("disturbances.argon_flow", "reference", "pos"),
    "argon_sigma": ("disturbances.argon_flow", "sigma", "num"),
    "argon_pressure": ("disturbances.argon_flow", "pressure", "num"),
    "argon_efficiency": ("disturbances.argon_flow", "efficiency", "num"),
    "tip_reference": ("disturbances.tip_angle", "reference", "pos"),
    "tip_sigma": ("disturbances.tip_angle", "sigma", "num"),
    "tip_pressure": ("disturbances.tip_angle", "pressure", "num"),
    "natural_gap": ("disturbances.gap", "natural", "nonneg"),
    "gap_lost": ("disturbances.gap", "lost", "fraction"),
    "gap_bridge": ("disturbances.gap", "bridge", "fraction"),
    "fixture_fraction": ("disturbances.heat_loss", "fixture_fraction", "pos"),
    "contact_conductance": ("disturbances.heat_loss", "contact_conductance", "nonneg"),
    "seam_heat_share": ("disturbances.heat_loss", "seam_share", "fraction"),
}

_OPTIONAL = {"solidification_lag": 0.0, "voltage_current": 0.0, "seam_heat_share": 1.0,
             "bead_width": "peak", "gap_bridge": 0.0}
"""Keys a file may omit (added after format 1 was first written), with their value then."""

_EXPECTED = {"pos": "a number > 0", "nonneg": "a number >= 0", "num": "a finite number",
             "int": "an int >= 1", "fraction": "a number in [0, 1]", "law": f"one of {', '.join(PRESSURE_LAWS)}",
             "bead": f"one of {', '.join(BEAD_WIDTHS)}",
             "grid": "at least two increasing numbers > 0", "posgrid": "numbers > 0",
             "coef3": "three finite numbers"}


def _finite(v: Any) -> bool:
    return (isinstance(v, (int, float)) and not isinstance(v, bool)
            and math.isfinite(v))


def _valid(kind: str, v: Any) -> bool:
    if kind == "int":
        return isinstance(v, int) and not isinstance(v, bool) and v >= 1
    if kind in ("law", "bead"):
        return v in (PRESSURE_LAWS if kind == "law" else BEAD_WIDTHS)
    if kind in ("grid", "posgrid", "coef3"):
        if not isinstance(v, (tuple, list)) or not all(_finite(x) for x in v):
            return False
        if kind == "coef3":
            return len(v) == 3
        ok = len(v) >= 1 and all(x > 0 for x in v)
        return ok and (kind == "posgrid" or (len(v) >= 2 and all(
            b > a for a, b in zip(v, v[1:]))))
    if not _finite(v):
        return False
    return {"pos": v > 0, "nonneg": v >= 0, "num": True, "fraction": 0 <= v <= 1}[kind]


@dataclass(frozen=True)
class PhysicsParams:
    """The constants of the physics plant, in the units of ``experiments/physics.toml``.

    Lengths in mm, times in s, temperatures in K, power in W, current in A. The values
    live only in the TOML (:func:`load_physics`), which gives each constant's source or
    reason; :attr:`alpha` and :attr:`rho_c` are derived.

    Raises
    ------
    PlantError
        A field out of range (``thickness must be a number > 0, got -1.0``), ``sigma`` not
        as long as ``sigma_arc_length``, or numerics that cannot resolve the stripe.
    """

    thickness: float
    conductivity: float
    density: float
    specific_heat: float
    melting_temperature: float
    ambient_temperature: float
    surface_tension: float
    gravity: float
    reference_current: float
    efficiency: float
    reference_arc_length: float
    efficiency_arc_length: float
    voltage_offset: float
    voltage_gradient: float
    sigma_arc_length: tuple[float, ...]
    sigma: tuple[float, ...]
    sigma_current: float
    pressure_law: str
    pressure_coefficients: tuple[float, float, float]
    pressure_fraction: float
    torch_speed: float
    period: float
    stripe_distance: float
    first_measurement: float
    pixel_x: float
    pixel_y: float
    noise_depression: float
    noise_width: float
    noise_back_width: float
    history: float
    substeps: int
    y_max: float
    y_step: float
    window_ahead: float
    window_behind: float
    nodes_recent: int
    recent: float
    nodes_middle: int
    middle: float
    nodes_old: int
    argon_reference: float
    argon_sigma: float
    argon_pressure: float
    argon_efficiency: float
    tip_reference: float
    tip_sigma: float
    tip_pressure: float
    natural_gap: float
    gap_lost: float
    fixture_fraction: float
    contact_conductance: float
    solidification_lag: float = 0.0
    voltage_current: float = 0.0
    seam_heat_share: float = 1.0
    bead_width: str = "peak"
    gap_bridge: float = 0.0

    def __post_init__(self) -> None:
        self.check(lambda name: name, PlantError)

    def check(self, name_of, error: type[Exception]) -> None:
        """Raise ``error`` naming the first bad field by ``name_of(field)``."""
        for f, (_, _, kind) in _SCHEMA.items():
            v = getattr(self, f)
            if not _valid(kind, v):
                raise error(f"{name_of(f)} must be {_EXPECTED[kind]}, got {v!r}")
        if len(self.sigma) != len(self.sigma_arc_length):
            raise error(f"{name_of('sigma')} must have one value per "
                        f"{name_of('sigma_arc_length')} ({len(self.sigma_arc_length)}), "
                        f"got {len(self.sigma)}")
        if self.stripe_distance <= self.window_behind + self.torch_speed * self.period:
            raise error(f"{name_of('window_behind')} must be below "
                        f"{name_of('stripe_distance')} - torch_speed * period "
                        f"({self.stripe_distance - self.torch_speed * self.period:g} mm), "
                        f"got {self.window_behind!r}")
        if self.melting_temperature <= self.ambient_temperature:
            raise error(f"{name_of('melting_temperature')} must be above "
                        f"{name_of('ambient_temperature')} ({self.ambient_temperature:g} K),"
                        f" got {self.melting_temperature!r}")

    @property
    def rho_c(self) -> float:
        """Volumetric heat capacity rho * c_p (J/(m^3 K))."""
        return self.density * self.specific_heat

    @property
    def sink_rate(self) -> float:
        """The fixture's heat-sink rate beta = H / (rho c_p d) (1/s) at normal heat transfer."""
        return self.contact_conductance / (self.rho_c * self.thickness * 1e-3)

    @property
    def alpha(self) -> float:
        """Thermal diffusivity k / (rho c_p) (m^2/s)."""
        return self.conductivity / self.rho_c

    def replace(self, **changes: Any) -> "PhysicsParams":
        """A copy with ``changes`` (checked)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The fields as the TOML's sections, JSON-able (lists for tuples)."""
        out: dict[str, Any] = {"format": PHYSICS_FORMAT}
        for f, (section, key, _) in _SCHEMA.items():
            v = getattr(self, f)
            node = out
            for part in section.split("."):
                node = node.setdefault(part, {})
            node[key] = list(v) if isinstance(v, tuple) else v
        return out

    @classmethod
    def from_dict(cls, doc: dict[str, Any], file: str = "physics parameters"
                  ) -> "PhysicsParams":
        """Read the TOML's sections; errors name ``file`` and the key."""
        def where(f: str) -> str:
            section, key, _ = _SCHEMA[f]
            return f"{section}.{key}"

        if doc.get("format") != PHYSICS_FORMAT:
            raise DataFileError(f"{file}: format must be {PHYSICS_FORMAT!r}, "
                                f"got {doc.get('format')!r}")
        known = {"format"} | {f"{section}.{key}" for section, key, _ in _SCHEMA.values()}
        unknown = [k for k in flat_keys(doc) if k not in known]
        if unknown:             # a typo would otherwise leave its constant at the default
            raise DataFileError(f"{file}: unknown key {', '.join(map(repr, unknown))} (the "
                                f"keys are those of experiments/physics.toml)")
        values: dict[str, Any] = {}
        for f, (section, key, kind) in _SCHEMA.items():
            node: Any = doc
            for part in section.split("."):
                node = node.get(part) if isinstance(node, dict) else None
            if isinstance(node, dict) and key not in node and f in _OPTIONAL:
                values[f] = _OPTIONAL[f]     # a key added later: older files keep loading
                continue
            if not isinstance(node, dict) or key not in node:
                raise DataFileError(f"{file}: {where(f)} is missing "
                                    f"(expected {_EXPECTED[kind]})")
            v = node[key]
            values[f] = tuple(v) if isinstance(v, list) else v
        params = object.__new__(cls)  # check with the file's names before __post_init__
        for f, v in values.items():
            object.__setattr__(params, f, v)
        params.check(lambda f: f"{file}: {where(f)}", DataFileError)
        return cls(**values)


def flat_keys(doc: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """The values of a constants document (the TOML's tables, or
    :meth:`PhysicsParams.to_dict`) by dotted key, ``"disturbances.gap.bridge"``.

    >>> flat_keys({"format": "f", "arc": {"sigma": [1], "x": {"y": 2}}})
    {'format': 'f', 'arc.sigma': [1], 'arc.x.y': 2}
    """
    out: dict[str, Any] = {}
    for name, v in doc.items():
        if isinstance(v, Mapping):
            out.update(flat_keys(v, f"{prefix}{name}."))
        else:
            out[f"{prefix}{name}"] = v
    return out


def load_physics(path: str | os.PathLike | None = None) -> PhysicsParams:
    """Read ``experiments/physics.toml`` (or ``path``) into checked :class:`PhysicsParams`.

    Raises
    ------
    DataFileError
        The file is missing, not TOML, of another format, or a key is missing or bad.

    Examples
    --------
    >>> p = load_physics()
    >>> p.thickness, round(p.alpha * 1e6, 2)
    (3.0, 5.27)
    """
    return _load_default() if path is None else _load(Path(path))


@functools.cache
def _load_default() -> PhysicsParams:
    return _load(DEFAULT_PATH)


def _load(p: Path) -> PhysicsParams:
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DataFileError(f"{p}: no such physics parameter file") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise DataFileError(f"{p}: not a valid TOML file ({e})") from None
    return PhysicsParams.from_dict(doc, str(p))
