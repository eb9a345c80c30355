"""``excite`` and ``simulate`` for any process: 1, 2 and 3 inputs, the worked
example's welds (experiments/travel_speed.toml on experiments/travel_speed_truth.json).

Oracles: the lagged cross-correlation written out with numpy (``np.corrcoef`` at lag 0,
the sums of centred products at every lag); the true model's prediction written out as a
loop over the lags of the JSON file (not the library's ``predict``); the committed
``results/`` files of ``make reproduce`` for the paper's excitation (the Makefile's
command); the seed tree's streams for the noise; the JSON's delays and orders for the
structure the fit recovers.
"""

from __future__ import annotations

import json
from itertools import combinations
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_same_values, assert_user_error, one_input_process, run

from gtawid.core.process import Process
from gtawid.core.seeds import noise_stream
from gtawid.io.process import read_process
from gtawid.io.store import read_experiments
from gtawid.sim.excitation import ExcitationSpec, design_excitation, spec_for_process
from gtawid.sim.welds import simulate_welds

ROOT = Path(__file__).resolve().parents[1]
PROCESS = ROOT / "experiments" / "travel_speed.toml"
TRUTH = ROOT / "experiments" / "travel_speed_truth.json"
RESULTS = ROOT / "results"


@pytest.fixture(scope="module")
def process() -> Process:
    return read_process(PROCESS)


@pytest.fixture(scope="module")
def truth() -> dict:
    return json.loads(TRUTH.read_text())


def one_input(**excitation) -> Process:
    table = {"name": "one", "period": 1.0, "dead_time": 3.0,
             "inputs": [{"name": "u", "symbol": "u", "unit": "V", "description": "drive"}],
             "outputs": [{"name": "y", "symbol": "y", "unit": "mm", "description": "gap"}],
             "operating_point": {"u": 2.0}, "permitted_range": {"u": [0.0, 5.0]}}
    if excitation:
        table["excitation"] = excitation
    return Process.from_table(table)




def lagged_xcorr(x: np.ndarray, y: np.ndarray, max_lag: int) -> np.ndarray:
    """corr(x(t+k), y(t)) for k = -max_lag..max_lag, written out: the centred products
    summed over the overlap, over n times the two standard deviations (divisor n)."""
    n = x.size
    xc, yc = x - x.mean(), y - y.mean()
    r = []
    for k in range(-max_lag, max_lag + 1):
        lo, hi = max(0, -k), min(n, n - k)
        # the products summed left to right (add.accumulate: the same bits as a loop over t)
        s = float(np.add.accumulate(xc[lo + k:hi + k] * yc[lo:hi])[-1])
        r.append(s / (n * x.std() * y.std()))
    assert r[max_lag] == pytest.approx(np.corrcoef(x, y)[0, 1], abs=1e-12)
    return np.array(r)


# ------------------------------------------------------------------------ excitation

@pytest.mark.parametrize("kind, seed", [("gbn", 0), ("gbn", 3), ("prbs", 1),
                                        ("multilevel", 2)])
def test_three_inputs_stay_in_range_and_every_pair_is_bounded(process, kind, seed):
    spec = spec_for_process(process, kind=kind, seed=seed, samples=300, max_lag=15)
    exc = design_excitation(spec, process)
    assert exc.input_names == process.input_names and exc.inputs.shape == (3, 300)
    for name, u in zip(exc.input_names, exc.inputs):
        lo, hi = process.permitted_range[name]
        assert lo <= u.min() and u.max() <= hi and np.unique(u).size >= 2
    worst = 0.0
    assert list(exc.pair_xcorr) == list(combinations(process.input_names, 2))
    for (a, b), r in exc.pair_xcorr.items():
        ia, ib = process.input_names.index(a), process.input_names.index(b)
        want = lagged_xcorr(exc.inputs[ia], exc.inputs[ib], 15)
        np.testing.assert_allclose(r, want, atol=1e-12)
        assert np.abs(want).max() <= spec.max_xcorr
        worst = max(worst, np.abs(want).max())
    assert exc.max_abs_xcorr == pytest.approx(worst, abs=1e-12)
    assert np.abs(exc.pair_xcorr[exc.xcorr_pair]).max() == exc.max_abs_xcorr
    np.testing.assert_array_equal(exc.xcorr, exc.pair_xcorr[exc.xcorr_pair])


