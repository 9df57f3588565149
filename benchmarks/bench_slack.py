"""The optimal start from a slack rope (problems/slack_start.yaml, T = 1.5 s): its solve and its gap to the
acceleration phase's lower bound, at the problem's torque-rate limit and at the paper's 2000 N*m/s, against
the tight start's optimum of the paper's problem in the same process.

At the problem's own rate limit, three times, with a compile cache of its own: empty (the first run on a machine:
the blocks in CasADi's virtual machine, queued), once ``softstart compile`` has built the queue (the
compiled blocks), and with ``SOFTSTART_JIT=0``. Usage: python benchmarks/bench_slack.py
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import softstart
from softstart.errors import Failure
from softstart.ocp.compiled import build_queue
from softstart.starts import optimise as optimise_phased

ROOT = Path(__file__).resolve().parents[1]


def timed(prob) -> float:
    t0 = time.perf_counter()
    optimise_phased(prob)
    return time.perf_counter() - t0


def main() -> int:
    slack = softstart.Problem.from_yaml(ROOT / "problems" / "slack_start.yaml")
    paper = softstart.Problem.from_yaml(ROOT / "problems" / "paper.yaml")
    t0 = time.perf_counter()
    paper.optimise()
    t_tight = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as cache:
        os.environ["SOFTSTART_CACHE"] = cache
        try:
            empty = timed(slack)
            build_queue()
            filled = timed(slack)
            os.environ["SOFTSTART_JIT"] = "0"
            off = timed(slack)
        finally:
            os.environ.pop("SOFTSTART_CACHE")
            os.environ.pop("SOFTSTART_JIT", None)
    print(f"slack start, rate limit {slack.start.torque_rate_max:g} N*m/s, end to end: {empty:.2f} s with an empty "
          f"compile cache, {filled:.2f} s once softstart compile has filled it (target 1.5 s: "
          f"{'met' if filled <= 1.5 else 'MISSED'}), {off:.2f} s with SOFTSTART_JIT=0")
    for rate in (slack.start.torque_rate_max, 2000.0):
        prob = replace(slack, start=replace(slack.start, torque_rate_max=rate))
        t0 = time.perf_counter()
        try:
            s = optimise_phased(prob).summary()
        except Failure as e:  # a failed start is a result of the benchmark too
            print(f"slack start, rate limit {rate:g} N*m/s: failed after {time.perf_counter() - t0:.2f} s: {e}")
            continue
        seconds = time.perf_counter() - t0
        phases = ", ".join(f"{q['phase']} {q['duration_s']:.3f} s" for q in s["phases"])
        print(f"slack start, rate limit {rate:g} N*m/s: {seconds:.2f} s end to end, compile cache as found ({s['solver']['iterations']} "
              f"iterations; tight start of the paper {t_tight:.2f} s); {phases}; rope overload "
              f"{s['overload']['rope_tension_N']:.4f}, bound {s['lower_bound_acceleration']['rope_tension_N']:.4f}, "
              f"gap {s['gap_percent']['rope_tension_N']:+.2f}% (target < 3 %: "
              f"{'met' if s['gap_percent']['rope_tension_N'] < 3 else 'MISSED'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
