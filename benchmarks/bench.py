"""``make bench``: speed of the exhaustive search against a brute-force statsmodels loop.

Measured in one process on this machine: the full default search (max_delay 25,
max_order 15: 152,100 structures per output) over the six simulated experiments plus the
general model, both outputs; the structures scored per second; and the ratio against a
brute-force loop that fits one statsmodels OLS per structure (timed on a subgrid, per
structure). Also runs the recovery benchmark. Writes a Markdown report (``--out``).
"""

from __future__ import annotations

import os

# as the command line does (gtawid/cli/__init__.py): one BLAS thread, parallel processes
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import itertools  # noqa: E402
import platform  # noqa: E402
import resource  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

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


def physics_bench(repeat: int):
    """The physics plant: a 200-sample weld (batch and step by step) and the cost of one
    step early and late in the weld, as ratios against one field evaluation (one numpy
    superposition over the past source instants) timed in the same run."""
    import pandas as pd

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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/bench.md")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--seeds", type=int, default=20, help="recovery benchmark seeds")
    ap.add_argument("--ols-structures", type=int, default=400,
                    help="structures of the brute-force statsmodels loop")
    ap.add_argument("--only", choices=["all", "physics"], default="all",
                    help="physics: only the physics plant section (printed, not written)")
    args = ap.parse_args(argv)
    if args.only == "physics":
        print(render(physics_bench(args.repeat), "text"), end="")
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
    import pandas as pd

    speed = pd.DataFrame(rows, columns=["measure", "value"])
    print(render(speed, "text"), end="", flush=True)

    rec = recovery_benchmark(paper, range(args.seeds), grid=grid)
    print(render(rec.to_frame(), "text"), end="")
    env = (f"Python {platform.python_version()}, numpy {np.__version__}, "
           f"{os.cpu_count()} cores, {platform.machine()}; best of {args.repeat} runs.")
    text = ("# Benchmarks\n\n" + env + "\n\n## Speed\n\n" + render(speed, "md") +
            "\n" + rec.to_markdown().replace("# Structure recovery", "## Structure recovery"))
    text += control_section(paper, args.repeat)
    text += "\n## Physics plant\n\n" + render(physics_bench(args.repeat), "md")
    write_text(args.out, text, force=True)
    print(f"wrote {args.out}")
    return 0


# ------------------------------------------------------------------------- control
def control_section(paper, repeat: int) -> str:
    """One 200-sample closed-loop run per controller (ms, best of ``repeat``), against the
    same plant stepped open loop with fixed inputs in this process (the baseline)."""
    from gtawid.control.controllers import CONTROLLERS
    from gtawid.control.study import Models, control_run, make_plant
    from gtawid.sim.scenarios import load_scenarios

    models = Models.from_paper(paper)
    sc = load_scenarios()["gas-step"]

    def open_loop():
        pl = make_plant("individual:3", models, paper, sc, seed=0, n_samples=paper.samples)
        for _ in range(paper.samples - 1):
            pl.step(120.0, 3.0)

    def cpu(fn) -> float:
        t = time.process_time()
        for _ in range(repeat):
            fn()
        return (time.process_time() - t) / repeat

    control_run("individual:3", "gas-step", "pi", paper=paper, models=models)  # imports
    base = best_of(open_loop, repeat)
    rows = [("open-loop plant, 200 steps (baseline)", f"{1e3 * base:.1f}",
             f"{1e3 * cpu(open_loop):.1f}", "1")]
    for c in CONTROLLERS:
        fn = lambda: control_run("individual:3", "gas-step", c, paper=paper,  # noqa: E731
                                 models=models)
        t = best_of(fn, repeat)
        rows.append((f"closed loop, {c}", f"{1e3 * t:.1f}", f"{1e3 * cpu(fn):.1f}",
                     f"{t / base:.1f}"))
    import pandas as pd

    frame = pd.DataFrame(rows, columns=["run (individual:3, gas-step)", "ms (best wall)",
                                        "ms CPU (mean)", "x baseline"])
    print(render(frame, "text"), end="", flush=True)
    return ("\n## Control: one 200-sample closed-loop run\n\n" + render(frame, "md"))


if __name__ == "__main__":
    sys.exit(main())
