"""Tests of the command `gtawid physics` (CliRunner): its refusals, each one line with exit 2.

The study itself is tested in test_studies_physics_seeds.py and test_sim_physics.py.
"""

from __future__ import annotations

import pytest

from helpers import assert_user_error, run


def test_cli_physics_study_needs_a_physics_store(tmp_path):
    store = tmp_path / "ma.h5"
    assert run("simulate", "--out", store, "--experiments", "1").exit_code == 0
    models = tmp_path / "m.json"
    assert run("fit", store, "--out", models, "--max-delay", "3", "--max-order", "2",
               "--no-general", "--jobs", "1").exit_code == 0
    assert_user_error(run("physics", store, "--models", models),
                      "must hold physics-plant welds")


@pytest.mark.parametrize("k", ["0", "-1"])
def test_cli_seeds_below_1_is_one_line_exit_2(tmp_path, k):
    assert_user_error(run("physics", tmp_path / "s.h5", "--models", tmp_path / "m.json",
                          "--seeds", k), "--seeds", k)
