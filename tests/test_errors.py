"""Tests of gtawid.errors: every error class the package raises for a user's mistake is a
:class:`~gtawid.errors.GtawidError`, the class the command line turns into one line
``Error: <message>`` and exit code 2 (gtawid/cli/__init__.py, ``library_errors``).

Oracle: for each class, a command run on bad input of the kind that class's docstring
names (a malformed models file, a file that is no HDF5 store, a grid of negative delay,
a negative seed of the plant, a forgetting factor above 1, an unknown model, an unknown
scenario), its class read from the ``-vv`` log; the one line and exit code 2 from the
same command without ``-vv``; and the list of error classes of the module, so that a new
class without such a case fails here.
"""

from __future__ import annotations

import inspect
from pathlib import Path

import pytest
from helpers import assert_user_error, run, user_error

from gtawid import errors

ROOT = Path(__file__).resolve().parents[1]
STORE, MODELS = ROOT / "results" / "store.h5", ROOT / "results" / "models.json"

# class -> a command on bad input ({tmp} a fresh folder); none of them writes a file
BAD_INPUT = {
    "GtawidError": ("excite", "--period", "-0.5", "--out", "{tmp}/x.h5"),
    "DataFileError": ("rga", "{tmp}/empty.json"),
    "StoreError": ("info", "{tmp}/text.h5"),
    "SearchError": ("fit", STORE, "-o", "{tmp}/m.json", "--max-delay", "-1"),
    "PlantError": ("simulate", "--seed", "-1", "-o", "{tmp}/s.h5"),
    "OnlineError": ("online", STORE, "--models", MODELS, "-o", "{tmp}/o.h5",
                    "--forgetting", "2"),
    "AnalysisError": ("rga", MODELS, "--model", "nosuch"),
    "ControlError": ("control", "--scenario", "nosuch"),
}


def test_every_error_class_of_the_module_has_a_case():
    classes = {name for name, c in inspect.getmembers(errors, inspect.isclass)
               if issubclass(c, Exception) and c.__module__ == errors.__name__}
    assert classes == set(BAD_INPUT) | {"GtawidWarning"}
    assert issubclass(errors.GtawidWarning, UserWarning)        # a warning line, not an error
    assert not issubclass(errors.GtawidWarning, errors.GtawidError)


@pytest.mark.parametrize("cls", list(BAD_INPUT))
def test_each_user_error_is_a_gtawid_error_one_line_and_exit_2(tmp_path, cls):
    (tmp_path / "empty.json").write_text("{}")
    (tmp_path / "text.h5").write_text("not a store")
    argv = [str(a).format(tmp=tmp_path) for a in BAD_INPUT[cls]]
    code, raised, line = user_error(*argv)
    assert (code, raised) == (2, cls), line
    assert issubclass(getattr(errors, raised), errors.GtawidError)
    assert_user_error(run(*argv), line.removeprefix("Error: "))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty.json", "text.h5"]
