"""What the physics plant measures: calibration, identification outside the model class, bb.

:func:`physics_study` sets the physics plant (:mod:`gtawid.sim.physics`) beside the paper:

- **steady state** at constant inputs against the calibration targets of a steady
  conduction estimate (b about 6.9 mm at 120 A, full
  penetration lost below about 540 W, the widest top width 2 mm and the pool tail 8 mm
  behind the arc, so b seen about 18 and h about 12 samples after the cause) and Table 2's
  ranges (intercepts, delays, static gains) and Section 2's time constants;
- **identification**: MA models fitted by ``gtawid fit`` on physics-plant welds (delays,
  orders, static gains beside Table 2's), their prediction error on held-out welds (new
  excitation and noise, same conditions), against the noisy and the noise-free truth, and
  the plant's curvature that a linear MA model cannot follow;
- **back-side width from (h, b)**: simple least-squares maps fitted on the training welds
  and tested on the held-out ones;
- **Table 2 check**: every fitted channel's static gain against Table 2's range and the
  general model's sign, every delay against Table 2's range +- 2 samples; repeated on the
  welds of other seeds (:func:`seed_welds`, counted by :func:`seed_check`; the fits are the
  workflow's, ``gtawid physics --seeds``), beside Table 2 against itself (each of its six
  rows against the other five's ranges, :func:`table2_leave_one_out`);
- **disturbances as physics**: for each closed-loop scenario of ``experiments/scenarios.toml``
  with a disturbance, the gains and delays ``gtawid fit`` identifies on an excited weld at
  the condition before the disturbance and on one after it (same excitation and noise),
  beside the noise-free step responses there.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
import dataclasses
from dataclasses import dataclass

import numpy as np
import pandas as pd

from gtawid import INPUTS
from gtawid.core.experiment import Experiment
from gtawid.core.model import ModelSet
from gtawid.errors import GtawidError
from gtawid.ident.diagnostics import kstep_errors
from gtawid.io.paper import Paper
from gtawid.io.physics_params import PhysicsParams, flat_keys
from gtawid.sim.excitation import ExcitationSpec, design_excitation
from gtawid.sim.physics import (OUTPUTS_PHYSICS, PhysicsPlant, arc_state,
                                condition_disturbances, pool_outline, simulate_physics,
                                step_change)

_OP = {"current": 120.0, "arc_length": 3.0}
_STEP = {"current": 10.0, "arc_length": 1.0}
_SYMBOL = {("depression", "current"): "11", ("depression", "arc_length"): "12",
           ("width", "current"): "21", ("width", "arc_length"): "22"}


@dataclass(frozen=True)
class PhysicsStudy:
    """The tables of ``results/physics.md`` (each a frame; :meth:`to_markdown`).

    Attributes
    ----------
    steady : DataFrame
        quantity, unit, plant, target (the note's), paper (Table 2 range / Sec. 2).
    conditions : DataFrame
        Per Table 1 condition at 120 A, 3 mm: the outputs' mean and range (from 30 s on)
        beside Table 2's intercepts of that experiment.
    identified : DataFrame
        Per fitted model, output and input: delay, order, static gain, b0, sigma, beside
        Table 2's (experiments 1-6; ``-`` for back_width and the general model).
    prediction : DataFrame
        Per model and output: RMS prediction error on the held-out welds against the
        measured (noisy) and the noise-free outputs, the noise sigma, the training sigma.
    curvature : DataFrame
        Steady states over the current range: the plant against the general model.
    soft_sensor : DataFrame
        Maps bb = f(h, b): RMS error on the held-out welds (pixel_x and mm).
    table2_check : DataFrame
        Per fitted model (1-6, general) and channel of h, b: the static gain, Table 2's
        range and the general model's sign, the delay and Table 2's range, pass/fail.
    disturbances : DataFrame
        Per scenario and channel: the gain, delay and order fitted before and after the
        disturbance, the relative change of the gain, and the noise-free step gains.
    seed : int
        The store's seed (of its welds' excitation and noise).
    seeds : SeedsCheck or None
        The Table 2 check on the store's seed and the next ones (``gtawid physics
        --seeds K``, K > 1), beside Table 2 against itself; None: the store's seed alone.
    """

    steady: pd.DataFrame
    conditions: pd.DataFrame
    identified: pd.DataFrame
    prediction: pd.DataFrame
    curvature: pd.DataFrame
    soft_sensor: pd.DataFrame
    table2_check: pd.DataFrame
    disturbances: pd.DataFrame
    seed: int
    seeds: "SeedsCheck | None" = None

    def to_dict(self) -> dict:
        """The tables as lists of records (JSON; missing values None)."""
        def records(df: pd.DataFrame) -> list[dict]:
            return df.astype(object).where(df.notna(), None).to_dict("records")

        across = {} if self.seeds is None else {"seeds": self.seeds.to_dict()}
        return {"seed": self.seed, "findings": self.findings(),
                **{k: records(getattr(self, k)) for k in
                   ("steady", "conditions", "identified", "prediction", "curvature",
                    "soft_sensor", "table2_check", "disturbances")}, **across}

    def findings(self) -> list[str]:
        """The headline numbers, read off the tables (one sentence each)."""
        st = self.steady.set_index(["quantity", "unit"])["plant"]
        pred = self.prediction[self.prediction.model != "general"]

        def span(output: str, col: str) -> str:
            v = pred.loc[pred.output == output, col]
            return f"{v.min():.3g}-{v.max():.3g}"

        ident = self.identified[self.identified.model != "general"]

        def got(output: str, col: str) -> str:
            mine = ident.loc[ident.output == output, col].astype(float)
            paper = ident.loc[ident.output == output, f"paper_{col}"].astype(float)
            return (f"{mine.min():.3g}-{mine.max():.3g} (Table 2: "
                    f"{paper.min():.3g}-{paper.max():.3g})")

        def ratio(output: str) -> str:
            v = pred.loc[pred.output == output]
            return f"{(v.rms_truth / v.noise_sigma).median():.2g}"

        soft = self.soft_sensor
        chk = self.table2_check
        gen = chk[chk.model == "general"]
        dist = self.disturbances
        true_change = dist.loc[dist.channel.isin(["d<-c", "d<-a", "w<-c", "w<-a"])]
        big = true_change.loc[true_change.true_phi_change_pct.abs().idxmax()]
        first = (self.seeds.sentence() + f" On seed {self.seed}: {table2_verdict(chk)}."
                 if self.seeds is not None else
                 f"True to Table 2 on seed {self.seed} (every sign, gain and delay of the "
                 f"six fitted models and the general one): {table2_verdict(chk)}.")
        return [
            first,
            f"Table 2 check of the fitted models: {int(chk.gain_ok.sum())} of {len(chk)} "
            f"static gains in Table 2's range with the general model's sign, "
            f"{int(chk.delay_ok.sum())} of {len(chk)} delays in Table 2's range +- 2; the "
            f"general model: " + ", ".join(
                f"{r.channel} {r.phi:.3g} (d {r.delay})" for r in gen.itertuples()) + ".",
            f"Disturbances change the gains, not only the offsets: noise-free, the largest "
            f"change of a gain of h or b is {big.true_phi_change_pct:+.0f} % ({big.channel} "
            f"under {big.scenario}); fitted on excited welds before and after, the gains "
            f"change by {true_change.phi_change_pct.abs().min():.0f}-"
            f"{true_change.phi_change_pct.abs().max():.0f} % (noise included).",
            f"b at 120 A, 3 mm: {st[('b at 120 A, 3 mm', 'mm')]:.3g} mm (target 6.9 mm); "
            f"h {st[('h at 120 A, 3 mm', 'pixel_y')]:.3g} pixel_y; full penetration lost "
            f"below {st[('full penetration lost below', 'W')]:.0f} W (target about 540 W).",
            f"Fitted delays d11 {got('depression', 'd_i')}, d21 {got('width', 'd_i')}, "
            f"d22 {got('width', 'd_l')}; static gains phi21 {got('width', 'phi_i')} "
            f"pixel_x/A, phi22 {got('width', 'phi_l')} pixel_x/mm.",
            f"Held-out welds, individual models against the noise-free truth: h "
            f"{span('depression', 'rms_truth')} pixel_y, b {span('width', 'rms_truth')} "
            f"pixel_x, bb {span('back_width', 'rms_truth')} pixel_x; the model error alone "
            f"is (median) {ratio('depression')} and {ratio('width')} times the noise sigma "
            f"of h and b.",
            f"bb from (h, b): {soft.rms_pixel_x.min():.3g}-{soft.rms_pixel_x.max():.3g} "
            f"pixel_x RMS on held-out welds against a spread of "
            f"{soft.bb_std_pixel_x.iloc[0]:.3g} pixel_x.",
        ]

    def _across_seeds(self) -> list[str]:
        """The section "Across seeds" (none without :attr:`seeds`)."""
        from gtawid.report.tables import render

        if self.seeds is None:
            return []
        cs = self.seeds.checks
        n = cs[0].channels
        return [
            "## Across seeds",
            "",
            f"The check above repeated on seeds {cs[0].seed}-{cs[-1].seed}: seed "
            f"{cs[0].seed} is the store and models above; each other seed's welds are the "
            "store's conditions with that seed's designed excitation and noise, as "
            "`gtawid simulate --plant physics --seed S` writes them, fitted as `gtawid "
            f"fit --top 3` fits them (grid auto, the general model included). `signs`, "
            f"`gains`, `delays` count the channels (of `channels`, {n} for six welds) that "
            "pass each test; `met`: every channel passes all three on that seed; `missed` names "
            "each failed test: model, channel, fitted gain (Table 2's range; `sign` when "
            "the sign fails too), or `d` and the delay (Table 2's range +- 2).",
            "",
            render(self.seeds.table(), "md"),
            "The yardstick: Table 2 against itself. Each of the paper's six rows "
            "(individual models) and four channels of h and b, checked by the same tests "
            "against the range of the other five rows' gains (with the general model's "
            "sign, as above) and of their delays +- 2: the share of the channels a seventh "
            "weld of the paper's own process would meet. "
            + self.seeds.leave_one_out.sentence() + ".",
            "",
            render(self.seeds.leave_one_out.table, "md"),
        ]

    def to_markdown(self) -> str:
        """``results/physics.md``: every table with what it shows."""
        from gtawid.report.tables import render

        parts = [
            "# The physics plant beside the paper",
            "",
            "A moving Gaussian arc on a finite 3 mm stainless plate (docs/physics.md, "
            "constants in experiments/physics.toml). Written by `gtawid physics` "
            f"(held-out welds from seed {self.seed + 1}, the disturbance welds from seed "
            f"{self.seed + 2}" + ("" if self.seeds is None else
                                  f"; the Table 2 check across seeds "
                                  f"{self.seeds.checks[0].seed}-"
                                  f"{self.seeds.checks[-1].seed}") + ").",
            "",
            *(f"- {line}" for line in self.findings()),
            "",
            "## Steady state and step responses against the calibration targets",
            "",
            "Noise-free, condition 1, at constant inputs. Delays are MA delays d (first "
            "response d + 1 samples after a step); static gains are steady-state "
            "differences over +-10 A and +-1 mm; rise is the time from the first response "
            "to 63 % of the final change.",
            "",
            render(self.steady, "md"),
            "## The Table 1 conditions as physics",
            "",
            "Noise-free welds at 120 A, 3 mm throughout; mean and range of each output from "
            "30 s on (conditions 4 and 5 vary along the seam) beside the intercepts b10, b20 "
            "Table 2 identified for that experiment.",
            "",
            render(self.conditions, "md"),
            "## `gtawid fit` on six physics-plant welds beside Table 2",
            "",
            "The six Table 1 conditions as physics, the designed excitation, noise of Eq. 8 "
            "(bb noise-free). `d`, `M`, `phi` per input; `paper_*` the Table 2 row.",
            "",
            render(self.identified, "md"),
            "## Prediction error of the fitted MA models on held-out welds",
            "",
            "Each individual model predicts the held-out weld of its own condition (the "
            "general model all six, with its per-experiment offsets). An MA prediction of "
            "y(k) made j steps earlier uses only (known or planned) inputs, so the k-step "
            "error is the same for every k = 1..20; `rms_measured` is against the noisy "
            "output, `rms_truth` against the noise-free one (the model error alone).",
            "",
            render(self.prediction, "md"),
            "## Where the MA structure falls short: the plant's curvature",
            "",
            "Steady states at 3 mm over the current range: the plant against the general "
            "model's static prediction (its mean offset plus phi times the deviation). "
            "h grows as the square of the back width, and bb is clipped at 0 once "
            "penetration is lost: no linear model follows both ends.",
            "",
            render(self.curvature, "md"),
            "## The back-side width from (h, b)",
            "",
            "Least-squares maps fitted on the six training welds, tested on the six "
            "held-out welds (measured samples).",
            "",
            render(self.soft_sensor, "md"),
            "## The fitted models against Table 2's ranges",
            "",
            "Each channel of h and b of the models above: its static gain against the range "
            "of Table 2's six printed phi, with the sign of the general model (Eq. 8; for "
            "h<-l negative, so the range is cut at 0: experiment 2's +0.25 is the only "
            "positive row), and its delay against Table 2's range +- 2 samples. `sign_ok`: "
            f"the sign of Eq. 8's printed gain and at least {SIGN_MARGIN:g} of its size "
            "(clearly away from zero). Met (every row yes in all three): "
            f"{table2_verdict(self.table2_check)}" + (
                f" on seed {self.seed}." if self.seeds is None else
                f" on seed {self.seed}; on other seeds see \"Across seeds\" below."),
            "",
            render(self.table2_check, "md"),
            *self._across_seeds(),
            "## Disturbances as physics: gains and delays before and after",
            "",
            "For each scenario of experiments/scenarios.toml with a disturbance: one "
            "weld of condition 1 with the disturbances at their references (`before`) and "
            "one at the value farthest from it (`after`), both with the designed excitation "
            "and noise of the same seed, each fitted alone by `gtawid fit` (individual "
            "models, default settings): gain `phi`, delay, order, intercept `b0`. "
            "`true_*` is the noise-free step response at 120 A, 3 mm (+10 A, +1 mm) there: "
            "its final change per unit and its first sample. Channels `d`, `w`, `b` are h, "
            "b and bb; inputs `c` current, `a` arc length.",
            "",
            render(self.disturbances, "md"),
        ]
        return "\n".join(parts)


def _steady(params: PhysicsParams, current: float, arc_length: float,
            n: int = 80) -> np.ndarray:
    plant = PhysicsPlant(params, noise=False, n_samples=n)
    return plant.simulate(np.tile([[current], [arc_length]], n))[:, -1]


def _threshold(params: PhysicsParams) -> float:
    """The current (A) below which the back face no longer melts at 3 mm (bisection)."""
    lo, hi = 60.0, 140.0
    if _steady(params, lo, 3.0)[2] > 0 or _steady(params, hi, 3.0)[2] == 0:
        raise GtawidError("the penetration threshold is outside 60-140 A")
    for _ in range(9):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if _steady(params, mid, 3.0)[2] > 0 else (mid, hi)
    return 0.5 * (lo + hi)


def _geometry(params: PhysicsParams) -> dict[str, float]:
    """Quasi-steady pool at 120 A, 3 mm: where the widths peak and the tail (mm behind)."""
    pool = pool_outline(params, _OP["current"], _OP["arc_length"])
    melt = params.melting_temperature - params.ambient_temperature
    b = pool["behind"]
    return {"top": float(b[np.argmax(pool["top"])]), "back": float(b[np.argmax(pool["back"])]),
            "tail": float(b[pool["centre"] >= melt].max())}


def _paper_range(paper: Paper, output: str, get) -> str:
    values = [get(paper.table2_row(output, e)) for e in paper.conditions]
    return f"{min(values):.4g} .. {max(values):.4g}"


def _steady_table(params: PhysicsParams, paper: Paper) -> pd.DataFrame:
    op = _steady(params, _OP["current"], _OP["arc_length"])
    px = {"depression": params.pixel_y, "width": params.pixel_x, "back_width": params.pixel_x}
    rows = [
        ("b at 120 A, 3 mm", "pixel_x", op[1], "6.9 mm = 138", _paper_range(
            paper, "width", lambda r: r.intercept) + " (b20)"),
        ("b at 120 A, 3 mm", "mm", op[1] * px["width"], "6.9", "6.7 .. 7.5"),
        ("h at 120 A, 3 mm", "pixel_y", op[0], "in b10 (c_P calibrated)", _paper_range(
            paper, "depression", lambda r: r.intercept) + " (b10)"),
        ("bb at 120 A, 3 mm", "mm", op[2] * px["back_width"], "6.10", "-"),
    ]
    i_min = _threshold(params)
    from gtawid.sim.physics import no_disturbance

    q_min = float(arc_state(i_min, 3.0, no_disturbance(params), params)["power"])
    rows += [("full penetration lost below", "A", i_min, "-", "105 (range floor)"),
             ("full penetration lost below", "W", q_min, "about 540", "-")]
    geo = _geometry(params)
    rows += [("widest top width behind the arc", "mm", geo["top"], "2.0", "-"),
             ("widest back width behind the arc", "mm", geo["back"], "3.25", "-"),
             ("pool tail behind the arc", "mm", geo["tail"], "8.0", "-")]
    target = {("depression", "current"): "11 (12 samples)",
              ("width", "current"): "17 (18 samples)"}
    paper_tau = {("depression", "current"): "4", ("depression", "arc_length"): "1",
                 ("width", "current"): "2", ("width", "arc_length"): "1"}
    for input in INPUTS:
        change = step_change(params, input, _STEP[input], **_OP)
        for output in ("depression", "width"):
            c = change[OUTPUTS_PHYSICS.index(output)]
            first = int(np.argmax(np.abs(c) > 1e-9))
            sym = _SYMBOL[(output, input)]
            rows.append((f"delay d{sym} ({output} <- {input})", "samples", first - 1,
                         target.get((output, input), "-"), _paper_range(
                             paper, output, lambda r: r.delay[input])))
            final = c[-1]
            rise = int(np.argmax(np.abs(c) >= 0.63 * abs(final))) - first
            rows.append((f"rise ({output} <- {input}, to 63 %)", "s",
                         rise * params.period, "-", paper_tau[(output, input)]
                         + " (Sec. 2)"))
    for input in INPUTS:
        hi = dict(_OP)
        lo = dict(_OP)
        hi[input] += _STEP[input]
        lo[input] -= _STEP[input]
        gain = (_steady(params, hi["current"], hi["arc_length"])
                - _steady(params, lo["current"], lo["arc_length"])) / (2 * _STEP[input])
        for output in ("depression", "width"):
            sym = _SYMBOL[(output, input)]
            rows.append((f"static gain phi{sym}", f"{'pixel_y' if output == 'depression' else 'pixel_x'}"
                         f"/{'A' if input == 'current' else 'mm'}",
                         gain[OUTPUTS_PHYSICS.index(output)],
                         "-0.38 (Eq. 8; sign -)" if sym == "12" else "-",
                         _paper_range(paper, output,
                                      lambda r: r.printed_static_gain[input])))
    return pd.DataFrame(rows, columns=["quantity", "unit", "plant", "target", "paper"])


def _conditions_table(params: PhysicsParams, paper: Paper) -> pd.DataFrame:
    n = paper.samples
    u = np.tile([[_OP["current"]], [_OP["arc_length"]]], n)
    start = int(round(30.0 / params.period))
    rows = []
    for name, cond in paper.conditions.items():
        y = PhysicsPlant(params, condition=name, noise=False, n_samples=n).simulate(u)
        y = y[:, start:]
        rec = {"condition": name,
               "what": ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                                 for k, v in cond.to_dict().items() if k != "position")}
        for o, row in zip(OUTPUTS_PHYSICS, y):
            rec[f"{o}_mean"] = float(row.mean())
            rec[f"{o}_range"] = f"{row.min():.4g} .. {row.max():.4g}"
        rec["paper_b10"] = paper.table2_row("depression", name).intercept
        rec["paper_b20"] = paper.table2_row("width", name).intercept
        rows.append(rec)
    return pd.DataFrame(rows)


def _identified_table(models: ModelSet, paper: Paper) -> pd.DataFrame:
    rows = []
    for name, model in models.models.items():
        for output, om in model.outputs.items():
            rec = {"model": name, "output": output}
            for input in INPUTS:
                ch = om.channels[input]
                s = "i" if input == "current" else "l"
                rec.update({f"d_{s}": ch.delay, f"M_{s}": ch.order,
                            f"phi_{s}": ch.static_gain})
            rec["b0"] = om.intercept if not isinstance(om.intercept, dict) else np.nan
            rec["sigma"] = om.sigma
            row = (paper.table2_row(output, name) if output in ("depression", "width")
                   and name in paper.conditions else None)
            for input in INPUTS:
                s = "i" if input == "current" else "l"
                rec[f"paper_d_{s}"] = row.delay[input] if row else None
                rec[f"paper_M_{s}"] = row.order[input] if row else None
                rec[f"paper_phi_{s}"] = row.printed_static_gain[input] if row else None
            rec["paper_b0"] = row.intercept if row else None
            rec["paper_sigma"] = row.sigma if row else None
            rows.append(rec)
    return pd.DataFrame(rows)


def _measured_rows(exps: Sequence[Experiment], output: str, max_lag: int
                   ) -> dict[str, np.ndarray]:
    j = OUTPUTS_PHYSICS.index(output)
    return {e.name: np.flatnonzero(e.measured[j] & (np.arange(e.n) >= max_lag))
            for e in exps}


def _prediction_table(models: ModelSet, noisy: Sequence[Experiment],
                      clean: Sequence[Experiment], params: PhysicsParams) -> pd.DataFrame:
    sigma = {"depression": params.noise_depression, "width": params.noise_width,
             "back_width": params.noise_back_width}
    rows = []
    for name, model in models.models.items():
        pick = [e.name for e in noisy if e.name in model.experiments] or [name]
        for output, om in model.outputs.items():
            rms = []
            for held in (noisy, clean):
                sel = [e for e in held if e.name in pick]
                rms.append(kstep_errors(om, sel, output,
                                        _measured_rows(sel, output, om.max_lag))["rms"][0])
            rows.append({"model": name, "output": output, "rms_measured": rms[0],
                         "rms_truth": rms[1], "noise_sigma": sigma[output],
                         "training_sigma": om.sigma})
    return pd.DataFrame(rows)


def _curvature_table(models: ModelSet, params: PhysicsParams) -> pd.DataFrame:
    general = models.models.get("general") or next(iter(models.models.values()))
    rows = []
    for current in (105.0, 112.5, 120.0, 127.5, 135.0):
        plant = _steady(params, current, 3.0)
        rec = {"current": current}
        for output, om in general.outputs.items():
            b0 = (np.mean(list(om.intercept.values())) if isinstance(om.intercept, dict)
                  else om.intercept)
            du = np.array([current - _OP["current"], 0.0])
            pred = b0 + sum(om.channels[i].static_gain * du[k] for k, i in enumerate(INPUTS))
            rec[f"{output}_plant"] = plant[OUTPUTS_PHYSICS.index(output)]
            rec[f"{output}_ma"] = pred
        rows.append(rec)
    return pd.DataFrame(rows)


def _map_design(e: Experiment, kind: str) -> tuple[np.ndarray, np.ndarray]:
    ok = e.measured.all(axis=0)
    h, b, bb = e.outputs[:, ok]
    cols = [np.ones_like(h), b, h if kind == "linear" else np.sqrt(np.maximum(h, 0.0))]
    return np.column_stack(cols), bb


def _soft_sensor_table(train: Sequence[Experiment], held: Sequence[Experiment],
                       train_clean: Sequence[Experiment], held_clean: Sequence[Experiment],
                       params: PhysicsParams) -> pd.DataFrame:
    rows = []
    for kind, formula in (("linear", "bb = c0 + c1 b + c2 h"),
                          ("sqrt", "bb = c0 + c1 b + c2 sqrt(h)")):
        for label, fit_on, test_on in (("measured (noisy h, b)", train, held),
                                       ("noise-free h, b", train_clean, held_clean)):
            x, y = (np.concatenate(a) for a in zip(*(_map_design(e, kind) for e in fit_on)))
            coef, *_ = np.linalg.lstsq(x, y, rcond=None)
            xt, yt = (np.concatenate(a) for a in zip(*(_map_design(e, kind) for e in test_on)))
            err = np.maximum(xt @ coef, 0.0) - yt
            rms = float(np.sqrt(np.mean(err ** 2)))
            rows.append({"map": formula, "inputs": label, "c0": coef[0], "c1": coef[1],
                         "c2": coef[2], "rms_pixel_x": rms, "rms_mm": rms * params.pixel_x,
                         "bb_std_pixel_x": float(np.std(yt)), "test_samples": int(yt.size)})
    return pd.DataFrame(rows)


_CHANNELS = (("depression", "current"), ("depression", "arc_length"), ("width", "current"),
             ("width", "arc_length"))


def _symbol(output: str, input: str) -> str:
    return f"{output[0]}<-{input[0]}"


SIGN_MARGIN = 0.25
"""A fitted gain has Table 2's sign "clearly away from zero" when it has the sign
of Eq. 8's printed gain and at least this share of its size (h<-l: below -0.095 pixel_y/mm)."""


