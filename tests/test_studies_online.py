"""The on-line study (:mod:`gtawid.studies.online`) on one seed, a small search grid and
two of the six fresh welds.

Oracles: the noise floor is the Table 2 sigmas pooled over the experiments welded,
``sqrt(mean(sigma_i^2))`` (every experiment has the same number of measured targets);
the windup of exponential forgetting is ``mu**-k`` in the direction orthogonal to the
regressor (hand computation, P0 = I), directional forgetting keeps P0's largest eigenvalue.
"""

from __future__ import annotations

import numpy as np
import pytest

from gtawid.ident.search import Grid
from gtawid.io.paper import load_paper
from gtawid.online.realtime import METHODS
from gtawid.studies.online import SCAN, online_study


WELDS = ("1", "4")
"""The fresh welds run on-line: a steady one and one varying along the seam (each weld is
run alike; the six cost 2.5x the CPU)."""


@pytest.fixture(scope="module")
def study():
    return online_study(load_paper(), [0], grid=Grid(max_delay=17, max_order=4),
                        scan=SCAN[:2] + SCAN[-1:], experiments=WELDS)


def test_noise_floor_is_the_pooled_table2_sigma(study):
    paper = load_paper()
    for o in ("depression", "width"):
        sig = np.array([paper.individual[e].outputs[o].sigma for e in WELDS])
        assert np.ptp(sig) > 0                   # pooled, not one experiment's
        row = study.errors.query("prior == 'own' and output == @o and method == 'noise floor'")
        assert row["m=1"].item() == pytest.approx(np.sqrt(np.mean(sig ** 2)), rel=1e-9)


def test_tables_cover_every_method_output_and_setting(study):
    assert set(study.errors["method"]) == set(METHODS) | {"noise floor"}
    assert len(study.per_experiment) == 2 * 2 * 2
    assert study.per_experiment["experiment"].tolist() == [   # per prior, weld, output
        e for _prior in range(2) for e in WELDS for _output in range(2)]
    assert len(study.scan) == 3 and study.scan["p0"].tolist() == [0.01, 0.01, 1.0]
    assert set(study.tracking["estimator"]) == {"rls", "directional", "window", "full"}
    # every real-time prediction error is above the noise floor (the model is not the plant)
    errs = study.errors.query("method != 'noise floor'")
    assert (errs["/noise m=1"] > 1.0).all()
    md = study.to_markdown()
    assert "Real-time model / full-parameter RLS" in md and "windup" in md
    assert "**Measured:** One-step RMS of the real-time model" in md
    assert "1 seeds x 2 fresh welds" in md and "2 new welds (experiments 1, 4)" in md


def test_windup_exponential_grows_directional_stays(study):
    """On the study's own windup table (mu = 0.98, k = 100, 1,000, 10,000; computing
    it again here was 3 s of CPU)."""
    w = study.windup
    assert w.set_index("estimator").loc["rls", "setting"] == "mu=0.98"
    assert w.columns.tolist()[2:] == ["k=100", "k=1,000", "k=10,000"]
    rls = w.set_index("estimator").loc["rls"]
    # orthogonal to phi = [1, 0.5] the exponential one grows as mu^-k (P0 = I)
    assert rls["k=1,000"] >= 0.98 ** -1000 * (1 - 1e-9)
    d = w.set_index("estimator").loc["directional"]
    assert d["k=100"] == pytest.approx(1.0) and d["k=1,000"] == pytest.approx(1.0)


def test_windup_beyond_its_exact_range_is_printed_as_a_power_of_ten(study):
    """The windup eigenvalue of exponential forgetting (4.3e87 on one CPU,
    4.6e87 on another) is printed as its power of ten; small ones keep their digits. On
    the study's windup table (mu = 0.98, as checked above)."""
    from gtawid.studies.online import WINDUP_EXACT, windup_shown

    w = study.windup
    shown = windup_shown(w).set_index("estimator")
    exact = w.set_index("estimator")
    assert exact.loc["rls", "k=10,000"] > WINDUP_EXACT
    assert shown.loc["rls", "k=10,000"] == 10.0 ** np.floor(np.log10(
        exact.loc["rls", "k=10,000"]))
    assert shown.loc["rls", "k=100"] == exact.loc["rls", "k=100"]      # small: unchanged
    assert (shown.loc["directional"] == exact.loc["directional"]).all()


def test_no_seed_or_no_weld_is_refused():
    from gtawid.errors import OnlineError

    with pytest.raises(OnlineError, match="seeds must name at least one seed"):
        online_study(load_paper(), [])
    with pytest.raises(OnlineError, match="experiments must name at least one experiment"):
        online_study(load_paper(), [0], experiments=[])
