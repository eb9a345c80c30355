"""The population report of a batch (``gtawid batch-report``): distributions and outliers.

The individual models of a batch results file (or a ``models.json``) are read one at a
time into one row per weld, output and input: delay d and order M (samples), static gain
phi (output unit per input unit; the paper's pixel/A, pixel/mm), sigma (output unit) and
the Ljung-Box p-value of the residuals. The units are those of the file's process (the
paper's when it records none and has the paper's channels; unknown, and left out, else). The
report gives their distributions (quantiles, and the delays and orders by count) and the
welds that stand out, each with its reason:

- a static gain or sigma outside the population's robust range ``[Q1 - k IQR, Q3 + k IQR]``
  (``k = fence``, default 3: Tukey's "far out"; a normal population puts about 2 in a
  million outside it);
- a delay or order outside the same range widened to at least ``STRUCTURE_SLACK``
  samples beyond the quartiles (delays and orders are integers, often with an IQR of 0);
- residuals that fail the whiteness test: Ljung-Box p below ``alpha / welds``
  (Bonferroni over the population, so that a good batch of 10,000 flags none by chance);
- the welds whose identification failed, with the reason the batch recorded.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from gtawid import defaults
from gtawid.analysis.gains import gain_unit
from gtawid.core.model import GENERAL, MAModel
from gtawid.core.process import Process
from gtawid.core.validate import check_real
from gtawid.errors import GtawidError
from gtawid.io.files import atomic_output, check_writable
from gtawid.io.process import is_default_process
from gtawid.report.tables import render

STRUCTURE_SLACK = 2
"""Samples beyond the quartiles a delay or order may lie before it stands out."""
MAX_FENCE = 1000.0
"""Largest ``--fence`` k: wider ranges flag nothing more, and an unbounded k makes the
range's ends overflow to infinity, which JSON cannot hold."""
PAPER_UNITS = ("static gains in pixel per A (current) and per mm (arc_length), sigma in "
               "pixel")
"""How the report states the units of the paper's process (as before processes)."""


def population_frame(models: Iterable[tuple[str, MAModel, Mapping[str, float]]]
                     ) -> pd.DataFrame:
    """One row per individual model, output and input of ``(name, model, Ljung-Box
    p-value per output)`` triples (:func:`gtawid.io.models.iter_models`: a batch file
    read and validated one model at a time; ``general`` is left out).

    Columns: weld, output, input, delay, order, static_gain (``B(1) / A(1)``: the sum of
    the coefficients of a moving average; NaN for an ARX output with a pole at 1),
    sigma, n_samples, lb_pvalue.
    """
    rows = []
    for name, model, lb in models:
        if name == GENERAL:
            continue
        for out, o in model.outputs.items():
            for inp, ch in o.channels.items():
                rows.append({"weld": name, "output": out, "input": inp,
                             "delay": ch.delay, "order": ch.order,
                             "static_gain": math.nan if o.integrates() else o.gain(inp),
                             "sigma": o.sigma, "n_samples": o.n_samples,
                             "lb_pvalue": lb.get(out, np.nan)})
    cols = ["weld", "output", "input", "delay", "order", "static_gain", "sigma",
            "n_samples", "lb_pvalue"]
    return pd.DataFrame(rows, columns=cols)


def robust_range(values: pd.Series, fence: float, slack: float = 0.0) -> tuple[float, float]:
    """``[Q1 - w, Q3 + w]`` with ``w = max(fence * IQR, slack)``.

    Examples
    --------
    >>> robust_range(pd.Series([1.0, 2.0, 3.0, 4.0, 5.0]), 1.5)
    (-1.0, 7.0)
    """
    q1, q3 = float(values.quantile(0.25)), float(values.quantile(0.75))
    w = max(fence * (q3 - q1), slack)
    return q1 - w, q3 + w


