"""Tests of gtawid.sim.excitation: ranges, holds, the cross-correlation bound, PRBS/GBN.

Oracles: the known m-sequence properties (period 2^n - 1, 2^(n-1) ones) checked by running
the register; binomial statistics for GBN switching. The cross-correlation and the
persistence order themselves (gtawid.core.persistence) are tested in
test_core_persistence.py.
"""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gtawid.errors import GtawidError
from gtawid.sim.excitation import (KINDS, MAX_HOLD_FACTOR, PRBS_DEGREES, Excitation,
                                   ExcitationSpec, design_excitation, prbs_bits, prbs_degree)
from gtawid.core.persistence import cross_correlation, run_lengths
from gtawid.io.store import read_experiments, write_experiments

# Explicit limits (the paper's Section 4.2 values, written here so the library tests do
# not depend on the TOML).
OP = {"current": 120.0, "arc_length": 3.0}
RANGE = {"current": (105.0, 135.0), "arc_length": (1.0, 5.0)}
LIMITS = SimpleNamespace(operating_point=OP, permitted_range=RANGE)


@st.composite
def specs(draw, kinds=KINDS) -> ExcitationSpec:
    """Any valid spec (max_xcorr 1: no redraws); holds up to 8 periods."""
    samples = draw(st.integers(20, 300))
    period = draw(st.sampled_from([0.1, 0.25, 0.5, 1.0]))
    longest = min(samples * period / 4, 8 * period)
    kind = draw(st.sampled_from(kinds))
    shortest = 1.01 * period if kind == "gbn" else 0.05 * period  # gbn: p_sw < 1
    min_hold = draw(st.one_of(st.none(), st.floats(shortest, max(shortest, longest))))
    return ExcitationSpec(
        kind=kind, samples=samples, period=period,
        min_hold=min_hold, levels=draw(st.integers(2, 9)),
        amplitude=draw(st.floats(0.01, 1.0)), seed=draw(st.integers(0, 2**32)),
        max_xcorr=1.0, max_lag=draw(st.integers(0, 10)))


def design(**kw) -> Excitation:
    return design_excitation(ExcitationSpec(**kw), LIMITS)


# ------------------------------------------------------------------- validation

@pytest.mark.parametrize("field, value, fragment", [
    ("kind", "sine", "kind must be one of multilevel, prbs, gbn, got 'sine'"),
    ("samples", 5, "samples must be an int in 20..1000000, got 5"),
    ("samples", 20.0, "samples must be an int in 20..1000000, got 20.0"),
    ("period", 0.0, "period must be a number > 0 (s), got 0.0"),
    ("period", math.nan, "period must be"),
    ("min_hold", -1.0, "min_hold must be None or a number > 0"),
    ("min_hold", 26.0, "<= samples*period/4 = 25 s"),
    ("levels", 1, "levels must be an int >= 2, got 1"),
    ("amplitude", 0.0, "amplitude must be a number in (0, 1], got 0.0"),
    ("amplitude", 1.5, "got 1.5"),
    ("seed", -1, "seed must be an int >= 0, got -1"),
    ("max_xcorr", 0.0, "max_xcorr must be a number in (0, 1], got 0.0"),
    ("max_lag", 101, "max_lag must be an int in 0..100, got 101"),
    ("max_draws", 0, "max_draws must be an int >= 1, got 0"),
    ("levels", True, "levels must be an int >= 2, got True"),
])
def test_spec_rejects_bad_values(field, value, fragment):
    with pytest.raises(GtawidError, match=None) as err:
        ExcitationSpec(**{field: value})
    assert fragment in str(err.value)


def test_spec_dict_round_trip_and_unknown_field():
    spec = ExcitationSpec(kind="gbn", min_hold=1.5, seed=7)
    assert ExcitationSpec.from_dict(json.loads(json.dumps(spec.to_dict()))) == spec
    with pytest.raises(GtawidError, match="unknown field.*colour"):
        ExcitationSpec.from_dict({"colour": 1})


