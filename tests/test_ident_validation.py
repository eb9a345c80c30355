"""Validation on held-out data (:mod:`gtawid.ident.validation`): fit %, free run and
k-step predictions as MATLAB's ``compare`` reports them.

Oracles: the fit % of a hand-computed case; the MA model's free run simulated
independently with ``scipy.signal.lfilter`` (an FIR filter ``b = [0]*(d+1) + coefs``)
and the NRMSE written out; an ARX-like model with a ``predict_ahead`` hook, whose
k-step predictions the validation must use as given (the hook is the contract for the
ARX class).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import OPERATING_POINT, synthetic_experiment
from scipy.signal import lfilter

from gtawid.core.model import Channel, MAModel, OutputModel
from gtawid.errors import SearchError
from gtawid.ident.validation import CRITERION, HORIZONS, fit_percent, validate


def _plant(b0: float = 9.0) -> MAModel:
    return MAModel({
        "depression": OutputModel({"current": Channel(1, 3, (0.05, 0.03, 0.01)),
                                   "arc_length": Channel(2, 1, (-0.4,))}, b0),
        "width": OutputModel({"current": Channel(0, 2, (0.2, 0.1)),
                              "arc_length": Channel(1, 2, (3.0, 1.0))}, 140.0)})


def test_fit_percent_by_hand():
    y = np.array([1.0, 3.0, 2.0, 6.0])          # mean 3; ||y - 3|| = sqrt(4+0+1+9)
    yhat = np.array([1.0, 2.0, 2.0, 5.0])       # ||y - yhat|| = sqrt(0+1+0+1)
    assert fit_percent(y, yhat) == pytest.approx(100 * (1 - np.sqrt(2) / np.sqrt(14)))
    assert fit_percent(y, y) == 100.0
    assert fit_percent(y, np.full(4, 3.0)) == pytest.approx(0.0)
    assert np.isnan(fit_percent(np.ones(3), np.zeros(3)))


def _lfilter_free_run(om: OutputModel, u: np.ndarray, b0: float) -> np.ndarray:
    y = np.full(u.shape[1], b0)
    for row, ch in zip(u, om.channels.values()):
        y += lfilter(np.r_[np.zeros(ch.delay + 1), ch.coefficients], [1.0], row)
    return y


def test_free_run_fit_matches_an_independent_simulation():
    truth = _plant()
    held = [synthetic_experiment("h1", truth, 120, seed=3, sigma=0.3, intercept=7.0),
            synthetic_experiment("h2", truth, 90, seed=4, sigma=0.3, intercept=11.0)]
    # a model a little off the truth, so the fit is below 100 %
    model = MAModel({o: OutputModel({u: Channel(c.delay, c.order,
                                                tuple(0.9 * x for x in c.coefficients))
                                     for u, c in om.channels.items()}, om.intercept)
                     for o, om in truth.outputs.items()})
    v = validate({"m": model}, held, OPERATING_POINT, offset="model")
    skip = {o: om.max_lag for o, om in model.outputs.items()}
    pooled = {o: ([], []) for o in model.outputs}
    for e in held:
        u = e.inputs - np.array([OPERATING_POINT[k] for k in e.input_names])[:, None]
        for j, o in enumerate(e.output_names):
            om = model.outputs[o]
            yhat = _lfilter_free_run(om, u, om.intercept)[skip[o]:]
            y = e.outputs[j, skip[o]:]
            want = 100 * (1 - np.sqrt(np.sum((y - yhat) ** 2))
                          / np.sqrt(np.sum((y - y.mean()) ** 2)))
            row = next(r for r in v.rows if r["experiment"] == e.name and r["output"] == o)
            assert row["fit_free"] == pytest.approx(want, rel=1e-12)
            assert row["n_samples"] == e.n - skip[o]
            # an MA model has no output lags: its k-step predictor is the free run
            assert all(row[f"fit_k{k}"] == row["fit_free"] for k in HORIZONS)
            pooled[o][0].append(y)
            pooled[o][1].append(yhat)
    for o, (ys, yhats) in pooled.items():
        # pooled: each weld about its own mean (their offsets differ: 7 and 11)
        num = sum(np.sum((y - h) ** 2) for y, h in zip(ys, yhats))
        den = sum(np.sum((y - y.mean()) ** 2) for y in ys)
        row = next(r for r in v.rows if r["experiment"] == "all" and r["output"] == o)
        assert row["fit_free"] == pytest.approx(100 * (1 - np.sqrt(num / den)), rel=1e-12)


def test_estimated_offset_is_the_mean_residual_of_the_free_run():
    truth = _plant()
    e = synthetic_experiment("h", truth, 150, seed=5, sigma=0.2, intercept=4.0)
    v = validate({"m": truth}, [e], OPERATING_POINT)
    om = truth.outputs["depression"]
    u = e.inputs - np.array([OPERATING_POINT[k] for k in e.input_names])[:, None]
    k0 = om.max_lag
    y = e.outputs[0, k0:]
    y0 = _lfilter_free_run(om, u, 0.0)[k0:]
    # the scored samples of depression start after the longest lag of the output
    row = next(r for r in v.rows if r["output"] == "depression")
    assert row["offset"] == pytest.approx(np.mean(y - y0), rel=1e-12)
    assert row["offset"] == pytest.approx(4.0, abs=0.1)
    assert v.to_dict()["criterion"] == CRITERION and "NRMSE" in v.summary()


class _WithOutputLags:
    """An output model with a k-step hook: it predicts y(t) = y(t - k) (a persistence
    predictor) and simulates a constant; the validation must use the hook as given."""

    inputs = ("current", "arc_length")
    max_lag = 1
    intercept = 0.0

    def predict(self, inputs, intercept):
        return np.full(inputs.shape[1], intercept)

    def predict_ahead(self, inputs, outputs, k, intercept):
        out = np.full(outputs.size, float(intercept))   # free run before y is known
        out[k:] = outputs[:-k]
        return out


def test_a_model_with_output_lags_is_scored_by_its_hook():
    e = synthetic_experiment("h", _plant(), 200, seed=6, sigma=0.1, hold=20)

    class Model:
        outputs = {"depression": _WithOutputLags(), "width": _WithOutputLags()}

    v = validate({"p": Model()}, [e], OPERATING_POINT, horizons=(1, 10), offset="model")
    y = e.outputs[0]
    row = next(r for r in v.rows if r["output"] == "depression")
    # the scored samples start at the model's max_lag (1)
    assert row["fit_k1"] == pytest.approx(fit_percent(y[1:], y[:-1]), rel=1e-12)
    assert row["fit_k10"] == pytest.approx(fit_percent(y[1:], np.r_[np.zeros(9), y[:-10]]),
                                           rel=1e-12)
    assert row["fit_k1"] > row["fit_k10"] > row["fit_free"]
    assert row["fit_free"] == pytest.approx(fit_percent(y[1:], np.zeros(e.n - 1)))


def test_bad_held_out_data_is_refused():
    truth = _plant()
    e = synthetic_experiment("h", truth, 60, seed=1)
    with pytest.raises(SearchError, match="operating point"):
        validate({"m": truth}, [e], {"current": 100.0, "arc_length": 3.0})
    with pytest.raises(SearchError, match="horizons"):
        validate({"m": truth}, [e], OPERATING_POINT, horizons=(0,))
    with pytest.raises(SearchError, match="too short"):
        validate({"m": truth}, [synthetic_experiment("s", truth, 4, seed=1)],
                 OPERATING_POINT)


# ------------------------------------------------------------------ fit --validate FILE

@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    from gtawid.io.store import write_experiments

    d = tmp_path_factory.mktemp("validate")
    truth = _plant()
    train = write_experiments(d / "train.h5", [
        synthetic_experiment(str(k), truth, 150, seed=k, sigma=0.1) for k in (1, 2)])
    held = write_experiments(d / "held.h5", [
        synthetic_experiment("h1", truth, 100, seed=21, sigma=0.1, intercept=8.0)])
    return d, train, held


SMALL = ("--max-delay", "3", "--max-order", "3", "--jobs", "1")


def test_fit_validate_file_prints_and_records_the_fit(stores, tmp_path):
    import json

    from helpers import run

    from gtawid.io.models import load_models
    from gtawid.io.store import read_experiments

    _, train, held = stores
    out, report = tmp_path / "m.json", tmp_path / "r.md"
    r = run("fit", train, "--out", out, *SMALL, "--model-class", "ma", "--validate", held,
            "--report", report)
    assert r.exit_code == 0, r.output
    assert "Criterion: fit % = 100 (1 - ||y - yhat|| / ||y - mean y||)" in r.stdout
    doc = json.loads(out.read_text())
    v = doc["validation"]
    assert v["source"] == str(held) and v["experiments"] == ["h1"]
    assert v["horizons"] == [1, 5, 10] and v["offset"] == "estimated"
    # the recorded rows are validate() of the written models on the held-out weld
    ms = load_models(out)
    want = validate(ms.models, read_experiments(held), ms.operating_point).to_dict()
    assert v["rows"] == want["rows"]
    assert {(r["model"], r["output"]) for r in v["rows"]} == {
        (m, o) for m in ("1", "2", "general") for o in ("depression", "width")}
    assert "## Validation on held-out data" in report.read_text()
    first = v["rows"][0]
    assert f"{first['fit_free']:.4g}" in r.stdout          # the printed table
    # a fraction still holds out each weld's end (the option's old meaning)
    r = run("fit", train, "--out", tmp_path / "f.json", *SMALL, "--validate", "0.2")
    assert r.exit_code == 0 and "validation" not in json.loads(
        (tmp_path / "f.json").read_text())


def test_validating_on_the_store_fitted_is_said(stores, tmp_path):
    """fit STORE --validate STORE runs (a user may want the in-sample number) but warns
    that the fit % is on the data fitted, not held out; another file does not warn."""
    from helpers import run

    _, train, held = stores
    r = run("fit", train, "--out", tmp_path / "a.json", *SMALL, "--model-class", "ma",
            "--validate", train)
    assert r.exit_code == 0, r.output
    assert "is the store fitted" in r.stderr and "not on held-out welds" in r.stderr
    r = run("fit", train, "--out", tmp_path / "b.json", *SMALL, "--model-class", "ma",
            "--validate", held)
    assert r.exit_code == 0 and "is the store fitted" not in r.stderr


def test_fit_validate_csv_and_the_figure(stores, tmp_path):
    from helpers import run

    from gtawid.io.logs import export_csv
    from gtawid.io.store import read_experiments

    pytest.importorskip("matplotlib")
    _, train, held = stores
    csv = export_csv(read_experiments(held)[0], tmp_path / "h1.csv")
    out, figs = tmp_path / "m.json", tmp_path / "figs"
    r = run("fit", train, "--out", out, *SMALL, "--model-class", "ma", "--validate", csv,
            "--plot", figs)
    assert r.exit_code == 0, r.output
    assert (figs / "validation_h1.png").stat().st_size > 1000
    assert f"wrote {figs / 'validation_h1.png'}" in r.stderr


@pytest.mark.parametrize("what, fragments", [
    ("missing", ("'--validate'", "neither a fraction nor an existing file")),
    ("not_a_store", ("not",)),
    ("other_channels", ("experiment 'x'", "inputs", "paper1996")),
    ("plot_without", ("--plot",))])
def test_bad_held_out_files_fail_with_one_line(stores, tmp_path, what, fragments):
    from helpers import run

    from gtawid.io.store import write_experiments

    _, train, held = stores
    args = ["--validate", tmp_path / "nothing.h5"]
    if what == "not_a_store":
        (tmp_path / "junk.h5").write_text("junk")
        args = ["--validate", tmp_path / "junk.h5"]
    elif what == "other_channels":
        one = MAModel({"depression": OutputModel({"current": Channel(1, 2, (0.1, 0.1))},
                                                 9.0)})
        args = ["--validate", write_experiments(tmp_path / "x.h5", [
            synthetic_experiment("x", one, 60, seed=2)])]
    elif what == "plot_without":
        args = ["--plot", tmp_path / "figs"]
    out = tmp_path / "m.json"
    r = run("fit", train, "--out", out, *SMALL, *args)
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.output, r.stderr
    for f in fragments:
        assert f in lines[0], lines[0]
    assert not out.exists()


def test_arx_k_step_prediction_by_a_hand_written_recursion():
    """An ARX output (na 2) predicts k steps ahead from the outputs measured k samples
    before, feeding back its own predictions; checked against a loop written out here,
    and the free run where a needed past output is unmeasured or before the record."""
    rng = np.random.default_rng(5)
    n, b0, a = 60, 2.0, (0.6, -0.2)
    ch = Channel(delay=1, order=2, coefficients=(0.5, 0.3))
    om = OutputModel({"u": ch}, b0, ar=a)
    u = rng.normal(size=(1, n))
    y = om.predict(u) + rng.normal(scale=0.1, size=n)
    y[30] = np.nan
    known = b0 + np.array([sum(c * (u[0, t - ch.delay - 1 - j] if t - ch.delay - 1 - j >= 0
                                    else 0.0) for j, c in enumerate(ch.coefficients))
                           for t in range(n)])
    free = om.predict(u)
    for k in (1, 3):
        got = om.predict_ahead(u, y, k)
        for t in range(n):
            past = [y[t - k - i] for i in range(len(a)) if t - k - i >= 0]
            if len(past) < len(a) or not np.all(np.isfinite(past)):
                assert got[t] == pytest.approx(free[t], abs=1e-12), (k, t)
                continue
            hist = {t - k - i: y[t - k - i] for i in range(len(a))}
            for s in range(t - k + 1, t + 1):
                hist[s] = known[s] + a[0] * hist[s - 1] + a[1] * hist[s - 2]
            assert got[t] == pytest.approx(hist[t], abs=1e-12), (k, t)
    ma = OutputModel({"u": ch}, b0)
    assert np.array_equal(ma.predict_ahead(u, y, 2), ma.predict(u))   # no output lags
