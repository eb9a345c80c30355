"""Where does the default ``fit --grid auto`` end? (issue 19 item 3; not a test.)

    python benchmarks/grid_auto_study.py DIR

Simulates, for each plant kind (first order, second order with two equal poles, and a
nonminimum-phase difference of two first orders: a fast negative lobe under a slow
positive one) and time constant tau = 2, 10, 50, 100 samples, two welds of one input
(``current``) and two outputs (gain 0.3 and 1.0 per A; noise sigma 0.1; inputs held 4
samples; ``n = max(300, 12 tau + 400)`` samples), fits them with the defaults (``--jobs
1``) into DIR, and prints per plant the final grid, the chosen orders, the extensions,
how many channels are still at the edge, the CPU time, and the lines that name a bound.
Every random draw is seeded (``seed = weld number``).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from conftest import synthetic_experiment  # noqa: E402
from helpers import run  # noqa: E402

from gtawid.core.model import Channel, MAModel, OutputModel  # noqa: E402
from gtawid.io.store import write_experiments  # noqa: E402


def first(tau: float, gain: float, taps: int) -> np.ndarray:
    a = np.exp(-1 / tau)
    return gain * (1 - a) * a ** np.arange(taps)


def second(tau: float, gain: float, taps: int) -> np.ndarray:
    a = np.exp(-1 / tau)
    k = np.arange(taps)
    g = (k + 1) * a ** k
    return gain * g / g.sum()


def nonminimum_phase(tau: float, gain: float, taps: int) -> np.ndarray:
    return first(tau, 1.5 * gain, taps) - first(tau / 5, 0.5 * gain, taps)


def main(directory: str) -> None:
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    for kind, f in (("first", first), ("second", second), ("nmp", nonminimum_phase)):
        for tau in (2, 10, 50, 100):
            taps, n = int(10 * tau) + 5, max(300, int(12 * tau) + 400)
            plant = MAModel({
                "depression": OutputModel({"current": Channel(2, taps, tuple(f(tau, 0.3, taps)))},
                                          9.0),
                "width": OutputModel({"current": Channel(1, taps, tuple(f(tau, 1.0, taps)))},
                                     140.0)})
            store = write_experiments(d / f"{kind}{tau}.h5", [
                synthetic_experiment(str(k), plant, n, seed=k, sigma=0.1, hold=4)
                for k in (1, 2)], force=True)
            out = d / f"{kind}{tau}.json"
            t0 = time.process_time()
            r = run("fit", store, "--out", out, "--force", "--jobs", "1")
            cpu = time.process_time() - t0
            doc = json.loads(out.read_text())
            chans = [ch for e in doc["models"].values() for o in e["outputs"].values()
                     for ch in o["channels"].values()]
            s = doc["settings"]
            print(f"{kind:6s} tau={tau:3d} n={n:5d}: grid {s['max_delay']}/{s['max_order']}, "
                  f"orders {sorted({c['order'] for c in chans})}, extensions "
                  f"{len(s.get('grid_auto', {}).get('extensions', []))}, at_edge "
                  f"{sum(bool(c['at_edge']) for c in chans)}, cpu {cpu:.1f} s", flush=True)
            for line in r.stderr.splitlines():
                if "bound" in line:
                    print("  " + line, flush=True)


if __name__ == "__main__":
    main(sys.argv[1])
