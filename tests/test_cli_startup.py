"""Start-up of the command line: what importing it and running `fit` pull in.

`gtawid --help` and `gtawid excite --help` start in a fraction of a second because the
command modules import the library inside their functions; `gtawid fit` because the
library imports pandas where it builds a frame and its Ljung-Box test needs neither
statsmodels nor scipy
(benchmarks/bench.py measures the times; here only what is imported is checked). Oracles:
``sys.modules`` of a fresh interpreter, and the library's own constants for the choices
that the CLI spells out so as not to import them. Checks that a module is absent run
their commands one after the other in one fresh interpreter (:func:`after_each`; modules
only accumulate): importing the CLI, the three helps, the six fits, excite, rga and
analyze share one start-up (the fixture :func:`fits`), each check reading what was
loaded after its own step, the steps that load less first.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import simulated_case

ROOT = Path(__file__).resolve().parent.parent
HEAVY = ("numpy", "scipy", "pandas", "statsmodels", "h5py", "matplotlib", "dask")


def tops(modules: set[str]) -> set[str]:
    """The top-level packages of ``modules``."""
    return {m.split(".")[0] for m in modules}


def after_each(steps: list[list[str]], prefixes: tuple[str, ...], cwd: Path) -> list[set[str]]:
    """The modules starting with one of ``prefixes`` in ``sys.modules`` once
    :mod:`gtawid.cli` is imported, then after each ``gtawid ARGS`` of ``steps`` (each
    must exit 0), run one after the other in one fresh interpreter: ``len(steps) + 1``
    sets. Modules only accumulate, so a module absent after a step was imported by none
    of the steps up to it: one interpreter's start-up and imports (0.2-1.5 s of CPU each)
    serve several checks of absence."""
    probe = ("import contextlib, io, json, sys\nfrom gtawid.cli import main\n"
             "def loaded():\n"
             f"    return sorted(m for m in sys.modules if m.startswith({prefixes!r}))\n"
             "seen = [loaded()]\n"
             f"for args in {steps!r}:\n"
             "    with contextlib.redirect_stdout(io.StringIO()):\n"
             "        try:\n            main(args, prog_name='gtawid')\n"
             "        except SystemExit as e:\n            assert not e.code, (args, e.code)\n"
             "    seen.append(loaded())\n"
             "print(json.dumps(seen))")
    p = subprocess.run([sys.executable, "-c", probe], cwd=cwd, capture_output=True,
                       text=True, env={**os.environ, "PYTHONPATH": str(ROOT)}, check=True,
                       timeout=60)
    return [set(step) for step in json.loads(p.stdout.strip().splitlines()[-1])]


FIT = ("--max-delay", "4", "--max-order", "3")
WATCH = HEAVY + ("multiprocessing.popen_fork", "gtawid.sim", "gtawid.report.reproduction",
                 "gtawid.io.paper")


@pytest.fixture(scope="module")
def fits(tmp_path_factory) -> tuple[Path, dict[str, set[str]]]:
    """The modules of :data:`WATCH` loaded after each step, run in this order in one
    fresh interpreter in a folder holding a small store and its models.json (a fresh one
    per check cost 0.1-0.6 s of CPU each): importing the CLI; the three helps; the fits
    of the store, models.json first (with --jobs 1, 2 and the default, and make
    reproduce's --report), then a batch file with --jobs 2, then one with the default
    --jobs; `make reproduce`'s excite with --xcorr; rga, then analyze, of the models."""
    tmp = tmp_path_factory.mktemp("steps")
    store, models, _ = simulated_case(tmp)
    fits = {"m.json jobs 1": ["--out", "m1.json", "--jobs", "1"],
            "m.json jobs 2": ["--out", "m2.json", "--jobs", "2"],
            "m.json": ["--out", "m.json"],
            "m.json report": ["--out", "m3.json", "--report", "d.md"],
            "b.h5 jobs 2": ["--out", "b2.h5", "--jobs", "2"],
            "b.h5": ["--out", "b.h5"]}
    named = {"--help": ["--help"], "excite --help": ["excite", "--help"],
             "fit --help": ["fit", "--help"],
             **{k: ["fit", str(store), *FIT, *a] for k, a in fits.items()},
             "excite": ["excite", "--seed", "0", "--csv", "e.csv", "--xcorr", "x.csv"],
             "rga": ["rga", str(models), str(store), "--bootstrap", "20", "--out", "r.md"],
             "analyze": ["analyze", str(models), str(store), "--out", "a.md"]}
    seen = after_each(list(named.values()), WATCH, tmp)
    for f in ("m1.json", "m2.json", "m.json", "m3.json", "d.md", "b2.h5", "b.h5", "x.csv",
              "r.md", "a.md"):
        assert (tmp / f).is_file(), f
    return tmp, dict(zip(["import gtawid.cli", *named], seen))


def test_importing_the_cli_imports_no_heavy_library(fits):
    _, seen = fits
    assert tops(seen["import gtawid.cli"]) & set(HEAVY) == set()


def test_help_imports_no_heavy_library(fits):
    # the three helps: nothing heavy after the last, so after none
    _, seen = fits
    assert tops(seen["fit --help"]) & set(HEAVY) == set()


def cli_modules_after(args: list[str]) -> list[str]:
    """The command modules (``gtawid.cli.*``) imported by ``gtawid ARGS`` afresh."""
    probe = ("from gtawid.cli import main\n"
             f"try:\n    main({args!r}, prog_name='gtawid')\nexcept SystemExit:\n    pass\n"
             "import json, sys\nprint(json.dumps(sorted(m for m in sys.modules "
             "if m.startswith('gtawid.cli.'))))")
    p = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True,
                       text=True, env={**os.environ, "PYTHONPATH": str(ROOT)}, check=True,
                       timeout=60)
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_a_command_imports_its_own_module_alone():
    """`gtawid fit` builds the fit command, not the sixteen others."""
    assert cli_modules_after(["fit", "--help"]) == ["gtawid.cli.fit", "gtawid.cli.progress"]
    assert cli_modules_after(["batch-report", "--help"]) == ["gtawid.cli.batch_report"]


