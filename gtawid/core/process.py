"""The process definition: what a weld's inputs and outputs are, as data (no I/O).

A :class:`Process` names the manipulated inputs and the measured outputs (name, symbol,
unit, description), the operating point and the permitted range of each input, the
sampling period, the dead time before the first measurement, and optionally the
excitation defaults and the search grid. Every command takes its channel names, units,
labels, limits and defaults from one; the paper's (Zhang, Kovacevic and Wu 1996) is the
default and is read from the ``[process]`` table of ``experiments/paper1996.toml``
(:mod:`gtawid.io.process` reads files).

:func:`process_problems` lists every problem of a table as it was read from TOML, one
line each; :meth:`Process.from_table` builds a process or raises :class:`ProcessError`
with them all. The TOML schema (docs/formats.md, "Process definitions")::

    [process]
    name = "paper1996"           # a short identifier (letters, digits, _ . -)
    description = "..."          # optional
    period = 0.5                 # s, sampling period T (> 0)
    dead_time = 10.5             # s, before the first output measurement (>= 0)

    [[process.inputs]]           # one table per manipulated input, in order
    name = "current"             # a column name of the CSV logs (required; see below)
    symbol = "i"                 # the symbol of equations and figure labels (default: name)
    unit = "A"                   # default "" (dimensionless; "1" and "-" say the same)
    description = "welding current"   # optional

    [[process.outputs]]          # one table per measured output, in order
    name = "depression"
    symbol = "h"
    unit = "pixel_y"
    description = "..."

    [process.operating_point]    # every input: the value deviations are taken from
    current = 120.0
    [process.permitted_range]    # optional, per input: [low, high], low <= op. point <= high
    current = [105.0, 135.0]     # an input left out (or [-inf, inf]) is unbounded; excite
                                 # and control need finite ranges of the inputs they move

    [process.excitation]         # optional: defaults of ``gtawid excite``
    samples = 200                # record length (samples, >= 20)
    t95_ratio = [5.0, 15.0]      # the T95/T rule: the default hold is t95_ratio[0] * T
    kind = "gbn"                 # also: min_hold (s), levels, amplitude, max_xcorr, max_lag

    [process.search]             # optional: the default grid of ``gtawid fit``
    max_delay = 25               # samples
    max_order = 15               # samples
    model_class = "ma"           # also "arx" (with max_na = 4 output lags), "fir-kernel", "oe",
                                 # "subspace"
    min_lag = 1                  # the first lag a channel may act from; 0: also a
                                 # same-sample term (delay -1, MATLAB's nk = 0)

A name that is not an identifier (``"Heater power"``, ``"T [degC]"``) is mapped to one
(:func:`identifier`: ``Heater_power``, ``T_degC``), which stores, models and options use;
the name as written is kept (``original``), finds the CSV column, and is the default
symbol. An unbounded range is ``null`` in the JSON form (:meth:`Process.to_dict`).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from gtawid import defaults
from gtawid.core.validate import is_int, is_real
from gtawid.errors import GtawidError

PROCESS_FORMAT = "gtawid.process/1"
"""The ``format`` of a stand-alone process file (a paper file ``gtawid.paper/1`` also
holds one, in its ``[process]`` table)."""

RESERVED = ("t", "measured")
"""Names no channel may take (the time column, the store's mask)."""

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_ID = re.compile(r"^[A-Za-z0-9_.-]+$")
_TOP = {"name": "a string", "description": "a string", "period": "a number > 0 (s)",
        "dead_time": "a number >= 0 (s)", "inputs": "an array of tables",
        "outputs": "an array of tables", "operating_point": "a table",
        "permitted_range": "a table", "excitation": "a table", "search": "a table"}
_REQUIRED = ("name", "period", "dead_time", "inputs", "outputs", "operating_point")
_VARIABLE = ("name", "symbol", "unit", "description", "original")

DIMENSIONLESS = ("", "1", "-")
"""Units that say a quantity has none (labels and gain units then show no unit)."""


def identifier(name: str) -> str:
    """The identifier a channel name maps to: every run of characters other than ASCII
    letters, digits and ``_`` becomes one ``_`` (none at the ends), and a leading digit
    gets a ``_`` before it.

    Examples
    --------
    >>> identifier("Heater power"), identifier("T [degC]"), identifier("2nd zone")
    ('Heater_power', 'T_degC', '_2nd_zone')
    """
    out = re.sub(r"[^A-Za-z0-9_]+", "_", name).strip("_")
    return "_" + out if out[:1].isdigit() else out


def is_dimensionless(unit: str) -> bool:
    """True for a unit of :data:`DIMENSIONLESS`."""
    return unit.strip() in DIMENSIONLESS
_EXCITATION = {"samples": ("int", 20), "kind": ("choice", defaults.EXCITATION_KINDS), "min_hold": ("real>", 0),
               "levels": ("int", 2), "amplitude": ("fraction", None),
               "max_xcorr": ("fraction", None), "max_lag": ("int", 0),
               "t95": ("interval", None), "t95_ratio": ("interval", None)}
_MODEL_CLASSES = defaults.MODEL_CLASSES  # gtawid.core.model.MODEL_CLASSES
_SEARCH = {"max_delay": ("int", 0), "max_order": ("int", 1),
           "model_class": ("choice", _MODEL_CLASSES), "max_na": ("int", 0),
           "min_lag": ("int_in", (0, 1))}


class ProcessError(GtawidError):
    """A process definition is malformed, or does not match the one data was made with.

    ``problems`` lists every problem found (one line each); the message is the first,
    with a count of the others.
    """

    def __init__(self, problems: list[str] | str, where: str = "") -> None:
        self.problems = [problems] if isinstance(problems, str) else list(problems)
        first = self.problems[0] if self.problems else "invalid process"
        more = len(self.problems) - 1
        text = f"{where}: {first}" if where else first
        if more:
            text += (f" (and {more} more problem{'s' if more > 1 else ''}; "
                     f"`gtawid process check` lists them)")
        super().__init__(text)


@dataclass(frozen=True)
class Variable:
    """One input or output of a process.

    Parameters
    ----------
    name : str
        Its name in CSV logs, stores and models (``current``).
    symbol : str
        Its symbol in equations and figure labels (``i``).
    unit : str
        Its unit (``A``).
    description : str
        What it is, in words.
    original : str
        The name as the process file wrote it, when that was not an identifier
        (``"Heater power"`` for ``Heater_power``); ``""`` when it was.
    """

    name: str
    symbol: str
    unit: str
    description: str = ""
    original: str = ""

    @property
    def label(self) -> str:
        """``"symbol (unit)"``, the axis label of figures (``"i (A)"``); the symbol alone
        for a dimensionless quantity."""
        return self.symbol if is_dimensionless(self.unit) else f"{self.symbol} ({self.unit})"

    @property
    def column(self) -> str:
        """The CSV column that holds it: the name as written."""
        return self.original or self.name

    def to_dict(self) -> dict[str, str]:
        d = {"name": self.name, "symbol": self.symbol, "unit": self.unit,
             "description": self.description}
        return {**d, "original": self.original} if self.original else d


@dataclass(frozen=True, eq=False)
class Process:
    """A process definition (see the module docstring for the fields and units).

    Two processes are equal when their :meth:`to_dict` are (:meth:`differences` says
    where they are not).

    Examples
    --------
    >>> p = Process.from_table({"name": "one", "period": 1.0, "dead_time": 0.0,
    ...     "inputs": [{"name": "u", "symbol": "u", "unit": "V", "description": "drive"}],
    ...     "outputs": [{"name": "y", "symbol": "y", "unit": "mm", "description": "gap"}],
    ...     "operating_point": {"u": 2.0}, "permitted_range": {"u": [0.0, 5.0]}})
    >>> p.input_names, p.units["y"], p.half_range("u")
    (('u',), 'mm', 2.5)
    """

    name: str
    inputs: tuple[Variable, ...]
    outputs: tuple[Variable, ...]
    operating_point: Mapping[str, float]
    permitted_range: Mapping[str, tuple[float, float]]
    period: float
    dead_time: float
    description: str = ""
    excitation: Mapping[str, Any] = field(default_factory=dict)
    search: Mapping[str, int | str] = field(default_factory=dict)

    # ------------------------------------------------------------------ access
    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.inputs)

    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.outputs)

    @property
    def units(self) -> dict[str, str]:
        """The unit of ``t`` (s) and of every channel, keyed by name."""
        return {"t": "s", **{v.name: v.unit for v in self.inputs + self.outputs}}

    def variable(self, name: str) -> Variable:
        """The input or output called ``name`` (a :class:`ProcessError` if none is)."""
        for v in self.inputs + self.outputs:
            if v.name == name:
                return v
        raise ProcessError(f"process {self.name!r} has no input or output {name!r}; it has "
                           f"{', '.join(self.input_names + self.output_names)}")

    def unit(self, name: str) -> str:
        """The unit of a channel, ``""`` for a name the process does not define."""
        return self.units.get(name, "")

    def symbol(self, name: str) -> str:
        """The symbol of a channel, the name itself for a name the process does not define."""
        return next((v.symbol for v in self.inputs + self.outputs if v.name == name), name)

    def label(self, name: str) -> str:
        """``"symbol (unit)"`` of a channel."""
        return self.variable(name).label

    def half_range(self, name: str) -> float:
        """Half the permitted range of an input (its unit): the scale of normalized gains
        (``inf`` for an unbounded input)."""
        lo, hi = self.permitted_range[name]
        return (hi - lo) / 2.0

    def bounded(self, names=None) -> list[str]:
        """The inputs (of ``names``, default all) whose permitted range is unbounded on
        either side: excitation and control need finite ranges, and say so."""
        return [n for n in (self.input_names if names is None else names)
                if not all(math.isfinite(x) for x in self.permitted_range[n])]

    @property
    def samples(self) -> int | None:
        """The default record length of ``excite`` (samples), None if not declared."""
        return self.excitation.get("samples")

    # ---------------------------------------------------------------- identity
    def to_dict(self) -> dict[str, Any]:
        """The definition as a JSON-able dict, the form stores record (``process``)."""
        return {"name": self.name, "description": self.description,
                "period": self.period, "dead_time": self.dead_time,
                "inputs": [v.to_dict() for v in self.inputs],
                "outputs": [v.to_dict() for v in self.outputs],
                "operating_point": dict(self.operating_point),
                "permitted_range": {k: [x if math.isfinite(x) else None for x in v]
                                    for k, v in self.permitted_range.items()},
                "excitation": {k: (list(v) if isinstance(v, tuple) else v)
                               for k, v in self.excitation.items()},
                "search": dict(self.search)}

    @property
    def digest(self) -> str:
        """The first 12 hex digits of the SHA-256 of :meth:`to_dict` (sorted JSON)."""
        text = json.dumps(self.to_dict(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:12]

    def __reduce__(self):  # read-only mappings do not pickle: rebuild from the dict
        return _from_dict, (self.to_dict(),)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Process) and self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash(self.digest)

    def differences(self, other: "Process") -> list[str]:
        """What differs between two processes, one phrase per field (empty when equal).

        Examples
        --------
        >>> a = Process("a", (Variable("u", "u", "V"),), (Variable("y", "y", "mm"),),
        ...             {"u": 0.0}, {"u": (-1.0, 1.0)}, 1.0, 0.0)
        >>> b = Process("a", (Variable("u", "u", "V"),), (Variable("y", "y", "m"),),
        ...             {"u": 0.0}, {"u": (-1.0, 1.0)}, 1.0, 0.0)
        >>> a.differences(b)
        ["outputs: [{'name': 'y', 'symbol': 'y', 'unit': 'mm', 'description': ''}] vs [{'name': 'y', 'symbol': 'y', 'unit': 'm', 'description': ''}]"]
        """
        mine, theirs = self.to_dict(), other.to_dict()
        return [f"{k}: {mine[k]!r} vs {theirs[k]!r}" for k in mine if mine[k] != theirs[k]]

    def describe(self) -> str:
        """``"'name' (digest)"``, how messages name a process."""
        return f"{self.name!r} ({self.digest})"

    def check_channels(self, inputs, outputs, where: str, given_from: str | None = None,
                       error: type[GtawidError] = ProcessError) -> None:
        """Refuse channels (sequences of names) that are not this process's, in order.

        ``where`` names what has them (a store's experiment, a model), ``given_from``
        where the process came from (a file; None: not said); ``error`` is raised.

        Examples
        --------
        >>> p = Process("a", (Variable("u", "u", "V"),), (Variable("y", "y", "mm"),),
        ...             {"u": 0.0}, {"u": (-1.0, 1.0)}, 1.0, 0.0)
        >>> p.check_channels(["u"], ["z"], "model m")  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        gtawid.core.process.ProcessError: model m has inputs ['u'] and outputs ['z'], not those of process 'a' (...): ['u'], ['y']
        """
        if (tuple(inputs), tuple(outputs)) != (self.input_names, self.output_names):
            source = "" if given_from is None else f" from {given_from}"
            raise error(f"{where} has inputs {list(inputs)} and outputs {list(outputs)}, "
                        f"not those of process {self.describe()}{source}: "
                        f"{list(self.input_names)}, {list(self.output_names)}")

    # -------------------------------------------------------------- building
    @classmethod
    def from_table(cls, table: Any, where: str = "", prefix: str = "") -> "Process":
        """Build a process from its TOML table (or :meth:`to_dict`); every problem found
        is listed in the :class:`ProcessError` (see :func:`process_problems`), each
        field named with ``prefix`` first (``"process."`` for a file's table)."""
        problems = [prefix + x for x in process_problems(table)]
        if problems:
            raise ProcessError(problems, where)
        return _build(table)

    from_dict = from_table


