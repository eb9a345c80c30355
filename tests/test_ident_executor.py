"""gtawid.ident.executor's local pool: what leaving it on an error does to its workers."""

from __future__ import annotations

import pytest

from gtawid.ident import executor as ex


def _square(x):
    return x * x, x


@pytest.mark.parametrize("error, killed", [(ValueError, False), (KeyboardInterrupt, True)])
def test_a_pool_left_on_an_error_kills_its_workers_only_on_an_interrupt(monkeypatch, error,
                                                                        killed):
    """An ordinary error (a weld that failed with --fail-fast) lets the running tasks
    finish: a worker killed while it writes its result leaves the pool's manager thread
    waiting on a truncated message for ever. An interrupt (Ctrl-C, a test's timeout) kills
    them. The pool shuts down either way (its workers gone afterwards)."""
    if not ex.can_fork():
        pytest.skip("no fork on this platform")
    calls = []
    real = ex._kill_workers
    monkeypatch.setattr(ex, "_kill_workers", lambda pool: (calls.append(pool), real(pool)))
    workers = []
    with pytest.raises(error):
        with ex.Executor("processes", 2) as e:
            assert e.map_reduce(_square, [(1,), (2,), (3,)], lambda a, b: a + b,
                                lambda item: None) == 6
            workers += e._pool._processes.values()
            raise error()
    assert bool(calls) is killed
    assert workers and not any(w.is_alive() for w in workers)