def test_a_listing_or_an_unknown_name_imports_every_command_module():
    every = sorted(f"gtawid.cli.{p.stem}" for p in (ROOT / "gtawid" / "cli").glob("*.py")
                   if p.stem != "__init__")
    assert cli_modules_after(["--help"]) == every
    assert cli_modules_after(["fitt"]) == every            # "Did you mean 'fit'?"


def test_fit_imports_neither_scipy_pandas_nor_statsmodels(fits):
    """Every fit above, models.json, a batch file and make reproduce's --report (oracle:
    the modules loaded after the last of them, which the earlier ones cannot unload)."""
    _, seen = fits
    assert {"numpy", "h5py"} <= tops(seen["m.json jobs 1"])
    assert not tops(seen["b.h5"]) & {"scipy", "pandas", "statsmodels", "matplotlib",
                                     "dask"}, tops(seen["b.h5"])


def test_fit_imports_no_excitation_simulation_or_reproduction_module(fits):
    """The fit path (six experiments in well under a second) leaves gtawid.sim, the
    reproduction report and the paper's tables (io.paper) to the commands that use them."""
    _, seen = fits
    assert not {m for m in seen["m.json report"] if m.startswith("gtawid.")}
    assert "numpy" in seen["m.json jobs 1"]               # the probe sees what is loaded


