"""Optimal soft start: the NLP on a parameter vector, its solution, verification and lower bound.

``solve`` solves one start (cold, or warm from a neighbouring solution);
``solve_verified`` also re-simulates the profile and refines the RK4 steps
until the verified peaks agree with the optimiser's. The transcription is
built once per structure (``transcription.Structure``) and reused.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from ..modes import fastest_mode
from ..parameters import Parameters
from ..settings import StartSettings
from ..simulation import LOADS, Trajectory
from .solution import OptimalStart, verify_settings
from .transcription import I_T, NX, Structure, cached_transcription, nlp_parameters

__all__ = ["OptimalStart", "SolverFailed", "StartInfeasible", "lower_bound", "select_knots", "solve",
           "solve_verified", "shortest_bound", "shortest_feasible", "verify_settings", "MAX_START_S",
           "VERIFY_TOL"]

VERIFY_TOL = 0.005  # a verified peak may exceed the optimiser's by at most 0.5 %
POST_WINDOW = 1.0  # [s] after the handover kept in a breakpoint table's min-max
POST_STEP = 0.5  # RK4 step times the fastest closed-loop |eigenvalue| after the handover
MAX_REFINEMENTS = 3  # times the RK4 steps per interval may be doubled to pass verification
MAX_START_S = 100.0  # longest start the optimiser is asked for [s]
INFEASIBLE = ("Infeasible_Problem_Detected", "Restoration_Failed", "Local_Infeasibility")


class StartInfeasible(RuntimeError):
    """No admissible torque profile for the requested start."""


class SolverFailed(RuntimeError):
    """Ipopt stopped without a solution for another reason (``status``)."""

    def __init__(self, message: str, status: str):
        super().__init__(message)
        self.status = status


def lower_bound(p: Parameters, T: float) -> dict[str, float]:
    """Smallest possible overload factor of each load over a start of duration T [s].

    From the log's equation the mean of S over [0, T] is
    cos(alpha)*(F_res + m*v_ss/T); the means of c*delta, of the boom force
    c_n*u and of the drive torque follow from the rope, boom and drum
    equations integrated over [0, T] (rest at 0, steady state at T). No peak
    can lie below its mean.
    """
    ss = p.steady
    mean_S = math.cos(p.alpha) * (p.F_res + p.m * ss["log_speed_m_s"] / T)
    delta0, u0 = p.S_initial / p.c, p.initial_state()[1]
    mean_cdelta = mean_S - p.b * (ss["rope_stretch_m"] - delta0) / T
    mean_boom = math.cos(p.theta) * mean_cdelta - p.b_n * (ss["boom_deflection_m"] - u0) / T
    mean_M = p.J * ss["drum_speed_rad_s"] / T + p.r * mean_S
    return {"drive_torque_Nm": mean_M / ss["drive_torque_Nm"], "rope_tension_N": mean_S / ss["rope_tension_N"],
            "boom_force_N": mean_boom / ss["boom_force_N"]}


def shortest_bound(p: Parameters, caps: dict) -> float:
    """Shortest T [s] the overload caps allow by the lower bound (0 without caps)."""
    T = 0.0
    for n, cap in caps.items():
        lb1 = lower_bound(p, 1.0)[n] - 1.0  # every bound's excess over 1 scales exactly as 1/T
        if cap > 1 and lb1 > 0:
            T = max(T, lb1 / (cap - 1.0))
    return T


def select_knots(torque: np.ndarray, K: int, forced=()) -> tuple[int, ...]:
    """K node indices whose piecewise-linear interpolation follows ``torque`` best.

    Greedy, as Douglas-Peucker: start with both ends (and the ``forced`` nodes), add
    the node farthest from the current interpolation until K are chosen.
    """
    idx = np.arange(torque.size)
    chosen = sorted({0, torque.size - 1} | {int(k) for k in forced})
    while len(chosen) < min(K, torque.size):
        dev = np.abs(torque - np.interp(idx, chosen, torque[chosen]))
        dev[chosen] = -1.0
        chosen = sorted(chosen + [int(np.argmax(dev))])
    return tuple(chosen)


def structure_of(p: Parameters, st: StartSettings, T_ref: float, knots=None, compiled: bool = False) -> Structure:
    """The NLP structure for these settings; a breakpoint table's window after T depends on T_ref."""
    free_T = st.objective == "shortest"
    weighted = () if free_T else tuple(n for n in LOADS if st.weights.get(n, 0) > 0)
    capped = tuple(n for n in LOADS if n in st.caps)
    n_post, sub = 0, 1
    if knots is not None:
        knots = tuple(sorted(set(int(k) for k in knots) | {0, st.N}))
        n_post = int(round(min(st.settle_window, POST_WINDOW) / (T_ref / st.N)))
        h = T_ref / (st.N * st.M)
        sub = max(1, math.ceil(h * fastest_mode(p, closed_loop=True) / POST_STEP))
    return Structure(N=st.N, M=st.M, free_T=free_T, knots=knots, n_post=n_post, post_substeps=sub,
                     weighted=weighted, capped=capped, compiled=compiled)


