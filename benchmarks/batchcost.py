"""What a batch costs per weld: CPU, wall and peak memory of ``gtawid fit``, and the search
alone on the same welds (for ``make bench``; docs/batch.md says how to read them).

    python benchmarks/batchcost.py STORE [--out X.h5|X.json] [--grid 12,8] [--jobs 2]
                                  [--executor processes|dask] [--search 60]

prints one JSON line: ``welds``, ``wall_s``, ``cpu_s`` (user + system of the command and
all its workers, from ``getrusage(RUSAGE_CHILDREN)`` after it exits: Dask's scheduler and
workers included, since they are its children), ``cpu_ms_per_weld``, ``peak_rss_mb`` (the
largest sum over the process tree, sampled every 0.1 s), ``cpu_s_by_depth`` (the CPU of
the tree's processes by depth below the command, as last sampled: 0 the command, with
a LocalCluster's scheduler and client; 1 the local pool's workers or the nannies; 2 the
nannies' workers: what Dask's overhead is made of), and with ``--search N`` the CPU
per weld of :func:`gtawid.ident.search.search_output` alone on the store's first N welds
(every output, this process, one thread) and the ratio of the two.

The functions :func:`run_fit` and :func:`search_cpu_per_weld` are what a benchmark calls;
nothing here is timed in a test.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench import measure  # noqa: E402  (wall and the process tree's peak RSS)


def run_fit(store: str, out: str, *, grid: tuple[int, int] = (12, 8), jobs: int = 2,
            executor: str = "processes", extra: tuple[str, ...] = ()) -> dict:
    """Run ``gtawid -q fit STORE -o OUT`` in a child (:func:`bench.measure`); its wall
    (s), CPU (s, the whole process tree) and peak tree RSS (MB). Call it from a fresh process per measurement
    (``RUSAGE_CHILDREN`` accumulates over every child waited for)."""
    cmd = [sys.executable, "-m", "gtawid", "-q", "fit", store, "-o", out, "--force",
           "--max-delay", str(grid[0]), "--max-order", str(grid[1]), "--jobs", str(jobs),
           *extra]
    if executor != "processes":
        cmd += ["--executor", executor]
    depth: dict[int, float] = {}
    wall, mb, cpu = measure(cmd, depth)
    return {"wall_s": round(wall, 2), "cpu_s": round(cpu, 2), "peak_rss_mb": round(mb),
            "cpu_s_by_depth": {str(k): round(v, 2) for k, v in sorted(depth.items())}}


def search_cpu_per_weld(store: str, n: int, grid: tuple[int, int] = (12, 8)) -> float:
    """CPU seconds per weld of the search alone (every output) on the first ``n`` welds."""
    from gtawid.core.regressors import stack
    from gtawid.ident.search import Grid, search_output
    from gtawid.io.store import list_experiments, read_experiments

    g = Grid(*grid)
    exps = read_experiments(store, list_experiments(store)[:n])
    datas = [stack([e], o, g.max_lag) for e in exps for o in e.output_names]
    t0 = time.process_time()
    for d in datas:
        search_output(d, g)
    return (time.process_time() - t0) / len(exps)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("store")
    ap.add_argument("--out", default=None, help="default: a temporary X.h5")
    ap.add_argument("--grid", default="12,8")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--executor", default="processes")
    ap.add_argument("--search", type=int, default=0, metavar="N")
    a = ap.parse_args(argv)
    from gtawid.io.store import list_experiments

    grid = tuple(int(v) for v in a.grid.split(","))
    welds = len(list_experiments(a.store))
    with tempfile.TemporaryDirectory() as tmp:
        out = a.out or f"{tmp}/b.h5"
        row = {"store": a.store, "welds": welds, "out": os.path.basename(out),
               "executor": a.executor, "jobs": a.jobs, "grid": a.grid,
               **run_fit(a.store, out, grid=grid, jobs=a.jobs, executor=a.executor)}
        row["out_mb"] = round(os.path.getsize(out) / 2 ** 20, 1)
    row["cpu_ms_per_weld"] = round(1000 * row["cpu_s"] / welds, 2)
    if a.search:
        s = search_cpu_per_weld(a.store, a.search, grid)
        row["search_cpu_ms_per_weld"] = round(1000 * s, 2)
        row["batch_over_search"] = round(row["cpu_s"] / welds / s, 2)
    print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