@dataclass(frozen=True, eq=False)
class BatchReport:
    """Distributions and outliers of a batch (module docstring).

    Attributes
    ----------
    source : str
        The results file.
    frame : DataFrame
        :func:`population_frame`.
    failed : dict of str to str
        Welds that failed and why.
    outliers : DataFrame
        weld, output, input (or ``-``), quantity, value, reason.
    fence, alpha : float
        The robust-range factor and the whiteness test level.
    process : Process or None
        The process of the file (None: unknown); its ``units`` label the report.
    """

    source: str
    frame: pd.DataFrame
    failed: dict[str, str]
    outliers: pd.DataFrame
    fence: float
    alpha: float
    process: Process | None = None

    @property
    def units(self) -> Mapping[str, str]:
        """The unit of every channel (empty when the process is unknown)."""
        return _units(self.process)

    def units_text(self) -> str:
        """The units of the static gains and sigma, in words."""
        if is_default_process(self.process):
            return PAPER_UNITS
        if self.process is None:
            return ("static gains in output unit per input unit, sigma in output units "
                    "(the file records no process: units unknown)")
        p = self.process
        outs = ", ".join(f"{v.name} {v.unit}" for v in p.outputs)
        ins = ", ".join(f"{v.name} {v.unit}" for v in p.inputs)
        return (f"static gains in output unit per input unit ({outs}; per {ins}), sigma "
                f"in output units (process {p.describe()})")

    @property
    def n_welds(self) -> int:
        return int(self.frame["weld"].nunique())

    def distribution(self) -> pd.DataFrame:
        """Quantiles of delay, order and static gain per output and input, and sigma per
        output."""
        rows = []
        def add(out, inp, q, s):
            lo, hi = robust_range(s, self.fence, STRUCTURE_SLACK if q in ("delay", "order")
                                  else 0.0)
            rows.append({"output": out, "input": inp, "quantity": q, "n": int(s.size),
                         "min": s.min(), "q1": s.quantile(0.25), "median": s.median(),
                         "q3": s.quantile(0.75), "max": s.max(), "low": lo, "high": hi})
        for (out, inp), g in self.frame.groupby(["output", "input"], sort=False):
            for q in ("delay", "order", "static_gain"):
                add(out, inp, q, g[q])
        for out, g in self.frame.drop_duplicates(["weld", "output"]).groupby("output",
                                                                           sort=False):
            add(out, "-", "sigma", g["sigma"].astype(float))
        return pd.DataFrame(rows)

    def structure_counts(self) -> pd.DataFrame:
        """How many welds have each (delay, order) per output and input, most common first."""
        c = (self.frame.groupby(["output", "input", "delay", "order"], sort=False).size()
             .rename("welds").reset_index())
        return c.sort_values(["output", "input", "welds"], ascending=[True, True, False],
                             kind="stable").groupby(["output", "input"], sort=False).head(5)

    def to_dict(self) -> dict:
        clean = lambda df: df.astype(object).where(df.notna(), None).to_dict(orient="records")
        return {"source": self.source, "welds": self.n_welds, "failed": self.failed,
                "fence": self.fence, "alpha": self.alpha,
                "distribution": clean(self.distribution()),
                "structures": clean(self.structure_counts()),
                "outliers": clean(self.outliers)}

    def markdown(self) -> str:
        s = [f"# Batch report: {self.source}", "",
             f"{self.n_welds} welds identified, {len(self.failed)} failed. Units: delay and "
             f"order in samples, {self.units_text()}.", "",
             "## Distributions", "",
             f"Robust range [low, high] = [Q1 - {self.fence:g} IQR, Q3 + {self.fence:g} IQR] "
             f"(delays and orders: at least {STRUCTURE_SLACK} samples beyond the quartiles).",
             "", render(self.distribution(), "md"), "",
             "## Most common structures", "", render(self.structure_counts(), "md"), "",
             "## Welds that stand out", "",
             f"Outside the robust range, or residuals not white (Ljung-Box p < "
             f"{self.alpha:g} / {self.n_welds} welds).", ""]
        s += [render(self.outliers, "md") if len(self.outliers) else "None.", ""]
        if self.failed:
            s += ["## Welds that failed", "",
                  render(pd.DataFrame({"weld": list(self.failed),
                                       "reason": list(self.failed.values())}), "md"), ""]
        return "\n".join(s)

    def write_figures(self, directory: str | os.PathLike, force: bool = False) -> list[Path]:
        """Histograms ``delays.png``, ``orders.png``, ``static_gains.png`` (one panel per
        output and input) and ``sigma.png`` (one per output) into ``directory``."""
        from matplotlib.figure import Figure

        d = Path(directory)
        if d.exists() and not d.is_dir():
            raise GtawidError(f"--plot {d}: is a file, expected a directory")
        names = {"delay": "delays.png", "order": "orders.png",
                 "static_gain": "static_gains.png", "sigma": "sigma.png"}
        for f in names.values():
            check_writable(d / f, force)
        outs = list(dict.fromkeys(self.frame["output"]))
        ins = list(dict.fromkeys(self.frame["input"]))
        paths = []
        for q, fname in names.items():
            cols = ["-"] if q == "sigma" else ins
            fig = Figure(figsize=(4 * len(cols), 3 * len(outs)), layout="constrained")
            axes = np.atleast_2d(fig.subplots(len(outs), len(cols), squeeze=False))
            for i, out in enumerate(outs):
                for j, inp in enumerate(cols):
                    g = self.frame[self.frame["output"] == out]
                    g = g.drop_duplicates("weld") if q == "sigma" else g[g["input"] == inp]
                    v = g[q].astype(float).to_numpy()
                    bins = (np.arange(v.min(), v.max() + 2) - 0.5 if q in ("delay", "order")
                            else min(50, max(5, int(np.sqrt(v.size)))))
                    axes[i, j].hist(v, bins=bins, color="tab:blue")
                    unit = (self.units.get(out, "") if q == "sigma" else
                            _gain_unit(self.units, out, inp) if q == "static_gain"
                            else "samples")
                    axes[i, j].set_title(f"{out}" + ("" if q == "sigma" else f", {inp}"))
                    axes[i, j].set_xlabel(f"{q} ({unit})")
                    axes[i, j].set_ylabel("welds")
            with atomic_output(d / fname, force, mode=None) as tmp:
                fig.savefig(tmp, format="png", dpi=90)
            paths.append(d / fname)
        return paths