def _bounds(p: Parameters, st: StartSettings, s: Structure, D, rate_scale, T_ref):
    """Bounds: initial state, torque floor, steady state at T (not for tables), rate limit, z."""
    ss = p.steady
    lbX = np.full((NX, s.n_nodes), -np.inf)
    ubX = np.full((NX, s.n_nodes), np.inf)
    lbX[6, :s.N + 1] = st.torque_min
    x0 = np.array(p.initial_state() + [p.r * p.S_initial])
    lbX[:, 0] = ubX[:, 0] = x0
    if s.knots is None:  # the exact steady state at T
        end = {3: ss["drum_speed_rad_s"], 1: ss["boom_deflection_m"], 4: 0.0, 5: ss["log_speed_m_s"],
               6: ss["drive_torque_Nm"]}
        for i, v in end.items():
            lbX[i, s.N] = ubX[i, s.N] = v
    lbX, ubX = lbX / D[:, None], ubX / D[:, None]
    r = st.torque_rate_max / rate_scale
    z_lb, z_ub = (1e-3, MAX_START_S / T_ref) if s.free_T else (0.0, np.inf)
    n_u = len(s.groups)
    lbx = np.concatenate([lbX.ravel(order="F"), np.full(n_u, -r), [z_lb]])
    ubx = np.concatenate([ubX.ravel(order="F"), np.full(n_u, r), [z_ub]])
    return lbx, ubx


def _guess(p: Parameters, s: Structure, D, rate_scale, T_ref, warm: OptimalStart | None):
    """Initial guess: the ``warm`` solution's nodes, or smooth speed ramps to the steady state."""
    T, N, ss = T_ref, s.N, p.steady
    if warm is not None and warm.N == N:
        X = warm.X[:N + 1].T
        U = np.array([np.mean(warm.rate[ks]) for ks in s.groups])
        z = warm.T / T_ref if s.free_T else max(1.0, float(np.max(list(warm.planned_overload().values()))))
    else:
        tau = np.linspace(0.0, 1.0, N + 1)
        x0 = p.initial_state()
        speed = 3 * tau ** 2 - 2 * tau ** 3  # smooth 0 -> 1
        travel = (tau ** 3 - 0.5 * tau ** 4) * T  # integral of speed
        delta0, delta_T = p.S_initial / p.c, ss["rope_stretch_m"]
        x = ss["log_speed_m_s"] * travel
        delta = delta0 + (delta_T - delta0) * tau
        beta = (x / math.cos(p.alpha) + delta) / p.r
        u = x0[1] + (ss["boom_deflection_m"] - x0[1]) * tau
        M0 = p.r * p.S_initial
        M = M0 + (ss["drive_torque_Nm"] - M0) * tau
        X = np.vstack([beta, u, x, ss["drum_speed_rad_s"] * speed, np.zeros_like(tau),
                       ss["log_speed_m_s"] * speed, M])
        U = np.diff(M)[[ks[0] for ks in s.groups]] / (T / N)
        z = 1.0 if s.free_T else 1.0 + 2 * (lower_bound(p, T)["rope_tension_N"] - 1)
    if s.n_post:  # after the handover: roll the characteristic forward with RK4
        P_T = nlp_parameters(p, T, {})[0]
        X = np.hstack([X, np.array(cached_transcription(s).post_roll()(X[:, -1], P_T))])
    return np.concatenate([(X / D[:, None]).ravel(order="F"), U / rate_scale, [z]])


def ipopt(solver, **args):
    """(solution, stats, seconds) of one Ipopt call; ``StartInfeasible`` or ``SolverFailed`` if it has none."""
    t0 = time.perf_counter()
    sol = solver(**args)
    seconds = time.perf_counter() - t0
    stats = solver.stats()
    status = stats["return_status"]
    if status in INFEASIBLE:
        raise StartInfeasible(f"Ipopt: {status}")
    if not stats["success"]:
        raise SolverFailed(f"Ipopt stopped with status {status} after {stats['iter_count']} iterations", status)
    return sol, stats, seconds


