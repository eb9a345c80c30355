"""Helpers shared by several test modules (imported as ``from helpers import ...``).

- :func:`run`, :func:`assert_user_error` and :func:`user_error`: invoke the ``gtawid`` CLI
  through :class:`click.testing.CliRunner` and check the one-line user error (exit code
  2), its key facts and, through ``-vv``, the class of the library error.
- :func:`simulated_case`: a store of simulated welds from a known 2x2 plant (:data:`TRUTH`)
  and a ``models.json`` fitted on it with :func:`gtawid.ident.fit.fit_output` on the true
  structure (used by the RGA, analysis and CLI tests).
- :func:`paper_model_set`: the paper's own Table 2 individual models and Eq. 8 general
  model as a :class:`gtawid.core.model.ModelSet` (used by the report tests).

Every random draw comes from ``np.random.default_rng(seed)``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from click.testing import CliRunner

from gtawid import INPUTS, OUTPUTS
from gtawid.cli import main
from gtawid.ident.fit import fit_output
from gtawid.core.model import Channel, MAModel, ModelSet, OutputModel
from gtawid.io.paper import Paper
from gtawid.io.store import Experiment, write_experiments


def run(*args: str):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def user_error(*args: str) -> tuple[int, str | None, str]:
    """Run ``gtawid -vv ARGS``: the exit code, the class of the user error (logged at
    DEBUG as ``user error <Class>``; None for a usage error) and the ``Error:`` line."""
    r = CliRunner().invoke(main, ["-vv", *map(str, args)], catch_exceptions=False)
    assert "Traceback" not in r.stdout
    lines = r.stderr.strip().splitlines()
    cls = next((ln.split("user error ", 1)[1] for ln in lines
                if ln.startswith("DEBUG gtawid: user error ")), None)
    return r.exit_code, cls, lines[-1] if lines else ""


def one_input_process(path: Path, *, inputs=("power", "P", "W"), outputs=("gap", "g", "mm"),
                      operating_point: float = 500.0,
                      permitted_range: tuple[float, float] = (400.0, 600.0),
                      period: float = 1.0, dead_time: float = 2.0, extra: str = "") -> Path:
    """Write a 1-input 1-output process file (``gtawid.process/1``) and return its path;
    ``inputs``/``outputs`` are (name, symbol, unit), ``extra`` TOML appended."""
    (i, i_sym, i_unit), (o, o_sym, o_unit) = inputs, outputs
    lo, hi = permitted_range
    path.write_text(f"""format = "gtawid.process/1"
[process]
name = "one"
period = {period!r}
dead_time = {dead_time!r}
[[process.inputs]]
name = "{i}"
symbol = "{i_sym}"
unit = "{i_unit}"
description = "the input"
[[process.outputs]]
name = "{o}"
symbol = "{o_sym}"
unit = "{o_unit}"
description = "the output"
[process.operating_point]
{i} = {operating_point!r}
[process.permitted_range]
{i} = [{lo!r}, {hi!r}]
{extra}""")
    return path


def assert_user_error(result, *fragments: str) -> None:
    """Exit 2, one line on stderr naming the problem, no traceback."""
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: "), result.stderr
    assert "Traceback" not in result.output
    for f in fragments:
        assert f in lines[0], lines[0]


OP = {"current": 120.0, "arc_length": 3.0}

# The simulated plant: {output: {input: (delay, coefficients)}}, intercepts, noise sigma.
# Phi = [[0.12, -0.3], [0.3, 4.0]]: lambda11 = 0.48 / 0.57 = 0.842, a clear pairing.
TRUTH = {"depression": {"current": (3, (0.04, 0.06, 0.02)), "arc_length": (4, (-0.3,))},
         "width": {"current": (2, (0.2, 0.1)), "arc_length": (3, (4.0,))}}
B0 = {"depression": 9.0, "width": 140.0}
NOISE = {"depression": 0.3, "width": 2.0}


def true_model() -> MAModel:
    return MAModel({o: OutputModel({u: Channel(d, len(c), c) for u, (d, c) in ch.items()},
                                   intercept=B0[o]) for o, ch in TRUTH.items()})


def truth_outputs(u: np.ndarray) -> np.ndarray:
    """Noise-free outputs of :data:`TRUTH` for input deviations ``u`` (2, n), written out as
    ``y(k) = b0 + sum_c sum_j c_j u_c(k - d_c - j)`` (not through the library's predict)."""
    n = u.shape[1]
    y = np.empty((len(OUTPUTS), n))
    for i, o in enumerate(OUTPUTS):
        for k in range(n):
            y[i, k] = B0[o] + sum(c * u[INPUTS.index(inp), k - d - j]
                                  for inp, (d, coefs) in TRUTH[o].items()
                                  for j, c in enumerate(coefs, 1) if k - d - j >= 0)
    return y


def simulate(name: str, n: int, rng: np.random.Generator, noise: float = 1.0,
             unmeasured: int = 6) -> Experiment:
    """One weld: random steps held 3 samples inside the permitted range, noisy outputs."""
    hold = 3
    cur = np.repeat(rng.choice([-15.0, -5.0, 5.0, 15.0], n // hold + 1), hold)[:n]
    arc = np.repeat(rng.choice([-2.0, -0.7, 0.7, 2.0], n // hold + 1), hold)[:n]
    u = np.vstack([cur, arc])
    y = truth_outputs(u)
    y += noise * np.array([[NOISE[o]] for o in OUTPUTS]) * rng.normal(size=y.shape)
    measured = np.ones(y.shape, dtype=bool)
    measured[:, :unmeasured] = False
    y[~measured] = np.nan
    op = np.array([[OP[i]] for i in INPUTS])
    return Experiment(name, 0.5, u + op, y, measured, np.arange(n) * 0.5,
                      operating_point=OP)


def fit_models(experiments: list[Experiment]) -> dict:
    """models.json content: one model per experiment and the pooled ``general``."""
    structure = {o: {u: (d, len(c)) for u, (d, c) in ch.items()} for o, ch in TRUTH.items()}
    groups = {e.name: [e] for e in experiments}
    groups["general"] = experiments
    return {"format": "gtawid.models/1", "operating_point": OP,
            "models": {name: {"experiments": [e.name for e in exps],
                              "outputs": {o: fit_output(exps, o, structure[o]).to_dict()
                                          for o in OUTPUTS}}
                       for name, exps in groups.items()}}


def simulated_case(tmp_path: Path, names=("1", "2"), n: int = 150, seed: int = 0,
                   noise: float = 1.0) -> tuple[Path, Path, list[Experiment]]:
    """Write ``store.h5`` and ``models.json`` into ``tmp_path``; return their paths."""
    rng = np.random.default_rng(seed)
    exps = [simulate(nm, n, rng, noise) for nm in names]
    store = write_experiments(tmp_path / "store.h5", exps)
    models = tmp_path / "models.json"
    models.write_text(json.dumps(fit_models(exps)))
    return store, models, exps


def paper_model_set(paper: Paper) -> ModelSet:
    """Table 2's individual models (corrected, named "1".."6") plus Eq. 8 as "general"."""
    return ModelSet(models={**paper.individual, "general": paper.general},
                    operating_point=dict(paper.operating_point))
