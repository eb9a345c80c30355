"""Helpers shared by several test modules (imported as ``from helpers import ...``).

- :func:`run`, :func:`assert_user_error` and :func:`user_error`: invoke the ``gtawid`` CLI
  through :class:`click.testing.CliRunner` and check the one-line user error (exit code
  2), its key facts and, through ``-vv``, the class of the library error.
- :func:`one_input_process` and :func:`write_file`: a 1-input process file and any
  text written to a file (the process tests).
- :func:`write_csv`: a valid CSV log of the paper's channels (the ``logs`` fixture of
  ``conftest.py``: the load, export and info tests).
- :func:`simulated_case`: a store of simulated welds from a known 2x2 plant (:data:`TRUTH`)
  and a ``models.json`` fitted on it with :func:`gtawid.ident.fit.fit_output` on the true
  structure (used by the RGA, analysis and CLI tests).
- :func:`one_output`: a model of one output (``depression``) from its channels (the
  dynamics and ARX tests).
- :func:`bb_data`, :func:`penetration_runs`, :func:`small_penetration_study`: the
  back-width model's data, a penetration study's runs drawn by hand, and a small study
  through tune and evaluate with each run's metrics drawn (the penetration tests).
- :func:`constructed_control_table`: a ControlTable of constructed runs (the control
  study's and its report's tests).
- :data:`INTERVALS_GRID`, :func:`intervals_simulate`, :func:`intervals_lagged`,
  :func:`intervals_columns`, :func:`assert_each_ols`: one output of known summed gains
  (``y = 2 + sum_j b_j u1(k-j) + sum_j c_j u2(k-j) + e``), its lagged data, its lag
  columns built by hand and the statsmodels OLS of each structure (the tests of the
  intervals and of the model average).
- :func:`captured_figures`, :func:`has_line` and :func:`png_size`: the matplotlib figures
  a module saves (captured as they are saved), whether a panel draws a series, and a
  PNG's width and height (the figures' tests).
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
from gtawid.core.regressors import stack
from gtawid.ident.search import Grid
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


def one_input_process(path: Path, **kw) -> Path:
    """Write :func:`one_input_process_text` (its keywords) to ``path`` and return it."""
    path.write_text(one_input_process_text(**kw))
    return path


def one_input_process_text(*, inputs=("power", "P", "W"), outputs=("gap", "g", "mm"),
                           operating_point: float = 500.0,
                           permitted_range: tuple[float, float] = (400.0, 600.0),
                           period: float = 1.0, dead_time: float = 2.0,
                           extra: str = "") -> str:
    """A 1-input 1-output process file (``gtawid.process/1``); ``inputs``/``outputs``
    are (name, symbol, unit), ``extra`` TOML appended."""
    (i, i_sym, i_unit), (o, o_sym, o_unit) = inputs, outputs
    lo, hi = permitted_range
    return (f"""format = "gtawid.process/1"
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


def write_file(folder: Path, text: str, name: str = "p.toml") -> Path:
    """Write ``text`` to ``folder / name`` (a process file, by default) and return the path."""
    p = folder / name
    p.write_text(text)
    return p


def one_input_welds(process_path: Path, names=("a", "b")) -> list[Experiment]:
    """Welds of :func:`one_input_process` with input ``u`` (V, about 2 V, permitted 0-5)
    and output ``y`` (mm): ``y = 5 + seed + 0.8 u'(k-2) + 0.4 u'(k-3)`` plus noise (delay
    1, order 2), 200 samples, measured after the process's dead time; weld i has seed i+1."""
    from gtawid.io.process import read_process

    p = read_process(one_input_process(
        process_path, inputs=("u", "u", "V"), outputs=("y", "y", "mm"),
        operating_point=2.0, permitted_range=(0.0, 5.0)))
    welds = []
    for seed, name in enumerate(names, start=1):
        rng = np.random.default_rng(seed)
        dev = np.repeat(rng.choice([-2.0, 2.0], 50), 4)           # V about 2 V
        y = 5.0 + seed + 0.05 * rng.standard_normal(200)
        y[2:] += 0.8 * dev[:-2]                                    # delay 1, order 2
        y[3:] += 0.4 * dev[:-3]
        t = np.arange(200) * p.period
        m = (t >= p.dead_time)[None, :]
        welds.append(Experiment(name, p.period, (2.0 + dev)[None], np.where(m, y, np.nan),
                                m, t, input_names=("u",), output_names=("y",),
                                operating_point={"u": 2.0}, process=p))
    return welds


