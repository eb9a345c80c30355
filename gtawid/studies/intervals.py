"""The interval benchmark: coverage of the static-gain intervals after structure selection.

Run inside the recovery benchmark (:func:`gtawid.studies.recovery.recovery_benchmark`,
which simulates the six Table 2 models and scores every output's grid once): for every
output :func:`output_records` takes the RSS table and the BIC-selected structure and makes
the 95 % interval of each channel's static gain by every method of :data:`METHODS`:

- ``ls-true``: least squares on the true structure, Student's t interval of the gain
  (:func:`reference`; the reference, exact here: it is not available on real data);
- ``delta``: least squares on the BIC structure, delta (the interval that ignores the
  selection);
- ``bootstrap``: the fixed-structure residual bootstrap of the BIC fit, percentile (it
  ignores the selection too);
- ``window-pad-k``: the BIC windows widened by k lags on each side (:func:`window_pad`);
- ``average``: BIC-weight model averaging with Buckland's SE (:func:`model_average`);
- ``average-aic``, ``average-hq``, ``average-aicc``: the same with Akaike, Hannan-Quinn
  or small-sample (Hurvich-Tsai) Akaike weights;
- ``average-*-mixture``: the same averages with the mixture-quantile interval
  (:func:`gtawid.analysis.intervals.mixture_bounds`);
- ``posterior-tc``: the TC kernel FIR shifted by marginal-likelihood delays, posterior
  interval (:func:`posterior`, the delay search started at BIC's delays).

:func:`coverage_study` runs it alone under every excitation the product designs
(:data:`EXCITATIONS`; ``make intervals``, ``benchmarks/intervals.py``, results/intervals.md);
:func:`reference_study` runs ``ls-true`` alone on the same simulations, without the search,
to measure the reference on many more experiments (``benchmarks/intervals.py --reference``).
:class:`IntervalTable` aggregates per excitation, channel type (output, input) and method:
coverage of the true gain with its Monte-Carlo standard error ``sqrt(c (1 - c) / n)``, the
mean width, the gain RMSE against the true gain and its ratio to that of ``ls-true``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from gtawid import defaults
from gtawid.analysis.intervals import (OutputGains, from_fit, model_average, posterior,
                                       window_pad)
from gtawid.analysis.uncertainty import bootstrap_static_gains
from gtawid.ident.average import AVERAGES as WEIGHTS_OF
from gtawid.core.regressors import LaggedData
from gtawid.core.model import OutputModel
from gtawid.ident.fit import OutputFit, fit_lagged
from gtawid.ident.search import Grid, choose, n_offsets

PADS = (1, 2, 3)
BOOTSTRAP = defaults.INTERVAL_BOOTSTRAP
REFERENCE = "ls-true"
AVERAGES = ("average", "average-aic", "average-hq", "average-aicc")
"""The model averages measured (BIC, Akaike, Hannan-Quinn and small-sample Akaike weights,
:data:`gtawid.ident.average.WEIGHTS`), each with a Wald and (suffix ``-mixture``) a
mixture-quantile interval."""
METHODS = (REFERENCE, "delta", "bootstrap") + tuple(f"window-pad-{k}" for k in PADS) + (
    tuple(m for a in AVERAGES for m in (a, f"{a}-mixture")) + ("posterior-tc",))
GOAL = {"coverage_low": 93.0, "coverage_high": 97.0, "rmse_ratio": 1.2}
"""The goal (docs/intervals.md): 95 % coverage within 93-97 % and gain RMSE within 1.2x of ls-true."""


def output_records(data: LaggedData, table: np.ndarray, grid: Grid, true_fit: OutputFit,
                   truth: OutputModel, rng: np.random.Generator, *,
                   level: float = defaults.GAIN_LEVEL,
                   bootstrap: int = BOOTSTRAP, methods: Sequence[str] | None = None
                   ) -> list[dict]:
    """The interval of every method for every channel of one output (module docstring).

    Parameters
    ----------
    data : LaggedData
        One output's regressors, built for ``grid``.
    table : ndarray
        Its RSS table (:func:`gtawid.ident.search.rss_table`); BIC chooses from it.
    grid : Grid
    true_fit : OutputFit
        Least squares on the true structure (the reference).
    truth : OutputModel
        The plant's model of the output (its static gains are the targets).
    rng : numpy.random.Generator
        Source of the bootstrap's draws.
    methods : sequence of str, optional
        Only these of :data:`METHODS` (and always the reference, ``ls-true``), for a
        smaller study; default all.

    Returns
    -------
    list of dict
        ``{"output", "input", "method", "gain", "low", "high", "gain_true"}`` per channel
        and method.
    """
    flat, _ = choose(table, grid, data.n, n_offsets(data, "joint"), "bic")
    chosen = {i: (flat[2 * c], flat[2 * c + 1]) for c, i in enumerate(data.inputs)}
    chosen_fit = fit_lagged(data, chosen)
    gain_true = true_gains(truth)
    inputs = data.inputs
    want = set(METHODS if methods is None else methods) | {REFERENCE}
    est = [reference(true_fit, inputs, level),
           from_fit(chosen_fit, inputs, "delta", level)]
    est += [_renamed(window_pad(data, chosen, grid, k, level=level), f"window-pad-{k}")
            for k in PADS if f"window-pad-{k}" in want]
    for name in AVERAGES:
        if want & {name, f"{name}-mixture"}:
            g = model_average(data, table, grid, level=level,
                              weights=WEIGHTS_OF[name][0], shape="mixture")
            est += [dataclasses.replace(g, method=name, bounds=None),
                    _renamed(g, f"{name}-mixture")]
    if "posterior-tc" in want:
        est.append(_renamed(posterior(data, grid, "tc", start={i: d for i, (d, _) in
                                                                chosen.items()},
                                      level=level), "posterior-tc"))
    rows = [row for g in est if g.method in want for row in channel_rows(g, gain_true)]
    if "bootstrap" not in want:
        return rows
    reps = bootstrap_static_gains([chosen_fit], inputs, bootstrap, rng)[:, 0]
    lo, hi = np.percentile(reps, [50 * (1 - level), 50 * (1 + level)], axis=0)
    # centred on the BIC fit's gains (delta's), its bounds the resamples' percentiles
    boot = dataclasses.replace(est[1], method="bootstrap", bounds=np.column_stack([lo, hi]))
    return rows + channel_rows(boot, gain_true)


def true_gains(truth: OutputModel) -> dict[str, float]:
    """``{input: static gain}`` of the plant's model of one output (the targets)."""
    return {i: float(c.static_gain) for i, c in truth.channels.items()}


