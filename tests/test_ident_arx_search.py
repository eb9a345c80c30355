"""The ARX model class: the exhaustive structure search (against a brute-force least-squares
oracle), the fit (against statsmodels OLS), recovery of simulated ARX plants, and the
readers (static gain, poles and zeros, step response, k-step prediction) against
scipy.signal on hand-made models."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import signal

from gtawid.core.experiment import Experiment
from gtawid.errors import SearchError
from gtawid.ident.arx_search import arx_rss_table, arx_stack, search_arx
from gtawid.ident.search import Grid

OP = {"current": 0.0, "arc_length": 0.0}


def arx_plant(rng, truth, n=400, sigma=0.05, b0=1.0, inputs=("current", "arc_length"),
              name="1", unmeasured=0.0):
    """One experiment of a simulated ARX plant: ``truth`` {output: (a, {input: (delay,
    [b_1, ..])})}, random +-1 inputs held 1..4 samples, equation error ``sigma``, a
    fraction ``unmeasured`` of the output samples not measured."""
    levels = rng.choice([-1.0, 1.0], size=(len(inputs), n))
    hold = np.minimum(np.cumsum(rng.integers(1, 5, size=n)), n - 1)
    u = np.zeros((len(inputs), n))
    for c in range(len(inputs)):
        u[c] = levels[c][np.searchsorted(hold, np.arange(n))]
    ys = []
    for a, ch in truth.values():
        den = np.r_[1.0, -np.asarray(a, float)]
        y = b0 / den.sum() + signal.lfilter([1.0], den, sigma * rng.normal(size=n))
        for c, name_ in enumerate(inputs):
            if name_ in ch:
                d, b = ch[name_]
                y += signal.lfilter(np.r_[np.zeros(d + 1), b], den, u[c])
        ys.append(y)
    y = np.vstack(ys)
    measured = rng.random(y.shape) >= unmeasured
    return Experiment(name, 1.0, u, np.where(measured, y, np.nan), measured,
                      np.arange(n, dtype=float), input_names=tuple(inputs),
                      output_names=tuple(truth), operating_point={i: 0.0 for i in inputs})


def brute_force_rss(ad, grid, offsets="joint", base=None):
    """Every ARX structure by numpy lstsq on the explicit design (``individual``: the
    output and its lags minus each experiment's ``base``, no intercept)."""
    data = ad.data
    z = data.offset_matrix() if offsets == "joint" else np.zeros((data.n, 0))
    shift = (np.zeros(data.n) if base is None
             else np.array([base[e] for e in data.experiments])[data.group])
    y, ylags = data.y - shift, ad.ylags - shift[:, None]
    out = {}
    windows = [(d, m) for d in range(grid.max_delay + 1) for m in range(1, grid.max_order + 1)]
    for na in range(ad.max_na + 1):
        for combo in itertools.product(windows, repeat=len(data.inputs)):
            x = np.hstack([z, ylags[:, :na], data.columns(dict(zip(data.inputs, combo)))])
            r = y - x @ np.linalg.lstsq(x, y, rcond=None)[0]
            out[(na,) + sum(combo, ())] = float(r @ r)
    return out


@pytest.mark.parametrize("n_exp, unmeasured, offsets", [(1, 0.0, "joint"),
                                                       (2, 0.1, "joint"),
                                                       (2, 0.0, "individual")])
def test_arx_rss_table_equals_brute_force_lstsq(n_exp, unmeasured, offsets):
    rng = np.random.default_rng(7)
    truth = {"depression": ([0.6], {"current": (1, [0.5, 0.3]), "arc_length": (0, [-0.4])})}
    exps = [arx_plant(rng, truth, n=150, name=str(k), unmeasured=unmeasured)
            for k in range(n_exp)]
    grid = Grid(2, 3)
    ad = arx_stack(exps, "depression", grid.max_lag, max_na=2)
    base = {"0": 2.4, "1": 2.6} if offsets == "individual" else None
    table = arx_rss_table(ad, grid, offsets=offsets, base=base)
    oracle = brute_force_rss(ad, grid, offsets, base)
    assert table.shape == (3, 3, 3, 3, 3) and len(oracle) == table.size
    for (na, d1, m1, d2, m2), rss in oracle.items():
        assert_allclose(table[na, d1, m1 - 1, d2, m2 - 1], rss, rtol=1e-10)


@pytest.mark.parametrize("criterion", ["bic", "aic"])
def test_search_ranks_every_na_as_the_brute_force_criterion(criterion):
    # the search keeps one na's table at a time: its choice and its ranked candidates
    # are those of the criterion over every structure by lstsq, p = 2 intercepts + na
    # + M1 + M2, ranked with ties in index order
    rng = np.random.default_rng(8)
    truth = {"depression": ([1.1, -0.3], {"current": (1, [0.5, 0.3]),
                                          "arc_length": (0, [-0.4])})}
    exps = [arx_plant(rng, truth, n=150, name=str(k)) for k in range(2)]
    grid = Grid(2, 3)
    ad = arx_stack(exps, "depression", grid.max_lag, max_na=3)
    oracle = brute_force_rss(ad, grid)
    penalty = {"aic": 2.0, "bic": np.log(ad.n)}[criterion]
    value = {s: ad.n * np.log(r / ad.n) + penalty * (2 + s[0] + s[2] + s[4])
             for s, r in oracle.items()}
    ranked = sorted(oracle, key=lambda s: value[s])          # stable: index order
    res = search_arx(ad, grid, criterion=criterion, top=7)
    assert (res.na, res.structure) == (ranked[0][0], {"current": ranked[0][1:3],
                                                      "arc_length": ranked[0][3:5]})
    rows = res.top_rows(10)
    assert len(rows) == 7 and rows[0]["chosen"] and not any(r["chosen"] for r in rows[1:])
    assert [(r["na"], r["d_current"], r["M_current"], r["d_arc_length"],
             r["M_arc_length"]) for r in rows] == ranked[:7]
    for r, s in zip(rows, ranked):
        assert_allclose(r["rss"], oracle[s], rtol=1e-10)
        assert_allclose(r[criterion], value[s], rtol=1e-10)
    # the table kept is the chosen na's; every na's structures are counted
    assert res.rss.shape == (3, 3, 3, 3) and res.n_structures == 4 * 81
    assert_allclose(res.rss[res.structure["current"][0], res.structure["current"][1] - 1,
                            res.structure["arc_length"][0],
                            res.structure["arc_length"][1] - 1], oracle[ranked[0]],
                    rtol=1e-10)
    other = "aic" if criterion == "bic" else "bic"
    with pytest.raises(SearchError, match=f"ranked its structures by {criterion}"):
        res.top_rows(3, other)


def hand_design(exps, output, fit, na, structure):
    """The ARX regressors of ``fit``'s rows written out from the experiments: one
    intercept column per experiment, y(k-1..k-na), u_c(k-d-1 .. k-d-M)."""
    names = list(dict.fromkeys(fit.experiment_of_row.tolist()))
    rows = []
    for e_name, k in zip(fit.experiment_of_row, fit.sample_index):
        e = next(x for x in exps if x.name == e_name)
        y = e.outputs[e.output_names.index(output)]
        u = e.input_deviations()
        row = [float(e_name == n) for n in names] + [y[k - i] for i in range(1, na + 1)]
        for c, inp in enumerate(e.input_names):
            d, m = structure[inp]
            row += [u[c, k - d - j] for j in range(1, m + 1)]
        rows.append(row)
    return np.array(rows)


def test_arx_fit_equals_statsmodels_ols_and_models_json_round_trips():
    from statsmodels.regression.linear_model import OLS

    from gtawid.core.model import MAModel
    from gtawid.ident.identify import Settings, identify

    rng = np.random.default_rng(11)
    truth = {"depression": ([1.2, -0.4], {"current": (2, [0.5, 0.2]),
                                          "arc_length": (0, [-0.3])}),
             "width": ([0.8], {"current": (1, [0.3]), "arc_length": (3, [0.4, 0.2])})}
    exps = [arx_plant(rng, truth, n=300, name=str(k)) for k in (1, 2)]
    result = identify(exps, Settings(grid=Grid(4, 3), model_class="arx", max_na=3, jobs=1))
    doc = result.to_dict()
    assert doc["settings"]["model_class"] == "arx" and doc["settings"]["max_na"] == 3
    for name, mf in result.models.items():
        assert doc["models"][name]["model_class"] == "arx"
        for out, r in mf.outputs.items():
            s, f = r.search, r.fit
            x = hand_design(exps, out, f, s.na, s.structure)
            ols = OLS(f.y, x).fit()
            assert_allclose(f.params, ols.params, rtol=1e-8, atol=1e-10)
            assert_allclose(f.bse, ols.bse, rtol=1e-8)
            assert_allclose(f.conf_int(), ols.conf_int(), rtol=1e-8, atol=1e-10)
            assert f.model.na == s.na == len(doc["models"][name]["outputs"][out]["ar"]
                                             ["coefficients"])
    back = MAModel.from_dict(doc["models"]["general"])
    assert back.model_class == "arx"
    assert_allclose(back.static_gain(), result.models["general"].model.static_gain())


def test_ftest_grows_na_by_the_classical_f_test():
    from statsmodels.regression.linear_model import OLS

    p = float(np.exp(-1 / 5))
    truth = {"depression": ([p], {"current": (1, [1 - p]), "arc_length": (0, [0.5])})}
    rng = np.random.default_rng(2)
    exps = [arx_plant(rng, truth, n=400, name="1")]
    grid = Grid(3, 3)
    ad = arx_stack(exps, "depression", grid.max_lag, 3)
    res = search_arx(ad, grid, criterion="ftest")
    assert (res.na, res.structure) == want(*truth["depression"], ("current", "arc_length"))
    grow = [t for t in res.tests if t["move"] == "grow na"]
    assert [t["to"][0] for t in grow] == [1]
    small = dict(zip(res.inputs, zip(grow[0]["from"][1::2], grow[0]["from"][2::2])))
    fits = [OLS(ad.data.y, np.hstack([np.ones((ad.n, 1)), ad.ylags[:, :na],
                                         ad.data.columns(small)])).fit() for na in (0, 1)]
    assert_allclose(grow[0]["p_value"], fits[1].compare_f_test(fits[0])[1], rtol=1e-8)


def search_case(truth, n, grid, max_na, seed, sigma=0.05, inputs=("current", "arc_length")):
    rng = np.random.default_rng(seed)
    exps = [arx_plant(rng, truth, n=n, sigma=sigma, inputs=inputs, name=str(k))
            for k in (1, 2)]
    out = {}
    for o in truth:
        ad = arx_stack(exps, o, grid.max_lag, max_na)
        out[o] = search_arx(ad, grid)
    return out


def want(a, ch, inputs):
    return len(a), {i: (ch[i][0], len(ch[i][1])) for i in inputs}


@pytest.mark.parametrize("tau", [2.0, 10.0, 100.0])
def test_search_recovers_first_order_channels(tau):
    p = float(np.exp(-1 / tau))
    truth = {"depression": ([p], {"current": (2, [1 - p]), "arc_length": (0, [-(1 - p)])})}
    res = search_case(truth, 800, Grid(4, 3), 3, seed=int(tau))["depression"]
    assert (res.na, res.structure) == want(*truth["depression"], ("current", "arc_length"))


def test_search_recovers_second_order_and_a_nonminimum_phase_channel():
    # poles 0.9 and 0.6 (time constants about 9.5 and 2 samples); the current channel's
    # zero is at 1.5, outside the unit circle (nonminimum phase)
    a = [1.5, -0.54]
    truth = {"depression": (a, {"current": (1, [-0.4, 0.6]), "arc_length": (3, [0.2])})}
    res = search_case(truth, 800, Grid(4, 3), 3, seed=5)["depression"]
    assert (res.na, res.structure) == want(*truth["depression"], ("current", "arc_length"))


def test_search_recovers_a_coupled_3x3_plant():
    ins = ("u1", "u2", "u3")
    truth = {"y1": ([0.7], {"u1": (0, [0.5]), "u2": (1, [0.3, 0.2]), "u3": (2, [-0.2])}),
             "y2": ([0.5, 0.2], {"u1": (2, [0.4]), "u2": (0, [0.6]), "u3": (1, [0.3])}),
             "y3": ([0.85], {"u1": (1, [-0.1, 0.2]), "u2": (2, [0.15]), "u3": (0, [0.3])})}
    found = search_case(truth, 600, Grid(2, 2), 2, seed=9, inputs=ins)
    for o, res in found.items():
        assert (res.na, res.structure) == want(*truth[o], ins), o


def hand_arx():
    """A hand-made 2x2 ARX model: depression with poles 0.9, 0.5 and a nonminimum-phase
    current channel; width first order."""
    from gtawid.core.model import Channel, MAModel, OutputModel

    dep = OutputModel({"current": Channel(2, 2, (-0.3, 0.5)),
                       "arc_length": Channel(0, 1, (-0.4,))}, intercept=1.0,
                      ar=(1.4, -0.45))
    wid = OutputModel({"current": Channel(1, 1, (0.2,)),
                       "arc_length": Channel(3, 2, (0.5, 0.3))}, intercept=20.0, ar=(0.8,))
    return MAModel({"depression": dep, "width": wid}, model_class="arx")


def tf(om, u):
    """scipy's (num, den) of one ARX channel, in powers of z^-1 padded to equal length."""
    ch = om.channels[u]
    num, den = ch.impulse_response(), om.denominator
    n = max(num.size, den.size)
    return np.r_[num, np.zeros(n - num.size)], np.r_[den, np.zeros(n - den.size)]


def test_static_gain_is_b1_over_a1_as_scipy_freqz_at_zero_frequency():
    from gtawid.analysis.gains import relative_gain_array, static_gain

    model = hand_arx()
    phi = static_gain(model)
    for i, o in enumerate(model.output_names):
        for j, u in enumerate(model.inputs):
            h = signal.freqz(*tf(model.outputs[o], u), worN=[0.0])[1][0]
            assert_allclose(phi[i, j], h.real, rtol=1e-12)
    assert_allclose(relative_gain_array(phi), phi * np.linalg.inv(phi).T, rtol=1e-12)


@pytest.mark.filterwarnings("ignore::scipy.signal.BadCoefficients")   # the delays' zeros
def test_step_response_and_poles_equal_scipy_dlti():
    from gtawid.analysis.dynamics import analyze_channels

    model = hand_arx()
    done = analyze_channels(model, 0.5, None)
    for o, oa in done.items():
        om = model.outputs[o]
        for u, ca in oa.channels.items():
            num, den = tf(om, u)
            sys_ = signal.dlti(num, den, dt=0.5)
            step = signal.dstep(sys_, n=ca.step.size)[1][0][:, 0]
            assert_allclose(ca.step, step, rtol=1e-10, atol=1e-12)
            assert_allclose(ca.step[-1], om.gain(u), rtol=1e-5)
            assert_allclose(np.sort_complex(ca.poles),
                            np.sort_complex(signal.tf2zpk([1.0], om.denominator)[1]),
                            atol=1e-12)
            assert ca.to_dict()["stable"]
    cur = done["depression"].channels["current"]
    assert cur.nonminimum_phase
    assert_allclose(cur.zeros, [0.5 / 0.3], rtol=1e-12)     # -0.3 z + 0.5 = 0


def test_predict_equals_scipy_lfilter_from_the_steady_state():
    model = hand_arx()
    rng = np.random.default_rng(3)
    u = rng.normal(size=(2, 60))
    y = model.predict(u)
    for i, (o, om) in enumerate(model.outputs.items()):
        want_y = om.intercept / om.denominator.sum() + sum(
            signal.lfilter(om.channels[c].impulse_response(), om.denominator, u[k])
            for k, c in enumerate(model.inputs))
        # the recursion written out: y(k) = b0 + sum a_i y(k-i) + sum b u(k-d-j)
        rec = np.full(60 + 5, om.intercept / om.denominator.sum())
        for k in range(60):
            t = k + 5
            rec[t] = om.intercept + sum(a * rec[t - i] for i, a in enumerate(om.ar, 1))
            for c, ch in enumerate(om.channels.values()):
                rec[t] += sum(b * (u[c, k - ch.delay - j] if k - ch.delay - j >= 0 else 0)
                              for j, b in enumerate(ch.coefficients, 1))
        assert_allclose(y[i], want_y, rtol=1e-12)
        assert_allclose(y[i], rec[5:], rtol=1e-10)


def test_kstep_errors_of_the_true_arx_one_step_is_the_equation_error():
    from gtawid.ident.diagnostics import kstep_errors

    model = hand_arx()
    om = model.outputs["depression"]
    rng = np.random.default_rng(4)
    n = 300
    u = rng.normal(size=(2, n))
    e = 0.1 * rng.normal(size=n)
    y = om.intercept / om.denominator.sum() + signal.lfilter([1.0], om.denominator, e) + sum(
        signal.lfilter(om.channels[c].impulse_response(), om.denominator, u[k])
        for k, c in enumerate(model.inputs))
    exp = Experiment("1", 1.0, u, np.vstack([y, y]), np.ones((2, n), bool),
                     np.arange(n, dtype=float), operating_point=OP)
    rows = np.arange(100, n)
    got = kstep_errors(om, [exp], "depression", {"1": rows}, horizons=5)
    assert got["n_samples"] == rows.size
    assert_allclose(got["rms"][0], np.sqrt(np.mean(e[rows] ** 2)), rtol=1e-9)
    # k steps ahead: the error is the equation error filtered by the first k taps of 1/A
    h = signal.lfilter([1.0], om.denominator, np.r_[1.0, np.zeros(9)])
    for k in range(1, 6):
        ek = sum(h[j] * e[rows - j] for j in range(k))
        assert_allclose(got["rms"][k - 1], np.sqrt(np.mean(ek ** 2)), rtol=1e-9)
    # na = 0: the inputs' part alone, the same at every horizon
    ma = dataclasses.replace(om, ar=())
    got = kstep_errors(ma, [exp], "depression", {"1": rows}, horizons=3)
    want_e = y[rows] - ma.intercept - sum(
        np.convolve(u[k], om.channels[c].impulse_response())[:n][rows]
        for k, c in enumerate(model.inputs))
    assert_allclose(got["rms"], [np.sqrt(np.mean(want_e ** 2))] * 3, rtol=1e-12)


def test_delta_method_jacobian_equals_finite_differences():
    from gtawid.analysis.uncertainty import arx_gains, gain_jacobian

    names = ["b0", "depression[1]", "depression[2]", "current[1]", "current[2]",
             "arc_length[1]"]
    theta = np.array([1.0, 1.4, -0.45, -0.3, 0.5, -0.4])
    ins = ("current", "arc_length")
    jac = gain_jacobian(names, ins, "depression", theta)
    num = np.empty_like(jac)
    for p in range(theta.size):
        step = np.zeros_like(theta)
        step[p] = 1e-6
        num[:, p] = (arx_gains(names, ins, "depression", theta + step)
                     - arx_gains(names, ins, "depression", theta - step)) / 2e-6
    assert_allclose(jac, num, rtol=1e-6, atol=1e-9)
    assert_allclose(arx_gains(names, ins, "depression", theta),
                    hand_arx().static_gain()[0], rtol=1e-12)


@pytest.mark.filterwarnings("ignore::scipy.signal.BadCoefficients")
def test_controller_model_of_an_arx_is_its_exact_step_response_and_level():
    from gtawid.control.predictive import FIRModel

    model = hand_arx()
    fir = FIRModel.from_model(model)
    assert_allclose(fir.intercept, [om.intercept / om.denominator.sum()
                                    for om in model.outputs.values()], rtol=1e-12)
    S = fir.step_responses(60)
    for o, om in enumerate(model.outputs.values()):
        for c, u in enumerate(model.inputs):
            step = signal.dstep(signal.dlti(*tf(om, u), dt=1.0), n=61)[1][0][:, 0]
            assert_allclose(S[o, c], step, rtol=1e-10, atol=1e-12)
    assert_allclose(fir.static_gain(), model.static_gain(), rtol=1e-5)
    # the free response: the model's output with the inputs held from k on
    rng = np.random.default_rng(8)
    past = rng.normal(size=(2, 40))
    held = np.hstack([past, np.repeat(past[:, -1:], 11, axis=1)])
    free = fir.free_dynamic(past, 10)
    for o, om in enumerate(model.outputs.values()):
        y = om.as_fir().predict(held, 0.0)
        want_y = model.predict(held)[o] - om.intercept / om.denominator.sum()
        assert_allclose(free[o], want_y[40:51], atol=1e-9)        # y(k .. k+10), k = 40
        assert_allclose(y, want_y, atol=1e-9)


def test_online_tracks_an_arx_model_in_its_moving_average_form():
    from gtawid.errors import OnlineError
    from gtawid.online.realtime import OnlineSettings, run_online

    from gtawid.core.model import Channel, MAModel, OutputModel

    # every delay >= 1: y(k+1) needs no input after u(k-1), so its prediction is exact
    model = MAModel({o: OutputModel({"current": Channel(1, 2, (-0.3, 0.5)),
                                     "arc_length": Channel(2, 1, (-0.4,))},
                                    intercept=b0, ar=ar)
                     for o, b0, ar in (("depression", 1.0, (1.4, -0.45)),
                                       ("width", 20.0, (0.8,)))}, model_class="arx")
    rng = np.random.default_rng(12)
    u = rng.normal(size=(2, 200))
    y = model.predict(u)                           # noise-free: the model is the truth
    exp = Experiment("1", 1.0, u, y, np.ones((2, 200), bool), np.arange(200, dtype=float),
                     operating_point=OP)
    run = run_online(exp, model, OP, "rls", OnlineSettings("rls", horizon=1))
    for o, om in model.outputs.items():
        tr = run.tracks[o]
        assert tr.exact >= 1
        # exact but for the truncation of 1/A at a 1e-6 decay of its slowest pole
        assert np.nanmax(np.abs(tr.errors[50:, 0])) < 1e-4
        assert_allclose(tr.params[-1], [om.intercept / om.denominator.sum(), 1.0],
                        rtol=1e-6)
    with pytest.raises(OnlineError, match="estimator"):
        run_online(exp, model, OP, "full", OnlineSettings("no-such", horizon=1))


# the ARX plant of the full-parameter tests: y = 0.6 y(k-1) - 0.2 y(k-2) + B u + e
FULL_TRUTH = {"depression": ([0.6, -0.2], {"current": (1, [0.5, -0.3]),
                                           "arc_length": (2, [0.4])}),
              "width": ([0.7], {"current": (1, [0.2]), "arc_length": (1, [-0.6, 0.3])})}


def full_arx_model(truth, b0=1.0, scale=0.7):
    """The ARX model of ``truth``'s structure with its coefficients times ``scale`` (a
    prior that is not the truth)."""
    from gtawid.core.model import Channel, MAModel, OutputModel

    return MAModel({o: OutputModel({u: Channel(d, len(b), tuple(scale * np.asarray(b)))
                                    for u, (d, b) in ch.items()},
                                   intercept=b0, ar=tuple(scale * np.asarray(a)))
                    for o, (a, ch) in truth.items()}, model_class="arx")


def arx_design(u, y, om, level):
    """The ARX regression ``[1, u_c(k-lag).., y(k-1)..y(k-na)]`` of every sample, built
    by shifting: inputs 0 and outputs ``level`` before the record."""
    n = y.size

    def lag(x, j, before):
        return np.r_[np.full(j, before), x[:n - j]]

    cols = [np.ones(n)]
    for c, ch in enumerate(om.channels.values()):
        cols += [lag(u[c], j, 0.0) for j in ch.lags]
    cols += [lag(y, i, level) for i in range(1, om.na + 1)]
    return np.column_stack(cols)


def test_online_full_on_an_arx_model_is_least_squares_over_its_regressors():
    from statsmodels.regression.linear_model import OLS

    from gtawid.online.realtime import OnlineSettings, run_online

    rng = np.random.default_rng(31)
    exp = arx_plant(rng, FULL_TRUTH, n=300, sigma=0.05)
    model = full_arx_model(FULL_TRUTH)
    # a flat prior and no forgetting: the estimate is the least-squares fit of the ARX
    # regression on the samples seen (the gate and the bound left off: OLS has neither)
    s = OnlineSettings("full", forgetting=1.0, p0=1e8, horizon=3, gate=None, p_max=None)
    run = run_online(exp, model, OP, "full", s)
    for o, om in model.outputs.items():
        tr = run.tracks[o]
        y = exp.outputs[exp.output_names.index(o)]
        X = arx_design(exp.inputs, y, om, om.intercept / om.denominator.sum())
        assert tr.param_names[-om.na:] == tuple(f"a[{i}]" for i in range(1, om.na + 1))
        assert tr.params.shape[1] == X.shape[1]
        ols = OLS(y, X).fit()
        assert_allclose(tr.params[-1], ols.params, rtol=1e-8, atol=1e-10)
        k = 150                                     # and after the first 151 samples
        assert_allclose(tr.params[k], OLS(y[:k + 1], X[:k + 1]).fit().params,
                        rtol=1e-7, atol=1e-9)
        # the truth recovered from the prior 0.7 x truth, within 4 of its standard errors
        a, chans = FULL_TRUTH[o]
        want = np.r_[1.0, np.concatenate([b for _, b in chans.values()]), a]
        assert np.all(np.abs(tr.params[-1] - want) < 4 * tr.bse[-1])
        assert_allclose(tr.bse[-1], ols.bse, rtol=0.05)


def test_online_full_arx_predictions_feed_back_their_predictions():
    from gtawid.online.realtime import OnlineSettings, OnlineStream, run_online

    rng = np.random.default_rng(32)
    exp = arx_plant(rng, FULL_TRUTH, n=120, sigma=0.05, unmeasured=0.1)
    model = full_arx_model(FULL_TRUTH)
    K = 4
    s = OnlineSettings("full", horizon=K)
    run = run_online(exp, model, OP, "full", s)
    u = exp.inputs
    for o, om in model.outputs.items():
        tr = run.tracks[o]
        row = exp.output_names.index(o)
        y = exp.outputs[row]
        q = 1 + sum(ch.order for ch in om.channels.values())
        # the outputs the tracker regresses on: measured, else the estimate's prediction
        level = om.intercept / om.denominator.sum()
        filled = np.empty(y.size)
        for k in range(y.size):
            past = [filled[k - i] if k - i >= 0 else level for i in range(1, om.na + 1)]
            theta = tr.params[k - 1] if k else np.r_[om.intercept, _coefs(om), om.ar]
            x = np.r_[1.0, [u[c, k - j] if k - j >= 0 else 0.0
                            for c, ch in enumerate(om.channels.values()) for j in ch.lags]]
            filled[k] = y[k] if np.isfinite(y[k]) else x @ theta[:q] + past @ theta[q:]
        for k in (30, 77, 110):                    # hand recursion, inputs held at u(k-1)
            theta = tr.params[k]
            hist = {j: filled[j] for j in range(k - om.na + 1, k + 1)}
            for m in range(1, K + 1):
                t = k + m
                x = np.r_[1.0, [u[c, min(t - j, k - 1)]
                                for c, ch in enumerate(om.channels.values())
                                for j in ch.lags]]
                hist[t] = x @ theta[:q] + sum(theta[q + i - 1] * hist[t - i]
                                              for i in range(1, om.na + 1))
                assert_allclose(tr.predictions[k, m - 1], hist[t], rtol=1e-12)
    # the live stream gives the same numbers
    stream = OnlineStream(model, OP, "full", s, experiment=exp.name)
    for k in range(exp.n_samples if hasattr(exp, "n_samples") else u.shape[1]):
        st = stream.step(u[:, k], exp.outputs[:, k])
        for o in model.outputs:
            assert_allclose(st.params[o], run.tracks[o].params[k], rtol=1e-12)
            assert_allclose(st.predictions[o], run.tracks[o].predictions[k], rtol=1e-12)


def _coefs(om):
    return np.concatenate([ch.coefficients for ch in om.channels.values()])


def test_fit_model_class_from_the_process_and_the_option(tmp_path):
    import dataclasses
    import json

    from helpers import assert_user_error, one_input_process, run
    from gtawid.io.process import read_process
    from gtawid.io.store import write_experiments

    path = one_input_process(tmp_path / "p.toml", dead_time=0.0, extra=(
        '[process.search]\nmax_delay = 2\nmax_order = 2\nmodel_class = "arx"\nmax_na = 2\n'))
    proc = read_process(path)
    rng = np.random.default_rng(21)
    truth = {"gap": ([0.8], {"power": (1, [0.01])})}
    exps = []
    for k in (1, 2):
        e = arx_plant(rng, truth, n=200, sigma=0.01, inputs=("power",), name=str(k))
        exps.append(dataclasses.replace(e, inputs=500 + e.inputs, process=proc,
                                        operating_point={"power": 500.0}))
    store = write_experiments(tmp_path / "s.h5", exps)
    out = tmp_path / "m.json"
    r = run("fit", store, "-o", out, "--jobs", "1")
    assert r.exit_code == 0, r.output
    doc = json.loads(out.read_text())
    assert doc["settings"]["model_class"] == "arx" and doc["settings"]["max_na"] == 2
    gen = doc["models"]["general"]
    assert gen["model_class"] == "arx" and gen["outputs"]["gap"]["ar"]["na"] == 1
    assert (gen["outputs"]["gap"]["channels"]["power"]["delay"],
            gen["outputs"]["gap"]["channels"]["power"]["order"]) == (1, 1)
    for cmd in (("analyze", out), ("rga", out)):
        assert run(*cmd).exit_code == 0, cmd
    r = run("fit", store, "-o", out, "--jobs", "1", "--model-class", "ma", "--force")
    assert r.exit_code == 0, r.output
    doc = json.loads(out.read_text())
    assert "model_class" not in doc["models"]["general"] and "ar" not in \
        doc["models"]["general"]["outputs"]["gap"]
    assert_user_error(run("fit", store, "-o", tmp_path / "k.json", "--model-class",
                          "fir-kernel", "--max-na", "2"), "--max-na")
    assert_user_error(run("fit", store, "-o", tmp_path / "k.json", "--model-class", "ma",
                          "--max-na", "2"), "--max-na")


def test_arx_fit_summary_and_frame_name_the_output_lags():
    from gtawid.ident.arx_search import individual_lags
    from gtawid.ident.fit import fit_lagged

    rng = np.random.default_rng(1)
    truth = {"depression": ([0.5], {"current": (0, [0.4]), "arc_length": (1, [0.2])})}
    ad = arx_stack([arx_plant(rng, truth, n=120)], "depression", 3, 2)
    fit = fit_lagged(ad.data, {"current": (0, 1), "arc_length": (1, 1)},
                     ar_lags=individual_lags(ad, 2, "joint", None))
    assert fit.param_names == ("b0", "depression[1]", "depression[2]", "current[1]",
                               "arc_length[1]")
    assert fit.summary().startswith("depression: na=2, current: d=0, M=1")
    assert list(fit.to_frame().index) == list(fit.param_names)
    assert fit.to_dict()["ar"] == {"na": 2, "coefficients": list(fit.params[1:3])}


def test_na_at_max_na_is_flagged_at_the_edge():
    from gtawid.ident.identify import Settings, identify

    rng = np.random.default_rng(13)
    truth = {"depression": ([1.5, -0.56], {"current": (0, [0.3]), "arc_length": (0, [0.2])}),
             "width": ([0.0], {"current": (0, [0.3]), "arc_length": (1, [0.2])})}
    exp = arx_plant(rng, truth, n=300, name="1")
    result = identify([exp], Settings(grid=Grid(1, 2), model_class="arx", max_na=1,
                                      general=False, jobs=1))
    outs = result.to_dict()["models"]["1"]["outputs"]
    assert outs["depression"]["ar"] == {**outs["depression"]["ar"], "na": 1,
                                        "at_edge": ["na"]}
    assert outs["width"]["ar"]["at_edge"] == []        # na 0 < max_na 1
    assert any("depression: na 1 = max_na" in n for n in result.edge_notes())


def test_control_models_of_an_arx_file_are_its_moving_average_form():
    from gtawid.control.study import Models
    from gtawid.core.model import ModelSet

    model = hand_arx()
    general = with_intercepts(model, {"1": 1.0, "2": 2.0})
    models = Models.from_set(ModelSet({"1": model, "general": general}, OP), "m.json")
    assert models.general.model_class == "ma"
    for o, om in general.outputs.items():
        a1 = om.denominator.sum()
        assert_allclose(models.intercepts()[list(general.outputs).index(o)],
                        np.mean([1.0 / a1, 2.0 / a1]), rtol=1e-12)
    assert_allclose(models.general.static_gain(), general.static_gain(), rtol=1e-5)


def with_intercepts(model, icpt):
    """``model`` as a pooled model of the experiments of ``icpt`` ({name: b0})."""
    from gtawid.core.model import MAModel

    return MAModel({o: dataclasses.replace(om, intercept=dict(icpt))
                    for o, om in model.outputs.items()}, tuple(icpt), model_class="arx")


def test_general_arx_with_individual_offsets_keeps_each_experiments_level():
    from gtawid.ident.identify import Settings, identify

    rng = np.random.default_rng(17)
    truth = {"depression": ([0.7], {"current": (1, [0.3]), "arc_length": (0, [-0.2])}),
             "width": ([0.5], {"current": (0, [0.4]), "arc_length": (1, [0.3])})}
    exps = [arx_plant(rng, truth, n=250, b0=b0, name=str(k))
            for k, b0 in ((1, 1.0), (2, 1.6))]
    result = identify(exps, Settings(grid=Grid(2, 2), model_class="arx", max_na=2,
                                     offsets="individual", jobs=1))
    gen = result.models["general"].model
    for o, om in gen.outputs.items():
        assert om.na == 1
        for e in ("1", "2"):
            own = result.models[e].model.outputs[o]
            assert_allclose(om.level_for(e), own.level_for(None), rtol=1e-12)
        # the true levels b0 / (1 - a): 1/0.3 and 1.6/0.3 (depression), 2 and 3.2 (width)
        a1 = 1 - truth[o][0][0]
        assert_allclose([om.level_for(e) for e in ("1", "2")], [1.0 / a1, 1.6 / a1],
                        rtol=0.05)


def test_online_cli_full_on_an_arx_models_file_is_least_squares(tmp_path):
    import json

    from statsmodels.regression.linear_model import OLS
    from helpers import OP as PAPER_OP
    from helpers import TRUTH, run, simulate
    from gtawid.core.model import Channel, MAModel, OutputModel
    from gtawid.io.series import read_series
    from gtawid.io.store import write_experiments

    rng = np.random.default_rng(33)
    exps = [simulate("1", 150, rng, unmeasured=0)]
    store = write_experiments(tmp_path / "store.h5", exps)
    ar = {"depression": (0.3,), "width": (0.2, 0.1)}
    model = MAModel({o: OutputModel({u: Channel(d, len(c), c) for u, (d, c) in ch.items()},
                                    intercept=5.0, ar=ar[o])
                     for o, ch in TRUTH.items()}, ("1",), model_class="arx")
    models = tmp_path / "arx.json"
    models.write_text(json.dumps({"format": "gtawid.models/1", "operating_point": PAPER_OP,
                                  "models": {"general": model.to_dict()}}))
    out = tmp_path / "on.h5"
    # p0 1e10: the outputs' lags are near-collinear with the constant (condition numbers
    # 300 and 2300), so a prior of 1e8 still pulls the estimate by 5e-7 relative
    res = run("online", store, "--models", models, "--out", out, "--estimator", "full",
              "--forgetting", "1", "--p0", "1e10", "--gate", "none", "--p-max", "inf",
              "--horizon", "3", "--format", "json")
    assert res.exit_code == 0, res.output
    series = read_series(out, "gtawid.online/1")
    for e in exps:
        g = series.groups[e.name]
        u = e.inputs - np.array([[PAPER_OP[i]] for i in e.input_names])
        for o, om in model.outputs.items():
            assert g.attrs["param_names"][o][-om.na:] == [f"a[{i}]"
                                                          for i in range(1, om.na + 1)]
            y = e.outputs[e.output_names.index(o)]
            X = arx_design(u, y, om, om.intercept / om.denominator.sum())
            assert_allclose(g.data[f"{o}.params"][-1], OLS(y, X).fit().params,
                            rtol=1e-8, atol=1e-10)
            assert np.isfinite(g.data[f"{o}.predictions"][:-3]).all()


def test_fit_batch_arx_fits_each_weld_as_the_models_json_fit(tmp_path):
    import json

    from helpers import assert_user_error, one_input_process, run
    from gtawid.io.batch import BatchResults
    from gtawid.io.process import read_process
    from gtawid.io.store import write_experiments

    path = one_input_process(tmp_path / "p.toml", dead_time=0.0, extra=(
        '[process.search]\nmax_delay = 2\nmax_order = 2\n'))
    proc = read_process(path)
    rng = np.random.default_rng(34)
    truth = {"gap": ([0.7], {"power": (1, [0.02, 0.01])})}
    exps = []
    for k in (1, 2, 3):
        e = arx_plant(rng, truth, n=150, sigma=0.01, inputs=("power",), name=str(k))
        exps.append(dataclasses.replace(e, inputs=500 + e.inputs, process=proc,
                                        operating_point={"power": 500.0}))
    store = write_experiments(tmp_path / "s.h5", exps)
    common = ("--model-class", "arx", "--max-na", "2", "--no-general", "--jobs", "1",
              "--grid", "fixed")
    r = run("fit", store, "-o", tmp_path / "m.json", *common)
    assert r.exit_code == 0, r.output
    want = json.loads((tmp_path / "m.json").read_text())["models"]
    r = run("fit", store, "--out", tmp_path / "b.h5", *common[:-2])
    assert r.exit_code == 0, r.output
    with BatchResults(tmp_path / "b.h5") as b:
        assert sorted(b.names()) == ["1", "2", "3"]
        for name in ("1", "2", "3"):
            got = b.entry(name)
            assert got["model_class"] == "arx" and got["outputs"]["gap"]["ar"]["na"] == 1
            assert got == want[name]          # the same search, fit and diagnostics
    # the general model of a batch is pooled from moving-average Gram matrices
    assert_user_error(run("fit", store, "--out", tmp_path / "g.h5", "--model-class", "arx",
                          "--jobs", "1"), "--no-general")


def test_max_na_without_the_arx_class_is_refused_before_any_file(tmp_path):
    """``--max-na`` given while the class (the option's or the process's default) is not
    arx did nothing: one line, exit 2, nothing written."""
    from helpers import assert_user_error, run

    store = tmp_path / "s.h5"
    assert run("simulate", "--experiments", "1", "--out", store).exit_code == 0
    out = tmp_path / "m.json"
    assert_user_error(run("fit", store, "--out", out, "--max-na", "2", "--max-delay", "3",
                          "--max-order", "2"), "--max-na is for the arx model class",
                      "'ma'")
    assert not out.exists()


def _counting(monkeypatch):
    """Count the RSS tables computed (not taken from a shared block)."""
    from gtawid.ident import search as search_module

    calls = []
    real = search_module._rss_and_gram

    def counted(*args):
        calls.append(args[0].output)
        return real(*args)
    monkeypatch.setattr(search_module, "_rss_and_gram", counted)
    return calls


def test_ma_searches_in_a_shared_block_take_the_arx_searchs_na0_tables(monkeypatch):
    from gtawid.core.regressors import stack
    from gtawid.ident.search import rss_table, search_output, shared_tables

    rng = np.random.default_rng(11)
    truth = {"depression": ([0.6], {"current": (1, [0.5, 0.3]), "arc_length": (0, [-0.4])}),
             "width": ([], {"current": (0, [0.2]), "arc_length": (2, [0.3, 0.1])})}
    exps = [arx_plant(rng, truth, n=150, name=str(k)) for k in range(2)]
    grid = Grid(2, 3)
    own = {o: search_output(stack(exps, o, grid.max_lag), grid) for o in truth}
    other_own = rss_table(stack(exps[:1], "width", grid.max_lag), grid)
    calls = _counting(monkeypatch)
    with shared_tables():
        for o in truth:
            search_arx(arx_stack(exps, o, grid.max_lag, max_na=2), grid)
        assert calls == ["depression", "width"]             # the na = 0 tables
        shared = {o: search_output(stack(exps, o, grid.max_lag), grid) for o in truth}
        assert calls == ["depression", "width"]             # none computed again
        other = search_output(stack(exps[:1], "width", grid.max_lag), grid)
        assert calls[-1] == "width" and len(calls) == 3     # other data: its own table
    for o in truth:
        # the same bits as a search of its own, and the brute-force least squares
        assert np.array_equal(shared[o].rss, own[o].rss)
        assert np.array_equal(shared[o].gram, own[o].gram)
        assert shared[o].structure == own[o].structure
        assert not shared[o].rss.flags.writeable
        oracle = brute_force_rss(arx_stack(exps, o, grid.max_lag, max_na=0), grid)
        for (na, d1, m1, d2, m2), rss in oracle.items():
            assert_allclose(shared[o].rss[d1, m1 - 1, d2, m2 - 1], rss, rtol=1e-10)
    assert np.array_equal(other.rss, other_own)
    # after the block nothing is kept; a block of no room keeps nothing
    search_output(stack(exps, "width", grid.max_lag), grid)
    assert len(calls) == 4
    with shared_tables(max_bytes=0):
        search_arx(arx_stack(exps, "width", grid.max_lag, max_na=2), grid)
        search_output(stack(exps, "width", grid.max_lag), grid)
    assert len(calls) == 6


def test_shared_tables_check_the_data_once_per_search_and_key_on_the_values(monkeypatch):
    """The data check's warning (few residual degrees of freedom) once per search: once
    for the ARX search (its own check; not again for its na = 0 table) and once for an MA
    search that takes a kept table; and a kept table is given only to the same values
    (the same names and grid, another output series: computed again)."""
    import warnings

    from gtawid.core.regressors import stack
    from gtawid.ident.search import rss_table, search_output, shared_tables

    rng = np.random.default_rng(11)
    truth = {"depression": ([0.6], {"current": (1, [0.5, 0.3]), "arc_length": (0, [-0.4])})}
    exps = [arx_plant(rng, truth, n=20, name="1")]
    grid = Grid(1, 4)

    def warned(fn):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            fn()
        return [str(w.message) for w in caught]
    ad = arx_stack(exps, "depression", grid.max_lag, max_na=2)
    alone = warned(lambda: search_output(stack(exps, "depression", grid.max_lag), grid))
    assert len(alone) == 1 and len(warned(lambda: search_arx(ad, grid))) == 1
    calls = _counting(monkeypatch)
    with shared_tables():
        assert len(warned(lambda: search_arx(ad, grid))) == 1
        assert warned(lambda: search_output(stack(exps, "depression", grid.max_lag),
                                            grid)) == alone
        assert len(calls) == 1                              # the MA search's was kept
        other = dataclasses.replace(exps[0], outputs=exps[0].outputs
                                    + rng.normal(size=exps[0].outputs.shape))
        res = []
        warned(lambda: res.append(search_output(stack([other], "depression",
                                                      grid.max_lag), grid)))
        assert len(calls) == 2                              # other values: its own
    warned(lambda: res.append(rss_table(stack([other], "depression", grid.max_lag), grid)))
    assert np.array_equal(res[0].rss, res[1])
