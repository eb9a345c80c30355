"""``make bench``: speed of the exhaustive search against a brute-force statsmodels loop.

A small registry of named sections (:data:`SECTIONS`, in run order). Each returns a table
(a DataFrame, its ``attrs["note"]`` a paragraph above it and ``attrs["footer"]`` one
below) that is printed and written to ``--out`` under its heading; ``--only NAME[,NAME]``
runs some of them (written only when ``--out`` is given). Measured in one process on this
machine, as ratios against a baseline timed in the same run:

- ``startup``: the wall time of ``gtawid --help``, ``gtawid excite --help`` and ``gtawid
  fit results/store.h5`` (the paper's six experiments), each a fresh process, against
  ``python -c pass`` (median of ``--startup-runs`` runs), with the fit's CPU time, its
  own time (search + fits + diagnostics) and the CPU time of importing the modules it
  loads (alone, in a fresh process) beside it, and the fit against its 0.4 s goal; with
  ``--startup-against DIR`` also the fit of this checkout and of another (a copy of main)
  in turns, and the ratio of their CPU times;
- ``search``: the search kernel (:func:`gtawid.ident.search.rss_table`) against the plain
  reference implementation kept in ``benchmarks/reference_search.py`` (nested Cholesky,
  numpy, one BLAS thread), CPU time per output on the same data, at the default grid and
  at the batch grid;
- ``speed``: the full default search (max_delay 25, max_order 15: 152,100 structures per
  output) over the six simulated experiments plus the general model, both outputs, against
  a brute-force loop of one statsmodels OLS per structure (timed on a subgrid);
- ``intervals``: model averaging's refits from one Gram matrix against one least-squares
  fit per structure;
- ``recovery``: the structure recovery benchmark (``--seeds`` seeds);
- ``physics``: the physics plant against one field evaluation;
- ``online``: the on-line estimators against a naive batch re-fit;
- ``batch``: streamed batch identification, welds per second, CPU per weld against the
  smallest store and against the search alone, peak memory, and Dask LocalClusters of 1
  and 2 workers against the local pool; at the largest Dask size also a cluster started
  before the runs (``--scheduler``: the batch's throughput without the cluster's start),
  and Dask's fixed costs (importing distributed, starting and closing a LocalCluster).

Every ratio of the run is also collected in the first table, ``Summary``.
"""

from __future__ import annotations

import os

# as the command line does (gtawid/cli/__init__.py): one BLAS thread, parallel processes
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import functools  # noqa: E402
import itertools  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import re  # noqa: E402
import resource  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable, Sequence  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from gtawid.analysis.intervals import bic_weights, structure_gains  # noqa: E402
from gtawid.core.regressors import stack  # noqa: E402
from gtawid.ident.fit import fit_lagged  # noqa: E402
from gtawid.ident.identify import Settings, identify  # noqa: E402
from gtawid.ident.search import Grid, rss_table  # noqa: E402
from gtawid.io.files import write_text  # noqa: E402
from gtawid.io.paper import load_paper  # noqa: E402
from gtawid.report.tables import render  # noqa: E402
from gtawid.sim.ma_plant import simulate_experiments  # noqa: E402
from gtawid.studies.recovery import recovery_benchmark  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))   # reference_search, beside us


def machine() -> str:
    """The processor's model name (Linux /proc/cpuinfo) and architecture."""
    try:
        with open("/proc/cpuinfo") as f:
            model = next((line.split(":", 1)[1].strip() for line in f
                          if line.startswith("model name")), "")
    except OSError:
        model = ""
    return f"{model or platform.processor() or 'unknown processor'} ({platform.machine()})"


def measures(rows, note: str | None = None) -> pd.DataFrame:
    """A two-column ``measure, value`` table of ``rows`` (pairs), ``note`` above it."""
    frame = pd.DataFrame(list(rows), columns=["measure", "value"])
    if note:
        frame.attrs["note"] = note
    return frame


# ------------------------------------------------------------------------------ registry

class Bench:
    """What the sections share: the options and, computed once when first used, the six
    simulated experiments, the default grid and the stacked data of every search."""

    def __init__(self, args: argparse.Namespace):
        self.args = args
        self.paper = load_paper()
        self.grid = Grid()
        self.summary: list[tuple[str, str]] = []     # (measure, value) for the Summary
        self.search_ms: dict[tuple[int, int], float] = {}   # kernel CPU per output, by grid

    @functools.cached_property
    def exps(self):
        return simulate_experiments(self.paper, seed=0)

    @functools.cached_property
    def datas(self):
        """Each experiment's and the general model's stacked data, both outputs."""
        outputs = self.exps[0].output_names
        return ([stack([e], o, self.grid.max_lag) for e in self.exps for o in outputs]
                + [stack(self.exps, o, self.grid.max_lag) for o in outputs])


SECTIONS: dict[str, tuple[str, Callable[[Bench], pd.DataFrame | None]]] = {}
"""``{name: (heading, section(bench) -> table or None to skip)}``, in run order."""


def section(name: str, heading: str):
    """Register the decorated ``fn(bench) -> DataFrame`` as section ``name``."""
    def register(fn):
        SECTIONS[name] = (heading, fn)
        return fn
    return register


def best_of(fn, repeat: int, clock: Callable[[], float] = time.perf_counter) -> float:
    """The fastest of ``repeat`` runs of ``fn()`` (s) by ``clock`` (default wall-clock;
    ``time.process_time``: this process's CPU time)."""
    times = []
    for _ in range(repeat):
        t = clock()
        fn()
        times.append(clock() - t)
    return min(times)


def physics_bench(repeat: int):
    """The physics plant: a 200-sample weld (batch and step by step) and the cost of one
    step early and late in the weld, as ratios against one field evaluation (one numpy
    superposition over the past source instants) timed in the same run."""
    from gtawid.sim.physics import PhysicsPlant
    from gtawid.sim.physics_field import field_rise, nodes, thickness_kernel

    n = 200
    u = np.tile([[120.0], [3.0]], n)
    plant = PhysicsPlant(n_samples=n, seed=0)
    plant.simulate(u)                       # warm up; its history feeds the baseline call
    h, p = plant._hist, plant.params
    x = np.arange(170.0, 190.0) * 1e-3
    y = np.arange(0.0, p.y_max + 1e-9, p.y_step) * 1e-3
    z = np.array([0.0, p.thickness * 1e-3])
    at = nodes(p.period, p)                 # as the plant: nodes and G_z tabled once
    d = p.thickness * 1e-3
    kernels = (thickness_kernel(z, at.tau, d, p.alpha), thickness_kernel(d - z, at.tau, d,
                                                                        p.alpha))
    t_field = best_of(lambda: field_rise(h["power"], h["sigma"] * 1e-3, h["back"], 95.0,
                                         x, y, z, p, at, kernels), repeat * 20)
    t_batch = best_of(lambda: plant.simulate(u), repeat)

    def steps() -> None:
        plant.reset()
        for i, l in u.T:
            plant.step(float(i), float(l))
    t_steps = best_of(steps, repeat)

    def one_step(k: int) -> float:
        plant.reset()
        for i, l in u[:, :k].T:
            plant.step(float(i), float(l))
        t = time.perf_counter()
        plant.step(120.0, 3.0)
        return time.perf_counter() - t
    early = min(one_step(10) for _ in range(repeat))
    late = min(one_step(190) for _ in range(repeat))
    rows = [("one field evaluation, 20 positions x 57 offsets x 2 faces (baseline) (ms)",
             f"{1e3 * t_field:.3f}"),
            ("200-sample weld, batch `simulate` (s)", f"{t_batch:.3f}"),
            ("200-sample weld, batch / baseline (x)", f"{t_batch / t_field:.0f}"),
            ("200-sample weld, 200 `step` calls / batch (x)", f"{t_steps / t_batch:.2f}"),
            ("one step at k = 190 / one step at k = 10 (x)", f"{late / early:.2f}"),
            ("one step at k = 190 / baseline (x)", f"{late / t_field:.1f}")]
    return pd.DataFrame(rows, columns=["measure", "value"])


