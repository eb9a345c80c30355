"""The paper as data: ``experiments/paper1996.toml`` loaded into typed, frozen dataclasses.

An installed package reads the copy shipped as package data (:data:`DEFAULT_PATH`).

Zhang, Kovacevic & Wu (1996) print the process constants (Sections 2 and 4), the six
welding conditions (Table 1), the twelve individual subsystem models (Table 2), the general
model (Eq. 8) and the static and relative gain matrices (Section 7). The TOML keeps every
value as printed; where a careful reading of the scan gives a correction, the
corrected value sits beside the printed one and the row is flagged. :func:`load_paper`
validates every field: a wrong or missing one raises :class:`~gtawid.errors.DataFileError`
naming the file, the field and what was expected.

The TOML also holds the seam profiles the plant uses for experiments 4 and 5
(:class:`SeamProfile`); they are ASSUMPTIONS, not the paper's numbers.
"""

from __future__ import annotations

import functools
import os
import tomllib
from collections.abc import Mapping
from types import MappingProxyType
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gtawid import INPUTS, OUTPUTS
from gtawid.errors import DataFileError
from gtawid.core.model import Channel, MAModel, OutputModel
from gtawid.core.validate import is_int, is_real
from gtawid.io.shipped import PAPER_FORMAT, data_file  # noqa: F401 (also read from here)

if TYPE_CHECKING:  # pandas is imported where a frame is built: quick start-up
    import pandas as pd

    from gtawid.core.process import Process

DEFAULT_PATH = data_file("paper1996.toml")
"""The paper's TOML read by :func:`load_paper` when no path is given."""


