"""``compare`` on the paper's problem: every law at T, and each law's time to the caps by root search.

Timed in one process: cold (no integrator or NLP built yet) and again with them reused, both with the searches in
worker processes (``softstart.parallel``), then again with every search in this process (``SOFTSTART_WORKERS=1``);
then each law's search alone in this process, which shows where the time goes; last, the breakpoint table's
time to cap as the shortest table against the bisection on the law that it replaced.
Usage: python benchmarks/bench_compare.py
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import softstart
from softstart import comparison as cmp
from softstart.ocp.transcription import clear_cache
from softstart.parallel import workers
from softstart.simulation import clear_cache as clear_simulators

ROOT = Path(__file__).resolve().parents[1]


def timed(problem, n: int | None = None):
    """(seconds, Comparison) of ``compare(problem)`` with ``n`` workers (None: the default)."""
    if n is not None:
        os.environ["SOFTSTART_WORKERS"] = str(n)
    try:
        t0 = time.perf_counter()
        result = cmp.compare(problem)
        return time.perf_counter() - t0, result
    finally:
        os.environ.pop("SOFTSTART_WORKERS", None)


def main() -> int:
    problem = softstart.Problem.from_yaml(ROOT / "problems" / "paper.yaml")
    clear_cache()
    clear_simulators()
    cold, result = timed(problem)
    warm, _ = timed(problem)
    alone, _ = timed(problem, 1)
    caps = cmp.caps_of(problem)
    per_law = {}
    for name, options in problem.laws.items():
        t0 = time.perf_counter()
        cmp.time_to_cap(problem, name, options, caps, [])
        per_law[name] = time.perf_counter() - t0
    shortest = cmp.shortest_under(problem, caps)
    t0 = time.perf_counter()
    table = cmp._table_time_to_cap(problem, shortest, caps, [])
    t_table = time.perf_counter() - t0
    t0 = time.perf_counter()
    bisected = cmp._table_bisection(problem, shortest, caps, [])
    t_bisected = time.perf_counter() - t0
    print(f"softstart compare problems/paper.yaml: {len(result.laws)} laws at T = {result.T:g} s, each with its "
          f"time to the caps; {workers()} worker processes")
    print(f"  cold (integrators and NLPs built in the call): {cold:7.3f} s")
    print(f"  again, reusing them:                            {warm:7.3f} s   (target < 3 s)  ratio {cold / warm:.2f}x")
    print(f"  again, every search in this process:            {alone:7.3f} s   ({alone / warm:.2f}x the workers' time)")
    print("  time to cap, each law's search alone in this process: " + ", ".join(
        f"{k} {v:.2f} s" for k, v in per_law.items()) + f" (sum {sum(per_law.values()):.2f} s)")
    print(f"  breakpoints' time to cap from the shortest start under the caps ({shortest.T:.4f} s): the shortest "
          f"table {table:.4f} s in {t_table:.2f} s; the bisection on the law as the registry makes it (until issue 16) "
          f"{bisected:.4f} s in {t_bisected:.2f} s: {t_bisected / t_table:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
