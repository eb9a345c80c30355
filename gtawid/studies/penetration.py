"""The penetration study: does a controller hold the back-side width bb, and how well?

The design is data (``experiments/penetration.toml``, :func:`load_design`). The study

1. identifies the bb model ``bb = f(h, b)`` on physics-plant welds with the designed
   excitation (every Table 1 condition) and measures its error on held-out welds (another
   excitation and noise);
2. turns the bb target into setpoints (h*, b*) on the a priori model's steady state
   (:class:`~gtawid.control.penetration.SetpointLine`) and the a priori inputs;
3. tunes every controller by one procedure (:func:`tune`): each point of its grid on the
   training replicates of the tuning scenarios, the point of least mean bb RMS error kept;
4. evaluates every controller (and the open loop with the a priori inputs) on other
   replicates of every scenario, with common random numbers;
5. compares pairs per scenario (paired t-tests over the replicates, Holm's correction over
   every cell, :func:`comparisons`), names the winner of every cell and metric among all
   the controllers (:func:`winners`, Holm over its own rows), marks the scenarios out of
   reach (:func:`reach`) and the controllers that saturate in a cell within reach
   (:meth:`PenetrationStudy.saturation`).

Controllers: ``open-loop``; ``fixed``, ``adaptive-decoupling``, ``adaptive-mimo``,
``full-rls``, ``pi`` (fixed
setpoints from the bb model); ``back-width`` (the outer loop of
:class:`~gtawid.control.penetration.BackWidthLoop` on the model only) and
``back-width-measured`` (the same, c0 corrected from a bb measured every
``measure_every`` samples), both around ``adaptive-decoupling`` with its tuned settings.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from gtawid import defaults
from gtawid.control.closed_loop import back_width_metrics
from gtawid.control.controllers import PAPER_INPUT_WEIGHT, Settings
from gtawid.control.penetration import (BackWidthLoop, BackWidthModel, OpenLoop,
                                        SetpointLine, scale_pi)
from gtawid.control.study import at_bound, reach, saturation
from gtawid.errors import ControlError, DataFileError
from gtawid.io.paper import Paper, data_file, read_toml

DESIGN_FORMAT = "gtawid.penetration/1"
DEFAULT_DESIGN = data_file("penetration.toml")

BASE = {"open-loop": "fixed", "fixed": "fixed", "adaptive-decoupling": "adaptive-decoupling",
        "adaptive-mimo": "adaptive-mimo", "full-rls": "full-rls", "pi": "pi", "back-width": "adaptive-decoupling",
        "back-width-measured": "adaptive-decoupling"}
"""Study controller -> the controller of :mod:`gtawid.control.controllers` it is built on."""

PAIRS: tuple[tuple[str, str, str], ...] = (
    ("adaptive-decoupling", "fixed", "claim 1: adaptive beats fixed (Figs. 13-19)"),
    ("adaptive-decoupling", "full-rls", "claim 2: real-time model beats full RLS (Figs. 10-11)"),
    ("back-width", "adaptive-decoupling", "beyond: back-width objective vs fixed setpoints"),
    ("back-width-measured", "adaptive-decoupling",
     "beyond: back-width objective with bb measured vs fixed setpoints"),
    ("adaptive-decoupling", "open-loop", "the paper's controller vs open loop"),
)
"""The paired comparisons: (a, b, what): a's metric minus b's, per scenario."""

METRICS = ("bb_rms_mm", "score")
"""What the comparisons test: bb RMS error (mm) and the h, b score (rms/sigma mean)."""


@dataclass(frozen=True)
class Design:
    """The study's design (``experiments/penetration.toml``; see its comments)."""

    bb_target_mm: float
    band: float
    score_from: float
    pixel_x: float
    smooth: int
    train_seed: int
    heldout_seed: int
    conditions: tuple[str, ...]
    plant: str
    scenarios: tuple[str, ...]
    blend_plants: tuple[str, ...]
    controllers: tuple[str, ...]
    seeds: int
    seed: int
    reach: float
    tuning_scenarios: tuple[str, ...]
    replicates: int
    first_replicate: int
    move_scale: tuple[float, ...]
    offset_memory: tuple[float, ...]
    alpha: tuple[float, ...]
    outer_gain: tuple[float, ...]
    measure_every: int
    bb_forgetting: float

    @property
    def target(self) -> float:
        """The bb target in pixel_x."""
        return self.bb_target_mm / self.pixel_x

    def to_dict(self) -> dict[str, Any]:
        from dataclasses import asdict

        return asdict(self)