def run_once(args: list[str], cwd: str, root: Path = ROOT) -> tuple[float, str, float]:
    """Wall-clock time (s) of one fresh process ``python args`` importing gtawid from
    ``root``, its standard error, and its CPU time (user + system of it and its children, s)."""
    env = {**os.environ, "PYTHONPATH": str(root)}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    p = subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True,
                       text=True, check=True)
    took = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return took, p.stderr, after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime


def wall(args: list[str], cwd: str, runs: int) -> tuple[float, str, float]:
    """Median wall-clock time (s) of ``runs`` fresh processes ``python args``, the standard
    error of the last one, and the median CPU time (user + system, s) of the processes."""
    times, cpus, err = [], [], ""
    for _ in range(runs):
        t, err, cpu = run_once(args, cwd)
        times.append(t)
        cpus.append(cpu)
    return statistics.median(times), err, statistics.median(cpus)


def interleaved(args: list[str], cwd: str, runs: int, roots: Sequence[Path]
                ) -> list[tuple[float, float, float]]:
    """Per checkout of ``roots``: the median wall, median CPU and minimum CPU (s) of
    ``runs`` fresh processes ``python args``, the checkouts taking turns (first, second,
    then second, first, ...), so that each sees the same load."""
    got: list[tuple[list[float], list[float]]] = [([], []) for _ in roots]
    for k in range(runs):
        order = range(len(roots)) if k % 2 == 0 else reversed(range(len(roots)))
        for i in order:
            t, _, cpu = run_once(args, cwd, roots[i])
            got[i][0].append(t)
            got[i][1].append(cpu)
    return [(statistics.median(w), statistics.median(c), min(c)) for w, c in got]


FIT_GOAL = 0.4
"""Issue 20's goal for the six-experiment fit, wall time including start-up (s)."""

_LOADED = ("import contextlib, io, json, sys\n{run}\n"
           "print(json.dumps([m for m in sys.modules if m != '__main__']))")
"""A probe printing the modules loaded after ``{run}`` (code), in the order loaded."""


def fit_imports(args: list[str], cwd: str, runs: int) -> float:
    """Median CPU time (s) of a fresh process that imports the modules ``gtawid ARGS``
    loads (in the order it loads them) and does nothing else: the share of the command's
    CPU that is start-up, whatever module it is spent in."""
    run = ("from gtawid.cli import main\n"
           "with contextlib.redirect_stdout(io.StringIO()):\n"
           f"    try:\n        main({args!r}, prog_name='gtawid')\n"
           "    except SystemExit as e:\n        assert not e.code, e.code")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    seen = []
    for code in (_LOADED.format(run=""), _LOADED.format(run=run)):
        p = subprocess.run([sys.executable, "-c", code], cwd=cwd, env=env, check=True,
                           capture_output=True, text=True)
        seen.append(json.loads(p.stdout.strip().splitlines()[-1]))
    bare = set(seen[0])
    todo = [m for m in seen[1] if m not in bare]
    code = ("import contextlib, importlib\n"
            f"for m in {todo!r}:\n"
            "    with contextlib.suppress(ImportError):\n        importlib.import_module(m)")
    return wall(["-c", code], cwd, runs)[2]


def startup(runs: int, summary: list, against: Path | None = None) -> list[tuple[str, str]]:
    """Start-up of the command line against ``python -c pass``, and the six-experiment fit
    (``gtawid fit results/store.h5 --out m.json``, the paper's job); with ``against`` (the
    folder of another checkout, e.g. a copy of main), the fit of this checkout and of that
    one in turns."""
    store = ROOT / "results" / "store.h5"
    with tempfile.TemporaryDirectory() as tmp:
        base, _, base_cpu = wall(["-c", "pass"], tmp, runs)
        rows = [("`python -c pass` (s wall; s CPU)", f"{base:.3f}; {base_cpu:.3f}")]
        t_np, _, c_np = wall(["-c", "import numpy, h5py, click"], tmp, runs)
        rows.append(("`python -c 'import numpy, h5py, click'` (s wall; s CPU)",
                     f"{t_np:.3f}; {c_np:.3f}"))
        for cmd in (["--help"], ["excite", "--help"]):
            t, _, _ = wall(["-m", "gtawid", *cmd], tmp, runs)
            rows.append((f"`gtawid {' '.join(cmd)}` (s; x python)", f"{t:.3f} ({t / base:.1f}x)"))
        if not store.exists():               # a checkout without results: simulate them
            wall(["-m", "gtawid", "simulate", "--out", "store.h5"], tmp, 1)
            store = Path(tmp) / "store.h5"
        fit = ["fit", str(store), "--out", "m.json", "--force"]
        t, err, cpu = wall(["-m", "gtawid", *fit], tmp, runs)
        inner = float(re.search(r"scored in ([0-9.]+) s", err).group(1))
        imports = fit_imports(fit, tmp, runs)
        rows += [("`gtawid fit results/store.h5` (six experiments), wall (s; x python)",
                  f"{t:.3f} ({t / base:.1f}x)"),
                 ("... its CPU time, the process and its workers (s)", f"{cpu:.3f}"),
                 ("... of which its search + fits + diagnostics, wall (s)", f"{inner:.3f}"),
                 ("... of which importing the modules it loads, alone in a fresh process "
                  "(s CPU; share of its CPU)", f"{imports:.3f}; {imports / cpu:.0%}"),
                 (f"... wall / the {FIT_GOAL} s goal (x)", f"{t / FIT_GOAL:.2f}")]
        summary += [("six-experiment fit, wall incl. start-up (s; goal 0.4)", f"{t:.3f}"),
                    ("six-experiment fit, CPU (s)", f"{cpu:.3f}"),
                    ("six-experiment fit, its imports' CPU alone (s)", f"{imports:.3f}"),
                    ("six-experiment fit wall / `python -c pass` (x)", f"{t / base:.1f}")]
        if against is not None:
            here, there = interleaved(["-m", "gtawid", *fit], tmp, runs, [ROOT, against])
            rows += [(f"... this checkout, in turns with {against} (median wall; median "
                      "CPU; min CPU, s)", "; ".join(f"{v:.3f}" for v in here)),
                     (f"... {against} (median wall; median CPU; min CPU, s)",
                      "; ".join(f"{v:.3f}" for v in there)),
                     ("... this checkout / that one, median CPU (x)",
                      f"{here[1] / there[1]:.2f}")]
            summary.append(("six-experiment fit CPU / the other checkout's, in turns (x)",
                            f"{here[1] / there[1]:.2f}"))
    return rows