def _table2_ranges(paper: Paper, output: str, input: str,
                   rows: Sequence[str] | None = None) -> tuple[float, float, int, int, float]:
    """Table 2's range of a channel over its experiments ``rows`` (default all six):
    ``(lo, hi, d_lo, d_hi, general)``, the gains' range with the general model's sign
    (a negative sign cuts ``hi`` at 0), the delays' range widened by 2 samples, and the
    general model's printed gain (Eq. 8)."""
    table = [paper.table2_row(output, e) for e in (rows or paper.conditions)]
    gains = [r.printed_static_gain[input] for r in table]
    delays = [r.delay[input] for r in table]
    general = float(paper.printed_static_gain[("depression", "width").index(output),
                                              INPUTS.index(input)])
    lo, hi = min(gains), max(gains)
    if general < 0:
        hi = min(hi, 0.0)      # the general model's sign: negative, below zero
    return lo, hi, min(delays) - 2, max(delays) + 2, general


def _channel_ok(phi: float, delay: int, ranges: tuple[float, float, int, int, float]
                ) -> tuple[bool, bool, bool]:
    """The three tests of one channel against :func:`_table2_ranges`: the sign of
    the general model's gain clearly away from zero (:data:`SIGN_MARGIN`), the gain in
    the range and of that sign, the delay in the range (+- 2 included)."""
    lo, hi, d_lo, d_hi, general = ranges
    sign = np.sign(general)
    return (bool(np.sign(phi) == sign and abs(phi) >= SIGN_MARGIN * abs(general)),
            bool(lo <= phi <= hi and np.sign(phi) == sign),
            bool(d_lo <= delay <= d_hi))