def _from_dict(d: Mapping[str, Any]) -> Process:
    return Process.from_table(d)


def _build(t: Mapping[str, Any]) -> Process:
    ro = MappingProxyType
    variables = {side: tuple(_variable(v) for v in t[side]) for side in ("inputs", "outputs")}
    names = [v.name for v in variables["inputs"]]
    given = {v.column: v.name for v in variables["inputs"]}
    given.update({v.name: v.name for v in variables["inputs"]})
    ranges = {given.get(k, k): r for k, r in (t.get("permitted_range") or {}).items()}
    point = {given.get(k, k): x for k, x in t["operating_point"].items()}
    exc = {k: (tuple(float(x) for x in v) if _EXCITATION[k][0] == "interval"
               else float(v) if _EXCITATION[k][0] in ("real>", "fraction") else v)
           for k, v in (t.get("excitation") or {}).items()}
    return Process(
        name=t["name"], description=str(t.get("description", "")),
        period=float(t["period"]), dead_time=float(t["dead_time"]),
        inputs=variables["inputs"], outputs=variables["outputs"],
        operating_point=ro({n: float(point[n]) for n in names}),
        permitted_range=ro({n: _bounds(ranges.get(n)) for n in names}),
        excitation=ro(exc), search=ro(dict(t.get("search") or {})))


