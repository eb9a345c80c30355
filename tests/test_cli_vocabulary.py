"""One CLI vocabulary: ``-o/--out`` for what a command writes, STORE positional, the same
``--format`` and ``--model``, status lines on standard error, old spellings still work.

Oracles: the click command objects (which options exist), and each command run both ways
(the new spelling and the old hidden alias give the same bytes).
"""

from __future__ import annotations

import json
from pathlib import Path

import click
import pytest
from helpers import assert_user_error, run, simulated_case

from gtawid.cli import main
from gtawid.io.models import write_models

WRITERS = ("excite", "simulate", "load", "fit", "rga", "analyze", "report", "recovery",
           "export", "online", "physics", "batch-report")


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    return simulated_case(tmp_path_factory.mktemp("vocabulary"))


def option(command: str, name: str) -> click.Option | None:
    return next((p for p in main.get_command(None, command).params
                 if isinstance(p, click.Option) and name in p.opts), None)


@pytest.mark.parametrize("command", WRITERS)
def test_every_command_that_writes_a_file_has_o_out(command):
    opt = option(command, "--out")
    assert opt is not None and "-o" in opt.opts and not opt.hidden


@pytest.mark.parametrize("command", ["rga", "analyze"])
def test_model_is_the_same_option_with_the_same_default(command):
    opt = next(p for p in main.get_command(None, command).params if p.name == "model_name")
    from gtawid.io.models import DEFAULT_MODEL_RULE

    # no fixed name: the file's general model, else its only model, else all
    assert opt.default is None and opt.show_default == DEFAULT_MODEL_RULE
    assert opt.opts == ["--model"]
    assert opt.help == next(p for p in main.get_command(None, "rga").params
                            if p.name == "model_name").help


def test_format_choices_agree():
    tables = [c for c in ("info", "fit", "recovery")]
    for c in tables:
        assert list(option(c, "--format").type.choices) == ["text", "md", "csv", "latex",
                                                             "json"], c
    assert list(option("analyze", "--format").type.choices) == ["text", "md", "json"]
    assert {"text", "md", "json"} <= set(option("rga", "--format").type.choices)


@pytest.mark.parametrize("command", ["rga", "analyze"])
def test_store_is_positional_and_store_is_an_alias(case, command, tmp_path):
    store, models, _ = case
    extra = ("--bootstrap", "5") if command == "rga" else ()
    new = run(command, models, store, *extra, "--format", "json")
    old = run(command, models, "--store", store, *extra, "--format", "json")
    assert new.exit_code == old.exit_code == 0, new.output + old.output
    assert new.stdout == old.stdout
    assert "--store" not in run(command, "--help").stdout          # hidden
    other = tmp_path / "other.h5"
    r = run(command, models, store, "--store", other)
    assert_user_error(r, "--store", str(other))


def test_report_out_and_its_old_spelling_out_dir(tmp_path):
    from gtawid.io.paper import load_paper
    from helpers import paper_model_set

    models = tmp_path / "models.json"
    write_models(models, paper_model_set(load_paper()).to_dict())
    a, b = run("report", models, "-o", tmp_path / "a"), run("report", models, "--out-dir",
                                                            tmp_path / "b")
    assert a.exit_code == b.exit_code == 0, a.output + b.output
    assert a.stdout == b.stdout
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == \
        sorted(p.name for p in (tmp_path / "b").iterdir())
    assert all(line.startswith("wrote ") for line in a.stderr.splitlines())


def test_export_takes_the_folder_as_directory_or_out(case, tmp_path):
    store, _, _ = case
    a = run("export", store, tmp_path / "a")
    b = run("export", store, "--out", tmp_path / "b")
    assert a.exit_code == b.exit_code == 0
    assert a.stdout == b.stdout == ""                    # the file list is status, stderr
    assert [f.read_bytes() for f in sorted((tmp_path / "a").iterdir())] == \
        [f.read_bytes() for f in sorted((tmp_path / "b").iterdir())]
    assert_user_error(run("export", store), "DIRECTORY", "--out")


@pytest.mark.parametrize("command", ["info", "fit"])
def test_format_json_prints_the_rows(case, command, tmp_path):
    store, _, exps = case
    args = (("--out", tmp_path / "m.json", "--max-delay", "4", "--max-order", "3")
            if command == "fit" else ())
    r = run(command, store, *args, "--format", "json")
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    if command == "info":
        assert [e["name"] for e in d["experiments"]] == [e.name for e in exps]
    else:
        # the table, without the channels at the grid's edge said in words after it
        text = run(command, store, *args, "--force").stdout.split("\n\n")[0].splitlines()
        assert len(d) == len(text) - 2 and d[0]["model"] == "1"
        assert d[-1]["model"] == "general" and d[-1]["b0"] is None     # NaN -> null


def test_simulate_uses_the_shared_experiments_parser(tmp_path):
    assert_user_error(run("simulate", "-o", tmp_path / "s.h5", "--experiments", "1,1"),
                      "'1'")
    assert_user_error(run("simulate", "-o", tmp_path / "s.h5", "--experiments", " , "),
                      "--experiments")
    r = run("simulate", "-o", tmp_path / "s.h5", "--experiments", "all", "--noiseless")
    assert r.exit_code == 0 and len(r.stdout.splitlines()) == 6


MODELS = str(Path(__file__).resolve().parents[1] / "results" / "models.json")


@pytest.mark.parametrize("args, fragment", [
    (("control", "--seeds", "3"), "--seeds does nothing without --all (one run)"),
    (("control", "--controller", "pi", "--weights", "1,1"),
     "--weights does nothing with --controller pi"),
    (("control", "--controller", "fixed", "--estimator", "rls"),
     "--estimator does nothing with --controller fixed"),
    (("excite", "--levels", "3"), "--levels 3 does nothing with --kind gbn"),
    (("online", "--models", MODELS, "--follow", "-", "--seeds", "2"),
     "--seeds does nothing with --follow"),
])
def test_an_option_that_would_do_nothing_is_refused(args, fragment):
    r = run(*args)
    assert r.exit_code == 2 and fragment in r.stderr, r.output
    assert len(r.stderr.strip().splitlines()) == 1
