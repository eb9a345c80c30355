"""Tests of gtawid.io.paper: the paper's numbers load as printed, and bad TOML fails clearly.

Oracle: the values below are copied from a transcription of the paper (Zhang, Kovacevic
and Wu 1996; the sections named beside each), independently of experiments/paper1996.toml;
coefficient sums are recomputed here with numpy, and the relative gains of the printed
Phi with numpy's inverse.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from gtawid import INPUTS, OUTPUTS
from gtawid.errors import DataFileError
from gtawid.io.paper import DEFAULT_PATH, load_paper

# TRANSCRIPTION.md, "Table 2: individual models", verbatim rows:
# No. | d_i | d_l | M_i | M_l | b0 | b_i | b_l | phi_i | phi_l | sigma
TABLE2_DEPRESSION = """
| 1 | 7 | 13 | 11 | 1 | 8.00 | 3.3,0.6,4.2,0.1,0.9,1.0,4.9,0.4,3.2,2.0,6.0 | -0.32 | 0.31 | -0.32 | 1.29 |
| 2 | 10 | 21 | 11 | 1 | 8.37 | 5.2,0.8,0.8,1.3,-5.9,1.5,1.3,1.4,-0.2,5.1,-0.1 | 0.25 | 0.23 | 0.25 | 1.46 |
| 3 | 10 | 15 | 9 | 1 | 9.24 | 5.3,1.3,1.7,2.4,-0.5,3.2,1.4,1.1,5.2 | -0.75 | 0.22 | -0.75 | 1.62 |
| 4 | 10 | 15 | 13 | 1 | 9.63 | 3.2,-0.3,1.3,1.1,2.7,4.7,2.2,3.9,1.9,2.0,4.0,1.2,3.5 | -0.48 | 0.32 | -0.48 | 1.12 |
| 5 | 7 | 11 | 11 | 1 | 9.45 | 4.3,0.3,0.2,0.3,1.0,4.8,0.6,1.3,2.2,2.5,5.6 | -0.38 | 0.23 | -0.38 | 1.33 |
| 6 | 9 | 15 | 11 | 1 | 9.04 | 6.0,0.6,1.1,0.7,1.1,6.3,7.5,1.9,2.1,1.7,8.3 | -0.55 | 0.31 | -0.55 | 1.76 |
"""
TABLE2_WIDTH = """
| 1 | 17 | 11 | 8 | 1 | 146.3 | 0.318,0.156,0.297,-0.011,0.049,0.220,0.275,-0.114 | 4.54 | 1.17 | 4.54 | 10.33 |
| 2 | 16 | 16 | 3 | 1 | 134.9 | 0.331,0.259,0.419 | 5.19 | 1.01 | 5.19 | 13.06 |
| 3 | 15 | 11 | 2 | 1 | 150.6 | 0.378,0.297 | 4.06 | 0.66 | 4.06 | 16.09 |
| 4 | 16 | 17 | 3 | 1 | 145.2 | 0.272,0.181,0.440 | 4.46 | 0.89 | 4.46 | 9.19 |
| 5 | 15 | 15 | 2 | 1 | 137.8 | 0.416,0.426 | 5.59 | 0.84 | 5.59 | 11.34 |
| 6 | 13 | 12 | 9 | 1 | 140.9 | 0.286,0.183,0.210,0.251,0.091,0.240,0.187,0.108,0.190 | 5.12 | 1.75 | 5.12 | 13.44 |
"""
B11_SCALE = 1e-2  # "b11 is printed in units of 1e-2"

# TRANSCRIPTION.md, "Consistency check": rows whose printed coefficients do not sum to the
# printed phi (to rounding), and the corrections it gives (output, row, input, j, value).
KNOWN_MISMATCH = {("depression", "1"), ("depression", "2"), ("depression", "3"),
                  ("depression", "4"), ("depression", "6"), ("width", "1"), ("width", "3")}
CORRECTIONS = {("depression", "2"): ("current", 5, 5.9), ("depression", "3"): ("current", 5, 0.5),
               ("depression", "4"): ("current", 2, 0.3), ("depression", "6"): ("current", 7, 1.5)}
ROUNDING = 0.005  # the printed phi have two decimals


def printed_rows(output: str) -> dict[str, dict]:
    text = TABLE2_DEPRESSION if output == "depression" else TABLE2_WIDTH
    rows = {}
    for line in text.strip().splitlines():
        f = [c.strip() for c in line.strip("|").split("|")]
        rows[f[0]] = {"delay": (int(f[1]), int(f[2])), "order": (int(f[3]), int(f[4])),
                      "b0": float(f[5]), "b_i": [float(v) for v in f[6].split(",")],
                      "b_l": [float(f[7])], "phi": (float(f[8]), float(f[9])),
                      "sigma": float(f[10])}
    return rows


@pytest.fixture(scope="module")
def paper():
    return load_paper()


def test_process_constants_as_printed(paper):
    # TRANSCRIPTION.md "Process and experiment design (Sections 2, 4)"
    assert paper.operating_point == {"current": 120.0, "arc_length": 3.0}
    assert paper.permitted_range == {"current": (105.0, 135.0), "arc_length": (1.0, 5.0)}
    assert (paper.period, paper.samples, paper.torch_speed) == (0.5, 200, 2.0)
    assert paper.stripe_distance == 20.0
    assert paper.pixel_size == {"depression": 0.0436, "width": 0.05}
    assert paper.t95 == (4.0, 6.0) and paper.t95_ratio == (5.0, 15.0)
    assert paper.time_constants == {("depression", "current"): 4.0,
                                    ("depression", "arc_length"): 1.0,
                                    ("width", "current"): 2.0, ("width", "arc_length"): 1.0}
    # "h and b read zero for the first ~10 s (a little more, bead formation delay)"
    assert paper.unmeasured_start == 20.0 / 2.0 + paper.bead_formation_delay
    assert 10.0 < paper.unmeasured_start <= 11.0


def test_table1_conditions_as_printed(paper):
    # TRANSCRIPTION.md "Table 1": position, gap, argon flow, heat transfer, tip angle
    table1 = {"1": ("bead-on-plate", "none", 15.0, "normal", 30.0),
              "2": ("butt", "natural", 15.0, "normal", 30.0),
              "3": ("butt", "0.5 mm", 15.0, "normal", 30.0),
              "4": ("butt", "natural", "varying", "normal", 30.0),
              "5": ("butt", "natural", 15.0, "disturbed", 30.0),
              "6": ("butt", "natural", 15.0, "normal", 45.0)}
    keys = ("position", "gap", "argon_flow", "heat_transfer", "tip_angle")
    assert {k: tuple(c.to_dict()[f] for f in keys)
            for k, c in paper.conditions.items()} == table1


@pytest.mark.parametrize("output", OUTPUTS)
def test_table2_loaded_as_printed(paper, output):
    scale = B11_SCALE if output == "depression" else 1.0
    for k, want in printed_rows(output).items():
        row = paper.table2_row(output, k)
        assert (row.delay["current"], row.delay["arc_length"]) == want["delay"]
        assert (row.order["current"], row.order["arc_length"]) == want["order"]
        assert row.intercept == want["b0"] and row.sigma == want["sigma"]
        assert list(row.printed_coefficients["current"]) == want["b_i"]
        assert list(row.printed_coefficients["arc_length"]) == want["b_l"]
        assert row.scale == {"current": scale, "arc_length": 1.0}
        assert (row.printed_static_gain["current"],
                row.printed_static_gain["arc_length"]) == want["phi"]
        uncorrected = row.channel("current", corrected=False).coefficients
        np.testing.assert_allclose(uncorrected, np.array(want["b_i"]) * scale, rtol=1e-15)


def test_static_gain_mismatches_are_exactly_the_known_ones(paper):
    printed_off, corrected_off = set(), set()
    for output in OUTPUTS:
        scale = B11_SCALE if output == "depression" else 1.0
        for k, want in printed_rows(output).items():
            row = paper.table2_row(output, k)
            b = np.array(want["b_i"])
            assert row.coefficient_sum("current", corrected=False) == pytest.approx(
                b.sum() * scale, abs=1e-12)
            if abs(b.sum() * scale - want["phi"][0]) > ROUNDING + 1e-12:
                printed_off.add((output, k))
            if (output, k) in CORRECTIONS:
                inp, j, value = CORRECTIONS[(output, k)]
                b[j - 1] = value
            if abs(row.coefficient_sum("current") - want["phi"][0]) > ROUNDING + 1e-12:
                corrected_off.add((output, k))
            assert row.coefficient_sum("current") == pytest.approx(b.sum() * scale,
                                                                   abs=1e-12)
            # order-1 arc-length channels: the coefficient is the gain
            assert row.coefficient_sum("arc_length") == want["phi"][1]
    assert printed_off == KNOWN_MISMATCH
    # with the corrections applied only the rows without a known correction stay off
    assert corrected_off == KNOWN_MISMATCH - set(CORRECTIONS)
    assert paper.static_gain_rounding == ROUNDING


def test_corrections_kept_beside_printed_values_and_flagged(paper):
    for row in paper.table2:
        key = (row.output, row.experiment)
        got = {(c.input, c.j, c.value) for c in row.corrections}
        assert got == ({CORRECTIONS[key]} if key in CORRECTIONS else set())
        for c in row.corrections:
            assert c.printed == row.printed_coefficients[c.input][c.j - 1] and c.note
        assert row.corrected == (key in CORRECTIONS)
    flagged = {(r.output, r.experiment) for r in paper.table2 if r.flagged}
    # unresolved mismatches, the doubtful positive b12 of row 2 and the pieced-together
    # width delays of rows 1 and 2 are flagged too
    assert flagged == KNOWN_MISMATCH | {("width", "2")}
    b12 = paper.table2_row("depression", "2").flags
    assert [f.field for f in b12] == ["coefficients_arc_length"] and "+0.25" in b12[0].note
    assert paper.table2_frame().shape[0] == 12


def test_individual_models_use_corrected_table2(paper):
    assert sorted(paper.individual) == ["1", "2", "3", "4", "5", "6"]
    for k, model in paper.individual.items():
        assert model.experiments == (k,)
        for o in OUTPUTS:
            row = paper.table2_row(o, k)
            m = model.outputs[o]
            assert m.intercept == row.intercept and m.sigma == row.sigma
            assert m.channels["current"] == row.channel("current")
            assert [c.delay for c in m.channels.values()] == [row.delay[i] for i in INPUTS]
    assert paper.individual["2"].outputs["depression"].channels["current"].coefficients[4] \
        == pytest.approx(0.059)
    np.testing.assert_allclose(paper.individual["6"].static_gain(),
                               [[0.313, -0.55], [1.746, 5.12]], atol=1e-12)


def test_general_model_eq8(paper):
    # TRANSCRIPTION.md "Eq. 8": structure, legible coefficients and sigma
    g = paper.general.outputs
    assert [(c.delay, c.order) for c in g["depression"].channels.values()] == [(9, 13), (16, 1)]
    assert [(c.delay, c.order) for c in g["width"].channels.values()] == [(15, 6), (16, 1)]
    b11 = g["depression"].channels["current"].coefficients
    legible = {1: 0.0364, 2: 0.0107, 3: 0.0214, 4: 0.0064, 5: 0.0075, 6: 0.0318,
               7: 0.0240, 8: 0.0406, 10: 0.0120, 12: 0.0175}
    assert {j: b11[j - 1] for j in legible} == legible
    b21 = g["width"].channels["current"].coefficients
    assert [b21[j] for j in (0, 1, 3, 4, 5)] == [0.3648, 0.1819, 0.1632, 0.0564, 0.2155]
    assert g["depression"].channels["arc_length"].coefficients == (-0.3845,)
    assert g["width"].channels["arc_length"].coefficients == (4.17,)
    assert paper.general_sigma == {"depression": 1.2002, "width": 9.193}
    assert all(m.intercept == 0.0 for m in g.values())
    assert paper.general.experiments == tuple("123456")
    ill = {(i.input, i.j): i for i in paper.general_illegible}
    assert set(ill) == {("current", 9), ("current", 11), ("current", 13), ("current", 3)}
    assert [i.printed for i in paper.general_illegible] == ["0.0?49", "0.022?", "0.0???",
                                                            "0.?600"]
    for item, coefs in zip(paper.general_illegible, (b11, b11, b11, b21)):
        assert coefs[item.j - 1] == item.value and item.note
        pattern = item.printed.replace(".", r"\.").replace("?", r"\d")
        assert re.fullmatch(pattern, f"{item.value:.4f}")
    # "the Eq. 8 coefficient sums (phi11 about 0.28-0.31, phi21 about 1.14-1.44)"
    phi = paper.general.static_gain()
    assert 0.28 <= phi[0, 0] <= 0.31 and 1.14 <= phi[1, 0] <= 1.45


def test_section7_printed_gains_and_rga(paper):
    phi = np.array([[0.0984, -0.3845], [0.4060, 4.1700]])
    np.testing.assert_array_equal(paper.printed_static_gain, phi)
    np.testing.assert_array_equal(paper.printed_rga, [[0.72, 0.28], [0.28, 0.72]])
    rga = phi * np.linalg.inv(phi).T  # Bristol: lambda_ij = phi_ij (Phi^-1)_ji
    assert rga[0, 0] == pytest.approx(0.7244, abs=5e-5)
    assert np.abs(rga - paper.printed_rga).max() <= paper.rga_rounding
    assert paper.pairing == {"depression": "current", "width": "arc_length"}
    assert not paper.printed_static_gain.flags.writeable


def test_seam_profiles_follow_fig6_and_sec83_directions(paper):
    assert sorted(paper.seam) == ["4", "5"]
    flow = paper.seam["4"]
    assert flow.variable == "argon_flow" and flow.reference == 15.0
    x = np.linspace(0, 200, 401)
    assert flow.at(x).min() == 5.0 and flow.at(x).max() == 15.0  # Fig. 6: ~5..15 l/min
    # Sec. 8.3: less argon -> depression decreases, width increases slightly
    assert flow.sensitivity["depression"].intercept > 0
    assert flow.sensitivity["width"].intercept < 0
    heat = paper.seam["5"]
    assert heat.reference == 1.0 and heat.at(x).max() == 1.0
    assert all(heat.sensitivity[o].intercept < 0 for o in OUTPUTS)
    assert "ASSUMPTION" in flow.note and "ASSUMPTION" in heat.note


def test_default_is_cached_and_explicit_path_loads_the_same(paper):
    assert load_paper() is paper
    other = load_paper(DEFAULT_PATH)
    assert other is not paper and other.table2_frame().equals(paper.table2_frame())


# ------------------------------------------------------------------ bad files

def edited(tmp_path: Path, old: str, new: str) -> Path:
    """A copy of the paper TOML with the single occurrence of ``old`` replaced."""
    text = DEFAULT_PATH.read_text()
    assert text.count(old) == 1, old
    p = tmp_path / "paper1996.toml"
    p.write_text(text.replace(old, new))
    return p


ROW4 = '[[table2.depression]]\nexperiment = "4"\ndelay_current = 10\n'


@pytest.mark.parametrize("old, new, message", [
    (ROW4, ROW4.replace("= 10", "= -1"),
     "paper1996.toml: table2.depression[3].delay_current must be an int >= 0, got -1"),
    (ROW4, ROW4.replace("= 10", '= "10"'),
     "paper1996.toml: table2.depression[3].delay_current must be an int >= 0, got '10'"),
    (ROW4, ROW4.replace("delay_current = 10\n", ""),
     "paper1996.toml: table2.depression[3].delay_current is missing (expected an int >= 0)"),
    ("period = 0.5 ", 'period = "half" ',
     "paper1996.toml: process.period must be a number > 0 (s), got 'half'"),
    ("sigma = 1.12\n", "sigma = 0.0\n",
     "paper1996.toml: table2.depression[3].sigma must be a number > 0, got 0.0"),
    ("intercept = 9.63\n", "intercept = true\n",
     "paper1996.toml: table2.depression[3].intercept must be a number, got True"),
    ("2.0, 4.0, 1.2, 3.5]", "2.0, 4.0, 1.2]",
     "table2.depression[3].coefficients_current must be a list of numbers of length 13"),
    ('printed = 7.5, value = 1.5', 'printed = 7.4, value = 1.5',
     "table2.depression[5].corrections[0].printed must be coefficients_current[6] = 7.5"),
    ('experiment = "6"\ndelay_current = 13', 'experiment = "5"\ndelay_current = 13',
     "table2.width must be one row for each experiment 1, 2, 3, 4, 5, 6"),
    ("value = 0.0449", "value = 0.0349",
     "general.depression.illegible[0].value must be coefficients_current[8] = 0.0449"),
    ('format = "gtawid.paper/1"', 'format = "gtawid.paper/2"',
     "paper1996.toml: format must be 'gtawid.paper/1', got 'gtawid.paper/2'"),
    ("[seam.5]", "[seam.7]", "paper1996.toml: seam.7 must be an experiment of [conditions]"),
    ("gain = 0.02 ", "gain = 0.2 ", "seam.4.sensitivity.depression.gain must be small enough"),
    ("current = [105.0, 135.0]", "current = [135.0, 105.0]",
     "process.permitted_range.current must be [low, high] with low < high"),
])
def test_bad_field_names_file_field_and_expectation(tmp_path, old, new, message):
    with pytest.raises(DataFileError) as err:
        load_paper(edited(tmp_path, old, new))
    assert message in str(err.value)
    assert "\n" not in str(err.value)


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(DataFileError, match="no such file"):
        load_paper(tmp_path / "absent.toml")
    bad = tmp_path / "broken.toml"
    bad.write_text("[process\nperiod = 0.5\n")
    with pytest.raises(DataFileError, match="broken.toml: not valid TOML"):
        load_paper(bad)


def test_cached_paper_containers_are_read_only():
    # load_paper() hands every caller the same cached object: a caller writing into
    # one of its dicts (e.g. paper.operating_point["current"] = 130) changed it for all.
    paper = load_paper()
    for mapping in (paper.operating_point, paper.permitted_range, paper.pixel_size,
                    paper.time_constants, paper.conditions, paper.individual,
                    paper.general_sigma, paper.pairing, paper.seam,
                    paper.seam["4"].sensitivity, paper.table2[0].delay,
                    paper.table2[0].printed_coefficients):
        with pytest.raises(TypeError):
            mapping[next(iter(mapping))] = None
    with pytest.raises(AttributeError):
        paper.table2.append(paper.table2[0])
    with pytest.raises(ValueError):
        paper.printed_static_gain[0, 0] = 1.0
    assert load_paper().operating_point == {"current": 120.0, "arc_length": 3.0}
    assert json.loads(json.dumps(dict(paper.operating_point))) == dict(paper.operating_point)
