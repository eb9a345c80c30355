"""A fir-kernel models.json through ``gtawid fit`` and every reader of MA models.

Oracles: the simulated plant's true gains (tests/helpers.py TRUTH); numpy on the stored
coefficients (static gain = their sum, step response = their cumulative sum behind the
delay, the held-out k-step error = the RMS of y minus the FIR convolution written out); the
same models written as plain MA models (the class key and kernel entries removed) for the
readers with no closed form (online, control), which must give the same numbers.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import run, simulated_case, true_model

from gtawid.io.models import read_models

TAPS = 24


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("firkernel")
    store, _, exps = simulated_case(tmp, n=240, noise=0.5)
    out = tmp / "fk.json"
    r = run("fit", store, "--out", out, "--model-class", "fir-kernel", "--taps", TAPS,
            "--max-delay", 4, "--validate", 0.2, "--format", "json")
    assert r.exit_code == 0, r.output
    doc = json.loads(out.read_text())
    plain = json.loads(out.read_text())          # the same FIRs as plain MA models
    for m in plain["models"].values():
        m.pop("model_class")
        for o in m["outputs"].values():
            o.pop("kernel")
    (tmp / "ma.json").write_text(json.dumps(plain))
    return tmp, store, out, doc, exps


def test_models_json_records_the_class_and_the_kernel(case):
    _, _, out, doc, _ = case
    assert doc["settings"]["model_class"] == "fir-kernel"
    assert doc["settings"]["taps"] == TAPS and doc["settings"]["max_lag"] == TAPS
    mfile = read_models(out)
    assert mfile.model_classes == {"1": "fir-kernel", "2": "fir-kernel",
                                   "general": "fir-kernel"}
    for name, m in doc["models"].items():
        for o, entry in m["outputs"].items():
            k = mfile.kernels[name][o]
            assert k["name"] == "tc" and k["taps"] == TAPS
            assert "covariance" not in entry and entry["gain_intervals"]["method"] == \
                "posterior"
            for u, ch in entry["channels"].items():
                assert ch["delay"] == k["delays"][u] and ch["delay"] + ch["order"] == TAPS
            assert mfile.max_lags[name][o] == TAPS


def test_static_gains_are_the_sums_of_the_taps_and_near_the_truth(case):
    tmp, _, out, doc, _ = case
    r = run("rga", out, "--format", "json")
    assert r.exit_code == 0, r.output
    got = np.array(json.loads(r.stdout)["static_gain"])
    chans = doc["models"]["general"]["outputs"]
    sums = np.array([[np.sum(chans[o]["channels"][u]["coefficients"])
                      for u in ("current", "arc_length")] for o in ("depression", "width")])
    np.testing.assert_allclose(got, sums, rtol=1e-12)
    np.testing.assert_allclose(got, true_model().static_gain(), rtol=0.15, atol=0.02)


def test_step_responses_are_cumulative_sums(case):
    _, _, out, doc, _ = case
    r = run("analyze", out, "--format", "json")
    assert r.exit_code == 0, r.output
    an = json.loads(r.stdout)["models"]["general"]["outputs"]
    for o, entry in doc["models"]["general"]["outputs"].items():
        for u, ch in entry["channels"].items():
            s = np.cumsum(np.r_[np.zeros(ch["delay"] + 1), ch["coefficients"]])
            np.testing.assert_allclose(an[o]["channels"][u]["step_response"], s,
                                       rtol=1e-12, atol=1e-15)


def test_held_out_kstep_error_is_the_fir_convolution(case):
    _, _, _, doc, exps = case
    op = doc["operating_point"]
    for o in ("depression", "width"):
        entry = doc["models"]["1"]["outputs"][o]
        e = exps[0]
        u = e.inputs - np.array([[op["current"]], [op["arc_length"]]])
        k = np.arange(int(round(e.n * 0.8)), e.n)
        yhat = np.full(k.size, entry["intercept"])
        for c, name in enumerate(("current", "arc_length")):
            ch = entry["channels"][name]
            for j, g in enumerate(ch["coefficients"], ch["delay"] + 1):
                yhat += g * u[c, k - j]
        y = e.outputs[e.output_names.index(o), k]
        rms = np.sqrt(np.mean((y - yhat) ** 2))
        assert entry["diagnostics"]["validation"]["rms"][0] == pytest.approx(rms, rel=1e-9)


@pytest.mark.parametrize("command", [
    ("online", "{store}", "--models", "{models}", "--estimator", "full", "--out",
     "{tmp}/{name}.h5", "--format", "json", "--experiments", "1"),
    ("control", "--plant", "general", "--models", "{models}", "--format", "json"),
])
def test_online_and_control_read_it_as_an_ma_model(case, command):
    """On-line on weld 1 of the two (each weld reads the same model entries; both were
    twice the CPU of full RLS on the 24 taps of each channel)."""
    tmp, store, out, _, _ = case
    outs = []
    for name, models in (("fk", out), ("ma", tmp / "ma.json")):
        r = run(*(a.format(store=store, models=models, tmp=tmp, name=name)
                  for a in command))
        assert r.exit_code == 0, r.output
        outs.append(json.loads(r.stdout))
    assert outs[0] == outs[1] and "nan" not in json.dumps(outs[0]).lower()


def test_bad_fir_kernel_options_are_one_line_errors(case, tmp_path):
    from helpers import assert_user_error

    _, store, _, _, _ = case
    out = tmp_path / "m.json"
    assert_user_error(run("fit", store, "--out", out, "--model-class", "fir-kernel",
                          "--taps", 500), "taps 500 is too many", "at most 60")
    assert_user_error(run("fit", store, "--out", out, "--taps", 30),
                      "--taps does nothing without --model-class fir-kernel")
    assert_user_error(run("fit", store, "--out", tmp_path / "b.h5", "--model-class",
                          "fir-kernel"), "--model-class is for models.json; a batch fits the ma class")
    assert not out.exists()
