"""gtawid.ident.executor's local pool: what leaving it on an error does to its workers.

Oracles: the workers' liveness after the pool is left; a scenario run in a fresh Python
with a time limit, whose state is set by hand (a task that never ends; part of a result
message written into the pool's result pipe, the state a worker killed mid-write leaves),
against the promise that leaving on an error returns promptly.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from gtawid.ident import executor as ex

pytestmark = pytest.mark.skipif(not ex.can_fork(), reason="no fork on this platform")


def _square(x):
    return x * x, x


@pytest.mark.parametrize("error", [ValueError, KeyboardInterrupt])
def test_a_pool_left_on_an_error_kills_its_workers(error):
    """An ordinary error (a weld that failed with --fail-fast) and an interrupt (Ctrl-C, a
    test's timeout) alike: the workers are gone when the pool has been left."""
    workers = []
    with pytest.raises(error):
        with ex.Executor("processes", 2) as e:
            assert e.map_reduce(_square, [(1,), (2,), (3,)], lambda a, b: a + b,
                                lambda item: None) == 6
            workers += e._pool._processes.values()
            raise error()
    assert workers and not any(w.is_alive() for w in workers)


SCENARIO = textwrap.dedent("""
    import os, struct, sys, time
    from gtawid.ident import executor as ex

    def task(seconds):
        time.sleep(seconds)
        return seconds, seconds

    def fail(item):
        raise ValueError("weld 2 failed")

    start = time.monotonic()
    try:
        with ex.Executor("processes", 2) as e:
            if sys.argv[1] == "stuck":      # the second task never ends; the first fails
                e.map_reduce(task, [(0.01,), (3600,), (0.01,)], lambda a, b: a + b, fail)
            else:
                e.map_reduce(task, [(0.01,), (0.01,)], lambda a, b: a + b, print)
                # a 1,000-byte result message of which 10 bytes arrived: the pool's
                # manager thread reads on for the other 990, then a weld fails
                os.write(e._pool._result_queue._writer.fileno(),
                         struct.pack("!i", 1000) + b"x" * 10)
                time.sleep(0.5)
                fail(None)
    except ValueError as err:
        print(f"raised {err} after {time.monotonic() - start:.1f} s")
""")


@pytest.mark.parametrize("state", ["stuck", "partial"])
def test_leaving_on_an_error_returns_whatever_the_workers_were_doing(state):
    """A task that never ends (a sleep of an hour), or part of a result message in the
    pool's pipe (what a worker killed while it wrote leaves): the error still comes out,
    in seconds, not after the hour or never (the process is given 60 s)."""
    done = subprocess.run([sys.executable, "-c", SCENARIO, state], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert "raised weld 2 failed after" in done.stdout, done.stdout + done.stderr


def test_a_shared_pool_serves_every_fit_of_the_block_and_ends_with_it():
    import os

    with ex.shared_pool(2):
        with ex.pool(2) as first:
            pid = first.submit(os.getpid).result()
        with ex.pool(1) as second:              # fewer workers asked: the same pool
            assert second is first and not first._shutdown_thread   # left running
            assert {pid, second.submit(os.getpid).result()} <= set(first._processes)
    assert first._shutdown_thread                                     # ended with it
    with ex.pool(1) as alone:                   # outside: a pool of its own
        assert alone is not first
