"""``make bench``: speed of the exhaustive search against a brute-force statsmodels loop.

Measured in one process on this machine: the full default search (max_delay 25,
max_order 15: 152,100 structures per output) over the six simulated experiments plus the
general model, both outputs; the structures scored per second; and the ratio against a
brute-force loop that fits one statsmodels OLS per structure (timed on a subgrid, per
structure). Start-up: the wall time of `gtawid --help`, `gtawid excite --help` and `gtawid
fit` of the six experiments, each a fresh process, as a ratio to `python -c pass` (the
median of ``--startup-runs`` runs), with fit's own time (search + fits + diagnostics)
beside it. Also runs the recovery benchmark. Writes a Markdown report (``--out``).
"""

from __future__ import annotations

import os

# as the command line does (gtawid/cli/__init__.py): one BLAS thread, parallel processes
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import itertools  # noqa: E402
import platform  # noqa: E402
import re  # noqa: E402
import resource  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import statsmodels.api as sm  # noqa: E402

from gtawid.io.files import write_text  # noqa: E402
from gtawid.ident.identify import Settings, identify
from gtawid.io.paper import load_paper
from gtawid.sim.ma_plant import simulate_experiments
from gtawid.studies.recovery import recovery_benchmark
from gtawid.core.regressors import stack
from gtawid.ident.search import Grid, rss_table
from gtawid.report.tables import render


def best_of(fn, repeat: int) -> float:
    """The fastest of ``repeat`` wall-clock runs of ``fn()`` (s)."""
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


ROOT = Path(__file__).resolve().parent.parent


def wall(args: list[str], cwd: str, runs: int) -> tuple[float, str]:
    """Median wall-clock time (s) of ``runs`` fresh processes ``python args``, and the
    standard error of the last one."""
    times, err = [], ""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    for _ in range(runs):
        t = time.perf_counter()
        p = subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True,
                           text=True, check=True)
        times.append(time.perf_counter() - t)
        err = p.stderr
    return statistics.median(times), err


def startup(runs: int) -> list[tuple[str, str]]:
    """Start-up of the command line against ``python -c pass``, and the six-experiment fit."""
    with tempfile.TemporaryDirectory() as tmp:
        base, _ = wall(["-c", "pass"], tmp, runs)
        rows = [("`python -c pass` (s)", f"{base:.3f}")]
        for cmd in (["--help"], ["excite", "--help"]):
            t, _ = wall(["-m", "gtawid", *cmd], tmp, runs)
            rows.append((f"`gtawid {' '.join(cmd)}` (s; x python)", f"{t:.3f} ({t / base:.1f}x)"))
        wall(["-m", "gtawid", "simulate", "--out", "s.h5"], tmp, 1)
        t, err = wall(["-m", "gtawid", "fit", "s.h5", "--out", "m.json", "--force"], tmp, runs)
        inner = float(re.search(r"scored in ([0-9.]+) s", err).group(1))
        rows += [("`gtawid fit` of the six experiments, wall (s; x python)",
                  f"{t:.3f} ({t / base:.1f}x)"),
                 ("... of which its search + fits + diagnostics (s)", f"{inner:.3f}")]
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/bench.md")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--seeds", type=int, default=20, help="recovery benchmark seeds")
    ap.add_argument("--ols-structures", type=int, default=400,
                    help="structures of the brute-force statsmodels loop")
    ap.add_argument("--startup-runs", type=int, default=7,
                    help="fresh processes per start-up measure (the median is reported)")
    ap.add_argument("--startup-only", action="store_true",
                    help="measure the start-up only and print it (write nothing)")
    args = ap.parse_args(argv)

    import pandas as pd

    start = pd.DataFrame(startup(args.startup_runs), columns=["measure", "value"])
    print(render(start, "text"), end="", flush=True)
    if args.startup_only:
        return 0

    paper = load_paper()
    grid = Grid()
    exps = simulate_experiments(paper, seed=0)
    outputs = exps[0].output_names
    datas = [stack([e], o, grid.max_lag) for e in exps for o in outputs]
    datas += [stack(exps, o, grid.max_lag) for o in outputs]
    n_struct = sum(grid.n_structures(len(d.inputs)) for d in datas)

    # 1. the RSS tables alone in this process, then the whole identify (2 processes)
    t_tables = best_of(lambda: [rss_table(d, grid) for d in datas], args.repeat)
    settings = Settings(grid=grid, jobs=2)
    t_identify = best_of(lambda: identify(exps, settings), args.repeat)
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

    # 2. brute force: one statsmodels OLS per structure, on a subgrid of one output
    d = datas[0]
    cands = list(itertools.product(range(grid.max_delay + 1), range(1, grid.max_order + 1),
                                   repeat=2))
    rng = np.random.default_rng(0)
    pick = rng.choice(len(cands), size=min(args.ols_structures, len(cands)), replace=False)
    ones = np.ones((d.n, 1))
    def brute():
        for i in pick:
            d1, m1, d2, m2 = cands[i]
            x = np.hstack([ones, d.columns({"current": (d1, m1), "arc_length": (d2, m2)})])
            sm.OLS(d.y, x).fit().ssr
    t_ols = best_of(brute, 2) / len(pick)
    per_struct = t_identify / n_struct
    rows = [
        ("structures scored (6 experiments + general, 2 outputs)", f"{n_struct:,}"),
        ("RSS tables alone, 1 process (s)", f"{t_tables:.3f}"),
        ("full `identify` (search + fits + diagnostics, 2 processes) (s)", f"{t_identify:.3f}"),
        ("structures per second (full identify)", f"{n_struct / t_identify:,.0f}"),
        ("statsmodels OLS per structure (ms)", f"{1e3 * t_ols:.3f}"),
        ("brute-force loop for the same grid, extrapolated (s)", f"{t_ols * n_struct:,.0f}"),
        ("speed-up per structure vs statsmodels loop (x)", f"{t_ols / per_struct:,.0f}"),
        ("speed-up, RSS tables alone (x)", f"{t_ols / (t_tables / n_struct):,.0f}"),
        ("peak resident memory of this process (MB)", f"{peak_mb:.0f}"),
    ]
    speed = pd.DataFrame(rows, columns=["measure", "value"])
    print(render(speed, "text"), end="", flush=True)

    rec = recovery_benchmark(paper, range(args.seeds), grid=grid)
    print(render(rec.to_frame(), "text"), end="")
    env = (f"Python {platform.python_version()}, numpy {np.__version__}, "
           f"{os.cpu_count()} cores, {platform.machine()}; best of {args.repeat} runs.")
    text = ("# Benchmarks\n\n" + env + "\n\n## Speed\n\n" + render(speed, "md") +
            "\n## Start-up (fresh processes, median of " + str(args.startup_runs) +
            " runs)\n\n" + render(start, "md") + "\n" + rec.to_markdown().replace("# Structure recovery", "## Structure recovery"))
    write_text(args.out, text, force=True)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
