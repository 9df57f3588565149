"""The Pareto front: softstart's warm-started front against point-by-point cold solves, in one process.

The front is the paper's: 40 min-max starts from 0.5 to 3 s (N = 100, M = 4),
each verified by re-simulation. softstart builds one transcription (T is an
NLP parameter; its blocks compiled to C and cached on disk) and solves the front
in two stretches side by side in worker processes, each point starting from its
neighbour's primal and dual solution (timed also in this process alone). The peer solves every
point cold as a point solver does: a fresh transcription per point (no
cache), the default initial guess, Ipopt to tol 1e-8, the same verification.
Printed: times, the ratio, median iterations, and each front's gap to the
lower bound; the warm front's objective against the cold one's.
The timed front follows a first front, which compiled its blocks into the disk cache if they were missing (as on
any run after a machine's first); --cold-disk times a first front instead, on an empty compile cache. Usage: python benchmarks/bench_pareto.py [--cold-disk]
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import softstart
from softstart import ocp
from softstart.ocp.transcription import clear_cache
from softstart.parallel import workers
from softstart.starts import optimise

ROOT = Path(__file__).resolve().parents[1]


def peer(problem, T_grid):
    """Point by point, cold: a fresh transcription for every T."""
    t0 = time.perf_counter()
    rows = []
    for T in T_grid:
        clear_cache()
        v = optimise(problem, T=float(T))
        lb = ocp.lower_bound(problem.params, float(T))["rope_tension_N"]
        rows.append((max(v.trajectory.overload("rope_tension_N"), v.trajectory.overload("boom_force_N")),
                     v.solution.iterations,
                     100 * (v.trajectory.overload("rope_tension_N") / lb - 1)))
    return time.perf_counter() - t0, np.array(rows)


def main() -> int:
    if "--cold-disk" in sys.argv:
        os.environ["SOFTSTART_CACHE"] = tempfile.mkdtemp(prefix="softstart-cache-")
    problem = softstart.Problem.from_yaml(ROOT / "problems" / "paper.yaml")
    ps = problem.pareto
    T_grid = np.linspace(ps.T_min, ps.T_max, ps.points)
    if "--cold-disk" not in sys.argv:  # as after a first front on the machine, which compiled its blocks
        softstart.pareto(problem)
    clear_cache()
    t0 = time.perf_counter()
    front = softstart.pareto(problem)
    t_front = time.perf_counter() - t0
    tab = front.table()
    os.environ["SOFTSTART_WORKERS"] = "1"
    clear_cache()
    t0 = time.perf_counter()
    softstart.pareto(problem)  # the same two stretches, one after the other in this process
    t_alone = time.perf_counter() - t0
    os.environ.pop("SOFTSTART_WORKERS")
    t_peer, rows = peer(problem, T_grid)
    warm_max = np.array([max(pt.overload["rope_tension_N"], pt.overload["boom_force_N"]) for pt in front.points])
    print(f"Pareto front of problems/paper.yaml: {ps.points} min-max starts, T = {ps.T_min:g} to {ps.T_max:g} s, "
          f"N = {problem.start.N}, M = {problem.start.M}, each verified by re-simulation; compile cache "
          f"{'empty at start' if '--cold-disk' in sys.argv else 'filled by a first front'}")
    print(f"  softstart front (two stretches of warm starts side by side, {workers()} workers): {t_front:7.3f} s  "
          f"median {np.median(tab['iterations']):g} iterations a point (target <= 8)")
    print(f"  the same front in this process alone:             {t_alone:7.3f} s  ({t_alone / t_front:.2f}x)")
    print(f"  point by point, cold (rebuilt each point):        {t_peer:7.3f} s  "
          f"median {np.median(rows[:, 1]):g} iterations a point")
    print(f"  ratio: {t_peer / t_front:.1f}x; front {t_front:.3f} s (target < 3 s)")
    for label, T, gap in (("warm front", tab["start_time_s"], tab["rope_gap_percent"]),
                          ("cold points", T_grid, rows[:, 2])):
        print(f"  {label}: largest rope gap to the lower bound {gap[T >= 1.0].max():+.3f}% for T >= 1 s "
              f"(target 2 %), {gap[T >= 1.5].max():+.3f}% for T >= 1.5 s (target 1 %); below the bound: "
              f"{int(np.sum(gap < 0))}")
    dev = np.max(np.abs(warm_max / rows[:, 0] - 1))
    print(f"  verified min-max overload, warm front against cold points: largest relative difference {dev:.1e} "
          "(warm solves stop at Ipopt tol 1e-6, cold ones at 1e-8)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