@section("startup", "Start-up (fresh processes)")
def startup_section(bench: Bench) -> pd.DataFrame:
    load = os.getloadavg()[0]
    against = bench.args.startup_against
    return measures(startup(bench.args.startup_runs, bench.summary,
                            None if against is None else Path(against).resolve()),
                    f"Median of {bench.args.startup_runs} runs; CPU is user + system time "
                    "of the process and its children (on a loaded machine the wall time "
                    "waits for the processor, the CPU time does not); load average "
                    f"{load:.1f} at the start of the section, {os.getloadavg()[0]:.1f} at "
                    "its end.")


@section("search", "Search kernel against the plain reference (`benchmarks/reference_search.py`)")
def search_section(bench: Bench) -> pd.DataFrame:
    """CPU per output of :func:`rss_table` and of the reference, on the six simulated
    experiments and their pooled general model (14 searches), both outputs, one BLAS
    thread, runs interleaved; the tables agree to 1e-10 (checked here too)."""
    from reference_search import reference_rss

    from gtawid.ident import search as search_module

    rows = []
    grids = [("default", bench.grid)]
    d, m = (int(v) for v in bench.args.batch_grid.split(","))
    if (d, m) != (bench.grid.max_delay, bench.grid.max_order):
        grids.append(("batch", Grid(d, m)))
    for label, grid in grids:
        datas = [stack(e_list, o, grid.max_lag) for e_list in
                 [[e] for e in bench.exps] + [bench.exps] for o in bench.exps[0].output_names]
        worst = max(float(np.max(np.abs(rss_table(x, grid) / reference_rss(
            x, grid.max_delay, grid.max_order) - 1))) for x in datas)

        def kernel(forget_every: int):
            """The 14 searches in identify's order; the kept lag sweep forgotten before
            every ``forget_every``-th (1: every output alone; 2: the two outputs of a
            recording share one sweep, as a weld's do; 0: never, the paper's six
            experiments share one excitation, hence one sweep)."""
            for i, x in enumerate(datas):
                if forget_every and i % forget_every == 0:
                    search_module._forget_sweep()
                rss_table(x, grid)
        t = {"alone": [], "weld": [], "paper": [], "reference": []}
        for _ in range(bench.args.repeat):           # interleaved: the same machine load
            t["alone"].append(best_of(lambda: kernel(1), 1, time.process_time))
            t["weld"].append(best_of(lambda: kernel(2), 1, time.process_time))
            t["paper"].append(best_of(lambda: kernel(0), 1, time.process_time))
            t["reference"].append(best_of(lambda: [reference_rss(
                x, grid.max_delay, grid.max_order) for x in datas], 1, time.process_time))
        ms = {key: 1e3 * min(v) / len(datas) for key, v in t.items()}
        r = ms["reference"]
        name = f"grid {grid.max_delay}/{grid.max_order} ({label})"
        rows += [(f"{name}: structures per output", f"{grid.n_structures(2):,}"),
                 (f"{name}: reference, CPU per output (ms)", f"{r:.2f}")]
        for key, what in (("alone", "every output alone"),
                          ("weld", "a recording's two outputs share the lag sweep"),
                          ("paper", "the six experiments' one excitation shares it too")):
            rows += [(f"{name}: kernel, {what} (ms; reference / kernel)",
                      f"{ms[key]:.2f}; {r / ms[key]:.2f}x")]
            bench.summary.append((f"search speed-up over the reference, {name}, {what} "
                                  "(x; goal 10 at the default grid)", f"{r / ms[key]:.2f}"))
        rows.append((f"{name}: largest relative RSS difference", f"{worst:.1e}"))
        k = ms["weld"] / 1e3
        bench.search_ms[(grid.max_delay, grid.max_order)] = 1e3 * k
    return measures(rows, "CPU time (best of --repeat, interleaved runs) per output of the "
                    "six simulated experiments and the general model; one BLAS thread.")


@section("speed", "Speed")
def speed_section(bench: Bench) -> pd.DataFrame:
    """The RSS tables and the whole ``identify`` against one statsmodels OLS per
    structure (timed on a random subgrid of one output, extrapolated)."""
    import statsmodels.api as sm

    args, grid, datas = bench.args, bench.grid, bench.datas
    n_struct = sum(grid.n_structures(len(d.inputs)) for d in datas)
    t_tables = best_of(lambda: [rss_table(d, grid) for d in datas], args.repeat)
    settings = Settings(grid=grid, jobs=2)
    t_identify = best_of(lambda: identify(bench.exps, settings), args.repeat)
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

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
    return measures([
        ("structures scored (6 experiments + general, 2 outputs)", f"{n_struct:,}"),
        ("RSS tables alone, 1 process (s)", f"{t_tables:.3f}"),
        ("full `identify` (search + fits + diagnostics, 2 processes) (s)", f"{t_identify:.3f}"),
        ("structures per second (full identify)", f"{n_struct / t_identify:,.0f}"),
        ("statsmodels OLS per structure (ms)", f"{1e3 * t_ols:.3f}"),
        ("brute-force loop for the same grid, extrapolated (s)", f"{t_ols * n_struct:,.0f}"),
        ("speed-up per structure vs statsmodels loop (x)", f"{t_ols / per_struct:,.0f}"),
        ("speed-up, RSS tables alone (x)", f"{t_ols / (t_tables / n_struct):,.0f}"),
        ("peak resident memory of this process (MB)", f"{peak_mb:.0f}"),
    ])


@section("process", "Any process: the 3-input worked example (`--process travel_speed`)")
def process_section(bench: Bench) -> pd.DataFrame:
    """``identify`` of the worked example's six welds (3 inputs, 3 outputs, the process's
    grid) against the paper's six (2 inputs, 2 outputs, 25/15), per structure, in this
    process."""
    from gtawid.io.models import read_models
    from gtawid.io.paper import data_file
    from gtawid.io.process import read_process
    from gtawid.sim.welds import simulate_welds

    process = read_process("travel_speed")
    truth = read_models(data_file("travel_speed_truth.json")).models.models["general"]
    welds = simulate_welds(process, truth, seed=0)
    grid = Grid(process.search["max_delay"], process.search["max_order"])
    settings3, settings2 = Settings(grid=grid, jobs=2), Settings(grid=bench.grid, jobs=2)
    t3 = best_of(lambda: identify(welds, settings3), bench.args.repeat)
    t2 = best_of(lambda: identify(bench.exps, settings2), bench.args.repeat)
    n3 = identify(welds, settings3).n_structures
    n2 = identify(bench.exps, settings2).n_structures
    return measures([
        ("structures scored, 3 inputs x 3 outputs, grid 12/6 (6 welds + general)", f"{n3:,}"),
        ("full `identify`, 3 inputs (s)", f"{t3:.3f}"),
        ("structures per second, 3 inputs", f"{n3 / t3:,.0f}"),
        ("structures per second, the paper's 2 inputs (same run)", f"{n2 / t2:,.0f}"),
        ("ratio 3-input / 2-input structures per second", f"{(n3 / t3) / (n2 / t2):.2f}"),
    ])


