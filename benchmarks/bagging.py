"""An exploration for docs/intervals.md: bagged BIC selection of the static gain.

Per excitation (`gtawid excite --kind`, default options), seed and Table 2 plant (the
simulations of `gtawid.studies.recovery.recovery_benchmark`, no seam variation) and
output: BIC's structure over the default grid and its least-squares gain (`delta`), least
squares on the true structure (`ls_true`), and the bagged gain: BIC's search rerun on
`--resamples` residual-bootstrap resamples `y* = X_s b_s + e*` of its own fit (the
residuals centred and scaled by `sqrt(n / df)`), the gain of each resample's choice
averaged. Printed per (excitation, channel): the RMSE of `delta` and of the bagged gain
over that of `ls_true`, and the coverage % of the bagged gain's Wald interval (mean +- z
SD of the resamples) and percentile interval. Not a make target (about 8 ms per search:
some 10 s per seed at 30 resamples).

    python benchmarks/bagging.py --seeds 0:24 --resamples 30
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
import pandas as pd
from scipy.stats import norm

from gtawid.ident.criteria import choose
from gtawid.ident.fit import fit_lagged
from gtawid.ident.search import Grid, n_offsets, rss_table
from gtawid.io.paper import load_paper
from gtawid.studies.intervals import simulated_outputs

EXCITATIONS = ("multilevel", "gbn", "prbs")


def _bic_fit(data, grid: Grid, k0: int):
    flat, _ = choose(rss_table(data, grid), grid, data.n, k0, "bic", 0.05)
    return fit_lagged(data, {i: (flat[2 * c], flat[2 * c + 1])
                             for c, i in enumerate(data.inputs)})


def records(kind: str, seeds, resamples: int, grid: Grid = Grid()) -> pd.DataFrame:
    """One row per (seed, plant, output, input): the true gain, ls_true, delta, the
    bagged gain and its resamples' SD and 2.5 / 97.5 % quantiles."""
    paper = load_paper()
    rows, names = [], list(paper.conditions)        # every Table 1 experiment, in order
    for seed in seeds:
        for exp, out, truth, data in simulated_outputs(paper, kind, seed,
                                                       max_lag=grid.max_lag):
            e, o = names.index(exp.name), exp.output_names.index(out)
            k0 = n_offsets(data, "joint")
            f = _bic_fit(data, grid, k0)
            tf = fit_lagged(data, truth.structure)
            rng = np.random.default_rng([seed, EXCITATIONS.index(kind), e, o])
            res = (f.residuals - f.residuals.mean()) * np.sqrt(len(f.y) / f.df_resid)
            boot = np.array([[_bic_fit(dataclasses.replace(
                data, y=f.fitted + rng.choice(res, size=res.size)), grid, k0)
                .model.channels[i].static_gain for i in data.inputs]
                for _ in range(resamples)])
            for c, i in enumerate(data.inputs):
                g = boot[:, c]
                rows.append({"excitation": kind, "seed": seed, "experiment": exp.name,
                             "channel": f"{out}<-{i}", "true": truth.channels[i].static_gain,
                             "ls_true": tf.model.channels[i].static_gain,
                             "delta": f.model.channels[i].static_gain,
                             "bag": g.mean(), "bag_sd": g.std(ddof=1),
                             "lo": np.quantile(g, 0.025), "hi": np.quantile(g, 0.975)})
    return pd.DataFrame(rows)


def summary(df: pd.DataFrame) -> pd.DataFrame:
    """Per (excitation, channel): n, RMSE ratios to ls_true, coverage %."""
    z = norm.ppf(0.975)

    def one(g):
        rmse = {c: np.sqrt(np.mean((g[c] - g["true"]) ** 2)) for c in
                ("ls_true", "delta", "bag")}
        return pd.Series({
            "n": len(g), "delta_rmse_ratio": rmse["delta"] / rmse["ls_true"],
            "bag_rmse_ratio": rmse["bag"] / rmse["ls_true"],
            "bag_wald_coverage": 100 * np.mean(np.abs(g["bag"] - g["true"])
                                               <= z * g["bag_sd"]),
            "bag_percentile_coverage": 100 * np.mean((g["lo"] <= g["true"])
                                                     & (g["true"] <= g["hi"]))})
    return df.groupby(["excitation", "channel"]).apply(one, include_groups=False)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0:24", help="first:last (exclusive)")
    parser.add_argument("--resamples", type=int, default=30)
    parser.add_argument("--kinds", default=",".join(EXCITATIONS))
    args = parser.parse_args(argv)
    first, last = (int(x) for x in args.seeds.split(":"))
    df = pd.concat([records(k, range(first, last), args.resamples)
                    for k in args.kinds.split(",")])
    print(summary(df).round(3).to_string())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
