"""Real data: gtawid's `fit --validate` on public DaISy sets against ARX-by-BIC and N4SID.

Owns the study of `make realdata` (-> results/realdata.md): each DaISy set (KU Leuven's
Database for the Identification of Systems) named in SETS is split into its first 70 %
(estimation) and last 30 % (validation), written as the CSV logs `gtawid load` reads
under the set's process file (experiments/daisy_*.toml), and run through the product as
a user would (`process check`, `load`, `fit --model-class ma|arx|fir-kernel|oe|subspace
--validate VAL.csv`, and `fit --validate VAL.csv` without `--model-class`, which fits
the five classes (oe and subspace on the arx fit) and keeps per
output the one of the best free-run fit % on VAL.csv, every class
scored on the same samples). Beside it, two baselines that are no part of the package:

- ARX by BIC: a plain numpy least-squares sweep of MISO ARX(na, nb, nk) per output (nb
  and nk common to the inputs), na 1..15, nb 1..15, nk 0..5, every structure scored on
  the same samples, BIC = n ln(RSS/n) + p ln n;
- a subspace model: PO-MOESP/N4SID from the `nfoursid` package (the `study` extra), block
  rows 10, the order 1..10 chosen by the free-run fit on the estimation data.

Both are scored as the product's validation scores (MATLAB's compare): free-run fit % =
100 (1 - |y - yhat| / |y - mean y|) per output, the initial state and an output offset
estimated by least squares on the validation record, on the same final samples as the
product's validated choice (those every class can predict: after the longest lag of
any class's model). CPU times
are `RUSAGE_CHILDREN` deltas of the product's CLI runs and `process_time` of the
baselines, reported as ratios to the ARX searches. On a machine shared with other jobs a
single run's CPU time moves by tens of per cent (cache and memory contention), so each
`fit` command is repeated while its runs have taken less than `TIMING_BUDGET` seconds of
CPU in all, up to `--repeat` runs, and the least CPU time is reported (the same models
every run: the fits are deterministic); the two commands the time test compares (`fit
--model-class arx` and the choice) run at least `TIMED_RUNS` times (the evaporator's
other fits, each near a minute, run once).

    python benchmarks/realdata.py --data DIR --out results/realdata.md [--work DIR]

`--initial-state` is passed to every `fit --validate`: `estimate` (the product's
default, what `make realdata` writes) fits the initial state of an ARX, OE or subspace
free run with its offset on the scored samples, as compare does, and may choose an
unstable model; the baselines' initial state is then fitted on the same `n` scored
samples alone. `offset` (the product's option) starts every free run from the operating
point with an offset alone; the baselines' state is then fitted on the whole validation
record. Each run also runs the choice once more with the other option (`SECOND`;
`--no-second` leaves it out) and reports it in a second table per set, beside the
baselines scored as that option scores them and, for the record, the first table's
best: which option gives which number.

DIR holds the DaISy files as distributed (heating_system.dat, CD_player_arm.dat,
evaporator.dat, glassfurnace.dat, dryer2.dat, exchanger.dat, dryer.dat, ballbeam.dat,
thermic_res_wall.dat; `--sets` takes fewer); their provenance is in results/realdata.md.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
import tomllib
import warnings
from pathlib import Path

import numpy as np
import scipy.signal

ROOT = Path(__file__).resolve().parents[1]
CLASSES = ("ma", "arx", "fir-kernel", "oe", "subspace")
CHOSEN = "validated"      # `fit --validate VAL.csv` without --model-class: the class chosen
SECOND = "validated-second"   # the same with the other --initial-state (a second table)
NOT_SCORED = "n/a"        # a class that was no candidate of the choice (the JSON keeps it)
ESTIMATION = 0.7          # the first 70 % estimates, the last 30 % validates

# name: (DaISy file, process file, time column or None, input columns, output columns,
#        rows, columns of the file: checked against DaISy's description)
SETS = {
    "heating": ("heating_system.dat", "experiments/daisy_heating.toml", 0, [1], [2], 801, 3),
    "cd_player": ("CD_player_arm.dat", "experiments/daisy_cd_player.toml", None, [0, 1], [2, 3],
                  2048, 4),
    "evaporator": ("evaporator.dat", "experiments/daisy_evaporator.toml", None, [0, 1, 2],
                   [3, 4, 5], 6305, 6),
    "glassfurnace": ("glassfurnace.dat", "experiments/daisy_glassfurnace.toml", 0, [1, 2, 3],
                     [4, 5, 6, 7, 8, 9], 1247, 10),
    "dryer2": ("dryer2.dat", "experiments/daisy_dryer2.toml", 0, [1, 2, 3], [4, 5, 6], 867, 7),
    "exchanger": ("exchanger.dat", "experiments/daisy_exchanger.toml", 0, [1], [2], 4000, 3),
    "dryer": ("dryer.dat", "experiments/daisy_dryer.toml", None, [0], [1], 1000, 2),
    "ballbeam": ("ballbeam.dat", "experiments/daisy_ballbeam.toml", None, [0], [1], 1000, 2),
    "thermic_wall": ("thermic_res_wall.dat", "experiments/daisy_thermic_wall.toml", None,
                     [0, 1], [2], 1680, 3),
}
# the SHA-256 of the copies the study was run on (PROVENANCE): another copy is refused
SHA256 = {
    "heating_system.dat": "3bfbe8424719830870b153067eeff40ebff3afb0204c150ed7103b5d6c1908bc",
    "CD_player_arm.dat": "a2ef4bf51c3102487a0690c7a68d97f3b1966cd07319580011a97fc0af904eaa",
    "evaporator.dat": "3a74c747140602e44b9d099c73170656ac56d43d9241cf85ff84822f2d230f13",
    "glassfurnace.dat": "073cc118b7aaf589da46b8472be1767ed5240186a4d00df36bc389326a3f8f35",
    "dryer2.dat": "0b3a3d6341212c9919a60a8ac06c1bd6069f055f4d72bc27da767f66a47cafc1",
    "exchanger.dat": "cfb5a447fb573f87de33760e156cbf5da1f9802ae8a03a1b3c39ce8eb656fa6c",
    "dryer.dat": "adcb2f5a1d9e174d08dd49f7f037626745b5e69cbda0bc1e8dca2a7c687d4538",
    "ballbeam.dat": "e9c48a4f7474953969d4950b4ef72558084b1995f776792ac0cbc80550e6ff42",
    "thermic_res_wall.dat": "b9fb76c775ede37958a71d1c584410fc4352e5ac64ca541e0cc926797e1ab7c1",
}
PROVENANCE = (
    "The data: DaISy, the Database for the Identification of Systems (B. De Moor et al., "
    "KU Leuven ESAT/SISTA; offered for research use, to be cited as De Moor B.L.R. (ed.), "
    "DaISy: Database for the Identification of Systems, Department of Electrical "
    "Engineering, ESAT/SISTA, K.U.Leuven, Belgium), each file as distributed: "
    "heating_system.dat (99-001, 801 x [t, u, y]), CD_player_arm.dat (2048 x [u1 u2 y1 y2]), "
    "evaporator.dat (6305 x [u1 u2 u3 y1 y2 y3]), glassfurnace.dat (1247 x [k, u1 u2 u3, "
    "y1..y6]), dryer2.dat (867 x [k, u1 u2 u3, y1 y2 y3]), exchanger.dat (4000 x [k, q, "
    "th]), dryer.dat (1000 x [u, y]), ballbeam.dat (1000 x [u, y]) and thermic_res_wall.dat "
    "(1680 x [u1 u2 y]) (k: the sample number; the columns, sample counts, names and "
    "sampling times are DaISy's descriptions as quoted in the docstrings of the public deepSI "
    "package's DaISy loader; each process file says which it takes and what it assumes "
    "where DaISy gives none). The copies used are those of the "
    "public repository robotsorcerer/FARNN, commit 9cfb82f2b42a53a604dba66d0eab23243a9a21ae, "
    "folder data/ (this project's machines have no web access: DaISy's own site "
    "cannot be read), checked for DaISy's sample and column counts and by the SHA-256 below. "
    "They are not in this repository: `make realdata DAISY=DIR` reads them from DIR.")


# ---------------------------------------------------------------- data as a user has it

def read_set(data: Path, name: str) -> tuple[np.ndarray, np.ndarray, dict]:
    """The inputs (N x m) and outputs (N x p) of one DaISy set, checked for its shape."""
    file, process, tcol, ins, outs, rows, cols = SETS[name]
    path = data / file
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    if digest != SHA256[file]:
        raise SystemExit(f"{path}: SHA-256 {digest}, not that of the copy the study "
                         f"documents ({SHA256[file]})")
    raw = np.loadtxt(path)
    if raw.shape != (rows, cols):
        raise SystemExit(f"{path}: {raw.shape[0]} rows x {raw.shape[1]} columns, DaISy's "
                         f"description says {rows} x {cols}")
    proc = tomllib.loads((ROOT / process).read_text())["process"]
    meta = {"file": file, "sha256": digest,
            "process": process, "period": proc["period"],
            "inputs": [c["name"] for c in proc["inputs"]],
            "outputs": [c["name"] for c in proc["outputs"]], "time_column": tcol is not None}
    return raw[:, ins], raw[:, outs], meta


def check_sets(data: Path, names: list[str]) -> None:
    """Refuse, in one line before any work, a set name that is not in SETS or a DaISy
    file that is not in ``data`` (each named)."""
    unknown = [n for n in names if n not in SETS]
    if unknown:
        raise SystemExit(f"--sets: no set {', '.join(map(repr, unknown))}; the sets are "
                         f"{', '.join(SETS)}")
    missing = [SETS[n][0] for n in names if not (data / SETS[n][0]).is_file()]
    if missing:
        raise SystemExit(f"{data}: no {', '.join(missing)} (DaISy's files as distributed, "
                         f"results/realdata.md; --sets takes fewer of {', '.join(SETS)})")


def split(n: int) -> int:
    """The number of estimation samples of a record of n."""
    return int(ESTIMATION * n)


def write_csv(path: Path, u: np.ndarray, y: np.ndarray, meta: dict) -> None:
    """One CSV log in `gtawid load`'s format: `t` (when the DaISy file has one) and the
    process's channels under their names as written (spaces and all)."""
    names = meta["inputs"] + meta["outputs"]
    cols = [u, y]
    if meta["time_column"]:
        names = ["t"] + names
        cols = [meta["period"] * np.arange(len(u))[:, None]] + cols
    header = ",".join(f'"{c}"' if " " in c else c for c in names)
    np.savetxt(path, np.hstack(cols), delimiter=",", header=header, comments="", fmt="%.9g")