@section("intervals", "Model averaging (`rga --intervals average|average-aic`)")
def intervals_section(bench: Bench) -> pd.DataFrame:
    """Every weighted structure's gains from one Gram matrix, against one least-squares
    fit per structure (experiment 1, depression, Akaike weights)."""
    d, grid, repeat = bench.datas[0], bench.grid, bench.args.repeat
    s_avg = bic_weights(rss_table(d, grid), grid, d.n, 1, kind="aic")[0]
    t_gram = best_of(lambda: structure_gains(d, s_avg, max_lag=grid.max_lag),
                     repeat) / len(s_avg)
    sub = s_avg[:200]
    t_fit = best_of(lambda: [fit_lagged(d, {"current": (a, b), "arc_length": (c, e)})
                             for a, b, c, e in sub], 2) / len(sub)
    return measures([
        ("structures refitted for AIC-weight averaging (experiment 1, depression)",
         f"{len(s_avg):,}"),
        ("gains and covariance per structure from one Gram matrix (ms)", f"{1e3 * t_gram:.3f}"),
        ("speed-up vs one fit_lagged per structure (x)", f"{t_fit / t_gram:,.1f}"),
    ])


@section("recovery", "Structure recovery")
def recovery_section(bench: Bench) -> pd.DataFrame:
    rec = recovery_benchmark(bench.paper, range(bench.args.seeds), grid=bench.grid)
    frame = rec.to_frame()
    frame.attrs["note"] = (f"`gtawid recovery --seeds {bench.args.seeds}` (README, the "
                           "recovery benchmark; results/recovery.md has the full report).")
    return frame


@section("physics", "Physics plant")
def physics_section(bench: Bench) -> pd.DataFrame:
    return physics_bench(bench.args.repeat)


@section("online", "On-line identification (`gtawid online`)")
def online_section(bench: Bench) -> pd.DataFrame:
    return online_speed(bench.exps, bench.paper, bench.args.repeat)


def searches_apart(fn, datas, grid) -> None:
    """``fn(x, grid)`` for each of ``datas``, the lag sweep forgotten before each, so that
    no search reuses another's (:func:`gtawid.ident.search._forget_sweep`)."""
    from gtawid.ident import search as search_module

    for x in datas:
        search_module._forget_sweep()
        fn(x, grid)


@section("arx", "ARX structure search (`fit --model-class arx`)")
def arx_section(bench: Bench) -> pd.DataFrame:
    """CPU per output of the ARX search (na 0..4 with the default grid) against the MA
    search of the same outputs, runs interleaved (the lag sweep forgotten before every
    search, so that neither reuses the other's)."""
    from gtawid.ident.arx_search import arx_stack, search_arx
    from gtawid.ident.search import search_output

    grid, max_na = bench.grid, 4
    groups = [[e] for e in bench.exps] + [bench.exps]
    outputs = bench.exps[0].output_names
    arx = [arx_stack(g, o, grid.max_lag, max_na) for g in groups for o in outputs]

    t = {"ma": [], "arx": []}
    for _ in range(bench.args.repeat):
        t["ma"].append(best_of(lambda: searches_apart(search_output, bench.datas, grid), 1,
                               time.process_time))
        t["arx"].append(best_of(lambda: searches_apart(search_arx, arx, grid), 1,
                                time.process_time))
    ma, ax = (1e3 * min(t[k]) / len(arx) for k in ("ma", "arx"))
    n_ma = grid.n_structures(2)
    rows = [("structures per output, MA / ARX (max_na 4)", f"{n_ma:,} / {(max_na + 1) * n_ma:,}"),
            ("MA search, CPU per output (ms)", f"{ma:.2f}"),
            ("ARX search, CPU per output (ms)", f"{ax:.2f}"),
            ("ratio ARX / MA CPU per output (x; the table is 5x larger)", f"{ax / ma:.2f}")]
    bench.summary.append(("ARX / MA search CPU per output (x, max_na 4)", f"{ax / ma:.2f}"))
    return measures(rows, "CPU time (best of --repeat, interleaved) per output of the six "
                    "simulated experiments and the general model; one BLAS thread.")


@section("choice", "The class choice's shared work (`fit --validate FILE`)")
def choice_section(bench: Bench) -> pd.DataFrame:
    """Two savings of the class choice, each against the computation it replaces, runs
    interleaved: the MA searches that take the ARX searches' ``na = 0`` tables
    (:func:`gtawid.ident.search.shared_tables`) against MA searches of their own, and the
    fir-kernel delay search's tc score from running sums (:func:`gtawid.ident.kernel._tc_gram`)
    against the general marginal likelihood on the copied Gram submatrix."""
    from gtawid.ident import kernel as K
    from gtawid.ident.arx_search import arx_stack, search_arx
    from gtawid.ident.search import search_output, shared_tables

    grid, outputs = bench.grid, bench.exps[0].output_names
    groups = [[e] for e in bench.exps]
    arx = [arx_stack(g, o, grid.max_lag, 4) for g in groups for o in outputs]
    mas = [stack(g, o, grid.max_lag) for g in groups for o in outputs]

    def ma_searches():
        searches_apart(search_output, mas, grid)
    t = {"own": [], "shared": []}
    for _ in range(bench.args.repeat):
        t["own"].append(best_of(ma_searches, 1, time.process_time))
        with shared_tables():
            for x in arx:
                search_arx(x, grid)
            t["shared"].append(best_of(ma_searches, 1, time.process_time))
    own, shared = (1e3 * min(t[k]) / len(mas) for k in ("own", "shared"))

    taps, data = 100, stack(bench.exps[:1], outputs[0], 100)
    gram, b, yy = K._gram(data, "joint", None)
    nin, hyper = len(data.inputs), [(1.0, 0.9, 0.0)] * len(data.inputs)
    trials = [[d, (3 * d) % 11] for d in range(11)]
    prefix = K._tc_prefix(gram, nin, taps)

    def scores(sums: bool):             # kernel_fit's delay search, either way
        for tr in trials:
            idx = K._index(tr, taps)
            fac = K._block_factor("tc", [taps - d for d in tr], hyper)
            if sums:
                K._marginal(None, b[idx], yy, data.n, fac, None,
                            (K._tc_gram(prefix, tr, taps), None))
            else:
                K._marginal(gram[np.ix_(idx, idx)], b[idx], yy, data.n, fac, None)
    tk = {"general": [], "prefix": []}
    for _ in range(bench.args.repeat):
        tk["general"].append(best_of(lambda: scores(False), 3, time.process_time))
        tk["prefix"].append(best_of(lambda: scores(True), 3, time.process_time))
    gen, pre = (1e3 * min(tk[k]) / len(trials) for k in ("general", "prefix"))
    bench.summary.append(("class choice: MA search own / from the ARX table (x)",
                          f"{own / shared:.1f}"))
    bench.summary.append(("fir-kernel delay score: general / tc running sums (x)",
                          f"{gen / pre:.2f}"))
    return measures([
        ("MA search of its own, CPU per output (ms)", f"{own:.2f}"),
        ("MA search from the ARX search's na = 0 table, CPU per output (ms)", f"{shared:.2f}"),
        ("ratio own / shared (x)", f"{own / shared:.1f}"),
        (f"fir-kernel delay score, general path, {nin} x {taps} taps (ms per delay trial)",
         f"{gen:.2f}"),
        ("fir-kernel delay score, tc running sums (ms per delay trial)", f"{pre:.2f}"),
        ("ratio general / running sums (x)", f"{gen / pre:.2f}"),
    ], "CPU time (best of --repeat, interleaved) on the six simulated experiments (the "
       "default grid, both outputs) and on experiment 1's depression (100 taps per input, "
       "11 delay trials); one BLAS thread.")


