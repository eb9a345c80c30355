"""Tests of gtawid.report.physics_figures: the physics plant's figure is written, and an existing
one kept (its bytes unchanged). Oracle: the PNG signature.
"""

from __future__ import annotations

import pytest

from gtawid.io.physics_params import load_physics

P = load_physics()


def test_plot_physics_writes_a_figure_and_keeps_an_existing_one(tmp_path):
    pytest.importorskip("matplotlib")
    from gtawid.errors import GtawidError
    from gtawid.report.physics_figures import plot_physics

    path = plot_physics(P, tmp_path / "p.png")
    png = path.read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(GtawidError, match="exists"):
        plot_physics(P, path)
    assert path.read_bytes() == png
