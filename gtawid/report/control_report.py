"""``results/control.md``: the closed-loop comparison of ``gtawid control --all`` as text."""

from __future__ import annotations

import pandas as pd

from gtawid.control.study import SCORE, ControlTable
from gtawid.report.tables import render

PAPER_TABLE_COLUMNS = ("plant", "scenario", "controller", "score", "rms_h", "rms_b",
                       "iae_h", "iae_b", "t10_h", "t10_b", "tv_current", "tv_arc_length",
                       "at_constraint")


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
    out = ["# Closed-loop control (Section 8): every controller on every plant and scenario",
           "",
           f"Written by `{command or 'gtawid control --all'}`. Plants and the a priori "
           f"(general) model: {table.models}. {table.seeds} noise replicates per cell "
           f"(seed {table.seed}; every controller meets the same noise). 200 samples "
           f"(100 s); open loop with the a priori inputs (120 A, 3 mm) until the first "
           f"measurement at 10.5 s, then closed loop. Metrics from the loop closing to the "
           f"end, on the noise-free outputs of the MA plants (the measured ones for the "
           f"physics plant).",
           "",
           f"Settings: N1/N2 per output {s.first or 'default (delay + 1)'} / "
           f"{s.horizon or 'default (longest lag + 5)'}, Nu = {s.control_horizon}, "
           f"lambda (current, arc length) = {s.input_weight}, alpha = {s.alpha}, "
           f"constraints {s.constraint} (105-135 A, 1-5 mm; rate {s.rate}), decoupling "
           f"{s.iterations} sweep(s) with loop cost '{s.loop_cost}', estimator "
           f"{s.estimator} (forgetting {s.forgetting}).",
           "",
           f"**score** = mean of rms_h / sigma_h and rms_b / sigma_b (a priori sigma); lower "
           f"is better. rms in pixel, iae in pixel s, t10 = time (s) from loop closing until "
           f"the 5-sample moving average of the error is within 10 % of the setpoint, tv = "
           f"total variation of the input (A, mm), at_constraint = samples at a bound.",
           "",
           "## Score per plant and scenario (mean over replicates)",
           "",
           render(score_pivot(table), "md"),
           "## Best controller per plant and scenario",
           "",
           "margin_pct: the runner-up's mean score above the best's, in %; t: paired t "
           "statistic of the per-replicate score differences (|t| > 2.3: the order holds "
           "beyond the noise at about 5 % for 10 replicates).",
           "",
           render(table.best(), "md"),
           "## Metrics per scenario and controller (mean over plants and replicates)",
           "",
           render(frame.groupby(["scenario", "controller"], sort=False)
                  [[c for c in PAPER_TABLE_COLUMNS[3:] if c in frame]].mean().reset_index(),
                  "md")]
    wins = table.best()["best"].value_counts()
    out += ["## Wins", "", ", ".join(f"{k}: {v}" for k, v in wins.items()) + " (cells won "
            f"of {len(table.best())})", ""]
    if figures:
        out += ["## Figures", ""] + [f"- `{f}`" for f in figures] + [""]
    return "\n".join(out)
