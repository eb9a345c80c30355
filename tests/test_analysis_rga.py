"""Tests of gtawid.analysis.rga: a gain matrix's or a model's RGA analysis, the pairing and
Niederlinski's warnings, --phi parsing, and run_rga's intervals from a models file.

Oracles: the paper's printed Phi -> Lambda pair and pairing (Section 7, via
:func:`gtawid.io.paper.load_paper`, which reads experiments/paper1996.toml, transcribed
from the paper's Section 7); 2x2 cases worked by hand (algebra in the tests); a 3x3
permuted diagonal; non-square Phi by the pseudo-inverse in closed form (numpy's solve) and
by hand. The functions of a gain matrix alone are tested in test_analysis_gains.py,
the intervals in test_analysis_uncertainty.py.

:func:`helpers.simulated_case` (also used by the analysis and CLI tests) writes a store of
simulated welds and a ``models.json`` fitted on it with :func:`gtawid.ident.fit.fit_output`.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import re
import warnings

import numpy as np
import pytest
from helpers import fit_models, simulate, simulated_case
from numpy.testing import assert_allclose

from gtawid import OUTPUTS
from gtawid.errors import AnalysisError, DataFileError, GtawidWarning
from gtawid.io.models import load_models, read_parameter_covariances
from gtawid.analysis.gains import niederlinski_index, normalized_gain

from gtawid.io.paper import load_paper
from gtawid.analysis.rga import analyze_gains, analyze_model, parse_phi
from gtawid.workflows import run_rga
from gtawid.io.store import write_experiments


# --------------------------------------------------------------------------- the paper

def test_paper_printed_phi_gives_printed_lambda_and_pairing():
    paper = load_paper()
    r = analyze_gains(paper.printed_static_gain)
    # Section 7: Lambda = [[0.72, 0.28], [0.28, 0.72]] as printed, 0.7244 from the Phi.
    assert_allclose(r.rga, paper.printed_rga, atol=paper.rga_rounding)
    assert round(r.rga[0, 0], 4) == 0.7244
    assert r.pairing == paper.pairing == {"depression": "current", "width": "arc_length"}
    assert round(r.coupling, 2) == 0.28
    # 2x2, diagonal pairing: NI = det / (phi11 phi22) = 1 / lambda11.
    assert r.niederlinski == pytest.approx(1 / r.rga[0, 0])
    assert not r.pseudo_inverse


# --------------------------------------------------------------------------- by hand

def test_hand_computed_2x2_diagonal():
    # Phi = [[a, b], [c, d]] = [[2, 1], [1, 1]]: D = ad - bc = 1,
    # lambda11 = ad / D = 2, lambda12 = -bc / D = -1; rows and columns sum to 1.
    r = analyze_gains(np.array([[2.0, 1.0], [1.0, 1.0]]))
    assert_allclose(r.rga, [[2.0, -1.0], [-1.0, 2.0]], atol=1e-12)
    assert r.pairing == {"depression": "current", "width": "arc_length"}
    assert r.niederlinski == pytest.approx(1 / 2)    # D / (a d) = 1 / 2
    assert r.coupling == pytest.approx(1.0)          # |lambda12|


def test_hand_computed_2x2_off_diagonal_pairing_and_niederlinski_sign():
    # Phi = [[1, 2], [3, 4]]: D = -2, lambda11 = 4 / -2 = -2, lambda12 = -6 / -2 = 3.
    # Bristol: pair on the positive 3s (current -> width, arc_length -> depression).
    # Columns swapped so the pairs are diagonal: [[2, 1], [4, 3]], det 2, diag 2 * 3,
    # NI = 2 / 6 = 1/3 (the plain det / (phi12 phi21) = -2 / 6 would have the wrong sign).
    phi = np.array([[1.0, 2.0], [3.0, 4.0]])
    r = analyze_gains(phi)
    assert_allclose(r.rga, [[-2.0, 3.0], [3.0, -2.0]], atol=1e-12)
    assert r.pairing == {"depression": "arc_length", "width": "current"}
    assert r.niederlinski == pytest.approx(1 / 3)
    assert niederlinski_index(phi, [(0, 0), (1, 1)]) == pytest.approx(-2 / 4)


def test_3x3_pairing_finds_a_permuted_diagonal():
    # Columns of a diagonally dominant matrix permuted: the pairing must undo it.
    base = np.array([[3.0, 0.4, 0.2], [0.3, 2.0, 0.5], [0.1, 0.6, 4.0]])
    perm = [2, 0, 1]
    phi = base[:, perm]                       # column j of phi is input perm[j] of base
    r = analyze_gains(phi, inputs=IN3, outputs=OUT3)
    want = {o: IN3[perm.index(i)] for i, o in enumerate(OUT3)}
    assert r.pairing == want
    assert r.niederlinski == pytest.approx(np.linalg.det(base) / np.prod(np.diag(base)))


def test_non_square_uses_pseudo_inverse():
    """A wide Phi (2 outputs, 3 inputs, full row rank): Lambda = Phi o pinv(Phi)' with the
    pseudo-inverse written in closed form, pinv = Phi' (Phi Phi')^-1, so Lambda =
    Phi o ((Phi Phi')^-1 Phi) (numpy's solve, not pinv), to 1e-12; its rows sum to 1
    (Phi pinv(Phi) = I). Two cases by hand: Phi = [[1, 0, 0], [0, 2, 0]] has pinv
    [[1, 0], [0, 1/2], [0, 0]], so Lambda = [[1, 0, 0], [0, 1, 0]]; Phi = [[1, 1, 0],
    [0, 1, 1]] has Phi Phi' = [[2, 1], [1, 2]], (Phi Phi')^-1 Phi = [[2, 1, -1],
    [-1, 1, 2]] / 3, so Lambda = [[2, 1, 0], [0, 1, 2]] / 3 (columns sum to 2/3: the
    column sums are not 1 for a wide Phi, the total is its rank 2)."""
    phi = np.array([[1.0, 0.5, 0.2], [0.3, 2.0, 0.1]])      # 2 outputs, 3 inputs
    r = analyze_gains(phi, inputs=("a", "b", "c"))
    assert r.pseudo_inverse
    assert_allclose(r.rga, phi * np.linalg.solve(phi @ phi.T, phi), rtol=1e-12, atol=1e-15)
    assert_allclose(r.rga.sum(axis=1), 1.0, rtol=1e-12)
    assert r.pairing == {"depression": "a", "width": "b"}
    hand = analyze_gains(np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0]]), inputs=("a", "b", "c"))
    assert_allclose(hand.rga, [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], atol=1e-12)
    assert hand.pairing == {"depression": "a", "width": "b"}
    mixed = analyze_gains(np.array([[1.0, 1.0, 0.0], [0.0, 1.0, 1.0]]), inputs=("a", "b", "c"))
    assert_allclose(mixed.rga, np.array([[2.0, 1.0, 0.0], [0.0, 1.0, 2.0]]) / 3, atol=1e-12)
    assert_allclose(mixed.rga.sum(axis=1), 1.0, rtol=1e-12)
    assert_allclose(mixed.rga.sum(axis=0), 2 / 3, rtol=1e-12)
    assert mixed.pairing == {"depression": "a", "width": "c"}   # the 2/3s


def test_tall_non_square_uses_pseudo_inverse():
    """A tall Phi (3 outputs, 2 inputs, full column rank): pinv = (Phi'Phi)^-1 Phi' in
    closed form, so Lambda = Phi o (Phi (Phi'Phi)^-1) (numpy's solve, not pinv), to 1e-12;
    its columns sum to 1 (pinv(Phi) Phi = I). By hand, the transpose of the wide case:
    Phi = [[1, 0], [1, 1], [0, 1]] gives Lambda = [[2, 0], [1, 1], [0, 2]] / 3."""
    phi = np.array([[1.0, 0.3], [0.5, 2.0], [0.2, 0.1]])
    r = analyze_gains(phi, inputs=("a", "b"), outputs=OUT3)
    assert r.pseudo_inverse
    assert_allclose(r.rga, phi * np.linalg.solve(phi.T @ phi, phi.T).T, rtol=1e-12,
                    atol=1e-15)
    assert_allclose(r.rga.sum(axis=0), 1.0, rtol=1e-12)
    mixed = analyze_gains(np.array([[1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]), inputs=("a", "b"),
                          outputs=OUT3)
    assert_allclose(mixed.rga, np.array([[2.0, 0.0], [1.0, 1.0], [0.0, 2.0]]) / 3, atol=1e-12)
    assert_allclose(mixed.rga.sum(axis=0), 1.0, rtol=1e-12)
    assert mixed.pairing == {"x": "a", "z": "b"}
    assert np.isnan(r.niederlinski)
    assert r.to_dict()["pseudo_inverse"] is True


IN3, OUT3 = ("a", "b", "c"), ("x", "y", "z")


def test_no_positive_pairing_warns():
    # Every one of the 6 assignments of this RGA holds a negative relative gain
    # (rows: [-0.08, -0.13, 1.21], [1.76, 1.52, -2.28], [-0.68, -0.39, 2.07]).
    phi = np.array([[0.6, 0.1, 0.2], [0.5, 0.9, 0.2], [0.3, 1.4, 0.3]])
    with pytest.warns(GtawidWarning, match="no pairing has all relative gains positive"):
        r = analyze_gains(phi, inputs=IN3, outputs=OUT3)
    lam = r.rga
    assert all(min(lam[i, j] for i, j in enumerate(p)) < 0
               for p in itertools.permutations(range(3)))


def test_negative_niederlinski_warns():
    # Bristol picks x-a, y-c, z-b (relative gains 24.9, 1.0, 2.1). With the columns
    # reordered a, c, b the pairs are diagonal; NI = det / product of the diagonal.
    phi = np.array([[-0.8, 0.8, -0.6], [0.6, -1.5, 0.1], [1.6, -0.6, 1.7]])
    with pytest.warns(GtawidWarning, match="Niederlinski index -1.67 < 0"):
        r = analyze_gains(phi, inputs=IN3, outputs=OUT3)
    assert r.pairing == {"x": "a", "y": "c", "z": "b"}
    p = phi[:, [0, 2, 1]]
    assert r.niederlinski == pytest.approx(np.linalg.det(p) / np.prod(np.diag(p)))


@pytest.mark.parametrize("text", ["", "1,2;3", "a,b;c,d", "1,2;3,nan", "1;;2"])
def test_parse_phi_rejects_malformed(text):
    with pytest.raises(AnalysisError, match="--phi"):
        parse_phi(text)


# --------------------------------------------------------------------------- uncertainty


# --------------------------------------------------------------------------- files

def test_run_rga_from_models_file_with_covariance(tmp_path):
    store, models, exps = simulated_case(tmp_path)
    assert run_rga(models, model="general").intervals == ()   # delta only when asked
    r = run_rga(models, model="general", intervals=["delta"])
    fitted = load_models(models).models["general"]
    assert_allclose(r.static_gain, fitted.static_gain())
    assert r.interval("delta") is not None and r.interval("bootstrap") is None
    params = read_parameter_covariances(models)["general"]
    var = params["width"][1][-1, -1]          # arc_length[1] is the last parameter
    assert r.interval("delta").static_gain_se[1, 1] == pytest.approx(np.sqrt(var))
    d = r.to_dict()
    assert {"static_gain", "rga", "inputs", "outputs", "pairing", "niederlinski"} <= set(d)
    assert d["pairing"] == {"depression": "current", "width": "arc_length"}
    sig = [fitted.outputs[o].sigma for o in OUTPUTS]
    assert_allclose(r.static_gain_normalized,
                    normalized_gain(r.static_gain, [15.0, 2.0], sig))
    table = run_rga(models, model="all")
    assert list(table.to_frame()["model"]) == ["1", "2", "general"]
    assert len(table.to_dict()["models"]) == 3


def test_run_rga_bootstrap_refits_the_store(tmp_path):
    store, models, _ = simulated_case(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("error", GtawidWarning)   # the refit reproduces the models
        a = run_rga(models, model="1", bootstrap=30, seed=4, store=store)
    b = run_rga(models, model="1", bootstrap=30, seed=4, store=store)
    ia, ib = a.interval("bootstrap"), b.interval("bootstrap")
    assert ia.n_replicates == 30 and np.array_equal(ia.rga_low, ib.rga_low)
    assert a.to_frame().filter(like="_boot").shape[1] == 4


def test_run_rga_errors(tmp_path):
    store, models, _ = simulated_case(tmp_path)
    with pytest.raises(AnalysisError, match="--model 'nope' is not in the models file"):
        run_rga(models, model="nope")
    with pytest.raises(AnalysisError, match="--bootstrap needs STORE"):
        run_rga(models, bootstrap=10)
    with pytest.raises(AnalysisError, match="give a models file"):
        run_rga(None)
    with pytest.raises(AnalysisError, match="--level must be a number in \\(0, 1\\), got 1.5"):
        run_rga(models, level=1.5)
    with pytest.raises(AnalysisError, match="--inputs must give 3 distinct names"):
        run_rga(phi="1,2,3;4,5,6", inputs=["a", "b"])  # any size is fine, not the names
    bad = json.loads(models.read_text())
    bad["models"]["general"]["outputs"]["width"]["covariance"] = [[1.0]]
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    with pytest.raises(DataFileError, match=r"width.covariance: expected a 5x5 matrix"):
        run_rga(tmp_path / "bad.json")
    bad["models"]["general"]["outputs"]["width"]["format"] = "x"
    (tmp_path / "v2.json").write_text(json.dumps({**bad, "format": "gtawid.models/2"}))
    with pytest.raises(DataFileError, match="format is 'gtawid.models/2'"):
        run_rga(tmp_path / "v2.json")


def test_parameters_must_match_the_channels(tmp_path):
    _, models, _ = simulated_case(tmp_path)
    m = load_models(models).models["general"]
    names, cov = read_parameter_covariances(models)["general"]["depression"]
    params = {"depression": (names[:-1], cov[:-1, :-1]),
              "width": read_parameter_covariances(models)["general"]["width"]}
    with pytest.raises(DataFileError, match="parameters name 0 coefficients of 'arc_length'"):
        analyze_model(m, "general", parameters=params)


@pytest.mark.parametrize("key, value, fragment", [
    ("parameters", 5, "depression.parameters: expected a list of parameter names, got 5"),
    ("parameters", [1, 2], "depression.parameters: expected a list of parameter names"),
    ("covariance", 5, "depression.covariance: expected a 6x6 matrix (a list of 6 lists "
                      "of 6 numbers) matching 'parameters', got 5"),
    ("covariance", [[1.0]], "depression.covariance: expected a 6x6 matrix"),
    ("covariance", [[1.0] * 6] * 5 + [[1.0] * 5], "got 6 rows of length 5, 6"),
    ("covariance", [["x"] * 6] * 6, "depression.covariance[0][0]: expected a number, "
                                    "got 'x'"),
    ("covariance", [[True] * 6] * 6, "expected a number, got True"),
    ("covariance", "NAN", "depression.covariance: values must be finite, got nan at "
                          "[2][3]"),
])
def test_malformed_parameters_or_covariance_name_the_key(tmp_path, key, value, fragment):
    """Each malformed entry is a DataFileError naming the file and the key path (not a
    TypeError from ``len(5)``, and a NaN is not reported as a wrong shape)."""
    _, models, _ = simulated_case(tmp_path)
    bad = json.loads(models.read_text())
    out = bad["models"]["general"]["outputs"]["depression"]
    assert len(out["parameters"]) == 6          # b0[1], b0[2], current[1..3], arc_length[1]
    if value == "NAN":
        value = [row[:] for row in out["covariance"]]
        value[2][3] = float("nan")
    out[key] = value
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(bad))
    for call in (lambda: read_parameter_covariances(path), lambda: run_rga(path)):
        with pytest.raises(DataFileError) as err:
            call()
        assert str(err.value).startswith(f"{path}: models.general.outputs.depression.")
        assert fragment in str(err.value)
        assert "\n" not in str(err.value)


def test_seed_must_be_a_non_negative_int(tmp_path):
    store, models, _ = simulated_case(tmp_path)
    for seed in (-1, 1.5, None):
        with pytest.raises(AnalysisError, match=rf"--seed must be an int >= 0, got "
                                                rf"{re.escape(repr(seed))}$"):
            run_rga(models, model="1", bootstrap=5, seed=seed, store=store)


def test_each_model_has_its_own_bootstrap_stream(tmp_path):
    store, models, _ = simulated_case(tmp_path)
    one = run_rga(models, model="2", bootstrap=15, seed=8, store=store)
    table = run_rga(models, model="all", bootstrap=15, seed=8, store=store)
    two = {r.name: r for r in table.results}["2"]
    assert one.interval("bootstrap").to_dict() == two.interval("bootstrap").to_dict()
    other = {r.name: r for r in table.results}["1"]
    assert not np.array_equal(other.interval("bootstrap").rga_low,
                              two.interval("bootstrap").rga_low)


def test_bootstrap_refits_the_training_part_of_a_validated_fit(tmp_path):
    """``gtawid fit --validate f`` fits on each experiment's first round(n (1 - f))
    samples (gtawid.ident.identify.training_split); the refit must use the same part."""
    rng = np.random.default_rng(5)
    exps = [simulate(nm, 150, rng) for nm in ("1", "2")]
    store = write_experiments(tmp_path / "store.h5", exps)
    cut = round(150 * (1 - 0.2))
    train = [dataclasses.replace(e, inputs=e.inputs[:, :cut], outputs=e.outputs[:, :cut],
                                 measured=e.measured[:, :cut], t=e.t[:cut]) for e in exps]
    content = fit_models(train)
    models = tmp_path / "models.json"
    models.write_text(json.dumps({**content, "settings": {"validate": 0.2}}))
    with warnings.catch_warnings():
        warnings.simplefilter("error", GtawidWarning)
        r = run_rga(models, model="all", bootstrap=5, seed=1, store=store)
    assert len(r.results) == 3
    plain = tmp_path / "plain.json"                    # the same models, no settings
    plain.write_text(json.dumps(content))
    with pytest.warns(GtawidWarning, match="is this the store it was fitted on"):
        run_rga(plain, model="1", bootstrap=5, seed=1, store=store)
    for bad in (1.5, "x", True):
        models.write_text(json.dumps({**content, "settings": {"validate": bad}}))
        with pytest.raises(DataFileError, match=r"settings\.validate: expected null or a "
                                                r"fraction in \(0, 1\), got "):
            run_rga(models, model="1", bootstrap=5, seed=1, store=store)


def test_delta_intervals_say_they_assume_independent_outputs(tmp_path):
    _, models, _ = simulated_case(tmp_path)
    for fmt in ("text", "md"):
        text = run_rga(models, intervals=["delta"]).summary(fmt)
        line = next(ln for ln in text.splitlines() if ln.startswith("delta intervals"))
        assert "outputs independent" in line


@pytest.mark.parametrize("text", ["{not json", "[1, 2]", '{"models": [1]}',
                                  '{"models": {"m": {"outputs": {"width": 3}}}}'])
def test_read_parameter_covariances_malformed_file(tmp_path, text):
    # These raised JSONDecodeError/AttributeError/TypeError before.
    p = tmp_path / "models.json"
    p.write_text(text)
    if text.startswith("{not"):
        with pytest.raises(DataFileError, match="models.json: not valid JSON"):
            read_parameter_covariances(p)
    else:
        assert read_parameter_covariances(p) == {}
