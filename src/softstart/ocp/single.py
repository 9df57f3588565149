"""The single-start NLP: its structure, bounds and initial guess, and one solve (cold, or warm from a neighbour).

The transcription is built once per structure (``transcription.Structure``)
and reused; the verification loop around ``solve`` is ``starts``'.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from ..model import LOADS
from ..modes import fastest_mode
from ..parameters import Parameters
from ..settings import MAX_START_S, StartSettings
from .bounds import lower_bound, shortest_bound
from .solution import OptimalStart
from .solver import StartInfeasible, ipopt
from .transcription import (
    CAP_MARGIN,
    I_T,
    NX,
    POST_STEP_TABLE,
    POST_WINDOW_TABLE_S,
    Structure,
    cached_transcription,
    nlp_parameters,
    post_window,
)


def structure_of(p: Parameters, st: StartSettings, T_ref: float, knots=None, compiled: bool = False) -> Structure:
    """The NLP structure for these settings; a breakpoint table's window after T depends on T_ref."""
    free_T = st.objective == "shortest"
    weighted = () if free_T else tuple(n for n in LOADS if st.weights.get(n, 0) > 0)
    capped = tuple(n for n in LOADS if n in st.caps)
    n_post, sub = 0, 1
    if knots is not None:
        knots = tuple(sorted(set(int(k) for k in knots) | {0, st.N}))
        n_post, sub = post_window(st, T_ref, fastest_mode(p, closed_loop=True), POST_WINDOW_TABLE_S, POST_STEP_TABLE)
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


def _check_caps(p: Parameters, st: StartSettings, T: float, knots) -> None:
    """``StartInfeasible`` without a solve where the caps (as the NLP imposes them, ``CAP_MARGIN`` tighter) lie
    below the steady state itself, or, for a start that reaches the steady state at T (no table: a table hands
    over to the characteristic instead), below the lower bound of a start of T."""
    tight = {n: cap * (1 - CAP_MARGIN) for n, cap in st.caps.items()}
    if any(cap <= 1.0 for cap in tight.values()):
        raise StartInfeasible(f"the caps {st.caps} lie below the steady state itself (imposed {CAP_MARGIN:.1%} "
                              "tighter)")
    if knots is None and st.objective != "shortest":
        bound = lower_bound(p, T)
        over = [n for n, cap in tight.items() if n in bound and bound[n] > cap * (1 + 1e-6)]
        if over:
            raise StartInfeasible(f"the caps of {', '.join(over)} lie below the lower bound of a start of "
                                  f"{T:g} s")


def solve(p: Parameters, st: StartSettings, T: float | None = None, knots=None,
          warm: OptimalStart | None = None, compiled: bool = False) -> OptimalStart:
    """Solve for duration ``T`` [s] (min-max), or the shortest ``T`` (objective 'shortest').

    ``warm``: a solution of the same structure (a neighbouring T or parameter
    set) whose primal and dual values start Ipopt; of another structure, only
    its nodes serve as the initial guess. ``compiled``: the blocks compiled to C now where the disk cache
    lacks them, for studies that solve one structure many times (a first build takes 1 to 5 s); otherwise
    the cache's compiled blocks, or the virtual machine while a background build fills the cache for the
    next process (``compiled.compiled_all``). The numbers are the same either way.
    """
    T = st.T if T is None else T
    T_ref = T
    _check_caps(p, st, T, knots)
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
