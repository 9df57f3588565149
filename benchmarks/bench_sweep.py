"""A 1000-point simulation sweep on 2 local processes, against one simulation per point in a Python loop.

The sweep is sweeps/paper_mass_soil.yaml (the paper's optimal profile on 40 log masses by 25 values of f0),
run by ``studies.sweep.run_sweep`` on 2 local processes with an empty journal (process start-up and the
profile's solve in each worker included). The peer is ``Simulator(p, law, verification settings).run()``
and its overloads per point, one after the other in this process, on the first 100 points, scaled to 1000.
Usage: python benchmarks/bench_sweep.py
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import softstart
from softstart.drives import make_law
from softstart.simulation import LOADS, Simulator, verify_settings
from softstart.studies.sweep import load_sweep, run_sweep

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 15.0


def main() -> int:
    sw = load_sweep(ROOT / "sweeps" / "paper_mass_soil.yaml")
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = run_sweep(sw, Path(tmp) / "out", workers=2, progress=False)
        t_sweep = time.perf_counter() - t0
    base = softstart.Problem.from_dict(sw.base, sw.base_source)
    law = make_law(base, sw.law, base.start.T).increment_of(base.params)
    st = verify_settings(base.start, base.start.T)
    t0 = time.perf_counter()
    for point in sw.points[:100]:
        tr = Simulator(base.with_overrides(point).params, law, st).run()
        [tr.overload(n) for n in LOADS]
    t_loop = (time.perf_counter() - t0) * len(sw.points) / 100
    failed = sum(1 for r in res.rows if r.get("error"))
    print(f"{len(sw.points)}-point sweep on 2 local processes: {t_sweep:.3f} s ({failed} failed points); one "
          f"simulation per point in a loop: {t_loop:.3f} s (100 points timed, scaled): {t_loop / t_sweep:.1f}x")
    print(f"target {TARGET_S:g} s: {'met' if t_sweep < TARGET_S else 'MISSED'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
