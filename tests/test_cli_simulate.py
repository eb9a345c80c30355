"""CLI tests of ``gtawid simulate`` (CliRunner).

Oracle: what the command writes is read back with ``read_experiments`` and compared with
the library call :func:`gtawid.sim.ma_plant.simulate_experiments` on the same arguments.
"""

from __future__ import annotations

import pytest
from numpy.testing import assert_array_equal
from helpers import assert_user_error, run

from gtawid.sim.excitation import ExcitationSpec, design_excitation
from gtawid.io.logs import export_csv
from gtawid.io.paper import load_paper
from gtawid.sim.ma_plant import simulate_experiments
from gtawid.io.store import read_experiments, write_experiments


@pytest.fixture(scope="module")
def design():
    """A designed excitation as a store experiment (what ``gtawid excite --out`` writes)."""
    return design_excitation(ExcitationSpec(seed=6), load_paper()).to_experiment()


@pytest.fixture
def design_store(tmp_path, design):
    return write_experiments(tmp_path / "design.h5", [design])


def test_writes_all_six_and_prints_one_line_each(tmp_path, design_store, design):
    out = tmp_path / "s.h5"
    r = run("simulate", "--out", out, "--excitation", design_store, "--seed", 4)
    assert r.exit_code == 0, r.output
    lines = r.stdout.splitlines()
    assert [ln.split(":")[0] for ln in lines] == list("123456")
    assert "position=bead-on-plate" in lines[0] and "argon_flow=varying" in lines[3]
    assert all("200 samples, 179 measured; depression " in ln and " pixel_x -> " in ln
               for ln in lines)
    got = read_experiments(out)
    want = simulate_experiments(load_paper(), design.inputs, seed=4)
    for g, w in zip(got, want):
        assert g.name == w.name
        assert_array_equal(g.outputs, w.outputs)
        assert_array_equal(g.measured, w.measured)
        assert g.true_model.to_dict() == w.true_model.to_dict()
        assert g.attrs["seam"] == (g.name in "45")


def test_options_reach_the_library(tmp_path, design_store, design):
    out = tmp_path / "s.h5"
    r = run("simulate", "--out", out, "--excitation", design_store, "--experiments", "4,1",
            "--plant", "general", "--no-seam", "--noiseless")
    assert r.exit_code == 0, r.output
    got = read_experiments(out)
    assert [e.name for e in got] == ["4", "1"]
    for e in got:
        assert e.attrs["plant"] == "general" and e.attrs["noise"] is False
        assert_array_equal(e.outputs[e.measured],
                           e.true_model.predict(e.input_deviations())[e.measured])


def test_excitation_from_csv(tmp_path, design):
    csv = export_csv(design, tmp_path / "design.csv")
    out = tmp_path / "s.h5"
    r = run("simulate", "--out", out, "--excitation", csv, "--experiments", "2")
    assert r.exit_code == 0, r.output
    assert_array_equal(read_experiments(out)[0].inputs, design.inputs)


def test_default_excitation_is_designed_from_seed(tmp_path):
    out = tmp_path / "s.h5"
    r = run("simulate", "--out", out, "--experiments", "1", "--seed", 2)
    assert r.exit_code == 0, r.output
    want = design_excitation(ExcitationSpec(seed=2), load_paper()).inputs
    assert_array_equal(read_experiments(out)[0].inputs, want)


def test_append_and_force(tmp_path, design_store):
    out = tmp_path / "s.h5"
    base = ("simulate", "--out", out, "--excitation", design_store)
    assert run(*base, "--experiments", "1").exit_code == 0
    before = out.read_bytes()
    assert_user_error(run(*base, "--experiments", "2"), "exists", "--force")
    assert out.read_bytes() == before
    assert run(*base, "--experiments", "2", "--append").exit_code == 0
    assert [e.name for e in read_experiments(out)] == ["1", "2"]
    assert run(*base, "--experiments", "3", "--force").exit_code == 0
    assert [e.name for e in read_experiments(out)] == ["3"]


@pytest.mark.parametrize("args, facts", [
    (("--experiments", "7"), ("experiments", "'7'", "1, 2, 3, 4, 5, 6")),
    (("--experiments", "x"), ("experiments", "'x'")),
    (("--experiments", "1,1"), ("--experiments", "'1'")),
    (("--seed", "-1"), ("seed", "-1")),
    (("--excitation", "{tmp}/absent.h5"), ("absent.h5",)),
])
def test_bad_input_exit_2_nothing_written(tmp_path, args, facts):
    out = tmp_path / "s.h5"
    r = run("simulate", "--out", out, *(a.format(tmp=tmp_path) for a in args))
    assert_user_error(r, *facts)
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_excitation_with_another_period(tmp_path, design):
    from dataclasses import replace

    other = write_experiments(tmp_path / "d.h5", [replace(design, period=1.0,
                                                          t=design.t * 2)])
    out = tmp_path / "s.h5"
    assert_user_error(run("simulate", "--out", out, "--excitation", other),
                      "sampled every 1 s; the plant needs the paper's period 0.5 s")
    assert not out.exists()


def test_help_states_defaults():
    r = run("simulate", "--help")
    assert r.exit_code == 0
    for text in ("--seed", "default: 0", "--experiments", "Default: all", "--plant",
                 "default: individual", "--excitation", "--no-seam", "--noiseless"):
        assert text in r.output, text