@section("batch", "Batch identification")
def batch_table(bench: Bench) -> pd.DataFrame | None:
    return batch_section(bench.args, bench) if bench.args.batch_welds.strip() else None


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """The options; ``--startup-only`` and ``--only-batch`` are kept as aliases of
    ``--only startup`` and ``--only batch``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default=None, metavar="NAME[,NAME]",
                    help=f"run only these sections (of {', '.join(SECTIONS)}); they are "
                         "printed, and written only when --out is given. Default: all, "
                         "written to results/bench.md")
    ap.add_argument("--out", default=None,
                    help="Markdown report (default results/bench.md when every section runs)")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--seeds", type=int, default=20, help="recovery benchmark seeds")
    ap.add_argument("--ols-structures", type=int, default=400,
                    help="structures of the brute-force statsmodels loop")
    ap.add_argument("--batch-welds", default="300,1000,3000",
                    help="store sizes of the batch section (welds, comma-separated; '' "
                         "skips); default 300,1000,3000 to keep the run to minutes")
    ap.add_argument("--batch-full", action="store_true",
                    help="the batch section at issue 20's sizes, 1000,3000,10000 welds "
                         "(about 10 minutes more on 2 cores)")
    ap.add_argument("--batch-grid", default="12,8", help="max_delay,max_order of the batch section")
    ap.add_argument("--stacked-max", type=int, default=600,
                    help="largest batch also fitted the stacked way (models.json)")
    ap.add_argument("--dask-welds", default="300,3000",
                    help="batch sizes (of --batch-welds) also run on a Dask LocalCluster of "
                         "2 workers, the first also on 1 worker (none: an empty string); "
                         "the cluster's start and close are a fixed cost, so the ratio is "
                         "given per size")
    ap.add_argument("--dask-pairs", type=int, default=3,
                    help="interleaved Dask x2 / local pool x2 pairs at each --dask-welds "
                         "(the ratio is their median), and at the largest as many pairs "
                         "on a cluster already running (--scheduler)")
    ap.add_argument("--startup-runs", type=int, default=7,
                    help="fresh processes per start-up measure (the median is reported)")
    ap.add_argument("--startup-against", default=None, metavar="DIR",
                    help="another checkout (e.g. a copy of main, byte-compiled) whose "
                         "six-experiment fit the startup section runs in turns with this "
                         "one's, --startup-runs each; default: none")
    ap.add_argument("--startup-only", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--only-batch", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    aliases = [n for n, flag in (("startup", args.startup_only), ("batch", args.only_batch))
               if flag]
    if args.only is not None and aliases:
        ap.error(f"give --only or --{'startup-only' if aliases[0] == 'startup' else 'only-batch'}, "
                 "not both")
    names = aliases or ([] if args.only in (None, "all") else
                        [n.strip() for n in args.only.split(",") if n.strip()])
    unknown = [n for n in names if n not in SECTIONS]
    if unknown or (args.only is not None and args.only != "all" and not names):
        ap.error(f"--only: unknown section {', '.join(unknown) or repr(args.only)}; "
                 f"choose from {', '.join(SECTIONS)}")
    if args.batch_full:
        args.batch_welds = "1000,3000,10000"
        if args.dask_welds == "300,3000":
            args.dask_welds = "1000,10000"
    args.sections = names or list(SECTIONS)
    if args.out is None and not names:
        args.out = "results/bench.md"
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    bench = Bench(args)
    env = (f"Python {platform.python_version()}, numpy {np.__version__}, "
           f"{os.cpu_count()} cores, {machine()}; load average at the start "
           f"{os.getloadavg()[0]:.1f}; best of {args.repeat} runs.")
    parts = ["# Benchmarks\n\n" + env + "\n"]
    summary_at = len(parts)
    for name in args.sections:                       # in the order asked (registry order: all)
        heading, run = SECTIONS[name]
        table = run(bench)
        if table is None:
            continue
        note, footer = table.attrs.get("note"), table.attrs.get("footer")
        print(f"== {heading}\n" + render(table, "text"), end="", flush=True)
        parts.append("\n".join(p for p in (f"## {heading}\n", note and note + "\n",
                                           render(table, "md"), footer and footer + "\n")
                               if p))
        if footer:
            print(footer, flush=True)
    if bench.summary:
        table = measures(bench.summary)
        print("== Summary\n" + render(table, "text"), end="", flush=True)
        parts.insert(summary_at, "## Summary\n\nThe speed goals as ratios, from the sections "
                     "below (same run).\n\n" + render(table, "md"))
    if args.out is not None:
        write_text(args.out, "\n".join(parts), force=True)
        print(f"wrote {args.out}")
    return 0


def online_speed(exps, paper, repeat: int):
    """Speed of the on-line identification: one estimator update (us), a whole store.

    The baseline is the naive on-line identification: re-solving batch least squares
    (numpy ``lstsq``) on all samples so far at each new sample (200: one weld; 10,000).
    """
    from gtawid.online.estimators import make_estimator
    from gtawid.online.realtime import METHODS, OnlineSettings
    from gtawid.online.summary import identify_online

    fitted = identify(exps, Settings(grid=Grid(), jobs=1)).model_set()
    general, op = fitted.models["general"], fitted.operating_point
    rng = np.random.default_rng(0)
    rows = []
    p_full = 1 + sum(c.order for c in general.outputs["depression"].channels.values())
    n_updates = 2000
    for kind, p in [("rls", 2), ("directional", 2), ("window", 2), ("rls", p_full)]:
        X = np.column_stack([np.ones(n_updates), rng.normal(size=(n_updates, p - 1))])
        y = X @ np.ones(p) + rng.normal(size=n_updates)

        def updates():
            est = make_estimator(kind, np.zeros(p), 1.0, forgetting=0.98, window=40)
            for row, v in zip(X, y):
                est.update(row, v)
        t = best_of(updates, repeat) / n_updates
        name = f"{kind} update, p = {p}" + (" (full-parameter)" if p > 2 else "")
        rows.append((f"{name} (us)", f"{1e6 * t:.1f}"))
    t_rls = float(rows[0][1]) * 1e-6
    X2 = np.column_stack([np.ones(10_000), rng.normal(size=10_000)])
    y2 = X2 @ np.ones(2) + rng.normal(size=10_000)
    for hist in (200, 10_000):
        t_naive = best_of(lambda: np.linalg.lstsq(X2[:hist], y2[:hist], rcond=None),
                          repeat * 20)
        rows.append((f"naive re-fit: batch lstsq on the last {hist:,} samples (us)",
                     f"{1e6 * t_naive:.1f}"))
        rows.append((f"  ratio naive ({hist:,} samples) / one rls update (x)",
                     f"{t_naive / t_rls:.1f}"))
    settings = OnlineSettings()
    t_one = best_of(lambda: identify_online(exps, general, op, settings,
                                            methods=[settings.estimator]), repeat)
    t_all = best_of(lambda: identify_online(exps, general, op, settings), repeat)
    n = sum(e.n for e in exps)
    rows.append((f"whole six-experiment store ({n} samples, 2 outputs), "
                 f"{settings.estimator} (ms)", f"{1e3 * t_one:.1f}"))
    rows.append((f"whole store, all {len(METHODS)} methods of the summary table (ms)",
                 f"{1e3 * t_all:.1f}"))
    return pd.DataFrame(rows, columns=["measure", "value"])


# ------------------------------------------------------------------------------- batch

def batch_store(path: str, welds: int) -> str:
    """A store of ``welds`` simulated welds (the six Table 1 plants, one seed per six)."""
    import dataclasses

    from gtawid.io.store import write_experiments

    paper = load_paper()
    exps = [dataclasses.replace(e, name=f"{s}.{e.name}")
            for s in range(-(-welds // 6)) for e in simulate_experiments(paper, seed=s)]
    write_experiments(path, exps[:welds], force=True)
    return path


def _proc_stat() -> dict[int, list[str]]:
    """Every process's /proc/PID/stat fields after its name (field 3 on: state, parent
    pid, ...), by pid."""
    stat = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                stat[int(d)] = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
    return stat


def _tree(pid: int) -> tuple[int, dict[int, tuple[int, float]]]:
    """Resident memory (bytes) of ``pid`` and all its descendants, and each one's depth
    below ``pid`` (0: itself) and CPU time so far (user + system, s), from /proc."""
    children: dict[int, list[int]] = {}
    stat: dict[int, tuple[int, float]] = {}
    tick = os.sysconf("SC_CLK_TCK")
    for p, fields in _proc_stat().items():
        children.setdefault(int(fields[1]), []).append(p)
        stat[p] = (int(fields[21]) * os.sysconf("SC_PAGE_SIZE"),
                   (int(fields[11]) + int(fields[12])) / tick)
    total, cpu, todo = 0, {}, [(pid, 0)]
    while todo:
        p, depth = todo.pop()
        rss, seconds = stat.get(p, (0, 0.0))
        total += rss
        cpu[p] = (depth, seconds)
        todo += [(c, depth + 1) for c in children.get(p, [])]
    return total, cpu


def _adopt_orphans() -> None:
    """Make this process the reaper of its descendants' orphans (Linux's child
    subreaper), so that what a command leaves running when it exits (a LocalCluster's
    fork server, which exits after it) is re-parented here, reaped by :func:`_reap`, and
    its CPU time, with that of the workers it reaped, counted."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(36, 1, 0, 0, 0)  # PR_SET_CHILD_SUBREAPER
    except (OSError, AttributeError):
        pass