def _table2_check(models: ModelSet, paper: Paper) -> pd.DataFrame:
    """Each fitted channel of h and b against Table 2: the sign of the general model's
    printed gain (Eq. 8), clearly away from zero (:data:`SIGN_MARGIN`); the gain inside the
    range of the six printed phi and of that sign; the delay inside Table 2's range +- 2
    samples (the calibration's goal, counted by :func:`table2_verdict`; one channel's tests
    :func:`_channel_ok`)."""
    rows = []
    for name, model in models.models.items():
        for output, input in _CHANNELS:
            if output not in model.outputs:
                continue
            ch = model.outputs[output].channels[input]
            ranges = _table2_ranges(paper, output, input)
            lo, hi, d_lo, d_hi, general = ranges
            sign_ok, gain_ok, delay_ok = _channel_ok(ch.static_gain, ch.delay, ranges)
            rows.append({"model": name, "channel": _symbol(output, input),
                         "phi": ch.static_gain, "table2_phi": f"{lo:.3g} .. {hi:.3g}",
                         "sign": "+" if general > 0 else "-", "sign_ok": sign_ok,
                         "gain_ok": gain_ok,
                         "delay": ch.delay, "order": ch.order,
                         "table2_delay": f"{d_lo} .. {d_hi}",
                         "delay_ok": delay_ok})
    return pd.DataFrame(rows)


