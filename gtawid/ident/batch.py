"""Batch identification of a store's welds with bounded memory: ``gtawid fit`` into a
batch file (``-o x.h5``) or into ``models.json`` (:class:`ModelsFit`, ``stacked=True``).

The store is checked whole once (:func:`gtawid.io.store.store_version`) and the welds are
split into chunks of :data:`CHUNK` experiments, in store order. A task
(:func:`identify_chunk`) reads its chunk from the store itself, and for every weld runs the
same individual identification as :func:`gtawid.ident.identify.identify` (search, fit,
diagnostics; its ``models.json`` entry) and adds the weld's term to the pooled Gram matrix
of the general model (:mod:`gtawid.ident.pooled`). A weld that fails (a dead channel, a
record too short for the grid, a damaged group in the store) is reported by name and
left out of the general model; the batch goes on. The executor
(:mod:`gtawid.ident.executor`) hands the weld results back in store order, to be written
one by one and dropped, and sums the Gram matrices along a fixed tree. The general model
is searched and fitted from the sum at the end.

Memory: a chunk's experiments and results, one Gram matrix per output and per tree level,
and per weld its sample count and lag means (``n_inputs * max_lag + 2`` numbers per
output): nothing grows with the number of welds but these and the results themselves.
The chunks, and so the rounding of every sum, do not depend on the executor or the
number of workers: the results are the same bytes.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
import warnings
from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from gtawid import defaults
from gtawid.core.experiment import Experiment
from gtawid.errors import GtawidError, SearchError
from gtawid.core.model import OutputModel
from gtawid.core.regressors import stack
from gtawid.ident.diagnostics import Diagnostics, ResidualTerms, kstep_errors, residual_terms
from gtawid.ident.average import record
from gtawid.ident.executor import DEFAULT_EXECUTOR, Executor, check_executor
from gtawid.ident.identify import GENERAL, Settings, identify, training_split, with_edges
from gtawid.ident.pooled import PooledFit, PooledGram, WeldMoments, accumulate, fit_pooled, \
    pooled_search, stacked_entry
from gtawid.ident.search import SearchResult

if TYPE_CHECKING:  # pandas is imported where a frame is built: fit starts without it
    import pandas as pd

    from gtawid.io.store import StoreVersion

log = logging.getLogger("gtawid")

CHUNK = 16
"""Welds per task: large enough that a task's overhead (a Dask round trip, opening the
store) is small beside its work (about 0.2 s per weld on the default grid), small enough
that the progress and the memory stay fine-grained."""

TASKS_MIN = 8
"""A batch of fewer than ``TASKS_MIN * CHUNK`` welds is cut into at least this many tasks
(:func:`task_size`), so that a small one (the paper's six experiments) keeps the workers
busy instead of running as one task."""


def task_size(welds: int, chunk: int = CHUNK) -> int:
    """Welds per task for a batch of ``welds``: ``chunk``, fewer for a small batch (at
    least :data:`TASKS_MIN` tasks). It depends on the welds alone, never on the workers,
    so the sums are the same bytes whichever executor runs them.

    >>> task_size(6), task_size(60), task_size(10_000)
    (1, 8, 16)
    """
    return max(1, min(chunk, -(-welds // TASKS_MIN)))


STACKED_COVARIANCE_MAX = 2000
"""Welds up to which the general model's entry in ``models.json`` holds the covariance
of all its parameters, every weld's intercept included (``(welds + p)^2`` numbers: about
80 MB of JSON per output at 2,000 welds, growing with the square). Beyond, it holds the
coefficients' covariance and the intercepts' standard errors (``intercept_se``), as a
batch file does: the same keys with the same meaning, over fewer parameters."""


@dataclass(frozen=True, eq=False)
class WeldResult:
    """One weld's individual model, or why it failed.

    Attributes
    ----------
    name : str
        Experiment name.
    entry : dict or None
        Its ``models.json`` entry (``experiments``, ``outputs``); None if it failed.
    error : str or None
        The one-line reason it failed.
    warnings : tuple of (str, type)
        Warnings its identification raised: message and category.
    operating_point : dict of str to float
        The weld's operating point (A, mm).
    moments : dict of str to WeldMoments
        Per output, what the general model's offsets need.
    """

    name: str
    entry: dict | None = None
    error: str | None = None
    warnings: tuple[tuple[str, type], ...] = ()
    operating_point: dict = field(default_factory=dict)
    moments: dict = field(default_factory=dict)
    experiment: Experiment | None = None
    """The weld as read, handed back for the second pass (:data:`KEEP_BYTES`)."""


def _read_chunk(store: StoreVersion, names: Sequence[str], shas: Sequence[str | None],
                have: Sequence[Experiment | None] | None = None
                ) -> list[tuple[str, Experiment | str]]:
    """The chunk's experiments, or for each one that cannot be read, the reason.

    A task reads its own chunk (the store's checked version travels, not the arrays):
    the one place in ``ident`` that opens a file, imported here so that the room stays
    free of I/O. A store that cannot be read at all is one :class:`StoreError`. The
    experiments given in ``have`` (None where there is none) are not read again.
    """
    from gtawid.io.store import read_parts

    got = {n: e for n, e in zip(names, have or ()) if e is not None}
    missing = [(n, s) for n, s in zip(names, shas) if n not in got]
    if missing:
        got.update(read_parts(store, *map(list, zip(*missing))))
    return [(n, got[n]) for n in names]


KEEP_BYTES = 64 * 2 ** 20
"""At most this much of the welds (their arrays) a batch with a general model keeps
between its passes, so that the second pass (:func:`diagnose_chunk`, the general
model's diagnostics) does not read the store again. On the local pool the first pass's
tasks hand back the welds they read and this process keeps them for the second's tasks.
On Dask each worker keeps the welds its first-pass tasks read (no arrays travel), and
each second-pass task is sent to the worker that read its welds (any other if that one
is gone: it reads them again). Beyond the bound the oldest go first (and are read
again): about 8,000 welds of 200 samples."""


class _Kept:
    """The welds a batch keeps between its two passes (:data:`KEEP_BYTES`), oldest
    first (thread-safe: a Dask worker may run tasks in threads)."""

    def __init__(self, limit: int | None = None) -> None:
        self.limit = KEEP_BYTES if limit is None else limit
        self.items, self.nbytes = {}, 0
        self._lock = threading.Lock()

    def put(self, key: Hashable, exp: Experiment) -> None:
        size = exp.inputs.nbytes + exp.outputs.nbytes + exp.measured.nbytes + exp.t.nbytes
        with self._lock:
            self._take(key)
            self.items[key] = (exp, size)
            self.nbytes += size
            while self.nbytes > self.limit:
                self._take(next(iter(self.items)))

    def take(self, key: Hashable) -> Experiment | None:
        """The weld kept as ``key``, no longer kept; None if there is none."""
        with self._lock:
            return self._take(key)

    def _take(self, key: Hashable) -> Experiment | None:
        exp, size = self.items.pop(key, (None, 0))
        self.nbytes -= size
        return exp


_WORKER_KEPT = _Kept()
"""The welds this process's first-pass tasks read with ``keep="worker"`` (a Dask worker),
keyed by ``(StoreVersion, name)``, for the second pass's tasks sent here."""


def _identify_weld(exp: Experiment, settings: Settings
                   ) -> tuple[WeldResult, dict[str, PooledGram]]:
    """The individual identification of one weld and its terms of the pooled Gram."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        one = identify([exp], dataclasses.replace(settings, general=False, jobs=1))
    fitted = one.models[exp.name]
    grams, moments = {}, {}
    if settings.general:
        train = training_split(exp, settings.validate)[0]
        # with joint offsets the weld's term is the Gram matrix its own search scored
        # from (the same samples, centred on its means): not built again
        same = (settings.offsets == "joint" and train is exp and settings.min_lag != 0
                and settings.model_class == "ma")
        for o, r in fitted.outputs.items():
            base = r.fit.model.intercept_for(None) if settings.offsets == "individual" else None
            grams[o], moments[o] = accumulate(
                train, o, settings.grid.max_lag, settings.offsets, base,
                gram=r.search.gram if same and r.search is not None else None)
    return WeldResult(exp.name, one.to_dict()["models"][exp.name],
                      warnings=tuple((str(w.message), w.category) for w in caught),
                      operating_point=dict(exp.operating_point), moments=moments), grams


def add_grams(a: dict | None, b: dict | None) -> dict | None:
    """Sum two ``{output: PooledGram}`` (None is the empty sum)."""
    if a is None or b is None:
        return a if b is None else b
    return {o: a[o] + b[o] for o in a}


def identify_chunk(store: StoreVersion, names: Sequence[str], shas: Sequence[str | None],
                   settings: Settings, keep: bool | str = False,
                   have: Sequence[Experiment | None] | None = None
                   ) -> tuple[list[WeldResult], dict[str, PooledGram] | None]:
    """Identify the welds ``names`` of ``store`` (a task: it reads them itself; ``shas``
    their digests, from :func:`gtawid.io.store.store_version`; ``keep``: True hands back
    each weld read in its result, ``"worker"`` keeps it in this process, for the second
    pass, :data:`KEEP_BYTES`; ``have``: the welds already read, None for those to read,
    given to a task that runs in the process that read them).

    Returns
    -------
    (list of WeldResult, dict or None)
        One result per name, in order, and the chunk's sum of the pooled Gram matrices
        per output (None when no weld of the chunk was fitted).
    """
    results, total = [], None
    for name, exp in _read_chunk(store, names, shas, have):
        if isinstance(exp, str):
            results.append(WeldResult(name, error=exp))
            continue
        try:
            weld, grams = _identify_weld(exp, settings)
        except GtawidError as e:
            results.append(WeldResult(name, error=str(e)))
            continue
        results.append(dataclasses.replace(weld, experiment=exp) if keep is True else weld)
        if keep == "worker":
            _WORKER_KEPT.put((store, name), exp)
        total = add_grams(total, grams or None)
    return results, total


def diagnose_chunk(store: StoreVersion, names: Sequence[str], shas: Sequence[str | None],
                   settings: Settings, models: dict[str, OutputModel],
                   have: Sequence[Experiment | None] | None = None
                   ) -> tuple[list[tuple[str, dict, dict]], None]:
    """The general model's residual terms on the welds ``names`` (a task of the second
    pass; ``models`` carries the intercepts of these welds only; ``have`` the welds the
    first pass read, None for those to read again; without ``have``, those this process
    kept, :data:`_WORKER_KEPT`).

    Returns
    -------
    (list, None)
        Per weld ``(name, {output: ResidualTerms}, {output: (n, rms)})``, the last the
        held-out prediction errors (empty without ``settings.validate``).
    """
    out = []
    if have is None:
        have = [_WORKER_KEPT.take((store, n)) for n in names]
    for name, exp in _read_chunk(store, names, shas, have):
        if isinstance(exp, str):
            raise SearchError(f"weld {name!r} cannot be read again: {exp}")
        train, held = training_split(exp, settings.validate)
        terms, errors = {}, {}
        for o, om in models.items():
            data = stack([train], o, settings.grid.max_lag)
            x = data.columns(om.structure)
            coefs = np.concatenate([c.coefficients for c in om.channels.values()])
            resid = data.y - om.intercept_for(name) - x @ coefs
            terms[o] = residual_terms(resid, data.rows, train.input_deviations())
            if settings.validate is not None:
                j = exp.output_names.index(o)
                k = held[(held >= settings.grid.max_lag) & exp.measured[j, held]]
                v = kstep_errors(om, [exp], o, {name: k})
                errors[o] = (v["n_samples"], v["rms"][0])
        out.append((name, terms, errors))
    return out, None


@dataclass(frozen=True, eq=False)
class GeneralOutput:
    """The general model of one output from the pooled Gram matrix."""

    search: SearchResult
    fit: PooledFit
    diagnostics: Diagnostics | None = None
    moments: tuple[WeldMoments, ...] = ()
    offsets: str = defaults.FIT_OFFSETS
    gain_intervals: dict | None = None
    """The recorded static-gain intervals (:func:`gtawid.analysis.intervals.record`)."""

    def to_dict(self, top: int = defaults.FIT_TOP, stacked: bool = False) -> dict:
        """The entry of a batch file (coefficients' covariance, ``intercept_se``), or with
        ``stacked`` that of ``models.json`` (:func:`gtawid.ident.pooled.stacked_entry`:
        every intercept a parameter, the covariance streamed by rows); beyond
        :data:`STACKED_COVARIANCE_MAX` welds ``models.json`` gets the batch file's entry
        too (docs/models-json.md)."""
        fit = (stacked_entry(self.fit, self.moments, self.offsets)
               if stacked and len(self.moments) <= STACKED_COVARIANCE_MAX
               else self.fit.to_dict())
        return {**with_edges(fit, self.search), "search": self.search.to_dict(top),
                "diagnostics": None if self.diagnostics is None else
                self.diagnostics.to_dict(),
                **({} if self.gain_intervals is None else
                   {"gain_intervals": self.gain_intervals})}


@dataclass(frozen=True, eq=False)
class BatchResult:
    """What :func:`identify_batch` did.

    Attributes
    ----------
    welds : int
        Welds in the batch.
    fitted : int
        Welds whose individual model was fitted.
    failed : dict of str to str
        ``{weld: reason}`` of those that failed, in store order (and ``general`` when the
        general model could not be fitted).
    general : dict of str to GeneralOutput
        The general model per output (empty with ``general=False`` or no weld fitted).
    settings : Settings
    operating_point : dict of str to float
        The welds' common operating point (A, mm).
    seconds : float
        Wall time (s).
    n_structures : int
        Structures scored over all searches.
    """

    welds: int
    fitted: int
    failed: dict[str, str]
    general: dict[str, GeneralOutput]
    settings: Settings
    operating_point: dict[str, float]
    seconds: float
    n_structures: int

    @property
    def rate(self) -> float:
        """Welds per second."""
        return self.welds / self.seconds if self.seconds > 0 else float("nan")

    def to_frame(self) -> pd.DataFrame:
        """One row per output and input of the general model (as ``gtawid fit`` prints)."""
        import pandas as pd

        return pd.DataFrame(self.to_rows())

    def to_rows(self) -> list[dict]:
        """The rows of :meth:`to_frame` as dicts (what ``gtawid fit`` prints, without
        importing pandas)."""
        return [{"model": GENERAL, "output": o, "input": inp, "delay": ch.delay,
                 "order": ch.order, "static_gain": ch.static_gain, "sigma": g.fit.sigma,
                 "n_samples": g.fit.n_samples}
                for o, g in self.general.items() for inp, ch in g.fit.model.channels.items()]

    def summary(self) -> str:
        """One line, then one line per failed weld."""
        head = (f"{self.fitted} of {self.welds} welds identified in {self.seconds:.1f} s "
                f"({self.rate:.2f} welds/s)")
        if not self.failed:
            return head
        lines = [f"{head}; {len(self.failed)} failed:"]
        lines += [f"  {name}: {why}" for name, why in self.failed.items()]
        return "\n".join(lines)


@dataclass(eq=False)
class ModelsFit:
    """What ``gtawid fit --out models.json`` prints and reports, gathered entry by entry
    as the models are written (a row per channel, a diagnostics row and the five best
    candidates per model and output: nothing of the fits themselves).

    Attributes
    ----------
    settings : Settings
    batch : BatchResult or None
        The batch that wrote the file (set when it is done).
    report : bool
        Keep what the ``--report`` Markdown needs (the diagnostics rows and the
        candidates: about 10 kB per weld); without it only the rows and edge notes.
    """

    settings: Settings
    batch: BatchResult | None = None
    report: bool = True
    rows: list = field(default_factory=list)
    diagnostics: list = field(default_factory=list)
    tops: list = field(default_factory=list)
    edges: list = field(default_factory=list)
    lag_zero: list = field(default_factory=list)
    validation: object | None = None
    """The :class:`~gtawid.ident.validation.Validation` on held-out welds, if asked."""

    REPORT_TOP = 5
    """Candidates per model and output in the report."""

    def add(self, name: str, entry: dict) -> None:
        """Take what is printed and reported of one written entry."""
        from gtawid.ident.identify import diagnostics_row, edge_notes, entry_rows, lag_zero_notes

        self.rows += entry_rows(name, entry)
        self.edges += edge_notes(name, entry, self.settings.grid)
        self.lag_zero += lag_zero_notes(name, entry, self.settings.min_lag)
        for o, d in entry["outputs"].items() if self.report else ():
            self.diagnostics.append(diagnostics_row(name, o, d))
            self.tops.append((name, o, d["search"]["top"][:self.REPORT_TOP]))

    def to_rows(self) -> list[dict]:
        """One row per model, output and input (as :meth:`Identification.to_rows`)."""
        return list(self.rows)

    @property
    def n_structures(self) -> int:
        return self.batch.n_structures

    @property
    def seconds(self) -> float:
        return self.batch.seconds

    def to_markdown(self) -> str:
        """The ``--report`` Markdown (:func:`gtawid.ident.identify.models_markdown`)."""
        from gtawid.ident.identify import models_markdown

        return models_markdown(self.settings, self.n_structures, self.diagnostics,
                               self.tops, self.REPORT_TOP, self.edges, self.validation)

    def edge_notes(self) -> list[str]:
        """A phrase per channel at the grid's edge (as :meth:`Identification.edge_notes`)."""
        return list(self.edges)

    def edge_summary(self, fmt: str = "text") -> str:
        """:func:`gtawid.ident.identify.edge_summary` of the written entries."""
        from gtawid.ident.identify import edge_summary

        return edge_summary(self.edges, fmt)

    def lag_zero_summary(self, fmt: str = "text") -> str:
        """The written entries' :func:`gtawid.ident.identify.lag_zero_notes` (as
        :meth:`Identification.lag_zero_summary`)."""
        from gtawid.ident.identify import LAG_ZERO_HEADING, notes_summary

        return notes_summary(LAG_ZERO_HEADING, self.lag_zero, fmt)


def identify_batch(store: str, settings: Settings = Settings(), *,
                   write: Callable[[str, dict], None], fail: Callable[[str, str], None],
                   experiments: Sequence[str] | None = None,
                   executor: str = DEFAULT_EXECUTOR, scheduler: str | None = None,
                   fail_fast: bool = False, chunk: int | None = None,
                   progress: Callable[[int, int], None] | None = None,
                   stacked: bool = False,
                   read_before: Mapping[str, Experiment] | None = None) -> BatchResult:
    """Identify every weld of ``store`` and the general model, streaming the results.

    Parameters
    ----------
    store : str
        The HDF5 store (its path travels to the tasks, never its arrays).
    settings : Settings
        As for :func:`gtawid.ident.identify.identify`; ``settings.jobs`` workers.
    write : callable
        ``write(name, entry)`` for each fitted model in store order, then ``"general"``.
    fail : callable
        ``fail(name, reason)`` for each weld that failed.
    experiments : sequence of str, optional
        Only these welds (default: all, in store order).
    executor : {"processes", "dask"}
        :mod:`gtawid.ident.executor`.
    scheduler : str, optional
        A Dask scheduler address (``tcp://host:8786``).
    fail_fast : bool
        Stop at the first weld that fails (raising :class:`SearchError`) instead of
        going on.
    chunk : int, optional
        Welds per task (default :func:`task_size`).
    progress : callable, optional
        ``progress(done, total)`` after every chunk (welds).
    stacked : bool
        Write the general model's entry as ``models.json`` holds it
        (:meth:`GeneralOutput.to_dict`), not as a batch file does.
    read_before : mapping of str to Experiment, optional
        Welds the caller has read from ``store`` as :func:`gtawid.io.store.read_parts`
        reads them (the first weld it checked, say): when the tasks run in this process
        they take these instead of reading them again; a pool's or a cluster's read
        their own (no arrays travel).

    Returns
    -------
    BatchResult

    Raises
    ------
    SearchError
        No welds; with ``fail_fast`` the first failure; welds with different operating
        points; a general model that cannot be fitted.
    StoreError
        The store cannot be opened or lacks a named weld.
    """
    check_executor(executor, settings.jobs, scheduler)
    t0 = time.perf_counter()
    from gtawid.io.store import store_version

    version, names, shas = store_version(store)
    digests = dict(zip(names, shas))
    if experiments is not None:
        have = set(names)
        missing = [n for n in experiments if n not in have]
        if missing:
            raise SearchError(f"{store}: no experiment {', '.join(map(repr, missing))}")
        keep = set(experiments)
        names = [n for n in names if n in keep]
    if not names:
        raise SearchError("the store holds no experiments")
    # one weld, joint offsets: its general model is its individual one (the same
    # search and fit; only the offset becomes the one weld's): searched once
    alone = settings.general and stacked and settings.offsets == "joint" and len(names) == 1
    chunk = task_size(len(names)) if chunk is None else chunk
    keep = (False if not settings.general or alone else      # pass 2's welds (KEEP_BYTES)
            True if executor == "processes" else "worker")
    kept = _Kept()
    tasks = [(version, part, [digests[n] for n in part],
              dataclasses.replace(settings, general=False) if alone else settings, keep)
             for part in _chunks(names, chunk)]
    failed: dict[str, str] = {}
    moments: dict[str, list[WeldMoments]] = {}
    bases: dict[str, dict[str, float]] = {}           # each weld's own b0 (individual)
    fitted: list[str] = []
    state = {"done": 0, "op": None, "structures": 0}

    def consume(welds: list[WeldResult]) -> None:
        for w in welds:
            if w.error is not None:
                if fail_fast:
                    raise SearchError(f"weld {w.name!r} failed: {w.error}")
                failed[w.name] = w.error
                fail(w.name, w.error)
                log.info("weld %s failed: %s", w.name, w.error)
                continue
            for message, category in w.warnings:
                warnings.warn(f"weld {w.name}: {message}", category, stacklevel=2)
            if state["op"] is None:
                state["op"] = w.operating_point
            elif w.operating_point != state["op"]:
                raise SearchError(f"weld {w.name!r} has operating point {w.operating_point}, "
                                  f"the batch {state['op']}; fit them apart (--experiments)")
            fitted.append(w.name)
            if w.experiment is not None:
                kept.put(w.name, w.experiment)
            for o, m in w.moments.items():
                moments.setdefault(o, []).append(m)
                bases.setdefault(o, {})[w.name] = w.entry["outputs"][o]["intercept"]
            state["structures"] += sum(o["search"]["n_structures"]
                                       for o in w.entry["outputs"].values())
            write(w.name, w.entry)
            if alone:
                write(GENERAL, general_of_one(w.name, w.entry))
        state["done"] += len(welds)
        if progress is not None:
            progress(state["done"], len(names))

    general: dict[str, GeneralOutput] = {}
    with Executor(executor, settings.jobs, scheduler) as pool:
        if read_before and pool.in_process:
            tasks = [(*t, [read_before.get(n) for n in t[1]]) for t in tasks]
        grams = pool.map_reduce(identify_chunk, tasks, add_grams, consume)
        if settings.general and grams is not None:
            try:
                for o, g in grams.items():
                    res = pooled_search(g, settings.grid, criterion=settings.criterion,
                                        alpha=settings.alpha)
                    general[o] = GeneralOutput(res, fit_pooled(
                        g, moments[o], res.structure, base=bases[o],
                        criterion=settings.criterion), moments=tuple(moments[o]),
                        offsets=settings.offsets, gain_intervals=record(g.gram, res))
                    res.release()              # the table's fit term: not needed any more
                    state["structures"] += res.n_structures
            except GtawidError as e:           # the individual models are kept
                general = {}
                failed[GENERAL] = str(e)
                fail(GENERAL, str(e))
            if general:
                where = ({n: w for part, w in zip(_chunks(names, chunk), pool.placed)
                          for n in part} if pool.placed else {})
                general = _diagnose_general(pool, version, digests, fitted, general,
                                            settings, chunk, progress, len(names), kept,
                                            where)
                write(GENERAL, {"experiments": fitted,
                                "outputs": {o: g.to_dict(settings.top, stacked)
                                            for o, g in general.items()}})
    return BatchResult(welds=len(names), fitted=len(fitted), failed=failed, general=general,
                       settings=settings, operating_point=dict(state["op"] or {}),
                       seconds=time.perf_counter() - t0,
                       n_structures=state["structures"])


def general_of_one(name: str, entry: dict) -> dict:
    """The general model of a single weld ``name`` from its individual ``models.json``
    entry: with joint offsets the pooled search and fit of one weld are its own, so the
    entry is the same but for ``experiments`` and each output's ``intercept``, a mapping
    ``{name: b0}`` as a general model's is."""
    import copy

    out = copy.deepcopy(dict(entry))
    out["experiments"] = [name]
    for d in out["outputs"].values():
        d["intercept"] = {name: d["intercept"]}
    return out


def _chunks(names: Sequence[str], chunk: int) -> list[list[str]]:
    """``names`` cut into consecutive runs of ``chunk`` (the last may be shorter)."""
    return [list(names[i:i + chunk]) for i in range(0, len(names), chunk)]


def _diagnose_general(pool: Executor, store: StoreVersion, digests: dict[str, str | None],
                      fitted: list[str], general: dict[str, GeneralOutput],
                      settings: Settings, chunk: int,
                      progress: Callable[[int, int], None] | None,
                      done: int, kept: _Kept, where: dict[str, str]
                      ) -> dict[str, GeneralOutput]:
    """The second pass: the general model's residual diagnostics (and held-out errors),
    summed weld by weld in store order as :func:`residual_diagnostics` sums them; on
    Dask each task sent to the worker that read its first weld (``where``)."""
    def models_for(names: list[str]) -> dict[str, OutputModel]:
        return {o: dataclasses.replace(g.fit.model,
                                       intercept={n: g.fit.offsets[n] for n in names})
                for o, g in general.items()}
    parts = _chunks(fitted, chunk)
    tasks = [(store, part, [digests[n] for n in part], settings, models_for(part),
              None if where else [kept.take(n) for n in part]) for part in parts]
    terms: dict[str, ResidualTerms] = {}
    errors = {o: [0.0, 0] for o in general}
    total = done + len(fitted)

    def consume(welds: list) -> None:
        nonlocal done
        for _, t, e in welds:
            for o, term in t.items():
                terms[o] = term if o not in terms else terms[o].then(term)
            for o, (n, rms) in e.items():
                if n:
                    errors[o][0] += rms ** 2 * n
                    errors[o][1] += n
        done += len(welds)
        if progress is not None:
            progress(done, total)

    pool.map_reduce(diagnose_chunk, tasks, add_grams, consume,
                    where=[where.get(part[0]) for part in parts] if where else None)
    out = {}
    for o, g in general.items():
        diag = terms[o].diagnostics(g.fit.model.inputs, g.fit.n_samples)
        if settings.validate is not None:
            n = errors[o][1]
            rms = float(np.sqrt(errors[o][0] / n)) if n else float("nan")
            diag = dataclasses.replace(diag, validation={
                "fraction": settings.validate, "n_samples": n,
                "horizons": list(range(1, 21)), "rms": [rms] * 20})
        out[o] = dataclasses.replace(g, diagnostics=diag)
    return out
