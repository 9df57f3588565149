"""Robust start over 9 scenarios (3 log masses by 3 values of f0), end to end, against the nominal optimum.

Times ``studies.robust.robust`` on problems/paper_robust.yaml (nominal optimum, robust NLP, verification
of every scenario, the nominal profile played on every scenario) with the transcriptions built in the
timed call (compiled blocks from the disk cache, as after a first run), and the peer: the nominal
``problem.optimise()`` alone, in the same process. Then checks the robust profile against the nominal
optimal one on the scenarios and on a 7 x 7 grid over the same ranges.  Usage: python benchmarks/bench_robust.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

import softstart
from softstart.ocp.transcription import cached_transcription
from softstart.ocp.transcription import clear_cache as clear_nlps
from softstart.simulation import Batch
from softstart.simulation import clear_cache as clear_sims
from softstart.starts import batch_settings as settings
from softstart.studies.robust import robust

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 5.0
CAPPED = ("rope_tension_N", "boom_force_N")


def timed(fn):
    clear_nlps(), clear_sims()
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def main() -> int:
    prob = softstart.Problem.from_yaml(ROOT / "problems" / "paper_robust.yaml")
    t0 = time.perf_counter()
    robust(prob)  # a first run fills the compiled-block cache on disk (if it is empty)
    print(f"first run in this process (compiling the blocks unless cached on disk): {time.perf_counter() - t0:.2f} s")
    t_rob, res = min((timed(lambda: robust(prob)) for _ in range(3)), key=lambda r: r[0])
    t_nom, _ = min((timed(lambda: prob.optimise()) for _ in range(3)), key=lambda r: r[0])
    s = res.summary()
    print(f"9-scenario robust start end to end: {t_rob:.3f} s (best of 3; Ipopt {res.solution.solve_seconds:.3f} s, "
          f"{res.solution.iterations} iterations); nominal optimise {t_nom:.3f} s: {t_rob / t_nom:.1f}x the nominal")
    print(f"target {TARGET_S:g} s: {'met' if t_rob < TARGET_S else 'MISSED'}")
    tr = cached_transcription(res.solution.structure)
    per_it = res.solution.solve_seconds / max(1, res.solution.iterations)
    print(f"robust NLP: {tr.nw} variables, {tr.ng} constraints; {1e3 * per_it:.0f} ms an Ipopt iteration")
    for n in CAPPED:
        w = s["worst_overload"]
        print(f"scenarios, worst {n}: robust {w['robust'][n]:.4f}, nominal optimal {w['optimal'][n]:.4f} "
              f"({'lower: met' if w['robust'][n] < w['optimal'][n] else 'NOT lower: MISSED'})")
    base = prob.with_overrides({"scenarios": None})
    ps = [base.with_overrides({"log.m_kg": float(m), "log.f0": float(f)}).params
          for f in np.linspace(0.5, 0.9, 7) for m in np.linspace(600, 2000, 7)]
    st = settings(prob, res.T)
    rob, _ = Batch(res.solution.profile(), st).overloads(ps)
    nom, _ = Batch(res.nominal.solution.profile().increment_of(prob.params), st).overloads(ps)
    for n in CAPPED:
        a, b = float(np.max(rob[n])), float(np.max(nom[n]))
        print(f"7 x 7 grid, worst {n}: robust {a:.4f}, nominal optimal {b:.4f} "
              f"({'no worse: met' if a <= b else 'worse: MISSED'})")
    pen = s["nominal_penalty_percent"]
    print(f"price on the nominal problem: rope {pen['rope_tension_N']:+.2f} %, boom {pen['boom_force_N']:+.2f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
