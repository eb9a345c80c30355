"""Tests of gtawid.io.physics_params: the physics plant's constants file, a bad value named by its
key. (The plant's reading of bead_width is tested with the plant in test_sim_physics.py.)
"""

from __future__ import annotations

import pytest

from gtawid.errors import DataFileError
from gtawid.io.physics_params import load_physics


def test_a_bad_physics_file_names_its_key(tmp_path):
    text = (load_physics.__globals__["DEFAULT_PATH"]).read_text()
    bad = tmp_path / "p.toml"
    bad.write_text(text.replace("thickness = 3.0", "thickness = -1.0"))
    with pytest.raises(DataFileError, match=r"material\.thickness must be a number > 0"):
        load_physics(bad)


@pytest.mark.parametrize("edit, key", [
    (("gravity = ", "gravitee = "), "material.gravitee"),
    (("[numerics]", "[numerics]\nsubstep = 4"), "numerics.substep"),
    (("[process]", "[extra]\nx = 1\n\n[process]"), "extra.x"),
])
def test_a_key_the_file_does_not_have_is_refused(tmp_path, edit, key):
    """A misspelt or unknown key is one DataFileError naming it (it once loaded, leaving
    the constant it meant at its default, or ignored: nothing said); the shipped file
    itself loads."""
    path = load_physics.__globals__["DEFAULT_PATH"]
    text = path.read_text()
    assert edit[0] in text
    load_physics(path)
    bad = tmp_path / "p.toml"
    bad.write_text(text.replace(edit[0], edit[1], 1))
    with pytest.raises(DataFileError, match=f"unknown key '{key}'"):
        load_physics(bad)
