"""Tests of gtawid.report.online_plots, the paper's Figs. 8 and 9 of ``gtawid online --plot``
(the command is tests/test_cli_online.py's): the estimates along the seam, and the outputs
predicted m samples ahead against the measured ones.

Oracles: two welds identified on-line here, whose runs hold every series drawn; the lines
of each figure (captured before it is saved) against those series, the prediction of
y(k+m) made at sample k drawn at t(k+m) as the docstring says; the paper's units for the
labels (pixel_y, pixel_x) or the ones given; the PNG's size in pixels worked out from the
figure's inches and 100 dpi; an existing file left as it was without ``force``.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import OPERATING_POINT, synthetic_experiment
from helpers import captured_figures, has_line, png_size, true_model

import gtawid.report.online_plots as op
from gtawid.errors import GtawidError
from gtawid.online.realtime import OnlineSettings, run_online


@pytest.fixture(scope="module")
def runs():
    model = true_model()
    return {name: run_online(synthetic_experiment(name, model, n=40, seed=seed,
                                                  unmeasured=2),
                             model, OPERATING_POINT, "rls", OnlineSettings("rls", horizon=3))
            for name, seed in (("1", 1), ("2", 2))}


@pytest.fixture
def drawn(monkeypatch):
    """The figures saved, captured as they are handed to _save."""
    return captured_figures(monkeypatch, op, "_save")


def test_fig8_draws_b0_and_lambda_of_each_output_per_weld(runs, tmp_path, drawn):
    path = op.plot_estimates(runs, tmp_path / op.FIG8)
    (fig,) = drawn
    axes = np.array(fig.axes).reshape(2, 2)                     # outputs x (b0, lambda)
    assert [[a.get_ylabel() for a in row] for row in axes] == [
        ["depression: b0 (pixel_y)", "depression: lambda (-)"],
        ["width: b0 (pixel_x)", "width: lambda (-)"]]
    for i, o in enumerate(("depression", "width")):
        for j in range(2):
            for run in runs.values():
                assert has_line(axes[i, j], run.t, run.tracks[o].params[:, j])
    assert png_size(path) == (900, 520)            # 9.0 in by 2 x 2.6 in, 100 dpi


def test_fig9_draws_the_prediction_m_ahead_at_the_time_it_predicts(runs, tmp_path, drawn):
    m = 2
    path = op.plot_predictions(runs, tmp_path / op.FIG9, horizon=m,
                               units={"depression": "mm", "width": "mm"})
    (fig,) = drawn
    axes = np.array(fig.axes).reshape(2, 2)                     # welds x outputs
    for i, (name, run) in enumerate(runs.items()):
        for j, o in enumerate(("depression", "width")):
            assert axes[i, j].get_ylabel() == f"{name}: {o}\n(mm)"
            assert has_line(axes[i, j], run.t, run.outputs[j])
            pred = run.tracks[o].predictions
            x = run.t[m:]
            y = np.array([pred[k, m - 1] for k in range(run.t.size - m)])   # made at k
            assert has_line(axes[i, j], x, y)
    assert png_size(path) == (840, 380)            # 2 x 4.2 in by 2 x 1.9 in, 100 dpi


def test_an_existing_figure_is_kept_without_force(runs, tmp_path):
    path = tmp_path / op.FIG8
    path.write_bytes(b"keep")
    with pytest.raises(GtawidError, match="exists; use --force"):
        op.plot_estimates(runs, path)
    with pytest.raises(GtawidError, match="exists; use --force"):
        op.plot_predictions(runs, path)
    assert path.read_bytes() == b"keep"
