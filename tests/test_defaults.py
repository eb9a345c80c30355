"""One definition per setting: the CLI's option defaults are the library's, and no
forgetting factor or window default is written outside :mod:`gtawid.defaults`.

Oracles: the ``click`` options' own ``default`` against the library's dataclass fields, and
an AST scan of every module's parameter and field defaults.
"""

from __future__ import annotations

import ast
import dataclasses
import re
from pathlib import Path

import pytest

from gtawid import defaults
from gtawid.cli import main

PACKAGE = Path(__file__).resolve().parents[1] / "gtawid"


def _option_defaults(command: str) -> dict[str, object]:
    return {p.name: p.default for p in main.get_command(None, command).params}


def _field_defaults(cls) -> dict[str, object]:
    return {f.name: f.default for f in dataclasses.fields(cls)
            if f.default is not dataclasses.MISSING}


@pytest.mark.parametrize("command, settings, names", [
    ("control", "gtawid.control.controllers:Settings",
     ("control_horizon", "constraint", "loop_cost", "iterations", "estimator", "forgetting",
      "t_filter")),
    ("online", "gtawid.online.realtime:OnlineSettings",
     ("estimator", "horizon", "p0", "p_max", "prior")),
    ("fit", "gtawid.ident.identify:Settings", ("offsets", "top", "jobs", "alpha", "criterion")),
    ("recovery", "gtawid.ident.search:Grid", ("max_delay", "max_order")),
])
def test_the_cli_defaults_are_the_librarys(command, settings, names):
    module, _, name = settings.partition(":")
    cls = getattr(__import__(module, fromlist=[name]), name)
    cli, lib = _option_defaults(command), _field_defaults(cls)
    assert {n: cli[n] for n in names} == {n: lib[n] for n in names}


@pytest.mark.parametrize("command, function, names", [
    ("rga", "run_rga", {"level": "level"}),
    ("batch-report", "batch_report", {"fence": "fence", "alpha": "alpha"}),
    ("control", "control", {"seeds": "seeds"}),
    ("physics", "physics_study", {"seeds": "seeds", "jobs": "jobs"}),
])
def test_the_cli_defaults_are_the_workflows(command, function, names):
    import inspect

    from gtawid import workflows

    params = inspect.signature(getattr(workflows, function)).parameters
    cli = _option_defaults(command)
    assert {o: cli[o] for o in names} == {o: params[n].default for o, n in names.items()}


def test_the_online_gate_default_is_the_gates():
    from gtawid.online.gate import InnovationGate
    from gtawid.online.realtime import OnlineSettings

    assert float(_option_defaults("online")["gate"]) == OnlineSettings().gate
    assert InnovationGate().k_sigma == OnlineSettings().gate == 5.0


def test_the_three_forgetting_factors():
    """Each is written once and each reader takes its own: an estimator alone, the
    on-line identification per method, the controllers."""
    from gtawid.control.controllers import Settings
    from gtawid.online.estimators import RLS, DirectionalRLS, make_estimator
    from gtawid.online.realtime import OnlineSettings

    assert RLS([0.0], 1.0).forgetting == make_estimator("rls", [0.0], 1.0).forgetting == 1.0
    assert (DirectionalRLS([0.0], 1.0).forgetting
            == make_estimator("directional", [0.0], 1.0).forgetting == 0.98)
    assert {m: OnlineSettings().forgetting_for(m) for m in ("rls", "directional", "full")} \
        == {"rls": 0.98, "directional": 0.98, "full": 1.0} == defaults.ONLINE_FORGETTING
    assert Settings().forgetting == 0.95 == defaults.CONTROL_FORGETTING


def _literal_defaults(path: Path, names: set[str]) -> list[str]:
    """``name = <number>`` parameter and field defaults of ``names`` in a module.

    A module that never spells one of the names as a word has none of them as a parameter
    or field, and is not parsed (82 of the package's 109 modules, 0.8 s of CPU)."""
    found = []
    text = path.read_text()
    if not re.search(r"\b(?:" + "|".join(map(re.escape, sorted(names))) + r")\b", text):
        return found
    for node in ast.walk(ast.parse(text)):
        pairs = []
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            a = node.args
            pos = a.posonlyargs + a.args
            pairs += list(zip(pos[len(pos) - len(a.defaults):], a.defaults))
            pairs += [(k, d) for k, d in zip(a.kwonlyargs, a.kw_defaults) if d is not None]
            pairs = [(arg.arg, d) for arg, d in pairs]
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) \
                and node.value is not None:
            pairs = [(node.target.id, node.value)]
        found += [f"{path.name}:{d.lineno} {n}" for n, d in pairs
                  if n in names and isinstance(d, ast.Constant)
                  and isinstance(d.value, (int, float)) and not isinstance(d.value, bool)]
    return found


MODULES = [p for p in sorted(PACKAGE.rglob("*.py")) if p.name != "defaults.py"]
ROOMS = sorted({p.parent.relative_to(PACKAGE).as_posix() for p in MODULES})