def _variable(v: Mapping[str, Any]) -> Variable:
    written = str(v["name"])
    name = identifier(written) if not _NAME.match(written) else written
    original = str(v.get("original", "")) or (written if name != written else "")
    return Variable(name, str(v.get("symbol") or original or name), str(v.get("unit", "")),
                    str(v.get("description", "")), original)


def _bounds(r: Any) -> tuple[float, float]:
    """A permitted range as floats; unbounded (``None``, ``inf``) where not given."""
    if r is None:
        return (-math.inf, math.inf)
    lo, hi = r
    return (-math.inf if lo is None else float(lo), math.inf if hi is None else float(hi))


def process_problems(table: Any) -> list[str]:
    """Every problem of a process table, one line each (empty: the table is valid).

    Examples
    --------
    >>> process_problems({"name": "x", "period": 0.5, "dead_time": 0,
    ...     "inputs": [{"name": "u", "symbol": "u", "description": "drive"}],
    ...     "outputs": [{"name": "u", "symbol": "y", "unit": "mm"}],
    ...     "operating_point": {"u": 9.0}, "permitted_range": {"u": [0.0, 5.0]}})
    ... # doctest: +NORMALIZE_WHITESPACE
    ["outputs[0]: name 'u' is used twice (inputs[0] too)",
     'operating_point.u = 9 is outside permitted_range.u [0, 5]']
    """
    if not isinstance(table, Mapping):
        return [f"the process must be a table, got {type(table).__name__}"]
    out = [f"{k} is missing (expected {_TOP[k]})" for k in _REQUIRED if k not in table]
    out += [f"{k} is not a field of a process (known: {', '.join(_TOP)})"
            for k in table if k not in _TOP]
    name = table.get("name")
    if "name" in table and not (isinstance(name, str) and _ID.match(name)):
        out.append(f"name must be a short identifier (letters, digits, _ . -), got {name!r}")
    if "description" in table and not isinstance(table["description"], str):
        out.append(f"description must be a string, got {table['description']!r}")
    if "period" in table and not (is_real(table["period"]) and table["period"] > 0):
        out.append(f"period must be a number > 0 (s), got {table['period']!r}")
    if "dead_time" in table and not (is_real(table["dead_time"]) and table["dead_time"] >= 0):
        out.append(f"dead_time must be a number >= 0 (s), got {table['dead_time']!r}")
    seen: dict[str, dict[str, str]] = {"name": {}, "symbol": {}}
    inputs: list[str] | None = []   # every input name given as a string (valid or not)
    for side in ("inputs", "outputs"):
        rows = table.get(side)
        if side in table and not (isinstance(rows, list) and rows
                                  and all(isinstance(r, Mapping) for r in rows)):
            out.append(f"{side} must be a non-empty array of tables "
                       f"([[process.{side}]]), got {rows!r}")
            if side == "inputs":
                inputs = None       # no names to check the limits against
            continue
        for k, row in enumerate(rows or []):
            out += _variable_problems(row, f"{side}[{k}]", seen)
            if side == "inputs" and isinstance(row.get("name"), str):
                inputs.append(row["name"])
    if inputs is not None:
        out += _limit_problems(table, inputs)
    for key, schema in (("excitation", _EXCITATION), ("search", _SEARCH)):
        if key in table:
            out += _options_problems(table[key], key, schema)
    return out


