"""The robust start: one torque increment shared by every scenario, min-max of the worst weighted overload.

Each scenario keeps its own dynamics and starts at rest in its own holding
state, so the drum command of scenario k is r*S_k0,k + dM(t) with dM common
(the drive knows its holding pressure before the start), and the drum gets
min(command, M_k(beta_dot)). After T the command rises on at the rate limit
until it meets each scenario's characteristic, which then takes over (no
torque jump: the valve's rate limit holds at the handover too), and the
min-max runs on over ``POST_WINDOW_ROBUST_S`` after T. The NLP is ``Transcription``
with ``scenarios`` state copies; the exported profile plays exactly this.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .. import model
from ..model import LOADS
from ..modes import fastest_mode
from ..parameters import Parameters, SymbolicParameters
from ..settings import StartSettings
from .solution import OptimalStart, SharedCommand
from .solver import ipopt
from .transcription import (
    I_RATE,
    I_T,
    NP,
    NP_PHYS,
    NX,
    POST_STEP_ROBUST,
    POST_WINDOW_ROBUST_S,
    Structure,
    applied_torque,
    augmented_rhs,
    cached_transcription,
    nlp_parameters,
    post_window,
    rk4_steps,
)


@dataclass(frozen=True)
class RobustStart(SharedCommand):
    """Solution of one robust NLP: the shared increment and every scenario's own start (nominal first)."""

    starts: tuple          # one OptimalStart per scenario: its nodes, sampled like any start
    weights: tuple         # scenario weights
    T: float
    objective: float       # the worst weighted overload the optimiser planned
    status: str
    iterations: int
    solve_seconds: float
    build_seconds: float
    w: np.ndarray = field(repr=False)

    @property
    def structure(self) -> Structure:
        return self.starts[0].structure



def robust_structure(ps: list[Parameters], st: StartSettings, T: float, compiled: bool = False) -> Structure:
    """The robust NLP's structure for the scenarios ``ps`` and a start of T [s]."""
    weighted = tuple(n for n in LOADS if st.weights.get(n, 0) > 0)
    capped = tuple(n for n in LOADS if n in st.caps)
    n_post, sub = post_window(st, T, max(fastest_mode(p, closed_loop=True) for p in ps), POST_WINDOW_ROBUST_S,
                              POST_STEP_ROBUST)
    return Structure(N=st.N, M=st.M, free_T=False, n_post=n_post, post_substeps=sub, weighted=weighted,
                     capped=capped, compiled=compiled, scenarios=len(ps), saturating=True, ramp_after=True)


_ROLL: dict = {}


def _profile_roll(N: int, M: int) -> ca.Function:
    """(x0 [7], rates [1 x N], P) -> the N nodes after x0 under the torque rates (RK4, M steps each)."""
    if (N, M) not in _ROLL:
        P, x, r = ca.SX.sym("P", NP), ca.SX.sym("x", NX), ca.SX.sym("r")
        f = augmented_rhs(SymbolicParameters(P[:NP_PHYS]), saturating=True)
        step = rk4_steps(lambda q, u: f(q, u, 0.0), x, r, P[I_T] / (N * M), M)[-1]
        _ROLL[(N, M)] = ca.Function("roll", [x, r, P], [step]).mapaccum(N)  # as the saturating NLP
    return _ROLL[(N, M)]


def _nodes(p, s: Structure, tr, P, rates) -> np.ndarray:
    """Node states (n_nodes x 7, SI) of scenario ``p`` under the torque rates, handed over at T."""
    x0 = np.array(p.initial_state() + [p.r * p.S_initial])
    X = np.array(_profile_roll(s.N, s.M)(x0, rates[None, :], P))
    X = np.hstack([x0[:, None], X])
    X = np.hstack([X, np.array(tr.post_roll()(X[:, -1], P))])
    return X.T


def _worst(p, s: Structure, X, weight: float, weights: dict) -> float:
    """The weighted overload at the nodes of one scenario (a guess of the epigraph variable)."""
    flag = (np.arange(X.shape[0]) > s.N).astype(float)
    M_eff = applied_torque(X[:, 6], p.motor_drum_torque(X[:, 3]), flag, s.saturating, s.ramp_after,
                           np.minimum)
    y = model.outputs(p, X[:, :6].T, M_eff)
    ss = p.steady
    return max(weight * weights.get(n, 0.0) * float(np.max(y[n])) / ss[n] for n in s.weighted)


def solve_robust(ps: list[Parameters], weights: list[float], st: StartSettings, T: float,
                 rates: np.ndarray, X_guess: list | None = None, compiled: bool = False) -> RobustStart:
    """Solve the robust start of T [s] over the scenarios ``ps`` (nominal first) with scenario ``weights``.

    ``rates`` [N*m/s], one per interval: the initial guess of the shared torque rate (the nominal
    optimum's); each scenario's nodes start from its own roll-out of them, or from ``X_guess``.
    """
    t0 = time.perf_counter()
    s = robust_structure(ps, st, T, compiled)
    tr = cached_transcription(s)
    rate_scale = ps[0].steady["drive_torque_Nm"] / T
    Ps, Ds, x0s, lbs, ubs = [], [], [], [], []
    for k, (p, wk) in enumerate(zip(ps, weights)):
        P, D, _ = nlp_parameters(p, T, {n: wk * v for n, v in st.weights.items()}, st.torque_rate_max)
        P[I_RATE] = rate_scale  # one scale for the shared rates
        X = X_guess[k] if X_guess is not None else _nodes(p, s, tr, P, rates)
        lb = np.full((s.n_nodes, NX), -np.inf)
        ub = np.full((s.n_nodes, NX), np.inf)
        lb[:s.N + 1, 6] = st.torque_min
        lb[0] = ub[0] = X[0]
        Ps.append(P), Ds.append(D), x0s.append((X / D).ravel()), lbs.append((lb / D).ravel())
        ubs.append((ub / D).ravel())
    z0 = max(_worst(p, s, x0.reshape(s.n_nodes, NX) * D, wk, st.weights)
             for p, wk, x0, D in zip(ps, weights, x0s, Ds))
    r = st.torque_rate_max / rate_scale
    lbx = np.concatenate(lbs + [np.full(s.N, -r), [0.0]])
    ubx = np.concatenate(ubs + [np.full(s.N, r), [np.inf]])
    x0 = np.concatenate(x0s + [np.clip(rates / rate_scale, -r, r), [z0]])
    lbg, ubg = tr.g_bounds(st.caps)
    P_all = np.concatenate(Ps)
    build = time.perf_counter() - t0
    sol, stats, seconds = ipopt(tr.cold, x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=P_all)
    status = stats["return_status"]
    w = np.array(sol["x"]).ravel()
    n1 = NX * s.n_nodes
    U = w[s.n_states:s.n_states + s.N] * rate_scale
    rate = np.concatenate([U, np.full(s.n_post, st.torque_rate_max)])  # the command's rise after T
    z = float(w[-1])
    starts = tuple(OptimalStart(p=p, settings=st, structure=s, P=P, T=T,
                                X=w[k * n1:(k + 1) * n1].reshape(s.n_nodes, NX) * D, rate=rate, objective=z,
                                status=status, iterations=int(stats["iter_count"]), solve_seconds=seconds,
                                build_seconds=build, w=np.empty(0), lam_x=np.empty(0), lam_g=np.empty(0))
                   for k, (p, P, D) in enumerate(zip(ps, Ps, Ds)))
    return RobustStart(starts=starts, weights=tuple(weights), T=T, objective=z, status=status,
                       iterations=int(stats["iter_count"]), solve_seconds=seconds, build_seconds=build, w=w)
