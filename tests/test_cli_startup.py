"""Start-up of the command line: what importing it and running `fit` pull in.

`gtawid --help` and `gtawid excite --help` start in a fraction of a second because the
command modules import the library inside their functions; `gtawid fit` because the
library imports pandas where it builds a frame and its Ljung-Box test needs neither
statsmodels nor scipy
(benchmarks/bench.py measures the times; here only what is imported is checked). Oracles:
``sys.modules`` of a fresh interpreter, and the library's own constants for the choices
that the CLI spells out so as not to import them.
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


def imported_after(code: str, cwd: Path = ROOT) -> set[str]:
    """The top-level packages of HEAVY in ``sys.modules`` after ``code`` runs afresh."""
    probe = (f"{code}\nimport json, sys\n"
             f"print(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}} & "
             f"set({list(HEAVY)!r}))))")
    p = subprocess.run([sys.executable, "-c", probe], cwd=cwd, capture_output=True,
                       text=True, env={**os.environ, "PYTHONPATH": str(ROOT)}, check=True)
    return set(json.loads(p.stdout.strip().splitlines()[-1]))


def test_importing_the_cli_imports_no_heavy_library():
    assert imported_after("import gtawid.cli") == set()


@pytest.mark.parametrize("args", [["--help"], ["excite", "--help"], ["fit", "--help"]])
def test_help_imports_no_heavy_library(args):
    code = ("from gtawid.cli import main\n"
            f"try:\n    main({args!r}, prog_name='gtawid')\nexcept SystemExit:\n    pass")
    assert imported_after(code) == set()


def cli_modules_after(args: list[str]) -> list[str]:
    """The command modules (``gtawid.cli.*``) imported by ``gtawid ARGS`` afresh."""
    probe = ("from gtawid.cli import main\n"
             f"try:\n    main({args!r}, prog_name='gtawid')\nexcept SystemExit:\n    pass\n"
             "import json, sys\nprint(json.dumps(sorted(m for m in sys.modules "
             "if m.startswith('gtawid.cli.'))))")
    p = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True,
                       text=True, env={**os.environ, "PYTHONPATH": str(ROOT)}, check=True)
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_a_command_imports_its_own_module_alone():
    """`gtawid fit` builds the fit command, not the sixteen others (issue 20)."""
    assert cli_modules_after(["fit", "--help"]) == ["gtawid.cli.fit", "gtawid.cli.progress"]
    assert cli_modules_after(["batch-report", "--help"]) == ["gtawid.cli.batch_report"]


def test_a_listing_or_an_unknown_name_imports_every_command_module():
    every = sorted(f"gtawid.cli.{p.stem}" for p in (ROOT / "gtawid" / "cli").glob("*.py")
                   if p.stem != "__init__")
    assert cli_modules_after(["--help"]) == every
    assert cli_modules_after(["fitt"]) == every            # "Did you mean 'fit'?"


@pytest.mark.parametrize("out, more", [("m.json", []), ("b.h5", []),   # and a batch file
                                       ("m.json", ["--report", "d.md"])])  # make reproduce's
def test_fit_imports_neither_scipy_pandas_nor_statsmodels(tmp_path, out, more):
    store, _, _ = simulated_case(tmp_path)
    code = ("from gtawid.cli import main\n"
            f"try:\n    main(['fit', {str(store)!r}, '--out', {out!r}, '--max-delay', '4', "
            f"'--max-order', '3', *{more!r}], prog_name='gtawid')\nexcept SystemExit as e:\n"
            "    assert not e.code, e.code")
    used = imported_after(code, cwd=tmp_path)
    assert all((tmp_path / f).is_file() for f in [out, *more[1:]])
    assert {"numpy", "h5py"} <= used
    assert not used & {"scipy", "pandas", "statsmodels", "matplotlib", "dask"}


def test_fit_imports_no_excitation_simulation_or_reproduction_module(tmp_path):
    """The fit path (issue 20: six experiments in 0.4 s) leaves gtawid.sim, the
    reproduction report and the paper's tables (io.paper) to the commands that use them."""
    store, _, _ = simulated_case(tmp_path)
    probe = ("from gtawid.cli import main\n"
             f"try:\n    main(['fit', {str(store)!r}, '--out', 'm.json', '--max-delay', '4', "
             "'--max-order', '3', '--jobs', '1'], prog_name='gtawid')\n"
             "except SystemExit as e:\n    assert not e.code, e.code\n"
             "import json, sys\nprint(json.dumps(sorted(m for m in sys.modules "
             "if m.startswith(('gtawid.sim', 'gtawid.report.reproduction', "
             "'gtawid.io.paper')))))")
    p = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, capture_output=True,
                       text=True, env={**os.environ, "PYTHONPATH": str(ROOT)}, check=True)
    assert json.loads(p.stdout.strip().splitlines()[-1]) == []