def channel_rows(gains: OutputGains, gain_true: Mapping[str, float], **keys) -> list[dict]:
    """One record per channel of ``gains`` (:attr:`IntervalTable.records`): ``keys``,
    then ``output``, ``input``, ``method``, ``gain``, ``low``, ``high`` (the interval,
    :meth:`OutputGains.conf_int`) and ``gain_true``."""
    ci = gains.conf_int()
    return [{**keys, "output": gains.output, "input": i, "method": gains.method,
             "gain": float(gains.static_gain[c]), "low": float(ci[c, 0]),
             "high": float(ci[c, 1]), "gain_true": float(gain_true[i])}
            for c, i in enumerate(gains.inputs)]


def reference(true_fit: OutputFit, inputs: Sequence[str], level: float = defaults.GAIN_LEVEL
              ) -> OutputGains:
    """The reference ``ls-true``: least squares on the true structure, Student's t interval
    of each static gain on the fit's ``n - p`` degrees of freedom (statsmodels'
    ``t_test(...).conf_int()`` of the sum of the channel's coefficients). The simulated
    plant is that structure with white Gaussian noise, so it covers with probability
    ``level`` exactly (docs/intervals.md, "The reference")."""
    return from_fit(true_fit, inputs, REFERENCE, level, df=true_fit.df_resid)


def _renamed(g: OutputGains, method: str) -> OutputGains:
    return dataclasses.replace(g, method=method)