def _children() -> set[int]:
    """The pids whose parent is this process, from /proc."""
    me = str(os.getpid())
    return {p for p, fields in _proc_stat().items() if fields[1] == me}


def _reap(before: set[int], timeout: float = 60.0) -> None:
    """Wait for the processes that became this process's children while a command ran
    and are not among ``before`` (its children then): what outlived the command, adopted
    here (:func:`_adopt_orphans`; a fork server's workers are adopted when it exits), for
    at most ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and (adopted := _children() - before):
        for pid in adopted:
            try:
                os.waitpid(pid, os.WNOHANG)
            except ChildProcessError:                # reaped meanwhile, or not ours
                pass
        time.sleep(0.05)


def measure(cmd: list[str], by_depth: dict[int, float] | None = None,
            also: int | None = None) -> tuple[float, float, float]:
    """Wall time (s), peak resident memory of the process tree (MB) and CPU time (user +
    system of the process and every process of its tree, s) of ``cmd``; processes that
    outlive the command are waited for (:func:`_adopt_orphans`), and the wall time stops
    when the command exits.

    ``by_depth``, if given, receives the CPU time (s) of the tree's processes by their
    depth below the command (0: the command itself, with a LocalCluster's scheduler,
    nannies and client; 1: the local pool's workers or the cluster's fork server; 2: the
    cluster's workers), each process as last seen by the 0.1 s sampling before it exited.
    ``also``: the pid of another process tree (a running cluster) whose memory counts in
    the peak at each sample (its CPU is the caller's to count)."""
    _adopt_orphans()
    children = _children()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    peak, seen = 0, {}
    while proc.poll() is None:
        rss, cpu = _tree(proc.pid)
        peak = max(peak, rss + (_tree(also)[0] if also is not None else 0))
        seen.update(cpu)
        time.sleep(0.1)
    wall = time.perf_counter() - t0
    _reap(children | {proc.pid})
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed: {proc.stderr.read().decode()[-500:]}")
    cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    if by_depth is not None:
        for depth, seconds in seen.values():
            by_depth[depth] = by_depth.get(depth, 0.0) + seconds
    return wall, peak / 2 ** 20, cpu


RUNNING_LABEL = "batch, dask running cluster x2"
"""The label of the batch runs on a cluster started before them (:class:`RunningCluster`)."""

_CLUSTER_SCRIPT = """\
import sys
from gtawid.ident.executor import dask_client

if __name__ == "__main__":
    client, cluster = dask_client(int(sys.argv[1]), None)
    print(cluster.scheduler_address, flush=True)
    sys.stdin.read()                     # until the benchmark closes the pipe
    client.close()
    cluster.close()
"""


class RunningCluster:
    """A LocalCluster of ``jobs`` workers started the way ``gtawid fit --executor dask``
    starts its own (:func:`gtawid.ident.executor.dask_client`, its configuration), in a
    child process that keeps it until :meth:`close`: what a user with a running cluster
    gives ``--scheduler``. :meth:`cpu` and :meth:`rss_mb` are its process tree's, from
    /proc (:func:`_tree`)."""

    def __init__(self, jobs: int, tmp: str) -> None:
        script = os.path.join(tmp, "running_cluster.py")
        with open(script, "w") as f:
            f.write(_CLUSTER_SCRIPT)
        self.proc = subprocess.Popen([sys.executable, script, str(jobs)], text=True,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.DEVNULL)
        self.address = self.proc.stdout.readline().strip()
        if not self.address.startswith("tcp://"):
            self.proc.kill()
            raise RuntimeError("the running cluster did not start")

    def cpu(self) -> float:
        return sum(s for _, s in _tree(self.proc.pid)[1].values())

    def rss_mb(self) -> float:
        return _tree(self.proc.pid)[0] / 2 ** 20

    def close(self) -> None:
        self.proc.stdin.close()
        try:
            self.proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def dask_fixed_costs(runs: int = 3) -> tuple[float, float]:
    """Median wall time (s) of a fresh process importing distributed, and of one starting
    and closing a LocalCluster of 2 workers as ``gtawid fit`` does, less the import."""
    code = ("import time; t = time.perf_counter(); import distributed; "
            "from gtawid.ident.executor import dask_client; i = time.perf_counter(); "
            "c, k = dask_client(2, None); c.close(); k.close(); "
            "print(i - t, time.perf_counter() - i)")
    got = []
    with tempfile.TemporaryDirectory() as tmp:
        script = os.path.join(tmp, "fixed.py")
        with open(script, "w") as f:
            f.write(f"if __name__ == '__main__':\n    {code}\n")
        for _ in range(runs):
            out = subprocess.run([sys.executable, script], capture_output=True, text=True,
                                 check=True).stdout.split()
            got.append((float(out[0]), float(out[1])))
    return (statistics.median(g[0] for g in got), statistics.median(g[1] for g in got))


def batch_section(args, bench: Bench | None = None) -> pd.DataFrame:
    """Batch identification (README, "Batch identification"): welds per second, CPU per
    weld and peak memory of the streamed batch (``--out X.h5``) beside the stacked
    models.json path, and Dask LocalClusters of 1 and 2 workers against the local pool
    (at the largest Dask size also a :class:`RunningCluster` given by ``--scheduler``).

    CPU per weld is compared with that of the smallest store (flat means linear) and, when
    the ``search`` section ran at the batch grid, with the search alone (two outputs).
    """
    sizes = [int(v) for v in args.batch_welds.split(",") if v.strip()]
    d, m = (int(v) for v in args.batch_grid.split(","))
    gtawid = [sys.executable, "-m", "gtawid", "-q", "fit"]
    grid = ["--max-delay", str(d), "--max-order", str(m), "--force"]
    rows, dask_rows, running_rows = [], [], []
    dask_sizes = [int(v) for v in args.dask_welds.split(",") if v.strip()]
    summary = bench.summary if bench is not None else []
    search_ms = bench.search_ms.get((d, m)) if bench is not None else None
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            store = batch_store(f"{tmp}/s{n}.h5", n)
            local = ("batch (.h5), processes x2", [store, "-o", f"{tmp}/b.h5", "--jobs", "2"])
            runs = [(*local, None)]               # (label, command, the pair's list)
            if n <= args.stacked_max:
                runs.append(("stacked (models.json), processes x2",
                             [store, "-o", f"{tmp}/m.json", "--jobs", "2"], None))
            if n in dask_sizes:
                dask = [(f"batch, dask LocalCluster x{j}",
                         [store, "-o", f"{tmp}/d{j}.h5", "--executor", "dask", "--jobs", str(j)])
                        for j in (1, 2)]
                # Dask x2 and the local pool x2 interleaved, so that each pair of runs
                # meets the same load (--dask-pairs of them; the ratio is their median)
                runs += ([(*dask[0], None)] if n == dask_sizes[0] else []) + [
                    (f"{label} (pair {i})", cmd, dask_rows) for i in
                    range(1, args.dask_pairs + 1) for label, cmd in (dask[1], local)]
                if n == max(dask_sizes):
                    # the same on a cluster that is already running (--scheduler): the
                    # batch's throughput without the cluster's start and close
                    running = (RUNNING_LABEL, [store, "-o", f"{tmp}/r.h5", "--executor",
                                               "dask"])
                    runs += [(f"{label} (running pair {i})" if label == local[0] else
                              f"{label} (pair {i})", cmd, running_rows)
                             for i in range(1, args.dask_pairs + 1)
                             for label, cmd in (running, local)]
            cluster = None
            try:
                for label, cmd, pairs in runs:
                    on = label.startswith(RUNNING_LABEL)
                    if on and cluster is None:
                        cluster = RunningCluster(2, tmp)
                    before = cluster.cpu() if on else 0.0
                    wall, mb, cpu = measure(gtawid + cmd + grid + (
                        ["--scheduler", cluster.address] if on else []),
                        also=cluster.proc.pid if on else None)
                    if on:                      # the cluster's CPU during this run
                        cpu += cluster.cpu() - before
                    size = os.path.getsize(cmd[2]) / 2 ** 20
                    rows.append({"welds": n, "path": label, "wall_s": round(wall, 1),
                                 "welds_per_s": round(n / wall, 2),
                                 "cpu_ms_per_weld": round(1e3 * cpu / n, 1),
                                 "peak_rss_mb": round(mb), "result_mb": round(size, 1)})
                    print(rows[-1], flush=True)
                    if pairs is not None:
                        pairs.append(rows[-1])
            finally:
                if cluster is not None:
                    cluster.close()
        # what every weld does beside its search, on the largest store (before it goes)
        floor = batch_floor(store, Grid(d, m), args.repeat) if search_ms and sizes else None
    table = pd.DataFrame(rows)
    table.attrs["note"] = (
        f"`gtawid fit STORE -o X.h5` (streamed, bounded memory) against `-o models.json` "
        f"(the stacked general model) on stores of simulated 200-sample welds, grid "
        f"max_delay {d}, max_order {m}; peak RSS of the whole process tree (workers and "
        f"Dask cluster included; a running cluster's sampled with it), wall time including start-up, CPU time of the process "
        f"and every process of its tree (a LocalCluster's workers included: their fork "
        f"server reaps them, and this benchmark, the subreaper of what outlives the "
        f"command, reaps the fork server).")
    batch = [r for r in rows if r["path"] == "batch (.h5), processes x2"]   # pairs apart
    footer = []
    if batch:
        first = batch[0]
        for r in batch[1:]:
            ratio = r["cpu_ms_per_weld"] / first["cpu_ms_per_weld"]
            footer.append(f"CPU per weld at {r['welds']:,} / at {first['welds']:,} welds: "
                          f"{ratio:.2f}")
            summary.append((f"batch CPU per weld, {r['welds']:,} / {first['welds']:,} welds "
                            f"(x; goal within 1.1)", f"{ratio:.2f}"))
        for r in batch:
            summary.append((f"batch CPU per weld at {r['welds']:,} welds, grid {d}/{m} (ms)",
                            f"{r['cpu_ms_per_weld']:.1f}"))
        if floor:
            last = batch[-1]
            ratio = last["cpu_ms_per_weld"] / (2 * search_ms)
            footer.append(f"batch CPU per weld at {last['welds']:,} welds / the search "
                          f"alone of its two outputs ({2 * search_ms:.1f} ms): {ratio:.2f}")
            summary.append((f"batch CPU per weld / search alone, {last['welds']:,} welds "
                            "(x; goal 1.3)", f"{ratio:.2f}"))
            parts = sum(floor.values())
            footer.append(
                "The batch's floor per weld, in this process (best of --repeat, the first "
                "300 welds of the largest store): "
                + ", ".join(f"{k} {v:.2f} ms" for k, v in floor.items())
                + f"; (the search alone + these) / the search alone = "
                f"{(2 * search_ms + parts) / (2 * search_ms):.2f}: a lower bound, without "
                "the search's ranking and result (search_output beyond rss_table), the "
                "results' encoding and writing, the general model's passes and the pool.")
            summary.append(("batch floor, a lower bound: (search + read + fit + diagnostics "
                            "+ recorded intervals) per weld / search alone (x)",
                            f"{(2 * search_ms + parts) / (2 * search_ms):.2f}"))
    for kind, found in (("LocalCluster", dask_rows), ("running", running_rows)):
        for n in dict.fromkeys(r["welds"] for r in found):
            mine = [r for r in found if r["welds"] == n]
            pairs = list(zip(mine[0::2], mine[1::2]))          # (dask x2, local x2)
            ratios = sorted(d["welds_per_s"] / q["welds_per_s"] for d, q in pairs)
            ratio = float(np.median(ratios))
            cpu = float(np.median([d["cpu_ms_per_weld"] / q["cpu_ms_per_weld"]
                                   for d, q in pairs]))
            what = ("Dask x2 (a LocalCluster the command starts) / local pool x2"
                    if kind == "LocalCluster" else
                    "Dask x2 on a running cluster (`--scheduler`) / local pool x2")
            why = ("the cluster's start and close, its event loops and scheduling"
                   if kind == "LocalCluster" else
                   "importing distributed and connecting, the event loops and scheduling;"
                   " the cluster's CPU during the run counted")
            footer.append(
                f"{what} throughput at {n:,} welds, {len(pairs)} interleaved pair(s): "
                f"{', '.join(f'{r:.2f}' for r in ratios)} (median {ratio:.2f}); CPU per "
                f"weld Dask / local {cpu:.2f} ({why}; each weld is read once on both).")
            summary.append((f"{what} throughput, {n:,} welds, interleaved (x; goal 0.9)",
                            f"{ratio:.2f}"))
    if dask_sizes:
        imp, start = dask_fixed_costs(3)
        footer.append(f"Fixed costs of Dask (median of 3 fresh processes): importing "
                      f"distributed {imp:.2f} s wall; starting and closing gtawid's "
                      f"LocalCluster of 2 workers {start:.2f} s wall.")
        summary.append(("Dask fixed costs: import distributed; start and close a "
                        "LocalCluster x2 (s wall)", f"{imp:.2f}; {start:.2f}"))
    if footer:
        table.attrs["footer"] = "\n\n".join(footer)
    return table

def batch_floor(store: str, grid: Grid, repeat: int, welds: int = 300) -> dict[str, float]:
    """CPU ms per weld (both outputs; the best of ``repeat`` passes over the first
    ``welds`` welds of ``store``) of what every weld of a batch does beside its search:
    reading and checking it (:func:`gtawid.io.store.read_experiments`), fitting the
    chosen structure (:func:`fit_lagged`), its residual diagnostics and the recorded
    gain intervals (:func:`gtawid.ident.average.record`); the searches (whose CPU the
    search section measures) are run once, outside the clock."""
    from gtawid.ident.average import record
    from gtawid.ident.diagnostics import residual_diagnostics
    from gtawid.ident.search import search_output
    from gtawid.io.store import read_experiments

    exps = read_experiments(store)[:welds]
    names = [e.name for e in exps]
    keys = [(e, o) for e in exps for o in e.output_names]
    datas = [stack([e], o, grid.max_lag) for e, o in keys]
    found = [search_output(x, grid) for x in datas]
    fits = [fit_lagged(x, r.structure) for x, r in zip(datas, found)]
    clock = time.process_time
    ms = {
        "read and check": best_of(lambda: read_experiments(store, names), repeat, clock),
        "fit": best_of(lambda: [fit_lagged(stack([e], o, grid.max_lag), r.structure)
                                for (e, o), r in zip(keys, found)], repeat, clock),
        "diagnostics": best_of(lambda: [residual_diagnostics(f, [e]) for (e, _), f in
                                        zip(keys, fits)], repeat, clock),
        "recorded intervals": best_of(lambda: [record(r.gram, r) for r in found], repeat,
                                      clock),
    }
    return {k: 1e3 * v / len(exps) for k, v in ms.items()}


# ------------------------------------------------------------------------- control
@section("control", "Control: one 200-sample closed-loop run")
def control_section(bench: Bench) -> pd.DataFrame:
    """One 200-sample closed-loop run per controller (ms, best of ``repeat``), against the
    same plant stepped open loop with fixed inputs in this process (the baseline)."""
    paper, repeat = bench.paper, bench.args.repeat
    from gtawid.control.controllers import CONTROLLERS
    from gtawid.control.study import Models, control_run, make_plant
    from gtawid.sim.scenarios import load_scenarios

    models = Models.from_paper(paper)
    sc = load_scenarios()["gas-step"]

    def open_loop():
        pl = make_plant("individual:3", models, paper, sc, seed=0, n_samples=paper.samples,
                        process=paper.process)
        for _ in range(paper.samples - 1):
            pl.step(120.0, 3.0)

    def cpu(fn) -> float:
        t = time.process_time()
        for _ in range(repeat):
            fn()
        return (time.process_time() - t) / repeat

    control_run("individual:3", "gas-step", "pi", paper=paper, process=paper.process,  # imports
                models=models)
    base = best_of(open_loop, repeat)
    rows = [("open-loop plant, 200 steps (baseline)", f"{1e3 * base:.1f}",
             f"{1e3 * cpu(open_loop):.1f}", "1")]
    for c in CONTROLLERS:
        fn = lambda: control_run("individual:3", "gas-step", c, paper=paper,  # noqa: E731
                                 process=paper.process, models=models)
        t = best_of(fn, repeat)
        rows.append((f"closed loop, {c}", f"{1e3 * t:.1f}", f"{1e3 * cpu(fn):.1f}",
                     f"{t / base:.1f}"))
    return pd.DataFrame(rows, columns=["run (individual:3, gas-step)", "ms (best wall)",
                                       "ms CPU (mean)", "x baseline"])


if __name__ == "__main__":
    sys.exit(main())