def _gain_unit(units: Mapping[str, str], output: str, input: str) -> str:
    """The unit of a static gain (:func:`gtawid.analysis.gains.gain_unit`)."""
    return gain_unit(units.get(output, ""), units.get(input, ""))


def _outliers(frame: pd.DataFrame, fence: float, alpha: float,
              units: Mapping[str, str]) -> pd.DataFrame:
    rows = []
    n_welds = max(1, frame["weld"].nunique())
    for (out, inp), g in frame.groupby(["output", "input"], sort=False):
        for q, slack, unit in (("static_gain", 0.0, _gain_unit(units, out, inp)),
                               ("delay", STRUCTURE_SLACK, "samples"),
                               ("order", STRUCTURE_SLACK, "samples")):
            lo, hi = robust_range(g[q], fence, slack)
            for _, r in g[(g[q] < lo) | (g[q] > hi)].iterrows():
                what = "structure unlike the rest: " if q != "static_gain" else ""
                rows.append({"weld": r["weld"], "output": out, "input": inp, "quantity": q,
                             "value": r[q],
                             "reason": f"{what}{q} {r[q]:.4g} {unit} outside the "
                                       f"population's range [{lo:.4g}, {hi:.4g}] (median "
                                       f"{g[q].median():.4g})"})
    per_output = frame.drop_duplicates(["weld", "output"])
    for out, g in per_output.groupby("output", sort=False):
        lo, hi = robust_range(g["sigma"].astype(float), fence)
        for _, r in g[g["sigma"].astype(float) > hi].iterrows():
            rows.append({"weld": r["weld"], "output": out, "input": "-", "quantity": "sigma",
                         "value": r["sigma"],
                         "reason": f"sigma {r['sigma']:.4g} {units.get(out, '')} above the "
                                   f"population's range (high {hi:.4g}, median "
                                   f"{g['sigma'].median():.4g})"})
        bad = g[g["lb_pvalue"] < alpha / n_welds]
        for _, r in bad.iterrows():
            rows.append({"weld": r["weld"], "output": out, "input": "-",
                         "quantity": "lb_pvalue", "value": r["lb_pvalue"],
                         "reason": f"residuals not white: Ljung-Box p {r['lb_pvalue']:.2g} < "
                                   f"{alpha:g}/{n_welds}"})
    cols = ["weld", "output", "input", "quantity", "value", "reason"]
    out = pd.DataFrame(rows, columns=cols)
    order = {w: i for i, w in enumerate(dict.fromkeys(frame["weld"]))}
    return out.sort_values("weld", key=lambda s: s.map(order), kind="stable").reset_index(
        drop=True)


def check_report_options(fence: float, alpha: float) -> float:
    """``fence`` checked (0 < k <= :data:`MAX_FENCE`, finite) and ``alpha`` (0 < alpha < 1).

    Raises
    ------
    GtawidError
        Bad ``fence`` or ``alpha``.
    """
    fence = check_real(fence, "fence", 0, MAX_FENCE, low_open=True)
    if not 0 < alpha < 1:
        raise GtawidError(f"alpha must be in (0, 1), got {alpha}")
    return fence


def batch_report(source: str, frame: pd.DataFrame, failed: Mapping[str, str],
                 process: Process | None, *, fence: float = defaults.BATCH_FENCE,
                 alpha: float = defaults.BATCH_ALPHA) -> BatchReport:
    """The population report of the models of a batch results file or a ``models.json``
    (:func:`gtawid.workflows.batch_report` reads the file).

    Parameters
    ----------
    source : str
        The file's name, for the report and the messages.
    frame : pandas.DataFrame
        :func:`population_frame` of the file's models.
    failed : mapping of str to str
        ``{weld: reason}`` of the welds that failed (a models.json has none).
    process : Process or None
        The models' process (None: unknown, :attr:`gtawid.io.models.ModelsFile.process`).
    fence : float
        Robust range factor k, 0 < k <= :data:`MAX_FENCE` (a finite number: the range's
        ends are reported, in JSON too).
    alpha : float
        Whiteness test level over the population, 0 < alpha < 1 (Bonferroni).

    Raises
    ------
    GtawidError
        Bad ``fence`` or ``alpha``, or no individual model in the file.
    """
    fence = check_report_options(fence, alpha)
    if frame.empty:
        why = (f" (all {len(failed)} welds failed; the first, {next(iter(failed))}: "
               f"{next(iter(failed.values()))})" if failed else "")
        raise GtawidError(f"{source}: holds no individual model to report on{why}")
    return BatchReport(source, frame, dict(failed),
                       _outliers(frame, fence, alpha, _units(process)), fence, alpha, process)


def _units(process: Process | None) -> Mapping[str, str]:
    """The unit of every channel of ``process``; none of an unknown one (None: the file
    records no process and its channels are not the paper's)."""
    return {} if process is None else process.units