# ---------------------------------------------------------------- scoring (compare)

def fit_percent(y: np.ndarray, yhat: np.ndarray) -> np.ndarray:
    """MATLAB compare's fit % per column: 100 (1 - |y - yhat| / |y - mean y|)."""
    return 100 * (1 - np.linalg.norm(y - yhat, axis=0)
                  / np.linalg.norm(y - y.mean(axis=0), axis=0))


def simulate_ss(ss: tuple, u: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Free-run simulation of x+ = A x + B u, y = C x + D u from u alone, with the initial
    state and one offset per output fitted to y by least squares (as compare does with
    estimated initial conditions and the product's estimated offsets)."""
    a, b, c, d = (np.atleast_2d(np.asarray(m, float)) for m in ss)
    n, p, steps = a.shape[0], c.shape[0], len(u)
    _, forced, _ = scipy.signal.dlsim((a, b, c, d, 1.0), u)
    forced = forced.reshape(steps, p)
    obs = np.empty((steps, p, n))          # C A^k: the response to each initial state
    ak = np.eye(n)
    for k in range(steps):
        obs[k] = c @ ak
        ak = a @ ak
    # unknowns: x0 (n), then one offset per output (p); equations: steps x p
    design = np.concatenate([obs, np.broadcast_to(np.eye(p), (steps, p, p))], axis=2)
    theta, *_ = np.linalg.lstsq(design.reshape(steps * p, n + p),
                                (y - forced).reshape(-1), rcond=None)
    return forced + (design @ theta)


# ---------------------------------------------------------------- ARX by BIC (numpy)

def lagged(u: np.ndarray, y: np.ndarray, na: int, lags: int, start: int) -> np.ndarray:
    """Columns [-y(t-1..t-na), u_j(t-0..t-lags+1) for each input j, 1], rows t = start.."""
    t = np.arange(start, len(y))
    cols = [-y[t - i] for i in range(1, na + 1)]
    for j in range(u.shape[1]):
        cols += [u[t - i, j] for i in range(lags)]
    cols.append(np.ones(len(t)))
    return np.column_stack(cols)


def arx_bic(u: np.ndarray, y: np.ndarray, na_max: int = 15, nb_max: int = 15,
            nk_max: int = 5) -> tuple[tuple[int, int, int], np.ndarray]:
    """The BIC-best MISO ARX(na, nb, nk) of one output and its least-squares coefficients
    [a_1..a_na, b (nb per input, lags nk..nk+nb-1)..., c], every structure on the same
    samples: each solves the normal equations of its columns of one Gram matrix."""
    m, lags = u.shape[1], nb_max + nk_max
    start = max(na_max, lags)
    x = lagged(u, y, na_max, lags, start)
    target = y[start:]
    gram, moment, n = x.T @ x, x.T @ target, len(target)
    best = None
    for na in range(1, na_max + 1):
        for nb in range(1, nb_max + 1):
            for nk in range(nk_max + 1):
                cols = (list(range(na))
                        + [na_max + j * lags + nk + i for j in range(m) for i in range(nb)]
                        + [x.shape[1] - 1])
                theta = np.linalg.solve(gram[np.ix_(cols, cols)], moment[cols])
                rss = float(target @ target - theta @ moment[cols])
                bic = n * np.log(rss / n) + len(cols) * np.log(n)
                if best is None or bic < best[0]:
                    best = (bic, (na, nb, nk), theta)
    return best[1], best[2]


def arx_to_ss(structure: tuple[int, int, int], theta: np.ndarray, m: int) -> tuple:
    """A state-space realization of the MISO ARX model (the intercept left out: the
    offset is fitted on the validation record)."""
    na, nb, nk = structure
    den = np.r_[1.0, theta[:na]]
    size = max(na, nk + nb - 1) + 1
    den = np.r_[den, np.zeros(size - len(den))]
    blocks = []
    for j in range(m):
        num = np.zeros(size)
        num[nk:nk + nb] = theta[na + j * nb: na + (j + 1) * nb]
        with warnings.catch_warnings():   # leading zeros of a delayed numerator
            warnings.simplefilter("ignore", scipy.signal.BadCoefficients)
            blocks.append(scipy.signal.tf2ss(num, den))
    a = scipy.linalg.block_diag(*[blk[0] for blk in blocks])
    b = scipy.linalg.block_diag(*[blk[1] for blk in blocks])
    c = np.hstack([blk[2] for blk in blocks])
    d = np.hstack([blk[3] for blk in blocks])
    return a, b, c, d


# ---------------------------------------------------------------- N4SID (nfoursid)

def n4sid(u: np.ndarray, y: np.ndarray, orders, block_rows: int = 10) -> list[tuple]:
    """(A, B, C, D) of nfoursid's PO-MOESP/N4SID model of each order in `orders`."""
    import pandas as pd
    from nfoursid.nfoursid import NFourSID
    frame = pd.DataFrame(np.hstack([u, y]),
                         columns=[f"u{j}" for j in range(u.shape[1])]
                         + [f"y{i}" for i in range(y.shape[1])])
    ident = NFourSID(frame, output_columns=[f"y{i}" for i in range(y.shape[1])],
                     input_columns=[f"u{j}" for j in range(u.shape[1])],
                     num_block_rows=block_rows)
    ident.subspace_identification()
    out = []
    for order in orders:
        model, _ = ident.system_identification(rank=order)
        out.append((model.a, model.b, model.c, model.d))
    return out


def n4sid_by_fit(u: np.ndarray, y: np.ndarray, max_order: int = 10) -> tuple[int, tuple]:
    """The order 1..max_order whose N4SID model simulates the estimation data best (mean
    free-run fit % over the outputs), and that model; (None, None) when every order's
    model is unstable (an integrating plant)."""
    best = None
    orders = range(1, max_order + 1)
    for order, ss in zip(orders, n4sid(u, y, orders)):
        if not np.all(np.abs(np.linalg.eigvals(ss[0])) < 1):
            continue                      # an unstable model does not free-run
        score = float(np.mean(fit_percent(y, simulate_ss(ss, u, y))))
        if best is None or score > best[0]:
            best = (score, order, ss)
    return (None, None) if best is None else (best[1], best[2])


# ---------------------------------------------------------------- the product, as a user

TIMING_BUDGET = 30.0
"""CPU seconds of one `fit` command's runs after which it is not repeated."""
TIMED_RUNS = 3
"""Runs of the two commands the time test compares (`fit --model-class arx` and the
choice) whatever their CPU time, when `--repeat` allows (a single run of the glass
furnace's choice took 41 s in one run and 55 s in another)."""


def timed_fit(*args: str, repeat: int, least: int = 1) -> float:
    """The least CPU seconds of up to `repeat` runs of `gtawid ARGS`: at least `least`
    of them (at most `repeat`), more while under `TIMING_BUDGET` (module docstring)."""
    times: list[float] = []
    while len(times) < max(1, repeat) and (len(times) < least
                                           or sum(times) < TIMING_BUDGET):
        times.append(gtawid(*args)[0])
    return min(times)


def gtawid(*args: str) -> tuple[float, str]:
    """Run `gtawid ARGS` in a child process: (its CPU seconds, its standard output)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    run = subprocess.run([sys.executable, "-m", "gtawid", *args], capture_output=True,
                         text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if run.returncode:
        raise SystemExit(f"gtawid {' '.join(args)}: exit {run.returncode}\n{run.stderr}")
    return (after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime), run.stdout


def other_state(initial_state: str) -> str:
    """The `--initial-state` of the second table: the one the first run did not take."""
    return "offset" if initial_state == "estimate" else "estimate"


def study_set(data: Path, work: Path, name: str, reuse: bool = False,
              repeat: int = 5, initial_state: str = "estimate",
              second: bool = True) -> dict:
    """One set through the product and the baselines, every `fit --validate` with
    `--initial-state initial_state`. With `reuse`, a class whose models file and CPU
    record (`<set>_<class>.cpu`) are in `work` is not fitted again. With `second`, the
    choice also with the other option (`SECOND`, :func:`other_state`)."""
    u, y, meta = read_set(data, name)
    k = split(len(u))
    est, val = work / f"{name}_est.csv", work / f"{name}_val.csv"
    write_csv(est, u[:k], y[:k], meta)
    write_csv(val, u[k:], y[k:], meta)
    process = str(ROOT / meta["process"])
    gtawid("process", "check", process)
    store = work / f"{name}.h5"
    default = tomllib.loads(Path(process).read_text())["process"].get("search", {}).get(
        "model_class", "ma")
    product, loaded = {}, False
    other = other_state(initial_state)
    extra = (SECOND,) if second else ()
    for cls in (*CLASSES, CHOSEN, *extra):
        tag = f"{initial_state}_{cls}" if cls != SECOND else f"{other}_{CHOSEN}"
        out, cpu_file = work / f"{name}_{tag}.json", work / f"{name}_{tag}.cpu"
        if reuse and out.exists() and cpu_file.exists():
            cpu = float(cpu_file.read_text())
        else:
            if not loaded:
                gtawid("load", str(est), "--process", process, "--out", str(store), "--force")
                loaded = True
            given = (() if cls in (CHOSEN, SECOND) else ("--model-class", cls)) + (
                "--initial-state", other if cls == SECOND else initial_state)
            cpu = timed_fit("fit", str(store), "--process", process, *given, "--out",
                            str(out), "--validate", str(val), "--force", repeat=repeat,
                            least=TIMED_RUNS if cls in ("arx", CHOSEN) else 1)
            cpu_file.write_text(f"{cpu!r}\n")
        models = json.loads(out.read_text())
        rows = {r["output"]: r for r in models["validation"]["rows"] if r["model"] == "general"}
        product[cls] = {"cpu": cpu, "rows": rows,
                        "choice": models["validation"].get("class_choice")}
    # baselines on deviations from the estimation means
    mu, my = u[:k].mean(axis=0), y[:k].mean(axis=0)
    ue, ye, uv, yv = u[:k] - mu, y[:k] - my, u[k:] - mu, y[k:] - my
    outputs = [o.replace(" ", "_") for o in meta["outputs"]]
    t0 = time.process_time()
    arx = [arx_bic(ue, ye[:, i]) for i in range(y.shape[1])]
    arx_cpu = time.process_time() - t0
    arx_ss = [arx_to_ss(s, th, u.shape[1]) for s, th in arx]
    t0 = time.process_time()
    order, ss = n4sid_by_fit(ue, ye)
    n4_cpu = time.process_time() - t0
    rows = []
    choice = product[CHOSEN]["choice"]

    def scored(i: int, window: int, whole: bool) -> tuple[float, float | None]:
        """ARX-by-BIC's and N4SID's fit % of output i on the last `window` samples, each
        initial state fitted as compare does on the whole validation record (`whole`)
        or on those samples alone (as the product's --initial-state estimate fits its
        own)."""
        first = 0 if whole else len(yv) - window
        at, cut, tail = slice(first, None), len(yv) - window - first, slice(-window, None)
        arx_sim = simulate_ss(arx_ss[i], uv[at], yv[at, [i]])[cut:]
        n4_sim = None if ss is None else simulate_ss(ss, uv[at], yv[at])[cut:, [i]]
        return (float(fit_percent(yv[tail, [i]], arx_sim)[0]),
                None if n4_sim is None else float(fit_percent(yv[tail, [i]], n4_sim)[0]))

    for i, out in enumerate(outputs):
        window = product[CHOSEN]["rows"][out]["n_samples"]
        arx_fit, n4_fit = scored(i, window, initial_state == "offset")
        scores = {s["model_class"]: s for s in choice["scores"] if s["output"] == out}
        if extra:
            est = product[SECOND]
            arx_n, n4_n = scored(i, est["rows"][out]["n_samples"], whole=other == "offset")
            also = {SECOND: est["rows"][out]["fit_free"],
                    f"{SECOND}_chosen": est["choice"]["chosen"][out],
                    f"{SECOND}_n": est["rows"][out]["n_samples"],
                    f"{SECOND}_unstable": any(
                        s["unstable"] and s["chosen"] for s in est["choice"]["scores"]
                        if s["output"] == out),
                    "arx_bic_second": arx_n, "n4sid_second": n4_n}
        else:
            also = {}
        rows.append({
            "output": out, "window": window, "chosen": choice["chosen"][out],
            CHOSEN: product[CHOSEN]["rows"][out]["fit_free"],
            **{f"{cls}_common": scores[cls]["fit_free"] if cls in scores else NOT_SCORED
               for cls in CLASSES},
            **{cls: product[cls]["rows"][out]["fit_free"] for cls in CLASSES},
            **{f"{cls}_n": product[cls]["rows"][out]["n_samples"] for cls in CLASSES},
            "arx_bic": arx_fit,
            "arx_structure": arx[i][0],
            "arx_pole": float(np.abs(np.roots(np.r_[1.0, arx[i][1][:arx[i][0][0]]])).max()),
            "n4sid": n4_fit, **also,
        })
    return {"name": name, "meta": meta, "n": len(u), "k": k, "default": default,
            "initial_state": initial_state, "second_state": other if second else None,
            "skipped": choice.get("skipped", {}),
            "product_cpu": {cls: product[cls]["cpu"] for cls in (*CLASSES, CHOSEN, *extra)},
            "arx_cpu": arx_cpu, "n4sid_cpu": n4_cpu, "n4sid_order": order, "rows": rows}


# ---------------------------------------------------------------- the report

def pct(value: float | None) -> str:
    """A fit % as printed: one decimal; a diverging simulation as '< -999'; None (a
    candidate the validated choice found unstable) as 'unstable'; a class that was no
    candidate (`NOT_SCORED`) as 'n/a'."""
    if value is None:
        return "unstable"
    if value == NOT_SCORED:
        return value
    return f"{value:.1f}" if value > -999 else "< -999"


BASELINES = ("arx_bic", "n4sid")
"""The baselines' fit % as the first table scores them."""
SECOND_BASELINES = ("arx_bic_second", "n4sid_second")
"""The same as the second table scores them (its option's way)."""


def best_baseline(row: dict, keys: tuple[str, str] = BASELINES) -> float:
    """The better of ARX-by-BIC's and N4SID's fit % of an output (N4SID's None, no stable
    order, left out)."""
    return max(v for v in (row[k] for k in keys) if v is not None)


def goal(res: dict, by: str = CHOSEN, keys: tuple[str, str] = BASELINES
         ) -> list[tuple[str, float, bool]]:
    """Per output: (output, the fit of `by` (the validated choice, the choice with
    `--initial-state estimate`, or a class, on the common samples) - best baseline of
    `keys`, whether issue 19's goal holds for it)."""
    cpu = res["product_cpu"]
    fast = cpu[by] <= 2 * cpu["arx"]
    key = by if by in (CHOSEN, SECOND) else f"{by}_common"
    out = []
    for r in res["rows"]:
        v = r[key]
        gap = (-np.inf if v is None or v == NOT_SCORED else v) - best_baseline(r, keys)
        out.append((r["output"], gap, bool(gap >= -1 and fast)))
    return out


def gap_text(gap: float) -> str:
    """A difference of fit % as printed (a diverging one as '< -999')."""
    return f"{gap:+.1f}" if gap > -999 else "< -999"


STATE_WORDS = {
    "estimate": ("gtawid's ARX, OE and subspace free runs start from an initial state "
                 "fitted with the offset on the scored samples, as `compare` fits one, and "
                 "an unstable candidate is scored and may be chosen; the baselines' "
                 "initial state is fitted on the same `n` samples"),
    "offset": ("every gtawid free run starts from the operating point, an output offset "
               "alone fitted, and an unstable candidate is never chosen; the baselines' "
               "initial state is fitted on the whole validation record, as `compare` "
               "fits it (which favours them on slow processes)")}
"""What each `--initial-state` means for a table's numbers."""


def second_summary(results: list[dict]) -> str:
    """The headline's sentence on the second table (the choice with the other
    `--initial-state`; '' when the run has none)."""
    runs = [res for res in results if SECOND in res["product_cpu"]]
    if not runs:
        return ""
    other = runs[0]["second_state"]
    second = [v for res in runs for v in goal(res, SECOND, SECOND_BASELINES)]
    first = [v for res in runs for v in goal(res, SECOND)]
    ratio = [res["product_cpu"][SECOND] / res["product_cpu"]["arx"] for res in runs]
    chosen = [(res["name"], r["output"], r[f"{SECOND}_chosen"]
               + (" (unstable)" if r[f"{SECOND}_unstable"] else ""))
              for res in runs for r in res["rows"]]
    return (
        f" **With `fit --validate VAL.csv --initial-state {other}`** (the second table "
        f"of each set: {STATE_WORDS[other]}) the chosen model is within 1 point of the "
        f"best baseline on {sum(g >= -1 for _, g, _ in second)} of {len(second)} outputs "
        f"({sum(ok for _, _, ok in second)} of {len(second)} with the time test), and of "
        f"the first table's baselines on {sum(g >= -1 for _, g, _ in first)} of "
        f"{len(first)} ({sum(ok for _, _, ok in first)} with the time test); that choice "
        f"takes {min(ratio):.1f}-{max(ratio):.1f}x the CPU of `fit --model-class arx`. "
        "Chosen per output: " + ", ".join(f"{n}/{o} {c}" for n, o, c in chosen) + ".")


def second_table(res: dict) -> list[str]:
    """The second table of a set: the choice with the other `--initial-state` ([] when
    the run has none)."""
    if SECOND not in res["product_cpu"]:
        return []
    cpu, other = res["product_cpu"], res["second_state"]
    on = "on n" if other == "estimate" else "on the record"
    lines = [f"With `--initial-state {other}` (the choice's CPU "
             f"{cpu[SECOND]:.2f} s, {cpu[SECOND] / cpu['arx']:.2f}x gtawid arx; the "
             "baselines scored as this option scores them, and the first table's best "
             "for the record):", "",
             f"| output | n | chosen | chosen fit | ARX-BIC, state {on} | N4SID, state {on} "
             "| best | chosen - best | goal | chosen - first table's best | goal |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r, (_, gap, ok), (_, gap1, ok1) in zip(res["rows"],
                                               goal(res, SECOND, SECOND_BASELINES),
                                               goal(res, SECOND)):
        lines.append(
            f"| {r['output']} | {r[SECOND + '_n']} | {r[SECOND + '_chosen']}"
            + (" (unstable)" if r[SECOND + "_unstable"] else "")
            + f" | {pct(r[SECOND])} | {pct(r['arx_bic_second'])} | "
            f"{pct(r['n4sid_second'])} | {pct(best_baseline(r, SECOND_BASELINES))} | "
            f"{gap_text(gap)} | {'holds' if ok else 'fails'} | {gap_text(gap1)} | "
            f"{'holds' if ok1 else 'fails'} |")
    return lines + [""]


def report(results: list[dict]) -> str:
    verdicts = [v for res in results for v in goal(res)]
    fit_ok = sum(gap >= -1 for _, gap, _ in verdicts)
    held = sum(ok for _, _, ok in verdicts)
    default = [v for res in results for v in goal(res, res["default"])]
    ratio = [res["product_cpu"][CHOSEN] / res["product_cpu"]["arx"] for res in results]
    chosen = [(res["name"], r["output"], r["chosen"]) for res in results for r in res["rows"]]
    lines = [
        "# Real data: `fit --validate` on public DaISy sets (`make realdata`)",
        "",
        "Written by `benchmarks/realdata.py` (its docstring gives the method). Each set: "
        "first 70 % estimation (`gtawid load`), last 30 % validation (`gtawid fit "
        "--validate VAL.csv`); fit % = free-run fit on the validation record (MATLAB's "
        "compare). gtawid's numbers are what `fit --validate` prints (model `general`). "
        "`chosen`: `fit --validate VAL.csv` without `--model-class`, which fits ma, arx and "
        "fir-kernel (each with its own structure search), oe (the arx fit refitted as "
        "output error by free-run prediction error) and subspace (a common denominator "
        "per output on the arx fit's delays, its poles by PO-MOESP, refined by free-run "
        "prediction error) and keeps per output the class of the best free-run fit % on "
        "VAL.csv, every class scored on the same samples (those after the longest lag of "
        "any class's model: `n`; a class whose longest lag leaves less than half of the "
        "validation record is not a candidate). ARX-by-BIC (numpy sweep na 1..15, nb "
        "1..15, nk 0..5) and N4SID (nfoursid, order by the estimation fit) are scored on "
        "the same `n` final samples. The goal (issue 19): the chosen model within 1 point "
        "of the best of ARX-by-BIC and N4SID on every output, at <= 2x the ARX search's "
        "CPU time. CPU: user + system seconds of each whole `gtawid fit` command (its "
        "default 2 worker processes included when the fit is worth them), the least of up "
        f"to `--repeat` (default 5) runs while they take under {TIMING_BUDGET:g} s of CPU "
        f"in all (a fit of more runs once; the ARX search and the choice at least "
        f"{TIMED_RUNS} times), and `process_time` of the baselines, on the "
        "project's 2-core machine shared with other jobs (so approximate).",
        "",
        f"**The chosen model is within 1 point of the best baseline on {fit_ok} of "
        f"{len(verdicts)} outputs; with the time test too the goal holds on {held} of "
        f"{len(verdicts)}**: the choice ({len(CLASSES)} fits) takes {min(ratio):.1f}-"
        f"{max(ratio):.1f}x the CPU of gtawid's own ARX search (`fit --model-class arx`). "
        f"This run: `fit --validate VAL.csv --initial-state {results[0]['initial_state']}` "
        f"({STATE_WORDS[results[0]['initial_state']]}). "
        f"The default class alone (`{results[0]['default']}`, no choice) is within 1 point "
        f"on {sum(gap >= -1 for _, gap, _ in default)} of {len(default)} on the same "
        "samples. Chosen per output: " + ", ".join(f"{n}/{o} {c}" for n, o, c in chosen)
        + ". Read with it: (1) " + ", ".join(f"`{c}`" for c in CLASSES) + " under `on n` "
        "are the choice's scores of each class on the common samples (`n/a`: not a "
        "candidate); `(own n)` columns are each class fitted alone (`--model-class`), "
        "scored after its own longest lag; (2) `< -999` is a simulation that diverges, "
        "`unstable` an ARX, OE or subspace candidate with a pole of magnitude >= 1 that the "
        "option does not score; an ARX-by-BIC model with such a pole is marked `unstable: "
        "pole` and still scored from its fitted initial state." + second_summary(results),
        "",
        PROVENANCE,
        "",
    ]
    for res in results:
        m = res["meta"]
        lines += [f"## {res['name']}: {len(m['inputs'])} input(s), {len(m['outputs'])} "
                  f"output(s), {res['n']} samples ({res['k']} estimation, "
                  f"{res['n'] - res['k']} validation)", "",
                  f"DaISy file `{m['file']}` (SHA-256 {m['sha256']}), process "
                  f"`{m['process']}`; gtawid's default class: `{res['default']}`. "
                  + (f"N4SID order {res['n4sid_order']}." if res["n4sid_order"] else
                     "N4SID: every order 1..10 unstable (`unstable`: not scored)."), "",
                  "| output | n | chosen | chosen fit | " + ", ".join(CLASSES) + " on n | "
                  + ", ".join(CLASSES) + " (own n) | ARX-BIC (na,nb,nk) | N4SID | best baseline "
                  "| chosen - best | goal |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        cpu = res["product_cpu"]
        for r, (_, gap, ok) in zip(res["rows"], goal(res)):
            best = best_baseline(r)
            lines.append(
                f"| {r['output']} | {r['window']} | {r['chosen']} | {pct(r[CHOSEN])} | "
                + ", ".join(pct(r[f"{c}_common"]) for c in CLASSES) + " | "
                + ", ".join(f"{pct(r[c])} ({r[c + '_n']})" for c in CLASSES)
                + f" | {pct(r['arx_bic'])} {tuple(r['arx_structure'])}"
                + (f" unstable: pole {r['arx_pole']:.3f}" if r.get("arx_pole", 0) >= 1 else "")
                + f" | {pct(r['n4sid'])} | "
                f"{pct(best)} | " + gap_text(gap) + f" | {'holds' if ok else 'fails'} |")
        lines += ["", "CPU seconds (whole `gtawid fit` command, child CPU): "
                  + ", ".join(f"{c} {cpu[c]:.2f}" for c in (*CLASSES, CHOSEN))
                  + f"; numpy ARX-BIC sweep {res['arx_cpu']:.2f}, N4SID order sweep "
                  f"{res['n4sid_cpu']:.2f}. Ratios: chosen / gtawid arx = "
                  f"{cpu[CHOSEN] / cpu['arx']:.2f}, chosen / numpy ARX sweep = "
                  f"{cpu[CHOSEN] / res['arx_cpu']:.2f}.", ""]
        if res.get("skipped"):
            lines += ["Not candidates of the choice: " + "; ".join(
                f"{c}: {why}" for c, why in res["skipped"].items()) + ".", ""]
        lines += second_table(res)
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True, help="folder of the DaISy files")
    parser.add_argument("--out", type=Path, required=True, help="Markdown report to write")
    parser.add_argument("--work", type=Path, help="folder for the CSVs, store and models "
                        "(default: a temporary one)")
    parser.add_argument("--sets", default=",".join(SETS), help="comma-separated SETS names")
    parser.add_argument("--reuse", action="store_true", help="keep the models files and CPU "
                        "records already in --work (refit only what is missing)")
    parser.add_argument("--initial-state", choices=("offset", "estimate"),
                        default="estimate", help="gtawid fit --validate's --initial-state "
                        "(default estimate, the product's)")
    parser.add_argument("--no-second", action="store_true", help="leave out the second "
                        "run of the choice with the other --initial-state (the second "
                        "table of each set)")
    parser.add_argument("--repeat", type=int, default=5, help="runs of each fit command "
                        "for its CPU time, the least reported (while under "
                        f"{TIMING_BUDGET:g} s of CPU in all; default 5)")
    args = parser.parse_args(argv)
    names = args.sets.split(",")
    check_sets(args.data, names)
    with tempfile.TemporaryDirectory() as tmp:
        work = args.work or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        results = []
        for name in names:
            results.append(study_set(args.data, work, name, args.reuse, args.repeat,
                                     args.initial_state, not args.no_second))
            print(f"{name}: done", file=sys.stderr)
        text = report(results)
    part = args.out.with_suffix(".part")
    part.write_text(text + "\n")
    part.replace(args.out)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