@pytest.mark.parametrize("kind", ["gbn", "prbs", "multilevel"])
def test_the_first_two_inputs_are_drawn_as_the_paper_draws_them(process, kind):
    # the first draw (max_xcorr 1 accepts it): a third input is drawn after the first two
    spec = ExcitationSpec(kind=kind, seed=4, samples=200, max_xcorr=1.0)
    three = design_excitation(spec, process)
    two = design_excitation(spec, read_process())
    np.testing.assert_array_equal(three.inputs[:2], two.inputs)
    assert not np.array_equal(three.inputs[2], three.inputs[1])


def test_one_input_has_no_pair(tmp_path):
    p = one_input()
    exc = design_excitation(ExcitationSpec(kind="gbn", seed=1, samples=80, period=1.0,
                                           min_hold=3.0), p)
    assert exc.inputs.shape == (1, 80) and 0 <= exc.inputs.min() < exc.inputs.max() <= 5
    assert exc.xcorr.size == 0 and exc.max_abs_xcorr == 0 and exc.xcorr_pair is None
    assert exc.draws == 1 and exc.pair_xcorr == {} and exc.max_xcorr_lag == 0
    assert exc.summary_frame()["unit"].tolist() == ["V"]
    e = exc.to_experiment()
    assert e.output_names == ("y",) and e.outputs.shape == (1, 80) and e.process == p

    toml = one_input_process(tmp_path / "one.toml", inputs=("u", "u", "V"),
                             outputs=("y", "y", "mm"), operating_point=2.0,
                             permitted_range=(0.0, 5.0), dead_time=3.0,
                             extra='[process.excitation]\nsamples = 120\nkind = "prbs"\n')
    r = run("excite", "--process", toml, "--csv", tmp_path / "one.csv")
    assert r.exit_code == 0, r.output
    lines = r.stdout.splitlines()
    assert lines[2].split()[:3] == ["u", "V", "prbs"]          # the process's kind
    assert lines[3].startswith("one input (u): no pair, no cross-correlation to bound")
    assert len((tmp_path / "one.csv").read_text().splitlines()) == 121   # its samples
    bad = run("excite", "--process", toml, "--xcorr", tmp_path / "x.csv")
    assert_user_error(bad, "--xcorr", "one input (u)")
    assert not (tmp_path / "x.csv").exists()


def test_the_paper_excitation_is_the_committed_one(tmp_path):
    # the Makefile's [1/7] command (without the figure, whose bytes are matplotlib's)
    csv, xcorr = tmp_path / "excitation.csv", tmp_path / "excitation_xcorr.csv"
    r = run("excite", "--seed", "0", "--csv", csv, "--xcorr", xcorr, "--force")
    assert r.exit_code == 0, r.output
    assert_same_values(csv, RESULTS / "excitation.csv")
    assert_same_values(xcorr, RESULTS / "excitation_xcorr.csv")
    (tmp_path / "excitation.txt").write_text(r.stdout)
    assert_same_values(tmp_path / "excitation.txt", RESULTS / "excitation.txt")
    same = run("excite", "--process", ROOT / "experiments" / "paper1996.toml", "--seed", "0")
    assert same.stdout == r.stdout


def test_excite_takes_the_process_inputs_and_defaults(tmp_path, process):
    csv, store, xcorr = tmp_path / "d.csv", tmp_path / "d.h5", tmp_path / "x.csv"
    r = run("excite", "--process", PROCESS, "--seed", "2", "--csv", csv, "--out", store,
            "--xcorr", xcorr)
    assert r.exit_code == 0, r.output
    lines = csv.read_text().splitlines()
    # the process's inputs and record length ([process.excitation] samples = 400)
    assert lines[0] == "t,current,arc_length,travel_speed" and len(lines) == 401
    data = np.array([ln.split(",") for ln in lines[1:]], float)
    np.testing.assert_allclose(data[:, 0], np.arange(400) * process.period)
    # GBN at the edges of each permitted range (amplitude 1), independent of the code:
    # the two levels are the range's ends, and each input switches about every
    # t95_ratio[0] * T = 2.5 s (the mean hold of a GBN; 400 samples, so a loose bound)
    for c, name in enumerate(process.input_names):
        assert set(data[:, c + 1]) == set(process.permitted_range[name]), name
        holds = 400 / (1 + np.count_nonzero(np.diff(data[:, c + 1])))
        assert 2.5 / 2 < holds * process.period < 2.5 * 2, (name, holds)
    # every pair of inputs within the 0.3 bound at lags -20..20, written out
    worst = max(np.abs(lagged_xcorr(data[:, i + 1], data[:, j + 1], 20)).max()
                for i in range(3) for j in range(i + 1, 3))
    assert worst <= 0.3
    assert "travel_speed  mm/s" in r.stdout and "the worst pair" in r.stdout
    assert f"= {worst:.3g} at lag" in r.stdout
    (e,) = read_experiments(store)
    assert e.process == process and e.output_names == process.output_names
    assert xcorr.read_text().splitlines()[0] == (
        "lag,xcorr,current:arc_length,current:travel_speed,arc_length:travel_speed")
    short = run("excite", "--process", PROCESS, "--samples", "100", "--kind", "prbs")
    assert short.exit_code == 0 and " prbs " in short.stdout


