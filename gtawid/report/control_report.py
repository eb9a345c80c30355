"""``results/control.md``: the closed-loop comparison of ``gtawid control --all`` as text."""

from __future__ import annotations

import numpy as np
import pandas as pd

from gtawid.control.study import OPEN_LOOP, OUT_OF_REACH, SCORE, ControlTable
from gtawid.core.process import Process
from gtawid.io.process import is_default_process, paper_process
from gtawid.report.tables import render


def table_columns(process: Process) -> tuple[str, ...]:
    """The columns of the metrics table for ``process``.

    >>> table_columns(paper_process())[3:7]
    ('score', 'rms_h', 'rms_b', 'iae_h')
    """
    sym = [v.symbol for v in process.outputs]
    return (("plant", "scenario", "controller", SCORE)
            + tuple(f"{m}_{s}" for m in ("rms", "iae", "settle") for s in sym)
            + tuple(f"tv_{i}" for i in process.input_names)
            + ("at_constraint", "sweep_fallbacks"))


def _and(parts: list[str]) -> str:
    """``"a, b and c"``."""
    return parts[0] if len(parts) == 1 else ", ".join(parts[:-1]) + " and " + parts[-1]


def score_pivot(table: ControlTable) -> pd.DataFrame:
    """Mean score per plant and scenario (rows) and controller (columns)."""
    frame = table.to_frame()
    pv = frame.pivot_table(index=["plant", "scenario"], columns="controller", values=SCORE,
                           sort=False)
    order = list(dict.fromkeys(frame["controller"]))
    return pv[order].reset_index()


