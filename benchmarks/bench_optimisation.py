"""Optimal-control solve: softstart against rockit on the same transcription.

Both solve the min-max start of problems/paper.yaml (T from the file) by
multiple shooting with N intervals of M RK4 steps, the torque a state whose
rate is the control, the same bounds, path constraints at every integrator
step, the same terminal steady state, the same state scaling and the same
Ipopt options (MUMPS). Timed end to end as a user experiences it: building
the problem (rockit's transcription) plus the solve. softstart is timed cold
(its transcription cache cleared, so the build is included) twice: the solve
alone, and ``problem.optimise()`` as the API gives it (solve plus verification
by re-simulation), with the compiled blocks from the disk cache (as after a first
run on the machine, whose misses ``build_queue`` compiles) and in CasADi's virtual
machine (``SOFTSTART_JIT=0``). rockit (rockit-meco) is a benchmark-only dependency:
pip install rockit-meco.
Usage: python benchmarks/bench_optimisation.py [N]
"""

from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path

import casadi as ca
from rockit import MultipleShooting, Ocp

from softstart import model, ocp
from softstart.ocp.compiled import build_queue
from softstart.ocp.transcription import IPOPT_OPTIONS as IPOPT
from softstart.ocp.transcription import REG, clear_cache
from softstart.problem import load
from softstart.simulation import clear_cache as clear_simulators

ROOT = Path(__file__).resolve().parents[1]


def solve_softstart(p, st):
    clear_cache()
    t0 = time.perf_counter()
    sol = ocp.solve(p, st)
    return time.perf_counter() - t0, sol.objective, sol.iterations, sol.solve_seconds


def optimise_softstart(problem):
    clear_cache()
    clear_simulators()
    t0 = time.perf_counter()
    v = problem.optimise()
    return time.perf_counter() - t0, v.solution.objective, v.solution.iterations, v.solution.solve_seconds


def solve_rockit(p, st):
    t0 = time.perf_counter()
    ss, T, N = p.steady, st.T, st.N
    D = model.state_scales(p, T)
    oc = Ocp(T=T)
    q = [oc.state(scale=float(d)) for d in D[:6]]
    M = oc.state(scale=float(D[6]))
    rate = oc.control(scale=ss["drive_torque_Nm"] / T)
    s = oc.variable()
    qv = ca.vertcat(*q)
    f = model.ode(p, qv, M)
    for i in range(6):
        oc.set_der(q[i], f[i])
    oc.set_der(M, rate)
    x0 = p.initial_state()
    for i in range(6):
        oc.subject_to(oc.at_t0(q[i]) == x0[i])
    oc.subject_to(oc.at_t0(M) == p.r * p.S_initial)
    for i, key in ((3, "drum_speed_rad_s"), (1, "boom_deflection_m"), (5, "log_speed_m_s")):
        oc.subject_to(oc.at_tf(q[i]) == ss[key])
    oc.subject_to(oc.at_tf(q[4]) == 0)
    oc.subject_to(oc.at_tf(M) == ss["drive_torque_Nm"])
    r = st.torque_rate_max
    oc.subject_to(-r <= (rate <= r))
    out = model.outputs(p, qv, M)
    grid = {"grid": "integrator", "include_first": False}
    oc.subject_to(M >= st.torque_min, **grid)
    oc.subject_to((p.motor_drum_torque(q[3]) - M) / ss["drive_torque_Nm"] >= 0, **grid)
    oc.subject_to(q[5] / ss["log_speed_m_s"] >= 0, **grid)
    for n, w in st.weights.items():
        if w > 0:
            oc.subject_to(s - w * out[n] / ss[n] >= 0, **grid)
    oc.add_objective(s + REG * oc.sum((rate / (ss["drive_torque_Nm"] / T)) ** 2) / N)
    oc.set_initial(s, 1.0 + 2 * (ocp.lower_bound(p, T)["rope_tension_N"] - 1))
    oc.solver("ipopt", {**IPOPT, "expand": True})  # as rockit users are advised: SX-expanded NLP
    oc.method(MultipleShooting(N=N, M=st.M, intg="rk"))
    sol = oc.solve()
    seconds = time.perf_counter() - t0
    stats = sol.stats
    return seconds, float(sol.value(s)), stats.get("iter_count", -1), stats.get("t_wall_total", float("nan"))


def best_of(fn, repeat):
    runs = [fn() for _ in range(repeat)]
    return min(runs, key=lambda r: r[0])


def main() -> int:
    prob = load(ROOT / "problems" / "paper.yaml")
    st = prob.start
    if len(sys.argv) > 1:
        from dataclasses import replace
        st = replace(st, N=int(sys.argv[1]))
    p = prob.params
    ocp.solve(p, st)  # a first run fills the compile cache on disk, if empty (queued, then built here)
    build_queue()
    ss = best_of(lambda: solve_softstart(p, st), 5)
    api = best_of(lambda: optimise_softstart(prob), 5)
    os.environ["SOFTSTART_JIT"] = "0"
    try:
        vm = best_of(lambda: optimise_softstart(prob), 5)
    finally:
        os.environ.pop("SOFTSTART_JIT")
    rk = best_of(lambda: solve_rockit(p, st), 1)
    print(f"min-max start, T = {st.T:g} s, N = {st.N}, M = {st.M} RK4 steps, Ipopt/MUMPS; cold, end to end "
          "(problem construction + solve), best of several runs")
    for label, r in (("softstart solve", ss), ("softstart problem.optimise() (+ verification)", api),
                     ("the same, SOFTSTART_JIT=0", vm), ("rockit", rk)):
        ipopt = f"Ipopt {r[3]:.3f} s, " if math.isfinite(r[3]) else ""
        print(f"  {label + ':':48s}{r[0]:7.3f} s  ({ipopt}{r[2]} iterations)  max overload {r[1]:.6f}")
    same = math.isclose(ss[1], rk[1], rel_tol=1e-4)
    print(f"ratio rockit/softstart solve: {rk[0] / ss[0]:.1f}x; rockit/softstart optimise: {rk[0] / api[0]:.1f}x "
          f"(target >= 30x); cold optimise {api[0]:.3f} s (issue 7's target <= 0.25 s, issue 16's <= 0.15 s; "
          f"{vm[0]:.3f} s with the blocks in CasADi's virtual machine); same optimum: {same}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