def test_the_choices_the_cli_spells_out_are_the_librarys():
    import gtawid
    from gtawid import cli, defaults
    from gtawid.analysis import intervals
    from gtawid.cli import excite, load, main, rga
    from gtawid.control import controllers
    from gtawid.core import model
    from gtawid.ident import average, executor, search
    from gtawid.io import logs, models
    from gtawid.online import estimators, realtime
    from gtawid.report import tables
    from gtawid.sim import excitation, ma_plant

    # the lists defined once in gtawid.defaults, which the CLI reads at start-up
    assert (search.CRITERIA, search.DEFAULT_CRITERION) == (defaults.CRITERIA,
                                                           defaults.FIT_CRITERION)
    assert (model.MODEL_CLASSES, model.ESTIMATORS) == (defaults.MODEL_CLASSES,
                                                       defaults.FIT_ESTIMATORS)
    assert ma_plant.PLANTS is defaults.PLANTS and controllers.CONTROLLERS is defaults.CONTROLLERS
    assert executor.EXECUTORS is defaults.EXECUTORS
    choices = {o.name: tuple(o.type.choices) for o in main.get_command(None, "fit").params
               if hasattr(o.type, "choices")}
    assert (choices["criterion"], choices["model_class"], choices["estimator"],
            choices["executor"]) == (defaults.CRITERIA, defaults.MODEL_CLASSES,
                                     defaults.FIT_ESTIMATORS, defaults.EXECUTORS)
    plant = next(o for o in main.get_command(None, "simulate").params if o.name == "plant")
    assert tuple(plant.type.choices) == defaults.PLANTS + ("physics",)
    assert excite.KINDS is excitation.KINDS is defaults.EXCITATION_KINDS
    assert estimators.KINDS is defaults.ESTIMATOR_KINDS
    assert realtime.ESTIMATORS is defaults.ONLINE_ESTIMATORS
    online = next(o for o in main.get_command(None, "online").params if o.name == "estimator")
    assert tuple(online.type.choices) == defaults.ONLINE_ESTIMATORS
    assert load.CSV_COLUMNS is logs.CSV_COLUMNS is gtawid.CSV_COLUMNS
    assert cli.FORMATS is tables.FORMATS is defaults.RENDER_FORMATS
    assert rga.INTERVALS is intervals.METHODS is defaults.INTERVAL_METHODS
    assert (rga.DEFAULT_INTERVAL, rga.DEFAULT_PAD) == (intervals.DEFAULT_METHOD,
                                                       intervals.DEFAULT_PAD)
    assert cli.DEFAULT_MODEL_RULE is models.DEFAULT_MODEL_RULE is defaults.MODEL_RULE
    from gtawid.control import predictive
    from gtawid.ident import autogrid, validation

    assert autogrid.GRID_MODES is defaults.GRID_MODES
    assert validation.INITIAL_STATES is defaults.INITIAL_STATES
    assert realtime.PRIORS is defaults.ONLINE_PRIORS
    assert (predictive.CONSTRAINT_MODES, predictive.LOOP_COSTS) == (defaults.CONSTRAINT_MODES,
                                                                    defaults.LOOP_COSTS)
    # every choice the commands offer that the library also checks: the library's list
    offered = {(c, o.name): tuple(o.type.choices) for c in ("fit", "online", "control", "load")
               for o in main.get_command(None, c).params if hasattr(o.type, "choices")}
    assert {k: offered[k] for k in [("fit", "grid_mode"), ("fit", "offsets"),
                                    ("fit", "initial_state"), ("online", "prior"),
                                    ("control", "constraint"), ("control", "loop_cost"),
                                    ("control", "objective"), ("control", "estimator"),
                                    ("load", "fill")]} == {
        ("fit", "grid_mode"): defaults.GRID_MODES, ("fit", "offsets"): defaults.OFFSET_MODES,
        ("fit", "initial_state"): defaults.INITIAL_STATES,
        ("online", "prior"): defaults.ONLINE_PRIORS,
        ("control", "constraint"): defaults.CONSTRAINT_MODES,
        ("control", "loop_cost"): defaults.LOOP_COSTS,
        ("control", "objective"): defaults.OBJECTIVES,
        ("control", "estimator"): defaults.ESTIMATOR_KINDS, ("load", "fill"): defaults.FILLS}


def test_every_interval_method_is_one_the_library_computes():
    """The choice list names every model average of gtawid.ident.average, and beside
    them only the four other methods of gtawid.analysis.intervals."""
    from gtawid import defaults
    from gtawid.ident import average

    assert set(average.AVERAGES) <= set(defaults.INTERVAL_METHODS)
    others = set(defaults.INTERVAL_METHODS) - set(average.AVERAGES)
    assert others == {"delta", "window-pad", "posterior", "bootstrap"}