def table2_verdict(check: pd.DataFrame) -> str:
    """The calibration's goal read off :func:`_table2_check`'s table: every channel of every
    model with Table 2's sign, its gain in range and its delay in range +- 2.

    >>> table2_verdict(pd.DataFrame({"sign_ok": [True, True], "gain_ok": [True, False],
    ...                              "delay_ok": [True, True]}))
    "Table 2's signs 2 of 2, gains in range 1 of 2, delays in range +- 2 2 of 2: not met"
    """
    n = len(check)
    counts = [int(check[c].sum()) for c in ("sign_ok", "gain_ok", "delay_ok")]
    met = all(c == n for c in counts)
    return (f"Table 2's signs {counts[0]} of {n}, gains in range {counts[1]} of {n}, "
            f"delays in range +- 2 {counts[2]} of {n}: {'met' if met else 'not met'}")


@dataclass(frozen=True)
class SeedCheck:
    """The Table 2 check (:func:`_table2_check`) of the models fitted on one seed's welds.

    Attributes
    ----------
    seed : int
        The seed of the welds' excitation and noise (``gtawid simulate --seed``).
    channels : int
        Channels checked: the four of h and b per model (28 for six welds and the
        general model).
    signs, gains, delays : int
        Channels with Table 2's sign clearly away from zero, the gain in Table 2's range,
        the delay in Table 2's range +- 2 samples.
    missed : tuple of str
        Each test a channel fails: ``"<model> <channel> <phi> (<range>)"`` for a gain
        (``"(<range>; sign)"`` when its sign fails too), ``"... sign <phi>"`` for a sign
        alone, ``"... d <delay> (<range>)"`` for a delay.
    """

    seed: int
    channels: int
    signs: int
    gains: int
    delays: int
    missed: tuple[str, ...]

    @property
    def met(self) -> bool:
        """The calibration's goal on this seed: every channel passes all three tests."""
        return self.signs == self.gains == self.delays == self.channels

    def to_dict(self) -> dict:
        return {**dataclasses.asdict(self), "missed": list(self.missed), "met": self.met}


