"""``compare`` on the paper's problem: every law at T, and each law's time to the caps by root search.

Timed twice in one process: cold (no integrator or NLP built yet) and again with
them reused; the per-law split shows where the time goes.
Usage: python benchmarks/bench_compare.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import softstart
from softstart import comparison as cmp
from softstart.ocp.transcription import clear_cache
from softstart.simulation import clear_cache as clear_simulators

ROOT = Path(__file__).resolve().parents[1]


def timed(problem):
    per_law = {}
    original = cmp.time_to_cap

    def spy(problem, name, options, caps, notes):
        t0 = time.perf_counter()
        try:
            return original(problem, name, options, caps, notes)
        finally:
            per_law[name] = time.perf_counter() - t0
    cmp.time_to_cap = spy
    try:
        t0 = time.perf_counter()
        result = cmp.compare(problem)
        return time.perf_counter() - t0, per_law, result
    finally:
        cmp.time_to_cap = original


def main() -> int:
    problem = softstart.Problem.from_yaml(ROOT / "problems" / "paper.yaml")
    clear_cache()
    clear_simulators()
    cold, per_law, result = timed(problem)
    warm, per_law_warm, _ = timed(problem)
    print(f"softstart compare problems/paper.yaml: {len(result.laws)} laws at T = {result.T:g} s, each with its "
          "time to the caps")
    print(f"  cold (integrators and NLPs built in the call): {cold:7.3f} s")
    print(f"  again, reusing them:                            {warm:7.3f} s   (target < 3 s)  ratio {cold / warm:.2f}x")
    print("  time to cap, per law (cold / reused): " + ", ".join(
        f"{k} {per_law[k]:.2f}/{per_law_warm[k]:.2f} s" for k in per_law))
    return 0


if __name__ == "__main__":
    sys.exit(main())
