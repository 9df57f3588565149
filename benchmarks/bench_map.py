"""Robustness map: one profile on 400 points, softstart's mapped CVODES against scipy LSODA in a Python loop.

The profile is the nominal optimal start of problems/paper_robust.yaml (T = 1 s), played as an increment
over each point's holding torque, on a 20 x 20 grid of log mass 300-2500 kg by f0 0.3-0.9, over
[0, T + settle window]. softstart: ``batch.Batch`` (its map settings: 2 ms samples, rtol 1e-7), the
integrators built in the timed call, the points split among the worker processes (``simulation.overloads``),
and again in this process alone (two threads, and one). Peer: ``solve_ivp(method="LSODA")`` per point, restarted
at the handover, sampled on the same grid at the same rtol. Prints the times, the ratios and the largest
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
from softstart.parallel import workers
from softstart.simulation import LOADS, Batch, clear_cache, overloads
from softstart.starts import MAP_RTOL
from softstart.starts import batch_settings as settings

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_simulation import scipy_model  # noqa: E402  the same equations in plain numpy

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 2.0


def lsoda_overloads(p, law, s):
    """Overloads of ``law`` (an increment TorqueProfile) on ``p`` by LSODA, restarted at the handover T: before T
    the profile, after it the command rising at the law's rate limit (``rate_after``), the motor giving the smaller
    of the command and its characteristic throughout."""
    f_char, _, _ = scipy_model(p)
    ca_, hold = math.cos(p.alpha), p.r * p.S_initial
    T, rate = law.T, law.rate_after or 0.0

    def command(t):
        t = np.asarray(t, dtype=float)
        return hold + np.where(t <= T, np.interp(t, law.times, law.torques), law.torques[-1] + rate * (t - T))

    def f(t, y):
        d = f_char(t, y)
        M = min(float(command(t)), p.motor_drum_torque(y[3]))
        S = p.c * (y[0] * p.r - y[2] / ca_) + p.b * (y[3] * p.r - y[5] / ca_)
        d[3] = (M - S * p.r) / p.J
        return d

    n = int(round(s.t_end / s.dt_out))
    grid = np.linspace(0.0, s.t_end, n + 1)
    g1, g2 = grid[grid <= T], grid[grid >= T]
    a = solve_ivp(f, (0.0, T), p.initial_state(), method="LSODA", t_eval=g1, rtol=s.rtol, atol=s.atol)
    b = solve_ivp(f, (T, s.t_end), a.y[:, -1], method="LSODA", t_eval=g2, rtol=s.rtol, atol=s.atol)
    peaks = {}
    for t, y in ((a.t, a.y), (b.t, b.y)):
        beta, u, x, bd, ud, xd = y
        d, dd = beta * p.r - x / ca_, bd * p.r - xd / ca_
        M = np.minimum(command(t), p.motor_drum_torque(bd))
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
        ours, errors = overloads(law, s, ps)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    assert errors == [None] * len(ps)
    t_ours = min(times)
    clear_cache()
    t0 = time.perf_counter()
    Batch(law, s).overloads(ps[:1])
    t_build = time.perf_counter() - t0
    clear_cache()
    t0 = time.perf_counter()
    Batch(law, s).overloads(ps)
    t_here = time.perf_counter() - t0
    clear_cache()
    t0 = time.perf_counter()
    Batch(law, s, threads=1).overloads(ps)
    t_one = time.perf_counter() - t0
    t0 = time.perf_counter()
    peer = [lsoda_overloads(p, law, s) for p in ps]
    t_peer = time.perf_counter() - t0
    diff = {n: max(abs(ours[n][k] / peer[k][n] - 1.0) for k in range(len(ps))) for n in LOADS}
    print(f"400-point map (rtol {MAP_RTOL:g}): softstart {t_ours:.3f} s (best of 3, integrators built in the call), "
          f"scipy LSODA loop {t_peer:.3f} s: {t_peer / t_ours:.1f}x; largest overload difference "
          + ", ".join(f"{n} {v:.2e}" for n, v in diff.items())
          + " (the torque's peak sits on the kink where the command meets the characteristic)")
    print(f"{workers()} worker processes against this process alone: {t_here / t_ours:.2f}x (2 threads, {t_here:.3f} s), "
          f"{t_one / t_ours:.2f}x (1 thread, {t_one:.3f} s); 2 threads against 1 in one process: {t_one / t_here:.2f}x; "
          f"integrators built (and one point) in {t_build:.3f} s")
    print(f"target {TARGET_S:g} s: {'met' if t_ours < TARGET_S else 'MISSED'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
