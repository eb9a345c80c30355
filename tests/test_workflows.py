"""The command-level calls: every output is checked before anything is written."""

from __future__ import annotations

import json

import pytest

from gtawid import workflows
from gtawid.errors import GtawidError
from gtawid.ident.identify import Settings
from gtawid.ident.search import Grid
from gtawid.io.store import list_experiments, read_experiments


def test_excite_writes_what_it_says_and_reads_the_paper_defaults(tmp_path):
    done = workflows.excite(seed=3, out=tmp_path / "s.h5", csv=tmp_path / "d.csv")
    assert done.result.inputs.shape == (2, 200) and done.result.period == 0.5
    assert done.files == (f"experiment 'excitation' to {tmp_path / 's.h5'}",
                          str(tmp_path / "d.csv"))
    assert list_experiments(tmp_path / "s.h5") == ["excitation"]


@pytest.mark.parametrize("kw, message", [
    ({"plot": "fig.txt"}, "txt"),
    ({"append": True}, "--append needs --out")])
def test_excite_fails_before_writing_anything(tmp_path, kw, message):
    kw = {k: (tmp_path / v if k == "plot" else v) for k, v in kw.items()}
    with pytest.raises(GtawidError, match=message):
        workflows.excite(csv=tmp_path / "d.csv", **kw)
    assert list(tmp_path.iterdir()) == []


def test_simulate_then_fit_then_report(tmp_path):
    sim = workflows.simulate(tmp_path / "s.h5", seed=1, experiments=["1", "2"])
    assert [e.name for e in sim.result] == ["1", "2"]
    assert [e.name for e in read_experiments(tmp_path / "s.h5")] == ["1", "2"]
    (tmp_path / "diag.md").write_text("keep me\n")
    settings = Settings(grid=Grid(25, 15), jobs=1)
    with pytest.raises(GtawidError, match="diag.md exists"):
        workflows.fit(tmp_path / "s.h5", tmp_path / "m.json", settings,
                      report=tmp_path / "diag.md")
    assert not (tmp_path / "m.json").exists()                 # checked before the work
    assert (tmp_path / "diag.md").read_text() == "keep me\n"
    done = workflows.fit(tmp_path / "s.h5", tmp_path / "m.json", settings,
                         report=tmp_path / "diag.md", force=True)
    # the file holds the models of the store's experiments, fitted on the store's data:
    # refitting each stored structure by plain least squares gives the stored gains
    doc = json.loads((tmp_path / "m.json").read_text())
    assert list(doc["models"]) == ["1", "2", "general"]
    assert doc["settings"]["max_delay"] == 25 and doc["settings"]["max_order"] == 15
    import numpy as np

    stored = {e.name: e for e in read_experiments(tmp_path / "s.h5")}
    for name in ("1", "2"):
        for o, entry in doc["models"][name]["outputs"].items():
            e, j = stored[name], stored[name].output_names.index(o)
            cols, L = [np.ones(e.n)], 40
            for c, (inp, ch) in enumerate(entry["channels"].items()):
                u = e.inputs[c] - e.operating_point[inp]
                for m in range(1, ch["order"] + 1):
                    lag = ch["delay"] + m
                    cols.append(np.r_[np.zeros(lag), u[:-lag]])
            x = np.column_stack(cols)
            rows = np.flatnonzero(e.measured[j] & (np.arange(e.n) >= L))
            beta = np.linalg.lstsq(x[rows], e.outputs[j, rows], rcond=None)[0]
            want = [c for ch in entry["channels"].values() for c in ch["coefficients"]]
            np.testing.assert_allclose(beta[1:], want, rtol=1e-8, atol=1e-10)
            assert entry["n_samples"] == rows.size
    diag = (tmp_path / "diag.md").read_text()
    assert diag.startswith("# Structure search and diagnostics")
    assert all(f"### {m}, {o}" in diag for m in ("1", "2", "general")
               for o in ("depression", "width"))
    rep = workflows.report(tmp_path / "m.json", tmp_path / "out")
    assert len(rep.files) == 7 and set(rep.result.table2) == {"depression", "width"}


def test_excite_writes_the_cross_correlation_it_reports(tmp_path):
    import numpy as np
    import pandas as pd

    done = workflows.excite(seed=2, xcorr=tmp_path / "xc.csv")
    table = pd.read_csv(tmp_path / "xc.csv")
    assert table.lag.tolist() == list(range(-20, 21))
    u = done.result.inputs
    # brute force: r(k) = sum_t (x(t+k) - mx)(y(t) - my) / (n sx sy)
    x, y, n = u[0] - u[0].mean(), u[1] - u[1].mean(), u.shape[1]
    want = [sum(x[t + k] * y[t] for t in range(max(0, -k), min(n, n - k)))
            / (n * u[0].std() * u[1].std()) for k in range(-20, 21)]
    np.testing.assert_allclose(table.xcorr, want, rtol=1e-9, atol=1e-12)
    assert np.abs(table.xcorr).max() == pytest.approx(done.result.max_abs_xcorr, rel=1e-9)


@pytest.mark.parametrize("call", [
    lambda out: workflows.simulate(out, experiments=["1"]),
    lambda out: workflows.excite(out=out)])
