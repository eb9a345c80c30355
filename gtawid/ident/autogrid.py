"""``--grid auto``: the search grid follows the data.

When a chosen delay or order is the grid's largest (``at_edge``), or an ARX model's
number of output lags ``na`` is ``max_na``, the criterion may want more than the grid
offers. :func:`extend` doubles the dimension at the edge (``max_order`` 15 -> 30,
``max_delay`` 25 -> 50, ``max_na`` 4 -> 8; from 0, to 1; an order extension first
narrows delays no choice comes near, :data:`NARROW_DELAY`), bounded by
(:func:`grid_bound`):

- the record length: the largest candidate must leave at least :data:`RECORD_MARGIN`
  scored samples per parameter in the shortest record, ``n - max_lag >= RECORD_MARGIN
  (n_inputs max_order + 1)`` (ARX: ``n - max(max_lag, max_na) >= RECORD_MARGIN
  (n_inputs max_order + max_na + 1)``);
- the persistence order of the excitation: an order beyond it cannot be told from a
  shorter one (the lag matrix of the inputs is rank deficient;
  :func:`gtawid.core.persistence.persistence_order` of the inputs jointly, the smallest
  over the experiments, checked only as far as an extension asks); for ARX,
  ``max_na + max_order`` at most it (Ljung 1999, Theorem 13.1: an open-loop experiment
  tells rational models of ``na`` and ``nb`` lags apart when the input is persistently
  exciting of order ``na + nb``);
- the search cost: at most :data:`MAX_STRUCTURES` structures per output (ARX: ``(max_na
  + 1)`` tables of the inputs' structures; ``max_na`` is widened only while that holds).

The caller (:func:`gtawid.workflows.fit`) decides the grid on a bounded sample, the
first :data:`SAMPLE_WELDS` welds (all of a store of no more): it fits them, searches
again on the wider grid and repeats until no choice is at the edge or the bound is
reached, and then fits the whole store once on the chosen grid (a choice at the edge
of that fit is said, not searched again). :class:`GridAuto` is what it did, recorded in
``models.json`` under ``settings.grid_auto`` when the grid changed.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from gtawid import defaults
from gtawid.core.experiment import Experiment
from gtawid.ident.search import Grid

RECORD_MARGIN = 4
"""Scored samples per parameter of the largest candidate that an extended grid leaves in
the shortest record."""

MAX_STRUCTURES = 5_000_000
"""Most structures per output an extended grid may score (the paper's default grid:
152,100 for two inputs), counted on the grid's delays ``0 .. max_delay``: a search with a
same-sample term (``min_lag`` 0) scores one delay more per input, ``((max_delay + 2)
max_order)^c`` structures (a third more for the glass furnace's three inputs)."""

NARROW_DELAY = 5
"""The fewest delays (0..NARROW_DELAY) :func:`extend` narrows the delay range to."""

SAMPLE_WELDS = 12
"""Most welds (the store's first) on which ``--grid auto`` decides the grid: their
individual models and the general model pooled over them are fitted on each trial
grid; the store is then fitted once. Each of the paper's three shipped stores (six
welds) is its own sample."""

GRID_MODES = defaults.GRID_MODES


@dataclass(frozen=True, eq=False)
class Bound:
    """The largest grid :func:`extend` may reach, and what sets each limit.

    Attributes
    ----------
    n_samples : int
        Measured samples of the shortest (training) record.
    n_inputs : int
    inputs : tuple of ndarray
        Each experiment's input deviations, shape (n_inputs, n): their persistence
        order is found only as far as an extension asks (:meth:`persistence`).
    """

    n_samples: int
    n_inputs: int
    inputs: tuple = ()
    _checked: dict = field(default_factory=dict, repr=False)

    def persistence(self, upto: int) -> int:
        """The persistence order of the inputs (jointly; the smallest over the
        experiments), checked up to ``upto``: a result equal to ``upto`` means at
        least that (:func:`gtawid.core.persistence.persistence_order`)."""
        from gtawid.core.persistence import persistence_order

        if upto not in self._checked:
            self._checked[upto] = min((persistence_order(u, upto) for u in self.inputs),
                                      default=upto)
        return self._checked[upto]

    def max_order(self, max_delay: int, want: int | None = None) -> tuple[int, str]:
        """The largest order with this ``max_delay`` (up to ``want``, when given), and
        the limit that sets it."""
        c, m = self.n_inputs, RECORD_MARGIN
        record = (self.n_samples - max_delay - m) // (m * c + 1)
        cost = int(MAX_STRUCTURES ** (1 / c) // (max_delay + 1))
        limits = [(record, "the record length"),
                  (cost, f"the search cost ({MAX_STRUCTURES:,} structures)")]
        top = min(record, cost) if want is None else min(record, cost, want)
        pe = self.persistence(max(top, 1))
        if pe < top:                    # else it is at least top: no limit there
            limits.append((pe, "the persistence order of the excitation"))
        return min(limits, key=lambda x: x[0])

    def max_delay(self, max_order: int) -> tuple[int, str]:
        """The largest delay with this ``max_order``, and the limit that sets it."""
        c, m = self.n_inputs, RECORD_MARGIN
        record = self.n_samples - max_order - m * (c * max_order + 1)
        cost = int(MAX_STRUCTURES ** (1 / c) // max_order) - 1
        return min([(record, "the record length"),
                    (cost, f"the search cost ({MAX_STRUCTURES:,} structures)")],
                   key=lambda x: x[0])

    def max_na(self, max_delay: int, max_order: int, want: int) -> tuple[int, str]:
        """The largest ``max_na`` (up to ``want``) of an ARX search on the grid
        ``(max_delay, max_order)``, and the limit that sets it (module docstring)."""
        c, m, lag = self.n_inputs, RECORD_MARGIN, max_delay + max_order
        # n - max(lag, na) >= m (c M + na + 1): na <= lag first, then na > lag
        record = (self.n_samples - lag) // m - (c * max_order + 1)
        if record > lag:
            record = (self.n_samples - m * (c * max_order + 1)) // (m + 1)
        cost = MAX_STRUCTURES // ((max_delay + 1) * max_order) ** c - 1
        limits = [(record, "the record length"),
                  (cost, f"the search cost ({MAX_STRUCTURES:,} structures)")]
        top = min(record, cost, want)
        pe = self.persistence(max(top + max_order, 1))
        if pe < top + max_order:
            limits.append((pe - max_order, "the persistence order of the excitation"))
        return min(limits, key=lambda x: x[0])

    def to_dict(self) -> dict:
        """What bounded the grid: the record, the persistence order as far as it was
        checked (``{"checked_to": k, "order": p}``; p = k: at least k), the margins."""
        done = max(self._checked, default=None)
        return {"n_samples": self.n_samples, "record_margin": RECORD_MARGIN,
                "max_structures": MAX_STRUCTURES,
                "persistence_order": None if done is None else {
                    "checked_to": done, "order": self._checked[done]}}


def grid_bound(experiments: Iterable[Experiment]) -> Bound:
    """The :class:`Bound` of (training) experiments: their shortest record (measured
    samples of every output) and their inputs (for the persistence order)."""
    n, c, inputs = None, 0, []
    for e in experiments:
        c = len(e.input_names)
        m = int(np.asarray(e.measured, dtype=bool).sum(axis=1).min())
        n = m if n is None else min(n, m)
        inputs.append(e.input_deviations())
    return Bound(n_samples=n or 0, n_inputs=c, inputs=tuple(inputs))


DIMENSIONS = ("delay", "order", "na")
"""What :func:`extend` widens, in the order it says them."""


def edges(rows: Iterable[Mapping], max_na: int | None = None) -> tuple[list[str], int]:
    """The dimensions (``delay``, ``order``; ``na`` of an ARX fit of ``max_na`` > 0 output
    lags) at the grid's edge in any row of a fit's table
    (:meth:`gtawid.ident.identify.Identification.to_rows`: ``at_edge``, ``na``), and the
    largest chosen delay."""
    rows = list(rows)
    found = {k for r in rows for k in r.get("at_edge", ())}
    if max_na and any(int(r.get("na", 0)) >= max_na for r in rows):
        found.add("na")
    return ([k for k in DIMENSIONS if k in found],
            max((int(r["delay"]) for r in rows), default=0))


@dataclass(frozen=True)
class Extension:
    """One widening of the grid: from ``before`` to ``after`` because of ``at_edge``;
    ``na``: ``(max_na before, after)`` of an ARX search (None: not one)."""

    before: Grid
    after: Grid
    at_edge: tuple[str, ...]
    limits: tuple[str, ...] = ()
    na: tuple[int, int] | None = None

    def line(self) -> str:
        """What was done, in one line."""
        changed = [f"max_{k} {getattr(self.before, f'max_{k}')} -> "
                   f"{getattr(self.after, f'max_{k}')}" for k in ("delay", "order")
                   if getattr(self.before, f"max_{k}") != getattr(self.after, f"max_{k}")]
        if self.na is not None and self.na[0] != self.na[1]:
            changed.append(f"max_na {self.na[0]} -> {self.na[1]}")
        said = f"; bounded by {', '.join(self.limits)}" if self.limits else ""
        were = "was" if len(self.at_edge) == 1 else "were"
        return (f"--grid auto: a chosen {' and '.join(self.at_edge)} {were} the grid's "
                f"largest: {', '.join(changed)}{said}; searching again")

    def to_dict(self) -> dict:
        return {"at_edge": list(self.at_edge),
                "max_delay": [self.before.max_delay, self.after.max_delay],
                "max_order": [self.before.max_order, self.after.max_order],
                **({} if self.na is None else {"max_na": list(self.na)}),
                "bounded_by": list(self.limits)}


@dataclass(frozen=True)
class GridAuto:
    """What ``--grid auto`` did: the grid it started from, its bound, its extensions,
    and (when it stopped with a choice still at the edge) why: said, not recorded (the
    ``at_edge`` flags of ``models.json`` record it).

    ``sample``: ``(k, n)`` when the grid was decided on the first k of a store's n welds
    (None: the store is its own sample); ``left``: the dimensions still at the edge in
    the fit of all n on the chosen grid (said, not searched again); ``start_na``: the
    ``max_na`` an ARX search started from (None: not one)."""

    start: Grid
    bound: Bound | None = None
    extensions: tuple[Extension, ...] = ()
    stopped: str | None = None
    sample: tuple[int, int] | None = None
    left: tuple[str, ...] = ()
    start_na: int | None = None

    @property
    def max_na(self) -> int | None:
        """The ``max_na`` reached (None: not an ARX search)."""
        return self.extensions[-1].na[1] if self.extensions and self.start_na is not None \
            else self.start_na

    def lines(self) -> list[str]:
        """One line per extension, and one if it stopped at the bound; of a sample, one
        before them naming it (when there is any) and one for the store's edge."""
        out = [x.line() for x in self.extensions]
        if self.stopped:
            out.append(f"--grid auto: {self.stopped}")
        if self.sample is None:
            return out
        k, n = self.sample
        grid = self.extensions[-1].after if self.extensions else self.start
        if out:
            out = [f"--grid auto: deciding the grid on the first {k} of {n:,} welds"] + out
            out.append(f"--grid auto: fitting all {n:,} welds once, max_delay "
                       f"{grid.max_delay}, max_order {grid.max_order}"
                       + ("" if self.max_na is None else f", max_na {self.max_na}"))
        if self.left:
            are = "is" if len(self.left) == 1 else "are"
            out.append(f"--grid auto: in the fit of all {n:,} welds a chosen "
                       f"{' and '.join(self.left)} {are} the grid's largest (it was "
                       f"decided on the first {k}): not searched again; widen "
                       "--max-delay / --max-order (--max-na) to fit them on a wider "
                       "grid")
        return out

    def to_dict(self) -> dict:
        """``settings.grid_auto`` of ``models.json`` (``sample``: the welds it was
        decided on and the store's, only when they differ)."""
        return {"start": {"max_delay": self.start.max_delay,
                          "max_order": self.start.max_order,
                          **({} if self.start_na is None else {"max_na": self.start_na})},
                "bound": None if self.bound is None else self.bound.to_dict(),
                "extensions": [x.to_dict() for x in self.extensions],
                **({} if self.sample is None else
                   {"sample": {"welds": self.sample[0], "of": self.sample[1]}})}


def extend(grid: Grid, at_edge: Sequence[str], bound: Bound,
           largest_delay: int | None = None, max_na: int | None = None
           ) -> Extension | None:
    """The next grid: each dimension in ``at_edge`` doubled (0 -> 1), within ``bound``;
    None when the bound leaves no room to widen any of them. ``max_na``: that of an ARX
    search (``na`` in ``at_edge`` doubles it, on the widened grid's cost and record).

    When only the order is at the edge and ``largest_delay`` (the largest chosen delay)
    is given, the delays are narrowed first to ``0..max(NARROW_DELAY, 2 largest_delay)``
    (never widened by this): the structures grow as ``((max_delay + 1) max_order) **
    n_inputs``, so delays no choice comes near would cost the longer orders a slow
    channel needs. A choice at the narrowed edge widens it again on the next round.
    """
    order, delay, limits = grid.max_order, grid.max_delay, []
    if "order" in at_edge:
        narrowed = delay
        if "delay" not in at_edge and largest_delay is not None:
            narrowed = min(delay, max(NARROW_DELAY, 2 * largest_delay))
        want = max(order + 1, 2 * order)
        top, why = bound.max_order(narrowed, want)
        if top < want:
            limits.append(why)
        if min(want, top) > order:          # narrow the delays only for a longer order
            order, delay = min(want, top), narrowed
    if "delay" in at_edge:
        top, why = bound.max_delay(order)
        want = max(delay + 1, 2 * delay)
        if top < want:
            limits.append(why)
        delay = max(delay, min(want, top))
    na = max_na
    if "na" in at_edge and max_na is not None:
        want = max(max_na + 1, 2 * max_na)
        top, why = bound.max_na(delay, order, want)
        if top < want:
            limits.append(why)
        na = max(max_na, min(want, top))
    after = Grid(delay, order)
    if after == grid and na == max_na:
        return None
    return Extension(grid, after, tuple(at_edge), tuple(dict.fromkeys(limits)),
                     None if max_na is None else (max_na, na))


def stopped_line(grid: Grid, at_edge: Sequence[str], bound: Bound,
                 max_na: int | None = None) -> str:
    """Why :func:`extend` could not widen ``grid`` (and ``max_na``): the limits of the
    dimensions."""
    why = []
    if "order" in at_edge:
        why.append(f"max_order {grid.max_order} ({bound.max_order(grid.max_delay)[1]})")
    if "delay" in at_edge:
        why.append(f"max_delay {grid.max_delay} ({bound.max_delay(grid.max_order)[1]})")
    if "na" in at_edge and max_na is not None:
        limit = bound.max_na(grid.max_delay, grid.max_order, max_na + 1)[1]
        why.append(f"max_na {max_na} ({limit})")
    are = "is" if len(at_edge) == 1 else "are"
    return (f"a chosen {' and '.join(at_edge)} {are} still the grid's largest, at the "
            f"bound: {', '.join(why)}")