DESIGN_KEYS: dict[str, tuple[str, ...]] = {
    "objective": ("bb_target_mm", "band", "score_from", "pixel_x"),
    "bb_model": ("smooth", "train_seed", "heldout_seed", "conditions"),
    "study": ("plant", "scenarios", "blend_plants", "controllers", "seeds", "seed", "reach"),
    "tuning": ("scenarios", "replicates", "first_replicate", "move_scale", "offset_memory",
               "alpha", "outer_gain", "measure_every", "bb_forgetting"),
}
"""The keys of each table of a design TOML (:func:`load_design` refuses any other)."""

FULL_KEYS: tuple[str, ...] = ("seeds", "scenarios", "controllers", "blend_plants",
                              "conditions", "scenarios_tuning") + tuple(
    k for k in DESIGN_KEYS["tuning"] if k != "scenarios")
"""The keys ``[full]`` may override (``scenarios_tuning``: the tuning's ``scenarios``)."""


TUNING_RANGES = (
    ("move_scale", lambda v: v > 0, "numbers > 0 (the GPC's input weights' scale)"),
    ("offset_memory", lambda v: 0 < v < 1,
     "numbers in (0, 1) (the T-filter and the estimators' forgetting)"),
    ("alpha", lambda v: 0 <= v < 1, "numbers in [0, 1) (the reference smoothing)"),
    ("outer_gain", lambda v: v > 0, "numbers > 0 (the back-width loop's gain)"),
)
"""Each tuning grid's key, the test of each of its values, and the range in words."""


def load_design(path: str | Path | None = None, full: bool = False,
                seeds: int | None = None) -> Design:
    """Read the design TOML (default ``experiments/penetration.toml``); ``full``: with its
    ``[full]`` overrides; ``seeds`` replaces the evaluation replicates."""
    top = read_toml(Path(path) if path else DEFAULT_DESIGN, DESIGN_FORMAT,
                    "the penetration design TOML")
    for section, known in (("", ("format",) + tuple(DESIGN_KEYS) + ("full",)),
                           *DESIGN_KEYS.items(), ("full", FULL_KEYS)):
        table = top.table if not section else top.table.get(section, {})
        unknown = [k for k in (table if isinstance(table, dict) else ()) if k not in known]
        if unknown:             # a typo would otherwise leave its setting at the default
            where = f"[{section}] " if section else ""
            raise DataFileError(f"{path or DEFAULT_DESIGN}: {where}unknown key "
                                f"{', '.join(map(repr, unknown))}; the keys are "
                                f"{', '.join(known)}")
    ob, bm, st, tu = (top.sub(k) for k in ("objective", "bb_model", "study", "tuning"))
    if full and "full" in top.table:
        over = top.sub("full")
        for key in over.table:
            dest = {"seeds": st, "scenarios": st, "controllers": st, "blend_plants": st,
                    "conditions": bm, "scenarios_tuning": tu}.get(key, tu)
            dest.table[key if key != "scenarios_tuning" else "scenarios"] = over.table[key]

    def names(f, key):
        v = f.raw(key, "a list of names")
        if not isinstance(v, list) or not v or not all(isinstance(x, str) for x in v):
            raise f.fail(key, "a non-empty list of names", v)
        return tuple(v)

    def points(key):                         # a tuning grid: at least one point
        v = tu.numbers(key)
        if not v:
            raise tu.fail(key, "a non-empty list of numbers (the grid tune searches)", [])
        return v

    d = Design(bb_target_mm=ob.number("bb_target_mm", True), band=ob.number("band", True),
               score_from=ob.number("score_from"),
               pixel_x=ob.number("pixel_x", True), smooth=bm.integer("smooth", 1),
               train_seed=bm.integer("train_seed", 0),
               heldout_seed=bm.integer("heldout_seed", 0),
               conditions=names(bm, "conditions"), plant=st.text("plant"),
               scenarios=names(st, "scenarios"),
               blend_plants=names(st, "blend_plants") if "blend_plants" in st.table else (),
               controllers=names(st, "controllers"),
               seeds=st.integer("seeds", 2), seed=st.integer("seed", 0),
               reach=st.number("reach", True), tuning_scenarios=names(tu, "scenarios"),
               replicates=tu.integer("replicates", 1),
               first_replicate=tu.integer("first_replicate", 0),
               move_scale=points("move_scale"), offset_memory=points("offset_memory"),
               alpha=points("alpha"), outer_gain=points("outer_gain"),
               measure_every=tu.integer("measure_every", 1),
               bb_forgetting=tu.number("bb_forgetting", True))
    unknown = [c for c in d.controllers if c not in BASE]
    if unknown:
        raise ControlError(f"penetration design: controller {unknown[0]!r} is not one of "
                           f"{', '.join(BASE)}")
    for key, ok, what in TUNING_RANGES:    # what the controllers' settings take
        bad = [v for v in getattr(d, key) if not ok(v)]
        if bad:
            raise DataFileError(f"{path or DEFAULT_DESIGN}: tuning.{key} must be {what}, "
                                f"got {bad[0]:g}")
    if d.plant.partition(":")[0] != "physics":
        raise ControlError(f"penetration design: study.plant must be the physics plant "
                           f"(physics or physics:N), the one that measures the back-side "
                           f"width bb the study scores; got {d.plant!r}")
    if d.heldout_seed == d.train_seed:
        raise ControlError("penetration design: heldout_seed must differ from train_seed")
    if d.first_replicate < d.seeds:
        raise ControlError(f"penetration design: the training replicates (from "
                           f"{d.first_replicate}) overlap the evaluation ones (0..{d.seeds - 1})")
    if seeds is not None:
        if seeds < 2:
            raise ControlError(f"seeds must be >= 2 (paired tests), got {seeds}")
        d = replace(d, seeds=int(seeds))
    return d