def seed_check(seed: int, models: ModelSet, paper: Paper) -> SeedCheck:
    """Count :func:`_table2_check` of ``models`` (fitted on the welds of ``seed``) and name
    what misses.

    >>> from gtawid.io.paper import load_paper
    >>> from gtawid.core.model import Channel, MAModel, ModelSet, OutputModel
    >>> h = OutputModel({"current": Channel(10, 1, [0.21]),
    ...                  "arc_length": Channel(12, 1, [-0.3])}, intercept=8.0)
    >>> b = OutputModel({"current": Channel(18, 1, [1.0]),
    ...                  "arc_length": Channel(30, 1, [5.0])}, intercept=140.0)
    >>> c = seed_check(7, ModelSet({"1": MAModel({"depression": h, "width": b})},
    ...                            {"current": 120.0, "arc_length": 3.0}), load_paper())
    >>> (c.signs, c.gains, c.delays, c.channels, c.met), c.missed
    ((4, 3, 3, 4, False), ('1 d<-c 0.21 (0.22 .. 0.32)', '1 w<-a d 30 (9 .. 19)'))
    """
    chk = _table2_check(models, paper)
    missed = []
    for r in chk.itertuples():
        where = f"{r.model} {r.channel}"
        if not r.gain_ok:
            sign = "" if r.sign_ok else "; sign"
            missed.append(f"{where} {r.phi:.4g} ({r.table2_phi}{sign})")
        elif not r.sign_ok:
            missed.append(f"{where} sign {r.phi:.4g}")
        if not r.delay_ok:
            missed.append(f"{where} d {r.delay} ({r.table2_delay})")
    return SeedCheck(seed=int(seed), channels=len(chk), signs=int(chk.sign_ok.sum()),
                     gains=int(chk.gain_ok.sum()), delays=int(chk.delay_ok.sum()),
                     missed=tuple(missed))


