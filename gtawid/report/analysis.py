"""Markdown of the Section 7 analysis (:class:`gtawid.analysis.dynamics.AnalysisReport`).

:func:`analysis_markdown` renders the sections Inertia, Delays, Nonminimum phase,
Coupling and Why MA with :func:`gtawid.report.tables.render`; the figures are
:func:`gtawid.report.plots.write_analysis_figures`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import pandas as pd

from gtawid.analysis.arx import HORIZONS
from gtawid.report.tables import render

if TYPE_CHECKING:
    from gtawid.analysis.dynamics import AnalysisReport


def analysis_markdown(report: AnalysisReport) -> str:
    """The report as Markdown: Inertia, Delays, Nonminimum phase, Coupling, Why MA."""
    ch = report.to_frame()
    parts = ["# Process analysis", "",
             f"Sampling period T = {report.period:g} s, torch speed v = "
             f"{report.torch_speed:g} mm/s (from the {report.source}).", "",
             "## Inertia", "",
             "Settling time t_p: from a unit input step until the step response enters "
             "and stays within (1 - p) of its final value; 'after delay' subtracts the "
             "dead time d T, which is what the paper's time constants describe.", "",
             render(ch[["model", "output", "input", "order", "t63_s", "t95_s",
                        "t63_after_delay_s", "t95_after_delay_s",
                        "paper_time_constant_s"]], "md"),
             "## Delays", "",
             render(ch[["model", "output", "input", "delay", "delay_s", "delay_mm"]],
                    "md"),
             "Spread of the delay (samples) over the individual models:", "",
             render(report.delays.frame, "md"),
             "## Nonminimum phase", "",
             "Zeros of c_1 + c_2 z^-1 + ... + c_M z^-(M-1); a zero with |z| > 1 makes "
             "the channel nonminimum phase.", "",
             render(_zeros_frame(report), "md"),
             "## Coupling", "", _coupling_md(report),
             "## Why MA", "", _why_ma_md(report)]
    return "\n".join(parts).rstrip() + "\n"


def _zeros_frame(report: AnalysisReport) -> pd.DataFrame:
    return pd.DataFrame([
        {"model": n, "output": o, "input": u, "order": c.order,
         "zeros outside |z|": ", ".join(f"{abs(z):.3g}" for z in c.outside_zeros)
         or "-", "channel NMP": c.nonminimum_phase, "output NMP": oa.nonminimum_phase}
        for n, o, u, c, oa in report.channels()])


def _coupling_md(report: AnalysisReport) -> str:
    rows = [m.coupling.summary_row() for m in report.models.values()
            if m.coupling is not None]
    notes = [f"- {n}: {m.coupling_note}" for n, m in report.models.items()
             if m.coupling is None]
    text = render(pd.DataFrame(rows), "md") if rows else ""
    return text + ("\n".join(notes) + "\n" if notes else "")


def _why_ma_md(report: AnalysisReport) -> str:
    rows = []
    shown = [k for k in (1, 2, 5, 10, 20) if k <= HORIZONS]
    for n, m in report.models.items():
        for o, p in m.predictions.items():
            row: dict[str, Any] = {"model": n, "output": o,
                                   "ARX (na, nb)": f"{p.na}, " + "/".join(
                                       str(v) for v in p.nb.values()),
                                   "params MA/ARX": f"{p.n_params_ma}/{p.n_params_arx}",
                                   "RMS MA": p.rms_ma[0]}
            row.update({f"ARX k={k}": p.rms_arx[k - 1] for k in shown
                        if k <= p.horizons.size})
            rows.append(row)
    if not rows:
        return "Needs the experiments: give STORE (gtawid analyze MODELS STORE).\n"
    return ("RMS k-step-ahead prediction error (output units); the MA model uses only "
            "the known inputs, so its error is the same at every k.\n\n"
            + render(pd.DataFrame(rows), "md"))
