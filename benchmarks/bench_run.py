"""``softstart run`` stage by stage, on problems/paper.yaml and problems/paper_shortest.yaml, in one process.

The stages are those of ``studies.run.run`` and ``RunResult.write``, called in the same order with the same
arguments: baseline, optimal start, breakpoint table, the 11- and 32-point export tables, the rounded .st table
played back, the valve ramp, the comparison of laws (with its times to the caps), the amplifier card's search,
and writing the folder. Each stage's share of the whole is printed beside it, and beside the whole the time of
``run`` itself, first in the process (so with the integrators and NLPs built; the stages reuse them).
Usage: python benchmarks/bench_run.py
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import softstart
from softstart.comparison import amplifier_settings, compare
from softstart.drives import TorqueProfile
from softstart.exports import TABLE_POINTS
from softstart.starts import breakpoint_table, optimise, simulate_law, valve_ramp
from softstart.studies.run import RunResult, _played_st, _reusable, run

ROOT = Path(__file__).resolve().parents[1]


def stages(problem) -> tuple[dict, RunResult]:
    """{stage: seconds} of one run, and its result."""
    out = {}

    def timed(name, fn):
        t0 = time.perf_counter()
        value = fn()
        out[name] = time.perf_counter() - t0
        return value
    base = timed("baseline", lambda: simulate_law(problem, "abrupt"))
    opt = timed("optimal start", lambda: optimise(problem))
    table = timed("breakpoint table", lambda: breakpoint_table(problem, opt))
    tables = timed("export tables 11, 32", lambda: {k: breakpoint_table(problem, opt, k) for k in TABLE_POINTS})
    t11 = tables[TABLE_POINTS[0]]
    knots = list(t11.solution.knots)
    rounded = TorqueProfile(np.rint(1e3 * t11.solution.t[knots]) / 1e3, np.rint(t11.solution.torque[knots]),
                            rate_after_Nm_s=problem.start.torque_rate_max)
    st_table = timed(".st table played", lambda: _played_st(problem, rounded, opt.T))
    ramp = timed("valve ramp", lambda: valve_ramp(problem, opt.T))
    laws = timed("comparison of laws", lambda: compare(problem, opt.T, optimal=opt, table=_reusable(problem, table)))
    amp = timed("amplifier search", lambda: amplifier_settings(problem, opt.T))
    result = RunResult(problem, base, opt, table, ramp, laws, tables, st_table, amp)
    with tempfile.TemporaryDirectory() as tmp:
        timed("writing", lambda: result.write(Path(tmp) / "out"))
    return out, result


def main() -> int:
    for name in ("paper", "paper_shortest"):
        problem = softstart.Problem.from_yaml(ROOT / "problems" / f"{name}.yaml")
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory() as tmp:
            run(problem).write(Path(tmp) / "out")
        whole = time.perf_counter() - t0
        parts, _ = stages(problem)  # the second time in this process: integrators and NLPs reused
        total = sum(parts.values())
        print(f"softstart run problems/{name}.yaml: {whole:.2f} s as run() + write (first in this process), "
              f"{total:.2f} s stage by stage (again)")
        for stage, s in parts.items():
            print(f"  {stage:24s} {s:7.2f} s  {100 * s / total:5.1f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
