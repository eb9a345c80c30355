"""Where batch work runs: a local process pool (``processes``) or a Dask cluster (``dask``).

Both run the same tasks with the same contract (:func:`map_reduce`): every task returns a
pair ``(item, part)``; the items reach the caller one by one in task order (to be written
and dropped), and the parts are summed by a fixed binary tree over the task order::

    parts  p0  p1  p2  p3  p4  p5        level 0, in task order
            \\  /    \\  /    \\  /
           p0+p1   p2+p3   p4+p5       level 1: each pair as soon as both are done
               \\     /        |
            (p0+p1)+(p2+p3)    |       level 2, ...
                       \\      /
                         sum           the rest, right to left, at the end

The tree depends only on the number of tasks, so floating-point sums are the same bytes
whichever executor, worker count or completion order. With ``processes`` the tree is
summed in this process, with ``dask`` too (each task's part comes back with its item:
a few kB; the driver never holds more than one part per level). Tasks receive only
their arguments (for gtawid a store path and experiment names: each task reads its own
data), never arrays from the driver.

Workers never outlive this process: a local worker asks the kernel to kill it when its
parent dies (Linux ``prctl(PR_SET_PDEATHSIG, SIGKILL)``), and a watchdog thread in every
worker exits as soon as its parent is no longer the process that started it (any OS, and
any way the parent died, ``kill -9`` included) (:func:`local_pool`). A LocalCluster's
processes are distributed's, which watch their parent themselves.

``dask`` needs the optional extra (``pip install 'gtawid[dask]'``). It runs on a
``distributed.LocalCluster`` of ``jobs`` single-threaded worker processes, or on an existing
cluster when a scheduler address is given (``tcp://host:8786``) or set in
``DASK_SCHEDULER_ADDRESS``.
"""

from __future__ import annotations

import collections
import contextlib
import os
import threading
from collections.abc import Callable, Iterator, Sequence
from typing import TYPE_CHECKING, Any

from gtawid import defaults
from gtawid.errors import GtawidError

if TYPE_CHECKING:  # imported where a pool starts: a fit in this process imports none
    from concurrent.futures import ProcessPoolExecutor

EXECUTORS = defaults.EXECUTORS
DEFAULT_EXECUTOR = defaults.EXECUTOR
SCHEDULER_ENV = "DASK_SCHEDULER_ADDRESS"


class TreeSum:
    """Sum values pushed in order along the fixed binary tree of the module docstring.

    ``add`` combines two values. At most one pending value per level is held.

    Examples
    --------
    >>> t = TreeSum(lambda a, b: f"({a}+{b})")
    >>> for v in "abcde":
    ...     t.push(v)
    >>> t.result()
    '(((a+b)+(c+d))+e)'
    """

    def __init__(self, add: Callable[[Any, Any], Any]) -> None:
        self._add = add
        self._stack: list[tuple[int, Any]] = []       # (level, value), levels decreasing

    def push(self, value: Any) -> None:
        level = 0
        while self._stack and self._stack[-1][0] == level:
            value = self._add(self._stack.pop()[1], value)
            level += 1
        self._stack.append((level, value))

    def result(self) -> Any:
        """The sum of everything pushed (None when nothing was)."""
        if not self._stack:
            return None
        value = self._stack[-1][1]
        for _, left in reversed(self._stack[:-1]):
            value = self._add(left, value)
        return value


WATCH_SECONDS = 0.5
"""How often a worker's watchdog looks for its parent (s)."""


def _exit_with(parent: int) -> None:
    """In a worker: die when the process ``parent`` does (its initializer).

    The kernel's parent-death signal where there is one (Linux), and in any case a daemon
    thread that polls ``os.getppid()``: a worker whose parent died is re-parented, so its
    parent id changes, however the parent died.
    """
    import ctypes
    import signal

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)          # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):                        # not Linux: the thread does
        pass
    if os.getppid() != parent:       # the parent died before the signal was asked for
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent:
            threading.Event().wait(WATCH_SECONDS)
        os._exit(1)

    threading.Thread(target=watch, name="gtawid-parent-watch", daemon=True).start()


def _start_methods() -> list[str]:
    """The ways this OS starts processes (multiprocessing is imported here, when workers
    are asked for: a fit in this process imports none of it)."""
    import multiprocessing

    return multiprocessing.get_all_start_methods()


def can_fork() -> bool:
    """Whether this OS starts processes by fork."""
    return "fork" in _start_methods()


