"""The penetration study's report: ``results/penetration.md`` and its figures (bb along the
seam per scenario, like panel (d) of the paper's Figs. 13-19)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd

from gtawid.report.tables import render


def _claim(study, a: str, b: str, scenarios) -> str:
    c = study.comparisons
    rows = c[(c.a == a) & (c.b == b) & c.scenario.isin(scenarios)]
    missing = [x for x in (a, b) if x not in study.design.controllers]
    if missing:
        return f"not in this design ({', '.join(missing)} not run)"
    if rows.empty:
        return "not run"
    parts = []
    for m, label in (("bb_rms_mm", "bb RMS"), ("score", "h, b score")):
        r = rows[rows.metric == m]
        wins = int((r.verdict == "a better").sum())
        loses = int((r.verdict == "b better").sum())
        spread = ", ".join(f"{s} {d:+.3g} +- {se:.2g}" for s, d, se in
                           zip(r.scenario, r["diff"], r.se))
        parts.append(f"{label}: {a} better in {wins}, worse in {loses}, no difference "
                     f"(Holm p >= 0.05) in {len(r) - wins - loses} of {len(r)} scenarios "
                     f"(mean {a} - {b}, +- its standard error: {spread})")
    return "; ".join(parts)


def _wins(win: pd.DataFrame, metric: str, label: str) -> str:
    """One metric's winners by controller: ``"bb RMS, least mean in 6 cells: open-loop
    in 5 (none wins, gas-step tie, ...); pi in 1 (...)"``."""
    from gtawid.control.study import OUT_OF_REACH

    r = win[(win.metric == metric) & (win.best != OUT_OF_REACH)]
    if r.empty:
        return f"{label}: no cell"
    parts = [f"{c} in {len(g)} (" + ", ".join(
        f"{s} {'wins' if v == 'wins' else 'tie'}" for s, v in zip(g.scenario, g.verdict))
        + ")" for c, g in r.groupby("best", sort=False)]
    return f"{label}, least mean in {len(r)} cells: " + "; ".join(parts)


def _saturated(summ: pd.DataFrame, inside, limit: float) -> str:
    """The verdict's line on the scored rows whose own share at a bound exceeds the
    limit, grouped by cell."""
    scored = summ[summ.scenario.isin(inside)]
    sat = scored[scored.saturated]
    if sat.empty:
        return f"none of the {len(scored)} scored rows"
    cells = [f"{s} (" + ", ".join(f"{c} {100 * v:.3g} %" for c, v in
                                  zip(g.controller, g.at_bound)) + ")"
             for s, g in sat.groupby("scenario", sort=False)]
    return (f"{len(sat)} of the {len(scored)} scored rows (cell, controller), in "
            f"{len(cells)} of {len(inside)} cells: " + "; ".join(cells))


