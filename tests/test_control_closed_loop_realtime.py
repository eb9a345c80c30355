"""Real-time: nothing is imported inside the closed loop, and its compute is recorded.

Oracle: an import hook (``builtins.__import__``) that records every import statement a
gtawid module executes while a controller's ``update`` runs, and ``sys.modules`` before
and after; a lazy ``from scipy.optimize import lsq_linear`` in the per-sample path (the
first closed-loop sample of a fresh process took 0.7-2.5 sampling periods for it) fails.
No timed assertion: the times are measured in a fresh process for the report.
"""

from __future__ import annotations

import builtins
import sys

import numpy as np
import pytest

from gtawid.control import study
from gtawid.control.controllers import Settings
from gtawid.control.study import Models, control_run
from gtawid.io.paper import load_paper

PAPER = load_paper()
MODELS = Models.from_paper(PAPER)


def watched(monkeypatch) -> tuple[list, set]:
    """Wrap every controller ``control_run`` makes: the imports its ``update`` executes."""
    imports: list = []
    loaded: set = set()
    real = builtins.__import__

    def hook(name, globals=None, locals=None, fromlist=(), level=0):
        where = str((globals or {}).get("__name__", ""))
        if where.startswith("gtawid"):
            imports.append((where, name))
        return real(name, globals, locals, fromlist, level)

    make = study.make_controller

    def making(*a, **kw):
        ctrl = make(*a, **kw)
        update = ctrl.update

        def watched_update(y):
            before = set(sys.modules)
            builtins.__import__ = hook
            try:
                return update(y)
            finally:
                builtins.__import__ = real
                loaded.update(set(sys.modules) - before)

        ctrl.update = watched_update
        return ctrl

    monkeypatch.setattr(study, "make_controller", making)
    return imports, loaded


@pytest.mark.parametrize("rate", [None, (2.0, 0.2)])
def test_no_import_inside_the_loop(monkeypatch, rate):
    imports, loaded = watched(monkeypatch)
    sp = MODELS.prior()[0].intercept + np.array([3.5, 25.0])  # the gas step: l at 5 mm
    controllers = ("adaptive-decoupling", "full-rls", "pi") if rate else ("fixed",)
    for c in controllers:
        run = control_run("general", "gas-step", c, paper=PAPER, process=PAPER.process,
                          models=MODELS,
                          setpoint=sp, settings=Settings(rate=rate), noise=False)
        assert run.metrics["at_constraint"] > 0            # the constrained solvers ran
    assert imports == [] and loaded == set()


def test_compute_time_is_recorded_per_sample(tmp_path):
    from gtawid.io.series import read_series
    from gtawid.workflows import write_run

    run = control_run("individual:1", "none", "adaptive-decoupling", paper=PAPER,
                      process=PAPER.process, models=MODELS)
    assert run.compute.shape == (2, PAPER.samples) and np.all(run.compute >= 0)
    tm = run.timing()
    assert tm["first_s"] == run.compute[0, run.close]
    assert tm["p99_period"] == pytest.approx(tm["p99_s"] / PAPER.period)
    assert tm["max_s"] >= tm["p99_s"] >= tm["median_s"]
    assert "compute_seconds" not in read_series(write_run(tmp_path / "plain.h5", run),
                                                "gtawid.control/1").groups["run"].data
    path = write_run(tmp_path / "run.h5", run, timing=True)
    grp = read_series(path, "gtawid.control/1").groups["run"]
    assert grp.data["compute_seconds"] == pytest.approx(run.compute)
    assert grp.attrs["timing"]["p99_s"] == pytest.approx(tm["p99_s"])