def solve(p: Parameters, st: StartSettings, T: float | None = None, knots=None,
          warm: OptimalStart | None = None, compiled: bool = False) -> OptimalStart:
    """Solve for duration ``T`` [s] (min-max), or the shortest ``T`` (objective 'shortest').

    ``warm``: a solution of the same structure (a neighbouring T or parameter
    set) whose primal and dual values start Ipopt; of another structure, only
    its nodes serve as the initial guess. ``compiled``: the blocks as compiled C, for
    studies that solve one structure many times (a first build compiles for about 2 s).
    """
    T = st.T if T is None else T
    T_ref = T
    if st.objective == "shortest":
        T_ref = max(T, shortest_bound(p, st.caps))
        if T_ref > MAX_START_S:
            raise StartInfeasible(f"the caps {st.caps} need a start longer than {MAX_START_S:g} s by the "
                                  "lower bound alone")
    t0 = time.perf_counter()
    s = structure_of(p, st, T_ref, knots, compiled)
    tr = cached_transcription(s)
    P, D, rate_scale = nlp_parameters(p, T_ref, st.weights)
    lbx, ubx = _bounds(p, st, s, D, rate_scale, T_ref)
    lbg, ubg = tr.g_bounds(st.caps)
    build = time.perf_counter() - t0
    args = dict(lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=P)
    if warm is not None and warm.structure == s:
        solver = tr.warm
        args.update(x0=warm.w, lam_x0=warm.lam_x, lam_g0=warm.lam_g)
    else:
        solver = tr.cold
        args["x0"] = _guess(p, s, D, rate_scale, T_ref, warm)
    sol, stats, seconds = ipopt(solver, **args)
    status = stats["return_status"]
    w = np.array(sol["x"]).ravel()
    nX = NX * s.n_nodes
    X = w[:nX].reshape(s.n_nodes, NX) * D
    U = w[nX:nX + len(s.groups)] * rate_scale
    rate = np.zeros(s.n_nodes - 1)
    for g, ks in enumerate(s.groups):
        rate[ks] = U[g]
    z = float(w[-1])
    T_sol = z * T_ref if s.free_T else T
    P_sol = P.copy()
    P_sol[I_T] = T_sol
    return OptimalStart(p=p, settings=st, structure=s, P=P_sol, T=T_sol, X=X, rate=rate, objective=z,
                        status=status, iterations=int(stats["iter_count"]), solve_seconds=seconds,
                        build_seconds=build, w=w, lam_x=np.array(sol["lam_x"]).ravel(),
                        lam_g=np.array(sol["lam_g"]).ravel())


def shortest_feasible(p: Parameters, st: StartSettings) -> float:
    """Shortest start [s] the motor envelope allows, ignoring the overload objective."""
    return solve(p, replace(st, objective="shortest"), T=st.T).T


def solve_verified(p: Parameters, st: StartSettings, T: float | None = None, knots: int | None = None,
                   warm: OptimalStart | None = None,
                   compiled: bool = False) -> tuple[OptimalStart, Trajectory, list[str], bool]:
    """Solve, re-simulate and refine until verified: (solution, trajectory, refinement notes, within).

    If a verified peak exceeds the optimiser's own by more than 0.5 %, the
    problem is solved again with twice the RK4 steps per interval (up to
    ``MAX_REFINEMENTS`` times). ``knots``: restrict the torque to that many
    linear breakpoints (PLC ramp blocks), placed where the ``warm`` solution's
    torque bends most (``select_knots``), their torques optimised again.
    """
    idx = select_knots(warm.torque, knots) if knots is not None else None
    sol = solve(p, st, T, knots=idx, warm=warm, compiled=compiled)
    notes = []
    for _ in range(MAX_REFINEMENTS + 1):
        tr = sol.verify()
        planned = sol.planned_overload()
        worst = max((tr.overload(n) / planned[n] - 1.0, n) for n in LOADS if st.weights.get(n, 0) > 0
                    or n in st.caps)
        within = worst[0] <= VERIFY_TOL
        if within:
            break
        if len(notes) == MAX_REFINEMENTS:
            notes.append(f"verified {worst[1]} peak still {100 * worst[0]:.2f}% above the optimiser's after "
                         f"{MAX_REFINEMENTS} refinements: the reported (verified) overloads stand; try more "
                         "intervals (start.N)")
            break
        notes.append(f"verified {worst[1]} peak {100 * worst[0]:.2f}% above the optimiser's with "
                     f"M = {st.M}; refined to M = {2 * st.M}")
        st = replace(st, M=2 * st.M)
        try:
            sol = solve(p, st, sol.T, knots=idx, warm=sol, compiled=compiled)
        except (StartInfeasible, SolverFailed):
            sol = solve(p, st, sol.T, knots=idx, compiled=compiled)  # the warm start can mislead Ipopt: once more from the smooth guess
    return sol, tr, notes, within
