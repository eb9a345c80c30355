"""Tests of gtawid.report.reproduction: Table 2 and Eq. 8 set beside the paper.

Oracle: the paper's own models (``paper.individual`` and ``paper.general``) reported
against the paper must agree with themselves everywhere except where the printed static
gains phi disagree with the printed coefficients. Those sums are recomputed here from the
coefficients as read from the paper's Table 2 (written out below, with the corrections of
its misprints that the transcription gives), independently of
experiments/paper1996.toml; Eq. 8 is written out by hand.
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from helpers import paper_model_set

from gtawid.errors import AnalysisError, GtawidError
from gtawid.core.model import Channel, MAModel, ModelSet, OutputModel
from gtawid.io.paper import load_paper
from gtawid.report.reproduction import equation, general_frame, reproduction_report, table2_frame
from gtawid.report.tables import render

# TRANSCRIPTION.md, Table 2: b11 (printed x1e-2) and b21 per experiment 1..6, as printed.
B_CURRENT = {
    "depression": [[3.3, 0.6, 4.2, 0.1, 0.9, 1.0, 4.9, 0.4, 3.2, 2.0, 6.0],
                   [5.2, 0.8, 0.8, 1.3, -5.9, 1.5, 1.3, 1.4, -0.2, 5.1, -0.1],
                   [5.3, 1.3, 1.7, 2.4, -0.5, 3.2, 1.4, 1.1, 5.2],
                   [3.2, -0.3, 1.3, 1.1, 2.7, 4.7, 2.2, 3.9, 1.9, 2.0, 4.0, 1.2, 3.5],
                   [4.3, 0.3, 0.2, 0.3, 1.0, 4.8, 0.6, 1.3, 2.2, 2.5, 5.6],
                   [6.0, 0.6, 1.1, 0.7, 1.1, 6.3, 7.5, 1.9, 2.1, 1.7, 8.3]],
    "width": [[0.318, 0.156, 0.297, -0.011, 0.049, 0.220, 0.275, -0.114],
              [0.331, 0.259, 0.419], [0.378, 0.297], [0.272, 0.181, 0.440],
              [0.416, 0.426],
              [0.286, 0.183, 0.210, 0.251, 0.091, 0.240, 0.187, 0.108, 0.190]]}
SCALE = {"depression": 1e-2, "width": 1.0}
# The corrections of TRANSCRIPTION.md: (experiment, 1-based j) -> value, depression only.
CORRECTIONS = {(2, 5): 5.9, (3, 5): 0.5, (4, 2): 0.3, (6, 7): 1.5}
PRINTED_PHI_CURRENT = {"depression": [0.31, 0.23, 0.22, 0.32, 0.23, 0.31],
                       "width": [1.17, 1.01, 0.66, 0.89, 0.84, 1.75]}
PRINTED_ARC = {"depression": [-0.32, 0.25, -0.75, -0.48, -0.38, -0.55],   # b12 = phi12
               "width": [4.54, 5.19, 4.06, 4.46, 5.59, 5.12]}             # b22 = phi22
# Rows whose coefficient sum does not give the printed phi to rounding (0.005), as listed
# in TRANSCRIPTION.md: depression row 1 (0.266 vs 0.31), width rows 1 (1.19 vs 1.17) and
# 3 (0.675 vs 0.66).
KNOWN_MISMATCHES = {("depression", "1"), ("width", "1"), ("width", "3")}


def corrected_sum(output: str, row: int) -> float:
    values = [CORRECTIONS.get((row, j), v) if output == "depression" else v
              for j, v in enumerate(B_CURRENT[output][row - 1], 1)]
    return math.fsum(values) * SCALE[output]


@pytest.fixture(scope="module")
def paper():
    return load_paper()


@pytest.fixture(scope="module")
def report(paper):
    return reproduction_report(paper_model_set(paper), paper)


@pytest.mark.parametrize("output", ["depression", "width"])
def test_paper_against_itself_differs_only_in_the_known_phi(report, output):
    df = report.table2[output]
    assert df.experiment.tolist() == ["1", "2", "3", "4", "5", "6"]
    # Every fitted column equals its printed twin (structure, b0, sigma, coefficients) ...
    twins = [c for c in df.columns if f"{c}_paper" in df.columns and not c.startswith("phi")]
    assert len(twins) == 8
    for c in twins:
        assert df[c].tolist() == df[f"{c}_paper"].tolist(), c
    # ... the printed phi are the paper's ...
    assert df.phi_current_paper.tolist() == PRINTED_PHI_CURRENT[output]
    assert df.phi_arc_length_paper.tolist() == PRINTED_ARC[output]
    # ... the arc-length channels have one coefficient, the printed phi itself ...
    assert (df.phi_arc_length_diff == 0).all()
    # ... and the current's difference is the coefficient sum minus the printed phi.
    expected = [corrected_sum(output, k) - PRINTED_PHI_CURRENT[output][k - 1]
                for k in range(1, 7)]
    assert df.phi_current_diff.tolist() == pytest.approx(expected, abs=1e-12)
    off = {(output, e) for e, d in zip(df.experiment, expected) if abs(d) > 0.005}
    assert off == {m for m in KNOWN_MISMATCHES if m[0] == output}


def test_known_mismatch_sizes(report):
    dep, wid = report.table2["depression"], report.table2["width"]
    assert dep.phi_current_diff[0] == pytest.approx(0.266 - 0.31, abs=1e-12)
    assert wid.phi_current_diff[0] == pytest.approx(1.190 - 1.17, abs=1e-12)
    assert wid.phi_current_diff[2] == pytest.approx(0.675 - 0.66, abs=1e-12)


def test_general_model_against_eq8(report, paper):
    g = report.general
    assert list(zip(g.output, g.input)) == [("depression", "current"),
                                           ("depression", "arc_length"),
                                           ("width", "current"), ("width", "arc_length")]
    for c in ("d", "M", "phi", "sigma"):
        assert g[c].tolist() == g[f"{c}_paper"].tolist(), c
    # Eq. 8 (TRANSCRIPTION.md): d11 9, M11 13, d12 16, d21 15, M21 6, d22 16; sigma 1.2002,
    # 9.193. phi: the coefficient sums with the documented fills of the illegible digits.
    assert g.d.tolist() == [9, 16, 15, 16] and g.M.tolist() == [13, 1, 6, 1]
    assert g.sigma.tolist() == [1.2002, 1.2002, 9.193, 9.193]
    assert g.phi.tolist() == pytest.approx([0.2864, -0.3845, 1.4418, 4.17], abs=1e-12)
    # The printed Section 7 Phi does not match the Eq. 8 sums for the current column.
    printed = paper.printed_static_gain
    assert abs(g.phi[0] - printed[0, 0]) > 0.15 and abs(g.phi[2] - printed[1, 0]) > 1.0
    assert (g.phi[1], g.phi[3]) == pytest.approx((printed[0, 1], printed[1, 1]))


def test_a_different_fit_shows_its_own_values(paper):
    ms = paper_model_set(paper)
    one = ms.models["1"]
    dep = replace(one.outputs["depression"],
                  channels={"current": Channel(5, 2, (0.1, 0.05)),
                            "arc_length": Channel(13, 1, (-0.3,))}, intercept=7.5, sigma=2.0)
    models = {**ms.models, "1": MAModel({"depression": dep, "width": one.outputs["width"]},
                                        ("1",))}
    df = table2_frame(ModelSet(models, ms.operating_point), paper, "depression")
    row = df.iloc[0]
    assert (row.d_current, row.d_current_paper, row.M_current, row.M_current_paper) == \
        (5, 7, 2, 11)
    assert row.phi_current == pytest.approx(0.15)
    assert row.phi_current_diff == pytest.approx(0.15 - 0.31)
    assert row.phi_arc_length_diff == pytest.approx(-0.3 + 0.32)
    assert (row.b0, row.b0_paper, row.sigma, row.sigma_paper) == (7.5, 8.0, 2.0, 1.29)
    assert row.c_current == (0.1, 0.05) and len(row.c_current_paper) == 11


def test_equation_eq8_width_by_hand(paper):
    assert equation(paper.general.outputs["width"], "width") == (
        "b'(k) = 0.3648 i(k-15-1) + 0.1819 i(k-15-2) + 0.46 i(k-15-3) + 0.1632 i(k-15-4)"
        " + 0.0564 i(k-15-5) + 0.2155 i(k-15-6) + 4.17 l(k-16-1) + e(k)")


def test_equation_signs_digits_and_other_names():
    m = OutputModel({"current": Channel(0, 2, (-1.23456, 0.0)),
                     "gas": Channel(3, 1, (-2e-5,))})
    assert equation(m, "depression", digits=2) == \
        "h'(k) = -1.2 i(k-0-1) + 0 i(k-0-2) - 2e-05 gas(k-3-1) + e(k)"
    assert equation(m, "temperature").startswith("temperature'(k) = -1.235 i(k-0-1)")


def test_report_equations_and_markdown(report, paper):
    assert report.equations == report.paper_equations
    assert report.paper_equations["width"] == equation(paper.general.outputs["width"],
                                                       "width")
    md = report.to_markdown()
    assert md.startswith("# Table 2 and Eq. 8 reproduced\n")
    for part in ("## Table 2, depression subsystem", "## Table 2, width subsystem",
                 "## Eq. 8, the general model", "    " + report.equations["depression"]):
        assert part in md, part
    assert "c_current" not in md        # the coefficient lists go to the CSV only
    assert render(report.general, "md") in md


EXPECTED_FILES = sorted([f"table2_{o}.{e}" for o in ("depression", "width")
                         for e in ("csv", "md", "tex")] + ["reproduction.md"])


def test_write_seven_files_and_refuse_overwrite(report, tmp_path):
    out = tmp_path / "out"
    written = report.write(out)
    assert sorted(p.name for p in written) == EXPECTED_FILES
    assert sorted(p.name for p in out.iterdir()) == EXPECTED_FILES
    assert (out / "reproduction.md").read_text() == report.to_markdown()
    assert (out / "table2_width.csv").read_text() == render(report.table2["width"], "csv")
    assert (out / "table2_depression.tex").read_text().startswith("\\begin{table}")
    with pytest.raises(GtawidError, match="exists; use --force"):
        report.write(out)
    assert report.write(out, force=True) == written


def test_write_checks_every_file_before_writing_any(report, tmp_path):
    (tmp_path / "reproduction.md").write_text("mine")
    with pytest.raises(GtawidError, match="reproduction.md exists"):
        report.write(tmp_path)
    assert [p.name for p in tmp_path.iterdir()] == ["reproduction.md"]
    assert (tmp_path / "reproduction.md").read_text() == "mine"


def test_without_general_model(paper):
    ms = ModelSet({k: paper.individual[k] for k in ("2", "5")}, paper.operating_point)
    rep = reproduction_report(ms, paper)
    assert rep.general is None and rep.equations == {}
    assert rep.table2["width"].experiment.tolist() == ["2", "5"]
    assert "Eq. 8" not in rep.to_markdown().split("\n", 1)[1]
    with pytest.raises(AnalysisError, match="no general model"):
        general_frame(ms, paper)


def test_no_table2_experiment_is_an_error(paper):
    ms = ModelSet({"weld-a": paper.individual["1"]}, paper.operating_point)
    with pytest.raises(AnalysisError, match="no fitted model of output 'depression'"):
        reproduction_report(ms, paper)
