"""CLI tests of ``gtawid fit`` (CliRunner, tmp_path).

Oracles: the written models.json is read back with :class:`gtawid.core.model.ModelSet` and
compared with :func:`gtawid.ident.identify.identify` called on the same store; each failure mode
has its own tiny store on disk (a dataset deleted or a NaN written with h5py, since the
store writer refuses such files) and must end with exit code 2, one ``Error:`` line that
names the problem, no traceback, and no file written.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner, Result

from gtawid.cli import main
from helpers import user_error
from gtawid.ident.identify import Settings, identify
from gtawid.core.model import ModelSet
from gtawid.ident.search import Grid
from gtawid.io.models import load_models
from gtawid.io.store import read_experiments

from conftest import random_model, shared_experiments, synthetic_experiment

SMALL = ("--max-delay", "4", "--max-order", "3")


def gtawid(*args) -> Result:
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def failed_cleanly(result, out: Path, fragment: str, usage: bool = False) -> bool:
    """Exit 2, the message on the last stderr line, no traceback, ``out`` not written.

    Library errors give exactly one stderr line; click's own usage errors (an option
    value of the wrong type or choice) print the usage and a hint before it.
    """
    err = result.stderr.strip().splitlines()
    return (result.exit_code == 2 and not out.exists() and "Traceback" not in result.output
            and (usage or len(err) == 1) and err[-1].startswith("Error: ")
            and fragment in err[-1])


@pytest.fixture(scope="module")
def model():
    return random_model(np.random.default_rng(12), max_delay=4, max_order=3)


@pytest.fixture
def good_store(store_of, model):
    return store_of(shared_experiments(model, 2, 80, 12, 0.05, unmeasured=10))


def test_fit_writes_models_json(good_store, tmp_path):
    out = tmp_path / "models.json"
    r = gtawid("fit", good_store, "--out", out, *SMALL)
    assert r.exit_code == 0, r.output
    assert r.stderr.splitlines()[-1].startswith("1,350 structures scored in ")
    assert r.stderr.rstrip().endswith(f"-> {out}")
    assert "structures scored" not in r.stdout        # stdout holds only the table
    assert "arc_length" in r.stdout and "general" in r.stdout
    # the oracle: identify() in memory, whose general model is the stacked fit (QR on one
    # row per sample, one intercept column per weld); the file's comes from the streamed
    # Gram matrices, so it equals it by value (the same keys, lengths and numbers to
    # 1e-9 relative), the individual models exactly (the same code)
    want = identify(read_experiments(good_store), Settings(grid=Grid(4, 3)))
    doc = json.loads(out.read_text())
    ref = json.loads(json.dumps(want.to_dict()))
    assert list(doc) == list(ref) and doc["settings"] == ref["settings"]
    assert {k: v for k, v in doc["models"].items() if k != "general"} == \
        {k: v for k, v in ref["models"].items() if k != "general"}
    assert_same_values(doc["models"]["general"], ref["models"]["general"], 1e-9)
    loaded = load_models(out).models
    assert {k: v for k, v in loaded.items() if k != "general"} == \
        {k: v for k, v in want.model_set().models.items() if k != "general"}


def assert_same_values(got, want, rtol: float, path: str = "") -> None:
    """``got`` has ``want``'s keys and lengths and its numbers to ``rtol`` (relative to
    the largest magnitude of the list or object they are in: covariances cancel)."""
    if isinstance(want, dict):
        assert list(got) == list(want), path
        for k in want:
            assert_same_values(got[k], want[k], rtol, f"{path}.{k}")
    elif isinstance(want, list):
        assert len(got) == len(want), path
        nums = [abs(v) for v in want if isinstance(v, float)]
        scale = max(nums, default=0.0)
        for i, (g, w) in enumerate(zip(got, want)):
            if isinstance(w, float):
                assert abs(g - w) <= rtol * max(scale, abs(w)), f"{path}[{i}]: {g} != {w}"
            else:
                assert_same_values(g, w, rtol, f"{path}[{i}]")
    elif isinstance(want, float):
        assert g_close(got, want, rtol), f"{path}: {got} != {want}"
    else:
        assert got == want, path


def g_close(a: float, b: float, rtol: float) -> bool:
    return abs(a - b) <= rtol * max(abs(a), abs(b))


def test_fit_options_reach_the_library(good_store, tmp_path):
    out = tmp_path / "m.json"
    r = gtawid("fit", good_store, "-o", out, *SMALL, "--criterion", "ftest", "--alpha", "0.01",
               "--offsets", "individual", "--validate", "0.25", "--experiments", "2",
               "--top", "2")
    assert r.exit_code == 0, r.output
    doc = json.loads(out.read_text())
    assert list(doc["models"]) == ["2", "general"]
    assert doc["settings"] == {"max_delay": 4, "max_order": 3, "max_lag": 7,
                               "criterion": "ftest",
                               "alpha": 0.01, "general": True, "offsets": "individual",
                               "validate": 0.25}
    width = doc["models"]["general"]["outputs"]["width"]
    assert width["criterion"] == "ftest" and len(width["search"]["top"]) == 2
    assert width["diagnostics"]["validation"]["horizons"] == list(range(1, 21))
    assert gtawid("fit", good_store, "-o", out, *SMALL, "--no-general").exit_code == 2
    r = gtawid("fit", good_store, "-o", out, *SMALL, "--no-general", "--force")
    assert r.exit_code == 0 and list(json.loads(out.read_text())["models"]) == ["1", "2"]


def test_existing_out_is_kept_without_force(good_store, tmp_path):
    out = tmp_path / "models.json"
    out.write_text("keep me")
    r = gtawid("fit", good_store, "--out", out, *SMALL)
    assert out.read_text() == "keep me"
    out.unlink()                               # so that failed_cleanly can check the rest
    assert failed_cleanly(r, out, "--force") and str(out) in r.stderr, r.output


def edit_store(path: Path, edit) -> Path:
    with h5py.File(path, "r+") as f:
        edit(f["experiments/1"])
    return path


def set_nan(group):
    current = group["current"][()]
    current[5] = np.nan
    group["current"][...] = current


def flat_current(model):
    exp = synthetic_experiment("1", model, 80, 3)
    exp.inputs[0] = 125.0
    return [exp]


# (store, the class of the library error, the key facts the one line names); an h5py
# edit of a checksummed store (gtawid.store/2) is damage, whatever it changed
@pytest.mark.parametrize("name, cls, facts", [
    ("missing", "StoreError", ("missing.h5",)),
    ("text", "StoreError", ("text.h5", "HDF5")),
    ("no_dataset", "StoreError", ("damaged", "'1'")),
    ("nan_input", "StoreError", ("'1'", "SHA-256")),
    ("too_short", "SearchError", ("'1'", "'depression'", "0 scored samples")),
    ("dead_channel", "SearchError", ("'current'", "'depression'"))])
def test_bad_stores_fail_cleanly(name, cls, facts, tmp_path, store_of, model):
    path = tmp_path / f"{name}.h5"
    grid = SMALL
    if name == "text":
        path.write_text("t,current\n0,120\n")
    elif name in ("no_dataset", "nan_input"):
        store_of(shared_experiments(model, 2, 80, 1), path.name)
        edit_store(path, (lambda g: g.__delitem__("width")) if name == "no_dataset"
                   else set_nan)
    elif name == "too_short":
        store_of(shared_experiments(model, 1, 12, 1), path.name)
        grid = ()                              # the default grid, 40 lags
    elif name == "dead_channel":
        store_of(flat_current(model), path.name)
    out = tmp_path / "models.json"
    r = gtawid("fit", path, "--out", out, *grid)
    assert all(failed_cleanly(r, out, f) for f in facts), r.output
    assert user_error("fit", path, "--out", out, *grid)[:2] == (2, cls)


@pytest.mark.parametrize("args, cls, facts", [
    (("--max-delay", "60", "--max-order", "15"), "SearchError", ("max_order", "max_delay")),
    (("--max-delay", "-1"), "SearchError", ("max_delay", "-1")),
    (("--max-order", "0"), "SearchError", ("max_order", "0")),
    (("--alpha", "1.5"), "SearchError", ("alpha", "1.5")),
    (("--alpha", "0"), "SearchError", ("alpha", "0.0")),
    (("--validate", "1.5"), "SearchError", ("validate", "1.5")),
    (("--validate", "0"), "SearchError", ("validate", "0.0")),
    (("--top", "0"), "SearchError", ("top", "0")),
    (("--experiments", "9"), "StoreError", ("'9'", "1, 2"))])
def test_bad_values_fail_with_one_line(good_store, tmp_path, args, cls, facts):
    out = tmp_path / "models.json"
    r = gtawid("fit", good_store, "--out", out, *SMALL, *args)
    assert all(failed_cleanly(r, out, f) for f in facts), r.output
    assert user_error("fit", good_store, "--out", out, *SMALL, *args)[:2] == (2, cls)


@pytest.mark.parametrize("args, fragment", [
    (("--criterion", "r2"), "'--criterion': 'r2'"),
    (("--alpha", "small"), "'--alpha': 'small'"),
    (("--validate", "half"), "'--validate': 'half'"),
    (("--offsets", "none"), "'--offsets'"),
    ((), "'--out'")])
def test_bad_option_types_are_usage_errors(good_store, tmp_path, args, fragment):
    out = tmp_path / "models.json"
    argv = ("fit", good_store, *SMALL, *args) + (("--out", out) if args else ())
    r = gtawid(*argv)
    assert failed_cleanly(r, out, fragment), r.output           # one line, usage errors too


def test_help_states_defaults():
    r = gtawid("fit", "--help")
    assert r.exit_code == 0
    help_text = " ".join(r.stdout.split())
    for text in ("[default: bic]", "[default: 0.05]", "search], else 25", "search], else 15",
                 "[default: joint]", "152,100 per output"):
        assert text in help_text, text


@pytest.mark.parametrize("value, fragment", [
    ("", "--experiments"),
    (" , ", "--experiments"),
    ("1,1", "'1'")])
def test_experiments_option_must_name_distinct_experiments(value, fragment, good_store,
                                                           tmp_path):
    out = tmp_path / "m.json"
    r = gtawid("fit", good_store, "--out", out, "--experiments", value, *SMALL)
    assert failed_cleanly(r, out, fragment), r.output


def test_an_experiment_without_scored_samples_is_named(tmp_path, store_of, model):
    exps = shared_experiments(model, 2, 80, 12, 0.05)
    exps.append(synthetic_experiment("design", model, 80, 5, unmeasured=80))
    path = store_of(exps)
    out = tmp_path / "m.json"
    r = gtawid("fit", path, "--out", out, *SMALL)
    assert failed_cleanly(r, out, "experiment 'design'"), r.output       # pooled model
    r = gtawid("fit", path, "--out", out, "--experiments", "1,2,design", "--no-general",
               *SMALL)
    assert failed_cleanly(r, out, "experiment 'design'"), r.output


def test_a_grid_that_leaves_few_degrees_of_freedom_warns(good_store, tmp_path):
    out = tmp_path / "m.json"
    r = gtawid("fit", good_store, "--out", out, "--max-delay", "4", "--max-order", "20",
               "--no-general", "--experiments", "1")
    assert r.exit_code == 0, r.output
    assert "warning: weld 1: output 'depression': 56 scored samples for up to 41 parameters" \
        in r.stderr
    assert "max_order <= 14 keeps n >= 2p" in r.stderr          # 80 - 18 = 62 >= 2 (1 + 28)


def test_a_hold_out_with_no_scored_sample_is_refused_before_the_search(good_store,
                                                                        tmp_path):
    out = tmp_path / "m.json"
    r = gtawid("fit", good_store, "--out", out, "--validate", "0.001", *SMALL)
    assert all(failed_cleanly(r, out, f) for f in ("validate", "0.001")), r.output  # no NaN
    assert "experiment '1'" in r.stderr


def test_a_constant_output_is_refused(tmp_path, store_of, model):
    exps = shared_experiments(model, 2, 80, 12, 0.05)
    for e in exps:
        e.outputs[1][e.measured[1]] = 100.0                  # width never moves
    out = tmp_path / "m.json"
    r = gtawid("fit", store_of(exps), "--out", out, *SMALL)
    assert failed_cleanly(r, out, "output 'width' is constant"), r.output  # not -inf


def test_the_first_weld_is_read_once_and_the_document_built_once(good_store, tmp_path,
                                                                 monkeypatch):
    # the streamed path (with --validate FILE, which reads the first
    # weld's process too) reads the first weld once; the in-memory path (arx) builds its
    # models.json document once to write and once for the rows and edge notes
    from gtawid import workflows
    from gtawid.ident.identify import Identification

    reads, real = [], workflows._first_weld
    monkeypatch.setattr(workflows, "_first_weld", lambda *a: reads.append(a) or real(*a))
    r = gtawid("fit", good_store, "--out", tmp_path / "m.json", "--validate", good_store,
               "--jobs", "1", *SMALL)
    assert r.exit_code == 0, r.output
    assert len(reads) == 1
    built, to_dict = [], Identification.to_dict
    monkeypatch.setattr(Identification, "to_dict",
                        lambda self: built.append(1) or to_dict(self))
    r = gtawid("fit", good_store, "--out", tmp_path / "a.json", "--model-class", "arx",
               "--max-na", "1", "--jobs", "1", "--report", tmp_path / "a.md",
               "--max-delay", "2", "--max-order", "2")
    assert r.exit_code == 0, r.output
    assert "At the edge of the grid" in r.stdout     # the edge notes, from the document
    assert len(built) == 2                           # the rows and the report read
