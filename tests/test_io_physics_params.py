"""Tests of gtawid.io.physics_params: the physics plant's constants file, a bad value named by its
key, an unknown key refused, and the study's check that a store's welds were simulated
with the constants given (gtawid.studies.physics.check_physics_params). (The plant's
reading of bead_width is tested with the plant in test_sim_physics.py.)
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


def test_welds_of_other_constants_are_refused_by_the_study():
    """gtawid physics repeats a store's welds with the constants it is given: welds that
    record other constants (each weld's attrs["params"]) are refused, naming the weld and
    the keys that differ; welds of the same constants, or recording none, pass."""
    from types import SimpleNamespace

    from gtawid.errors import GtawidError
    from gtawid.studies.physics import check_physics_params

    p = load_physics()
    same = SimpleNamespace(name="1", attrs={"params": p.to_dict()})
    none = SimpleNamespace(name="2", attrs={})
    doc = p.to_dict()
    doc["process"] = {**doc["process"], "period": 0.25}
    doc["disturbances"] = {**doc["disturbances"],
                           "gap": {**doc["disturbances"]["gap"], "natural": 9.0}}
    other = SimpleNamespace(name="3", attrs={"params": doc})
    check_physics_params([same, none], p)
    # a weld of an older gtawid records no key added since (here gap.bridge): it reads at
    # that key's default (0), as a file without the key does, so it is the same
    # constants as such a file's, and differs from the shipped file's bridge 1
    import dataclasses

    p0 = dataclasses.replace(p, gap_bridge=0.0)
    older = p0.to_dict()
    del older["disturbances"]["gap"]["bridge"]
    was = SimpleNamespace(name="4", attrs={"params": older})
    check_physics_params([was], p0)
    with pytest.raises(GtawidError, match=r"weld '4' .* differ in disturbances\.gap\.bridge"):
        check_physics_params([was], p)
    with pytest.raises(GtawidError, match=r"weld '3' .* differ in process\.period, "
                                          r"disturbances\.gap\.natural\)"):
        check_physics_params([same, other], p, given="the default")