def identify_bb_model(design: Design, paper: Paper) -> BackWidthModel:
    """The bb model fitted on the training welds, with its held-out error (item 1)."""
    from gtawid.sim.physics import simulate_physics

    train = simulate_physics(seed=design.train_seed, conditions=design.conditions, paper=paper)
    held = simulate_physics(seed=design.heldout_seed, conditions=design.conditions,
                            paper=paper)
    return BackWidthModel.from_welds(train, design.smooth).with_heldout(held)


def grid(design: Design, controller: str, tuned: Mapping[str, dict] | None = None
         ) -> list[dict[str, float]]:
    """The grid points of ``controller``: each a dict of its own settings (:func:`tune`)."""
    if controller == "open-loop":
        return [{}]
    if controller == "pi":
        return [{"move_scale": s} for s in design.move_scale]
    if controller.startswith("back-width"):
        return [{"outer_gain": g} for g in design.outer_gain]
    return [{"move_scale": s, "offset_memory": m, "alpha": a} for s, m, a in
            itertools.product(design.move_scale, design.offset_memory, design.alpha)]


@dataclass(frozen=True, eq=False)
class _Context:
    paper: Paper
    models: Any
    design: Design
    model: BackWidthModel
    line: SetpointLine
    setpoint: np.ndarray


_CTX: _Context | None = None
"""What the forked workers of :func:`_runs` share."""


def _settings(point: Mapping[str, float]) -> Settings:
    s = point.get("move_scale", 1.0)
    mem = point.get("offset_memory", Settings.forgetting)
    a = point.get("alpha", 0.7)
    return Settings(input_weight=tuple(w * s for w in PAPER_INPUT_WEIGHT), t_filter=mem,
                    forgetting=mem, alpha=(a, a))


def run_one(ctx: _Context, controller: str, point: Mapping[str, float], scenario: str,
            replicate: int, inner: Mapping[str, float] | None = None,
            plant: str | None = None):
    """One closed-loop run of a study controller at a grid point on ``plant`` (default
    the design's) under ``scenario``; ``inner`` the tuned point of adaptive-decoupling
    (for the back-width controllers)."""
    from gtawid.control.study import control_run

    d = ctx.design
    base = BASE[controller]
    if controller.startswith("back-width"):
        settings = _settings(inner or {})
        every = d.measure_every if controller == "back-width-measured" else 0

        def wrap(c):
            return BackWidthLoop(c, ctx.model, ctx.line, d.target,
                                 gain=point["outer_gain"], measure_every=every,
                                 forgetting=d.bb_forgetting)
    elif controller == "open-loop":
        settings, wrap = Settings(), OpenLoop
    elif controller == "pi":
        settings = Settings()

        def wrap(c):
            return scale_pi(c, 1.0 / point["move_scale"])
    else:
        settings, wrap = _settings(point), None
    run = control_run(plant or d.plant, scenario, base, paper=ctx.paper, process=ctx.paper.process,
                      models=ctx.models,
                      settings=settings, seed=d.seed, replicate=replicate,
                      setpoint=ctx.setpoint.tolist(), wrap=wrap)
    return run