def _variable_problems(row: Mapping[str, Any], where: str,
                       seen: dict[str, dict[str, str]]) -> list[str]:
    name = row.get("name")
    label = f"{where} ({name})" if isinstance(name, str) else where
    out = [f"{label}: {k} is not a field of an input or output (known: "
           f"{', '.join(_VARIABLE)})" for k in row if k not in _VARIABLE]
    if "name" not in row:
        out.append(f"{label}: name is missing (expected a string)")
    for key in _VARIABLE:
        if key not in row:
            continue
        if not isinstance(row[key], str) or (key in ("name", "symbol")
                                             and not row[key].strip()):
            what = "a string" if key in ("unit", "description", "original") else \
                "a non-empty string"
            out.append(f"{label}: {key} must be {what}, got {row[key]!r}")
        elif key in ("symbol", "unit") and "$" in row[key]:
            out.append(f"{label}: {key} must not contain '$' (figure labels would read it "
                       f"as TeX), got {row[key]!r}")
    mapped = (name if _NAME.match(name) else identifier(name)) if isinstance(name, str) \
        else None
    if isinstance(name, str) and (not mapped or mapped in RESERVED):
        out.append(f"{label}: name must hold an ASCII letter or digit, and not "
                   f"{' or '.join(RESERVED)}, got {name!r}")
    symbol = row.get("symbol") if "symbol" in row else name
    for key, value in (("name", mapped), ("symbol", symbol)):   # metrics, labels keyed by both
        if not isinstance(value, str) or not value.strip():
            continue
        if value in seen[key]:
            out.append(f"{where}: {key} {value!r} is used twice ({seen[key][value]} too)")
        else:
            seen[key][value] = where
    return out


