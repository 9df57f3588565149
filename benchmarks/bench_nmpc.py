"""The NMPC's solve per cycle (problems/paper_nmpc.yaml, the nominal log, the file's noise and delay): fatrop,
warm-started every cycle, against Ipopt on the same NLP in the same process (the peer), and against the cycle
time. For scale, issue 31 quotes do-mpc 5.1.2's MPC on the paper's crane (10-ms steps, a 50-step horizon,
collocation, Ipopt): 69 ms median and 167 ms p99 per step (measured by the issue's author, not here).

Usage: python benchmarks/bench_nmpc.py
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

import softstart
from softstart.simulation import closed_loop

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    problem = softstart.Problem.from_yaml(ROOT / "problems" / "paper_nmpc.yaml").with_overrides({"scenarios": None})
    c, sim = problem.controller, problem.simulation
    law = softstart.control.Nmpc.of(problem, c)
    out = {}
    for plugin in ("fatrop", "ipopt"):
        step = law.step(plugin)
        tr = closed_loop.run(problem.params, step, law.x0, c, sim.t_end, problem.start.settle_window,
                             dt_out=sim.dt_out, rtol=sim.rtol, atol=sim.atol)
        ms = 1e3 * np.array(step.solve_times[1:])
        out[plugin] = (float(np.median(ms)), float(np.percentile(ms, 99)), float(ms.max()))
        print(f"{plugin:6s}: solve per cycle median {out[plugin][0]:.2f} ms, p99 {out[plugin][1]:.2f} ms, max "
              f"{out[plugin][2]:.2f} ms over {ms.size} cycles; rope {tr.overload('rope_tension_N'):.4f}, boom "
              f"{tr.overload('boom_force_N'):.4f}, at speed in {tr.time_to_speed:.3f} s")
    exported = law.function()  # the exported step: sqpmethod with qrqp, in CasADi's virtual machine
    ts = []

    def timed(x_c, y):
        t0 = time.perf_counter()
        r = exported(x_c, y)
        ts.append(time.perf_counter() - t0)
        return r
    tr = closed_loop.run(problem.params, timed, law.x0, c, sim.t_end, problem.start.settle_window,
                         dt_out=sim.dt_out, rtol=sim.rtol, atol=sim.atol)
    handed = np.flatnonzero(tr.controller_state[1:, -(law.delay + 3)] > 0.5)  # cycles before the hand-over
    ms = 1e3 * np.array(ts[1:handed[0] if handed.size else None])
    print(f"exported (sqpmethod, qrqp; CasADi's virtual machine): step median {np.median(ms):.2f} ms, p99 "
          f"{np.percentile(ms, 99):.2f} ms over {ms.size} cycles; rope {tr.overload('rope_tension_N'):.4f}, boom "
          f"{tr.overload('boom_force_N'):.4f}; its p99 over the cycle: {np.percentile(ms, 99) / (c.cycle * 1e3):.2f}")
    f, i = out["fatrop"], out["ipopt"]
    print(f"fatrop/ipopt: median {f[0] / i[0]:.2f}, p99 {f[1] / i[1]:.2f}; fatrop's p99 over the cycle "
          f"({c.cycle * 1e3:g} ms): {f[1] / (c.cycle * 1e3):.2f} (target: below 1)")


if __name__ == "__main__":
    main()