def _metrics(ctx: _Context, run) -> dict[str, float]:
    from gtawid.control.study import score

    _, sigma = ctx.models.prior()
    m = {k: v for k, v in run.metrics.items() if not k.startswith("t10_")}
    d = ctx.design
    m.update(back_width_metrics(run, d.target, d.pixel_x, d.band, d.score_from)
             or dict.fromkeys(("bb_rms_mm", "bb_within", "bb_full", "bb_mean_mm"), np.nan))
    m["score"] = score(run.metrics, sigma)
    m["at_bound"] = at_bound(run)
    return m


def _job(controller: str, point: dict, scenario: str, replicate: int, inner: dict | None,
         keep: bool, plant: str | None = None) -> dict[str, Any]:
    run = run_one(_CTX, controller, point, scenario, replicate, inner, plant)
    # a blended plant is its own cell: labelled by its name, under scenario none
    row = {"controller": controller, "scenario": plant or scenario,
           "plant": plant or _CTX.design.plant, "replicate": replicate,
           "point": dict(point), **_metrics(_CTX, run)}
    if keep and plant is None:
        row["series"] = {"t": run.t, "bb": run.outputs[2], "close": run.close,
                         "events": run.events}
    return row


class _Tally:
    """Counts the runs done over the study's stages for ``progress(done, total)``."""

    def __init__(self, progress: Callable[[int, int], None] | None, total: int) -> None:
        self.progress, self.total, self.done = progress, total, 0

    def stage(self) -> Callable[[int], None] | None:
        """The ``finished(n)`` callback of one batch of runs, or None without progress."""
        if self.progress is None:
            return None
        base = self.done

        def finished(n: int) -> None:
            self.done = base + n
            self.progress(self.done, self.total)
        return finished


def _runs(ctx: _Context, jobs_list: list[tuple], jobs: int, tally: _Tally | None = None
          ) -> list[dict]:
    from gtawid.ident.identify import run_jobs

    global _CTX
    _CTX = ctx
    try:
        return run_jobs(_job, jobs_list, jobs, None if tally is None else tally.stage())
    finally:
        _CTX = None


def n_runs(design: Design) -> int:
    """The closed-loop runs of the whole study: tuning (:func:`tune`), then evaluation
    (:func:`evaluate`), for a progress bar's total."""
    d = design
    tuning = sum(len(grid(d, c)) for c in d.controllers if c != "open-loop")
    tuning *= len(d.tuning_scenarios) * d.replicates
    closed = [c for c in d.controllers if not c.startswith("back-width")]
    return tuning + d.seeds * (len(d.scenarios) * len(d.controllers)
                               + len(d.blend_plants) * len(closed))


def tune(ctx: _Context, jobs: int = defaults.STUDY_JOBS, tally: _Tally | None = None
         ) -> tuple[dict[str, dict], pd.DataFrame]:
    """Every controller's grid on the training replicates of the tuning scenarios: the
    chosen point per controller and the table of every point's mean bb RMS (mm) and score.
    adaptive-decoupling is tuned first: the back-width controllers run around its point."""
    d = ctx.design
    reps = range(d.first_replicate, d.first_replicate + d.replicates)
    chosen: dict[str, dict] = {}
    rows: list[dict] = []
    order = sorted(d.controllers, key=lambda c: c.startswith("back-width"))
    for stage in (False, True):
        todo = [c for c in order if c.startswith("back-width") == stage and c != "open-loop"]
        args = [(c, p, s, r, chosen.get("adaptive-decoupling", {}), False, None)
                for c in todo for p in grid(d, c) for s in d.tuning_scenarios for r in reps]
        done = _runs(ctx, args, jobs, tally)
        frame = pd.DataFrame(done)
        for c in todo:
            sub = frame[frame.controller == c]
            keyed = sub.assign(key=sub.point.map(lambda p: tuple(sorted(p.items()))))
            mean = keyed.groupby("key", sort=False)[["bb_rms_mm", "score"]].mean()
            if not mean.bb_rms_mm.notna().any():
                raise ControlError(f"penetration design: no tuning run of {c} scored the "
                                   f"back-side width bb: objective.score_from "
                                   f"{d.score_from:g} s is at or after the runs' end")
            best = mean.bb_rms_mm.idxmin()
            chosen[c] = dict(best)
            for key, r in mean.iterrows():
                rows.append({"controller": c, "point": ", ".join(f"{k} {v:g}" for k, v in key),
                             "bb_rms_mm": r.bb_rms_mm, "score": r.score,
                             "chosen": key == best})
    if "open-loop" in d.controllers:
        chosen["open-loop"] = {}
    return chosen, pd.DataFrame(rows)


