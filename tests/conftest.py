"""Shared fixtures of the search/fit tests: synthetic experiments from known models.

The simulation here is an independent oracle for :mod:`gtawid.core.model`: it evaluates the
moving-average sum (the paper's Eqs. 6-7) with an explicit loop over channels and lags,
``y(k) = b0 + sum_c sum_{j=1..M_c} b_c(j) u_c(k - d_c - j) + e(k)``, with ``u`` the input
deviation (zero before the first sample). Every random draw comes from
``np.random.default_rng(seed)``.
"""

from __future__ import annotations

import os

# One BLAS thread, as the command line sets for itself (gtawid/cli/__init__.py): the
# matrices are small, so a second thread only spins, and two pytest-xdist workers share
# the 2 cores (measured: the paper's rga + analyze test 12.3 s of CPU with 2 threads,
# 4.8 s with 1). The environment reaches subprocesses; threadpoolctl covers a BLAS that
# was loaded before this file.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import ctypes  # noqa: E402
import gc  # noqa: E402
import sys  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402

# pytest keeps each test module's assertion-rewritten code in tests/__pycache__ and reads
# it back on the next run, unless bytecode writing is off (PYTHONDONTWRITEBYTECODE=1, as
# in the shared developer environment): then every run, and every xdist worker, rewrites
# all ~90 modules again. Measured (collect-only of `make test`'s paths, one process):
# 20.3 s of CPU rewriting, 9.7 s from the cache, so ~21 s of a two-worker run. This
# process alone writes (its subprocesses keep the environment as it is); this file itself
# is rewritten before this line runs, the test modules after it.
sys.dont_write_bytecode = False

from collections.abc import Mapping, Sequence  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import settings  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

threadpool_limits(limits=1, user_api="blas")

# Property tests draw their examples deterministically: the same run every time, in CI too.
settings.register_profile("gtawid", derandomize=True, deadline=None, print_blob=True)
settings.load_profile("gtawid")

from gtawid import INPUTS, OUTPUTS
from gtawid.core.model import Channel, MAModel, OutputModel
from gtawid.io.store import Experiment, write_experiments

OPERATING_POINT = {"current": 120.0, "arc_length": 3.0}
"""The paper's operating point (i0 = 120 A, l0 = 3 mm), used for synthetic data."""