@dataclass(frozen=True)
class LeaveOneOut:
    """Table 2 against itself: each of the paper's six rows and four channels of h and b
    checked by :func:`_channel_ok` against the ranges of the other five rows
    (:func:`_table2_ranges`), so the share a seventh weld of the paper's own process
    would meet.

    Attributes
    ----------
    table : DataFrame
        experiment, channel, phi, others_phi (the other five's range with the general
        model's sign), sign_ok, gain_ok, delay, others_delay (their range +- 2), delay_ok.
    """

    table: pd.DataFrame

    @property
    def counts(self) -> tuple[int, int, int, int]:
        """(signs, gains, delays, rows): the rows that pass each test, and all rows."""
        t = self.table
        return (int(t.sign_ok.sum()), int(t.gain_ok.sum()), int(t.delay_ok.sum()), len(t))

    def sentence(self) -> str:
        s, g, d, n = self.counts
        return (f"Table 2's six rows, each against the other five's ranges: signs {s}, "
                f"gains {g}, delays (+- 2) {d} of {n}")


def table2_leave_one_out(paper: Paper) -> LeaveOneOut:
    """:class:`LeaveOneOut` of the printed Table 2 (experiments/paper1996.toml)."""
    rows = []
    for e in paper.conditions:
        others = [o for o in paper.conditions if o != e]
        for output, input in _CHANNELS:
            own = paper.table2_row(output, e)
            phi, delay = own.printed_static_gain[input], own.delay[input]
            ranges = _table2_ranges(paper, output, input, others)
            sign_ok, gain_ok, delay_ok = _channel_ok(phi, delay, ranges)
            rows.append({"experiment": e, "channel": _symbol(output, input), "phi": phi,
                         "others_phi": f"{ranges[0]:.3g} .. {ranges[1]:.3g}",
                         "sign_ok": sign_ok, "gain_ok": gain_ok, "delay": delay,
                         "others_delay": f"{ranges[2]} .. {ranges[3]}",
                         "delay_ok": delay_ok})
    return LeaveOneOut(pd.DataFrame(rows))