def evaluate(ctx: _Context, chosen: Mapping[str, dict], jobs: int = defaults.STUDY_JOBS,
             tally: _Tally | None = None) -> pd.DataFrame:
    """Every controller at its chosen point on the evaluation replicates of every scenario
    (replicate 0's bb series kept for the figures), then every controller but the
    back-width ones (no bb there) on each blended plant under scenario none."""
    d = ctx.design
    inner = chosen.get("adaptive-decoupling", {})
    # every job the same 7 fields: run_jobs zips the argument columns (a shorter tuple would
    # cut the plant off every job)
    args = [(c, chosen[c], s, r, inner, r == 0, None)
            for s in d.scenarios for c in d.controllers for r in range(d.seeds)]
    args += [(c, chosen[c], "none", r, inner, False, p) for p in d.blend_plants
             for c in d.controllers if not c.startswith("back-width")
             for r in range(d.seeds)]
    return pd.DataFrame(_runs(ctx, args, jobs, tally))


def _paired(g: pd.DataFrame, s: str, a: str, b: str, m: str) -> dict[str, Any] | None:
    """a's ``m`` minus b's in cell ``s`` (its runs ``g``), paired on the replicate: the
    means, the mean difference, its standard error, n and the paired t-test's p (scipy);
    None when either has no value of ``m`` (no bb on a blended plant)."""
    from scipy.stats import ttest_rel

    A = g[g.controller == a].set_index("replicate")
    B = g[g.controller == b].set_index("replicate")
    if not (A.index.is_unique and B.index.is_unique):
        raise ControlError(f"scenario {s!r}: more than one run of a replicate of "
                           f"{a} or {b}; the pairs would not be paired")
    x, y = A[m].align(B[m], join="inner")
    if x.isna().all() or y.isna().all():
        return None
    diff = (x - y).to_numpy()
    n = diff.size
    se = float(diff.std(ddof=1) / math.sqrt(n)) if n > 1 else float("nan")
    p = (float(ttest_rel(x, y).pvalue) if n > 1 and np.any(diff != diff[0])
         else (1.0 if n > 1 and diff[0] == 0 else 0.0 if n > 1 else float("nan")))
    return {"mean_a": float(x.mean()), "mean_b": float(y.mean()),
            "diff": float(diff.mean()), "se": se, "n": n, "p": p}


def _holm(p: pd.Series) -> np.ndarray:
    """Holm's adjusted p over every finite p of ``p`` (statsmodels.stats.multitest);
    NaN where p is NaN."""
    from statsmodels.stats.multitest import multipletests

    ok = p.notna().to_numpy()
    adj = np.full(len(p), np.nan)
    if ok.any():
        adj[ok] = multipletests(p[ok], method="holm")[1]
    return adj


def comparisons(runs: pd.DataFrame, pairs=PAIRS, metrics=METRICS) -> pd.DataFrame:
    """Paired comparisons per scenario and metric: mean of a - b over the replicates (lower
    is better), its standard error, the change in % of b, the paired t-test's p and Holm's
    adjusted p over every row (statsmodels.stats.multitest)."""
    rows = []
    have = set(runs.controller)
    for s in dict.fromkeys(runs.scenario):
        g = runs[runs.scenario == s]
        for a, b, what in pairs:
            if a not in have or b not in have:
                continue
            for m in metrics:
                r = _paired(g, s, a, b, m)
                if r is None:
                    continue
                rows.append({"scenario": s, "a": a, "b": b, "comparison": what, "metric": m,
                             "mean_a": r["mean_a"], "mean_b": r["mean_b"],
                             "diff": r["diff"], "se": r["se"],
                             "change_pct": 100 * r["diff"] / r["mean_b"],
                             "n": r["n"], "p": r["p"]})
    out = pd.DataFrame(rows)
    if len(out):
        out["p_holm"] = _holm(out.p)
        out["verdict"] = [("a better" if d < 0 else "b better") if q < 0.05 else "no difference"
                          for d, q in zip(out["diff"], out.p_holm)]
    return out