def control_markdown(table: ControlTable, *, command: str = "",
                     figures: tuple[str, ...] = ()) -> str:
    """The Markdown report: how it was run, the score per cell, the best controller per
    cell with its margin, the metrics averaged over the plants per scenario, figures."""
    s = table.settings
    frame = table.to_frame()
    p = table.process
    units = [v.unit for v in p.inputs]
    at_op = ", ".join(f"{p.operating_point[i]:g} {u}" for i, u in zip(p.input_names, units))
    ranges = ", ".join(f"{p.permitted_range[i][0]:g}-{p.permitted_range[i][1]:g} {u}"
                       for i, u in zip(p.input_names, units))
    sym = [v.symbol for v in p.outputs]
    where = ("in pixel, iae in pixel s" if is_default_process(p) else
             "in the output's unit (" + ", ".join(f"{v.symbol} {v.unit}" for v in p.outputs)
             + "), iae in that unit x s")
    best = table.best()
    sat = table.saturation()
    marked = sat[sat.saturated]
    flag = sat.set_index(["plant", "scenario", "controller"]).saturated
    pivot = score_pivot(table)
    pivot["saturated"] = [", ".join(marked.controller[(marked.plant == p_) & (marked.scenario
                                                                              == s_)])
                          or "none" for p_, s_ in zip(pivot.plant, pivot.scenario)]
    best["saturated"] = [None if b == OUT_OF_REACH else bool(flag[(p_, s_, b)])
                         for p_, s_, b in zip(best.plant, best.scenario, best["best"])]
    r = table.reach()
    gone = r[~r.within_reach]
    limit = f"{100 * table.reach_limit:g} %"
    out = ["# Closed-loop control (Section 8): every controller on every plant and scenario",
           "",
           f"Written by `{command or 'gtawid control --all'}`. Plants and the a priori "
           f"(general) model: {table.models}. {table.seeds} noise replicates per cell "
           f"(seed {table.seed}; every controller meets the same noise). {table.samples} "
           f"samples ({table.samples * p.period:g} s); open loop with the a priori inputs "
           f"({at_op}) until the first "
           f"measurement at {p.dead_time:g} s, then closed loop. Metrics from the loop "
           f"closing to the "
           f"end, on the noise-free outputs of the MA plants (the measured ones for the "
           f"physics plant)." + (" Row or column open-loop: the a priori inputs held "
                                 "over the whole seam (no controller; the same noise "
                                 "replicates; no candidate for best)."
                                 if (table.runs.controller == OPEN_LOOP).any() else ""),
           "",
           f"Settings: N1/N2 per output {s.first or 'default (delay + 1)'} / "
           f"{s.horizon or 'default (longest lag + 5)'}, Nu = {s.control_horizon}, "
           f"lambda ({', '.join(i.replace('_', ' ') for i in p.input_names)}) = "
           f"{s.input_weight}, alpha = {s.alpha}, "
           f"constraints {s.constraint} ({ranges}; rate {s.rate}), decoupling "
           f"{s.iterations} sweep(s) with loop cost '{s.loop_cost}', estimator "
           f"{s.estimator} (forgetting {s.forgetting}).",
           "",
           f"**score** = mean of {_and([f'rms_{x} / sigma_{x}' for x in sym])} (a priori "
           f"sigma); lower "
           f"is better. rms {where}, settle = time (s) from loop closing until "
           f"the 5-sample moving RMS of the error is within twice its final value (the "
           f"RMS of the last 20 samples) and stays there until the first scenario event "
           f"(its floor: 2 s, the first full window), tv = "
           f"total variation of the input ({', '.join(units)}), at_constraint = samples at "
           f"a bound, sweep_fallbacks = samples at which the decoupled loops' sweeps "
           f"would not converge (spectral radius >= 1) and the full MIMO plan was "
           f"applied.",
           "",
           "## Score per plant and scenario (mean over replicates)",
           "",
           f"saturated: the controllers (and the open loop) that sit at an input bound on "
           f"more than {limit} of their own closed-loop samples in that cell; in a cell "
           f"within reach they are scored, and their score measures the bound as much as "
           f"the control.",
           "",
           render(pivot, "md"),
           "## Best controller per plant and scenario",
           "",
           "margin_pct: the runner-up's mean score above the best's, in %; t: paired t "
           "statistic of the per-replicate score differences (|t| > 2.3: the order holds "
           "beyond the noise at about 5 % for 10 replicates).",
           "",
           f"reach: a cell is out of reach when every controller sits at an input bound "
           f"on more than {limit} of the closed-loop samples (the setpoint needs inputs "
           f"beyond the permitted range): it compares saturation, not control, and names "
           f"no best.",
           "",
           "saturated: the best controller's own share at a bound above " + limit + ".",
           "",
           render(best, "md"),
           "Out of reach: " + ("none." if gone.empty else _and(
               [f"{p_} {s_} (least share at a bound {100 * v:.3g} %, {c})"
                for p_, s_, v, c in zip(gone.plant, gone.scenario, gone.least_at_bound,
                                        gone.controller)]) + "."),
           "",
           "## Metrics per scenario and controller (mean over plants and replicates)",
           "",
           render(frame.groupby(["scenario", "controller"], sort=False)
                  [[c for c in table_columns(p)[3:] if c in frame]].mean().reset_index(),
                  "md")]
    scored = best[best["best"] != OUT_OF_REACH]
    wins = scored["best"].value_counts()
    inside = set(zip(scored.plant, scored.scenario))
    cand = sat[np.array([(p_, s_) in inside for p_, s_ in zip(sat.plant, sat.scenario)])
               & (sat.controller != OPEN_LOOP).to_numpy()]
    out += ["## Wins", "", ", ".join(f"{k}: {v}" for k, v in wins.items()) + " (cells won "
            f"of {len(scored)}" + (f" in reach; {len(gone)} out of reach" if len(gone) else "")
            + ")", "",
            f"Saturated (own share at an input bound above {limit}) among the scored "
            f"cells: the best in {int(scored.saturated.sum())} of {len(scored)}; "
            f"{int(cand.saturated.sum())} of the {len(cand)} scored (cell, controller) "
            f"scores" + ("" if not cand.saturated.any() else ": " + _and(
                [f"{c} on {p_} {s_} ({100 * v:.3g} %)" for p_, s_, c, v in
                 zip(*(cand[cand.saturated][k] for k in ("plant", "scenario", "controller",
                                                          "at_bound")))])) + ".", ""]
    if figures:
        out += ["## Figures", ""] + [f"- `{f}`" for f in figures] + [""]
    return "\n".join(out)
