"""Robustness map: one profile on 400 points, softstart's mapped CVODES against scipy LSODA in a Python loop.

The profile is the nominal optimal start of problems/paper_robust.yaml (T = 1 s), played as an increment
over each point's holding torque, on a 20 x 20 grid of log mass 300-2500 kg by f0 0.3-0.9, over
[0, T + settle window]. softstart: ``batch.Batch`` (its map settings: 2 ms samples, rtol 1e-7), the
integrators built in the timed call. Peer: ``solve_ivp(method="LSODA")`` per point, restarted at the
handover, sampled on the same grid at the same rtol. Prints both times, the ratio and the largest
difference of the overloads.  Usage: python benchmarks/bench_map.py
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

import softstart
from softstart.simulation import LOADS, Batch, clear_cache
from softstart.starts import MAP_RTOL
from softstart.starts import batch_settings as settings

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_simulation import scipy_model  # noqa: E402  the same equations in plain numpy

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 2.0


def lsoda_overloads(p, law, s):
    """Overloads of ``law`` (an increment TorqueProfile) on ``p`` by LSODA, restarted at the handover T."""
    f_char, _, _ = scipy_model(p)
    ca_, hold = math.cos(p.alpha), p.r * p.S_initial
    T = law.T

    def f(t, y):
        d = f_char(t, y)
        M = min(hold + float(np.interp(t, law.times, law.torques)), p.motor_drum_torque(y[3]))
        S = p.c * (y[0] * p.r - y[2] / ca_) + p.b * (y[3] * p.r - y[5] / ca_)
        d[3] = (M - S * p.r) / p.J
        return d

    n = int(round(s.t_end / s.dt_out))
    grid = np.linspace(0.0, s.t_end, n + 1)
    g1, g2 = grid[grid <= T], grid[grid >= T]
    a = solve_ivp(f, (0.0, T), p.initial_state(), method="LSODA", t_eval=g1, rtol=s.rtol, atol=s.atol)
    b = solve_ivp(f_char, (T, s.t_end), a.y[:, -1], method="LSODA", t_eval=g2, rtol=s.rtol, atol=s.atol)
    peaks = {}
    for part, t, y, char in ((1, a.t, a.y, False), (2, b.t, b.y, True)):
        beta, u, x, bd, ud, xd = y
        d, dd = beta * p.r - x / ca_, bd * p.r - xd / ca_
        M = p.motor_drum_torque(bd) if char else np.minimum(hold + np.interp(t, law.times, law.torques),
                                                              p.motor_drum_torque(bd))
        for name, v in (("drive_torque_Nm", M), ("rope_tension_N", p.c * d + p.b * dd), ("boom_force_N", p.c_n * u)):
            peaks[name] = max(peaks.get(name, -np.inf), float(np.max(v)))
    ss = p.steady
    return {nm: peaks[nm] / ss[nm] for nm in LOADS}


def main() -> int:
    prob = softstart.Problem.from_yaml(ROOT / "problems" / "paper_robust.yaml")
    law = prob.optimise().solution.profile().increment_of(prob.params)
    base = prob.with_overrides({"scenarios": None})
    ps = [base.with_overrides({"log.m_kg": float(m), "log.f0": float(f)}).params
          for f in np.linspace(0.3, 0.9, 20) for m in np.linspace(300, 2500, 20)]
    s = settings(prob, law.T)
    times, cpu = [], []
    for _ in range(3):
        clear_cache()
        t0, c0 = time.perf_counter(), time.process_time()
        ours, errors = Batch(law, s).overloads(ps)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    assert errors == [None] * len(ps)
    t_ours = min(times)
    clear_cache()
    t0 = time.perf_counter()
    Batch(law, s).overloads(ps[:1])
    t_build = time.perf_counter() - t0
    t0 = time.perf_counter()
    Batch(law, s, threads=1).overloads(ps)
    t_one = time.perf_counter() - t0
    t0 = time.perf_counter()
    peer = [lsoda_overloads(p, law, s) for p in ps]
    t_peer = time.perf_counter() - t0
    diff = max(abs(ours[n][k] / peer[k][n] - 1.0) for k in range(len(ps)) for n in LOADS)
    print(f"400-point map (rtol {MAP_RTOL:g}): softstart {t_ours:.3f} s (best of 3, integrators built in the call), "
          f"scipy LSODA loop {t_peer:.3f} s: {t_peer / t_ours:.1f}x; largest overload difference {diff:.2e}")
    print(f"per point {1e3 * min(cpu) / len(ps):.1f} ms of CPU over a {s.t_end:g}-s window; 2 threads against 1: "
          f"{t_one / t_ours:.2f}x; integrators built (and one point) in {t_build:.3f} s")
    print(f"target {TARGET_S:g} s: {'met' if t_ours < TARGET_S else 'MISSED'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
