"""An exploration for docs/intervals.md: the ceiling of model averaging with a penalty per channel.

The default interval (`average-aicc`) weighs each structure of the grid by
`exp(-AICc / 2)`: one penalty per coefficient, whatever the channel. This script weighs by
`exp(-(n ln(RSS/n) + sum_c a_c M_c) / 2)`, a penalty `a_c` per tap of input `c` (`M_c` the
channel's order), on every pair of `--penalties` (the same values for each input), and
averages the least-squares gains of the grid's structures with Buckland's standard error
(`gtawid.ident.average.buckland`, the default's arithmetic).

Per (excitation, channel) it prints the coverage % of the 95 % Wald interval and the RMSE
ratio to least squares on the true structure (`ls-true`) of the default (`average-aicc`,
`gtawid.analysis.intervals.model_average`) and of the pair with the lowest ratio there.
That pair is chosen with the truth, cell by cell: no method that weighs by a penalty per
channel (chosen from the data or not) does better on that cell, so the best ratio is the
ceiling of this family. The simulations are `make intervals`' (`--seeds 0:77` is its 462
experiments per cell). The pairs are averaged over the union of the structures holding all
but `TAIL` of the weight of six corner pairs (at most `KEEP` each). Not a make target
(about 35 s of CPU per excitation for 77 seeds).

    python benchmarks/penalties.py --seeds 0:77 --kinds multilevel
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np
import pandas as pd

from gtawid.ident.average import (OutputGains, buckland, criterion_weights, gram_average,
                                  gram_gains, output_gram)
from gtawid.ident.criteria import fit_term
from gtawid.ident.fit import fit_lagged
from gtawid.ident.search import Grid, n_offsets, rss_table
from gtawid.io.paper import load_paper
from gtawid.studies.intervals import (EXCITATIONS, REFERENCE, IntervalTable, channel_rows,
                                      reference, simulated_outputs, true_gains)

PENALTIES = (0.0, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 7.0, 10.0)
"""Penalties per tap swept for each input (2: AIC's; ln 160 = 5.07: BIC's at n = 160)."""
TAIL = 1e-7
EB = "pen-from-data"
"""The rule from the data: ``a_c = ln(1 + snr_c)``, the large-sample penalty per tap of a
normal prior on the channel's taps, ``snr_c = (g_c / M_c)^2 x_c'x_c / s^2`` from BIC's
structure (its gain ``g_c`` spread evenly over its ``M_c`` taps, ``x_c'x_c`` the centred
input's sum of squares, ``s^2 = RSS / n``)."""
KEEP = 5000


def output_rows(data, truth, grid: Grid, penalties, **keys) -> list[dict]:
    """The records (:class:`IntervalTable`) of one output: ``ls-true``, ``average-aicc``,
    one method ``pen-<a_1>-<a_2>`` per pair of penalties and the rule from the data
    (:data:`EB`)."""
    n, k0, inputs = data.n, n_offsets(data, "joint"), data.inputs
    rss = rss_table(data, grid)
    fit = fit_term(rss, n)
    gram = output_gram(data)
    orders = np.arange(1, grid.max_order + 1)
    taps = [orders.reshape([-1 if a == 2 * c + 1 else 1 for a in range(rss.ndim)])
            for c in range(len(inputs))]                 # M_c, broadcast to the table
    lo, hi = min(penalties), max(penalties)
    corners = set(itertools.product((lo, hi), repeat=len(inputs))) | {
        (a,) * len(inputs) for a in (2.0, np.log(n))}
    s = np.unique(np.concatenate([
        criterion_weights(fit + sum(a * m for a, m in zip(c, taps)), TAIL, KEEP)[0]
        for c in corners]), axis=0)                      # (d_1, M_1, d_2, M_2, ...)
    cells = tuple((s - np.tile([0, 1], len(inputs))).T)   # order M -> table index M - 1
    fit_s = fit[cells]
    gains, covs = gram_gains(gram, s, len(inputs), n, k0)
    true = true_gains(truth)
    rows = channel_rows(reference(fit_lagged(data, truth.structure), inputs), true, **keys)
    rows += channel_rows(gram_average(gram, rss, grid, data.output, inputs, n, k0,
                                      weights="aicc", method="average-aicc", fit=fit),
                         true, **keys)

    def average(pair, name):
        c = fit_s + s[:, 1::2] @ np.asarray(pair, dtype=float)
        w = np.exp(-(c - c.min()) / 2)
        g, cov = buckland(gains, covs, w / w.sum())
        return channel_rows(OutputGains(data.output, inputs, name, g, cov), true, **keys)

    for pair in itertools.product(penalties, repeat=len(inputs)):
        rows += average(pair, "pen-" + "-".join(f"{a:g}" for a in pair))
    # from the data: a_c = ln(1 + snr_c), snr_c BIC's fit's per-tap signal-to-noise ratio
    best = int(np.argmin(fit_s + np.log(n) * s[:, 1::2].sum(axis=1)))
    xx = np.diag(gram)[:-1:grid.max_lag][: len(inputs)]          # each input's lag 1
    snr = (gains[best] / s[best, 1::2]) ** 2 * xx / (rss[cells][best] / n)
    return rows + average(tuple(np.log1p(snr)), EB)


def ceiling(table: IntervalTable) -> pd.DataFrame:
    """Per (excitation, channel): ``ls-true``'s coverage, the default's coverage and
    ratio, the penalty pair with the lowest RMSE ratio, its coverage and ratio, and the
    coverage and ratio of the rule from the data (:data:`EB`)."""
    f = table.to_frame()
    keys = ["excitation", "output", "input"]
    pen = f[f.method.str.startswith("pen-") & (f.method != EB)]
    best = pen.loc[pen.groupby(keys, sort=False).rmse_ratio.idxmin()].set_index(keys)
    by = f.set_index(keys + ["method"])
    out = pd.DataFrame({
        "ls_true_coverage": by.xs(REFERENCE, level="method").coverage_pct,
        "aicc_coverage": by.xs("average-aicc", level="method").coverage_pct,
        "aicc_ratio": by.xs("average-aicc", level="method").rmse_ratio,
        "best_pair": best.method, "best_coverage": best.coverage_pct,
        "best_ratio": best.rmse_ratio,
        "data_coverage": by.xs(EB, level="method").coverage_pct,
        "data_ratio": by.xs(EB, level="method").rmse_ratio}).reindex(best.index)
    return out.reset_index()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0:77", help="first:last (exclusive)")
    parser.add_argument("--kinds", default=",".join(EXCITATIONS))
    parser.add_argument("--penalties", default=",".join(f"{a:g}" for a in PENALTIES))
    args = parser.parse_args(argv)
    first, last = (int(x) for x in args.seeds.split(":"))
    penalties = tuple(float(a) for a in args.penalties.split(","))
    paper, grid = load_paper(), Grid()
    rows = [r for kind in args.kinds.split(",") for seed in range(first, last)
            for exp, out, truth, data in simulated_outputs(paper, kind, seed,
                                                           max_lag=grid.max_lag)
            for r in output_rows(data, truth, grid, penalties, excitation=kind,
                                 seed=seed, experiment=exp.name)]
    print(ceiling(IntervalTable(pd.DataFrame(rows))).round(3).to_string(index=False))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
