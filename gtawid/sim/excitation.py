"""Excitation design: the input sequences of an identification weld (the paper's Fig. 5).

Every input of a process (the paper's: current ``i`` in A and arc length ``l`` in mm; any
number, one or more) is stepped between levels inside its permitted range around the
operating point (Section 4.2), each level held at least ``min_hold`` seconds, and the
sequences are drawn so that they are mutually uncorrelated. The inputs, their units and
limits come from the limits object: a :class:`gtawid.core.process.Process`, a
:class:`gtawid.io.paper.Paper` (its ``process``), or any object with ``operating_point``
and ``permitted_range`` mappings (the inputs are then the keys of ``permitted_range``).
Three kinds of sequence are offered:

``multilevel``
    Random steps between ``levels`` evenly spaced values; each hold is drawn uniformly
    from ``h .. MAX_HOLD_FACTOR * h`` samples (``h`` = ``min_hold`` rounded up to whole
    samples) and every step goes to a different level.
``prbs``
    A maximum-length binary sequence (m-sequence, :func:`scipy.signal.max_len_seq`) of
    the shortest register that covers the record, one bit lasting ``h`` samples.
    The first input (current) uses the sequence, the second (arc length) its time
    reverse (the m-sequence of the reciprocal polynomial), further inputs alternate
    between the two; each starts from a random non-zero initial register state (a random
    cyclic shift), and the cross-correlation check below rejects shifts too close.
``gbn``
    Tulleken's (1990) generalized binary noise: at every sample the signal switches with
    probability ``p_sw = period / min_hold``, so holds are geometric with mean
    ``min_hold`` (single holds may be shorter: that is GBN's design). ``min_hold`` must
    exceed one period: at ``p_sw = 1`` all inputs would be the same deterministic square
    wave (up to sign), perfectly correlated.

Default hold (``min_hold=None``): the paper picks the sampling period by the rule
``T95 / T = 5 .. 15`` (``T95``, the 95 % settling time). So the fastest response the
sampling is meant to resolve settles in no fewer than ``5 T``; holding every level at
least that long lets that response settle before the next step, so each step shows as a
whole transient (and the static gain is visible), while shorter holds would put the
power above the process bandwidth. The lower ratio is read from the limits object's
``t95_ratio`` when it has one (the :class:`gtawid.io.paper.Paper` does), else from its
process's ``excitation["t95_ratio"]``, else :data:`T95_RATIO_MIN`. With ``T = 0.5 s`` this gives 2.5 s, close to the ``T95`` of about
3 s of the paper's fastest channels (time constant 1 s, arc length to h and b).

Uncorrelated inputs: the normalized sample cross-correlation of every pair of sequences
(of their deviations from their means) is computed at lags ``-max_lag .. max_lag``; draws
are repeated deterministically (draw ``d`` from the stream
:func:`gtawid.core.seeds.excitation_stream` ``(seed, d)``, the inputs drawn one after the
other in process order, so the first two inputs of a draw do not depend on how many
follow) until the largest magnitude over all pairs is at most ``max_xcorr``. With one
input there is no pair: the first draw is taken, ``xcorr`` is empty and
``max_abs_xcorr`` 0.

The cross-correlation and persistence-of-excitation checks are
:mod:`gtawid.core.persistence`; the Fig. 5 plot is :func:`gtawid.report.plots.plot_excitation`.
This module owns the spec (:class:`ExcitationSpec`), the generators and the design
(:func:`design_excitation`, :class:`Excitation`).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from itertools import combinations
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from gtawid import OUTPUTS, UNITS, defaults
from gtawid.core.experiment import Experiment
from gtawid.core.process import Process
from gtawid.core.seeds import excitation_stream
from gtawid.core.validate import check_choice, check_int, check_real, invalid, is_real
from gtawid.errors import GtawidError
from gtawid.core.persistence import cross_correlation, persistence_order, run_lengths

if TYPE_CHECKING:  # pandas is imported where a frame is built: quick start-up
    import pandas as pd

log = logging.getLogger("gtawid")

KINDS: tuple[str, ...] = defaults.EXCITATION_KINDS
"""The kinds of excitation sequence."""

T95_RATIO_MIN: float = 5.0
"""Lower end of the rule ``T95 / T = 5 .. 15`` (Section 4.2), used when the limits object
has no ``t95_ratio``: the default hold is this many sampling periods."""

MAX_HOLD_FACTOR: int = 3
"""Multilevel holds are drawn uniformly from ``h .. MAX_HOLD_FACTOR * h`` samples."""

PRBS_DEGREES: range = range(2, 17)
"""Register lengths ``n`` of the PRBS (period ``2^n - 1``); the longest repeats beyond
``2^16 - 1`` bits."""

PE_MAX_ORDER: int = 50
"""Persistence orders are checked up to ``min(samples // 4, PE_MAX_ORDER)``: beyond the
longest lag span of the paper's models (``d + M`` up to 30) and cheap to check."""

class Limits(Protocol):
    """What :func:`design_excitation` needs: a :class:`~gtawid.core.process.Process`, a
    :class:`gtawid.io.paper.Paper` or a look-alike."""

    operating_point: Mapping[str, float]
    permitted_range: Mapping[str, tuple[float, float]]

MAX_SAMPLES = 1_000_000
"""The longest design :class:`ExcitationSpec` takes (samples; 5.8 days at the paper's
0.5 s): its draws and checks grow with it (1e5 samples take about 3 s; 1e8 ran for
minutes before it was stopped)."""


@dataclass(frozen=True)
class ExcitationSpec:
    """What excitation to design.

    Parameters
    ----------
    kind : {"multilevel", "prbs", "gbn"}
        The kind of sequence (see the module docstring).
    samples : int
        Record length n in samples (>= 20).
    period : float
        Sampling period T in s.
    min_hold : float or None
        Shortest hold of a level in s (rounded up to whole samples; for GBN the mean
        hold). None: ``t95_ratio[0] * period`` (the T95/T rule, see the module docstring).
    levels : int
        Number of evenly spaced levels of a multilevel sequence (>= 2).
    amplitude : float
        Fraction of each side of the permitted range (operating point to bound) used,
        ``0 < amplitude <= 1``.
    seed : int
        Seed of the random streams (>= 0).
    max_xcorr : float
        Bound on the normalized cross-correlation of every pair of inputs (the paper's:
        current and arc length) at lags ``-max_lag .. max_lag`` (``0 < max_xcorr <= 1``).
    max_lag : int
        Largest lag in samples of the cross-correlation check (``0 .. samples // 2``).
    max_draws : int
        How many draws to try before giving up (>= 1).
    """

    kind: str = "gbn"
    samples: int = 200
    period: float = 0.5
    min_hold: float | None = None
    levels: int = 5
    amplitude: float = 1.0
    seed: int = 0
    max_xcorr: float = 0.3
    max_lag: int = 20
    max_draws: int = 1000

    def __post_init__(self) -> None:
        check_choice(self.kind, "kind", KINDS)
        check_int(self.samples, "samples", 20, MAX_SAMPLES)
        check_real(self.period, "period", 0, low_open=True, unit="s")
        record = self.samples * self.period
        if not math.isfinite(record):
            raise invalid("period", f"a number > 0 whose record of {self.samples} samples "
                                    f"is a finite duration (s)", self.period)
        if self.min_hold is not None and (not is_real(self.min_hold) or self.min_hold <= 0
                                          or self.min_hold > record / 4):
            raise invalid("min_hold", f"None or a number > 0 and <= samples*period/4 = "
                                      f"{record / 4:g} s (at least four holds per record)",
                          self.min_hold)
        check_int(self.levels, "levels", 2)
        check_real(self.amplitude, "amplitude", 0, 1, low_open=True)
        check_int(self.seed, "seed", 0)
        check_real(self.max_xcorr, "max_xcorr", 0, 1, low_open=True)
        check_int(self.max_lag, "max_lag", 0, self.samples // 2)
        check_int(self.max_draws, "max_draws", 1)

    def to_dict(self) -> dict[str, Any]:
        """The fields as a JSON-able dict."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "ExcitationSpec":
        """Inverse of :meth:`to_dict`; unknown keys raise :class:`GtawidError`."""
        if not isinstance(d, Mapping):
            raise GtawidError(f"excitation spec must be a mapping of its fields, got "
                              f"{type(d).__name__}")
        unknown = sorted(set(d) - set(cls.__dataclass_fields__))
        if unknown:
            raise GtawidError(f"excitation spec: unknown field(s) {', '.join(unknown)}")
        return cls(**d)


PROCESS_DEFAULTS: tuple[str, ...] = ("samples", "kind", "min_hold", "levels", "amplitude",
                                     "max_xcorr", "max_lag")
"""The fields of :class:`ExcitationSpec` a process's ``[process.excitation]`` may set
(``period`` is the process's own)."""


def spec_for_process(process: Process, **given: Any) -> ExcitationSpec:
    """The spec of a design for ``process``: each field as given, else (None or absent)
    the process's ``[process.excitation]`` default, else the spec's own; ``period`` the
    process's unless given.

    ``min_hold`` left None takes the T95/T rule of the process's ``t95_ratio`` in
    :func:`design_excitation`.

    Examples
    --------
    >>> from gtawid.io.process import read_process
    >>> spec = spec_for_process(read_process(), seed=3, kind=None)
    >>> spec.samples, spec.period, spec.kind, spec.seed
    (200, 0.5, 'gbn', 3)
    """
    fields = {k: v for k, v in given.items() if v is not None}
    for key in PROCESS_DEFAULTS:
        if key not in fields and key in process.excitation:
            fields[key] = process.excitation[key]
    fields.setdefault("period", process.period)
    return ExcitationSpec(**fields)


# ------------------------------------------------------------------------- generators


def _multilevel(rng: np.random.Generator, n: int, hold: int, values: np.ndarray
                ) -> np.ndarray:
    out = np.empty(n)
    k, level = 0, int(rng.integers(values.size))
    while k < n:
        length = int(rng.integers(hold, MAX_HOLD_FACTOR * hold + 1))
        out[k:k + length] = values[level]
        k += length
        level = (level + int(rng.integers(1, values.size))) % values.size
    return out


def prbs_bits(degree: int, state: int, count: int, reverse: bool = False) -> np.ndarray:
    """``count`` bits of the m-sequence of register length ``degree``, repeated.

    The m-sequence is :func:`scipy.signal.max_len_seq` with its default primitive
    polynomial, started from the register content ``state`` (``1 .. 2^degree - 1``, bit
    ``i`` the register's cell ``i``); ``reverse`` runs one period backwards, which is the
    m-sequence of the reciprocal polynomial (also primitive).

    Examples
    --------
    >>> prbs_bits(3, 1, 8).tolist()
    [1, 0, 0, 1, 1, 1, 0, 1]
    """
    from scipy.signal import max_len_seq

    if not 1 <= state < 2 ** degree:
        raise GtawidError(f"state must be in 1..{2 ** degree - 1}, got {state}")
    cells = np.array([(state >> i) & 1 for i in range(degree)], dtype=np.int8)
    period = max_len_seq(degree, state=cells)[0]
    return np.resize(period[::-1] if reverse else period, count).astype(np.uint8)


def _prbs(rng: np.random.Generator, n: int, hold: int, values: np.ndarray,
          degree: int, reverse: bool) -> np.ndarray:
    bits = prbs_bits(degree, int(rng.integers(1, 2 ** degree)), -(-n // hold), reverse)
    return np.repeat(values[bits], hold)[:n]


def _gbn(rng: np.random.Generator, n: int, p_switch: float, values: np.ndarray
         ) -> np.ndarray:
    switched = np.concatenate([[0], np.cumsum(rng.random(n - 1) < p_switch)])
    return values[(int(rng.integers(2)) + switched) % 2]


def prbs_degree(bits: int) -> int:
    """Smallest register length of :data:`PRBS_DEGREES` whose period ``2^n - 1`` covers
    ``bits`` (the largest when none does: the sequence then repeats)."""
    return next((d for d in PRBS_DEGREES if 2 ** d - 1 >= bits), max(PRBS_DEGREES))


# ------------------------------------------------------------------------------ design


@dataclass(frozen=True, eq=False)
class Excitation:
    """Designed input sequences (absolute values) and their checks.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Time in s, ``k * period``.
    inputs : ndarray, shape (n_inputs, n)
        The inputs, absolute, in their units (the paper's: current A, arc length mm).
    input_names : tuple of str
        The process's inputs, in order (the paper's :data:`gtawid.INPUTS`).
    period : float
        Sampling period in s.
    spec : ExcitationSpec
        What was asked for.
    xcorr, lags : ndarray, shape (2 max_lag + 1,)
        ``corr(a(t+k), b(t))`` at lags ``k`` (samples) of the worst pair ``(a, b) =
        xcorr_pair`` (the paper's: current, arc length); empty with one input.
    max_abs_xcorr : float
        Largest ``|xcorr|`` over every pair of inputs (0 with one input: no pair).
    pe_order : dict of str to int
        Centered persistence order (:func:`persistence_order`) of each input and of all
        jointly (``"joint"``), checked up to ``pe_max_order`` (a value equal to it means
        "at least").
    draws : int
        Draws needed to meet ``max_xcorr`` (1 = the first).
    min_hold : float
        The hold in s actually used (the default resolved), before rounding up.
    hold_samples : int
        ``min_hold`` rounded up to whole samples (PRBS bit length).
    operating_point, permitted_range : dict
        The limits the design was made for (input units).
    pe_max_order : int
        Largest order checked, ``min(n // 4, PE_MAX_ORDER)``.
    pair_xcorr : dict of (str, str) to ndarray
        The cross-correlation at ``lags`` of every pair ``(a, b)``, ``a`` before ``b`` in
        input order (empty with one input).
    xcorr_pair : (str, str) or None
        The pair of ``xcorr``, the one with the largest ``|xcorr|`` (None: one input).
    process : Process or None
        The process designed for (units, output names); None for plain limits.
    """

    t: np.ndarray
    inputs: np.ndarray
    input_names: tuple[str, ...]
    period: float
    spec: ExcitationSpec
    xcorr: np.ndarray
    lags: np.ndarray
    max_abs_xcorr: float
    pe_order: dict[str, int]
    draws: int
    min_hold: float
    hold_samples: int
    operating_point: dict[str, float] = field(default_factory=dict)
    permitted_range: dict[str, tuple[float, float]] = field(default_factory=dict)
    pe_max_order: int = 0
    pair_xcorr: dict[tuple[str, str], np.ndarray] = field(default_factory=dict)
    xcorr_pair: tuple[str, str] | None = None
    process: Process | None = None

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t.shape[0])

    @property
    def max_xcorr_lag(self) -> int:
        """The lag (samples) of the largest ``|xcorr|`` (0 with one input)."""
        if not self.xcorr.size:
            return 0
        return int(self.lags[np.argmax(np.abs(self.xcorr))])

    @property
    def units(self) -> dict[str, str]:
        """The unit of ``t`` and of every input: the process's, else the paper's names'."""
        if self.process is not None:
            return self.process.units
        return {"t": "s", **{k: UNITS.get(k, "") for k in self.input_names}}

    @property
    def output_names(self) -> tuple[str, ...]:
        """The outputs of the process (the paper's :data:`gtawid.OUTPUTS` without one)."""
        return self.process.output_names if self.process is not None else OUTPUTS

    def to_frame(self) -> pd.DataFrame:
        """Columns ``t`` (s) and one per input (its unit; the paper's: current A,
        arc_length mm)."""
        import pandas as pd

        return pd.DataFrame({"t": self.t, **dict(zip(self.input_names, self.inputs))})

    def to_csv(self) -> str:
        """The :meth:`to_frame` columns as CSV text, every value at full precision."""
        lines = [",".join(("t",) + self.input_names)]
        lines += [",".join(repr(float(v)) for v in row)
                  for row in zip(self.t, *self.inputs)]
        return "\n".join(lines) + "\n"

    def _xcorr_columns(self) -> dict[str, np.ndarray]:
        cols = {"lag": self.lags.astype(int), "xcorr": self.xcorr}
        if len(self.pair_xcorr) > 1:
            cols.update({f"{a}:{b}": r for (a, b), r in self.pair_xcorr.items()})
        return cols

    def xcorr_frame(self) -> pd.DataFrame:
        """The cross-correlations at each lag: columns ``lag`` (samples), ``xcorr`` (the
        worst pair's) and, with more than one pair, one ``a:b`` column per pair."""
        import pandas as pd

        return pd.DataFrame(self._xcorr_columns())

    def xcorr_rows(self) -> list[dict[str, Any]]:
        """:meth:`xcorr_frame` as one dict per lag (Python numbers), which
        :func:`gtawid.report.tables.render` writes to the frame's bytes without pandas."""
        cols = self._xcorr_columns()
        return [dict(zip(cols, row)) for row in zip(*(v.tolist() for v in cols.values()))]

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able dict (see :meth:`from_dict`)."""
        out = {
            "spec": self.spec.to_dict(), "period": self.period, "t": self.t.tolist(),
            "inputs": {k: v.tolist() for k, v in zip(self.input_names, self.inputs)},
            "lags": self.lags.tolist(), "xcorr": self.xcorr.tolist(),
            "max_abs_xcorr": self.max_abs_xcorr, "pe_order": dict(self.pe_order),
            "pe_max_order": self.pe_max_order, "draws": self.draws,
            "min_hold": self.min_hold, "hold_samples": self.hold_samples,
            "operating_point": dict(self.operating_point),
            "permitted_range": {k: list(v) for k, v in self.permitted_range.items()},
            "pair_xcorr": {f"{a}:{b}": r.tolist() for (a, b), r in self.pair_xcorr.items()},
            "xcorr_pair": None if self.xcorr_pair is None else list(self.xcorr_pair),
        }
        if self.process is not None:
            out["process"] = self.process.to_dict()
        return out

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "Excitation":
        """Inverse of :meth:`to_dict`; the input names are the keys of ``inputs``, in order."""
        try:
            names = tuple(str(k) for k in d["inputs"])
            pairs = {tuple(k.split(":", 1)): np.asarray(v, dtype=float)
                     for k, v in d.get("pair_xcorr", {}).items()}
            if not pairs and len(names) == 2:    # a dict written before pair_xcorr
                pairs = {names: np.asarray(d["xcorr"], dtype=float)}
            worst = d.get("xcorr_pair", list(names) if len(names) == 2 else None)
            return cls(
                t=np.asarray(d["t"], dtype=float),
                inputs=np.array([d["inputs"][k] for k in names], dtype=float),
                input_names=names, period=float(d["period"]),
                spec=ExcitationSpec.from_dict(d["spec"]),
                xcorr=np.asarray(d["xcorr"], dtype=float),
                lags=np.asarray(d["lags"], dtype=int),
                max_abs_xcorr=float(d["max_abs_xcorr"]), pe_order=dict(d["pe_order"]),
                draws=int(d["draws"]), min_hold=float(d["min_hold"]),
                hold_samples=int(d["hold_samples"]),
                operating_point=dict(d["operating_point"]),
                permitted_range={k: tuple(v) for k, v in d["permitted_range"].items()},
                pe_max_order=int(d["pe_max_order"]), pair_xcorr=pairs,
                xcorr_pair=None if worst is None else (str(worst[0]), str(worst[1])),
                process=(Process.from_dict(d["process"], "excitation dict: process")
                         if "process" in d else None))
        except (KeyError, TypeError, ValueError, AttributeError, IndexError) as e:
            raise GtawidError(f"excitation dict: missing or malformed field {e}") from None

    def summary_frame(self) -> pd.DataFrame:
        """One row per input: kind, min, max, mean (its unit), levels used, switches, mean
        hold (s: record length over segments), PE order, and the largest ``|xcorr|`` over
        every pair (0 with one input)."""
        import pandas as pd

        return pd.DataFrame(self.summary_rows())

    def summary_rows(self) -> list[dict[str, Any]]:
        """:meth:`summary_frame`'s rows, one dict per input (``excite`` prints them through
        :func:`gtawid.report.tables.as_table`: no pandas where the bytes are the same)."""
        rows = []
        units = self.units
        for name, u in zip(self.input_names, self.inputs):
            holds = run_lengths(u)
            rows.append({
                "input": name, "unit": units.get(name, ""), "kind": self.spec.kind,
                "min": float(u.min()), "max": float(u.max()), "mean": float(u.mean()),
                "levels": int(np.unique(u).size), "switches": int(holds.size - 1),
                "mean_hold_s": self.n * self.period / holds.size,
                "pe_order": self.pe_order[name], "max_abs_xcorr": self.max_abs_xcorr})
        return rows

    def to_experiment(self, name: str = "excitation") -> Experiment:
        """The design as an :class:`~gtawid.core.experiment.Experiment` with nothing measured.

        Outputs (the process's) are all NaN and ``measured`` all False; ``attrs`` hold
        the source, the spec (``"excitation"``) and the main checks; the experiment
        records the process.
        """
        n_out = len(self.output_names)
        attrs = {"source": "gtawid excite", "excitation": self.spec.to_dict(),
                 "min_hold": self.min_hold, "max_abs_xcorr": self.max_abs_xcorr,
                 "draws": self.draws}
        return Experiment(
            name=name, period=self.period, inputs=self.inputs.copy(),
            outputs=np.full((n_out, self.n), np.nan),
            measured=np.zeros((n_out, self.n), dtype=bool), t=self.t.copy(),
            input_names=self.input_names, output_names=self.output_names,
            operating_point=dict(self.operating_point), attrs=attrs, process=self.process)


def limits_process(obj: Any) -> Process | None:
    """The process of a limits object: itself, or its ``process`` (a Paper's), else None."""
    if isinstance(obj, Process):
        return obj
    p = getattr(obj, "process", None)
    return p if isinstance(p, Process) else None


def _limits(obj: Any) -> tuple[tuple[str, ...], dict[str, float],
                               dict[str, tuple[float, float]]]:
    """The inputs and the validated operating point and permitted range of each."""
    op_in = getattr(obj, "operating_point", None)
    rng_in = getattr(obj, "permitted_range", None)
    if not isinstance(op_in, Mapping) or not isinstance(rng_in, Mapping):
        raise GtawidError("limits must have mappings operating_point and permitted_range, "
                          f"got {type(obj).__name__}")
    process = limits_process(obj)
    names = process.input_names if process is not None else tuple(rng_in)
    if not names:
        raise GtawidError("limits must name at least one input (permitted_range is empty)")
    op, ranges = {}, {}
    open_ended = [] if process is None else process.bounded(names)
    if open_ended:
        raise GtawidError(f"input {', '.join(map(repr, open_ended))} of process "
                          f"{process.name!r} has no finite permitted range; an excitation "
                          f"moves an input within its range: give "
                          f"[process.permitted_range] {open_ended[0]} = [low, high]")
    for name in names:
        x, r = op_in.get(name), rng_in.get(name)
        if not is_real(x):
            raise GtawidError(f"operating_point[{name!r}] must be a finite number, got {x!r}")
        if (not isinstance(r, (tuple, list)) or len(r) != 2
                or not all(is_real(v) for v in r) or not r[0] < r[1]):
            raise GtawidError(f"permitted_range[{name!r}] must be (low, high) with "
                              f"low < high, got {r!r}")
        if not r[0] <= x <= r[1]:
            raise GtawidError(f"operating_point[{name!r}] = {x} is outside the permitted "
                              f"range {r[0]}..{r[1]}")
        op[name], ranges[name] = float(x), (float(r[0]), float(r[1]))
    return names, op, ranges


def _t95_ratio(obj: Any) -> tuple[float, float] | None:
    """The T95/T rule of a limits object: its ``t95_ratio``, else its process's."""
    ratio = getattr(obj, "t95_ratio", None)
    process = limits_process(obj)
    if not ratio and process is not None:
        ratio = process.excitation.get("t95_ratio")
    return ratio


def design_excitation(spec: ExcitationSpec, paper_or_limits: Limits, *,
                      streams: Callable[[int], np.random.Generator] | None = None
                      ) -> Excitation:
    """Draw a sequence for every input inside its permitted range, pairwise uncorrelated.

    Parameters
    ----------
    spec : ExcitationSpec
        The kind, length, hold, levels, amplitude, seed and the correlation bound.
    paper_or_limits : Process, Paper or object
        A :class:`~gtawid.core.process.Process`, a :class:`~gtawid.io.paper.Paper` (its
        ``process``), or anything with ``operating_point`` and ``permitted_range``
        (low, high) mappings in input units (the inputs are then the keys of
        ``permitted_range``); an optional ``t95_ratio`` (or the process's
        ``excitation["t95_ratio"]``) sets the default hold.
    streams : callable, optional
        ``streams(d)`` is the generator of draw ``d``; default
        :func:`gtawid.core.seeds.excitation_stream` ``(spec.seed, d)``.

    Returns
    -------
    Excitation

    Raises
    ------
    GtawidError
        Bad limits, a default hold too long for the record, a GBN hold of one period
        or less, or no draw out of ``spec.max_draws`` meeting ``spec.max_xcorr``.

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> lim = SimpleNamespace(operating_point={"current": 120.0, "arc_length": 3.0},
    ...     permitted_range={"current": (105.0, 135.0), "arc_length": (1.0, 5.0)})
    >>> exc = design_excitation(ExcitationSpec(seed=1), lim)
    >>> exc.inputs.shape, bool(exc.max_abs_xcorr <= 0.3), exc.xcorr_pair
    ((2, 200), True, ('current', 'arc_length'))
    """
    names, op, ranges = _limits(paper_or_limits)
    min_hold = spec.min_hold
    if min_hold is None:
        ratio = _t95_ratio(paper_or_limits)
        min_hold = (float(ratio[0]) if ratio else T95_RATIO_MIN) * spec.period
        if min_hold > spec.samples * spec.period / 4:
            raise GtawidError(f"the default min_hold {min_hold:g} s (T95/T rule) exceeds "
                              f"a quarter of the record; give min_hold or more samples")
    if spec.kind == "gbn" and min_hold <= spec.period * (1 + 1e-9):
        raise GtawidError(f"min_hold must be > period = {spec.period:g} s for gbn, got "
                          f"{min_hold:g} s: the switching probability period/min_hold "
                          f"would be 1, a deterministic square wave that makes the "
                          f"inputs perfectly correlated; lengthen min_hold")
    hold = max(1, math.ceil(min_hold / spec.period - 1e-9))
    values = []
    for name in names:
        (lo, hi), x, a = ranges[name], op[name], spec.amplitude
        span = np.array([x - a * (x - lo), x + a * (hi - x)])
        count = spec.levels if spec.kind == "multilevel" else 2
        values.append(np.clip(np.linspace(span[0], span[1], count), lo, hi))
    degree = prbs_degree(-(-spec.samples // hold))
    generators = {
        "multilevel": lambda g, v, i: _multilevel(g, spec.samples, hold, v),
        "prbs": lambda g, v, i: _prbs(g, spec.samples, hold, v, degree,
                                      reverse=i % 2 == 1),
        "gbn": lambda g, v, i: _gbn(g, spec.samples, spec.period / min_hold, v),
    }
    streams = streams or (lambda d: excitation_stream(spec.seed, d))
    pairs = list(combinations(range(len(names)), 2))
    lags = np.arange(-spec.max_lag, spec.max_lag + 1) if pairs else np.zeros(0, dtype=int)
    best = math.inf
    for draw in range(spec.max_draws):
        gen = streams(draw)
        inputs = np.array([generators[spec.kind](gen, v, i) for i, v in enumerate(values)])
        corr = np.array([cross_correlation(inputs[a], inputs[b], spec.max_lag)[1]
                         for a, b in pairs]).reshape(len(pairs), lags.size)
        worst = float(np.max(np.abs(corr))) if pairs else 0.0
        if math.isfinite(worst) and worst <= spec.max_xcorr:
            break
        best = min(best, worst) if math.isfinite(worst) else best
    else:
        raise GtawidError(
            f"no {spec.kind} excitation with max |xcorr| <= {spec.max_xcorr:g} at lags "
            f"-{spec.max_lag}..{spec.max_lag} in {spec.max_draws} draws (best {best:.3g}): "
            f"the bound is too tight for {spec.samples} samples with holds of "
            f"{hold * spec.period:g} s; raise max_xcorr, samples or max_draws, or change "
            f"min_hold")
    pair_xcorr = {(names[a], names[b]): r for (a, b), r in zip(pairs, corr)}
    k = int(np.argmax(np.max(np.abs(corr), axis=1))) if pairs else None
    pe_max = min(spec.samples // 4, PE_MAX_ORDER)
    pe = {name: persistence_order(u, pe_max) for name, u in zip(names, inputs)}
    pe["joint"] = persistence_order(inputs, pe_max)
    log.info("excitation %s: %d draw(s), max |xcorr| %.3g, PE orders %s",
             spec.kind, draw + 1, worst, pe)
    return Excitation(
        t=np.arange(spec.samples) * spec.period, inputs=inputs, input_names=names,
        period=spec.period, spec=spec, xcorr=corr[k] if pairs else np.zeros(0),
        lags=lags, max_abs_xcorr=worst, pe_order=pe, draws=draw + 1,
        min_hold=float(min_hold), hold_samples=hold, operating_point=op,
        permitted_range=ranges, pe_max_order=pe_max, pair_xcorr=pair_xcorr,
        xcorr_pair=None if k is None else (names[pairs[k][0]], names[pairs[k][1]]),
        process=limits_process(paper_or_limits))