@pytest.mark.parametrize("fmt", ["text", "md", "csv", "latex"])
def test_rows_render_as_their_dataframe_does(fmt):
    """`fit` prints its table from row dicts; the bytes are those of the frame."""
    import numpy as np
    import pandas as pd

    from gtawid.report.tables import render

    rows = [{"model": "1", "delay": 4, "gain": 0.28151, "b0": 7.98, "ok": True},
            {"model": "general", "delay": 13, "gain": -0.4, "b0": np.nan, "ok": False}]
    assert render(rows, fmt) == render(pd.DataFrame(rows), fmt)


def test_top_rows_are_the_stable_ranking():
    """SearchResult.top ranks by search.smallest; the oracle is a full stable argsort."""
    import numpy as np

    from gtawid.ident.search import smallest

    rng = np.random.default_rng(5)
    for _ in range(50):
        v = rng.integers(0, 30, size=rng.integers(1, 400)).astype(float)   # many ties
        v[rng.random(v.size) < 0.05] = np.nan
        k = int(rng.integers(1, 15))
        assert np.array_equal(smallest(v, k), np.argsort(v, kind="stable")[:k])



def test_a_small_models_json_fit_starts_no_worker(fits):
    """Two workers cost more CPU than the paper's six experiments (1.8 million structures)
    take (gtawid.ident.executor.workers_for); a batch file keeps its pool. Oracle: a
    forked process imports multiprocessing.popen_fork (none after the four models.json
    fits, --jobs 2 among them; loaded by the batch fit with --jobs 2 that follows)."""
    _, seen = fits
    assert "multiprocessing.popen_fork" not in seen["m.json report"]
    assert "multiprocessing.popen_fork" in seen["b.h5 jobs 2"]


def modules_after(args: list[str], names: tuple[str, ...], cwd: Path) -> list[str]:
    """Which of ``names`` are in ``sys.modules`` after ``gtawid ARGS`` ran (exit 0) afresh."""
    probe = ("import contextlib, io, json, sys\nfrom gtawid.cli import main\n"
             "with contextlib.redirect_stdout(io.StringIO()):\n"
             f"    try:\n        main({args!r}, prog_name='gtawid')\n"
             "    except SystemExit as e:\n        assert not e.code, e.code\n"
             f"print(json.dumps([m for m in {list(names)!r} if m in sys.modules]))")
    p = subprocess.run([sys.executable, "-c", probe], cwd=cwd, capture_output=True,
                       text=True, env={**os.environ, "PYTHONPATH": str(ROOT)}, check=True,
                       timeout=60)
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_excite_with_its_cross_correlations_imports_neither_scipy_nor_pandas(fits):
    """`make reproduce`'s excite: the --xcorr table is numpy's correlate (scipy.signal's
    import, about 2 s of CPU, is left to the commands that filter), written from rows
    (after the fits, which import neither: checked above)."""
    _, seen = fits
    assert tops(seen["excite"]) & {"numpy", "scipy", "pandas"} == {"numpy"}


def test_rga_and_analyze_import_no_scipy_stats(fits):
    """Their delta-method intervals take the normal quantile from scipy.special (which
    is what scipy.stats.norm.ppf calls), not the whole of scipy.stats. rga, then analyze,
    after the steps that import no scipy (checked above): scipy.special is loaded by rga,
    and after both neither scipy.stats nor scipy.optimize is."""
    _, seen = fits
    assert "scipy" not in tops(seen["excite"])
    assert "scipy.special" in seen["rga"]
    both = seen["analyze"]
    assert not {m for m in both if m.startswith(("scipy.stats", "scipy.optimize"))}, both