# ------------------------------------------------------------------------ simulate

def truth_prediction(truth: dict, process: Process, inputs: np.ndarray) -> np.ndarray:
    """y_o(k) = b0 + sum_c sum_j coef_j (u_c(k-d-j) - u0_c), a loop over the JSON's lags
    (each lag added to every sample at once, in the order a loop over k adds them: the
    same sums to the bit)."""
    outs = truth["models"]["general"]["outputs"]
    u = inputs - np.array([process.operating_point[c] for c in process.input_names])[:, None]
    n = u.shape[1]
    y = np.zeros((len(process.output_names), n))
    for i, o in enumerate(process.output_names):
        total = np.full(n, float(outs[o]["intercept"]))
        for c, name in enumerate(process.input_names):
            ch = outs[o]["channels"][name]
            for j, coef in enumerate(ch["coefficients"], 1):
                lag = ch["delay"] + j
                if lag < n:
                    total[lag:] += coef * u[c, :n - lag]
        y[i] = total
    return y


@pytest.fixture(scope="module")
def welds(tmp_path_factory):
    """The worked example's simulate, noisy and noiseless, with seed 3 and three welds."""
    d = tmp_path_factory.mktemp("welds")
    base = ("simulate", "--process", PROCESS, "--models", TRUTH, "--welds", "3",
            "--seed", "3")
    noisy = run(*base, "-o", d / "noisy.h5")
    clean = run(*base, "--noiseless", "-o", d / "clean.h5")
    assert noisy.exit_code == 0 and clean.exit_code == 0, noisy.output + clean.output
    return noisy, read_experiments(d / "noisy.h5"), read_experiments(d / "clean.h5")


def test_noiseless_welds_are_the_true_model(welds, process, truth):
    _, _, clean = welds
    assert [e.name for e in clean] == ["1", "2", "3"]
    for e in clean:
        assert e.process == process and e.input_names == process.input_names
        assert dict(e.operating_point) == dict(process.operating_point)
        m = e.measured
        assert not m[:, :21].any() and m[:, 21:].all()        # dead time 10.5 s
        assert np.isnan(e.outputs[~m]).all()
        np.testing.assert_allclose(e.outputs[m], truth_prediction(truth, process, e.inputs)[m],
                                   rtol=1e-12, atol=1e-9)
        for name, u in zip(e.input_names, e.inputs):
            lo, hi = process.permitted_range[name]
            assert lo <= u.min() < process.operating_point[name] < u.max() <= hi
        want = truth["models"]["general"]["outputs"]
        assert {o: m.to_dict()["channels"] for o, m in e.true_model.outputs.items()} == \
            {o: want[o]["channels"] for o in want}
        assert e.attrs["truth_model"] == "general" and e.attrs["noise"] is False
    assert not np.array_equal(clean[0].inputs, clean[1].inputs)   # each its own design


def test_noise_has_each_outputs_sigma_from_the_seed_tree(welds, process, truth):
    noisy_run, noisy, clean = welds
    sigma = np.array([truth["models"]["general"]["outputs"][o]["sigma"]
                      for o in process.output_names])
    for k, (e, c) in enumerate(zip(noisy, clean), 1):
        np.testing.assert_array_equal(e.inputs, c.inputs)
        m = e.measured
        noise = np.where(m, e.outputs - truth_prediction(truth, process, e.inputs), np.nan)
        std = np.nanstd(noise[:, 21:], axis=1, ddof=1)
        # 379 samples: the std's standard error is sigma / sqrt(2 * 378), about 3.6 %
        np.testing.assert_allclose(std, sigma, rtol=0.15)
        draws = noise_stream(3, k).standard_normal(e.outputs.shape) * sigma[:, None]
        np.testing.assert_allclose(noise[m], draws[m], atol=1e-9)
    lines = noisy_run.stdout.splitlines()
    assert len(lines) == 3 and "back_width " in lines[0] and "mm/s" not in lines[0]
    assert "400 samples, 379 measured" in lines[0] and " pixel_x -> " in lines[0]