def _limit_problems(table: Mapping[str, Any], inputs: list[str]) -> list[str]:
    """The operating point and permitted range of every input (``inputs``: the names
    given, each keyed as written or by its :func:`identifier`); a key that is not a table
    is one problem, not one per input."""
    keys = {n: (n,) if _NAME.match(n) else (n, identifier(n)) for n in inputs}
    known = {k for ks in keys.values() for k in ks}
    out, limits = [], {}
    for key in ("operating_point", "permitted_range"):
        value = table.get(key)
        if key not in table:
            continue
        if not isinstance(value, Mapping):
            out.append(f"{key} must be a table keyed by input name, got {value!r}")
            continue
        limits[key] = value
        out += [f"{key}.{k}: no input is called {k!r} (inputs: {', '.join(inputs)})"
                for k in value if k not in known]
    op, rng = limits.get("operating_point"), limits.get("permitted_range")
    for name in dict.fromkeys(inputs):
        x_ok = r_ok = False
        at_op = next((k for k in keys[name] if op is not None and k in op), None)
        at_rng = next((k for k in keys[name] if rng is not None and k in rng), None)
        if op is not None:
            x = op.get(at_op)
            x_ok = is_real(x)
            if at_op is None:
                out.append(f"operating_point.{name} is missing (expected a number)")
            elif not x_ok:
                out.append(f"operating_point.{at_op} must be a number, got {x!r}")
        if at_rng is not None:
            r = rng[at_rng]
            r_ok = (isinstance(r, list) and len(r) == 2
                    and all(v is None or _is_bound(v) for v in r)
                    and _bounds(r)[0] < _bounds(r)[1])
            if not r_ok:
                out.append(f"permitted_range.{at_rng} must be [low, high] with low < high "
                           f"(-inf, inf for no bound), got {r!r}")
        if x_ok and r_ok and not _bounds(rng[at_rng])[0] <= op[at_op] <= _bounds(rng[at_rng])[1]:
            lo, hi = _bounds(rng[at_rng])
            out.append(f"operating_point.{at_op} = {op[at_op]:g} is outside "
                       f"permitted_range.{at_rng} [{lo:g}, {hi:g}]")
    return out