def test_an_existing_store_offers_force_or_append(tmp_path, call):
    out = tmp_path / "s.h5"
    out.write_bytes(b"keep")
    with pytest.raises(GtawidError, match="exists; use --force to overwrite or --append"):
        call(out)
    assert out.read_bytes() == b"keep"


def test_fit_reads_its_first_weld_once(tmp_path, monkeypatch):
    """The weld the fit reads first (for its process and the grid check) is handed to its
    task when the tasks run in this process, not read again (and its warnings not said
    twice); with a pool the tasks read it themselves. Oracles: the experiments the store's
    reader builds, counted by a wrapper of io.store._read_experiment, and the bytes of the
    models.json of a fit whose tasks read every weld (Executor.in_process made False)."""
    import gtawid.ident.executor as executor
    import gtawid.io.store as store_io
    from helpers import simulated_case

    store, _, _ = simulated_case(tmp_path, names=("1", "2", "3"))
    real, reads = store_io._read_experiment, []

    def counted(group, name, *args):
        reads.append(name)
        return real(group, name, *args)

    monkeypatch.setattr(store_io, "_read_experiment", counted)
    args = dict(grid="fixed", max_delay=6, max_order=4)
    workflows.fit(store, tmp_path / "m.json", Settings(jobs=1), **args)
    assert reads == ["1", "2", "3"]
    del reads[:]
    workflows.fit(store, tmp_path / "some.json", Settings(jobs=1), experiments=["3", "2"],
                  **args)
    assert reads == ["3", "2"]        # the first asked (its process), then the other's task
    del reads[:]
    monkeypatch.setattr(executor.Executor, "in_process", property(lambda self: False))
    workflows.fit(store, tmp_path / "pool.json", Settings(jobs=1), **args)
    assert reads == ["1", "1", "2", "3"]
    assert (tmp_path / "m.json").read_bytes() == (tmp_path / "pool.json").read_bytes()


def test_fit_opens_the_store_once_for_its_names_and_once_for_its_first_weld(tmp_path,
                                                                            monkeypatch):
    """`fit --grid auto` lists the store once and reads its first weld once (it listed
    it three times and opened it five); the batch then checks it whole once and each
    task reads its weld, all through the one handle the fit keeps open
    (gtawid.io.store.kept_open: it opened the file 2 + 1 + 3 times). Oracle: h5py's own
    File, counted."""
    from helpers import count_h5_opens, simulated_case

    store, _, _ = simulated_case(tmp_path, names=("1", "2", "3"))
    opened = count_h5_opens(monkeypatch)
    done = workflows.fit(store, tmp_path / "m.json", Settings(jobs=1), grid="auto",
                         max_delay=8, max_order=6)
    assert done.result.settings.grid_auto is None       # not widened: one fit of the store
    assert opened == [str(store)]


@pytest.mark.parametrize("kw, message", [
    ({"settings": {"estimator": "window"}, "given": {"forgetting": "--forgetting"}},
     "--forgetting does nothing with --estimator window (least squares on the last 40 "
     "samples)"),                                     # defaults.CONTROL_WINDOW = 40
    ({"noise": False, "given": {"seed": "--seed"}},
     "--seed does nothing with --noiseless (the seed draws only the measurement noise)"),
    ({"controller": "pi", "given": {"forgetting": "--forgetting"}},
     "--forgetting does nothing with --controller pi"),
    ({"all_runs": True, "controllers": ["fixed"], "given": {"input_weight": "--weights"}},
     None),                                           # fixed reads the input weights
])
def test_run_control_checks_the_options_it_is_given(kw, message, tmp_path):
    """``gtawid control``'s one workflow call refuses an option given that does nothing
    (by name, whatever its value), before any run; none given, nothing is refused."""
    if message is None:
        with pytest.raises(GtawidError, match="^seeds must be an int"):   # control() ran
            workflows.run_control(seeds=0, **kw)
        return
    with pytest.raises(GtawidError) as e:
        workflows.run_control(out=tmp_path / "run.h5", **kw)
    assert str(e.value).startswith(message), e.value
    assert not (tmp_path / "run.h5").exists()


@pytest.mark.parametrize("settings", [Settings(jobs=1), {"jobs": 1},
                                      {"jobs": 1, "validate": 0.5}])
def test_run_fit_takes_a_validate_fraction_beside_any_settings(tmp_path, settings):
    """``validate=0.3`` beside a Settings, beside its fields, or beside fields that hold
    another fraction: the fit holds out 0.3 each time (models.json's settings say so) and
    none is a TypeError. A batch refuses a model class it does not fit, by name."""
    from helpers import simulated_case

    store, _, _ = simulated_case(tmp_path, names=("1", "2"))
    out = tmp_path / "m.json"
    workflows.run_fit(store, out, settings, validate=0.3, max_delay=4, max_order=3)
    assert json.loads(out.read_text())["settings"]["validate"] == 0.3
    for model_class in ("oe", "fir-kernel"):
        with pytest.raises(GtawidError, match="--model-class is for models.json; a batch "
                                              "fits the ma class, or arx with --no-general"):
            workflows.run_fit(store, tmp_path / "b.h5", dict(settings, general=False)
                              if isinstance(settings, dict) else settings,
                              model_class=model_class)