def write_csv(path: Path, n: int = 24, seed: int = 0,
              header: str = "t,current,arc_length,depression,width") -> Path:
    """A valid log: 0.5 s sampling, outputs missing in the first 4 samples."""
    rng = np.random.default_rng(seed)
    rows = [f"{k * 0.5},{120 + rng.integers(-10, 11)},{3 + rng.random():.3f},"
            f"{'' if k < 4 else 8 + rng.random()},{'' if k < 4 else 140 + rng.random()}"
            for k in range(n)]
    path.write_text(header + "\n" + "\n".join(rows) + "\n")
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


def one_output(**channels: Channel) -> MAModel:
    """A model of the one output ``depression`` with the given channels."""
    return MAModel({"depression": OutputModel(channels)})


def truth_outputs(u: np.ndarray) -> np.ndarray:
    """Noise-free outputs of :data:`TRUTH` for input deviations ``u`` (2, n), written out as
    ``y(k) = b0 + sum_c sum_j c_j u_c(k - d_c - j)`` (not through the library's predict)."""
    n = u.shape[1]
    y = np.empty((len(OUTPUTS), n))
    for i, o in enumerate(OUTPUTS):
        # the terms added one lag at a time, each as a shifted slice, in the order a loop
        # over the samples would add them (the same sums to the bit; that loop cost ~11 ms
        # a weld)
        total = np.zeros(n)
        for inp, (d, coefs) in TRUTH[o].items():
            for j, c in enumerate(coefs, 1):
                if d + j < n:
                    total[d + j:] += c * u[INPUTS.index(inp), :n - d - j]
        y[i] = B0[o] + total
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


def count_h5_opens(monkeypatch) -> list[str]:
    """The paths h5py's File opens from now on, in order (h5py's own File, counted)."""
    import h5py

    opened: list[str] = []

    class Counted(h5py.File):
        def __init__(self, name, *args, **kwargs):
            opened.append(str(name))
            super().__init__(name, *args, **kwargs)

    monkeypatch.setattr(h5py, "File", Counted)
    return opened


# y(k) = 2 + sum_j b_j u1(k-j) + sum_j c_j u2(k-j) + e: current lags 3..6, arc lag 2
INTERVALS_GRID = Grid(6, 5)                      # lags 1..11
INTERVALS_N = 260
INTERVALS_B = {3: 0.05, 4: 0.4, 5: 0.3, 6: 0.02}
INTERVALS_C = {2: -0.8}


