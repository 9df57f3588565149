"""``softstart run`` on problems/paper.yaml and problems/paper_shortest.yaml: the whole job, with its worker processes
against every part in this process, and stage by stage.

For each problem, in one process:

- ``run() + write`` with the default worker processes (``softstart.parallel``) and with ``SOFTSTART_WORKERS=1``
  (every part here, one after the other), each the best of ``REPEATS``, and their ratio;
- the stages of the one-process run, timed alone in the order ``run`` calls them: baseline, optimal start,
  breakpoint table, the 11- and 32-point export tables, the rounded .st table played, the valve ramp, the laws at T,
  the searches for the time to cap (the optimiser's laws from one shortest start, as ``run`` searches them, and
  the classic ones), the amplifier search, writing.

Then ``softstart run`` as a user types it, in a fresh interpreter (import, building, solving, writing): the first run
on a machine (an empty compile cache), the second run, again once ``softstart compile`` has filled it, and with
the compiled
blocks off (``SOFTSTART_JIT=0``). The in-process figures above use the compile cache as they find it.
Usage: python benchmarks/bench_run.py
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

import softstart
from softstart import comparison
from softstart.drives import LAWS, TorqueProfile
from softstart.exports import TABLE_POINTS
from softstart.parallel import workers
from softstart.starts import breakpoint_table, optimise, simulate_law, valve_ramp
from softstart.studies.run import (
    RunResult,
    _is_shortest_under_caps,
    _played_st,
    _reusable,
    run,
)

ROOT = Path(__file__).resolve().parents[1]
REPEATS = 2
FRESH = 3


def whole(problem, n: int) -> float:
    """Seconds of ``run(problem)`` and its writing with ``n`` workers (1: all in this process), best of REPEATS."""
    os.environ["SOFTSTART_WORKERS"] = str(n)
    best = np.inf
    try:
        for _ in range(REPEATS):
            t0 = time.perf_counter()
            with tempfile.TemporaryDirectory() as tmp:
                run(problem).write(Path(tmp) / "out")
            best = min(best, time.perf_counter() - t0)
    finally:
        os.environ.pop("SOFTSTART_WORKERS")
    return best


def stages(problem) -> dict:
    """{stage: seconds} of one run with every part in this process, one after the other."""
    out = {}

    def timed(name, fn):
        t0 = time.perf_counter()
        value = fn()
        out[name] = time.perf_counter() - t0
        return value
    caps = comparison.caps_of(problem)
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
    optimised = [n for n in problem.laws if LAWS[n].optimised]
    shortest = replace(opt, trajectory=None) if _is_shortest_under_caps(problem) else None  # where run reuses
    first = None if shortest is None else replace(table, trajectory=None)  # them, the run's start and table
    timed("time to cap, optimised", lambda: comparison._search_optimised(problem, optimised, caps, shortest, first))
    classic = [n for n in problem.laws if not LAWS[n].optimised]
    timed("time to cap, classic", lambda: [comparison.time_to_cap(problem, n, problem.laws[n], caps, [])
                                           for n in classic])
    os.environ["SOFTSTART_WORKERS"] = "1"
    try:  # the laws at T; their searches again (the stage above timed them)
        laws = comparison.compare(problem, opt.T, optimal=opt, table=_reusable(table))
    finally:
        os.environ.pop("SOFTSTART_WORKERS")
    amp = timed("amplifier search", lambda: comparison.amplifier_settings(problem, opt.T))
    result = RunResult(problem, base, opt, table, ramp, laws, tables, st_table, amp)
    with tempfile.TemporaryDirectory() as tmp:
        timed("writing", lambda: result.write(Path(tmp) / "out"))
    return out


def _command(name: str, env: dict) -> float:
    """Seconds of ``softstart run problems/NAME.yaml`` in a fresh interpreter."""
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "softstart.cli", "run", str(ROOT / "problems" / f"{name}.yaml"),
                        "--out", str(Path(tmp) / "out")], check=True, capture_output=True, env=env)
        return time.perf_counter() - t0


def fresh(name: str) -> None:
    """``softstart run`` as a user types it: with an empty compile cache (the first run on a machine), a second time, after
    ``softstart compile`` has filled the cache (median of FRESH runs), and with the compiled blocks off."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, SOFTSTART_CACHE=cache)
        first = _command(name, env)
        second = _command(name, env)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "softstart.cli", "compile"], check=True, capture_output=True, env=env)
        filled = time.perf_counter() - t0
        again = float(np.median([_command(name, env) for _ in range(FRESH)]))
        off = float(np.median([_command(name, dict(env, SOFTSTART_JIT="0")) for _ in range(FRESH)]))
    print(f"  softstart run in a fresh interpreter: {first:.2f} s with an empty compile cache, {second:.2f} s the "
          f"second time (still the virtual machine: nothing compiles behind a command); softstart compile took "
          f"{filled:.1f} s; {again:.2f} s with the cache filled, {off:.2f} s with SOFTSTART_JIT=0 (medians of "
          f"{FRESH}): the cache saves {100 * (1 - again / off):.0f} %")


def main() -> int:
    n = workers()
    print(f"workers: {n} (the cores this process may use, at most {softstart.parallel.MAX_WORKERS})")
    for name in ("paper", "paper_shortest"):
        problem = softstart.Problem.from_yaml(ROOT / "problems" / f"{name}.yaml")
        whole(problem, 1)  # the first in this process builds the integrators and NLPs
        serial, parallel = whole(problem, 1), whole(problem, n)
        print(f"softstart run problems/{name}.yaml, run() + write: {parallel:.2f} s with {n} workers, {serial:.2f} s "
              f"in one process: {serial / parallel:.2f}x")
        parts = stages(problem)
        total = sum(parts.values())
        print(f"  stages in one process ({total:.2f} s in all):")
        for stage, s in parts.items():
            print(f"    {stage:26s} {s:7.2f} s  {100 * s / total:5.1f} %")
        fresh(name)
    return 0


if __name__ == "__main__":
    sys.exit(main())