def _kill_workers(pool: ProcessPoolExecutor) -> None:
    """SIGKILL the worker processes of ``pool`` (its ``_processes``, the pid -> Process
    map concurrent.futures keeps; none if a later Python renames it: then shutting the
    pool down waits for the running tasks, as before), and close this process's end of
    the pool's result pipe.

    A worker killed while it writes a result leaves part of a message in that pipe; the
    pool's manager thread then reads on for the rest, and waits for ever: this process
    holds a write end too (the workers inherit it; it never writes there), so the pipe
    never reaches end of file, and shutting the pool down joins that thread (seen in 4
    of 40 ``--fail-fast`` runs). With this end closed, the read ends once the killed
    workers are gone: the manager thread marks the pool broken and ends."""
    for process in list((getattr(pool, "_processes", None) or {}).values()):
        process.kill()
    writer = getattr(getattr(pool, "_result_queue", None), "_writer", None)
    if writer is not None:
        writer.close()


def local_pool(jobs: int) -> ProcessPoolExecutor:
    """A pool of ``jobs`` forked workers that exit when this process dies, whatever the
    signal (:func:`_exit_with`)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    return ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("fork"),
                               initializer=_exit_with, initargs=(os.getpid(),))


class SharedPool:
    """One local pool for the several fits of one command (:func:`shared_pool`): made
    on the first request, of ``jobs`` workers, and reused, so that its workers fork and
    import what the fits need once (the class choice fits five classes: a pool per fit
    cost about a second of CPU more on the DaISy dryer)."""

    active: "SharedPool | None" = None

    def __init__(self, jobs: int) -> None:
        self.jobs, self._pool = jobs, None

    def get(self) -> ProcessPoolExecutor:
        if self._pool is None:
            self._pool = local_pool(self.jobs)
        return self._pool

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None


@contextlib.contextmanager
def shared_pool(jobs: int) -> Iterator[None]:
    """Within the block, :func:`pool` of at most ``jobs`` workers is one pool, made when
    first asked for and shut down at the end (nested: the outer one serves)."""
    if SharedPool.active is not None:
        yield
        return
    SharedPool.active = holder = SharedPool(jobs)
    try:
        yield
    finally:
        SharedPool.active = None
        holder.close()


def pool(jobs: int):
    """A context manager giving a pool of (at most) ``jobs`` forked workers: within
    :func:`shared_pool` (of as many workers or more) the shared one, left running; else
    a new :func:`local_pool`, shut down at its end. The shared pool's workers were
    forked when it was made: a caller whose tasks read module globals set just before
    (a study's context) must take :func:`local_pool` itself, not this."""
    held = SharedPool.active
    if held is not None and held.jobs >= jobs:
        return contextlib.nullcontext(held.get())
    return local_pool(jobs)


WORKER_MIN_STRUCTURES = 2_500_000
"""Structures scored per worker below which a local pool costs more than it saves: two
forked workers cost about 0.15 s more CPU than the same fit in one process (measured on
the paper's six experiments, 2.1 million structures in 14 searches of 152,100: 1.05 ->
1.19 s CPU, fresh processes), about 10 % of the CPU of 2.5 million structures."""


def workers_for(jobs: int, structures: int) -> int:
    """Workers for a fit that scores ``structures`` structures: at most ``jobs``, one per
    :data:`WORKER_MIN_STRUCTURES` (1: in this process).

    >>> workers_for(2, 1_825_200), workers_for(2, 5_000_000), workers_for(8, 5_000_000)
    (1, 2, 2)
    """
    return max(1, min(jobs, structures // WORKER_MIN_STRUCTURES))


def check_executor(executor: str, jobs: int, scheduler: str | None) -> None:
    """Raise :class:`GtawidError` for an unknown executor, ``jobs < 1`` or a scheduler
    address without ``dask``."""
    if executor not in EXECUTORS:
        raise GtawidError(f"executor must be one of {', '.join(EXECUTORS)}, got {executor!r}")
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise GtawidError(f"jobs must be an int >= 1, got {jobs!r}")
    if scheduler is not None and executor != "dask":
        raise GtawidError(f"a scheduler address ({scheduler}) needs --executor dask")


def map_reduce(fn: Callable[..., tuple[Any, Any]], tasks: Sequence[tuple],
               add: Callable[[Any, Any], Any], consume: Callable[[Any], None], *,
               executor: str = DEFAULT_EXECUTOR, jobs: int = defaults.FIT_JOBS,
               scheduler: str | None = None, window: int | None = None) -> Any:
    """Run ``fn(*task)`` for every task; hand each item to ``consume``; tree-sum the parts.

    One :class:`Executor` for one call (see :meth:`Executor.map_reduce`).
    """
    with Executor(executor, jobs, scheduler) as ex:
        return ex.map_reduce(fn, tasks, add, consume, window=window)


class Executor:
    """A pool of workers for one or more :meth:`map_reduce` calls (a context manager).

    Parameters
    ----------
    executor : {"processes", "dask"}
        Local forked processes (``jobs == 1``: this process), or Dask.
    jobs : int
        Worker processes (of the local pool, or of the LocalCluster).
    scheduler : str, optional
        Address of an existing Dask scheduler; default ``$DASK_SCHEDULER_ADDRESS``, else a
        LocalCluster is started on entry and closed on exit.
    """

    def __init__(self, executor: str = DEFAULT_EXECUTOR, jobs: int = defaults.FIT_JOBS,
                 scheduler: str | None = None) -> None:
        check_executor(executor, jobs, scheduler)
        self.executor, self.jobs, self.scheduler = executor, jobs, scheduler
        self._client = self._cluster = self._pool = None
        self.slots = jobs
        self.placed: list[str] | None = None
        """On Dask, the worker each task of the last :meth:`map_reduce` ran on (in task
        order), for a later call's ``where``; None on the local pool."""

    @property
    def in_process(self) -> bool:
        """Whether the tasks run in this process (no pool, no cluster): a task may then be
        handed what this process holds, nothing being pickled."""
        return self._client is None and self._pool is None

    def __enter__(self) -> "Executor":
        if self.executor == "dask":
            self._client, self._cluster = dask_client(self.jobs, self.scheduler)
            # on an existing cluster, keep all of its worker threads busy
            self.slots = max(self.jobs, sum(self._client.nthreads().values()))
        elif self.jobs > 1 and can_fork():
            self._pool = local_pool(self.jobs)
        return self

    def __exit__(self, kind, *exc) -> None:
        if self._pool is not None:
            if kind is not None:
                # leaving on an error (a weld that failed with --fail-fast, Ctrl-C, a
                # timeout): neither the running tasks nor a stuck one are waited for
                _kill_workers(self._pool)
            self._pool.shutdown(cancel_futures=True)
        if self._client is not None:
            self._client.close()
        if self._cluster is not None:
            self._cluster.close()

    def map_reduce(self, fn: Callable[..., tuple[Any, Any]], tasks: Sequence[tuple],
                   add: Callable[[Any, Any], Any], consume: Callable[[Any], None], *,
                   window: int | None = None,
                   where: Sequence[str | None] | None = None) -> Any:
        """Run ``fn(*task)`` for every task; hand each item to ``consume``; tree-sum the
        parts.

        Parameters
        ----------
        fn : callable
            A module-level function (it is pickled) returning ``(item, part)``.
        tasks : sequence of tuple
            Arguments of each call (small: paths and names).
        add : callable
            ``add(part, part) -> part`` (run in this process).
        consume : callable
            Called with each item in task order, in this process. If it raises, the tasks
            not yet started are cancelled and the exception propagates.
        window : int, optional
            Tasks in flight at once (default 4 per worker: ``jobs``, or the threads of
            an existing Dask cluster): finished items wait for ``consume`` in order, so
            this bounds the memory they hold. On Dask, whose cluster tasks each run
            :func:`dask_group` tasks, at least two cluster tasks per worker thread.
        where : sequence of str, optional
            On Dask, the worker to run each task on when it is still there (an address of
            :attr:`placed`, e.g. where an earlier task left the data this one wants;
            None: any), else on any worker. Ignored on the local pool.

        Returns
        -------
        The tree sum of the parts (None when there are no tasks).
        """
        window = max(1, window or 4 * self.slots)
        tasks = list(tasks)
        if self._client is not None:
            self.placed = []
            return _dask(self._client, fn, tasks, add, consume, window,
                         list(where or [None] * len(tasks)), self.placed, self.slots)
        total = TreeSum(add)
        results = _local(self._pool, fn, tasks, window)
        try:
            for item, part in results:
                consume(item)
                total.push(part)
        finally:
            results.close()
        return total.result()


def _local(pool: ProcessPoolExecutor | None, fn: Callable, tasks: list[tuple],
           window: int) -> Iterator[Any]:
    """``fn(*t)`` for each task in order, in ``pool`` (None: in this process)."""
    if pool is None or len(tasks) <= 1:
        for t in tasks:
            yield fn(*t)
        return
    pending: collections.deque = collections.deque()
    try:
        for t in tasks:
            pending.append(pool.submit(fn, *t))
            if len(pending) >= window:
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()
    finally:
        for f in pending:
            f.cancel()


QUIET_CLUSTER = {
    "distributed.admin.tick.interval": "2s",                 # default 20 ms
    "distributed.admin.system-monitor.interval": "10s",      # default 500 ms
    "distributed.admin.system-monitor.disk": False,          # dashboard metrics only
    "distributed.admin.system-monitor.host-cpu": False,
    "distributed.worker.memory.monitor-interval": "5s",      # default 100 ms
    "distributed.scheduler.work-stealing": False,
}
"""The housekeeping of a LocalCluster gtawid starts, made rarer: every scheduler, nanny
and worker event loop wakes on these intervals, and on two shared cores each wake-up takes
the GIL and a core from the searches. An idle 2-worker cluster cost 0.023 s of CPU per
second of wall with the ticks at 500 ms, the system monitor at 2 s and the memory monitor
at 1 s, and 0.016 s with these (interleaved pairs, loaded machine): a 1,000-weld batch of
four minutes' wall spends seconds on it. The tasks are alike and seconds long (16 welds),
so moving them between workers (work stealing) gains nothing."""


DASK_START_METHOD = "forkserver"
"""How the LocalCluster gtawid starts makes its worker processes, where the OS can (else
Dask's default, spawn). Not fork, as the local pool does: the nannies fork from a thread
while the cluster's event loop runs in another, and a child that inherits a lock that
thread held at that instant waits for it forever (one CI run of the test suite hung
with exactly the 9 tests of the Dask module unfinished). The fork server is a fresh
single-threaded process that imports :data:`DASK_PRELOAD` once; each worker is forked
from it, with them imported."""

DASK_PRELOAD = ("distributed", "h5py", "gtawid.ident.batch", "gtawid.io.store")
"""What the fork server imports before it forks any worker: distributed, h5py (imported
where a store is first opened), the batch's tasks and the store's readers with what they
import (numpy, the search), so that no worker imports them afresh. (distributed's own
list adds every optional package it knows, pandas among them, which a batch never
uses.)"""


def _preload_fork_server() -> None:
    """Give the fork server :data:`DASK_PRELOAD` and start it, before the cluster does.

    distributed sets its own preload list the first time it asks for its context, once
    per process (importing each package of it here to check it, pandas among them): its
    flag is set so that it keeps this list (if a later distributed renames the flag, it
    sets its own list, and the workers import the batch's modules at their first task).
    Once the server runs (an earlier cluster in this process) its imports, and the
    environment its workers see, are those of its start."""
    import multiprocessing
    from multiprocessing import forkserver

    import distributed.utils

    multiprocessing.get_context("forkserver").set_forkserver_preload(list(DASK_PRELOAD))
    if hasattr(distributed.utils, "_forkserver_preload_set"):
        distributed.utils._forkserver_preload_set = True
    # started now, the server imports while this process starts the scheduler
    forkserver.ensure_running()


def dask_client(jobs: int, scheduler: str | None) -> tuple[Any, Any]:
    """A ``distributed.Client`` and the LocalCluster it started (None on an existing one).

    Raises
    ------
    GtawidError
        Dask is not installed, the scheduler address is malformed or cannot be reached,
        or the LocalCluster's workers did not start (a calling script without the
        ``if __name__ == "__main__":`` guard that fork-server and spawned workers need).
    """
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise GtawidError("--executor dask needs Dask: pip install 'gtawid[dask]'") from None
    address = scheduler or os.environ.get(SCHEDULER_ENV) or None
    if address:
        check_scheduler_address(address)
        try:
            return Client(address, timeout="10s"), None
        except (OSError, TimeoutError) as e:
            raise GtawidError(f"cannot reach the Dask scheduler at {address} ({e})") from None
    import dask

    # the workers' statistical profiler samples every thread's stack every 10 ms, holding
    # the GIL the searches need: off in the clusters gtawid starts (nannies pass the
    # config on to their workers); the workers start from a fork server
    # (DASK_START_METHOD)
    config = {"distributed.worker.profile.enabled": False, **QUIET_CLUSTER}
    method = DASK_START_METHOD if DASK_START_METHOD in _start_methods() else "spawn"
    config["distributed.worker.multiprocessing-method"] = method
    with dask.config.set(config):
        if method == "forkserver":
            _preload_fork_server()
        try:
            cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                                   dashboard_address=None)
        except RuntimeError as e:      # distributed's "Nanny failed to start.", chained
            raise GtawidError(
                f"the Dask workers did not start ({e}); distributed's log above says why "
                "(one cause: a script that starts gtawid's LocalCluster without keeping "
                "its own code under `if __name__ == \"__main__\":`, which fork-server "
                "workers import as their main module)"
            ) from e
    return Client(cluster), cluster


def check_scheduler_address(address: str) -> None:
    """Refuse a malformed scheduler address before a Client is started on it.

    Parsed by distributed's own address functions (scheme, then host and port where the
    scheme has them), so no event loop is started for an address that cannot work.

    Raises
    ------
    GtawidError
        The address has no scheme, an unknown one, or a bad host or port.
    """
    from distributed.comm import parse_address
    from distributed.comm.registry import get_backend
    try:
        scheme, location = parse_address(address, strict=True)
        backend = get_backend(scheme)
        try:
            backend.get_address_host_port(location)
        except NotImplementedError:         # e.g. inproc://: no host and port to check
            pass
    except ValueError as e:
        raise GtawidError(f"--scheduler: {address!r} is not a scheduler address, "
                          f"expected tcp://HOST:PORT ({e})") from None


DASK_TASKS_PER_SLOT = 8
"""A Dask map keeps at least this many cluster tasks per worker thread (the last ones'
imbalance between workers stays small beside the whole), and runs several of the
caller's tasks in each beyond that (:func:`dask_group`)."""

DASK_GROUP_MAX = 8
"""At most this many of the caller's tasks run as one cluster task (so that the items
held in flight stay a few MB: ``window`` cluster tasks of this many items)."""


def dask_group(tasks: int, slots: int) -> int:
    """How many of ``tasks`` consecutive tasks one Dask task runs on ``slots`` worker
    threads: 1 up to :data:`DASK_TASKS_PER_SLOT` per slot, more beyond (at most
    :data:`DASK_GROUP_MAX`). Each cluster task costs the client, the scheduler and a
    worker some ms of CPU whatever it does; the items and parts still come back one per
    task of the caller, in order, so the sums are the same bytes.

    >>> dask_group(13, 2), dask_group(63, 2), dask_group(625, 2)
    (1, 3, 8)
    """
    return max(1, min(DASK_GROUP_MAX, tasks // (DASK_TASKS_PER_SLOT * max(1, slots))))


def _placed(fn: Callable, tasks: list[tuple]) -> tuple[str, list[Any]]:
    """``fn(*t)`` for each task, in order, on a Dask worker, and the worker's address."""
    from distributed import get_worker

    return get_worker().address, [fn(*t) for t in tasks]


def _dask(client: Any, fn: Callable, tasks: list[tuple], add: Callable,
          consume: Callable, window: int, where: list[str | None], placed: list[str],
          slots: int = 1) -> Any:
    """:meth:`Executor.map_reduce` on a Dask cluster: :func:`dask_group` consecutive
    tasks per cluster task, their items gathered in task order and their parts summed
    here along the same tree as the local pool's; each task's worker appended to
    ``placed`` (a group goes where its first task's ``where`` says).

    The cluster schedules nothing else (each cluster task costs the client, the
    scheduler and a worker a few ms of CPU, more on a loaded machine); the parts (a
    chunk's Gram matrices, a few kB) travel with the items, and the driver holds at most
    one per level of the tree, as a tree of sum tasks on the cluster would."""
    total = TreeSum(add)
    pending: collections.deque = collections.deque()
    group = dask_group(len(tasks), slots)
    window = max(2 * slots, -(-window // group))    # cluster tasks in flight
    try:
        for i in range(0, len(tasks), group):
            w = where[i]
            pending.append(client.submit(_placed, fn, tasks[i:i + group], pure=False,
                                         workers=None if w is None else [w],
                                         allow_other_workers=w is not None))
            if len(pending) >= window:
                _dask_take(pending, consume, total, placed)
        while pending:
            _dask_take(pending, consume, total, placed)
    except BaseException:
        client.cancel(list(pending))
        raise
    return total.result()


def _dask_take(pending: collections.deque, consume: Callable, total: TreeSum,
               placed: list[str]) -> None:
    """The oldest cluster task's items to ``consume`` and their parts to the tree, in
    order (its result then released on the cluster)."""
    future = pending.popleft()
    address, results = future.result()
    future.release()
    for item, part in results:
        placed.append(address)
        consume(item)
        total.push(part)