def intervals_simulate(seed: int = 0, sigma: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    N, B, C = INTERVALS_N, INTERVALS_B, INTERVALS_C
    rng = np.random.default_rng(seed)
    u = np.sign(rng.normal(size=(2, N)))
    y = np.full(N, 2.0) + sigma * rng.normal(size=N)
    for j, b in B.items():
        y[j:] += b * u[0, :-j]
    for j, c in C.items():
        y[j:] += c * u[1, :-j]
    return u, y


def intervals_lagged(u: np.ndarray, y: np.ndarray, grid: Grid = INTERVALS_GRID):
    N = INTERVALS_N
    exp = Experiment("a", 0.5, u, np.vstack([y, y]), np.ones((2, N), bool),
                     np.arange(N) * 0.5, operating_point={"current": 0.0, "arc_length": 0.0})
    return stack([exp], "depression", grid.max_lag)


def intervals_columns(u: np.ndarray, lags: dict[int, range], start: int) -> np.ndarray:
    """Hand-built lag columns u_c(k - j), rows k = start .. N-1."""
    N = INTERVALS_N
    return np.column_stack([u[c, start - j:N - j] for c, js in lags.items() for j in js])


def assert_each_ols(u, y, structures, gains, covs) -> None:
    """Each structure's gains and their covariance equal its own statsmodels OLS."""
    import statsmodels.api as sm

    columns, GRID = intervals_columns, INTERVALS_GRID
    for (d1, m1, d2, m2), g, c in zip(structures, gains, covs):
        x = columns(u, {0: range(d1 + 1, d1 + m1 + 1), 1: range(d2 + 1, d2 + m2 + 1)},
                    GRID.max_lag)
        ols = sm.OLS(y[GRID.max_lag:], sm.add_constant(x)).fit()
        a = np.zeros((2, m1 + m2 + 1))
        a[0, 1:1 + m1], a[1, 1 + m1:] = 1, 1
        np.testing.assert_allclose(g, a @ ols.params, rtol=1e-9)
        np.testing.assert_allclose(c, a @ ols.cov_params() @ a.T, rtol=1e-8, atol=1e-14)


def captured_figures(monkeypatch, module, save: str) -> list:
    """The figures handed to ``module.<save>(fig, path, force)``, appended as they are
    saved (the function still saves them)."""
    figures = []
    original = getattr(module, save)

    def keep(fig, path, force):
        figures.append(fig)
        return original(fig, path, force)

    monkeypatch.setattr(module, save, keep)
    return figures


def has_line(ax, x, y) -> bool:
    """Whether the matplotlib axes ``ax`` draws a line of exactly these x and y (NaN where
    y has NaN)."""
    return any(np.array_equal(np.asarray(ln.get_xdata(), float), np.asarray(x, float)) and
               np.array_equal(np.asarray(ln.get_ydata(), float), np.asarray(y, float),
                              equal_nan=True)
               for ln in ax.lines)


def png_size(path: Path) -> tuple[int, int]:
    """Width and height (pixels) of a PNG, read from its IHDR chunk."""
    import struct

    head = Path(path).read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n", head[:8]
    return struct.unpack(">II", head[16:24])


def paper_model_set(paper: Paper) -> ModelSet:
    """Table 2's individual models (corrected, named "1".."6") plus Eq. 8 as "general"."""
    return ModelSet(models={**paper.individual, "general": paper.general},
                    operating_point=dict(paper.operating_point))


# ------------------------------------------------ committed results, compared by value

VALUE_RTOL = 1e-12
"""Relative tolerance of a comparison with a committed result (README, "Reproducible"):
floating point differs between CPUs in the last bits (vectorised kernels, BLAS), so a
fresh run on another machine equals ``results/`` to this tolerance, not byte for byte."""

_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?(?:inf|nan)"


def _close(a: float, b: float, rtol: float, atol: float) -> bool:
    if np.isnan(a) or np.isnan(b):
        return bool(np.isnan(a) and np.isnan(b))
    return a == b or abs(a - b) <= atol + rtol * max(abs(a), abs(b))


def _numeric(x) -> bool:
    """A non-empty, rectangular list of lists of numbers (a vector or matrix)."""
    try:
        return bool(x) and np.asarray(x).dtype.kind in "if"
    except ValueError:
        return False


def _same_array(a: np.ndarray, b: np.ndarray, where: str, rtol: float) -> None:
    """Equal shapes; every element within ``rtol`` of the array's largest magnitude (an
    element that is a small difference of large terms, a covariance near zero, carries
    the rounding of those terms), NaN where the other is NaN."""
    assert a.shape == b.shape, f"{where}: shape {a.shape} != {b.shape}"
    assert np.array_equal(np.isnan(a), np.isnan(b)), f"{where}: NaN in other places"
    ok = ~np.isnan(a)
    if ok.any():
        scale = np.max(np.abs(np.where(ok, a, 0.0)))
        err = np.max(np.abs(np.where(ok, a - b, 0.0)))
        assert err <= rtol * scale, f"{where}: differs by {err:.3g} (scale {scale:.3g})"


def _same_json(a, b, where: str, rtol: float, atol: float) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        assert a.keys() == b.keys(), f"{where}: keys {sorted(a)} != {sorted(b)}"
        for k in a:
            _same_json(a[k], b[k], f"{where}.{k}", rtol, atol)
    elif isinstance(a, list) and isinstance(b, list) and _numeric(a) and _numeric(b):
        _same_array(np.asarray(a, dtype=float), np.asarray(b, dtype=float), where, rtol)
    elif isinstance(a, list) and isinstance(b, list):
        assert len(a) == len(b), f"{where}: {len(a)} != {len(b)} items"
        for i, (x, y) in enumerate(zip(a, b)):
            _same_json(x, y, f"{where}[{i}]", rtol, atol)
    elif (isinstance(a, (int, float)) and isinstance(b, (int, float))
          and not isinstance(a, bool) and not isinstance(b, bool)):
        assert _close(float(a), float(b), rtol, atol), f"{where}: {a!r} != {b!r}"
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


def _maybe_json(v):
    if isinstance(v, bytes):
        v = v.decode()
    if isinstance(v, str) and v[:1] in "[{":
        try:
            return json.loads(v)
        except ValueError:
            return v
    return v


def _same_attr(a, b, where: str, rtol: float, atol: float) -> None:
    a, b = _maybe_json(a), _maybe_json(b)
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        assert a.shape == b.shape, f"{where}: shape {a.shape} != {b.shape}"
        if a.dtype.kind == "f" and a.size:
            _same_array(a, b, where, rtol)
        else:
            assert np.array_equal(a, b), where
    elif isinstance(a, (np.generic, float, int)) and not isinstance(a, (bool, np.bool_)):
        assert _close(float(a), float(b), rtol, atol), f"{where}: {a!r} != {b!r}"
    else:
        _same_json(a, b, where, rtol, atol)


DIGESTS = {"sha256"}
"""Attributes that hash bytes (a store's integrity digests): equal values in other last
bits hash differently, so they are checked by reading the file, not compared."""


def _same_h5(a: Path, b: Path, rtol: float, atol: float) -> None:
    import h5py

    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
        def walk(ga, gb, where):
            assert sorted(ga.attrs) == sorted(gb.attrs), f"{where}: attribute names differ"
            for k in set(ga.attrs) - DIGESTS:
                _same_attr(ga.attrs[k], gb.attrs[k], f"{where}@{k}", rtol, atol)
            if isinstance(ga, h5py.Dataset):
                _same_attr(ga[()], gb[()], where, rtol, atol)
                return
            assert sorted(ga) == sorted(gb), f"{where}: members {sorted(ga)} != {sorted(gb)}"
            for k in ga:
                walk(ga[k], gb[k], f"{where}/{k}")
        walk(fa, fb, "")


def _same_text(a: str, b: str, where: str) -> None:
    """Text equal but for numbers, which may differ by one unit in their last printed
    digit (a value printed rounded can flip there when its last bits differ)."""
    import re

    split = re.compile(f"({_NUMBER})")
    pa, pb = split.split(a), split.split(b)
    assert len(pa) == len(pb) and pa[0::2] == pb[0::2], f"{where}: the text differs"
    for x, y in zip(pa[1::2], pb[1::2]):
        if x == y:
            continue
        digits = x.lower().split("e")[0]
        unit = 10.0 ** -(len(digits.split(".")[1]) if "." in digits else 0)
        exp = int(x.lower().split("e")[1]) if "e" in x.lower() else 0
        assert abs(float(x) - float(y)) <= 1.000001 * unit * 10.0 ** exp, \
            f"{where}: {x} != {y}"


def assert_same_values(fresh: Path, committed: Path, *, rtol: float = VALUE_RTOL,
                       atol: float = 1e-300) -> None:
    """Assert that a freshly written result equals a committed one by value.

    ``.h5``: the same groups, datasets and attributes, numbers to ``rtol`` (JSON held in
    attributes compared the same way; the digests of the bytes, in the store's userblock
    and its ``sha256`` attributes, are not compared: each file is opened, so checked,
    by its own); ``.json``: the same document, numbers to ``rtol``; any other
    file is text, equal but for printed numbers, which may differ by one unit in their
    last digit."""
    fresh, committed = Path(fresh), Path(committed)
    if committed.suffix == ".h5":
        _same_h5(fresh, committed, rtol, atol)
    elif committed.suffix == ".json":
        _same_json(json.loads(fresh.read_text()), json.loads(committed.read_text()),
                   committed.name, rtol, atol)
    else:
        _same_text(fresh.read_text(), committed.read_text(), committed.name)


def bb_data(n=120, seed=3):
    """Regressors [1, h, b] and a back-side width bb = -30 + 1.7 h + 0.9 b + N(0, 5) of
    ``n`` samples (the back-width model's tests)."""
    rng = np.random.default_rng(seed)
    h = rng.normal(9, 2, n)
    b = rng.normal(140, 10, n)
    bb = -30 + 1.7 * h + 0.9 * b + rng.normal(0, 5, n)
    return np.column_stack([np.ones(n), h, b]), bb


def penetration_runs():
    """Runs of a penetration study drawn by hand: two scenarios, five replicates, four
    controllers (fixed 0.2 worse on the gap), the shares at a bound."""
    import pandas as pd

    rows = []
    rng = np.random.default_rng(2)
    for s in ("none", "gap"):
        for r in range(5):
            base = rng.normal(1.0, 0.1)
            for c, shift in (("adaptive-decoupling", 0.0), ("fixed", 0.2 if s == "gap" else 0.0),
                             ("full-rls", 0.01), ("open-loop", 0.5)):
                rows.append({"scenario": s, "controller": c, "replicate": r,
                             "bb_rms_mm": base + shift + rng.normal(0, 0.01),
                             "score": base + rng.normal(0, 0.05),
                             "at_bound": 0.2 if s == "gap" and c != "full-rls" else 0.05})
    return pd.DataFrame(rows)


def small_penetration_study(monkeypatch, controllers=("open-loop", "fixed",
                                                    "adaptive-decoupling", "adaptive-mimo",
                                                    "full-rls")):
    """A small study through tune and evaluate (3 replicates, two scenarios and a blended
    plant), each run's metrics drawn from a generator seeded by its cell, controller and
    replicate (no closed loop run): the runs and the PenetrationStudy on them."""
    from dataclasses import replace
    from types import SimpleNamespace

    import gtawid.studies.penetration as P
    from gtawid.studies.penetration import comparisons, load_design, reach

    d = replace(load_design(), seeds=3, scenarios=("none", "gap-ramp"),
                tuning_scenarios=("none",), replicates=1, move_scale=(1.0,),
                offset_memory=(0.9,), alpha=(0.7,), controllers=controllers,
                blend_plants=("blend:1>6@40-60",))
    shift = {c: 0.05 * i for i, c in enumerate(controllers)}

    def fake_run(ctx, c, point, s, r, inner=None, plant=None):
        return SimpleNamespace(t=np.arange(3.0), outputs=np.zeros((3, 3)), close=0,
                               events=(), key=(c, plant or s, r))

    def fake_metrics(ctx, run):
        c, s, r = run.key
        rng = np.random.default_rng([len(c), len(s), r, sum(map(ord, c + s))])
        base = 1.0 + 0.1 * r                       # common noise: the replicate's level
        bb = np.nan if s.startswith("blend") else base + shift[c] * (s == "gap-ramp") \
            + rng.normal(0, 0.02)
        return {"bb_rms_mm": bb, "score": base + rng.normal(0, 0.03),
                "at_bound": 0.3 if c == "fixed" and s == "gap-ramp" else 0.02}

    monkeypatch.setattr(P, "run_one", fake_run)
    monkeypatch.setattr(P, "_metrics", fake_metrics)
    ctx = P._Context(None, None, d, None, None, None)
    chosen, tuning = P.tune(ctx, 1)
    runs = P.evaluate(ctx, chosen, 1)
    study = P.PenetrationStudy(d, None, np.zeros(2), 120.0, True, chosen, tuning, runs,
                               comparisons(runs), reach(runs, d.reach))
    return runs, study


def constructed_control_table(cells):
    """A ControlTable of constructed runs on plant p: per (scenario, {controller: share at
    a bound}) three replicates, a's score 1 + r, b's 2 + r."""
    import pandas as pd

    from gtawid.control.controllers import Settings
    from gtawid.control.study import ControlTable
    from gtawid.io.process import paper_process

    rows = []
    for cell, share in cells:
        for r in range(3):
            for c, sc in (("a", 1.0 + r), ("b", 2.0 + r)):
                rows.append({"plant": "p", "scenario": cell, "controller": c,
                             "replicate": r, "score": sc, "rms_h": 0.1, "rms_b": 1.0,
                             "at_constraint": share[c] * 179, "at_bound": share[c]})
    return ControlTable(pd.DataFrame(rows), 3, 0, Settings(), "constructed", paper_process())


def rows_after(exp: Experiment, start: int) -> dict:
    """``{experiment name: samples start .. n - 1}``: the rows a free-run fit (oe,
    subspace) minimises over."""
    return {exp.name: np.arange(start, exp.n)}


def fit_one_class(folder: Path, exp: Experiment, model_class: str, *grid) -> tuple:
    """``gtawid fit --model-class model_class *grid`` of one weld (its own model only):
    the store, the models file, its JSON and the weld's model as models.json's reader
    reads it, after checking the class is recorded in the model and the settings; and
    that ``rga`` and ``analyze`` read the file."""
    from gtawid.io.models import load_models

    store = write_experiments(folder / "s.h5", [exp])
    out = folder / "m.json"
    r = run("fit", store, "--out", out, "--model-class", model_class, *grid, "--jobs", 1,
            "--no-general")
    assert r.exit_code == 0, r.output
    doc = json.loads(out.read_text())
    assert doc["models"][exp.name]["model_class"] == model_class
    assert doc["settings"]["model_class"] == model_class
    model = load_models(out).models[exp.name]
    for reader in (("rga", out), ("analyze", out, store)):
        r = run(*reader)
        assert r.exit_code == 0, r.output
    return store, out, doc, model