@dataclass(frozen=True)
class IntervalTable:
    """Per-channel intervals of the benchmark, and their aggregates.

    Attributes
    ----------
    records : pandas.DataFrame
        One row per excitation, seed, experiment, output, input and method: ``gain``,
        ``low``, ``high``, ``gain_true``.
    level : float
    """

    records: pd.DataFrame
    level: float = defaults.GAIN_LEVEL

    def to_frame(self) -> pd.DataFrame:
        """Per excitation, channel type and method: n, coverage % and its MC SE, mean
        width, RMSE and RMSE / RMSE(ls-true)."""
        r = self.records.assign(
            covered=lambda d: (d.low <= d.gain_true) & (d.gain_true <= d.high),
            width=lambda d: d.high - d.low, sq=lambda d: (d.gain - d.gain_true) ** 2)
        keys = ["excitation", "output", "input", "method"]
        g = r.groupby(keys, sort=False)
        out = g.agg(n=("covered", "size"), coverage_pct=("covered", "mean"),
                    width=("width", "mean"), rmse=("sq", "mean")).reset_index()
        c = out.coverage_pct
        out["coverage_se_pct"] = 100 * np.sqrt(c * (1 - c) / out.n)
        out["coverage_pct"] = 100 * c
        out["rmse"] = np.sqrt(out.rmse)
        ref = out[out.method == REFERENCE].set_index(keys[:3]).rmse
        out["rmse_ratio"] = out.rmse / ref.reindex(
            pd.MultiIndex.from_frame(out[keys[:3]])).to_numpy()
        out["goal"] = ((out.coverage_pct >= GOAL["coverage_low"])
                       & (out.coverage_pct <= GOAL["coverage_high"])
                       & (out.rmse_ratio <= GOAL["rmse_ratio"]))
        return out[keys + ["n", "coverage_pct", "coverage_se_pct", "width", "rmse",
                           "rmse_ratio", "goal"]]

    def overall(self) -> pd.DataFrame:
        """Per excitation and method: pooled coverage %, the worst channel type's
        coverage %, mean width, the worst RMSE ratio and the channel types meeting the
        goal."""
        f = self.to_frame()
        g = f.groupby(["excitation", "method"], sort=False)
        rec = self.records.assign(
            covered=lambda d: (d.low <= d.gain_true) & (d.gain_true <= d.high))
        pooled = rec.groupby(["excitation", "method"], sort=False).covered.mean() * 100
        out = g.agg(worst_coverage_pct=("coverage_pct", "min"),
                    max_rmse_ratio=("rmse_ratio", "max"), goal_met=("goal", "sum"),
                    channel_types=("goal", "size")).reset_index()
        out.insert(2, "coverage_pct", pooled.to_numpy())
        return out

    def cells(self) -> pd.DataFrame:
        """Per excitation and method, one column per channel type (``output<-input``):
        ``coverage +- SE (RMSE ratio x)``, the table of docs/intervals.md, and the
        number of channel types meeting :data:`GOAL` (``goal_met``)."""
        f = self.to_frame()
        f = f.assign(channel=f.output + "<-" + f.input, cell=[
            f"{c:.1f} ± {se:.1f} ({r:.2f}x)" for c, se, r in
            zip(f.coverage_pct, f.coverage_se_pct, f.rmse_ratio)])
        keys = ["excitation", "method"]
        t = f.pivot(index=keys, columns="channel", values="cell")
        t = t.reindex(pd.MultiIndex.from_frame(f[keys].drop_duplicates()))
        t["goal_met"] = f.groupby(keys, sort=False).goal.sum().reindex(t.index)
        return t.reset_index().rename_axis(columns=None)

    def to_markdown(self) -> str:
        from gtawid.report.tables import render

        return ("## Gain intervals after structure selection\n\n"
                f"Intervals of each static gain at level {self.level:g}, after BIC chose "
                "the structure (methods: gtawid.studies.intervals). Coverage of the "
                "true gain with its Monte-Carlo standard error; RMSE of the gain against "
                "the true gain and its ratio to least squares on the true structure "
                f"(ls-true). Goal: coverage {GOAL['coverage_low']:g}-"
                f"{GOAL['coverage_high']:g} % with RMSE ratio <= {GOAL['rmse_ratio']:g}."
                "\n\nPer excitation and method (worst: over the four channel types):\n\n"
                + render(self.overall(), "md")
                + "\nPer channel type:\n\n" + render(self.to_frame(), "md"))