def penetration_markdown(study, command: str = "", figures: str | None = None) -> str:
    """The Markdown report of a :class:`~gtawid.studies.penetration.PenetrationStudy`.

    ``figures`` is the folder of the figures of bb along the seam as the report's links
    name it (relative to the report's folder); None: no figures were written, and the
    report says so."""
    d, mdl = study.design, study.model
    reach = study.reach.set_index("scenario")
    cells = list(dict.fromkeys(study.runs.scenario))          # scenarios, then blends
    inside = [s for s in cells if bool(reach.within_reach.get(s, False))]
    changing = [s for s in inside if s != "none"]
    summ = study.summary()
    summ["reach"] = summ.scenario.map(lambda s: "in reach" if s in inside else "OUT OF REACH")
    sat = study.saturation().set_index(["scenario", "controller"]).saturated
    summ["saturated"] = [bool(sat[k]) for k in zip(summ.scenario, summ.controller)]
    win = study.winners()
    win["saturated"] = [bool(sat.get((s_, c), False)) for s_, c in zip(win.scenario, win.best)]
    lines = [
        "# Holding full penetration: the back-side width bb in the loop",
        "",
        f"Made by `{command or 'make reproduce'}` (the design: experiments/penetration.toml "
        f"unless --design names another; manual: docs/penetration.md). Plant "
        f"`{d.plant}`, a priori model: {study.models}. "
        f"bb target {d.bb_target_mm:g} mm ({d.target:.4g} pixel_x); evaluation replicates "
        f"0..{d.seeds - 1} of seed {d.seed}, training replicates {d.first_replicate}.."
        f"{d.first_replicate + d.replicates - 1} (never evaluated).",
        "",
        "## Verdict",
        "",
        f"- Claim 1, adaptive beats fixed when the process changes (Figs. 13-19), on the "
        f"scenarios in reach with a disturbance ({', '.join(changing) or 'none'}): "
        + _claim(study, "adaptive-decoupling", "fixed", changing) + ".",
        f"- Claim 2, the real-time model beats full-parameter RLS in closed loop (Figs. "
        f"10-11), on every scenario in reach ({', '.join(inside) or 'none'}): "
        + _claim(study, "adaptive-decoupling", "full-rls", inside) + ".",
        "- Beyond the paper, the back-width objective against fixed setpoints "
        "(adaptive-decoupling): "
        + ("not in this design (`make penetration-full` runs it, and pi)"
           if not any(c.startswith("back-width") for c in d.controllers) else
           "model only: " + _claim(study, "back-width", "adaptive-decoupling", inside)
           + f"; with bb measured every {d.measure_every} samples: "
           + _claim(study, "back-width-measured", "adaptive-decoupling", inside)) + ".",
        "- The paper's controller against the open loop with the a priori inputs: "
        + _claim(study, "adaptive-decoupling", "open-loop", inside) + ".",
        f"- Out of reach (every closed-loop controller more than {100 * d.reach:g} % of the "
        f"closed-loop samples at an input bound; reported, not scored as control): "
        f"{', '.join(s for s in cells if s not in inside) or 'none'}.",
        f"- Saturated (a controller's own share of closed-loop samples at an input bound "
        f"above {100 * d.reach:g} % in a cell within reach: scored, as the reach rule "
        f"asks for one controller within the bounds only, but its numbers measure the "
        f"bound as much as the control; column `saturated`): "
        + _saturated(summ, inside, d.reach) + ".",
        "- Which controller wins where (the least mean over the evaluation replicates, "
        "the open loop a candidate; section below): "
        + _wins(win, "bb_rms_mm", "bb RMS") + "; " + _wins(win, "score", "h, b score")
        + f". The winner is saturated in {int(win.saturated.sum())} of {len(win)} rows.",
        "",
        "A negative difference is a lower error for the first controller. With few "
        "replicates Holm's correction over every cell leaves little significant: "
        "`make penetration-full` runs more.",
        "",
        f"Cells: the scenarios on the {d.plant} plant, then the blended MA plants "
        f"(`blend:A>B@T1-T2`: Table 2's experiment A model blended into B's between T1 "
        f"and T2 s, scenario none; no bb there, so the h-b score only): "
        f"{', '.join(d.blend_plants) or 'none'}.",
        "",
        "## The bb model",
        "",
        f"Fitted by OLS on physics welds of conditions {', '.join(d.conditions)} with the "
        f"designed excitation of seed {d.train_seed} (samples with bb > 0; h and b as a "
        f"causal moving average of {d.smooth} samples); held out: the same conditions, "
        f"seed {d.heldout_seed}.",
        "",
        "```",
        mdl.summary(),
        "```",
        "",
        f"Held-out RMS error {mdl.heldout_rms:.3g} pixel_x = "
        f"{mdl.heldout_rms * d.pixel_x:.3g} mm ({mdl.heldout_nobs} samples); training "
        f"residual s = {mdl.sigma * d.pixel_x:.3g} mm. Setpoints for bb = {d.bb_target_mm:g} "
        f"mm on the a priori model's steady state at its operating arc length: "
        f"h* = {study.setpoint[0]:.4g} pixel_y, b* = {study.setpoint[1]:.4g} pixel_x, "
        f"at a current of {study.current:.4g} A "
        f"({'within' if study.reachable else 'OUTSIDE'} the permitted range).",
        "",
        "## bb per scenario and controller",
        "",
        f"Means over the evaluation replicates, bb scored from t = {d.score_from:g} s "
        f"(the weld's start transient, the same for every controller, left out): "
        "`bb_rms_mm` RMS of bb - target (mm, "
        "`bb_rms_sd` its sd over replicates), `bb_within` share of the seam within "
        f"+-{100 * d.band:g} % of the target, `bb_full` share with full penetration (bb > 0), "
        "`rms_h`, `rms_b` (pixel) against h*, b*, `score` their mean in sigmas, `at_bound` "
        "share of closed-loop samples at an input bound, `saturated` that share above "
        f"{100 * d.reach:g} % (the controller's own, whatever the cell's reach).",
        "",
        render(summ, "md", digits=3),
        "",
        "## Which controller wins where",
        "",
        "Per cell and metric (lower is better): `best` the controller of least mean over "
        "the evaluation replicates among every one run in the cell, the open loop a "
        "candidate like the closed loops (where it is best, `runner_up` is the best closed "
        "loop); `open_loop` the open loop's mean beside it. `diff` = best - runner-up "
        "paired on the common-noise replicates, `se` its standard error, `p` the paired "
        "t-test's, `p_holm` Holm's adjustment over every row of this table (its own "
        "family, not the paired comparisons'); `verdict` \"wins\" at Holm p < 0.05, else "
        "a tie with the runner-up. `saturated`: the best's own share at an input bound "
        f"above {100 * d.reach:g} %. A cell out of reach names no best.",
        "",
        render(win, "md", digits=3),
        "",
        "## Fair tuning",
        "",
        "One procedure for every controller: each point of the grid of its own settings "
        f"runs on the training replicates of {', '.join(d.tuning_scenarios)}; the point of "
        "least mean bb RMS is chosen (`chosen`). `move_scale` multiplies the GPC move "
        "weights lambda (and divides the PI gains); `offset_memory` is the same offset "
        "smoothing for all: fixed's T-filter c and the estimators' forgetting factor; "
        "`outer_gain` the back-width loop's integral gain. The open loop has no setting.",
        "",
        render(study.tuning, "md", digits=4),
        "",
        "## Reach",
        "",
        render(study.reach, "md", digits=3),
        "",
        "## Paired comparisons",
        "",
        "Per scenario and metric: mean of a - b over common-noise replicates, its standard "
        "error, paired t-test p and Holm's adjusted p over every row "
        "(statsmodels.stats.multitest).",
        "",
        render(study.comparisons.drop(columns=["comparison"]), "md", digits=3),
        "",
        "## Figures",
        "",
        *([f"- `{figures}/bb_{s}.png`: bb along the seam, replicate 0, every controller"
           for s in d.scenarios] if figures is not None else
          ["None written (`gtawid penetration --plot DIR` writes them)."]),
        "",
    ]
    return "\n".join(lines)


