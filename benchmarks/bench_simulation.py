"""Baseline simulation: softstart (CasADi CVODES) against scipy's solve_ivp (LSODA).

Both integrate the same 12-s abrupt start of problems/paper.yaml in this
process, on the same 1-ms output grid, and both refine each peak between grid
points (softstart by re-integration, scipy on its dense output). For each
target accuracy, each tool's tolerance is tightened until its peaks of drive
torque, rope tension, boom force and drum speed agree with a reference
(DOP853 at rtol 1e-13) to that accuracy; then both are timed there (best of
several runs, construction included). Prints the times and the ratios.  Usage: python benchmarks/bench_simulation.py
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from softstart.drives import AbruptStart
from softstart.problem import load
from softstart.simulation import SimulationSettings, Simulator, clear_cache

ROOT = Path(__file__).resolve().parents[1]
LOADS = ("drive_torque_Nm", "rope_tension_N", "boom_force_N", "drum_speed_rad_s")
TARGETS = (1e-4, 1e-6, 1e-8)  # relative accuracy of every peak both must reach


def scipy_model(p):
    """The same equations for scipy, in plain numpy (softstart's own parameters)."""
    ca_, ct = math.cos(p.alpha), math.cos(p.theta)

    def f(t, y):
        beta, u, x, bd, ud, xd = y
        d, dd = beta * p.r - x / ca_, bd * p.r - xd / ca_
        S = p.c * d + p.b * dd
        return [bd, ud, xd, (p.motor_drum_torque(bd) - S * p.r) / p.J,
                (p.c * d * ct - p.c_n * u - p.b_n * ud) / p.m_n, (S / ca_ - p.F_res) / p.m]

    def outputs(Y):
        beta, u, x, bd, ud, xd = Y
        d, dd = beta * p.r - x / ca_, bd * p.r - xd / ca_
        return {"drive_torque_Nm": p.motor_drum_torque(bd), "rope_tension_N": p.c * d + p.b * dd,
                "boom_force_N": p.c_n * u, "drum_speed_rad_s": bd}

    def peaks(Y):
        return {n: float(np.max(v)) for n, v in outputs(Y).items()}
    return f, outputs, peaks


def best_of(fn, repeat=5):
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> int:
    prob = load(ROOT / "problems" / "paper.yaml")
    p, T = prob.params, prob.simulation.t_end
    f, outputs, peaks = scipy_model(p)
    y0 = p.initial_state()
    grid = np.linspace(0, T, int(round(T / prob.simulation.dt_out)) + 1)

    def refined_peaks(sol, local_points=401):
        """Peaks on the output grid, refined on the dense output around each grid maximum."""
        out = {}
        for n, y in outputs(sol.sol(grid)).items():
            i = int(np.argmax(y))
            local = np.linspace(grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)], local_points)
            out[n] = max(float(y[i]), float(np.max(outputs(sol.sol(local))[n])))
        return out

    ref = refined_peaks(solve_ivp(f, (0, T), y0, method="DOP853", dense_output=True, rtol=1e-13, atol=1e-14),
                        local_points=20001)

    def err(pk):
        return max(abs(pk[n] / ref[n] - 1) for n in LOADS)

    def run_scipy(rtol):
        # same treatment as softstart: output grid, then refine around each grid maximum
        return refined_peaks(solve_ivp(f, (0, T), y0, method="LSODA", dense_output=True, rtol=rtol,
                                       atol=rtol * 1e-2))

    def run_softstart(rtol, cold=True):
        if cold:
            clear_cache()  # construction of the CasADi integrators included
        s = SimulationSettings(t_end=T, dt_out=prob.simulation.dt_out, rtol=rtol, atol=rtol * 1e-2)
        tr = Simulator(p, AbruptStart(), s).run()
        return {n: v for n, (_, v) in tr.peaks(LOADS).items()}

    print(f"12-s abrupt start, output every {prob.simulation.dt_out:g} s; peaks of {', '.join(LOADS)}")
    print("against a reference (DOP853, rtol 1e-13, dense output refined to 0.1 us); each tool at the loosest rtol that meets the target")
    print("softstart cold: CasADi integrators built in the timed call; warm: reused from its cache")
    print(f"{'peak accuracy':>14s} {'scipy LSODA':>20s} {'softstart cold':>20s} {'ratio':>6s} "
          f"{'softstart warm':>15s} {'ratio':>6s}")
    rtols = [10.0 ** -k for k in range(4, 13)]

    def loosest(runner, target):
        for rtol in rtols:
            if err(runner(rtol)) <= target:
                return rtol
        return None

    for target in TARGETS:
        r_ss, r_sp = loosest(run_softstart, target), loosest(run_scipy, target)
        if r_ss is None or r_sp is None:
            print(f"{target:14.0e}  not reached by {'softstart' if r_ss is None else 'scipy'}")
            continue
        t_sp, _ = best_of(lambda r=r_sp: run_scipy(r), repeat=3)
        t_cold, _ = best_of(lambda r=r_ss: run_softstart(r))
        t_warm, _ = best_of(lambda r=r_ss: run_softstart(r, cold=False))
        print(f"{target:14.0e} {t_sp * 1e3:9.1f} ms @ {r_sp:.0e} {t_cold * 1e3:9.1f} ms @ {r_ss:.0e} "
              f"{t_sp / t_cold:5.1f}x {t_warm * 1e3:12.1f} ms {t_sp / t_warm:5.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
