"""Tests of gtawid.analysis.dynamics: inertia, delays, zeros and the report.

Oracles: step responses and settling times worked by hand; zeros against numpy.roots and
by evaluating the FIR polynomial at them; the paper's Section 7 statement that the
depression subsystem has zeros outside the unit circle (its Table 2 and Eq. 8 models, from
experiments/paper1996.toml). Why MA (the ARX comparison) is tested in test_analysis_arx.py,
the figures in test_report_plots.py.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose
from helpers import one_output, simulated_case

from gtawid.analysis.arx import HORIZONS
from gtawid.analysis.dynamics import (ChannelAnalysis, analyze_channels, channel_zeros,
                                      delay_spread, settling_time, step_response)
from gtawid.io.models import write_models
from gtawid.report.analysis import analysis_markdown
from gtawid.workflows import analyze
from gtawid.core.model import Channel, MAModel, ModelSet, OutputModel
from gtawid.io.paper import load_paper


# --------------------------------------------------------------------------- inertia

def test_step_response_is_the_cumulative_kernel():
    # d = 2, M = 3: nothing for m = 0..2, then c1, c1 + c2, c1 + c2 + c3.
    s = step_response(Channel(2, 3, (0.5, 0.3, 0.2)))
    assert_allclose(s, [0, 0, 0, 0.5, 0.8, 1.0])


def test_settling_times_by_hand():
    # Monotone: 0, 0, 0, 0.5, 0.8, 1.0 (final 1.0). 63 %: first m with s >= 0.63 -> 4;
    # 95 %: |s - 1| <= 0.05 first and for good at m = 5. T = 0.5 s.
    s = step_response(Channel(2, 3, (0.5, 0.3, 0.2)))
    assert settling_time(s, 0.63, 0.5) == 2.0
    assert settling_time(s, 0.95, 0.5) == 2.5
    # Overshoot: 0, 0.7, 1.5, 1.0. The 63 % band |s - 1| <= 0.37 is entered at m = 1
    # (0.7), left at m = 2 (1.5) and re-entered for good at m = 3.
    over = np.array([0.0, 0.7, 1.5, 1.0])
    assert settling_time(over, 0.63, 1.0) == 3.0
    # Negative gain: same band around a negative final value.
    assert settling_time(-s, 0.63, 0.5) == 2.0
    assert np.isnan(settling_time(np.array([0.0, 1.0, 0.0]), 0.63, 0.5))


def test_channel_times_delays_and_paper_time_constants():
    m = MAModel({"depression": OutputModel({"current": Channel(4, 3, (0.5, 0.3, 0.2)),
                                            "arc_length": Channel(6, 1, (-0.4,))})})
    tc = {"depression": {"current": 4.0, "arc_length": 1.0}}
    ch = analyze_channels(m, period=0.5, torch_speed=2.0, time_constants=tc)["depression"]
    cur = ch.channels["current"]
    assert (cur.delay_s, cur.delay_mm) == (2.0, 4.0)     # 4 samples * 0.5 s * 2 mm/s
    # step at k = 0: 0 for m = 0..4, then 0.5, 0.8, 1.0 at m = 5, 6, 7
    assert (cur.t63_s, cur.t95_s) == (3.0, 3.5)
    d = cur.to_dict()
    assert (d["t63_after_delay_s"], d["t95_after_delay_s"]) == (1.0, 1.5)
    assert d["paper_time_constant_s"] == 4.0
    assert ch.channels["arc_length"].t95_s == 3.5        # order 1: full at m = d + 1


# --------------------------------------------------------------------------- zeros

def test_zeros_match_numpy_roots_and_solve_the_fir_polynomial():
    c = (0.5, -0.2, 0.3, 0.1)
    z = channel_zeros(Channel(0, 4, c))
    assert_allclose(np.sort_complex(z), np.sort_complex(np.roots(c)))
    # c1 + c2 z^-1 + c3 z^-2 + c4 z^-3 vanishes at every zero
    fir = lambda zz: sum(ck * zz ** -k for k, ck in enumerate(c))
    assert_allclose([fir(zz) for zz in z], 0, atol=1e-12)


def test_zero_outside_the_unit_circle_is_flagged_and_inside_is_not():
    # (z - 1.5)(z - 0.5) * 2 = 2 z^2 - 4 z + 1.5 -> c = (2, -4, 1.5)
    out = Channel(3, 3, tuple(2 * np.poly([1.5, 0.5])))
    # zeros 0.5 and -0.3 +- 0.2j, all inside
    inside = Channel(1, 4, tuple(np.real(np.poly([0.5, -0.3 + 0.2j, -0.3 - 0.2j]))))
    m = MAModel({"depression": OutputModel({"current": out, "arc_length": inside}),
                 "width": OutputModel({"current": inside, "arc_length": Channel(0, 1, (1.,))})})
    res = analyze_channels(m, 0.5, 2.0)
    dep = res["depression"]
    assert dep.channels["current"].nonminimum_phase
    assert_allclose(dep.channels["current"].to_dict()["outside_unit_circle"], [1.5])
    assert not dep.channels["arc_length"].nonminimum_phase
    assert dep.nonminimum_phase                    # any channel
    assert not res["width"].nonminimum_phase
    assert res["width"].channels["arc_length"].zeros.size == 0   # order 1: no zeros


def test_paper_depression_subsystem_is_nonminimum_phase():
    # Section 7: "the depression subsystem has zeros outside the unit circle".
    paper = load_paper()
    for m in [*paper.individual.values(), paper.general]:
        res = analyze_channels(m, paper.period, paper.torch_speed)
        assert res["depression"].nonminimum_phase


# --------------------------------------------------------------------------- delays

def _delays_model(d_cur: int, d_arc: int) -> MAModel:
    return one_output(current=Channel(d_cur, 1, (1.0,)), arc_length=Channel(d_arc, 1, (1.,)))


def test_delay_spread_over_individual_models():
    ms = ModelSet({"1": _delays_model(7, 13), "2": _delays_model(10, 21),
                   "3": _delays_model(10, 15), "general": _delays_model(9, 16)},
                  operating_point={})
    f = delay_spread(ms, period=0.5, torch_speed=2.0).frame.set_index("input")
    # current: 7, 10, 10 -> mean 9, population std sqrt(((-2)^2 + 1 + 1) / 3) = sqrt(2)
    assert f.loc["current", "min"] == 7 and f.loc["current", "max"] == 10
    assert f.loc["current", "mean"] == 9 and f.loc["current", "std"] == pytest.approx(2 ** .5)
    assert f.loc["current", "mean_s"] == 4.5 and f.loc["current", "mean_mm"] == 9.0
    assert f.loc["arc_length", "general"] == 16 and f.loc["arc_length", "n_models"] == 3


# --------------------------------------------------------------------------- the report

def test_report_from_the_model_file_alone(tmp_path):
    _, models, _ = simulated_case(tmp_path)
    rep = analyze(models, model="general")
    paper = load_paper()
    assert (rep.period, rep.torch_speed, rep.source) == (paper.period, paper.torch_speed,
                                                         "paper")
    d = json.loads(json.dumps(rep.to_dict(), allow_nan=False))
    out = d["models"]["general"]["outputs"]["depression"]
    ch = out["channels"]["current"]
    assert {"delay", "order", "delay_s", "t63_s", "t95_s", "zeros",
            "nonminimum_phase"} <= set(ch)
    assert isinstance(out["nonminimum_phase"], bool)
    assert ch["delay_s"] == ch["delay"] * paper.period
    assert ch["paper_time_constant_s"] == paper.time_constants[("depression", "current")]
    assert d["models"]["general"]["coupling"]["pairing"] == {"depression": "current",
                                                             "width": "arc_length"}
    assert d["models"]["general"]["why_ma"] == {}
    md = analysis_markdown(rep)
    heads = [line for line in md.splitlines() if line.startswith("## ")]
    assert heads == ["## Inertia", "## Delays", "## Nonminimum phase", "## Coupling",
                     "## Why MA"]
    assert "give STORE" in md.split("## Why MA")[1]
    assert set(rep.to_frame()["model"]) == {"general"} and len(rep.to_frame()) == 4


def test_report_with_store(tmp_path):
    store, models, _ = simulated_case(tmp_path)
    rep = analyze(models, store=store, model="all")
    assert rep.source == "store" and list(rep.models) == ["1", "2", "general"]
    pf = rep.prediction_frame()
    assert len(pf) == 3 * 2 * HORIZONS
    assert "| general | width |" in analysis_markdown(rep).split("## Why MA")[1]


def test_singular_gains_are_reported_not_fatal(tmp_path):
    ms = ModelSet({"general": MAModel({
        "depression": OutputModel({"current": Channel(1, 1, (1.0,)),
                                   "arc_length": Channel(1, 1, (2.0,))}),
        "width": OutputModel({"current": Channel(1, 1, (2.0,)),
                              "arc_length": Channel(1, 1, (4.0,))})})},
        operating_point={"current": 120.0, "arc_length": 3.0})
    path = write_models(tmp_path / "m.json", ms.to_dict())
    rep = analyze(path)
    assert rep.models["general"].coupling is None
    assert "singular" in rep.to_dict()["models"]["general"]["coupling"]["error"]
    assert "singular" in analysis_markdown(rep)
    assert isinstance(rep.models["general"].outputs["width"].channels["current"],
                      ChannelAnalysis)


def test_a_malformed_covariance_is_an_error_not_a_note(tmp_path):
    """It was turned into a coupling note before; a broken file must stop the analysis."""
    import json

    from gtawid.errors import DataFileError

    _, models, _ = simulated_case(tmp_path)
    doc = json.loads(models.read_text())
    out = doc["models"]["general"]["outputs"]["width"]
    out["parameters"] = out["parameters"][:-1]                 # drop arc_length[1]
    out["covariance"] = [row[:-1] for row in out["covariance"][:-1]]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(DataFileError) as err:
        analyze(bad, model="general")
    assert "'general'" in str(err.value) and "'arc_length'" in str(err.value)