def test_a_weld_does_not_depend_on_how_many_are_simulated(welds, process, truth):
    from gtawid.io.models import read_models

    model = read_models(TRUTH).models.models["general"]
    (one,) = simulate_welds(process, model, welds=1, seed=3)
    np.testing.assert_array_equal(one.inputs, welds[1][0].inputs)
    np.testing.assert_array_equal(one.outputs, welds[1][0].outputs)


def test_excitation_from_a_process_store_drives_every_weld(tmp_path):
    design = tmp_path / "d.h5"
    assert run("excite", "--process", PROCESS, "--seed", "5", "--out", design).exit_code == 0
    out = tmp_path / "s.h5"
    r = run("simulate", "--process", PROCESS, "--models", TRUTH, "--excitation", design,
            "--welds", "2", "-o", out)
    assert r.exit_code == 0, r.output
    (d,) = read_experiments(design)
    for e in read_experiments(out):
        np.testing.assert_array_equal(e.inputs, d.inputs)


def test_the_worked_example_fit_recovers_the_true_structure(tmp_path, truth):
    """On the process's own grid (delays 0..12, orders 1..6, as docs/tutorial.md states):
    ``--grid fixed``, since with ``--grid auto`` the true order 6 of back_width <- current
    at the grid's edge doubles the orders to 12 (8x the structures, 33 s of CPU against 5 s;
    that the auto grid ends interior on a slow plant is tests/test_ident_autogrid.py's)."""
    store, models = tmp_path / "s.h5", tmp_path / "m.json"
    assert run("simulate", "--process", PROCESS, "--models", TRUTH, "-o", store).exit_code == 0
    r = run("fit", store, "-o", models, "--grid", "fixed")
    assert r.exit_code == 0, r.output
    fitted = json.loads(models.read_text())["models"]["general"]["outputs"]
    for o, want in truth["models"]["general"]["outputs"].items():
        for c, ch in want["channels"].items():
            got = fitted[o]["channels"][c]
            assert (got["delay"], got["order"]) == (ch["delay"], ch["order"]), (o, c)
            assert sum(got["coefficients"]) == pytest.approx(sum(ch["coefficients"]),
                                                             rel=0.1)


# ------------------------------------------------------------------------ bad input

def _without_sigma(tmp_path, truth) -> Path:
    doc = json.loads(json.dumps(truth))
    del doc["models"]["general"]["outputs"]["width"]["sigma"]
    path = tmp_path / "nosigma.json"
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize("args, facts", [
    (("--process", ROOT / "experiments" / "paper1996.toml", "--models", TRUTH),
     ("travel_speed", "not those of process 'paper1996'")),
    (("--models", TRUTH), ("record no process", "--process")),
    (("--process", PROCESS, "--models", "{nosigma}"), ("'width' has no sigma", "pixel_x")),
    (("--process", PROCESS, "--models", TRUTH, "--model", "best"),
     ("--model 'best'", "it has general")),
    (("--process", PROCESS), ("'travel_speed'", "needs --model")),
    (("--process", PROCESS, "--models", TRUTH, "--experiments", "1"), ("--experiments",)),
    (("--process", PROCESS, "--models", TRUTH, "--welds", "0"), ("welds", "0")),
    (("--welds", "3"), ("--welds needs --model",)),
    (("--process", PROCESS, "--models", TRUTH, "--excitation", RESULTS / "excitation.csv"),
     ("no column 'travel_speed'",)),
    (("--process", PROCESS, "--models", TRUTH, "--excitation", RESULTS / "store.h5"),
     ("'paper1996'", "'travel_speed'", "travel_speed.toml")),
])
def test_bad_model_and_process_combinations_exit_2_with_one_line(tmp_path, truth, args,
                                                                 facts):
    nosigma = _without_sigma(tmp_path, truth)
    out = tmp_path / "s.h5"
    argv = [str(a).format(nosigma=nosigma) for a in args]
    assert_user_error(run("simulate", *argv, "-o", out), *facts)
    assert not out.exists()


def test_noiseless_needs_no_sigma(tmp_path, truth):
    out = tmp_path / "s.h5"
    r = run("simulate", "--process", PROCESS, "--models", _without_sigma(tmp_path, truth),
            "--noiseless", "--welds", "1", "-o", out)
    assert r.exit_code == 0, r.output
