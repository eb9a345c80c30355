"""The recovery benchmark: how often each criterion finds the true structure.

The six Table 2 models are simulated (:mod:`gtawid.sim.ma_plant`, no seam variation, Table 2
noise) over many seeds, each seed with its own excitation of each kind compared (the
default GBN, and the paper's multilevel steps); for every output the whole grid
is scored once (:func:`gtawid.ident.search.rss_table`) and each criterion chooses from the same
table. Reported per criterion: the share of channels whose (delay, order) is recovered
exactly, the share of exact delays, and the static gain error of the chosen structure's
least-squares fit against least squares on the true structure (same data). With
``intervals=True`` the same tables also feed the interval benchmark
(:mod:`gtawid.studies.intervals`): coverage of the gain intervals after BIC's choice.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from gtawid import defaults
from gtawid.errors import GtawidError
from gtawid.sim.excitation import ExcitationSpec, design_excitation
from gtawid.ident.fit import fit_lagged
from gtawid.io.paper import Paper
from gtawid.sim.ma_plant import simulate_experiments
from gtawid.core.regressors import stack
from gtawid.ident.criteria import CRITERIA, choose, ftest_select
from gtawid.ident.search import Grid, n_offsets, rss_table
from gtawid.studies.intervals import IntervalTable, output_records

NAIVE_FTEST = "ftest-naive"
"""A reference rule, not offered by ``gtawid fit``: the F-test procedure adding one lag at a
time at ``alpha`` with no correction (``ftest_select(look_ahead=1, bonferroni=False)``)."""
BENCH_CRITERIA = CRITERIA + (NAIVE_FTEST,)
CSV_TWO_TABLES = ("--format csv prints one table, and with --intervals (the default) the "
                  "recovery benchmark has two: use --format text, md or json, or "
                  "--no-intervals")


@dataclass(frozen=True)
class RecoveryResult:
    """Per-channel outcomes of the recovery benchmark.

    Attributes
    ----------
    records : pandas.DataFrame
        One row per excitation kind, seed, experiment, output, input and criterion:
        ``exact`` (d and M),
        ``delay_exact``, ``gain`` (chosen fit), ``gain_true_ls`` (LS on the true
        structure), ``gain_true`` (the plant's).
    seeds : tuple of int
    grid : Grid
    intervals : IntervalTable or None
        The interval benchmark on the same simulations (``intervals=True``).
    """

    records: pd.DataFrame
    seeds: tuple[int, ...]
    grid: Grid
    intervals: IntervalTable | None = None

    def to_frame(self) -> pd.DataFrame:
        """Per criterion: exact structure %, exact delay %, gain error % (median, mean)."""
        r = self.records.assign(
            gain_err=lambda d: 100 * (d.gain - d.gain_true_ls).abs() / d.gain_true.abs())
        g = r.groupby(["excitation", "criterion"], sort=False)
        keys = list(g.groups)
        return pd.DataFrame({
            "excitation": [k[0] for k in keys], "criterion": [k[1] for k in keys],
            "channels": g.size().to_numpy(),
            "exact_structure_pct": (100 * g.exact.mean()).to_numpy(),
            "exact_delay_pct": (100 * g.delay_exact.mean()).to_numpy(),
            "gain_error_median_pct": g.gain_err.median().to_numpy(),
            "gain_error_mean_pct": g.gain_err.mean().to_numpy()})

    def by_channel(self) -> pd.DataFrame:
        """Exact-structure % per criterion and subsystem channel (output, input)."""
        t = (self.records.groupby(["excitation", "output", "input", "criterion"],
                                  sort=False).exact.mean() * 100).unstack("criterion")
        return t.reset_index()

    def best(self) -> str:
        """The criterion with the highest exact-structure share (ties: more exact delays)
        on the first excitation kind (the default one)."""
        f = self.to_frame()
        f = f[f.excitation == self.records.excitation.iloc[0]]
        f = f.sort_values(["exact_structure_pct", "exact_delay_pct"], ascending=False,
                          kind="stable")
        return str(f.criterion.iloc[0])

    def to_dict(self) -> dict:
        """The printed tables as JSON-ready values: ``seeds``, ``grid``, ``criteria`` (the
        rows of :meth:`to_frame`), ``best`` (:meth:`best`) and ``intervals`` (the rows of
        :meth:`IntervalTable.overall`, None without the interval benchmark) with
        ``interval_level``."""
        rows = lambda df: df.to_dict(orient="records")
        iv = self.intervals
        return {"seeds": list(self.seeds),
                "grid": {"max_delay": self.grid.max_delay, "max_order": self.grid.max_order},
                "criteria": rows(self.to_frame()), "best": self.best(),
                "intervals": None if iv is None else rows(iv.overall()),
                "interval_level": None if iv is None else iv.level}

    def to_markdown(self) -> str:
        from gtawid.report.tables import render

        return ("# Structure recovery benchmark\n\n"
                f"Six Table 2 models simulated with Table 2 noise, {len(self.seeds)} seeds "
                f"(each its own excitation of each kind), grid max_delay "
                f"{self.grid.max_delay}, max_order {self.grid.max_order}; "
                f"{len(self.records) // max(1, self.records.groupby(['excitation', 'criterion']).ngroups)}"
                " channels per excitation and criterion. Gain "
                "error: |phi(chosen) - phi(LS on the true structure)| / |phi(true)|.\n\n" + render(self.to_frame(), "md") +
                "\nExact structure % per channel:\n\n" + render(self.by_channel(), "md") +
                f"\nBest: **{self.best()}**.\n"
                + ("" if self.intervals is None else "\n" + self.intervals.to_markdown()))


def recovery_benchmark(paper: Paper, seeds: Sequence[int] = range(20), *,
                       grid: Grid = Grid(), criteria: Sequence[str] = BENCH_CRITERIA,
                       alpha: float = defaults.FTEST_ALPHA,
                       excitations: Sequence[str] = ("gbn", "multilevel"),
                       intervals: bool = False,
                       methods: Sequence[str] | None = None,
                       experiments: Sequence[str] | None = None) -> RecoveryResult:
    """Run the recovery benchmark (module docstring).

    Parameters
    ----------
    paper : Paper
        Table 2 models, noise levels, excitation limits.
    seeds : sequence of int
        Seeds of the excitation and noise.
    grid : Grid
        The search grid.
    criteria : sequence of str
        Criteria to compare on the same RSS tables (:data:`BENCH_CRITERIA`).
    alpha : float
        F-test level.
    excitations : sequence of str
        Excitation kinds (:data:`gtawid.sim.excitation.KINDS`), each with its default options;
        the first is the one :meth:`RecoveryResult.best` judges on.
    intervals : bool
        Also run the interval benchmark (:mod:`gtawid.studies.intervals`) on BIC's choice;
        its bootstrap draws from ``SeedSequence([seed, excitation, experiment, output])``.
    methods : sequence of str, optional
        Only these interval methods (:data:`gtawid.studies.intervals.METHODS`; default
        all).
    experiments : sequence of str, optional
        Only these Table 1 experiments (default all six, in Table 1 order); an
        experiment's simulation, records and bootstrap draws are the same whichever
        others run (the draws' ``experiment`` is its place in Table 1).
    """
    experiments = None if experiments is None else list(experiments)
    if experiments == []:
        raise GtawidError("experiments must name at least one experiment")
    need = max(m.outputs[o].max_lag for m in paper.individual.values() for o in m.outputs)
    if grid.max_lag < need:
        raise GtawidError(f"the grid (max_delay {grid.max_delay} + max_order "
                          f"{grid.max_order} = {grid.max_lag} lags) cannot hold the Table 2 "
                          f"structures, whose longest lag is {need}; raise max_delay or "
                          "max_order")
    recs, ivs = [], []
    for kind, seed in ((k, s) for k in excitations for s in seeds):
        spec = ExcitationSpec(kind=kind, seed=int(seed), samples=paper.samples,
                              period=paper.period)
        u = design_excitation(spec, paper).inputs
        for exp in simulate_experiments(paper, u, seed=int(seed), experiments=experiments,
                                        seam=False):
            e = list(paper.conditions).index(exp.name)
            truth = exp.true_model
            for o, out in enumerate(exp.output_names):
                data = stack([exp], out, grid.max_lag)
                table = rss_table(data, grid)
                true_s = truth.outputs[out].structure
                true_fit = fit_lagged(data, true_s)
                k0 = n_offsets(data, "joint")
                for crit in criteria:
                    flat, _ = (ftest_select(table, grid, data.n, k0, alpha, look_ahead=1,
                                            bonferroni=False) if crit == NAIVE_FTEST else
                               choose(table, grid, data.n, k0, crit, alpha))
                    s = {i: (flat[2 * c], flat[2 * c + 1]) for c, i in enumerate(data.inputs)}
                    f = fit_lagged(data, s)
                    for i in data.inputs:
                        recs.append({"excitation": kind, "seed": int(seed), "experiment": exp.name, "output": out,
                                     "input": i, "criterion": crit,
                                     "exact": s[i] == true_s[i],
                                     "delay_exact": s[i][0] == true_s[i][0],
                                     "gain": f.model.channels[i].static_gain,
                                     "gain_true_ls": true_fit.model.channels[i].static_gain,
                                     "gain_true": truth.outputs[out].channels[i].static_gain})
                if intervals:
                    rng = np.random.default_rng(np.random.SeedSequence(
                        [int(seed), list(excitations).index(kind), e, o]))
                    ivs += [{"excitation": kind, "seed": int(seed), "experiment": exp.name,
                             **r} for r in output_records(data, table, grid, true_fit,
                                                          truth.outputs[out], rng,
                                                          methods=methods)]
    return RecoveryResult(records=pd.DataFrame(recs), seeds=tuple(int(s) for s in seeds),
                          grid=grid,
                          intervals=IntervalTable(pd.DataFrame(ivs)) if intervals else None)