def test_the_choices_the_cli_spells_out_are_the_librarys():
    from gtawid import cli
    from gtawid.analysis import intervals
    from gtawid.cli import excite, fit, load, rga, simulate
    from gtawid.ident import search
    from gtawid.io import logs
    from gtawid.report import tables
    from gtawid.sim import excitation, ma_plant

    assert excite.KINDS == excitation.KINDS
    assert (fit.CRITERIA, fit.DEFAULT_CRITERION) == (search.CRITERIA, search.DEFAULT_CRITERION)
    assert simulate.PLANTS == ma_plant.PLANTS
    assert load.CSV_COLUMNS == logs.CSV_COLUMNS
    assert cli.FORMATS == tables.FORMATS
    assert rga.INTERVALS == intervals.METHODS
    assert (rga.DEFAULT_INTERVAL, rga.DEFAULT_PAD) == (intervals.DEFAULT_METHOD,
                                                       intervals.DEFAULT_PAD)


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
    """SearchResult.top picks by partition; the oracle is a full stable argsort."""
    import numpy as np

    from gtawid.ident.search import smallest

    rng = np.random.default_rng(5)
    for _ in range(50):
        v = rng.integers(0, 30, size=rng.integers(1, 400)).astype(float)   # many ties
        v[rng.random(v.size) < 0.05] = np.nan
        k = int(rng.integers(1, 15))
        assert np.array_equal(smallest(v, k), np.argsort(v, kind="stable")[:k])


@pytest.mark.parametrize("out, forks", [("m.json", False), ("b.h5", True)])
def test_a_small_models_json_fit_starts_no_worker(tmp_path, out, forks):
    """Two workers cost more CPU than the paper's six experiments (1.8 million structures)
    take (gtawid.ident.executor.workers_for); a batch file keeps its pool. Oracle: a
    forked process imports multiprocessing.popen_fork."""
    store, _, _ = simulated_case(tmp_path)
    code = ("from gtawid.cli import main\n"
            f"try:\n    main(['fit', {str(store)!r}, '--out', {out!r}, '--max-delay', '4', "
            "'--max-order', '3', '--jobs', '2'], prog_name='gtawid')\n"
            "except SystemExit as e:\n    assert not e.code, e.code\n"
            "import sys\nprint('multiprocessing.popen_fork' in sys.modules)")
    p = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                       text=True, env={**os.environ, "PYTHONPATH": str(ROOT)}, check=True)
    assert p.stdout.strip().splitlines()[-1] == str(forks)


def modules_after(args: list[str], names: tuple[str, ...], cwd: Path) -> list[str]:
    """Which of ``names`` are in ``sys.modules`` after ``gtawid ARGS`` ran (exit 0) afresh."""
    probe = ("import contextlib, io, json, sys\nfrom gtawid.cli import main\n"
             "with contextlib.redirect_stdout(io.StringIO()):\n"
             f"    try:\n        main({args!r}, prog_name='gtawid')\n"
             "    except SystemExit as e:\n        assert not e.code, e.code\n"
             f"print(json.dumps([m for m in {list(names)!r} if m in sys.modules]))")
    p = subprocess.run([sys.executable, "-c", probe], cwd=cwd, capture_output=True,
                       text=True, env={**os.environ, "PYTHONPATH": str(ROOT)}, check=True)
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_excite_with_its_cross_correlations_imports_neither_scipy_nor_pandas(tmp_path):
    """`make reproduce`'s excite: the --xcorr table is numpy's correlate (scipy.signal's
    import, about 2 s of CPU, is left to the commands that filter), written from rows."""
    args = ["excite", "--seed", "0", "--csv", "e.csv", "--xcorr", "x.csv"]
    assert modules_after(args, ("numpy", "scipy", "pandas"), tmp_path) == ["numpy"]
    assert (tmp_path / "x.csv").is_file()


@pytest.mark.parametrize("command", [["rga", "--bootstrap", "20"], ["analyze"]])
def test_rga_and_analyze_import_no_scipy_stats(tmp_path, command):
    """Their delta-method intervals take the normal quantile from scipy.special (which
    is what scipy.stats.norm.ppf calls), not the whole of scipy.stats."""
    store, models, _ = simulated_case(tmp_path)
    args = [command[0], str(models), str(store), *command[1:], "--out", "o.md"]
    used = modules_after(args, ("scipy.special", "scipy.stats", "scipy.optimize"), tmp_path)
    assert (tmp_path / "o.md").is_file()
    assert used == ["scipy.special"]
