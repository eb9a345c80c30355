"""Workers never outlive the command that started them, even when it is killed.

The oracle is the kernel's process table: a parent is killed with SIGKILL (it can run no
clean-up), and its workers' pids must be gone from /proc within a few seconds.
"""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

PARENT = textwrap.dedent("""
    import ctypes, os, sys, time
    if sys.argv[1] == "watchdog":          # no parent-death signal: the thread must do it
        def no_libc(*a, **k):
            raise OSError("no prctl here")
        ctypes.CDLL = no_libc
    from gtawid.ident.executor import Executor

    def nap(i):
        time.sleep(60)
        return i, None

    def add(a, b):
        return None

    with Executor("processes", 2) as ex:
        print("ready", flush=True)
        ex.map_reduce(nap, [(i,) for i in range(4)], add, print)
""")


def _children(pid: int) -> list[int]:
    """The pids whose parent is ``pid``, from /proc."""
    out = []
    for d in os.listdir("/proc"):
        try:
            with open(f"/proc/{d}/stat") as f:
                if int(f.read().rsplit(")", 1)[1].split()[1]) == pid:
                    out.append(int(d))
        except (OSError, ValueError, IndexError):
            continue
    return out


def _alive(pid: int) -> bool:
    """Whether ``pid`` is a live process (a zombie, dead but not reaped, is not)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
@pytest.mark.parametrize("how", ["pdeathsig", "watchdog"])
def test_workers_exit_when_the_parent_is_killed(how):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    parent = subprocess.Popen([sys.executable, "-c", PARENT, how], stdout=subprocess.PIPE,
                              text=True, env=env)
    try:
        # "ready" within a minute, or a clear failure (readline alone would wait forever)
        assert select.select([parent.stdout], [], [], 60)[0], "no 'ready' in 60 s"
        assert parent.stdout.readline().strip() == "ready"
        deadline = time.monotonic() + 10
        while len(workers := _children(parent.pid)) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)                             # the naps are under way
        assert len(workers) == 2 and all(_alive(p) for p in workers)
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait(10)
        deadline = time.monotonic() + 5
        while any(_alive(p) for p in workers) and time.monotonic() < deadline:
            time.sleep(0.05)
        left = [p for p in workers if _alive(p)]
        assert not left, f"workers {left} outlived their parent"
    finally:
        if parent.poll() is None:
            parent.kill()
        for p in _children(parent.pid) if parent.poll() is None else []:
            os.kill(p, signal.SIGKILL)
        for p in locals().get("workers", []):         # a failing run leaves none behind
            if _alive(p):
                os.kill(p, signal.SIGKILL)
