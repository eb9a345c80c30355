"""benchmarks/realdata.py, the baselines of `make realdata`: N4SID (nfoursid) finds a
simulated system's known poles, the numpy ARX-by-BIC sweep finds a simulated ARX's
structure with statsmodels OLS's coefficients, its state-space form is the ARX difference
equation (scipy.signal.lfilter), the compare-style scoring is 100 % on an exact model with
an unknown initial state and offset, and the shipped DaISy process files are valid."""

from __future__ import annotations

import importlib.util
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.signal
from statsmodels.regression.linear_model import OLS
from statsmodels.tools import add_constant

from gtawid.io.process import process_file_problems

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def realdata():
    path = ROOT / "benchmarks" / "realdata.py"
    spec = importlib.util.spec_from_file_location("realdata", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _gbn(rng, n, hold=3):
    return np.repeat(rng.choice([-1.0, 1.0], size=n // hold + 1), hold)[:n]


def test_n4sid_finds_the_known_poles_of_a_simulated_system(realdata):
    rng = np.random.default_rng(20261224)
    poles = np.array([0.9, 0.5])
    a = np.diag(poles)
    b = np.array([[1.0], [0.5]])
    c = np.array([[1.0, -1.0], [0.5, 2.0]])
    u = _gbn(rng, 600)[:, None]
    _, y, _ = scipy.signal.dlsim((a, b, c, np.zeros((2, 1)), 1.0), u)
    y = y + 0.01 * rng.standard_normal(y.shape)
    found = np.sort(np.linalg.eigvals(realdata.n4sid(u, y, [2], block_rows=5)[0][0]).real)
    assert found == pytest.approx(np.sort(poles), abs=0.02)


def _simulated_arx(rng, n=400):
    # y(t) = 1.2 y(t-1) - 0.4 y(t-2) + 0.8 u(t-1) + 0.3 u(t-2) + 0.5 + e
    u = _gbn(rng, n)
    e = 0.05 * rng.standard_normal(n)
    y = np.zeros(n)
    for t in range(2, n):
        y[t] = 1.2 * y[t - 1] - 0.4 * y[t - 2] + 0.8 * u[t - 1] + 0.3 * u[t - 2] + 0.5 + e[t]
    return u, y


def test_the_arx_sweep_finds_the_structure_with_ols_coefficients(realdata):
    u, y = _simulated_arx(np.random.default_rng(7))
    structure, theta = realdata.arx_bic(u[:, None], y, na_max=4, nb_max=4, nk_max=2)
    assert structure == (2, 2, 1)
    start = 4 + 2                         # the sweep's common first sample
    frame = pd.DataFrame({"y": y, "u": u})
    x = pd.concat({"y1": -frame.y.shift(1), "y2": -frame.y.shift(2),
                   "u1": frame.u.shift(1), "u2": frame.u.shift(2)}, axis=1)
    ols = OLS(frame.y[start:], add_constant(x[start:], prepend=False)).fit()
    assert theta == pytest.approx(ols.params.to_numpy(), rel=1e-8, abs=1e-10)
    assert theta[:2] == pytest.approx([-1.2, 0.4], abs=0.05)


def test_the_arx_state_space_is_the_difference_equation(realdata):
    theta = np.array([-1.2, 0.4, 0.8, 0.3, 0.1, -0.2, 0.0])   # na 2, nb 2, two inputs
    rng = np.random.default_rng(3)
    u = rng.standard_normal((60, 2))
    _, y, _ = scipy.signal.dlsim((*realdata.arx_to_ss((2, 2, 1), theta, 2), 1.0), u)
    den = [1.0, -1.2, 0.4]
    oracle = (scipy.signal.lfilter([0.0, 0.8, 0.3], den, u[:, 0])
              + scipy.signal.lfilter([0.0, 0.1, -0.2], den, u[:, 1]))
    assert y[:, 0] == pytest.approx(oracle, abs=1e-10)


def test_scoring_estimates_the_initial_state_and_offset(realdata):
    a = np.array([[0.8, 0.1], [0.0, 0.6]])
    b = np.array([[1.0], [0.3]])
    c = np.array([[1.0, 0.0]])
    d = np.zeros((1, 1))
    u = np.random.default_rng(5).standard_normal((80, 1))
    _, y, _ = scipy.signal.dlsim((a, b, c, d, 1.0), u, x0=[2.0, -1.0])
    y = y + 3.0                           # an offset the model does not know
    assert realdata.fit_percent(y, realdata.simulate_ss((a, b, c, d), u, y)) \
        == pytest.approx([100.0], abs=1e-8)
    _, cold, _ = scipy.signal.dlsim((a, b, c, d, 1.0), u)
    assert realdata.fit_percent(y, cold)[0] < 0   # without them the score is poor


@pytest.mark.parametrize("name", ["heating", "cd_player", "evaporator", "glassfurnace",
                                  "dryer2", "exchanger", "dryer", "ballbeam", "thermic_wall"])
def test_the_daisy_process_files_are_valid(realdata, name):
    """Each set's process file is valid and has as many inputs and outputs as the set
    takes columns of its file, every column within the file's count and used once."""
    file, process, tcol, ins, outs, rows, cols = realdata.SETS[name]
    path = ROOT / process
    assert process_file_problems(path) == []
    proc = tomllib.loads(path.read_text())["process"]
    assert (len(proc["inputs"]), len(proc["outputs"])) == (len(ins), len(outs))
    used = ([] if tcol is None else [tcol]) + ins + outs
    assert sorted(used) == list(range(cols))
    assert file in realdata.SHA256


def test_a_missing_file_or_unknown_set_is_one_line_before_any_work(realdata, tmp_path):
    (tmp_path / "heating_system.dat").write_text("0 0 0\n")
    with pytest.raises(SystemExit, match=r"no glassfurnace\.dat, exchanger\.dat \("):
        realdata.main(["--data", str(tmp_path), "--out", str(tmp_path / "r.md"),
                       "--sets", "heating,glassfurnace,exchanger"])
    with pytest.raises(SystemExit, match="--sets: no set 'furnace'; the sets are heating, "):
        realdata.main(["--data", str(tmp_path), "--out", str(tmp_path / "r.md"),
                       "--sets", "heating,furnace"])
    assert not (tmp_path / "r.md").exists()


def test_the_second_table_is_judged_against_baselines_scored_its_way(realdata):
    """The choice with the other --initial-state against the baselines scored as that
    option scores them (SECOND_BASELINES), and against the first table's
    (hand-computed gaps); the time test on its own CPU; a class that was no candidate
    fails."""
    est = realdata.SECOND
    rows = [{"output": "y", est: 97.3, "arx_bic_second": 97.0, "n4sid_second": None,
             "arx_bic": 92.7, "n4sid": None, "fir-kernel_common": realdata.NOT_SCORED},
            {"output": "z", est: 50.0, "arx_bic_second": 48.0, "n4sid_second": 51.5,
             "arx_bic": 40.0, "n4sid": 49.2, "fir-kernel_common": 45.0}]
    res = {"product_cpu": {"arx": 2.0, est: 3.9, "fir-kernel": 1.0}, "rows": rows}
    second = realdata.goal(res, est, realdata.SECOND_BASELINES)
    assert [(o, round(g, 6), ok) for o, g, ok in second] == [("y", 0.3, True),
                                                             ("z", -1.5, False)]
    assert [(o, round(g, 6), ok) for o, g, ok in realdata.goal(res, est)] == [
        ("y", 4.6, True), ("z", 0.8, True)]
    assert [ok for *_, ok in realdata.goal(res, "fir-kernel")] == [False, False]
    assert realdata.pct(realdata.NOT_SCORED) == "n/a"
    res["product_cpu"][est] = 4.1                    # over 2x the arx command's CPU
    assert not any(ok for *_, ok in realdata.goal(res, est))
