"""Tests of gtawid.studies.recovery: the aggregation of the benchmark, and one small real run.

Oracles: a records frame made by hand whose percentages, medians and means are worked out
below; for the real run, the plant's static gains from the paper's Table 2 models
(``paper.individual``), and the identity "same structure, same data, same fit".
"""

from __future__ import annotations

import pandas as pd
import pytest
from pandas.testing import assert_frame_equal

from gtawid.io.paper import load_paper
from gtawid.studies.recovery import RecoveryResult, recovery_benchmark
from gtawid.ident.search import Grid
from gtawid.report.tables import render

CHANNELS = [("depression", "current"), ("depression", "arc_length"), ("width", "current")]

# (excitation, criterion) -> per channel of CHANNELS: (exact, delay_exact, gain error %).
OUTCOMES = {
    ("gbn", "bic"): [(True, True, 0.0), (True, True, 10.0), (False, True, 50.0)],
    ("gbn", "aic"): [(False, False, 30.0), (True, True, 0.0), (False, True, 60.0)],
    ("multilevel", "bic"): [(False, False, 0.0), (False, False, 0.0), (False, False, 90.0)],
    ("multilevel", "aic"): [(True, True, 0.0), (True, True, 0.0), (True, True, 0.0)],
}
# Worked out from OUTCOMES: exact %, delay %, median and mean gain error %.
EXPECTED = [("gbn", "bic", 3, 200 / 3, 100.0, 10.0, 20.0),
            ("gbn", "aic", 3, 100 / 3, 200 / 3, 30.0, 30.0),
            ("multilevel", "bic", 3, 0.0, 0.0, 0.0, 30.0),
            ("multilevel", "aic", 3, 100.0, 100.0, 0.0, 0.0)]


def hand_records(outcomes=OUTCOMES) -> pd.DataFrame:
    """gain_true = -2 on the width channel (|.| in the error), +2 elsewhere; LS gain 1."""
    recs = []
    for (exc, crit), rows in outcomes.items():
        for (out, inp), (exact, delay, err) in zip(CHANNELS, rows):
            true = -2.0 if out == "width" else 2.0
            recs.append({"excitation": exc, "seed": 0, "experiment": "1", "output": out,
                         "input": inp, "criterion": crit, "exact": exact,
                         "delay_exact": delay, "gain": 1.0 - err / 100 * 2.0,
                         "gain_true_ls": 1.0, "gain_true": true})
    return pd.DataFrame(recs)


def result(records: pd.DataFrame) -> RecoveryResult:
    return RecoveryResult(records=records, seeds=(0,), grid=Grid(3, 2))


def test_to_frame_percentages():
    f = result(hand_records()).to_frame()
    assert f.columns.tolist() == ["excitation", "criterion", "channels",
                                  "exact_structure_pct", "exact_delay_pct",
                                  "gain_error_median_pct", "gain_error_mean_pct"]
    assert list(zip(f.excitation, f.criterion)) == [e[:2] for e in EXPECTED]  # first seen
    assert f.channels.tolist() == [e[2] for e in EXPECTED]
    for k, col in enumerate(f.columns[3:], 3):
        assert f[col].tolist() == pytest.approx([e[k] for e in EXPECTED], abs=1e-9), col


def test_by_channel():
    t = result(hand_records()).by_channel().set_index(["excitation", "output", "input"])
    assert sorted(t.columns) == ["aic", "bic"]
    assert len(t) == 6
    for (exc, crit), rows in OUTCOMES.items():
        for ch, (exact, _, _) in zip(CHANNELS, rows):
            assert t.loc[(exc, *ch), crit] == (100.0 if exact else 0.0)


def test_best_is_judged_on_the_first_excitation():
    # multilevel/aic is perfect, but gbn (the first, default kind) decides: bic 67 > aic 33.
    assert result(hand_records()).best() == "bic"
    flipped = {k: OUTCOMES[k] for k in [("multilevel", "bic"), ("multilevel", "aic"),
                                        ("gbn", "bic"), ("gbn", "aic")]}
    assert result(hand_records(flipped)).best() == "aic"