EXCITATIONS = ("multilevel", "gbn", "prbs")
"""The excitations the product designs (``gtawid excite --kind``), each with its defaults."""


def coverage_study(paper, seeds: Sequence[int] = range(34), *, grid: Grid = Grid(),
                   excitations: Sequence[str] = EXCITATIONS,
                   methods: Sequence[str] | None = None) -> IntervalTable:
    """The interval benchmark alone: the recovery benchmark's simulations
    (:func:`gtawid.studies.recovery.recovery_benchmark`, BIC's choice) under every
    excitation of :data:`EXCITATIONS`, ``6 len(seeds)`` experiments per (excitation,
    channel type).

    Parameters
    ----------
    paper : gtawid.io.paper.Paper
    seeds : sequence of int
        Seeds of the excitations and noise (34: 204 experiments per cell; ``make
        intervals`` runs 77: 462).
    grid : Grid
    excitations : sequence of str
    methods : sequence of str, optional
        Only these of :data:`METHODS` (and ``ls-true``); default all.
    """
    from gtawid.studies.recovery import recovery_benchmark  # it imports this module

    return recovery_benchmark(paper, seeds, grid=grid, criteria=("bic",),
                              excitations=excitations, intervals=True,
                              methods=methods).intervals


def reference_study(paper, seeds: Sequence[int] = range(400), *,
                    excitations: Sequence[str] = EXCITATIONS,
                    experiments: Sequence[str] | None = None, max_lag: int = Grid().max_lag,
                    level: float = defaults.GAIN_LEVEL) -> IntervalTable:
    """``ls-true`` alone on the simulations of :func:`coverage_study` (no search: about
    0.01 s of CPU per experiment), to measure the reference's coverage on many more
    experiments than the study has (``benchmarks/intervals.py --reference``).

    Each seed designs its excitation of each kind and simulates the plants exactly as the
    recovery benchmark does (``simulate_experiments(paper, u, seed=seed, seam=False)``: the
    Table 2 models with their white Gaussian noise and no change along the seam); each
    output is fitted on the true structure on the common sample of ``max_lag`` lags (the
    grid's) and :func:`reference` makes the interval.

    Parameters
    ----------
    paper : gtawid.io.paper.Paper
    seeds : sequence of int
    excitations : sequence of str
    experiments : sequence of str, optional
        Table 1 names (default all six).
    max_lag : int
        Lags of the common sample (default the default grid's, 40).
    level : float

    Returns
    -------
    IntervalTable
        Records of the method ``ls-true`` only.
    """
    rows = []
    for kind, seed in ((k, int(s)) for k in excitations for s in seeds):
        for exp, out, truth, data in simulated_outputs(paper, kind, seed, max_lag=max_lag,
                                                       experiments=experiments):
            fit = fit_lagged(data, truth.structure)
            rows += channel_rows(reference(fit, data.inputs, level), true_gains(truth),
                                 excitation=kind, seed=seed, experiment=exp.name)
    return IntervalTable(pd.DataFrame(rows), level)


def simulated_outputs(paper, kind: str, seed: int, *, max_lag: int = Grid().max_lag,
                      experiments: Sequence[str] | None = None):
    """Every output of one seed's simulations under one excitation, as the recovery
    benchmark simulates them: the excitation ``kind`` designed with its default options
    and ``seed`` (``gtawid excite --kind KIND --seed SEED``), the Table 2 plants with
    their white Gaussian noise and no change along the seam
    (``simulate_experiments(paper, u, seed=seed, seam=False)``).

    Yields
    ------
    (Experiment, str, OutputModel, LaggedData)
        The experiment, the output's name, the plant's model of it (the truth) and its
        regressors stacked on the common sample of ``max_lag`` lags.
    """
    from gtawid.core.regressors import stack
    from gtawid.sim.excitation import ExcitationSpec, design_excitation
    from gtawid.sim.ma_plant import simulate_experiments

    u = design_excitation(ExcitationSpec(kind=kind, seed=int(seed), samples=paper.samples,
                                         period=paper.period), paper).inputs
    for exp in simulate_experiments(paper, u, seed=int(seed), experiments=experiments,
                                    seam=False):
        for out, truth in exp.true_model.outputs.items():
            yield exp, out, truth, stack([exp], out, max_lag)
