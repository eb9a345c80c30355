"""Tests of gtawid.report.batch, the population report of a batch (``gtawid batch-report``,
whose command is tests/test_cli_batch_report.py's): one row per weld, output and input,
and the welds that stand out with their reason.

Oracle: a population of ten one-channel models written here, with known gains (the sum
of the taps), delays, orders, sigmas and Ljung-Box p-values; which welds stand out is
worked out by hand from numpy's quartiles: a gain beyond Q1 - 3 IQR .. Q3 + 3 IQR, a
delay beyond the quartiles by more than 2 samples (their IQR is 0), a sigma above the
range, a p-value below alpha / 10 (Bonferroni), and none else.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from gtawid.core.model import Channel, MAModel, OutputModel
from gtawid.errors import GtawidError
from gtawid.report.batch import (batch_report, check_report_options, population_frame,
                                 robust_range)

# weld -> (delay, taps, sigma, Ljung-Box p)
WELDS = {str(k): (2, (0.5, 0.45 + 0.01 * k), 1.0 + 0.01 * k, 0.5) for k in range(1, 11)}
WELDS["3"] = (2, (0.5, 0.48), 9.0, 0.5)             # sigma far above the rest
WELDS["4"] = (2, (0.5, 0.49), 1.04, 0.001)          # p < 0.05 / 10
WELDS["5"] = (2, (0.5, 0.50), 1.05, 0.01)           # p < 0.05 but not < 0.05 / 10
WELDS["7"] = (5, (0.5, 0.52), 1.07, 0.5)            # delay 3 beyond the quartiles (2, 2)
WELDS["8"] = (4, (0.5, 0.53), 1.08, 0.5)            # delay 2 beyond: inside the slack
WELDS["10"] = (2, (4.0, 1.0), 1.10, 0.5)            # gain 5 against about 1


def _models():
    for name, (d, taps, sigma, p) in WELDS.items():
        o = OutputModel({"u": Channel(d, len(taps), taps)}, intercept=1.0, sigma=sigma,
                        n_samples=100)
        yield name, MAModel({"y": o}), {"y": p}
    yield "general", MAModel({"y": OutputModel({"u": Channel(0, 1, (9.0,))})}), {}


def test_one_row_per_individual_model_with_its_gain_the_sum_of_the_taps():
    frame = population_frame(_models())
    assert frame["weld"].tolist() == list(WELDS)                  # general left out
    for (_, r), (d, taps, sigma, p) in zip(frame.iterrows(), WELDS.values()):
        assert (r["output"], r["input"], r["delay"], r["order"]) == ("y", "u", d, len(taps))
        assert r["static_gain"] == pytest.approx(sum(taps), rel=1e-12)
        assert (r["sigma"], r["n_samples"], r["lb_pvalue"]) == (sigma, 100, p)


def test_the_welds_that_stand_out_are_those_worked_out_by_hand():
    rep = batch_report("b.h5", population_frame(_models()), {"11": "no data"}, None)
    got = sorted(zip(rep.outliers["weld"], rep.outliers["quantity"]))
    assert got == [("10", "static_gain"), ("3", "sigma"), ("4", "lb_pvalue"), ("7", "delay")]
    gains = np.array([sum(t) for _, t, _, _ in WELDS.values()])
    q1, q3 = np.quantile(gains, [0.25, 0.75])
    lo, hi = q1 - 3 * (q3 - q1), q3 + 3 * (q3 - q1)
    assert robust_range(rep.frame["static_gain"], 3.0) == pytest.approx((lo, hi), rel=1e-12)
    assert gains[:-1].max() < hi < gains[-1]
    why = dict(zip(rep.outliers["quantity"], rep.outliers["reason"]))
    assert why["delay"].startswith("structure unlike the rest: delay 5 samples outside the "
                                   "population's range [0, 4]")
    assert why["lb_pvalue"] == "residuals not white: Ljung-Box p 0.001 < 0.05/10"
    assert rep.failed == {"11": "no data"}


@pytest.mark.parametrize("fence, alpha, message", [
    (0.0, 0.05, "fence must be a number in (0, 1000], got 0.0"),
    (1001.0, 0.05, "fence must be a number in (0, 1000], got 1001.0"),
    (float("nan"), 0.05, "fence must be a number in (0, 1000], got nan"),
    (3.0, 0.0, "alpha must be in (0, 1), got 0.0"),
    (3.0, 1.0, "alpha must be in (0, 1), got 1.0")])
def test_bad_options_are_refused(fence, alpha, message):
    """k in (0, MAX_FENCE = 1000] and finite, alpha in (0, 1); the edges accepted."""
    with pytest.raises(GtawidError, match=f"^{re.escape(message)}$"):
        check_report_options(fence, alpha)
    assert check_report_options(1000.0, 0.999) == 1000.0


def test_a_file_of_failures_only_is_refused_with_the_first_reason():
    empty = population_frame(iter([]))
    with pytest.raises(GtawidError, match=r"b.h5: holds no individual model to report on "
                                          r"\(all 2 welds failed; the first, 1: no data\)"):
        batch_report("b.h5", empty, {"1": "no data", "2": "singular"}, None)