def test_a_moving_average_fit_imports_no_module_it_does_not_use(fits, tmp_path):
    """The paper's fit leaves the ARX search, the kernel estimators, the
    held-out validation, the CSV log reader, the models.json reader (it writes through
    io.batch), the figures module, statistics (the recorded level's normal quantile is
    known) and, in this process, multiprocessing and concurrent.futures to the fits
    and commands that use them. Oracle: sys.modules after the fit (gtawid.ident.identify
    there: the probe sees)."""
    store = fits[0] / "store.h5"                       # the fits' small store
    names = ("gtawid.ident.identify", "gtawid.ident.arx_search", "gtawid.ident.kernel",
             "gtawid.ident.validation", "gtawid.io.logs", "gtawid.io.models",
             "gtawid.report.plots", "multiprocessing", "concurrent.futures", "statistics")
    args = ["fit", str(store), *FIT, "--out", "m.json", "--report", "d.md"]
    assert modules_after(args, names, tmp_path) == ["gtawid.ident.identify"]


def fresh_output(probe: str, arg: str, cwd: Path) -> str:
    """The standard output of ``python -c probe arg``, a fresh interpreter importing this
    checkout's gtawid."""
    return subprocess.run([sys.executable, "-c", probe, arg], cwd=cwd, capture_output=True,
                          text=True, check=True, timeout=60,
                          env={**os.environ, "PYTHONPATH": str(ROOT)}).stdout


def test_the_exit_of_a_command_skips_the_collections_of_what_it_holds(tmp_path):
    """A command's process freezes its objects (``gc.freeze``) when it exits, so that
    the interpreter's collections at exit do not traverse them (30-45 ms of the
    six-experiment fit), after the exit functions registered once the command began.
    Oracle: ``gc.get_freeze_count()`` seen by an exit function registered before the
    command (``atexit`` runs it after the command's) and by one registered after it
    (which runs before the freeze); a process that runs no command freezes nothing."""
    probe = ("import atexit, contextlib, gc, io, sys\n"
             "atexit.register(lambda: print('before', gc.get_freeze_count() > 0))\n"
             "from gtawid.cli import main\n"
             "if sys.argv[1] == 'run':\n"
             "    with contextlib.redirect_stdout(io.StringIO()):\n"
             "        try:\n            main(['excite', '--help'], prog_name='gtawid')\n"
             "        except SystemExit as e:\n            assert not e.code, e.code\n"
             "atexit.register(lambda: print('after', gc.get_freeze_count() > 0))\n")
    seen = {arg: fresh_output(probe, arg, tmp_path).split() for arg in ("run", "none")}
    assert seen["run"] == ["after", "False", "before", "True"]
    assert seen["none"] == ["after", "False", "before", "False"]


def test_the_library_is_imported_without_collections_and_frozen(tmp_path):
    """A command's import of gtawid.workflows (numpy and the library) runs no garbage
    collection and leaves what it built frozen (``gc.freeze``); the collector is enabled
    again after it, and a second load neither imports nor freezes again. Oracles:
    ``gc.callbacks`` (each collection reported), ``gc.get_freeze_count()`` and
    ``gc.isenabled()``; without the loader the same import collects (the control)."""
    probe = ("import gc, json, sys\n"
             "runs = []\n"
             "gc.callbacks.append(lambda phase, info: runs.append(phase))\n"
             "from gtawid.cli import load_workflows\n"
             "before = len(runs)\n"
             "if sys.argv[1] == 'loader':\n"
             "    w = load_workflows()\n"
             "else:\n"
             "    import gtawid.workflows as w\n"
             "seen = [len(runs) - before, gc.get_freeze_count(), gc.isenabled(),\n"
             "        w.__name__]\n"
             "frozen = gc.get_freeze_count()\n"
             "assert load_workflows() is w\n"
             "seen.append(gc.get_freeze_count() == frozen)\n"
             "print(json.dumps(seen))\n")
    seen = {arg: json.loads(fresh_output(probe, arg, tmp_path).strip().splitlines()[-1])
            for arg in ("loader", "plain")}
    collections, frozen, enabled, name, once = seen["loader"]
    assert (collections, enabled, name, once) == (0, True, "gtawid.workflows", True)
    assert frozen > 10_000
    assert seen["plain"][0] > 0 and seen["plain"][1] == 0
