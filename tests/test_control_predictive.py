"""MIMO GPC on the MA model: constraints, predictive decoupling, offset-free tracking.

Oracles: numpy least squares on the stacked cost (unconstrained optimum), a brute-force
grid of the constrained problem, the cost function itself evaluated by an explicit loop,
and the plant simulated independently by :func:`gtawid.sim.ma_plant.simulate_experiment`.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, strategies as st

from gtawid.control.predictive import (Constraints, FIRModel, Horizons, costed,
                                       dynamic_matrix, plan_moves, reference)
from gtawid.errors import ControlError


def random_fir(rng, n_out=2, n_in=2, L=12):
    g = np.zeros((n_out, n_in, L))
    for o in range(n_out):
        for c in range(n_in):
            d = rng.integers(1, 4)
            g[o, c, d + 1:d + 1 + rng.integers(1, 5)] = rng.normal(size=1)
    return FIRModel(g, rng.normal(size=n_out))


def cost(x, G, free, w, q, lam, owner):
    """J evaluated term by term (independent of the solver's stacking)."""
    yhat = G @ x.ravel() + free
    return (sum(q[owner[r]] * (yhat[r] - w[r]) ** 2 for r in range(len(w)))
            + sum(lam[c] * x[c, i] ** 2 for c in range(x.shape[0]) for i in range(x.shape[1])))


def problem(seed, nu=2):
    rng = np.random.default_rng(seed)
    fir = random_fir(rng)
    hz = Horizons((3, 3), (10, 12), nu)
    step = fir.step_responses(hz.longest)
    G = dynamic_matrix(step, hz)
    free = costed(fir.free_dynamic(rng.normal(size=(2, 30)), hz.longest), hz)
    w = reference(np.array([0.3, -0.2]), np.array([1.0, 2.0]), np.array([0.5, 0.5]), hz)
    owner = np.concatenate([np.full(8, 0), np.full(10, 1)])
    return G, free, w, hz, owner


def test_dynamic_matrix_entries_are_step_responses():
    rng = np.random.default_rng(1)
    fir = random_fir(rng)
    hz = Horizons((2, 4), (6, 9), 3)
    S = fir.step_responses(9)
    G = dynamic_matrix(S, hz)
    # row (output 1, j = 7), column (input 0, move i = 2): S[1, 0, 5]
    row = (6 - 2 + 1) + (7 - 4)
    assert G[row, 0 * 3 + 2] == S[1, 0, 5]
    # a step response is the cumulative sum of the kernel, checked by a loop
    assert S[0, 1, 6] == pytest.approx(sum(fir.kernels[0, 1, m] for m in range(7)))


def test_unconstrained_is_least_squares_optimum():
    G, free, w, hz, owner = problem(2)
    q, lam = np.array([1.0, 0.5]), np.array([0.1, 0.2])
    x = plan_moves(G, free, w, output_weight=q, input_weight=lam, horizons=hz,
                   u_prev=np.zeros(2))
    H = G.T @ np.diag(q[owner]) @ G + np.diag(np.repeat(lam, 2))
    want = np.linalg.solve(H, G.T @ np.diag(q[owner]) @ (w - free))
    assert x.ravel() == pytest.approx(want, abs=1e-10)
    # and no perturbation lowers the cost
    rng = np.random.default_rng(0)
    j0 = cost(x, G, free, w, q, lam, owner)
    for _ in range(20):
        assert cost(x + 1e-3 * rng.normal(size=x.shape), G, free, w, q, lam, owner) > j0


@pytest.mark.parametrize("rate", [None, np.array([10.0, 10.0])])
def test_constrained_equals_unconstrained_when_inactive(rate):
    G, free, w, hz, owner = problem(3)
    kw = dict(output_weight=np.ones(2), input_weight=np.array([0.1, 0.1]), horizons=hz,
              u_prev=np.array([120.0, 3.0]))
    free_x = plan_moves(G, free, w, **kw)
    wide = Constraints(np.array([-1e3, -1e3]), np.array([1e3, 1e3]), rate, "qp")
    assert plan_moves(G, free, w, constraints=wide, **kw) == pytest.approx(free_x, abs=1e-8)


def test_active_bounds_match_a_brute_force_grid():
    G, free, w, hz, owner = problem(4, nu=1)
    q, lam = np.ones(2), np.array([0.05, 0.05])
    u_prev = np.array([0.0, 0.0])
    x_free = plan_moves(G, free, w, output_weight=q, input_weight=lam, horizons=hz,
                        u_prev=u_prev)
    lim = 0.5 * np.abs(x_free[:, 0]).min()
    cons = Constraints(-np.full(2, lim), np.full(2, lim))
    x = plan_moves(G, free, w, output_weight=q, input_weight=lam, horizons=hz,
                   u_prev=u_prev, constraints=cons)
    grid = np.linspace(-lim, lim, 401)
    # the same J as cost(), term by term, at every point of the 401 x 401 grid at once
    pts = np.stack(np.meshgrid(grid, grid, indexing="ij"), -1).reshape(-1, 2)  # (a, b)
    yhat = pts @ G.T + free
    every = (q[owner] * (yhat - w) ** 2).sum(1) + (lam * pts ** 2).sum(1)
    k = int(np.argmin(every))
    assert every[k] == pytest.approx(cost(pts[k][:, None], G, free, w, q, lam, owner),
                                     rel=1e-12)
    assert cost(x, G, free, w, q, lam, owner) <= every[k] + 1e-12
    assert np.abs(x).max() <= lim + 1e-12


@given(seed=st.integers(0, 10_000), lo=st.floats(105, 125), width=st.floats(1, 10),
       rate=st.one_of(st.none(), st.floats(0.2, 5.0)), mode=st.sampled_from(["qp", "clip"]))
def test_moves_never_leave_the_permitted_range(seed, lo, width, rate, mode):
    G, free, w, hz, owner = problem(seed % 50)
    u_prev = np.array([lo + width / 2, 3.0])
    cons = Constraints(np.array([lo, 1.0]), np.array([lo + width, 5.0]),
                       None if rate is None else np.array([rate, rate]), mode)
    x = plan_moves(G, 50 * free, w, output_weight=np.ones(2),
                   input_weight=np.array([1e-3, 1e-3]), horizons=hz, u_prev=u_prev,
                   constraints=cons)
    u = u_prev + x[:, 0]
    assert np.all(u >= cons.lower - 1e-7) and np.all(u <= cons.upper + 1e-7)
    if rate is not None:
        assert np.all(np.abs(x[:, 0]) <= rate + 1e-7)
    if mode == "qp":   # the whole plan, not only the applied move
        traj = u_prev[:, None] + np.cumsum(x, axis=1)
        assert np.all(traj >= cons.lower[:, None] - 1e-7)
        assert np.all(traj <= cons.upper[:, None] + 1e-7)


def test_decoupled_loops_converge_to_the_mimo_optimum():
    G, free, w, hz, owner = problem(5)
    kw = dict(output_weight=np.array([1.0, 0.3]), input_weight=np.array([0.1, 0.2]),
              horizons=hz, u_prev=np.zeros(2))
    mimo = plan_moves(G, free, w, **kw)
    errs = [np.abs(plan_moves(G, free, w, pairing=[0, 1], loop_cost="all", iterations=n,
                              **kw) - mimo).max() for n in (1, 5, 200)]
    assert errs[2] < 1e-8 and errs[0] > errs[1] > errs[2]
    # with constraints too (separable per input: block coordinate descent still converges)
    cons = Constraints(np.array([-0.05, -0.05]), np.array([0.05, 0.05]))
    mimo_c = plan_moves(G, free, w, constraints=cons, **kw)
    dec_c = plan_moves(G, free, w, constraints=cons, pairing=[0, 1], loop_cost="all",
                       iterations=300, **kw)
    q, lam = kw["output_weight"], kw["input_weight"]
    assert cost(dec_c, G, free, w, q, lam, owner) == pytest.approx(
        cost(mimo_c, G, free, w, q, lam, owner), rel=1e-6)


def test_paired_loops_reach_a_nash_point_not_the_optimum():
    G, free, w, hz, owner = problem(5)
    kw = dict(output_weight=np.array([1.0, 0.3]), input_weight=np.array([0.1, 0.2]),
              horizons=hz, u_prev=np.zeros(2))
    mimo = plan_moves(G, free, w, **kw)
    nash = plan_moves(G, free, w, pairing=[0, 1], loop_cost="paired", iterations=300, **kw)
    q, lam = kw["output_weight"], kw["input_weight"]
    assert cost(nash, G, free, w, q, lam, owner) > cost(mimo, G, free, w, q, lam, owner)
    # at the Nash point loop 0 cannot improve its own output's cost by moving alone
    own = lambda x: cost(x, G[owner == 0], free[owner == 0], w[owner == 0],  # noqa: E731
                         q, np.array([lam[0], 0.0]), np.zeros((owner == 0).sum(), int))
    for d in (1e-3, -1e-3):
        moved = nash.copy()
        moved[0, 0] += d
        assert own(moved) > own(nash)


@pytest.mark.parametrize("kw, frag", [
    (dict(lower=[135.0, 1.0], upper=[105.0, 5.0]), "infeasible constraint"),
    (dict(lower=[105.0, 1.0], upper=[135.0, 5.0], rate=[1.0, 0.0]), "rate limits"),
    (dict(lower=[105.0, 1.0], upper=[135.0, 5.0], mode="bogus"), "mode"),
])
def test_bad_constraints(kw, frag):
    with pytest.raises(ControlError, match=frag):
        Constraints(**{k: (np.array(v) if isinstance(v, list) else v) for k, v in kw.items()})


def test_initial_inputs_outside_the_range_are_infeasible():
    c = Constraints(np.array([105.0, 1.0]), np.array([135.0, 5.0]))
    with pytest.raises(ControlError, match="initial current 140"):
        c.check_start(np.array([140.0, 3.0]), ("current", "arc_length"))


def test_horizon_shorter_than_the_delay():
    g = np.zeros((1, 1, 12))
    g[0, 0, 9:] = 1.0      # delay 8: first effect at lag 9
    with pytest.raises(ControlError, match="not longer than the delay"):
        Horizons((1,), (8,), 1).check(FIRModel(g, np.zeros(1)), ("h",))


def _raw_sweeps(G, free, w, q, lam, owner, n):
    """Paired-loop Gauss-Seidel sweeps written out with numpy lstsq (no fallback)."""
    x = np.zeros((2, 2))
    sq = np.sqrt(q[owner])
    steps = []
    for _ in range(n):
        old = x.copy()
        for c in (0, 1):
            r = owner == c
            cols, other = slice(2 * c, 2 * c + 2), slice(2 - 2 * c, 4 - 2 * c)
            A = np.vstack([sq[r, None] * G[r][:, cols], np.sqrt(lam[c]) * np.eye(2)])
            b = np.concatenate([sq[r] * (w[r] - free[r] - G[r][:, other] @ x[1 - c]),
                                np.zeros(2)])
            x[c] = np.linalg.lstsq(A, b, rcond=None)[0]
        steps.append(np.abs(x - old).max())
    return x, np.array(steps)


@pytest.mark.parametrize("seed, diverges", [(7, True), (40, True), (42, False)])
def test_sweeps_that_do_not_converge_fall_back_to_mimo(seed, diverges):
    """Random 2x2 plants paired 0-0, 1-1: on some the paired sweeps diverge (the step
    between sweeps grows), and plan_moves reports it and returns the MIMO plan."""
    G, free, w, hz, owner = problem(seed)
    q, lam = np.array([1.0, 0.3]), np.array([0.1, 0.2])
    kw = dict(output_weight=q, input_weight=lam, horizons=hz, u_prev=np.zeros(2))
    _, steps = _raw_sweeps(G, free, w, q, lam, owner, 40)
    rate = steps[-1] / steps[-2]            # the asymptotic contraction of the sweeps
    assert (rate > 1) == diverges
    info = {}
    x = plan_moves(G, free, w, pairing=[0, 1], iterations=300, info=info, **kw)
    assert info["fallback"] == diverges and np.all(np.isfinite(x))
    assert info["radius"] == pytest.approx(rate, rel=1e-3)
    if diverges:
        assert x == pytest.approx(plan_moves(G, free, w, **kw), abs=1e-12)
    else:
        assert x == pytest.approx(_raw_sweeps(G, free, w, q, lam, owner, 300)[0], abs=1e-8)


def test_the_loop_counts_its_fallbacks():
    """full-rls's on-line models make the paired sweeps diverge at some samples (gas-step,
    individual:6): each such sample is counted and runs the MIMO plan, inputs finite."""
    from gtawid.control.study import Models, control_run
    from gtawid.io.paper import load_paper

    paper = load_paper()
    r = control_run("individual:6", "gas-step", "full-rls", paper=paper, process=paper.process,
                    models=Models.from_paper(paper), seed=1)
    radius = r.estimates["sweep_radius"]
    assert r.metrics["sweep_fallbacks"] == int(np.sum(radius >= 1)) > 0
    assert np.isfinite(r.inputs).all()


@given(seed=st.integers(0, 10_000), n_blocks=st.integers(1, 3), nu=st.integers(1, 4),
       rate=st.booleans())
def test_feasibility_in_python_floats_is_the_numpy_test(seed, n_blocks, nu, rate):
    """_feasible (Python floats) against the array expression it replaced, on plans whose
    inputs land on, inside and outside the bounds (moves rounded to a coarse grid, so
    that sums hit a bound exactly)."""
    from gtawid.control.predictive import _feasible

    rng = np.random.default_rng(seed)
    x = np.round(rng.normal(scale=0.6, size=n_blocks * nu), 1)
    u_prev = np.round(rng.uniform(-0.5, 0.5, n_blocks), 1)
    lo, hi = -np.round(rng.uniform(0, 1, n_blocks), 1), np.round(rng.uniform(0, 1, n_blocks), 1)
    r = np.round(rng.uniform(0.1, 1.0, n_blocks), 1) if rate else None
    cons = Constraints(lo - 1e-12, hi, r).limits()
    moves = x.reshape(n_blocks, nu)
    u = u_prev[:, None] + moves.cumsum(axis=1)
    expect = not ((u < cons.lower[:, None]).any() or (u > cons.upper[:, None]).any()
                  or (r is not None and (np.abs(moves) > r[:, None]).any()))
    assert _feasible(x, n_blocks, nu, u_prev, cons) == expect


def test_weights_and_models_changed_between_samples_give_each_ones_plan():
    """The weight rows are cached by the weights' bytes: weights and models that change
    from call to call (an adaptive model, a retuning) each get the optimum of their own
    J, the normal equations solved directly, and a repeated call the very same bits."""
    from gtawid.control.predictive import plan_moves
    problems = [problem(s) for s in (3, 4)]
    weights = [(np.array([1.0, 0.5]), np.array([0.1, 0.2])),
               (np.array([0.2, 3.0]), np.array([2.0, 0.05]))]
    first = {}
    for G, free, w, hz, owner in problems * 2:
        for q, lam in weights * 2:
            x = plan_moves(G, free, w, output_weight=q, input_weight=lam, horizons=hz,
                           u_prev=np.zeros(2))
            Q = np.diag(q[owner])
            want = np.linalg.solve(G.T @ Q @ G + np.diag(np.repeat(lam, 2)),
                                   G.T @ Q @ (w - free))
            assert x.ravel() == pytest.approx(want, abs=1e-10)
            key = (id(G), q.tobytes(), lam.tobytes())
            assert x.tobytes() == first.setdefault(key, x.tobytes())


def test_each_constraints_gets_its_own_loop_limits():
    """The decoupled loops' limits are made once per Constraints: a plan under narrower
    ranges (a new Constraints) keeps within those, not within the first one's."""
    from gtawid.control.predictive import Constraints, plan_moves
    G, free, w, hz, owner = problem(5)
    w = w + 50.0                                      # far away: the ranges bind
    for half in (100.0, 0.5, 0.05, 0.5):
        cons = Constraints(-np.full(2, half), np.full(2, half))
        assert [tuple(lim.lower) for lim in cons.loop_limits()] == [(-half,), (-half,)]
        x = plan_moves(G, free, w, output_weight=np.ones(2), input_weight=np.full(2, 0.1),
                       horizons=hz, u_prev=np.zeros(2), constraints=cons, pairing=[0, 1],
                       loop_cost="all", iterations=3)
        u = np.cumsum(x, axis=1)
        assert np.all(np.abs(u) <= half + 1e-9)
        if half < 1.0:
            assert np.isclose(np.abs(u).max(), half)  # it binds: the range was imposed
