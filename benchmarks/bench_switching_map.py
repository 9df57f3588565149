"""One law on many systems: the paper's model in mapped batches (``Batch``) against the model options one point at
a time through the switching simulator (``simulation.overloads``), the same law, grid and points in one process.

The law is the linear valve ramp of T = 1.5 s; the points are log masses of 600 to 2000 kg on the paper's problem
and on problems/slack_start.yaml.  Usage: python benchmarks/bench_switching_map.py [POINTS]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

import softstart
from softstart.drives import make_law
from softstart.simulation import overloads
from softstart.starts import batch_settings, end_time

ROOT = Path(__file__).resolve().parents[1]


def main(points: int = 20) -> int:
    per = {}
    for name in ("paper", "slack_start"):
        problem = softstart.Problem.from_yaml(ROOT / "problems" / f"{name}.yaml")
        T = 1.5
        law = make_law(problem, "linear", T).increment_of(problem.params)
        ps = [problem.with_overrides({"log.m_kg": float(m)}).params for m in np.linspace(600, 2000, points)]
        settings = batch_settings(problem, end_time(law, T))
        overloads(law, settings, ps[:1])  # the integrators built once, as a map's first chunk builds them
        t0 = time.perf_counter()
        values, errors = overloads(law, settings, ps)
        per[name] = (time.perf_counter() - t0) / points
        print(f"{name}: {points} points in {per[name] * points:.2f} s, {1e3 * per[name]:.1f} ms a point "
              f"({'switching, one at a time' if ps[0].hybrid else 'Batch, mapped'}); worst rope "
              f"{np.nanmax(values['rope_tension_N']):.4f}, {sum(e is not None for e in errors)} failed")
    print(f"ratio: a switching point costs {per['slack_start'] / per['paper']:.1f}x a batched tight point")
    return 0


if __name__ == "__main__":
    sys.exit(main(int(sys.argv[1]) if len(sys.argv) > 1 else 20))