def winners(runs: pd.DataFrame, within: Mapping[str, bool] | None = None,
            metrics=METRICS) -> pd.DataFrame:
    """Which controller wins where: per cell (scenario or blended plant) and metric, the
    controller of least mean over the evaluation replicates among every one run there (the
    open loop a candidate like the closed loops), the runner-up (the next least mean), best
    minus runner-up paired on the replicates (:func:`comparisons`' test: mean difference,
    standard error, paired t-test p) and Holm's adjusted p over every row of the table.

    Parameters
    ----------
    runs : DataFrame
        One row per run (:attr:`PenetrationStudy.runs`): scenario, controller, replicate
        and the metrics.
    within : mapping, optional
        Cell -> within reach (:func:`reach`); a cell out of reach names no best (``best``
        :data:`~gtawid.control.study.OUT_OF_REACH`, no test, left out of Holm's rows).
    metrics : sequence of str
        Lower is better; a cell without a metric (no bb on a blended plant) has no row
        for it.

    Returns
    -------
    DataFrame
        Columns scenario, metric, best, mean_best, runner_up, mean_runner_up, diff
        (best - runner-up), se, n, p, p_holm, verdict ("wins" at Holm p < 0.05, else
        "tie with <runner-up>") and open_loop (the open loop's mean, NaN if not run).
    """
    from gtawid.control.study import OPEN_LOOP, OUT_OF_REACH

    nan = float("nan")
    rows = []
    for s in dict.fromkeys(runs.scenario):
        g = runs[runs.scenario == s]
        for m in metrics:
            mean = g.groupby("controller", sort=False)[m].mean().dropna()
            if mean.empty:
                continue
            row: dict[str, Any] = {"scenario": s, "metric": m}
            if within is not None and not within.get(s, True):
                rows.append({**row, "best": OUT_OF_REACH, "mean_best": nan,
                             "runner_up": None, "mean_runner_up": nan, "diff": nan,
                             "se": nan, "n": 0, "p": nan,
                             "open_loop": float(mean.get(OPEN_LOOP, nan))})
                continue
            order = mean.sort_values(kind="stable")
            best = order.index[0]
            second = order.index[1] if len(order) > 1 else None
            r = _paired(g, s, best, second, m) if second is not None else None
            rows.append({**row, "best": best, "mean_best": float(order.iloc[0]),
                         "runner_up": second,
                         "mean_runner_up": float(order.iloc[1]) if second else nan,
                         "diff": r["diff"] if r else nan, "se": r["se"] if r else nan,
                         "n": r["n"] if r else 0, "p": r["p"] if r else nan,
                         "open_loop": float(mean.get(OPEN_LOOP, nan))})
    out = pd.DataFrame(rows, columns=["scenario", "metric", "best", "mean_best",
                                      "runner_up", "mean_runner_up", "diff", "se", "n", "p",
                                      "open_loop"])
    out.insert(len(out.columns) - 1, "p_holm", _holm(out.p))
    out.insert(len(out.columns) - 1, "verdict", [
        OUT_OF_REACH if b == OUT_OF_REACH else "alone" if ru is None else
        "wins" if q < 0.05 else f"tie with {ru}"
        for b, ru, q in zip(out.best, out.runner_up, out.p_holm)])
    return out


