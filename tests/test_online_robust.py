"""On-line estimation that cannot be corrupted (bounds, divergence, the gate), against
independent oracles.

- bounds constrain the reported estimate, never the state: through the CLI a flat prior
  without forgetting is statsmodels OLS of the real-time model's regression ``y`` on
  ``[1, h'(k)]`` (h' from :meth:`OutputModel.predict`, a convolution); where least squares
  lies outside the bounds the estimate is :func:`scipy.optimize.lsq_linear`'s
  box-constrained least squares;
- exponential forgetting under a constant input: every ``--follow`` JSON line parses with
  strict JSON (no NaN/Infinity), P stays within its bound, the bound is counted;
- the innovation gate: a hand-computed robust sigma, and a spike of 1e6 leaves the run equal
  to the run where that sample is not measured;
- one cell rule: an ``inf`` output cell is the same error in ``load`` and ``--follow``.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import statsmodels.api as sm
from scipy.optimize import lsq_linear

from helpers import assert_user_error, run, simulated_case

from gtawid.core.model import MAModel
from gtawid.errors import GtawidError
from gtawid.io.logs import export_csv
from gtawid.io.series import read_series
from gtawid.online.estimators import RLS, make_estimator
from gtawid.online.gate import InnovationGate


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("robust")
    store, models, exps = simulated_case(tmp, n=120)
    return tmp, store, models, exps


def _strict(line: str):
    def refuse(token):
        raise ValueError(f"bare {token} in a JSON line")
    return json.loads(line, parse_constant=refuse)


def _general(models) -> tuple[MAModel, dict]:
    d = json.loads(models.read_text())
    return MAModel.from_dict(d["models"]["general"]), d["operating_point"]


# ------------------------------------------------------------------ bounds, not corruption
def test_a_prior_too_wide_for_float64_is_refused_and_the_bound_is_taken(case):
    """--p0 above gtawid.online.realtime.P0_MAX (1e12) is one line and exit 2 (1e20 once ended
    in numpy's LinAlgError, a traceback: from about 1e16 the update 1 + phi' P phi loses
    the data's digits); 1e12 itself runs."""
    tmp, store, models, _ = case
    assert_user_error(run("online", store, "--models", models, "--out", tmp / "w.h5",
                          "--p0", "1e20"), "p0", "1e+12", "1e+20")
    assert not (tmp / "w.h5").exists()
    ok = run("online", store, "--models", models, "--out", tmp / "w.h5", "--p0", "1e12")
    assert ok.exit_code == 0, ok.output


def test_flat_prior_through_the_cli_is_statsmodels_ols_of_the_real_time_model(case):
    tmp, store, models, exps = case
    out = tmp / "flat.h5"
    res = run("online", store, "--models", models, "--out", out, "--force", "--format",
              "json", "--horizon", "3", "--estimator", "rls", "--forgetting", "1",
              "--p0", "1e8")
    assert res.exit_code == 0, res.output
    model, op = _general(models)
    series = read_series(out, "gtawid.online/1")
    for e in exps:
        group = series.groups[e.name]
        u = e.inputs - np.array([[op[i]] for i in e.input_names])
        for i, (o, om) in enumerate(model.outputs.items()):
            ok = e.measured[i]
            X = sm.add_constant(om.predict(u, intercept=0.0)[ok], has_constant="add")
            ols = sm.OLS(e.outputs[i, ok], X).fit()
            assert 0.2 < ols.params[1] < 5.0          # inside the default gain bounds
            # tolerance: the prior P0 = 1e8 I shifts LS by ~1e-8 / (X'X) (relative)
            np.testing.assert_allclose(group.data[f"{o}.params"][-1], ols.params,
                                       rtol=1e-7, atol=1e-9)
    for e in exps:                 # the default gate took every sample: batch LS is all of it
        assert series.groups[e.name].attrs["events"] == {
            o: {"gated": 0, "covariance_bounded": 0, "resets": 0} for o in model.outputs}
    assert json.loads(res.stdout)["events"]["width"]["gated"] == 0


@pytest.mark.parametrize("kind, mu", [("rls", 1.0), ("rls", 0.95), ("directional", 1.0),
                                      ("window", None)])
def test_a_bound_gives_box_constrained_least_squares_and_keeps_the_state(kind, mu):
    rng = np.random.default_rng(3)
    n, window = 80, 30
    X = np.column_stack([np.ones(n), rng.normal(scale=2.0, size=n)])
    y = X @ np.array([4.0, 1.3]) + 0.3 * rng.normal(size=n)
    box = ([-np.inf, 0.2], [np.inf, 0.5])                 # LS's 1.3 is outside
    est = make_estimator(kind, [0.0, 1.0], 1e8, forgetting=mu, window=window,
                         bounds=[None, (0.2, 0.5)])
    free = make_estimator(kind, [0.0, 1.0], 1e8, forgetting=mu, window=window)
    for k in range(n):
        est.update(X[k], y[k])
        free.update(X[k], y[k])
        if k >= 5:
            rows = slice(max(0, k + 1 - window), k + 1) if kind == "window" \
                else slice(0, k + 1)
            age = np.arange(rows.stop - rows.start - 1, -1, -1.0)
            w = np.sqrt((mu or 1.0) ** age)
            A, b = X[rows] * w[:, None], y[rows] * w
            ref = lsq_linear(A, b, bounds=box, method="bvls", tol=1e-14).x
            np.testing.assert_allclose(est.theta, ref, rtol=1e-6, atol=1e-6)
            # the state is the unbounded recursion, bit for bit
            np.testing.assert_array_equal(est.state, free.theta)
    assert est.theta[1] == 0.5


# ------------------------------------------------------------------------------ divergence
def test_the_covariance_bound_holds_and_is_counted():
    """Under a constant regressor P grows as 0.9^-k orthogonal to it (P0 = 0.01): past the
    bound 100 from step 88 on (0.01 x 0.9^-88 = 106, by hand; 0.9^-87 gives 96), so every
    step from there is bounded and counted: 213 of 300 (3000 steps before, 2913 counted:
    the same rule ten times over, 10x the CPU)."""
    est = RLS([0.0, 1.0], 0.01, forgetting=0.9, max_variance=100.0)
    phi = np.array([1.0, 0.5])
    n = 300
    for _ in range(n):
        est.update(phi, 9.5)
    ev = np.linalg.eigvalsh(est.P)
    assert ev.max() == pytest.approx(100.0, rel=1e-9) and ev.min() > 0
    assert est.n_bounded == n - 87 and est.n_resets == 0
    assert phi @ est.theta == pytest.approx(9.5, abs=1e-6)


def test_an_overflow_restores_the_prior_and_is_counted():
    """Without a bound, forgetting 0.5 under a constant regressor doubles P every step
    (P0 = 4): trace(P) passes 1e200 at step log2(1e200 / 4) ~ 663, before any overflow
    (~1e308); that step restores the prior and is counted."""
    est = RLS([2.0, 1.0], 4.0, forgetting=0.5)
    phi = np.array([1.0, 0.5])
    for k in range(3000):
        est.update(phi, 9.5)
        if est.n_resets:
            break
    assert est.n_resets == 1 and 655 < k < 670, k
    np.testing.assert_array_equal(est.theta, [2.0, 1.0])
    np.testing.assert_array_equal(est.P, 4.0 * np.eye(2))
    est.update(phi, 9.5)
    assert np.isfinite(est.theta).all() and est.n_resets == 1


def test_follow_under_a_constant_input_prints_strict_json_and_counts_the_bound(case,
                                                                             tmp_path):
    _, _, models, exps = case
    n = 200  # both outputs' covariance is first bounded at sample 87 (measured; 700 before)
    e = exps[0]
    const = replace(e, inputs=np.repeat(e.inputs[:, 40:41] + [[10.0], [0.5]], n, axis=1),
                    outputs=np.repeat(e.outputs[:, 40:41], n, axis=1)
                    + np.random.default_rng(1).normal(size=(2, n)),
                    measured=np.ones((2, n), bool), t=np.arange(n) * 0.5)
    log = tmp_path / "const.csv"
    export_csv(const, log)
    res = run("online", "--models", models, "--follow", log, "--format", "json",
              "--estimator", "rls", "--forgetting", "0.9", "--prior", "mean")
    assert res.exit_code == 0, res.output
    lines = res.stdout.splitlines()
    assert len(lines) == n
    docs = [_strict(ln) for ln in lines]
    last = docs[-1]
    for o in ("depression", "width"):
        assert all(v is not None for v in last[o]["params"].values())
        assert last[o]["events"]["covariance_bounded"] > 0
        assert last[o]["events"]["resets"] == 0
    assert "covariance bounded" in res.stderr.strip().splitlines()[-1]


# ------------------------------------------------------------------------------------ gate
def test_the_gate_rule_by_hand():
    gate = InnovationGate(k_sigma=5.0, window=50, warmup=10, patience=3)
    for k in range(20):
        assert gate.admit(1.0 if k % 2 else -1.0)
    sigma = 1.482602218505602          # 1.4826 x median |e| = 1.4826 x 1
    assert gate.sigma == pytest.approx(sigma)
    assert gate.admit(5.0 * sigma - 1e-9)
    assert not gate.admit(5.0 * sigma + 1e-6)
    assert not gate.admit(-1e6) and not gate.admit(1e6)            # 3 in a row: refused
    assert gate.admit(1e6)                                          # the 4th: opened
    assert gate.admit(1e6) and gate.admit(0.5) and not gate.admit(1e6)
    assert (gate.n_rejected, gate.n_opened, gate.n_seen) == (4, 1, 28)
    early = InnovationGate()
    assert all(early.admit(x) for x in [0.1] * 9 + [1e6])           # warm-up: no gating
    with pytest.raises(GtawidError, match="k_sigma must be a number > 0"):
        InnovationGate(k_sigma=0)


def test_the_gate_sigma_is_numpy_s_median_of_the_last_window():
    gate = InnovationGate(window=7, warmup=3)
    recent = []
    for x in np.random.default_rng(0).standard_cauchy(300):
        gate.admit(x)
        recent = (recent + [abs(x)])[-7:]
        assert gate.sigma == pytest.approx(1.482602218505602 * np.median(recent), rel=1e-12)


def _follow_json(models, log, *extra):
    res = run("online", "--models", models, "--follow", log, "--format", "json", *extra)
    assert res.exit_code == 0, res.output
    return [_strict(ln) for ln in res.stdout.splitlines()]


def test_one_spike_is_gated_the_run_is_the_run_without_that_sample(case, tmp_path):
    _, _, models, exps = case
    e = exps[0]
    k = 60
    spiked, missing = e.outputs.copy(), e.outputs.copy()
    spiked[1, k] = 1e6
    missing[1, k] = np.nan
    logs = {}
    for name, y in (("spike", spiked), ("missing", missing)):
        logs[name] = tmp_path / f"{e.name}.{name}.csv"
        export_csv(replace(e, outputs=y, measured=np.isfinite(y)), logs[name])
    spike, ref = _follow_json(models, logs["spike"]), _follow_json(models, logs["missing"])
    by_line = {d["line"]: d for d in ref}
    gated = [d for d in spike if d["width"]["gated"]]
    assert [d["k"] for d in gated] == [k]
    assert spike[-1]["width"]["events"]["gated"] == 1
    for d in spike:
        if d["k"] > k:
            r = by_line[d["line"]]["width"]
            np.testing.assert_allclose(list(d["width"]["params"].values()),
                                       list(r["params"].values()), rtol=1e-12)
            np.testing.assert_allclose(d["width"]["predictions"], r["predictions"],
                                       rtol=1e-12)
    # without the gate the spike spoils the rest of the weld
    raw = _follow_json(models, logs["spike"], "--gate", "none")
    b0 = [d["width"]["params"]["b0"] for d in raw if d["k"] > k]
    assert abs(b0[-1] - by_line[raw[-1]["line"]]["width"]["params"]["b0"]) > 100.0


def test_gate_option_is_checked(case):
    _, _, models, _ = case
    assert_user_error(run("online", "--models", models, "--follow", "-", "--gate", "-1"),
                      "--gate must be a number > 0 (robust sigmas) or none, got '-1'")


# ----------------------------------------------------------------------- one cell rule
def test_an_inf_output_cell_is_the_same_error_in_load_and_follow(case, tmp_path):
    _, _, models, exps = case
    e = exps[0]
    log = tmp_path / "w.csv"
    export_csv(e, log)
    text = log.read_text().splitlines()
    cells = text[30].split(",")
    cells[-1] = "inf"
    text[30] = ",".join(cells)
    log.write_text("\n".join(text) + "\n")
    want = "line 31: column 'width': 'inf' is not a finite number"
    assert_user_error(run("load", log, "--out", tmp_path / "s.h5"), want)
    res = run("online", "--models", models, "--follow", log)
    assert res.exit_code == 2 and want in res.stderr.strip().splitlines()[-1], res.output