def plot_back_width(study, directory: str | os.PathLike, force: bool = False) -> list[Path]:
    """One figure per scenario: bb (mm) along the seam for every controller (replicate 0),
    the target and its band; the scenario's events marked."""
    from gtawid.report.control_plots import figure, save_figure

    d = study.design
    out = []
    Path(directory).mkdir(parents=True, exist_ok=True)
    for s in d.scenarios:
        fig, ax = figure(1, 1, (7.0, 3.2))
        ax = ax[0, 0]
        rows = study.runs[(study.runs.scenario == s) & (study.runs.replicate == 0)
                          & (study.runs.plant == d.plant)]
        for _, r in rows.iterrows():
            ser = r["series"]
            ax.plot(ser["t"], np.asarray(ser["bb"]) * d.pixel_x, lw=1.0, label=r.controller,
                    ls="--" if r.controller == "open-loop" else "-")
        ax.axhline(d.bb_target_mm, color="k", lw=0.8)
        ax.axhspan(d.bb_target_mm * (1 - d.band), d.bb_target_mm * (1 + d.band),
                   color="0.85", zorder=0)
        if len(rows):
            for ev in rows.iloc[0]["series"]["events"]:
                ax.axvline(ev, color="0.5", lw=0.8, ls=":")
        ax.set_xlabel("t (s)")
        ax.set_ylabel("bb (mm)")
        ax.set_title(f"{s}: back-side width (target {d.bb_target_mm:g} mm +- "
                     f"{100 * d.band:g} %)", fontsize=9)
        ax.legend(fontsize=6, ncol=4, loc="lower right")
        out.append(save_figure(fig, Path(directory) / f"bb_{s}.png", force))
    return out