@pytest.mark.parametrize("limits, fragment", [
    (SimpleNamespace(operating_point={**OP, "current": 140.0}, permitted_range=RANGE),
     "operating_point['current'] = 140.0 is outside the permitted range 105.0..135.0"),
    (SimpleNamespace(operating_point=OP, permitted_range={**RANGE, "arc_length": (5, 1)}),
     "permitted_range['arc_length'] must be (low, high) with low < high, got (5, 1)"),
    (SimpleNamespace(operating_point={"current": 120.0}, permitted_range=RANGE),
     "operating_point['arc_length'] must be a finite number, got None"),
    (object(), "limits must have mappings operating_point and permitted_range"),
])
def test_bad_limits_are_named(limits, fragment):
    with pytest.raises(GtawidError) as err:
        design_excitation(ExcitationSpec(), limits)
    assert fragment in str(err.value)


# -------------------------------------------------------------------------- PRBS

# The hand-written register gtawid used before scipy.signal.max_len_seq, kept here as the
# oracle, with its table of primitive polynomials (exponents of the non-zero terms but 1).
OLD_POLYNOMIALS = {
    2: (2, 1), 3: (3, 2), 4: (4, 3), 5: (5, 3), 6: (6, 5), 7: (7, 6), 8: (8, 6, 5, 4),
    9: (9, 5), 10: (10, 7), 11: (11, 9), 12: (12, 11, 10, 4), 13: (13, 12, 11, 8),
    14: (14, 13, 12, 2), 15: (15, 14), 16: (16, 15, 13, 4)}


def old_lfsr_bits(taps: tuple[int, ...], state: int, count: int) -> np.ndarray:
    n, out = taps[0], np.empty(count, dtype=np.uint8)
    for k in range(count):
        out[k] = state & 1
        fb = 0
        for s in (n - t for t in taps):
            fb ^= state >> s
        state = (state >> 1) | ((fb & 1) << (n - 1))
    return out


def cyclic_shift_of(a: np.ndarray, b: np.ndarray) -> bool:
    """``a`` is ``b`` rotated by some k (the bytes of ``a`` found inside ``b`` twice)."""
    twice = np.concatenate([b, b]).astype(np.uint8)
    return a.size == b.size and twice.tobytes().find(a.astype(np.uint8).tobytes()) >= 0


def register_windows(bits: np.ndarray, degree: int) -> np.ndarray:
    """The ``degree`` bits from every cyclic start k of one period ``bits``, each read as
    the integer ``sum_j bit_j 2**j`` (one number per register content: counting distinct
    numbers is counting distinct contents, without 65,535 tuples in a set, 0.5 s)."""
    wrapped = np.concatenate([bits, bits[:degree - 1]]).astype(np.int64)
    return (np.lib.stride_tricks.sliding_window_view(wrapped, degree)
            @ (1 << np.arange(degree, dtype=np.int64)))


def test_the_old_register_hand_case():
    # x^3 + x^2 + 1 from state 001, stepped by hand: 001 100 010 101 110 111 011 001
    assert old_lfsr_bits((3, 2), 1, 8).tolist() == [1, 0, 0, 1, 0, 1, 1, 1]