@dataclass(frozen=True)
class SeedsCheck:
    """The Table 2 check repeated on several seeds, beside :class:`LeaveOneOut`.

    Attributes
    ----------
    checks : tuple of SeedCheck
        One per seed, the store's own first (the models given), then the next seeds'
        welds fitted afresh.
    leave_one_out : LeaveOneOut
    """

    checks: tuple[SeedCheck, ...]
    leave_one_out: LeaveOneOut

    def table(self) -> pd.DataFrame:
        """Per seed: signs, gains, delays (of ``channels``), met, the misses."""
        return pd.DataFrame([{"seed": c.seed, "signs": c.signs, "gains": c.gains,
                              "delays": c.delays, "channels": c.channels,
                              "met": "yes" if c.met else "no",
                              "missed": "; ".join(c.missed) or "-"} for c in self.checks])

    def sentence(self) -> str:
        """How many seeds meet the calibration's goal, the totals, and the yardstick."""
        cs = self.checks
        met = [c.seed for c in cs if c.met]
        each = {c.channels for c in cs}
        each = f"all {each.pop()}" if len(each) == 1 else "all"
        seeds = f"seeds {cs[0].seed}-{cs[-1].seed}" if len(cs) > 1 else f"seed {cs[0].seed}"
        which = (f"seed{'s' if len(met) > 1 else ''} {', '.join(map(str, met))}; "
                 if met else "")
        s, g, d, rows = self.leave_one_out.counts
        return (f"Table 2's sign, gain range and delay range +- 2 on {each} channels "
                f"hold on {len(met)} of the {len(cs)} {seeds} ({which}"
                f"each seed's welds fitted as `gtawid fit --top 3`); over them signs "
                f"{sum(c.signs for c in cs)}, gains {sum(c.gains for c in cs)}, delays "
                f"{sum(c.delays for c in cs)} of {sum(c.channels for c in cs)}. The "
                f"yardstick, {self.leave_one_out.sentence()}: a seventh weld of the "
                f"paper's own process would meet about {100 * g / rows:.0f} % of the gain "
                f"ranges.")

    def to_dict(self) -> dict:
        s, g, d, n = self.leave_one_out.counts
        return {"checks": [c.to_dict() for c in self.checks],
                "leave_one_out": {"signs": s, "gains": g, "delays": d, "rows": n}}


def scenario_windows(scen) -> tuple[dict[str, float], dict[str, float]]:
    """The constant disturbances before and after a scenario's change: each at its
    reference, and at the value of its profile farthest from the reference.

    >>> from gtawid.sim.scenarios import scenario
    >>> scenario_windows(scenario("gas-step"))
    ({'argon_flow': 10.0, 'tip_angle': 60.0}, {'argon_flow': 5.0, 'tip_angle': 60.0})
    """
    before = {d.variable: float(d.reference) for d in scen.disturbances}
    after = {d.variable: float(max(d.value, key=lambda v: abs(v - d.reference)))
             for d in scen.disturbances}
    return before, after


def _disturbance_table(params: PhysicsParams, paper: Paper, seed: int) -> pd.DataFrame:
    """Gains and delays before and after each scenario's disturbance (condition 1).

    Both welds take the designed excitation of ``seed`` and the same noise (condition 1's
    child of ``seed``), so what differs is the disturbance; each is fitted alone by
    :func:`gtawid.ident.identify.identify` (individual models, default settings). The
    noise-free truth is the step response at 120 A, 3 mm (+10 A, +1 mm) there.
    """
    from gtawid.ident.identify import Settings, identify
    from gtawid.sim.scenarios import load_scenarios

    spec = ExcitationSpec(seed=seed, samples=paper.samples, period=params.period)
    u = design_excitation(spec, paper).inputs
    cases = []
    for name, scen in load_scenarios().items():
        if not scen.disturbances:
            continue
        for window, dist in zip(("before", "after"), scenario_windows(scen)):
            cases.append((name, window, dist))
    welds = [dataclasses.replace(simulate_physics(u, seed=seed, conditions=["1"],
                                                  disturbances=dist, params=params,
                                                  paper=paper)[0], name=f"{n} {w}")
             for n, w, dist in cases]
    fitted = identify(welds, Settings(general=False, jobs=1)).model_set().models
    rows = []
    for (name, window, dist) in cases:
        model = fitted[f"{name} {window}"]
        truth = {input: step_change(params, input, _STEP[input], disturbances=dist, **_OP)
                 / _STEP[input] for input in INPUTS}
        for output in OUTPUTS_PHYSICS:
            om = model.outputs[output]
            for input in INPUTS:
                ch = om.channels[input]
                c = truth[input][OUTPUTS_PHYSICS.index(output)]
                rows.append({"scenario": name, "window": window,
                             "what": ", ".join(f"{k}={v:g}" for k, v in dist.items()),
                             "channel": _symbol(output, input), "phi": ch.static_gain,
                             "delay": ch.delay, "order": ch.order, "b0": om.intercept,
                             "true_phi": float(c[-1]),
                             "true_delay": int(np.argmax(np.abs(c) > 1e-9)) - 1})
    long = pd.DataFrame(rows)
    wide = long.pivot_table(index=["scenario", "channel"], columns="window",
                            values=["phi", "delay", "order", "b0", "true_phi", "true_delay"],
                            aggfunc="first", sort=False)
    out = pd.DataFrame({
        "scenario": [i[0] for i in wide.index], "channel": [i[1] for i in wide.index]})
    for col in ("phi", "delay", "order", "true_phi", "true_delay", "b0"):
        for window in ("before", "after"):
            out[f"{col}_{window}"] = wide[(col, window)].to_numpy()
    out["phi_change_pct"] = 100 * (out.phi_after / out.phi_before - 1)
    out["true_phi_change_pct"] = 100 * (out.true_phi_after / out.true_phi_before - 1)
    what = long.drop_duplicates(["scenario", "window"]).set_index(["scenario", "window"])
    out.insert(1, "before", [what.loc[(s, "before"), "what"] for s in out.scenario])
    out.insert(2, "after", [what.loc[(s, "after"), "what"] for s in out.scenario])
    for col in ("delay_before", "delay_after", "order_before", "order_after",
                "true_delay_before", "true_delay_after"):
        out[col] = out[col].astype(int)
    return out