class Fields:
    """Typed reads from one TOML table; every error names the file, the field and the need."""

    def __init__(self, file: str, where: str, table: Any) -> None:
        if not isinstance(table, dict):
            raise DataFileError(f"{file}: {where} must be a table, got {table!r}")
        self.file, self.where, self.table = file, where, table

    def path(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def fail(self, key: str, expected: str, got: Any) -> DataFileError:
        return DataFileError(f"{self.file}: {self.path(key)} must be {expected}, got {got!r}")

    def raw(self, key: str, expected: str) -> Any:
        if key not in self.table:
            raise DataFileError(f"{self.file}: {self.path(key)} is missing "
                                f"(expected {expected})")
        return self.table[key]

    def sub(self, key: str) -> "Fields":
        return Fields(self.file, self.path(key), self.raw(key, "a table"))

    def rows(self, key: str) -> list["Fields"]:
        value = self.raw(key, "an array of tables")
        if not isinstance(value, list):
            raise self.fail(key, "an array of tables", value)
        return [Fields(self.file, f"{self.path(key)}[{i}]", v) for i, v in enumerate(value)]

    def integer(self, key: str, minimum: int) -> int:
        value = self.raw(key, f"an int >= {minimum}")
        if not is_int(value) or value < minimum:
            raise self.fail(key, f"an int >= {minimum}", value)
        return value

    def number(self, key: str, positive: bool = False) -> float:
        expected = "a number > 0" if positive else "a number"
        return _number(self.raw(key, expected), positive, lambda v: self.fail(key, expected, v))

    def text(self, key: str) -> str:
        value = self.raw(key, "a string")
        if not isinstance(value, str):
            raise self.fail(key, "a string", value)
        return value

    def numbers(self, key: str, length: int | None = None) -> tuple[float, ...]:
        expected = "a list of numbers" + ("" if length is None else f" of length {length}")
        value = self.raw(key, expected)
        if not isinstance(value, list) or (length is not None and len(value) != length):
            raise self.fail(key, expected, value)
        return tuple(_number(v, False, lambda _: self.fail(key, expected, value)) for v in value)

    def interval(self, key: str) -> tuple[float, float]:
        lo, hi = self.numbers(key, 2)
        if not lo < hi:
            raise self.fail(key, "[low, high] with low < high", [lo, hi])
        return lo, hi

    def per_name(self, key: str, names: tuple[str, ...], read: str) -> dict[str, Any]:
        """A table keyed exactly by ``names``; each value read with method ``read``."""
        sub = self.sub(key)
        extra = sorted(set(sub.table) - set(names))
        if extra:
            raise sub.fail(extra[0], f"one of {', '.join(names)} (unknown key)", extra[0])
        return {n: getattr(sub, read)(n) for n in names}


def _number(value: Any, positive: bool, fail) -> float:
    if not is_real(value) or (positive and value <= 0):
        raise fail(value)
    return float(value)


@dataclass(frozen=True)
class Condition:
    """One welding condition of Table 1.

    Parameters
    ----------
    name : str
        Experiment number ``"1"``..``"6"``.
    position : str
        ``"bead-on-plate"`` or ``"butt"``.
    gap : str
        ``"none"``, ``"natural"`` (plates slit and placed together) or ``"0.5 mm"``.
    argon_flow : float or str
        Shielding gas flow in l/min, or ``"varying"`` (Fig. 6, experiment 4).
    heat_transfer : str
        ``"normal"`` or ``"disturbed"`` (holes and asbestos cloth, experiment 5).
    tip_angle : float
        Electrode tip angle in deg.
    """

    name: str
    position: str
    gap: str
    argon_flow: float | str
    heat_transfer: str
    tip_angle: float

    def to_dict(self) -> dict[str, Any]:
        return {"position": self.position, "gap": self.gap, "argon_flow": self.argon_flow,
                "heat_transfer": self.heat_transfer, "tip_angle": self.tip_angle}


@dataclass(frozen=True)
class Correction:
    """A printed coefficient and the value used instead (in the printed unit).

    ``j`` is the paper's 1-based coefficient index b(j) of channel ``input``.
    """

    input: str
    j: int
    printed: float
    value: float
    note: str


@dataclass(frozen=True)
class Flag:
    """A doubtful reading kept as printed: the row field it concerns and why."""

    field: str
    note: str


@dataclass(frozen=True)
class Illegible:
    """An Eq. 8 coefficient with lost digits: the legible pattern and the value used.

    ``printed`` has ``?`` for each lost digit (``"0.0?49"``); ``j`` is 1-based.
    """

    input: str
    j: int
    printed: str
    value: float
    note: str


@dataclass(frozen=True)
class Table2Row:
    """One subsystem row of Table 2: an output of one experiment's individual model.

    The mappings are read-only (``types.MappingProxyType``).

    Parameters
    ----------
    output, experiment : str
        Output name and experiment number.
    delay, order : mapping of str to int
        Per input: the subdelay d and suborder M (samples).
    intercept : float
        b10 or b20 (output units: pixel_y, pixel_x).
    printed_coefficients : mapping of str to tuple of float
        Per input, the coefficients as printed, in the printed unit.
    scale : mapping of str to float
        Per input, the printed unit in model units (1e-2 for b11).
    printed_static_gain : mapping of str to float
        The printed phi per input (output units per A or per mm).
    sigma : float
        The printed root variance of the residual (output units).
    corrections, flags : tuple
        Corrections applied to the printed coefficients; doubtful readings kept.
    """

    output: str
    experiment: str
    delay: Mapping[str, int]
    order: Mapping[str, int]
    intercept: float
    printed_coefficients: Mapping[str, tuple[float, ...]]
    scale: Mapping[str, float]
    printed_static_gain: Mapping[str, float]
    sigma: float
    corrections: tuple[Correction, ...] = ()
    flags: tuple[Flag, ...] = ()

    @property
    def corrected(self) -> bool:
        """True when a correction changes a printed coefficient."""
        return bool(self.corrections)

    @property
    def flagged(self) -> bool:
        """True when the row has a correction or a doubtful reading."""
        return bool(self.corrections or self.flags)

    def channel(self, input: str, corrected: bool = True) -> Channel:
        """The channel of ``input`` in model units, with the corrections or as printed."""
        values = list(self.printed_coefficients[input])
        for c in self.corrections if corrected else ():
            if c.input == input:
                values[c.j - 1] = c.value
        return Channel(self.delay[input], self.order[input],
                       tuple(v * self.scale[input] for v in values))

    def coefficient_sum(self, input: str, corrected: bool = True) -> float:
        """The static gain computed from the coefficients (output units per input unit)."""
        return self.channel(input, corrected).static_gain

    def output_model(self, corrected: bool = True) -> OutputModel:
        """This row as an :class:`OutputModel` (intercept, sigma; criterion ``"paper"``)."""
        return OutputModel(channels={i: self.channel(i, corrected) for i in self.order},
                           intercept=self.intercept, sigma=self.sigma, criterion="paper")

    def to_dict(self) -> dict[str, Any]:
        return {"output": self.output, "experiment": self.experiment,
                "delay": dict(self.delay), "order": dict(self.order),
                "intercept": self.intercept,
                "printed_coefficients": {k: list(v) for k, v in
                                         self.printed_coefficients.items()},
                "scale": dict(self.scale),
                "printed_static_gain": dict(self.printed_static_gain),
                "sigma": self.sigma,
                "corrections": [vars(c) for c in self.corrections],
                "flags": [vars(f) for f in self.flags]}


@dataclass(frozen=True)
class Sensitivity:
    """How one output follows a seam variable v (ASSUMPTION, see the TOML).

    ``intercept``: shift of b0 per unit of v (output units); ``gain``: relative change
    of all the output's coefficients per unit of v.
    """

    intercept: float
    gain: float


@dataclass(frozen=True)
class SeamProfile:
    """A slowly varying welding condition along the seam of one experiment (ASSUMPTION).

    The value is piecewise linear in the electrode's travel distance (mm) through
    ``(distance, value)``; at ``reference`` the plant is exactly the Table 2 model.
    """

    experiment: str
    variable: str
    unit: str
    reference: float
    distance: tuple[float, ...]
    value: tuple[float, ...]
    sensitivity: Mapping[str, Sensitivity]
    note: str

    def at(self, distance: np.ndarray) -> np.ndarray:
        """The variable at travel distances ``distance`` (mm), held past the last point."""
        return np.interp(np.asarray(distance, dtype=float), self.distance, self.value)

    def to_dict(self) -> dict[str, Any]:
        return {"experiment": self.experiment, "variable": self.variable, "unit": self.unit,
                "reference": self.reference, "distance": list(self.distance),
                "value": list(self.value), "note": self.note,
                "sensitivity": {k: vars(s) for k, s in self.sensitivity.items()}}


@dataclass(frozen=True, eq=False)
class Paper:
    """Everything the paper prints that gtawid uses, plus the plant's seam assumptions.

    Units: current A, arc length mm, depression pixel_y, width pixel_x, time s, distance
    mm. Matrices are (n_outputs, n_inputs) in :data:`gtawid.OUTPUTS` x :data:`gtawid.INPUTS`
    order. ``unmeasured_start`` = stripe_distance / torch_speed + bead_formation_delay:
    outputs are not measured before it.

    :func:`load_paper` caches the default paper and hands the same object to every
    caller, so its containers are read-only: mappings are ``types.MappingProxyType``,
    ``table2`` a tuple, the matrices non-writable arrays (``dict(...)`` gives a copy to
    change).
    """

    path: Path
    source: str
    process: Process
    torch_speed: float
    stripe_distance: float
    bead_formation_delay: float
    pixel_size: Mapping[str, float]
    time_constants: Mapping[tuple[str, str], float]
    conditions: Mapping[str, Condition]
    table2: tuple[Table2Row, ...]
    static_gain_rounding: float
    individual: Mapping[str, MAModel]
    general: MAModel
    general_sigma: Mapping[str, float]
    general_illegible: tuple[Illegible, ...]
    printed_static_gain: np.ndarray
    printed_rga: np.ndarray
    rga_rounding: float
    pairing: Mapping[str, str]
    seam: Mapping[str, SeamProfile]

    # what the paper's process (its [process] table) defines, under the paper's names
    @property
    def operating_point(self) -> Mapping[str, float]:
        return self.process.operating_point

    @property
    def permitted_range(self) -> Mapping[str, tuple[float, float]]:
        return self.process.permitted_range

    @property
    def period(self) -> float:
        return self.process.period

    @property
    def unmeasured_start(self) -> float:
        return self.process.dead_time

    @property
    def samples(self) -> int:
        return self.process.excitation["samples"]

    @property
    def t95(self) -> tuple[float, float]:
        return self.process.excitation["t95"]

    @property
    def t95_ratio(self) -> tuple[float, float]:
        return self.process.excitation["t95_ratio"]

    def table2_row(self, output: str, experiment: str) -> Table2Row:
        """The Table 2 row of ``output`` in ``experiment``."""
        for row in self.table2:
            if row.output == output and row.experiment == str(experiment):
                return row
        raise KeyError(f"no Table 2 row for output {output!r}, experiment {experiment!r}")

    def table2_frame(self) -> pd.DataFrame:
        """Table 2, one row per subsystem: structure, printed phi beside coefficient sums.

        Columns ``static_gain_<input>`` (printed), ``sum_<input>`` (printed coefficients),
        ``sum_<input>_corrected`` (with the corrections), then ``sigma``, ``corrected``,
        ``flagged``.
        """
        recs = []
        for r in self.table2:
            rec: dict[str, Any] = {"output": r.output, "experiment": r.experiment}
            rec.update({f"delay_{i}": r.delay[i] for i in INPUTS})
            rec.update({f"order_{i}": r.order[i] for i in INPUTS})
            rec["intercept"] = r.intercept
            for i in INPUTS:
                rec[f"static_gain_{i}"] = r.printed_static_gain[i]
                rec[f"sum_{i}"] = r.coefficient_sum(i, corrected=False)
                rec[f"sum_{i}_corrected"] = r.coefficient_sum(i, corrected=True)
            rec.update(sigma=r.sigma, corrected=r.corrected, flagged=r.flagged)
            recs.append(rec)
        import pandas as pd

        return pd.DataFrame(recs)


def load_paper(path: str | os.PathLike | None = None) -> Paper:
    """Load and validate the paper's TOML (default :data:`DEFAULT_PATH`, cached).

    Parameters
    ----------
    path : path-like, optional
        Another TOML of the same format (``gtawid.paper/1``).

    Raises
    ------
    DataFileError
        The file is missing or not TOML, or a field is missing, of the wrong type, out of
        range or inconsistent; the message names the file, the field and what was expected.

    Examples
    --------
    >>> paper = load_paper()
    >>> dict(paper.operating_point)
    {'current': 120.0, 'arc_length': 3.0}
    >>> paper.individual["1"].outputs["width"].channels["arc_length"].coefficients
    (4.54,)
    """
    if path is None:
        return _load_default()
    return _load(Path(path))


@functools.lru_cache(maxsize=1)
def _load_default() -> Paper:
    return _load(DEFAULT_PATH)


def read_toml(p: Path, fmt: str, what: str) -> "Fields":
    """The top table of the TOML file ``p`` whose ``format`` must be ``fmt``, for typed
    reads; a missing file, bad TOML or another format is a :class:`DataFileError`."""
    if not p.is_file():
        raise DataFileError(f"{p}: no such file (expected {what})")
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise DataFileError(f"{p.name}: not valid TOML ({e})") from None
    top = Fields(p.name, "", doc)
    if top.text("format") != fmt:
        raise top.fail("format", repr(fmt), doc["format"])
    return top


def _load(p: Path) -> Paper:
    from gtawid.core.process import Process, ProcessError

    top = read_toml(p, PAPER_FORMAT, "the paper TOML")
    try:
        process = Process.from_table(top.raw("process", "a table (the process definition)"),
                                     p.name, prefix="process.")
    except ProcessError as e:
        raise DataFileError(str(e)) from None
    if process.input_names != INPUTS or process.output_names != OUTPUTS:
        raise DataFileError(f"{p.name}: the paper's process must have inputs "
                            f"{list(INPUTS)} and outputs {list(OUTPUTS)}, got "
                            f"{list(process.input_names)}, {list(process.output_names)}")
    proc = top.sub("setup")
    torch_speed = proc.number("torch_speed", positive=True)
    stripe = proc.number("stripe_distance", positive=True)
    bead_delay = proc.number("bead_formation_delay")
    if abs(stripe / torch_speed + bead_delay - process.dead_time) > 1e-9:
        raise DataFileError(f"{p.name}: process.dead_time = {process.dead_time:g} s must be "
                            f"setup.stripe_distance / torch_speed + bead_formation_delay = "
                            f"{stripe / torch_speed + bead_delay:g} s")
    for key in ("samples", "t95", "t95_ratio"):
        if key not in process.excitation:
            raise DataFileError(f"{p.name}: process.excitation.{key} is missing")
    tc = proc.sub("time_constants")
    conditions = _conditions(top.sub("conditions"))
    table2, rounding = _table2(top.sub("table2"), tuple(conditions))
    general, illegible = _general(top.sub("general"), tuple(conditions))
    sec7 = top.sub("section7")
    pairing = sec7.per_name("pairing", OUTPUTS, "text")
    for o, i in pairing.items():
        if i not in INPUTS:
            raise sec7.sub("pairing").fail(o, f"one of {', '.join(INPUTS)}", i)
    ro = MappingProxyType
    return Paper(
        path=p, source=top.text("source"),
        process=process, torch_speed=torch_speed, stripe_distance=stripe,
        bead_formation_delay=bead_delay,
        pixel_size=ro(proc.per_name("pixel_size", OUTPUTS, "number")),
        time_constants=ro({(o, i): v for o in OUTPUTS
                           for i, v in tc.per_name(o, INPUTS, "number").items()}),
        conditions=ro(conditions), table2=tuple(table2), static_gain_rounding=rounding,
        individual=ro({k: MAModel(outputs={r.output: r.output_model() for r in table2
                                           if r.experiment == k}, experiments=(k,))
                       for k in conditions}),
        general=general,
        general_sigma=ro({o: m.sigma for o, m in general.outputs.items()}),
        general_illegible=illegible,
        printed_static_gain=_matrix(sec7, "static_gain"),
        printed_rga=_matrix(sec7, "relative_gain"),
        rga_rounding=sec7.number("relative_gain_rounding", positive=True),
        pairing=ro(pairing),
        seam=ro(_seams(top.sub("seam"), tuple(conditions))),
    )


def _conditions(sec: Fields) -> dict[str, Condition]:
    out = {}
    for name in sec.table:
        c = sec.sub(name)
        flow = c.raw("argon_flow", 'a number (l/min) or "varying"')
        if flow != "varying":
            flow = c.number("argon_flow", positive=True)
        out[name] = Condition(name=name, position=c.text("position"), gap=c.text("gap"),
                              argon_flow=flow, heat_transfer=c.text("heat_transfer"),
                              tip_angle=c.number("tip_angle", positive=True))
    if not out:
        raise DataFileError(f"{sec.file}: conditions must list at least one experiment")
    return out


def _channel_fields(row: Fields
                    ) -> tuple[dict[str, int], dict[str, int], dict[str, tuple[float, ...]]]:
    """Per input: delay, order and the coefficients (length checked against the order)."""
    delay = {i: row.integer(f"delay_{i}", 0) for i in INPUTS}
    order = {i: row.integer(f"order_{i}", 1) for i in INPUTS}
    coefs = {i: row.numbers(f"coefficients_{i}", order[i]) for i in INPUTS}
    return delay, order, coefs


def _per_experiment(rows: list[Fields], names: tuple[str, ...], sec: Fields, key: str
                    ) -> None:
    seen = [r.text("experiment") for r in rows]
    if sorted(seen) != sorted(names):
        raise sec.fail(key, f"one row for each experiment {', '.join(names)}", seen)


def _table2(sec: Fields, names: tuple[str, ...]) -> tuple[list[Table2Row], float]:
    rounding = sec.number("static_gain_rounding", positive=True)
    scales = {o: sec.sub("scale").per_name(o, INPUTS, "number") for o in OUTPUTS}
    rows: list[Table2Row] = []
    for o in OUTPUTS:
        fields = sec.rows(o)
        _per_experiment(fields, names, sec, o)
        for r in fields:
            delay, order, coefs = _channel_fields(r)
            ro = MappingProxyType
            rows.append(Table2Row(
                output=o, experiment=r.text("experiment"), delay=ro(delay),
                order=ro(order), intercept=r.number("intercept"),
                printed_coefficients=ro(coefs), scale=ro(scales[o]),
                printed_static_gain=ro({i: r.number(f"static_gain_{i}") for i in INPUTS}),
                sigma=r.number("sigma", positive=True),
                corrections=tuple(_correction(c, coefs, order) for c in r.rows("corrections")),
                flags=tuple(_flag(f, set(r.table)) for f in r.rows("flags"))))
    return rows, rounding


def _index(f: Fields, order: Mapping[str, int]) -> tuple[str, int]:
    """The ``input`` and 1-based ``j`` of a correction, checked against the orders."""
    inp = f.text("input")
    if inp not in INPUTS:
        raise f.fail("input", f"one of {', '.join(INPUTS)}", inp)
    j = f.integer("j", 1)
    if j > order[inp]:
        raise f.fail("j", f"an int in 1..{order[inp]} (order_{inp})", j)
    return inp, j


def _correction(f: Fields, coefs: Mapping[str, tuple[float, ...]],
                order: Mapping[str, int]) -> Correction:
    inp, j = _index(f, order)
    printed = f.number("printed")
    if printed != coefs[inp][j - 1]:
        raise f.fail("printed", f"coefficients_{inp}[{j - 1}] = {coefs[inp][j - 1]!r}",
                     printed)
    return Correction(inp, j, printed, f.number("value"), f.text("note"))


def _flag(f: Fields, row_keys: set[str]) -> Flag:
    name = f.text("field")
    if name not in row_keys - {"flags", "corrections"}:
        raise f.fail("field", "a field of this row", name)
    return Flag(name, f.text("note"))


def _general(sec: Fields, names: tuple[str, ...]) -> tuple[MAModel, tuple[Illegible, ...]]:
    outputs, illegible = {}, []
    for o in OUTPUTS:
        g = sec.sub(o)
        delay, order, coefs = _channel_fields(g)
        for f in g.rows("illegible"):
            inp, j = _index(f, order)
            item = Illegible(inp, j, f.text("printed"), f.number("value"), f.text("note"))
            if item.value != coefs[inp][j - 1] or not _fits_pattern(item.value, item.printed):
                raise f.fail("value", f"coefficients_{inp}[{j - 1}] = {coefs[inp][j - 1]!r}"
                             f" with the legible digits of {item.printed!r}", item.value)
            illegible.append(item)
        outputs[o] = OutputModel(
            channels={i: Channel(delay[i], order[i], coefs[i]) for i in INPUTS},
            intercept=0.0, sigma=g.number("sigma", positive=True), criterion="paper")
    return MAModel(outputs=outputs, experiments=names), tuple(illegible)


def _fits_pattern(value: float, pattern: str) -> bool:
    """True if ``value`` written with the pattern's decimals matches it, ``?`` = any digit."""
    decimals = len(pattern.partition(".")[2])
    text = f"{value:.{decimals}f}"
    return len(text) == len(pattern) and all(
        p == c or (p == "?" and c.isdigit()) for p, c in zip(pattern, text))


def _matrix(sec: Fields, key: str) -> np.ndarray:
    rows = sec.raw(key, f"a {len(OUTPUTS)}x{len(INPUTS)} list of lists of numbers")
    if not isinstance(rows, list) or len(rows) != len(OUTPUTS):
        raise sec.fail(key, f"a {len(OUTPUTS)}x{len(INPUTS)} list of lists of numbers", rows)
    m = np.array([Fields(sec.file, sec.path(key), {str(k): r}).numbers(str(k), len(INPUTS))
                  for k, r in enumerate(rows)])
    m.setflags(write=False)
    return m


def _seams(sec: Fields, names: tuple[str, ...]) -> dict[str, SeamProfile]:
    for key in sec.table:
        if key not in names:
            raise sec.fail(key, f"an experiment of [conditions] ({', '.join(names)})", key)
    return {k: _seam(sec.sub(k), k) for k in sec.table}


def _seam(s: Fields, name: str) -> SeamProfile:
    distance = s.numbers("distance")
    value = s.numbers("value", len(distance))
    if len(distance) < 2 or any(b <= a for a, b in zip(distance, distance[1:])):
        raise s.fail("distance", "at least 2 strictly increasing distances (mm)",
                     list(distance))
    reference = s.number("reference")
    sens = {o: Sensitivity(**{k: s.sub("sensitivity").sub(o).number(k)
                              for k in ("intercept", "gain")}) for o in OUTPUTS}
    for o, v in sens.items():
        if min(1 + v.gain * (x - reference) for x in value) <= 0:
            raise s.sub("sensitivity").sub(o).fail(
                "gain", "small enough that 1 + gain * (value - reference) > 0", v.gain)
    return SeamProfile(experiment=name, variable=s.text("variable"), unit=s.text("unit"),
                       reference=reference, distance=distance, value=value,
                       sensitivity=MappingProxyType(sens), note=s.text("note"))
