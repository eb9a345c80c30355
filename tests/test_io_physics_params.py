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