def check_physics_welds(welds: Sequence[Experiment], where: str = "the store") -> None:
    """Refuse welds that are not of the physics plant (its inputs current and arc length,
    its outputs depression, width and back_width): a :class:`GtawidError` naming
    ``where``, the first other weld and its channels.

    >>> check_physics_welds([])  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    gtawid.errors.GtawidError: the store must hold physics-plant welds ...; it holds none
    """
    need = (f"{where} must hold physics-plant welds (inputs {', '.join(INPUTS)}; outputs "
            f"{', '.join(OUTPUTS_PHYSICS)}; gtawid simulate --plant physics)")
    if not welds:
        raise GtawidError(f"{need}; it holds none")
    for e in welds:
        if (e.input_names, e.output_names) != (INPUTS, OUTPUTS_PHYSICS):
            raise GtawidError(f"{need}; weld {e.name!r} has inputs "
                              f"{', '.join(e.input_names)}; outputs "
                              f"{', '.join(e.output_names)}")


def check_physics_params(welds: Sequence[Experiment], params: PhysicsParams,
                         where: str = "the store", given: str = "the constants given"
                         ) -> None:
    """Refuse welds simulated with other physics constants than ``params`` (those each
    weld records in its ``attrs["params"]``; a weld that records none is taken as it
    is): the study repeats the welds on other seeds with ``params``, so it would set
    other plants beside each other. A :class:`GtawidError` naming the weld and the
    first keys that differ."""
    want = params.to_dict()
    for e in welds:
        had = e.attrs.get("params") if isinstance(e.attrs, Mapping) else None
        if not isinstance(had, Mapping):
            continue
        try:                    # as a file of it reads: a key added since at its default
            had = PhysicsParams.from_dict(dict(had), "recorded").to_dict()
        except GtawidError:
            pass                # not a constants file now: compared as recorded
        if had == want:
            continue
        recorded = flat_keys(had)
        keys = [k for k, v in flat_keys(want).items() if recorded.get(k) != v]
        raise GtawidError(f"{where}: weld {e.name!r} was simulated with other physics "
                          f"constants than {given} (they differ in "
                          f"{', '.join(keys[:4]) or 'their layout'}"
                          f"{', ...' if len(keys) > 4 else ''}): give --physics-params "
                          f"the file the welds were simulated with")


def _repeat(e: Experiment, inputs: np.ndarray, seed: int, noise: bool,
            params: PhysicsParams, paper: Paper) -> Experiment:
    """The stored weld ``e`` again: its condition and disturbances, these inputs, the noise
    of ``seed`` (condition c's child of it, as :func:`simulate_physics` draws it)."""
    return simulate_physics(inputs, seed=seed, conditions=[e.name], params=params,
                            disturbances=e.attrs.get("disturbances"), paper=paper,
                            noise=noise)[0]


def store_seed(train: Sequence[Experiment]) -> int:
    """The seed the store's welds were simulated with (its first weld's; 0 if none)."""
    return int(train[0].attrs.get("seed", 0))


def seed_welds(train: Sequence[Experiment], seed: int, params: PhysicsParams,
               paper: Paper, noise: bool = True) -> list[Experiment]:
    """The welds of ``train`` (their conditions and disturbances) with the designed
    excitation (as long as ``train``'s first) and the noise of ``seed``: for the six
    Table 1 conditions of ``gtawid simulate --plant physics --seed S``, the welds that
    command writes (the held-out welds are those of the store's seed + 1)."""
    spec = ExcitationSpec(seed=seed, samples=train[0].n, period=params.period)
    u = design_excitation(spec, paper).inputs
    return [_repeat(e, u, seed, noise, params, paper) for e in train]


def physics_study(train: Sequence[Experiment], models: ModelSet, params: PhysicsParams,
                  paper: Paper, seeds: Sequence[SeedCheck] = ()) -> PhysicsStudy:
    """The tables of ``results/physics.md``.

    Parameters
    ----------
    train : sequence of Experiment
        The physics-plant welds the models were fitted on (``gtawid simulate --plant
        physics``), with their condition names.
    models : ModelSet
        ``gtawid fit`` on ``train``.
    seeds : sequence of SeedCheck
        :func:`seed_check` of the models fitted on :func:`seed_welds` of the seeds after
        the store's (``gtawid physics --seeds``): with any, the study's
        :attr:`~PhysicsStudy.seeds` is the store's own check and these, beside
        :func:`table2_leave_one_out`; none: None.

    The held-out welds repeat each stored weld's condition and disturbances with the
    designed excitation and the noise of the store's seed + 1.

    Raises
    ------
    GtawidError
        ``train`` is not a physics-plant store, or a model has no matching weld.
    """
    train = list(train)
    check_physics_welds(train)
    for e in train:
        condition_disturbances(e.name, 1, params, paper)  # a Table 1 name, or an error
    seed = store_seed(train)
    held = seed_welds(train, seed + 1, params, paper)
    held_clean = seed_welds(train, seed + 1, params, paper, noise=False)
    train_clean = [_repeat(e, e.inputs, seed, False, params, paper) for e in train]
    return PhysicsStudy(steady=_steady_table(params, paper),
                        conditions=_conditions_table(params, paper),
                        identified=_identified_table(models, paper),
                        prediction=_prediction_table(models, held, held_clean, params),
                        curvature=_curvature_table(models, params),
                        soft_sensor=_soft_sensor_table(train, held, train_clean, held_clean,
                                                       params),
                        table2_check=_table2_check(models, paper),
                        disturbances=_disturbance_table(params, paper, seed + 2),
                        seed=seed, seeds=None if not seeds else SeedsCheck(
                            (seed_check(seed, models, paper), *seeds),
                            table2_leave_one_out(paper)))