def test_best_ties_go_to_more_exact_delays():
    tie = {("gbn", "bic"): [(True, True, 0), (False, False, 0), (False, False, 0)],
           ("gbn", "aic"): [(True, True, 0), (False, True, 0), (False, False, 0)],
           ("gbn", "ftest"): [(True, True, 0), (False, True, 0), (False, True, 0)]}
    assert result(hand_records(tie)).best() == "ftest"
    tie.pop(("gbn", "ftest"))
    assert result(hand_records(tie)).best() == "aic"


# --------------------------------------------------------------------------- a real run

@pytest.fixture(scope="module")
def paper():
    return load_paper()


def small_run(paper) -> RecoveryResult:
    """Two criteria on one seed and one excitation (0.1 s): AIC listed first, so that
    :meth:`~RecoveryResult.best` has a ranking to make."""
    return recovery_benchmark(paper, seeds=[0], criteria=("aic", "bic"), excitations=("gbn",))


@pytest.fixture(scope="module")
def real(paper):
    return small_run(paper)


def test_real_run_shape_and_invariants(real, paper):
    """The records of a real run: 6 experiments x 2 outputs x 2 inputs per criterion, the
    true gains the paper's Table 2 models' (``paper.individual``), the chosen fit the
    true-structure fit wherever the whole structure is exact; ``best()`` the criterion a
    ranking by hand of the records gives (exact structures, then exact delays). The
    aggregation of to_frame itself is checked on hand records (test_to_frame_percentages,
    test_best_*); here only that the real run's frame counts the same records."""
    r = real.records
    assert r.shape == (48, 11)
    assert set(r.columns) == {"excitation", "seed", "experiment", "output", "input",
                              "criterion", "exact", "delay_exact", "gain", "gain_true_ls",
                              "gain_true"}
    assert sorted(set(r.experiment)) == ["1", "2", "3", "4", "5", "6"]
    assert (r.excitation == "gbn").all() and r.criterion.tolist().count("aic") == 24
    assert (~r.exact | r.delay_exact).all()                      # exact implies delay
    # where the whole structure of an output is exact (every input), the chosen fit is
    # the true-structure fit; "exact" alone is per input, the other channel may differ
    whole = r.groupby(["criterion", "experiment", "output"]).exact.transform("all")
    same = r[whole]
    assert len(same) > 0 and (same.gain == same.gain_true_ls).all()
    for row in r.itertuples():
        ch = paper.individual[row.experiment].outputs[row.output].channels[row.input]
        assert row.gain_true == ch.static_gain
    assert (real.seeds, real.grid) == ((0,), Grid())
    count = {"aic": [0, 0], "bic": [0, 0]}                    # exact, delay_exact
    for row in r.itertuples():
        count[row.criterion][0] += bool(row.exact)
        count[row.criterion][1] += bool(row.delay_exact)
    f = real.to_frame().set_index("criterion")
    assert f.shape == (2, 6) and (f.channels == 24).all()
    for crit, (exact, delay) in count.items():
        assert f.exact_structure_pct[crit] == pytest.approx(100 * exact / 24, abs=1e-9)
        assert f.exact_delay_pct[crit] == pytest.approx(100 * delay / 24, abs=1e-9)
    ranked = sorted(count, key=lambda c: tuple(count[c]), reverse=True)
    assert tuple(count[ranked[0]]) != tuple(count[ranked[1]])   # a ranking, not a tie
    assert real.best() == ranked[0]


def test_real_run_is_deterministic(real, paper):
    assert_frame_equal(small_run(paper).records, real.records)


def test_markdown(real):
    md = real.to_markdown()
    assert md.startswith("# Structure recovery benchmark\n")
    assert render(real.to_frame(), "md") in md
    assert render(real.by_channel(), "md") in md
    assert md.endswith(f"Best: **{real.best()}**.\n")


def test_a_grid_too_small_for_table2_is_refused():
    from gtawid.errors import GtawidError
    from gtawid.io.paper import load_paper

    with pytest.raises(GtawidError, match="cannot hold the Table 2 structures, whose longest "
                                          "lag is 25"):
        recovery_benchmark(load_paper(), [0], grid=Grid(5, 5))