@dataclass(frozen=True, eq=False)
class PenetrationStudy:
    """Everything ``results/penetration.md`` reports (:func:`penetration_study`)."""

    design: Design
    model: BackWidthModel
    setpoint: np.ndarray
    current: float
    reachable: bool
    chosen: dict[str, dict]
    tuning: pd.DataFrame
    runs: pd.DataFrame
    comparisons: pd.DataFrame
    reach: pd.DataFrame
    models: str = ""
    attrs: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> pd.DataFrame:
        """Mean (and sd) of the bb metrics, h and b RMS and the share at a bound, per
        scenario and controller."""
        cols = ["bb_rms_mm", "bb_within", "bb_full", "bb_mean_mm", "rms_h", "rms_b",
                "score", "at_bound"]
        g = self.runs.groupby(["scenario", "controller"], sort=False)
        mean = g[cols].mean()
        mean.insert(1, "bb_rms_sd", g.bb_rms_mm.std(ddof=1))
        return mean.reset_index()

    def winners(self) -> pd.DataFrame:
        """Which controller wins where (:func:`winners`), no winner named in a cell out of
        reach."""
        return winners(self.runs, dict(zip(self.reach.scenario, self.reach.within_reach)))

    def saturation(self) -> pd.DataFrame:
        """Per cell and controller the mean share of closed-loop samples at an input bound
        and whether it exceeds the design's reach limit
        (:func:`gtawid.control.study.saturation`)."""
        return saturation(self.runs, self.design.reach)


def penetration_study(*, paper: Paper, models, design: Design, jobs: int = defaults.STUDY_JOBS,
                      models_source: str = "",
                      progress: Callable[[int, int], None] | None = None) -> PenetrationStudy:
    """The study of the module docstring; ``progress(done, total)``, if given, after each
    closed-loop run (total :func:`n_runs`)."""
    from gtawid.control.study import input_bounds
    from gtawid.io.process import paper_process

    model = identify_bb_model(design, paper)
    fir, _ = models.prior()
    proc = paper_process()
    op = [proc.operating_point[i] for i in proc.input_names]
    lo, hi = input_bounds(proc)
    line = SetpointLine.from_fir(fir, op, lo, hi)
    current = line.current_for(model, design.target)
    ok = line.reachable(current)
    sp = line.at(float(np.clip(current, line.lower, line.upper)))
    ctx = _Context(paper, models, design, model, line, sp)
    tally = _Tally(progress, n_runs(design))
    chosen, tuning = tune(ctx, jobs, tally)
    runs = evaluate(ctx, chosen, jobs, tally)
    return PenetrationStudy(design, model, sp, current, ok, chosen, tuning, runs,
                            comparisons(runs), reach(runs, design.reach),
                            models=models_source or getattr(models, "source", ""))


def back_width_objective(*, paper: Paper, models, bb_model: BackWidthModel | None = None,
                         target_mm: float | None = None, measure_every: int = 0,
                         gain: float | None = None, design: Design | None = None):
    """What ``gtawid control --objective back-width`` needs: the outer loop around the
    controller built and the setpoints for the bb target.

    Parameters
    ----------
    bb_model : BackWidthModel, optional
        Default: identified as the study does (:func:`identify_bb_model`, ~10 s).
    target_mm : float, optional
        bb target (mm); default the design's.
    measure_every : int, default 0
        Samples between bb measurements correcting the model's c0 (0: the model only).
    gain : float, optional
        Outer integral gain; default the first of the design's grid.

    Returns
    -------
    wrap : callable
        For :func:`gtawid.control.study.control_run`.
    setpoint : ndarray
        (h*, b*) of the target, the current clipped to its permitted range.
    model : BackWidthModel
    """
    from gtawid.control.study import input_bounds
    from gtawid.io.process import paper_process

    design = design or load_design()
    if target_mm is not None:
        if not (isinstance(target_mm, (int, float)) and math.isfinite(target_mm)
                and target_mm > 0):
            raise ControlError(f"the bb target (--bb-target) must be a number > 0 mm, "
                               f"got {target_mm!r}")
        design = replace(design, bb_target_mm=float(target_mm))
    model = bb_model or identify_bb_model(design, paper)
    fir, _ = models.prior()
    proc = paper_process()
    lo, hi = input_bounds(proc)
    line = SetpointLine.from_fir(fir, [proc.operating_point[i] for i in proc.input_names],
                                 lo, hi)
    current = line.current_for(model, design.target)
    sp = line.at(float(np.clip(current, line.lower, line.upper)))
    g = design.outer_gain[0] if gain is None else gain

    def wrap(c):
        return BackWidthLoop(c, model, line, design.target, gain=g,
                             measure_every=measure_every, forgetting=design.bb_forgetting)
    return wrap, sp, model