def step_inputs(rng: np.random.Generator, n: int, n_inputs: int = 2, hold: int = 2,
                scale: Sequence[float] = (10.0, 1.5)) -> np.ndarray:
    """Input deviations (n_inputs, n): independent uniform levels held ``hold`` samples."""
    n_levels = -(-n // hold)
    u = rng.uniform(-1.0, 1.0, size=(n_inputs, n_levels)).repeat(hold, axis=1)[:, :n]
    sc = np.resize(np.asarray(scale, dtype=float), n_inputs)
    return u * sc[:, None]


def ma_loop(u: np.ndarray, structure: Mapping[str, tuple[int, int]],
            coefficients: Mapping[str, Sequence[float]], names: Sequence[str]) -> np.ndarray:
    """The noise-free MA sum without intercept: ``y(k) += b_c(j) u_c(k - d_c - j)`` for
    every ``k >= d_c + j``, one lag at a time as a shifted slice, channels then lags in
    order (each sample adds its terms in the order of a loop over samples, so the sums
    are the same bits; a loop over samples cost ~1 ms per 100 samples in Python)."""
    n = u.shape[1]
    y = np.zeros(n)
    for c, name in enumerate(names):
        d, m = structure[name]
        for j in range(1, m + 1):
            if d + j < n:
                y[d + j:] += coefficients[name][j - 1] * u[c, :n - d - j]
    return y


def random_model(rng: np.random.Generator, inputs: Sequence[str] = INPUTS,
                 outputs: Sequence[str] = OUTPUTS, max_delay: int = 5,
                 max_order: int = 3, intercept: float = 8.0) -> MAModel:
    """A model with random structures inside the grid and clear coefficients.

    Each coefficient has magnitude in [0.5, 1.5] per unit of the input's scale (so that
    every lag is well above the noise used in the tests) and a random sign.
    """
    outs = {}
    for o in outputs:
        chans = {}
        for c, name in enumerate(inputs):
            d = int(rng.integers(0, max_delay + 1))
            m = int(rng.integers(1, max_order + 1))
            mag = rng.uniform(0.5, 1.5, m) * rng.choice([-1.0, 1.0], m)
            chans[name] = Channel(d, m, tuple(mag / (10.0 if c == 0 else 1.5)))
        outs[o] = OutputModel(chans, intercept)
    return MAModel(outs)


def synthetic_experiment(name: str, model: MAModel, n: int = 200, seed: int = 0, *,
                         sigma: float = 0.05, intercept: float | None = None,
                         unmeasured: int = 0, hold: int = 2,
                         u: np.ndarray | None = None) -> Experiment:
    """An experiment simulated from ``model`` with seeded Gaussian noise.

    Parameters
    ----------
    name : str
        Experiment name.
    model : MAModel
        The true model (coefficients per unit of input deviation).
    n : int
        Samples.
    seed : int
        Seed of the inputs and the noise.
    sigma : float
        Noise standard deviation (output units).
    intercept : float, optional
        Overrides every output's b0 (to give experiments their own offsets).
    unmeasured : int
        The first ``unmeasured`` output samples are missing (NaN, mask False).
    hold : int
        Samples each input level is held.
    u : ndarray, optional
        Input deviations to use instead of random steps.
    """
    rng = np.random.default_rng(seed)
    names = model.inputs
    if u is None:
        u = step_inputs(rng, n, len(names), hold)
    op = {k: OPERATING_POINT.get(k, 1.0) for k in names}
    rows = []
    for om in model.outputs.values():
        struct = {k: (ch.delay, ch.order) for k, ch in om.channels.items()}
        coefs = {k: ch.coefficients for k, ch in om.channels.items()}
        b0 = om.intercept_for(None) if intercept is None else intercept
        rows.append(b0 + ma_loop(u, struct, coefs, names) + sigma * rng.standard_normal(n))
    measured = np.ones((len(rows), n), dtype=bool)
    measured[:, :unmeasured] = False
    outputs = np.where(measured, np.vstack(rows), np.nan)
    return Experiment(name=name, period=0.5,
                      inputs=u + np.array([op[k] for k in names])[:, None],
                      outputs=outputs, measured=measured, t=np.arange(n) * 0.5,
                      input_names=tuple(names), output_names=tuple(model.output_names),
                      true_model=model, operating_point=op, attrs={"seed": seed})


def shared_experiments(model: MAModel, count: int = 3, n: int = 200, seed: int = 0,
                       sigma: float = 0.05, unmeasured: int = 0) -> list[Experiment]:
    """``count`` experiments of one true model, each with its own offset b0 = 8 + 1.5 e."""
    return [synthetic_experiment(str(e + 1), model, n, seed + 101 * e, sigma=sigma,
                                 intercept=8.0 + 1.5 * e, unmeasured=unmeasured)
            for e in range(count)]


@pytest.fixture
def store_of(tmp_path: Path):
    """Write experiments to ``tmp_path/<filename>`` and return the path."""
    def write(experiments: Sequence[Experiment], filename: str = "store.h5") -> Path:
        return write_experiments(tmp_path / filename, experiments)
    return write


@pytest.fixture
def logs(tmp_path):
    """Two valid CSV logs, w1 (24 samples) and w2 (30), by :func:`helpers.write_csv`."""
    from helpers import write_csv

    return [write_csv(tmp_path / "w1.csv"), write_csv(tmp_path / "w2.csv", n=30, seed=1)]


def brute_design(experiments: Sequence[Experiment], output: str,
                 structure: Mapping[str, tuple[int, int]], max_lag: int,
                 offsets: str = "joint", base: Mapping[str, float] | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The regression ``(y, X)`` written out column by column (each ``u_c(k - d_c - j)``
    indexed by the rows' k), for the statsmodels oracle (a loop over rows cost ~4 ms a call).

    Rows: every experiment's samples ``k >= max_lag`` whose output is measured, in order.
    Columns: the intercept(s) of ``offsets`` (one dummy per experiment for ``joint`` with
    several experiments), then ``u_c(k - d_c - j)``, j = 1..M_c, per input in order.
    ``individual`` subtracts ``base[experiment]`` from y and has no intercept column.
    """
    ys, xs = [], []
    for g, exp in enumerate(experiments):
        j_out = exp.output_names.index(output)
        dev = exp.inputs - np.array([exp.operating_point[k] for k in exp.input_names])[:, None]
        k = np.arange(max_lag, exp.n)
        k = k[exp.measured[j_out, k]]               # the rows: measured samples k >= max_lag
        cols = []                                   # column by column, each indexed by k
        if offsets == "joint":
            cols = ([np.ones(k.size)] if len(experiments) == 1 else
                    [np.full(k.size, 1.0 if h == g else 0.0) for h in range(len(experiments))])
        for c, name in enumerate(exp.input_names):
            d, m = structure[name]
            cols += [dev[c, k - d - j] for j in range(1, m + 1)]
        xs.append(np.column_stack(cols) if cols else np.empty((k.size, 0)))
        shift = base[exp.name] if offsets == "individual" else 0.0
        ys.append(exp.outputs[j_out, k] - shift)
    return np.concatenate(ys), np.vstack(xs)


_GLOBAL_MT = np.random.get_bit_generator()


def _global_rng_state() -> bytes:
    """The bytes of the global RandomState's MT19937 state: its 624-word key and its
    position in it (``np.random.get_state()[1:3]``). Read through the bit generator's
    ctypes address in ~4 us: ``get_state`` copies the key word by word (~170 us, twice a
    test); the key alone, which it compared before, changes only every 624 words drawn."""
    return ctypes.string_at(_GLOBAL_MT.ctypes.state_address, 624 * 4 + 4)


def _check_the_global_rng_check() -> None:
    """The bytes are the state (the position where ``get_state`` has it) and a draw
    changes them; the state is put back as it was."""
    saved, before = np.random.get_state(), _global_rng_state()
    assert int.from_bytes(before[-4:], sys.byteorder) == saved[2]
    np.random.random()
    assert _global_rng_state() != before, "the global random state check sees no draw"
    np.random.set_state(saved)
    assert _global_rng_state() == before


_check_the_global_rng_check()


@pytest.fixture(autouse=True)
def _no_global_numpy_rng():
    """Fail a test that draws from numpy's global random state (every draw must be seeded)."""
    before = _global_rng_state()
    yield
    assert _global_rng_state() == before, "the test touched numpy's global random state"


class _Watchdog:
    """pytest-timeout's thread method with one thread per process instead of one per test.

    pytest-timeout starts a :class:`threading.Timer` for every test and joins it after
    (its ``cancel``), so each test waits for a second thread to be scheduled and to exit:
    measured 2,000 empty tests, ~1 ms of CPU and 1-5 ms of wall a test on the loaded 2
    cores, about as much as the suite's 2,291 tests take in their own phases below 5 ms.
    This takes over its two hooks (the extension point pytest-timeout offers "for
    alternative timeout implementation strategies"): a test's start only records the
    test and its deadline, and one daemon thread looks every :attr:`POLL` seconds; a test
    past its deadline gets pytest-timeout's own handler (``timeout_timer``: the captured
    output, every thread's stack, then ``os._exit(1)``; pytest-xdist reports the worker
    crashed and goes on), at most :attr:`POLL` s later than its Timer would have.
    The signal method stays pytest-timeout's."""

    POLL = 1.0

    def __init__(self) -> None:
        self.running: tuple | None = None
        self.thread: threading.Thread | None = None

    def start(self, item: pytest.Item, settings) -> None:
        self.running = (item, settings, time.monotonic() + settings.timeout)
        if self.thread is None:
            self.thread = threading.Thread(target=self._watch, name="gtawid test watchdog",
                                           daemon=True)
            self.thread.start()

    def cancel(self) -> None:
        self.running = None

    def _watch(self) -> None:
        import pytest_timeout

        while True:
            time.sleep(self.POLL)
            running = self.running
            if running is not None and time.monotonic() >= running[2]:
                pytest_timeout.timeout_timer(running[0], running[1])


_WATCHDOG = _Watchdog()


@pytest.hookimpl(optionalhook=True, tryfirst=True)
def pytest_timeout_set_timer(item: pytest.Item, settings):
    """The thread method's timer: :class:`_Watchdog` (None leaves the signal method to
    pytest-timeout)."""
    if settings.method != "thread":
        return None
    _WATCHDOG.start(item, settings)
    item.cancel_timeout = _WATCHDOG.cancel
    return True


def pytest_collection_finish(session: pytest.Session) -> None:
    """Move what collection made (the imported libraries, the test functions: ~200,000
    objects) out of the garbage collector's sight: they live to the end of the run, and
    every full collection of a worker walked them all again."""
    gc.collect()
    gc.freeze()