@pytest.mark.parametrize("room", ROOMS)
def test_no_forgetting_or_window_default_outside_the_defaults(room):
    """Every module of the room (``.`` the package's own), each default found named (one
    test per room: the 109 modules were a test each, most of them a regular expression
    that finds no name, and pytest's own cost per test was the most of it)."""
    found = [hit for p in MODULES if p.parent.relative_to(PACKAGE).as_posix() == room
             for hit in _literal_defaults(p, {"forgetting", "window", "mu"})]
    assert not found, found


def test_the_scan_sees_a_literal_default(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("def f(x, forgetting=0.9, *, window: int = 40):\n    pass\n"
                 "class S:\n    forgetting: float = 0.95\n")
    assert len(_literal_defaults(f, {"forgetting", "window"})) == 3


# --- a literal default equal to a defaults.py value of the same parameter ----------------

PARAMETERS: dict[str, tuple[str, ...]] = {
    "level": ("GAIN_LEVEL",), "offsets": ("FIT_OFFSETS",),
    "alpha": ("FTEST_ALPHA", "BATCH_ALPHA"), "jobs": ("FIT_JOBS", "STUDY_JOBS"),
    "initial_state": ("INITIAL_STATE",), "controller": ("CONTROLLER",), "plant": ("PLANT", "SIMULATE_PLANT"),
    "estimator": ("FIT_ESTIMATOR", "ONLINE_ESTIMATOR", "CONTROL_ESTIMATOR"),
    "executor": ("EXECUTOR",), "tolerance": ("LOAD_TOLERANCE",),
    "min_samples": ("LOAD_MIN_SAMPLES",), "bootstrap": ("BOOTSTRAP", "INTERVAL_BOOTSTRAP"),
    "seeds": ("RECOVERY_SEEDS", "CONTROL_SEEDS", "ONLINE_SEEDS", "PHYSICS_SEEDS"),
    "method": ("INTERVAL_METHOD",), "interval": ("INTERVAL_METHOD",),
    "max_delay": ("MAX_DELAY",), "max_order": ("MAX_ORDER",), "criterion": ("FIT_CRITERION",),
    "top": ("FIT_TOP",), "max_na": ("ARX_MAX_NA",), "taps": ("FIR_TAPS",),
    "fence": ("BATCH_FENCE",), "horizon": ("ONLINE_HORIZON", "CONTROL_HORIZON"),
    "control_horizon": ("CONTROL_HORIZON",), "p0": ("ONLINE_P0",), "gate": ("GATE_SIGMAS",),
    "k_sigma": ("GATE_SIGMAS",), "p_max": ("ONLINE_P_MAX",), "prior": ("ONLINE_PRIOR",),
    "iterations": ("CONTROL_ITERATIONS",), "t_filter": ("CONTROL_T_FILTER",),
    "constraint": ("CONTROL_CONSTRAINT",), "loop_cost": ("CONTROL_LOOP_COST",),
    "forgetting": ("RLS_FORGETTING", "DIRECTIONAL_FORGETTING", "CONTROL_FORGETTING",
                   "BB_FORGETTING"),
    "window": ("ONLINE_WINDOW", "CONTROL_WINDOW"), "pad": ("INTERVAL_PAD",),
    "model_rule": ("MODEL_RULE",), "objective": ("CONTROL_OBJECTIVE",),
}
"""Which defaults of :mod:`gtawid.defaults` each parameter name may take: a literal default
of a parameter of that name (a signature's, a dataclass field's, a click option's
``default=``, a module's ``DEFAULT_NAME = ...``) that equals one of them is that default
written a second time."""

CHOICES = ("CRITERIA", "MODEL_CLASSES", "KERNELS", "FIT_ESTIMATORS", "CONTROLLERS", "PLANTS",
           "EXECUTORS", "EXCITATION_KINDS", "ESTIMATOR_KINDS", "ONLINE_ESTIMATORS",
           "RENDER_FORMATS", "INTERVAL_METHODS", "GRID_MODES", "OFFSET_MODES",
           "INITIAL_STATES", "FILLS", "ONLINE_PRIORS", "CONSTRAINT_MODES", "LOOP_COSTS",
           "OBJECTIVES")
"""The choice lists of :mod:`gtawid.defaults` (no parameter takes one as its default)."""

LITERALS_ALLOWED = {
    # the alpha of a confidence interval (1 - level, statsmodels' conf_int), not the
    # F-test's significance level
    ("ident/fit.py", "alpha"), ("control/penetration.py", "alpha"),
}
"""``(module, parameter)`` whose literal default equals a defaults.py value by chance:
another quantity of the same name."""


def _default_pairs(tree: ast.Module) -> list[tuple[str, ast.expr]]:
    """``(parameter name, default)`` of every signature, dataclass field, click option and
    module-level ``DEFAULT_NAME = ...`` of a syntax tree."""
    pairs: list[tuple[str, ast.expr]] = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            a = node.args
            pos = a.posonlyargs + a.args
            pairs += [(arg.arg, d) for arg, d in zip(pos[len(pos) - len(a.defaults):],
                                                    a.defaults)]
            pairs += [(k.arg, d) for k, d in zip(a.kwonlyargs, a.kw_defaults) if d is not None]
        elif isinstance(node, ast.ClassDef):
            pairs += [(s.target.id, s.value) for s in node.body
                      if isinstance(s, ast.AnnAssign) and isinstance(s.target, ast.Name)
                      and s.value is not None]
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
              and node.func.attr in ("option", "argument")):
            names = [a.value for a in node.args if isinstance(a, ast.Constant)
                     and isinstance(a.value, str)]
            plain = [n for n in names if not n.startswith("-")]
            longs = [n for n in names if n.startswith("--")]
            name = plain[0] if plain else longs[0][2:] if longs else None
            default = next((k.value for k in node.keywords if k.arg == "default"), None)
            if name and default is not None:
                pairs.append((name.replace("-", "_").split("/")[0], default))
    for node in tree.body:
        if isinstance(node, ast.Assign):
            for target in node.targets:
                names = (target.elts if isinstance(target, ast.Tuple) else [target])
                values = (node.value.elts if isinstance(node.value, ast.Tuple)
                          and isinstance(target, ast.Tuple) else [node.value])
                pairs += [(t.id[len("DEFAULT_"):].lower(), v) for t, v in zip(names, values)
                          if isinstance(t, ast.Name) and t.id.startswith("DEFAULT_")]
    return pairs