def _is_bound(v: Any) -> bool:
    """A real number or an infinity (not NaN, not bool)."""
    return is_real(v) or (isinstance(v, float) and math.isinf(v))


def _options_problems(value: Any, key: str, schema: Mapping[str, tuple]) -> list[str]:
    if not isinstance(value, Mapping):
        return [f"{key} must be a table, got {value!r}"]
    out = []
    for k, v in value.items():
        if k not in schema:
            out.append(f"{key}.{k} is not a field of {key} (known: {', '.join(schema)})")
            continue
        kind, arg = schema[k]
        ok, expected = _option_check(kind, arg, v)
        if not ok:
            out.append(f"{key}.{k} must be {expected}, got {v!r}")
    return out


def _option_check(kind: str, arg: Any, v: Any) -> tuple[bool, str]:
    """Whether an option value fits its kind, and what that kind expects."""
    if kind == "int":
        return is_int(v) and v >= arg, f"an int >= {arg}"
    if kind == "int_in":
        return is_int(v) and arg[0] <= v <= arg[1], f"{arg[0]} or {arg[1]}"
    if kind == "choice":
        return isinstance(v, str) and v in arg, "one of " + ", ".join(arg)
    if kind == "real>":
        return is_real(v) and v > arg, f"a number > {arg}"
    if kind == "fraction":
        return is_real(v) and 0 < v <= 1, "a number in (0, 1]"
    return (isinstance(v, (list, tuple)) and len(v) == 2 and all(is_real(x) for x in v)
            and 0 < v[0] <= v[1], "[low, high] with 0 < low <= high")


def check_same_process(recorded: Process | None, given: Process, where: str,
                       given_from: str) -> None:
    """Refuse data made with another process than ``given``.

    Parameters
    ----------
    recorded : Process or None
        The process a store (or models file) records; None: it records none and is not
        checked here (the caller checks its channels, :meth:`Process.check_channels`).
    given : Process
        The process asked for (``--process FILE``, or the default).
    where, given_from : str
        What recorded it (``"store run.h5"``) and where ``given`` came from (a file).

    Raises
    ------
    ProcessError
        Naming both processes and the first field that differs.
    """
    if recorded is None or recorded == given:
        return
    diff = recorded.differences(given)
    raise ProcessError(f"{where} was written with process {recorded.describe()}, not "
                       f"{given.describe()} from {given_from}; they differ in {diff[0]}")
