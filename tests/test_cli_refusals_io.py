"""Refusals at the command line of simulate, excite, online, physics, export and report:
options that do nothing, files that do not belong together, empty paths (the numbers in
the test names are the findings of the 2026-12-16 review that asked for them).

- a log that is not UTF-8 text, followed (``online --follow``), is the one line ``load``
  prints for it (1);
- options that would do nothing are refused, one line, exit 2, nothing written: simulate
  ``--no-seam`` with the physics plant (8), ``--experiments`` beside ``--condition`` (9),
  ``--strict`` without ``--excitation`` and ``--seed`` with ``--excitation --noiseless``
  (20); excite ``--name`` / ``--lock-timeout`` without ``--out`` and the
  cross-correlation options of a one-input process (18); online ``--follow`` with
  ``--force`` or (from standard input) ``--prior own`` (19);
- ``online --window`` does something in batch mode (the summary's window rows), so it is
  accepted there whatever the estimator, and refused with ``--follow`` (25);
- --help says what happens: export's ``--out``, analyze's ``--format``, physics's
  ``--force`` (22-24);
- store and models that do not belong together are refused by name (28, 29), as are
  models with a channel Table 2 lacks (30); a NaN disturbance is named (31); the option
  named in an error is the one given (32); an empty path is refused wherever a path is
  taken, never read as the current folder (32);
- excite refuses two outputs with one path before any work (34).

Oracles: the ``load`` command's own message for the same file, the bytes of the files
(nothing written), the JSON of ``online --format json`` between runs that differ in one
option, the store's recorded attributes.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gtawid.io.store import read_experiments
from helpers import assert_user_error, one_input_process, run

ROOT = Path(__file__).resolve().parents[1]
R = ROOT / "results"
STORE, MODELS = R / "store.h5", R / "models.json"


@pytest.fixture(scope="module")
def log(tmp_path_factory) -> Path:
    """A log of weld 1 of results/store.h5, in the ``load`` format (as export writes)."""
    d = tmp_path_factory.mktemp("logs")
    res = run("-q", "export", STORE, d, "--experiments", "1")
    assert res.exit_code == 0, res.output
    return d / "1.csv"


def _nothing_in(folder: Path) -> None:
    assert not list(folder.iterdir()), list(folder.iterdir())


# -------------------------------------------------------------- 1. follow a non-UTF-8 log
@pytest.mark.parametrize("content", [b"\xff\xfe\x00garbage",
                                     b"t,current,arc_length,depression,width\n"
                                     b"0,120,3,1,100\n0.5,\xff\xfe,3,1,100\n"],
                         ids=["binary", "bad byte mid-file"])
def test_1_following_a_log_that_is_not_utf8_says_what_load_says(tmp_path, content):
    bad = tmp_path / "bad.csv"
    bad.write_bytes(content)
    loaded = run("load", bad, "-o", tmp_path / "s.h5")
    followed = run("online", "--models", MODELS, "--follow", bad)
    assert_user_error(followed, f"{bad}: not a UTF-8 text file")
    assert followed.stderr.strip().splitlines()[-1] == loaded.stderr.strip()


def test_1_following_a_store_is_one_line():
    assert_user_error(run("online", "--models", MODELS, "--follow", STORE),
                      f"{STORE}: a gtawid store (HDF5), not a CSV log")


def test_a_store_written_under_a_csv_name_is_said_to_be_a_store(tmp_path):
    # excite --out writes a store whatever the name; simulate --excitation reads a
    # *.csv as a log: the message names what the file is
    design = tmp_path / "design.csv"
    assert run("excite", "--out", design).exit_code == 0
    assert_user_error(run("simulate", "--excitation", design, "-o", tmp_path / "s.h5"),
                      f"{design}: a gtawid store (HDF5), not a CSV log (gtawid excite "
                      "--out writes a store; --csv writes a CSV)")


# -------------------------------------------------------------- simulate: 8, 9, 20, 31, 32
def test_8_no_seam_is_refused_with_the_physics_plant(tmp_path):
    assert_user_error(run("simulate", "--plant", "physics", "--experiments", "4",
                          "--no-seam", "-o", tmp_path / "x.h5"),
                      "--no-seam does nothing with --plant physics")
    _nothing_in(tmp_path)


def test_9_experiments_beside_condition_is_refused(tmp_path):
    assert_user_error(run("simulate", "--plant", "physics", "--experiments", "2",
                          "--condition", "1", "-o", tmp_path / "x.h5"),
                      "--experiments and --condition", "give --condition alone")
    _nothing_in(tmp_path)


@pytest.mark.parametrize("option", ["--condition", "--experiments"])
def test_32_an_unknown_condition_names_the_option_given(tmp_path, option):
    assert_user_error(run("simulate", "--plant", "physics", option, "9",
                          "-o", tmp_path / "x.h5"),
                      f"{option} must be names from 1, 2, 3, 4, 5, 6; got '9'")


@pytest.mark.parametrize("extra", [("--experiments", "1"),
                                   ("--plant", "physics", "--condition", "1"),
                                   ("--models", ROOT / "experiments/travel_speed_truth.json")],
                         ids=["paper", "physics", "models"])
def test_20_strict_without_excitation_is_refused(tmp_path, extra):
    assert_user_error(run("simulate", "--strict", *extra, "-o", tmp_path / "x.h5"),
                      "--strict does nothing without --excitation")
    _nothing_in(tmp_path)


def test_20_seed_with_excitation_and_noiseless_is_refused(tmp_path):
    design = tmp_path / "design.csv"
    assert run("-q", "excite", "--csv", design).exit_code == 0
    assert_user_error(run("simulate", "--excitation", design, "--noiseless", "--seed", "5",
                          "--experiments", "1", "-o", tmp_path / "x.h5"),
                      "--seed does nothing with --excitation and --noiseless")
    assert not (tmp_path / "x.h5").exists()
    # the same without --seed runs; the physics plant keeps --seed (its store records it
    # and gtawid physics draws the held-out welds from it)
    assert run("-q", "simulate", "--excitation", design, "--noiseless", "--experiments",
               "1", "-o", tmp_path / "x.h5").exit_code == 0
    res = run("-q", "simulate", "--plant", "physics", "--excitation", design, "--noiseless",
              "--seed", "5", "--condition", "1", "-o", tmp_path / "p.h5")
    assert res.exit_code == 0, res.output
    assert read_experiments(tmp_path / "p.h5")[0].attrs["seed"] == 5


@pytest.mark.parametrize("value", ["nan", "inf"])
def test_31_a_disturbance_that_is_not_finite_is_named(tmp_path, value):
    assert_user_error(run("simulate", "--plant", "physics", "--condition", "1",
                          "--disturbance", f"gap={value}", "-o", tmp_path / "x.h5"),
                      f"disturbance gap must be a finite number, got {value}")


def test_31_a_disturbance_array_names_its_first_bad_sample():
    from gtawid.errors import PlantError
    from gtawid.io.physics_params import load_physics
    from gtawid.sim.physics import PhysicsPlant

    gap = np.zeros(200)
    gap[3] = np.nan
    with pytest.raises(PlantError, match=r"gap must be finite; sample 3 \(0-based\) is nan"):
        PhysicsPlant(load_physics(), condition="1", disturbances={"gap": gap})


# -------------------------------------------------------------- excite: 18, 34
@pytest.mark.parametrize("option", [("--name", "foo"), ("--lock-timeout", "5")])
def test_18_store_options_without_out_are_refused(option):
    assert_user_error(run("excite", *option), f"{option[0]} does nothing without --out")


@pytest.mark.parametrize("option", [("--max-xcorr", "0.01"), ("--max-lag", "50"),
                                    ("--max-draws", "1")])
def test_18_pair_options_of_a_one_input_process_are_refused(tmp_path, option):
    one = one_input_process(tmp_path / "one.toml")
    assert_user_error(run("excite", "--process", one, *option),
                      f"{option[0]} {option[1]} does nothing with process 'one'",
                      "one input (power)")
    assert run("excite", "--process", one).exit_code == 0


def test_18_max_draws_still_bounds_a_pair():
    res = run("excite", "--max-xcorr", "0.01", "--max-draws", "1")
    assert_user_error(res, "in 1 draws")


@pytest.mark.parametrize("second", ["--csv", "--plot", "--xcorr"])
def test_34_two_outputs_with_one_path_are_refused_before_any_write(tmp_path, second):
    same = tmp_path / "same.h5"
    assert_user_error(run("excite", "-o", same, second, tmp_path / "." / "same.h5"),
                      f"{second} ", "is also --out: give each output its own file")
    _nothing_in(tmp_path)
    assert_user_error(run("excite", "--csv", tmp_path / "a.csv", "--xcorr",
                          tmp_path / "a.csv", "--force"), "--xcorr ", "is also --csv")
    _nothing_in(tmp_path)


# -------------------------------------------------------------- online: 19, 25, 28
def test_19_force_with_follow_is_refused(log):
    assert_user_error(run("online", "--models", MODELS, "--follow", log, "--force"),
                      "--force does nothing with --follow")


def test_19_prior_own_from_standard_input_is_refused(log):
    from click.testing import CliRunner

    from gtawid.cli import main

    text = log.read_text()

    def follow(*extra):
        return CliRunner().invoke(main, ["online", "--models", str(MODELS), "--follow", "-",
                                         *extra], input=text, catch_exceptions=False)

    assert_user_error(follow("--prior", "own"), "--prior own does nothing with --follow -",
                      "--prior mean")
    default, mean = follow(), follow("--prior", "mean")
    assert default.exit_code == mean.exit_code == 0, default.output
    assert default.stdout == mean.stdout and default.stdout     # the mean offset either way


def _online_json(tmp_path: Path, *extra) -> dict:
    res = run("-q", "online", STORE, "--models", MODELS, "--experiments", "1", "--format",
              "json", "-o", tmp_path / f"o{len(list(tmp_path.iterdir()))}.h5", *extra)
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)


def _rows(doc: dict, window: bool) -> dict:
    return {(r["experiment"], r["output"]): r["rms"] for r in doc["rms"]
            if (r["method"] == "window") == window}


def test_25_window_sets_the_summary_window_rows_whatever_the_estimator(tmp_path):
    default = _online_json(tmp_path)
    given = _online_json(tmp_path, "--window", "10")
    windowed = _online_json(tmp_path, "--estimator", "window", "--window", "10")
    # the window rows are the window estimator's with N = 10, not the default N = 40 ...
    assert _rows(given, True) == _rows(windowed, True) != _rows(default, True)
    # ... and nothing else changes; the settings record the N given
    assert _rows(given, False) == _rows(default, False)
    assert default["settings"]["window"] is None and given["settings"]["window"] == 10


def test_25_window_with_another_estimator_is_refused_with_follow(log):
    assert_user_error(run("online", "--models", MODELS, "--follow", log, "--estimator",
                          "rls", "--window", "30"), "--window 30 is for --estimator window")


def test_28_online_refuses_models_not_fitted_on_the_store(tmp_path):
    assert_user_error(run("online", R / "physics_store.h5", "--models", MODELS,
                          "-o", tmp_path / "x.h5"),
                      f"{MODELS}: models with inputs", "were not fitted on",
                      "'back_width'")
    _nothing_in(tmp_path)


# -------------------------------------------------------------- physics: 24, 28, 29
def test_28_physics_refuses_models_not_fitted_on_the_store(tmp_path):
    assert_user_error(run("physics", R / "physics_store.h5", "--models", MODELS,
                          "-o", tmp_path / "p.md"), "were not fitted on")
    _nothing_in(tmp_path)


def test_29_physics_refuses_welds_of_another_process():
    assert_user_error(run("physics", R / "travel_speed/store.h5", "--models",
                          R / "travel_speed/models.json"),
                      "must hold physics-plant welds", "weld '1' has inputs current, "
                      "arc_length, travel_speed")


# -------------------------------------------------------------- report: 30
def test_30_report_names_an_output_table2_lacks():
    assert_user_error(run("report", R / "physics_models.json"),
                      "output 'back_width', which Table 2 does not have",
                      "depression, width")


# -------------------------------------------------------------- --help: 22, 23, 24
def _option_help(command: str, option: str) -> str:
    res = run(command, "--help")
    assert res.exit_code == 0
    lines = res.stdout.splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.lstrip().startswith(option)
                 or f", {option}" in ln)
    block = [lines[start]]
    for ln in lines[start + 1:]:
        if ln.lstrip().startswith("-"):
            break
        block.append(ln)
    return " ".join(" ".join(block).split())


def test_22_export_out_help_does_not_promise_printing():
    text = _option_help("export", "-o, --out")
    assert "print only" not in text and "required" in text, text
    assert_user_error(run("export", STORE), "export needs a folder")


def test_23_analyze_format_help_says_text_is_the_markdown():
    text = _option_help("analyze", "--format")
    assert "aligned columns" not in text and "same Markdown" in text, text
    md, plain = (run("analyze", MODELS, "--format", f) for f in ("md", "text"))
    assert md.exit_code == plain.exit_code == 0 and md.stdout == plain.stdout


def test_24_physics_force_help_names_the_plot():
    assert "--plot" in _option_help("physics", "--force")


# -------------------------------------------------------------- 32. the empty path
@pytest.mark.parametrize("args, name", [
    (("info", ""), "STORE"),
    (("process", "show", ""), "FILE"),
    (("export", STORE, ""), "DIRECTORY"),
    (("export", STORE, "-o", ""), "--out"),
    (("simulate", "-o", ""), "--out"),
    (("excite", "--csv", ""), "--csv"),
    (("load", "", "-o", "s.h5"), "CSV"),
])
def test_32_an_empty_path_is_refused_naming_it(tmp_path, monkeypatch, args, name):
    monkeypatch.chdir(tmp_path)
    assert_user_error(run(*args), name, "an empty path names no file or folder")
    _nothing_in(tmp_path)