def _repeated_defaults(path: Path, source: str | None = None) -> list[str]:
    """``module:line name = value (NAME)`` of every literal default in a module that
    equals a :data:`PARAMETERS` value of :mod:`gtawid.defaults` for its name."""
    tree = ast.parse(path.read_text() if source is None else source)
    rel = path.relative_to(PACKAGE).as_posix()
    found = []
    for name, d in _default_pairs(tree):
        if name not in PARAMETERS or (rel, name) in LITERALS_ALLOWED:
            continue
        if not (isinstance(d, ast.Constant) and isinstance(d.value, (int, float, str))
                and not isinstance(d.value, bool)):
            continue
        same = [c for c in PARAMETERS[name]
                if (lambda v: type(v) is not bool and v == d.value
                    and isinstance(v, str) == isinstance(d.value, str))(
                        getattr(defaults, c))]
        if same:
            found.append(f"{rel}:{d.lineno} {name} = {d.value!r} ({', '.join(same)})")
    return found


@pytest.mark.parametrize("room", ROOMS)
def test_no_default_written_beside_the_defaults(room):
    """A parameter, field, click option or ``DEFAULT_`` constant whose literal default is
    a value of :mod:`gtawid.defaults` for its name reads it from there instead."""
    found = [hit for p in MODULES if p.parent.relative_to(PACKAGE).as_posix() == room
             for hit in _repeated_defaults(p)]
    assert not found, found


def test_every_default_is_named_for_the_scan():
    """Every setting of defaults.py is some parameter's (a new one is scanned too), and
    every name the scan reads exists."""
    settings = {n for n in vars(defaults) if n.isupper()} - set(CHOICES)
    named = {c for cs in PARAMETERS.values() for c in cs}
    assert named <= settings, named - settings
    assert settings - named <= {"ONLINE_FORGETTING"}, settings - named   # a dict per method
    assert all(isinstance(getattr(defaults, c), tuple) for c in CHOICES)


def test_every_allowed_literal_is_still_there():
    seen = set()
    for rel, name in LITERALS_ALLOWED:
        tree = ast.parse((PACKAGE / rel).read_text())
        if any(n == name and isinstance(d, ast.Constant) for n, d in _default_pairs(tree)):
            seen.add((rel, name))
    assert seen == LITERALS_ALLOWED, LITERALS_ALLOWED - seen


def test_the_default_scan_sees_each_form():
    src = ("import click\n"
           "DEFAULT_METHOD = 'average-aicc'\n"
           "A, DEFAULT_PAD, DEFAULT_INTERVAL = 1, 3, 'average-aicc'\n"
           "def f(x, level=0.95, *, offsets: str = 'joint', jobs=3, alpha=defaults.FTEST_ALPHA):\n"
           "    pass\n"
           "class S:\n    initial_state: str = 'estimate'\n    top: int = 10\n"
           "@click.option('--plant', default='individual:3')\n"
           "@click.option('-j', '--jobs', default=2)\n"
           "@click.option('--max-delay', 'max_delay', default=25)\n"
           "@click.option('--seeds', default=True)\n"
           "def cmd(): pass\n")
    found = _repeated_defaults(PACKAGE / "fake.py", src)
    assert [f.split(" ", 1)[1].split(" (")[0] for f in found] == [
        "level = 0.95", "offsets = 'joint'", "initial_state = 'estimate'", "top = 10",
        "plant = 'individual:3'", "jobs = 2", "max_delay = 25",
        "method = 'average-aicc'", "pad = 3", "interval = 'average-aicc'"], found
