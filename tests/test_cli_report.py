"""CLI tests of ``gtawid report`` (CliRunner).

Oracles: :func:`gtawid.report.reproduction.reproduction_report` called directly on the same models
file (the command must print and write what the library builds), and the paper's own
models (``helpers.paper_model_set``) whose report against the paper is known
(tests/test_report_reproduction.py).
"""

from __future__ import annotations

import json

import pytest
from helpers import assert_user_error, paper_model_set, run, simulated_case


from gtawid.io.models import load_models, write_models
from gtawid.io.paper import load_paper
from gtawid.report.reproduction import reproduction_report
from gtawid.report.tables import render

FILES = sorted([f"table2_{o}.{e}" for o in ("depression", "width")
                for e in ("csv", "md", "tex")] + ["reproduction.md"])


@pytest.fixture(scope="module")
def paper():
    return load_paper()


@pytest.fixture
def models(tmp_path, paper):
    return write_models(tmp_path / "models.json", paper_model_set(paper).to_dict())


def test_prints_and_writes_the_library_report(tmp_path, models, paper):
    out = tmp_path / "out"
    r = run("report", models, "--out", out)
    assert r.exit_code == 0, r.output
    rep = reproduction_report(load_models(models), paper)
    assert r.stdout == rep.to_markdown()
    assert sorted(p.name for p in out.iterdir()) == FILES
    assert r.stderr.splitlines() == [f"wrote {out / f}" for f in
                                     ["table2_depression.csv", "table2_depression.md",
                                      "table2_depression.tex", "table2_width.csv",
                                      "table2_width.md", "table2_width.tex",
                                      "reproduction.md"]]
    assert (out / "table2_depression.md").read_text() == render(rep.table2["depression"],
                                                                "md")
    assert "| 1 | 7 | 7 | 11 | 11 | 0.266 | 0.31 | -0.044 |" in r.stdout


def test_without_out_dir_writes_nothing(tmp_path, models):
    r = run("report", models)
    assert r.exit_code == 0 and r.stdout.startswith("# Table 2 and Eq. 8 reproduced")
    assert r.stderr == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["models.json"]


def test_a_fitted_models_file(tmp_path):
    # models.json as `gtawid fit` writes it: experiments "1", "2" and the general model.
    _, models, _ = simulated_case(tmp_path)
    r = run("report", models)
    assert r.exit_code == 0, r.output
    table = r.stdout.split("## Table 2, width subsystem\n\n")[1].split("\n\n")[0]
    rows = [line.split(" | ")[:3] for line in table.splitlines()[2:]]
    # experiment, d_current (fitted: the simulated plant's 2), d_current_paper (Table 2)
    assert rows == [["| 1", "2", "17"], ["| 2", "2", "16"]]
    assert "## Eq. 8, the general model" in r.stdout


def test_model_selects_the_models_of_a_models_json(tmp_path, models, paper):
    """--model 1,general reports what the library reports of those two models alone (it
    was ignored for a models.json: the whole file, whatever the names); an unknown name
    is one line and exit 2."""
    from gtawid.core.model import ModelSet

    r = run("report", models, "--model", "1,general")
    assert r.exit_code == 0, r.output
    whole = load_models(models)
    mine = ModelSet({n: whole.models[n] for n in ("1", "general")}, whole.operating_point)
    assert r.stdout == reproduction_report(mine, paper).to_markdown()
    table = r.stdout.split("## Table 2, width subsystem\n\n")[1].split("\n\n")[0]
    assert [line.split(" | ")[0] for line in table.splitlines()[2:]] == ["| 1"]
    assert_user_error(run("report", models, "--model", "9"), "no model '9'")


def test_existing_files_need_force(tmp_path, models):
    out = tmp_path / "out"
    out.mkdir()
    (out / "table2_width.tex").write_text("mine")
    assert_user_error(run("report", models, "--out", out), "table2_width.tex exists",
                      "--force")
    assert [p.name for p in out.iterdir()] == ["table2_width.tex"]
    assert (out / "table2_width.tex").read_text() == "mine"
    r = run("report", models, "--out", out, "--force")
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in out.iterdir()) == FILES
    assert (out / "table2_width.tex").read_text().startswith("\\begin{table}")


def test_missing_file(tmp_path):
    missing = tmp_path / "none.json"
    assert_user_error(run("report", missing, "--out", tmp_path / "out"),
                      str(missing), "no such file")
    assert [p.name for p in tmp_path.iterdir()] == []


@pytest.mark.parametrize("change, fragment", [
    (lambda d: d.update(format="gtawid.models/2"), "'gtawid.models/2'"),
    (lambda d: d.pop("models"), "'models'"),
    (lambda d: d.update(models={"weld-a": d["models"]["1"]}), "Table 2"),
])
def test_bad_models_file(tmp_path, models, change, fragment):
    d = json.loads(models.read_text())
    change(d)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(d))
    assert_user_error(run("report", bad, "--out", tmp_path / "out"), fragment)
    assert not (tmp_path / "out").exists()


def test_not_json(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("format: gtawid.models/1\n")
    assert_user_error(run("report", bad), str(bad), "JSON")