@pytest.mark.parametrize("degree", list(PRBS_DEGREES))
def test_prbs_is_an_m_sequence_and_matches_the_old_register(degree):
    period = 2 ** degree - 1
    for reverse in (False, True):
        bits = prbs_bits(degree, 1, 2 * period, reverse)
        assert np.array_equal(bits[:period], bits[period:])
        # every non-zero register content once per period: the definition of an m-sequence
        windows = register_windows(bits[:period], degree)
        assert np.unique(windows).size == period and not (windows == 0).any()
        assert int(bits[:period].sum()) == 2 ** (degree - 1)
    if degree != 8:     # scipy's polynomial is the reciprocal of the old one, but at 8
        old = old_lfsr_bits(OLD_POLYNOMIALS[degree], 1, period)
        assert cyclic_shift_of(prbs_bits(degree, 1, period, reverse=True), old)
        # every initial state is one phase of the same sequence
        for state in (2, period // 3 + 1, period):
            assert cyclic_shift_of(prbs_bits(degree, state, period), old[::-1])


def test_prbs_bad_state():
    with pytest.raises(GtawidError) as err:
        prbs_bits(3, 0, 4)
    assert "state" in str(err.value) and "1..7" in str(err.value) and "got 0" in str(err.value)


def test_prbs_degree_covers_the_bits():
    assert [prbs_degree(b) for b in (1, 3, 4, 40, 63, 64)] == [2, 2, 3, 6, 6, 7]
    assert prbs_degree(10 ** 6) == max(PRBS_DEGREES)


def test_prbs_over_one_full_period_is_balanced():
    exc = design(kind="prbs", samples=63, period=0.5, min_hold=0.5, max_xcorr=1.0, max_lag=5)
    for name, u in zip(exc.input_names, exc.inputs):
        assert int(np.sum(u == u.max())) == 32  # 2^(6-1) ones in a period of 63
        assert u.max() == RANGE[name][1] and u.min() == RANGE[name][0]
    assert not np.array_equal(exc.inputs[0] == exc.inputs[0].max(),
                              exc.inputs[1] == exc.inputs[1].max())


# --------------------------------------------------------------------- the design

@settings(max_examples=30, deadline=None)
@given(specs())
def test_every_sample_inside_the_permitted_and_amplitude_range(spec):
    exc = design_excitation(spec, LIMITS)
    assert exc.inputs.shape == (2, spec.samples)
    np.testing.assert_allclose(exc.t, np.arange(spec.samples) * spec.period)
    for name, u in zip(exc.input_names, exc.inputs):
        lo, hi = RANGE[name]
        a, x = spec.amplitude, OP[name]
        assert np.all(u >= lo) and np.all(u <= hi)
        tol = 1e-9 * (hi - lo)
        assert np.all(u >= x - a * (x - lo) - tol) and np.all(u <= x + a * (hi - x) + tol)
        expected_levels = spec.levels if spec.kind == "multilevel" else 2
        assert np.unique(u).size <= expected_levels


@settings(max_examples=30, deadline=None)
@given(specs(kinds=("multilevel", "prbs")))
def test_holds_are_at_least_min_hold_except_the_last(spec):
    exc = design_excitation(spec, LIMITS)
    h = exc.hold_samples
    assert h * spec.period >= exc.min_hold - 1e-9 and (h - 1) * spec.period < exc.min_hold
    for u in exc.inputs:
        holds = run_lengths(u)[:-1]
        assert np.all(holds >= h)
        if spec.kind == "multilevel":
            assert np.all(holds <= MAX_HOLD_FACTOR * h)
        else:
            assert np.all(holds % h == 0)


@settings(max_examples=20, deadline=None)
@given(specs().map(lambda s: ExcitationSpec(**{**s.to_dict(), "samples": s.samples + 100})),
       st.floats(0.35, 1.0))
def test_xcorr_bound_holds_and_is_reported_truthfully(spec, bound):
    spec = ExcitationSpec(**{**spec.to_dict(), "max_xcorr": bound})
    try:
        exc = design_excitation(spec, LIMITS)
    except GtawidError as e:
        assert "draws" in str(e)
        return
    lags, r = cross_correlation(exc.inputs[0], exc.inputs[1], spec.max_lag)
    np.testing.assert_array_equal(exc.lags, lags)
    np.testing.assert_allclose(exc.xcorr, r)
    assert exc.max_abs_xcorr == pytest.approx(np.max(np.abs(r)))
    assert exc.max_abs_xcorr <= bound
    assert abs(exc.xcorr[exc.lags == exc.max_xcorr_lag][0]) == exc.max_abs_xcorr


@settings(max_examples=15, deadline=None)
@given(specs())
def test_same_seed_same_design(spec):
    a, b = design_excitation(spec, LIMITS), design_excitation(spec, LIMITS)
    np.testing.assert_array_equal(a.inputs, b.inputs)
    assert a.draws == b.draws


@pytest.mark.parametrize("kind", KINDS)
def test_different_seeds_differ(kind):
    a, b = design(kind=kind, seed=0), design(kind=kind, seed=1)
    assert not np.array_equal(a.inputs, b.inputs)


def test_redraws_are_deterministic_streams_and_give_up_with_a_clear_error():
    exc = design(kind="multilevel", seed=0, max_xcorr=0.18)
    assert exc.draws > 1 and exc.max_abs_xcorr <= 0.18
    same = design(kind="multilevel", seed=0, max_xcorr=0.18, max_draws=exc.draws)
    np.testing.assert_array_equal(same.inputs, exc.inputs)
    with pytest.raises(GtawidError, match=rf"in {exc.draws - 1} draws"):
        design(kind="multilevel", seed=0, max_xcorr=0.18, max_draws=exc.draws - 1)


def test_impossible_bound_raises():
    with pytest.raises(GtawidError) as err:
        design(kind="multilevel", max_xcorr=0.01, max_draws=200)
    msg = str(err.value)
    assert "no multilevel excitation with max |xcorr| <= 0.01" in msg
    assert "200 draws" in msg and "too tight for 200 samples" in msg


def test_gbn_switching_rate_matches_p_sw():
    p = 0.5 / 2.0  # period / min_hold
    n, runs = 2000, 3
    switches = sum(int(np.sum(np.diff(u) != 0))
                   for seed in range(runs)
                   for u in design(kind="gbn", samples=n, min_hold=2.0, seed=seed,
                                   max_xcorr=1.0).inputs)
    trials = 2 * runs * (n - 1)
    assert abs(switches - p * trials) < 4 * math.sqrt(trials * p * (1 - p))


def test_default_min_hold_follows_the_t95_rule():
    assert design().min_hold == pytest.approx(5 * 0.5)
    assert design().hold_samples == 5
    lim = SimpleNamespace(operating_point=OP, permitted_range=RANGE, t95_ratio=(8.0, 15.0))
    exc = design_excitation(ExcitationSpec(period=0.25), lim)
    assert exc.min_hold == pytest.approx(2.0) and exc.hold_samples == 8
    lim = SimpleNamespace(operating_point=OP, permitted_range=RANGE, t95_ratio=(15.0, 20))
    with pytest.raises(GtawidError, match="default min_hold 7.5 s"):
        design_excitation(ExcitationSpec(samples=20, max_lag=5), lim)


def test_multilevel_levels_are_evenly_spaced_inside_the_range():
    exc = design(levels=3, amplitude=0.5, max_xcorr=1.0)
    assert set(np.unique(exc.inputs[0])) <= {112.5, 120.0, 127.5}
    assert set(np.unique(exc.inputs[1])) <= {2.0, 3.0, 4.0}


def test_design_is_persistently_exciting():
    exc = design(seed=4)
    assert exc.pe_max_order == 50
    assert exc.pe_order == {"current": 50, "arc_length": 50, "joint": 50}


# ------------------------------------------------------------- result object

def test_frames_dict_csv_and_experiment():
    exc = design(kind="gbn", seed=2, samples=60)
    frame = exc.to_frame()
    assert list(frame.columns) == ["t", "current", "arc_length"]
    np.testing.assert_array_equal(frame[["current", "arc_length"]].to_numpy().T, exc.inputs)

    rows = [line.split(",") for line in exc.to_csv().splitlines()]
    assert rows[0] == ["t", "current", "arc_length"]
    np.testing.assert_array_equal(np.array(rows[1:], dtype=float),
                                  np.vstack([exc.t, exc.inputs]).T)

    back = Excitation.from_dict(json.loads(json.dumps(exc.to_dict())))
    np.testing.assert_array_equal(back.inputs, exc.inputs)
    np.testing.assert_array_equal(back.xcorr, exc.xcorr)
    assert back.spec == exc.spec and back.pe_order == exc.pe_order
    with pytest.raises(GtawidError, match="missing or malformed field"):
        Excitation.from_dict({"t": []})

    summary = exc.summary_frame()
    assert summary["input"].tolist() == ["current", "arc_length"]
    for row, u in zip(summary.itertuples(), exc.inputs):
        switches = int(np.sum(np.diff(u) != 0))
        assert (row.min, row.max, row.mean) == (u.min(), u.max(), pytest.approx(u.mean()))
        assert row.switches == switches and row.levels == np.unique(u).size
        assert row.mean_hold_s == pytest.approx(60 * 0.5 / (switches + 1))
        assert row.kind == "gbn" and row.max_abs_xcorr == exc.max_abs_xcorr


def test_to_experiment_round_trips_through_the_store(tmp_path):
    exc = design(seed=5)
    e = exc.to_experiment("design1")
    assert e.name == "design1" and e.period == 0.5 and e.n == 200
    assert np.isnan(e.outputs).all() and not e.measured.any()
    assert dict(e.operating_point) == OP and e.attrs["excitation"] == exc.spec.to_dict()
    np.testing.assert_array_equal(e.input_deviations()[0], exc.inputs[0] - 120.0)
    (back,) = read_experiments(write_experiments(tmp_path / "s.h5", [e]))
    np.testing.assert_array_equal(back.inputs, exc.inputs)
    assert back.attrs["excitation"]["seed"] == 5 and back.attrs["draws"] == exc.draws


@pytest.mark.parametrize("min_hold", [0.5, 0.3])
def test_gbn_refuses_a_hold_of_one_period_or_less(min_hold):
    # p_sw = period / min_hold >= 1 would be a deterministic square wave: both inputs
    # perfectly correlated, so 1000 draws failed with misleading advice before.
    with pytest.raises(GtawidError, match=r"min_hold must be > period = 0.5 s for gbn.*"
                                          r"deterministic square wave"):
        design(kind="gbn", period=0.5, min_hold=min_hold)
    assert design(kind="gbn", period=0.5, min_hold=0.6).max_abs_xcorr <= 0.3


@pytest.mark.parametrize("bad", [
    {"spec": 5}, {"t": ["x"]}, {"permitted_range": [1, 2]}, {"period": "fast"}])
def test_excitation_from_dict_malformed_fields_raise_gtawid_error(bad):
    good = design(kind="gbn", seed=2, samples=60).to_dict()
    with pytest.raises(GtawidError, match="excitation"):
        Excitation.from_dict({**good, **bad})


def test_xcorr_and_summary_rows_render_as_their_frames_do():
    """`excite` prints its summary and writes --xcorr from rows (no pandas); the bytes are
    those of the frames, the xcorr table with one pair and with three (set by hand)."""
    import dataclasses

    from gtawid.report.tables import as_table, render

    exc = design(seed=3)
    r = exc.xcorr[::-1] * 0.5
    three = dataclasses.replace(exc, pair_xcorr={("a", "b"): exc.xcorr, ("a", "c"): r,
                                                 ("b", "c"): -r})
    for e in (exc, three):
        rows = e.xcorr_rows()
        assert len(rows) == e.lags.size
        assert render(rows, "csv") == render(e.xcorr_frame(), "csv")
    assert list(three.xcorr_rows()[0]) == ["lag", "xcorr", "a:b", "a:c", "b:c"]
    for fmt in ("text", "csv"):
        assert render(as_table(exc.summary_rows()), fmt) == render(exc.summary_frame(), fmt)
