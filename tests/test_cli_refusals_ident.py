"""Refusals and ``--format`` at the command line of fit, rga, recovery, batch-report, info
and the model readers (found by the 2026-12-16 review).

- an option that would do nothing is refused (``fit --alpha`` without ftest, ``fit
  --offsets`` with ``--no-general``, ``rga --phi`` with ``--model``/``--seed``/``--level``/
  STORE, ``rga --seed`` without a bootstrap);
- ``--format`` is honoured where it was ignored (``fit`` of a batch, ``info --verify``,
  ``recovery`` JSON with the interval table and the best criterion; CSV of two tables
  refused), and ``info --format md`` names another process;
- ``batch-report --fence inf`` is one line, not a crash of the JSON writer;
- a batch whose welds failed exits 3 (1 is a bug), and its file says why;
- the model readers say "is a directory" and what a models file is;
- relative gains of gains near the ends of the float range, without numpy warnings;
- ``fit`` refuses an output that is its input or another output, before any work.

Oracles: the batch file's own general model entry, the store's experiment names, the
JSON rows themselves (the best criterion recomputed from them), the paper's printed
relative gains (0.7244, 0.2756) and Niederlinski index of the paper's gains computed by
hand, numpy's ``inv`` on the unscaled matrix (bit for bit), and the input file's bytes.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from gtawid.analysis.gains import niederlinski_index, relative_gain_array
from gtawid.errors import GtawidError
from gtawid.io.batch import BatchResults
from gtawid.io.store import list_experiments
from helpers import assert_user_error, run

ROOT = Path(__file__).resolve().parents[1]
STORE = ROOT / "results" / "store.h5"
MODELS = ROOT / "results" / "models.json"
SPEED_STORE = ROOT / "results" / "travel_speed" / "store.h5"
GRID = ("--max-delay", 6, "--max-order", 4, "--jobs", 1)
PHI = "0.0984,-0.3845;0.4060,4.17"                 # the paper's static gains (Section 7)
PAPER_PHI = np.array([[0.0984, -0.3845], [0.4060, 4.17]])


@pytest.fixture(scope="module")
def batch(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("batch") / "b.h5"
    r = run("fit", STORE, "-o", out, *GRID)
    assert r.exit_code == 0, r.output
    return out


# ---------------------------------------------------------------- batch-report --fence

@pytest.mark.parametrize("fence", ["inf", "1e308", "nan"])
def test_batch_report_fence_must_be_finite_and_bounded(batch, fence):
    assert_user_error(run("batch-report", batch, "--fence", fence, "--format", "json"),
                      "fence must be a number in (0, 1000]")


def test_batch_report_fence_at_the_bound_still_reports(batch):
    r = run("batch-report", batch, "--fence", 1000, "--format", "json")
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["fence"] == 1000


# ---------------------------------------------------------------- fit of a batch: --format

def test_fit_batch_honours_format(batch, tmp_path):
    r = run("fit", STORE, "-o", tmp_path / "b.h5", *GRID, "--format", "json")
    assert r.exit_code == 0, r.output
    rows = json.loads(r.stdout)
    with BatchResults(batch) as b:
        general = b.entry("general")
    want = {(o, i): (ch["delay"], ch["order"]) for o, out in general["outputs"].items()
            for i, ch in out["channels"].items()}
    assert {(x["output"], x["input"]): (x["delay"], x["order"]) for x in rows} == want
    csv = run("fit", STORE, "-o", tmp_path / "c.h5", *GRID, "--format", "csv")
    assert csv.stdout.splitlines()[0].startswith("model,output,input,delay,order")
    assert len(csv.stdout.splitlines()) == 1 + len(want)


# ---------------------------------------------------------------- info

def test_info_verify_honours_format():
    r = run("info", STORE, "--verify", "--format", "json")
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert doc["ok"] is True
    assert [e["name"] for e in doc["experiments"]] == list_experiments(STORE)
    md = run("info", STORE, "--verify", "--format", "md").stdout.splitlines()
    assert md[0] == "| name | ok | message |" and len(md) == 2 + len(doc["experiments"])
    text = run("info", STORE, "--verify").stdout       # unchanged: one line each
    assert text.splitlines()[0].startswith(f"{doc['experiments'][0]['name']}: ok")


def test_info_md_names_another_process():
    md = run("info", SPEED_STORE, "--format", "md").stdout
    assert md.startswith("process 'travel_speed'")
    assert "\n\n| name |" in md                         # a paragraph, then the table
    assert "process" not in run("info", STORE, "--format", "md").stdout


# ---------------------------------------------------------------- recovery

RECOVERY = ("recovery", "--seeds", 1, "--max-delay", 20, "--max-order", 6)


def test_recovery_json_has_best_and_intervals(monkeypatch):
    """The real benchmark, its interval study limited to delta and bootstrap (ls-true
    comes with any choice): the JSON's keys do not depend on which methods run, and
    posterior-tc alone was 5.4 of this test's 6 s of CPU. Every method's real run is
    tests/test_studies_intervals.py::test_real_run_matches_the_recovery_records. On
    experiment 2 alone (each is benchmarked alike; the six were 6x the CPU)."""
    from gtawid.studies import recovery as study

    real, seen = study.recovery_benchmark, {}

    def fewer_methods(*args, **kwargs):
        seen.update(kwargs)
        return real(*args, **kwargs, methods=("delta", "bootstrap"), experiments=("2",))
    monkeypatch.setattr(study, "recovery_benchmark", fewer_methods)
    r = run(*RECOVERY, "--format", "json")
    assert r.exit_code == 0, r.output
    assert seen["intervals"] is True and not {"methods", "experiments"} & set(seen)
    doc = json.loads(r.stdout)
    first = doc["criteria"][0]["excitation"]
    rows = [x for x in doc["criteria"] if x["excitation"] == first]
    top = max(rows, key=lambda x: (x["exact_structure_pct"], x["exact_delay_pct"]))
    assert doc["best"] == top["criterion"]
    methods = {x["method"] for x in doc["intervals"]}
    assert {"delta", "bootstrap", "ls-true"} <= methods
    assert all(0 <= x["coverage_pct"] <= 100 for x in doc["intervals"])


def test_recovery_csv_with_intervals_is_refused():
    assert_user_error(run(*RECOVERY, "--format", "csv"), "--format csv", "--no-intervals")


# ---------------------------------------------------------------- options that do nothing

@pytest.mark.parametrize("extra, fragment", [
    (("--alpha", 0.2), "--alpha does nothing with --criterion bic"),
    (("--criterion", "aic", "--alpha", 0.2), "--alpha does nothing with --criterion aic"),
    (("--no-general", "--offsets", "individual"), "--offsets does nothing with --no-general"),
])
def test_fit_refuses_options_that_do_nothing(tmp_path, extra, fragment):
    out = tmp_path / "m.json"
    assert_user_error(run("fit", STORE, "-o", out, *GRID, *extra), fragment)
    assert not out.exists()


def test_fit_alpha_with_ftest_is_accepted(tmp_path):
    r = run("fit", STORE, "-o", tmp_path / "m.json", *GRID, "--criterion", "ftest",
            "--alpha", 0.2)
    assert r.exit_code == 0, r.output


@pytest.mark.parametrize("extra, fragment", [
    (("--model", "all"), "--model does nothing with --phi"),
    (("--model", "general"), "--model does nothing with --phi"),
    (("--seed", 7), "--seed does nothing with --phi"),
    (("--level", 0.5), "--level does nothing with --phi"),
    (("--store", STORE), "does nothing with --phi"),
])
def test_rga_phi_refuses_options_that_do_nothing(extra, fragment):
    assert_user_error(run("rga", "--phi", PHI, *extra), fragment)


@pytest.mark.parametrize("args, fragment", [
    (("--phi", PHI, "--level", 0.95), "--level does nothing with --phi"),   # the default
    (("--phi", PHI, "--seed", 0), "--seed does nothing with --phi"),
    ((MODELS, "--seed", 0), "--seed does nothing without --bootstrap or --intervals "
                            "bootstrap: only the bootstrap draws at random"),
])
def test_rga_refuses_an_option_given_at_its_default_value(args, fragment):
    """An option the user gave counts, not its value (the CLI tells run_rga which)."""
    assert_user_error(run("rga", *args), fragment)


def test_rga_seed_without_a_bootstrap_is_refused_by_the_library_too():
    """The checks live in workflows.run_rga, once: a library call is refused the same."""
    from gtawid.workflows import run_rga

    with pytest.raises(GtawidError, match="^--seed does nothing with --phi: it seeds"):
        run_rga(phi=PHI, seed=3)
    with pytest.raises(GtawidError, match="^--seed does nothing without --bootstrap"):
        run_rga(MODELS, seed=3)
    with pytest.raises(GtawidError, match="^--model does nothing with --phi"):
        run_rga(phi=PHI, model="general")
    # the library's own defaults, passed by value, are not an option given
    assert run_rga(phi=PHI, level=0.95, seed=0, model=None).pairing


def test_rga_seed_without_a_bootstrap_is_refused():
    assert_user_error(run("rga", MODELS, "--seed", 9), "--seed does nothing without "
                      "--bootstrap")
    assert_user_error(run("rga", MODELS, STORE, "--seed", 9), "--seed does nothing")


# ---------------------------------------------------------------- failed welds: exit 3

def test_fit_batch_with_failed_welds_exits_3_and_keeps_the_record(tmp_path):
    out = tmp_path / "b.h5"
    r = run("fit", STORE, "-o", out, *GRID, "--validate", 0.99)
    assert r.exit_code == 3, r.output
    assert "Traceback" not in r.output
    with BatchResults(out) as b:
        assert sorted(b.failed()) == sorted(list_experiments(STORE))
    assert_user_error(run("batch-report", out), "holds no individual model",
                      f"all {len(list_experiments(STORE))} welds failed")


# ---------------------------------------------------------------- model readers

@pytest.mark.parametrize("command", ["rga", "analyze"])
def test_models_that_are_a_directory_or_empty(tmp_path, command):
    assert_user_error(run(command, tmp_path), f"{tmp_path}: is a directory")
    assert_user_error(run(command, ""), "an empty path names no file or folder")


@pytest.mark.parametrize("args", [("rga", STORE), ("analyze", STORE),
                                  ("report", STORE)])
def test_a_store_given_as_models_says_what_would_do(args):
    assert_user_error(run(*args), "gtawid.store/2", "expected a models file",
                      "models.json", "gtawid.batch/1")


# ---------------------------------------------------------------- gains near the float ends

@pytest.mark.parametrize("scale", [1e-310, 1e-200, 1.0, 1e200, 1e250])
def test_relative_gains_do_not_depend_on_the_scale(scale):
    lam = relative_gain_array(PAPER_PHI * scale)
    np.testing.assert_allclose(lam, [[0.7244, 0.2756], [0.2756, 0.7244]], atol=1e-4)
    ni_by_hand = 1 + 0.3845 * 0.4060 / (0.0984 * 4.17)     # det / (phi11 phi22)
    assert niederlinski_index(PAPER_PHI * scale, [(0, 0), (1, 1)]) == pytest.approx(
        ni_by_hand, rel=1e-12)


def test_ordinary_gains_give_the_same_bits_as_before():
    rng = np.random.default_rng(3)
    for _ in range(20):
        phi = rng.normal(size=(3, 3)) * 10.0 ** rng.integers(-3, 4, size=3)
        assert np.array_equal(relative_gain_array(phi), phi * np.linalg.inv(phi).T)
        assert niederlinski_index(phi, [(0, 0), (1, 1), (2, 2)]) == pytest.approx(
            np.linalg.det(phi) / np.prod(np.diag(phi)), rel=1e-13)


@pytest.mark.parametrize("phi", ["1e-320,0;0,1e-320", "1e200,1;1,1e200"])
def test_rga_of_extreme_gains_is_the_identity_without_warnings(phi):
    r = run("rga", "--phi", phi, "--format", "json")
    assert r.exit_code == 0, r.output
    assert "warning" not in r.stderr
    doc = json.loads(r.stdout)
    np.testing.assert_allclose(doc["rga"], [[1.0, 0.0], [0.0, 1.0]], atol=1e-12)
    assert doc["niederlinski"] == pytest.approx(1.0)


# ---------------------------------------------------------------- one file, two roles

def test_fit_refuses_one_file_as_out_and_report(tmp_path):
    same = tmp_path / "same.json"
    assert_user_error(run("fit", STORE, "-o", same, "--report", same),
                      "--report", "is also --out")
    assert not same.exists()


def test_fit_refuses_to_replace_its_store(tmp_path):
    store = tmp_path / "self.h5"
    store.write_bytes(STORE.read_bytes())
    for out in (store, tmp_path / "." / "self.h5"):
        assert_user_error(run("fit", store, "-o", out, "--force", *GRID),
                          "is also the input STORE")
    assert store.read_bytes() == STORE.read_bytes()


# (command's arguments with {store}, {models}, {csv}, {design}: copies; the clash named)
_SELF = [
    ("rga {models} -o {models}", "--out", "the input MODELS"),
    ("analyze {models} {store} -o {store}", "--out", "the input STORE"),
    ("online {store} --models {models} -o {models}", "--out", "the input --models"),
    ("online {store} --models {models} -o {tmp}/o.h5 --report {store}", "--report",
     "the input STORE"),
    ("online {store} --models {models} -o {tmp}/o.h5 --report {tmp}/o.h5", "--report",
     "is also --out"),
    ("online {store} --models {models} -o {tmp}/o.h5 --plot {tmp}/o.h5", "--plot",
     "is also --out"),
    ("control --models {models} -o {models}", "--out", "the input --models"),
    ("simulate --excitation {csv} -o {csv}", "--out", "the input --excitation"),
    ("simulate --excitation {store} -o {store}", "--out", "the input --excitation"),
    ("load {csv} -o {csv}", "--out", "the input CSV"),
    ("batch-report {models} -o {models}", "--out", "the input MODELS"),
    ("physics {store} --models {models} -o {models}", "--out", "the input --models"),
    ("penetration --design {design} -o {design}", "--out", "the input --design"),
    ("rga {models} -o {tmp}/r.txt", None, None),
]


@pytest.mark.parametrize("args, option, clash", _SELF)
def test_no_command_replaces_its_input_or_writes_two_outputs_to_one_file(tmp_path, args,
                                                                         option, clash):
    """docs/cli.md: an output path equal to an input or to another output is refused
    before any work, even with --force, by every command that writes (the class of
    every command checks its path parameters: gtawid.cli.OUTPUT_PARAMS); the inputs are
    left byte for byte and no output is written. (Once only fit and excite checked: rga,
    analyze, online, control, simulate, load, batch-report, physics and penetration
    replaced their own input with --force.) The last case is no clash: it writes."""
    files = {"store": tmp_path / "s.h5", "models": tmp_path / "m.json",
             "csv": tmp_path / "e.csv", "design": tmp_path / "d.toml"}
    files["store"].write_bytes(STORE.read_bytes())
    files["models"].write_bytes(MODELS.read_bytes())
    files["csv"].write_bytes((ROOT / "results" / "excitation.csv").read_bytes())
    files["design"].write_bytes((ROOT / "experiments" / "penetration.toml").read_bytes())
    before = {k: p.read_bytes() for k, p in files.items()}
    argv = args.format(tmp=tmp_path, **files).split() + ["--force"]
    if option is None:                      # no clash: written
        r = run(*argv)
        assert r.exit_code == 0, r.output
        assert (tmp_path / "r.txt").read_text().strip()
        return
    assert_user_error(run(*argv), option, clash)
    assert {k: p.read_bytes() for k, p in files.items()} == before
    assert not (tmp_path / "o.h5").exists()


def test_what_reads_and_writes_one_file_on_purpose_is_not_refused(tmp_path):
    """The output check refuses no legitimate command line: a store added to (--append)
    may also be read (simulate --excitation S --append -o S keeps the design and the
    welds in one store), and export's two spellings of its folder given equal are one
    output; an old spelling of an input (rga --store) is an input like STORE."""
    store = tmp_path / "s.h5"
    assert run("excite", "--out", store).exit_code == 0
    r = run("simulate", "--excitation", store, "--append", "-o", store, "--experiments", "1")
    assert r.exit_code == 0, r.output
    assert list_experiments(store) == ["excitation", "1"]
    logs = tmp_path / "logs"
    r = run("export", store, logs, "--out", logs, "--experiments", "1")
    assert r.exit_code == 0, r.output
    assert (logs / "1.csv").exists()
    copy = tmp_path / "c.h5"
    copy.write_bytes(STORE.read_bytes())
    assert_user_error(run("rga", MODELS, "--store", copy, "-o", copy, "--force"),
                      "is also the input --store")
    assert copy.read_bytes() == STORE.read_bytes()


def test_a_path_ending_in_a_slash_is_a_folder_not_a_file(tmp_path):
    """-o newdir/ (a folder that does not exist yet) is refused in one line: Path()
    drops the slash, so a file named newdir was written."""
    assert_user_error(run("rga", MODELS, "-o", f"{tmp_path / 'newdir'}/"), "names a folder")
    assert not (tmp_path / "newdir").exists()
    # the store writers too (simulate, excite, load wrote a store named newdir)
    for argv in (("simulate", "--experiments", "1"), ("excite",)):
        assert_user_error(run(*argv, "-o", f"{tmp_path / 'newdir'}/"), "names a folder")
        assert not (tmp_path / "newdir").exists()


def test_a_fifo_or_device_is_not_replaced_by_force(tmp_path):
    """--force onto a FIFO (or a device node) is refused in one line, the FIFO left a
    FIFO: a file is written beside the target and renamed onto it, which would replace
    the node itself."""
    import stat

    fifo = tmp_path / "ff"
    os.mkfifo(fifo)
    assert_user_error(run("rga", MODELS, "-o", fifo, "--force"), "is not a regular file")
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)


def test_check_distinct_paths_sees_links(tmp_path):
    from gtawid.io.files import check_distinct_paths

    real = tmp_path / "a.h5"
    real.write_bytes(b"x")
    link = tmp_path / "link.h5"
    os.symlink(real, link)
    with pytest.raises(GtawidError, match="is also the input STORE"):
        check_distinct_paths({"--out": link}, {"STORE": real})
    check_distinct_paths({"--out": tmp_path / "b.h5", "--report": None},
                         {"STORE": real})


def test_a_directory_given_as_store_says_so(tmp_path):
    """The store reader shares the model readers' check (gtawid.io.files.existing_file):
    a directory is named as one, not as a missing file."""
    from gtawid.errors import StoreError
    from gtawid.io.store import read_experiments

    with pytest.raises(StoreError, match="is a directory, expected a file"):
        read_experiments(tmp_path)
    assert_user_error(run("rga", MODELS, tmp_path), "is a directory, expected a file")


def test_a_store_of_designs_is_said_to_have_no_outputs(tmp_path):
    """fit and online of a store that `excite --out` wrote (inputs only, every output
    unmeasured) name the output that is never measured (gtawid.core.experiment.
    check_outputs_measured), where fit once said "the record is too short" of a
    200-sample record."""
    store = tmp_path / "d.h5"
    assert run("excite", "--out", store).exit_code == 0
    assert_user_error(run("fit", store, "-o", tmp_path / "m.json"),
                      "output 'depression' is never measured", "simulate or load")
    assert not (tmp_path / "m.json").exists()
    assert_user_error(run("fit", store, "-o", tmp_path / "m.json", "--model-class",
                          "fir-kernel"), "output 'depression' is never measured")
    # online too (it printed numpy's "Mean of empty slice" and a table of dashes, exit 0)
    assert_user_error(run("online", store, "--models", MODELS, "-o", tmp_path / "o.h5"),
                      "output 'depression' is never measured")
    assert not (tmp_path / "o.h5").exists()
