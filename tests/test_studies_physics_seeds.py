"""The Table 2 check of `gtawid physics` across seeds, and Table 2 against itself
(gtawid/studies/physics.py: seed_check, seed_welds, table2_leave_one_out;
gtawid/workflows.py: physics_seeds; gtawid physics --seeds).

Oracles: the paper's Table 2 as typed below from a transcription of the paper (not read
through gtawid.io.paper), a leave-one-out count made by hand from it, and a numpy recount
of models.json files written by the CLI's own `gtawid fit` on stores of the plant's welds.
The welds are short (80 samples, conditions 1 and 2) and the grid small (delays 0-20,
orders 1-2): the counts are of these fits, not the report's.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from helpers import run

from gtawid import workflows
from gtawid.errors import GtawidError
from gtawid.io.models import load_models
from gtawid.io.paper import load_paper
from gtawid.io.physics_params import load_physics
from gtawid.io.store import write_experiments
from gtawid.sim.excitation import ExcitationSpec, design_excitation
from gtawid.sim.physics import simulate_physics
from gtawid.studies.physics import (seed_check, seed_welds, table2_leave_one_out,
                                    table2_verdict, _table2_check)

# TRANSCRIPTION.md, Table 2, rows 1-6: (phi, delay) per channel; Eq. 8 / Section 7's
# printed static gain matrix Phi = [[0.0984, -0.3845], [0.4060, 4.1700]].
TABLE2 = {
    "d<-c": ([0.31, 0.23, 0.22, 0.32, 0.23, 0.31], [7, 10, 10, 10, 7, 9]),
    "d<-a": ([-0.32, 0.25, -0.75, -0.48, -0.38, -0.55], [13, 21, 15, 15, 11, 15]),
    "w<-c": ([1.17, 1.01, 0.66, 0.89, 0.84, 1.75], [17, 16, 15, 16, 15, 13]),
    "w<-a": ([4.54, 5.19, 4.06, 4.46, 5.59, 5.12], [11, 16, 11, 17, 15, 12]),
}
PHI = {"d<-c": 0.0984, "d<-a": -0.3845, "w<-c": 0.4060, "w<-a": 4.1700}
MARGIN = 0.25            # issue 22: the sign, and at least a quarter of Eq. 8's size
GRID = {"max_delay": 20, "max_order": 2}
N = 80


def test_table_2_left_one_out_matches_a_hand_count():
    """By hand from TRANSCRIPTION.md's Table 2, each row against the other five:

    phi11 0.31 .23 .22 .32 .23 .31: row 3 (0.22 < the others' 0.23) and row 4 (0.32 > 0.31)
    out; phi12 -.32 +.25 -.75 -.48 -.38 -.55: row 2 (+0.25, the wrong sign; above the
    others' -0.32) and row 3 (-0.75 < -0.55) out; phi21 1.17 1.01 .66 .89 .84 1.75: row 3
    (< 0.84) and row 6 (> 1.17) out; phi22 4.54 5.19 4.06 4.46 5.59 5.12: row 3 (< 4.46) and
    row 5 (> 5.19) out. Gains 16 of 24.
    Delays, the others' range +- 2: d11 7 10 10 10 7 9 all in (5..12 or 7..12); d12 13 21 15
    15 11 15: row 2's 21 > 15 + 2 out, row 5's 11 in 13 - 2 .. 23; d21 17 16 15 16 15 13: row
    6's 13 in 15 - 2; d22 11 16 11 17 15 12: row 4's 17 in 16 + 2. Delays 23 of 24.
    Signs (Eq. 8's, at least a quarter of its size): only row 2's h<-l. Signs 23 of 24.
    """
    loo = table2_leave_one_out(load_paper())
    assert loo.counts == (23, 16, 23, 24)
    t = loo.table

    def pairs(col: str) -> set:
        return {(r.experiment, r.channel) for r in t.itertuples() if not getattr(r, col)}

    assert pairs("gain_ok") == {("3", "d<-c"), ("4", "d<-c"), ("2", "d<-a"), ("3", "d<-a"),
                                ("3", "w<-c"), ("6", "w<-c"), ("3", "w<-a"), ("5", "w<-a")}
    assert pairs("delay_ok") == pairs("sign_ok") == {("2", "d<-a")}
    assert "signs 23, gains 16, delays (+- 2) 23 of 24" in loo.sentence()


def _recount(models_json) -> tuple[int, int, int, int, set]:
    """(signs, gains, delays, channels, what missed) of a models.json, by numpy on its
    coefficient lists against :data:`TABLE2`."""
    doc = json.loads(models_json.read_text())
    signs = gains = delays = n = 0
    missed = set()
    for name, model in doc["models"].items():
        for out, o in (("depression", "d"), ("width", "w")):
            for inp, i in (("current", "c"), ("arc_length", "a")):
                ch = model["outputs"][out]["channels"][inp]
                phi, d = float(np.sum(ch["coefficients"])), ch["delay"]
                table, lags = (np.array(v) for v in TABLE2[f"{o}<-{i}"])
                general = PHI[f"{o}<-{i}"]
                lo, hi = table.min(), table.max()
                if general < 0:
                    hi = min(hi, 0.0)
                sign = np.sign(phi) == np.sign(general) and abs(phi) >= MARGIN * abs(general)
                gain = lo <= phi <= hi and np.sign(phi) == np.sign(general)
                delay = lags.min() - 2 <= d <= lags.max() + 2
                signs, gains, delays, n = signs + sign, gains + gain, delays + delay, n + 1
                if not gain:
                    missed.add((name, f"{o}<-{i}", "gain"))
                if not sign:
                    missed.add((name, f"{o}<-{i}", "sign"))
                if not delay:
                    missed.add((name, f"{o}<-{i}", "delay"))
    return signs, gains, delays, n, missed


def _missed(check) -> set:
    """The (model, channel, test) of each of ``check.missed``."""
    out = set()
    for m in check.missed:
        model, channel, what = m.split()[:3]
        out.add((model, channel, {"d": "delay", "sign": "sign"}.get(what, "gain")))
        if m.endswith("; sign)"):
            out.add((model, channel, "sign"))
    return out


@pytest.fixture(scope="module")
def seeds(tmp_path_factory):
    """Seed 0's store of conditions 1 and 2 (80 samples of seed 0's design) fitted by the
    CLI; seed 1's welds simulated and fitted the same way by the CLI; and
    ``physics_seeds`` of seeds 0 and 1 on the seed-0 store in two forked processes."""
    tmp = tmp_path_factory.mktemp("seeds")
    P, paper = load_physics(), load_paper()
    stores = {}
    for seed in (0, 1):
        u = design_excitation(ExcitationSpec(seed=seed, samples=N, period=P.period),
                              paper).inputs
        welds = simulate_physics(u, seed=seed, conditions=["1", "2"], params=P,
                                 paper=paper)
        store, models = tmp / f"s{seed}.h5", tmp / f"m{seed}.json"
        write_experiments(store, welds)
        r = run("fit", store, "--out", models, "--top", "3", "--max-delay",
                GRID["max_delay"], "--max-order", GRID["max_order"])
        assert r.exit_code == 0, r.output
        stores[seed] = (welds, models)
    calls = []
    checks = workflows.physics_seeds(stores[0][0], [0, 1], P, paper, jobs=2,
                                     progress=lambda done, total: calls.append((done, total)),
                                     **GRID)
    return stores, checks, calls, paper


def test_each_seeds_counts_are_a_numpy_recount_of_the_clis_fit(seeds):
    stores, checks, calls, _ = seeds
    for check, seed in zip(checks, (0, 1)):
        signs, gains, delays, n, missed = _recount(stores[seed][1])
        assert check.seed == seed
        assert (check.signs, check.gains, check.delays, check.channels) == (
            signs, gains, delays, n) and n == 12           # 4 channels x (1, 2, general)
        assert _missed(check) == missed
        assert check.met == (signs == gains == delays == n)
    assert any(c.missed for c in checks)         # the recount has misses to agree on
    assert sorted(calls) == [(1, 2), (2, 2)]


def test_seed_0_refitted_is_the_single_seed_reports_check(seeds):
    stores, checks, _, paper = seeds
    models = load_models(stores[0][1])
    own = seed_check(0, models, paper)           # the store's own models, as the report
    assert checks[0] == own
    line = table2_verdict(_table2_check(models, paper))
    assert line.startswith(f"Table 2's signs {own.signs} of 12, gains in range "
                           f"{own.gains} of 12, delays in range +- 2 {own.delays} of 12")


def test_another_seeds_welds_are_those_simulate_writes(seeds):
    stores, _, _, paper = seeds
    again = seed_welds(stores[0][0], 1, load_physics(), paper)
    for a, b in zip(again, stores[1][0]):
        assert a.name == b.name
        np.testing.assert_array_equal(a.inputs, b.inputs)
        np.testing.assert_array_equal(a.outputs, b.outputs)


def test_library_seeds_below_1_is_refused_before_any_file_is_read(tmp_path):
    with pytest.raises(GtawidError, match="seeds"):
        workflows.physics_study(tmp_path / "none.h5", tmp_path / "none.json", seeds=0)
