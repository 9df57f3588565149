"""Direct multiple shooting of the start, on a parameter vector: built once per structure.

The drive torque M [N*m] is a state whose rate (piecewise constant on N
intervals) is the control, so M is continuous and piecewise linear. Each
interval is integrated by M fixed RK4 steps; the path constraints (motor
envelope, overload epigraph and caps, log not sliding back) hold at every RK4
step, not only at the nodes.

Everything that is a *value* is an ``nlpsol`` parameter or a bound: the
physical parameters (``parameters.VECTOR``), the start time (or its reference
for the shortest start), the weights, the steady state and the scaling are in
``p``; the caps, the torque floor, the rate limit, the initial and the steady
state are bounds. Only the *structure* (N, M, objective, knots, which loads are
weighted or capped, the window after the handover) defines a transcription, so
``cached_transcription(key)`` builds each one once per process and a sweep re-solves
it with new values.

A breakpoint table (``knots``) shares one rate between consecutive knots and,
instead of the steady state at T, hands over with a continuous torque and keeps
the min-max for ``n_post`` intervals after T under the characteristic.

A robust start (``scenarios`` > 1) copies the states once per scenario, each
with its own parameter vector (the NLP's ``p`` is NP x scenarios, column by
column), and shares the torque rates and the epigraph variable: the torque
increment over each scenario's holding torque is common. After T the command
of each scenario goes on rising at the rate limit and the motor gives
min(command, characteristic) (``ramp_after``): the characteristic takes over
where the command meets it, without a jump, exactly as the exported profile
plays; the min-max runs on over the window after T.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .. import interrupts, model
from ..parameters import DERIVED, VECTOR, Parameters, SymbolicParameters
from ..simulation import LOADS
from .blocks import Block, structured_nlp

NX = 7  # [beta, u, x, beta_dot, u_dot, x_dot, M]
REG = 1e-6  # weight of the smoothing term on the (scaled) torque rate
CAP_MARGIN = 1e-3  # caps are imposed 0.1 % tighter, so that verified peaks meet them
# MUMPS, sequential, fixed options and a fixed initial guess: the same input gives the same iterates
#: after the handover the min-max runs on over a window [s], in RK4 steps of at most step/|fastest closed-loop eigenvalue|
# a breakpoint table's: a step of 1/|eigenvalue| (0.5 before issue 16) halves the RK4 sub-steps after T and cuts a
# table's solve by a quarter; the verified overloads of the 8-, 11- and 32-point tables of the paper at T = 0.72
# and 1 s stay the same to 1e-6 (relative), and the verification loop still checks every table
POST_WINDOW_TABLE_S, POST_STEP_TABLE = 1.0, 1.0
POST_WINDOW_ROBUST_S, POST_STEP_ROBUST = 0.5, 1.5  # the robust start's


def post_window(st, T: float, omega: float, window_s: float, step: float) -> tuple[int, int]:
    """(intervals after the handover, RK4 substeps each) for a start of T [s] and the fastest mode omega [1/s]."""
    n_post = int(round(min(st.settle_window, window_s) / (T / st.N)))
    return n_post, max(1, math.ceil(T / (st.N * st.M) * omega / step))


IPOPT_OPTIONS = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.max_iter": 500,
                 "ipopt.tol": 1e-8, "ipopt.linear_solver": "mumps", "ipopt.mu_strategy": "adaptive"}
# a warm start from a neighbouring solution: primal and dual values, and a looser tolerance. Measured
# along the paper's front (benchmarks/bench_pareto.py): the warm start alone saves no iterations
# (22 a point against 21 cold); with tol 1e-6 it takes about 12, the objective within 3e-4 (relative)
# of a cold solve to 1e-8.
WARM_OPTIONS = {"ipopt.warm_start_init_point": "yes", "ipopt.tol": 1e-6,
                "ipopt.warm_start_bound_push": 1e-6, "ipopt.warm_start_bound_frac": 1e-6,
                "ipopt.warm_start_slack_bound_push": 1e-6, "ipopt.warm_start_slack_bound_frac": 1e-6,
                "ipopt.warm_start_mult_bound_push": 1e-6}

# a robust start (several scenarios): AMD ordering with quasi-dense row detection factored its KKT
# systems fastest of MUMPS's orderings on the paper's 9 scenarios, and tol 1e-6 saves a third of the
# iterations of tol 1e-8 for a relative change of the objective below 1e-4 (issue 9's closing note)
ROBUST_OPTIONS = {"ipopt.mumps_pivot_order": 6, "ipopt.tol": 1e-6}

# layout of the NLP parameter vector
NP_PHYS = len(VECTOR) + len(DERIVED)
I_T = NP_PHYS                          # T [s] (min-max) or T_ref [s] (shortest)
I_W = I_T + 1                          # weights, in LOADS order
I_SS = I_W + len(LOADS)                # steady drive torque, rope tension, boom force, log speed
I_D = I_SS + 4                         # scales of the 7 states
I_RATE = I_D + NX                      # scale of the torque rate
I_RMAX = I_RATE + 1                    # the command's rate after T [N*m/s] (``ramp_after``)
NP = I_RMAX + 1


@dataclass(frozen=True)
class Structure:
    """What defines one NLP; everything else is a value."""

    N: int
    M: int
    free_T: bool                       # shortest start: z = T/T_ref is a variable
    knots: tuple | None = None         # node indices of a breakpoint table (None: a free rate per interval)
    n_post: int = 0                    # intervals after the handover (breakpoint tables)
    post_substeps: int = 1             # RK4 sub-steps per step there (the characteristic's fast pole)
    weighted: tuple = ("rope_tension_N", "boom_force_N")  # loads in the min-max (none for the shortest start)
    capped: tuple = ()
    compiled: bool = False             # blocks compiled now where the disk cache lacks them (studies that solve
                                       # many times); else from the cache, or built there for the next process
    scenarios: int = 1                 # state copies sharing the rates and z (robust start)
    saturating: bool = False           # the motor gives min(command, characteristic), the command may exceed it
    ramp_after: bool = False           # no steady state at T: the command rises on at the rate limit (robust)

    @property
    def n_lead(self) -> int:
        """Path terms before the epigraph terms: envelope (unless saturating), log speed."""
        return (not self.saturating) + 1

    @property
    def groups(self) -> list[list[int]]:
        """Intervals sharing one torque rate: one group between knots, else one each."""
        if self.knots is None:
            return [[k] for k in range(self.N)]
        return [list(range(a, b)) for a, b in zip(self.knots[:-1], self.knots[1:])]

    @property
    def n_nodes(self) -> int:
        return self.N + self.n_post + 1

    @property
    def n_states(self) -> int:
        """State variables of the NLP: every scenario's nodes."""
        return NX * self.n_nodes * self.scenarios


def rk4_steps(f, x, u, h, n):
    """States after each of ``n`` RK4 steps of size ``h`` of ``dx/dt = f(x, u)`` (SX).

    ``f`` is traced once into a CasADi Function of (x, u and the symbols it closes over), whose every stage is
    then an inlined call: the same graph, bit for bit, several times faster than running ``f`` in Python for
    each of the 4 n stages (a table's transcription: 0.19 s -> 0.07 s)."""
    xs, us = ca.SX.sym("x", x.numel()), ca.SX.sym("u", ca.SX(u).numel())
    rhs = f(xs, us)
    free = [v for v in ca.symvar(rhs) if not (ca.depends_on(v, xs) or ca.depends_on(v, us))]
    closed = ca.vertcat(*free) if free else ca.SX(0, 1)
    F = ca.Function("rhs", [xs, us, closed], [rhs])
    out = []
    for _ in range(n):
        k1 = F(x, u, closed)
        k2 = F(x + h / 2 * k1, u, closed)
        k3 = F(x + h / 2 * k2, u, closed)
        k4 = F(x + h * k3, u, closed)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(x)
    return out


def augmented_rhs(p, saturating: bool = False, ramp_after: bool = False):
    """(q[7], rate, handover) -> dq/dt: the torque is the state q[6] (at most the characteristic if
    ``saturating``), or the characteristic after T; with ``ramp_after`` the command q[6] rises on after T at
    the rate it is given and the motor gives min(command, characteristic) throughout."""
    def f(q, rate, flag):
        M_eff = applied_torque(q[6], p.motor_drum_torque(q[3]), flag, saturating, ramp_after)
        return ca.vertcat(model.ode(p, q[:6], M_eff), rate if ramp_after else (1 - flag) * rate)
    return f


def applied_torque(command, char, flag, saturating: bool, ramp_after: bool, fmin=ca.fmin):
    """The torque the drum gets from the command and the characteristic, with ``flag`` 1 after T (CasADi, or
    numpy with ``fmin=np.minimum``): the one rule of the dynamics, the path terms and the sampled plan."""
    applied = fmin(command, char) if saturating else command
    return applied if ramp_after else (1 - flag) * applied + flag * char


def load_of(p, x):
    """The loads of ``LOADS`` at the augmented state ``x`` (torque in x[6])."""
    return {"drive_torque_Nm": x[6], "rope_tension_N": model.outputs(p, x, x[6])["rope_tension_N"],
            "boom_force_N": p.c_n * x[1]}


class Transcription:
    """The NLP of one ``Structure``, with its Ipopt solvers (cold and warm-started)."""

    def __init__(self, s: Structure):
        self.s = s
        P = ca.SX.sym("P", NP)
        self._p_sym = P
        self._functions: dict = {}
        nX = s.n_states
        self.n_u = len(s.groups)
        self.nw = nX + self.n_u + 1
        blocks = [self._interval_block(P, handover=False)]
        if s.n_post:
            blocks.append(self._interval_block(P, handover=True))
        if s.knots is not None:
            blocks.append(self._handover_block(P))
        self.blocks = blocks
        w, p = ca.SX.sym("w", self.nw), ca.SX.sym("p", NP * s.scenarios)
        U, z = w[nX:nX + self.n_u], w[-1]
        f_fun = ca.Function("f", [w, p], [z + REG * ca.sumsqr(U) / self.n_u])
        nlp, derivs = structured_nlp(self.nw, ca.MX.sym("p", NP * s.scenarios), blocks, f_fun, "softstart_ocp",
                                     compile_blocks=s.compiled, p_rows=NP if s.scenarios > 1 else None)
        self.ng = nlp["g"].numel()
        self.lbg, self.ubg = self._g_bounds()
        cold = dict(IPOPT_OPTIONS, **(ROBUST_OPTIONS if s.scenarios > 1 else {}))
        self.cold = interrupts.interruptible(ca.nlpsol, "softstart_ocp", "ipopt", nlp, dict(cold, **derivs))
        self.warm = interrupts.interruptible(ca.nlpsol, "softstart_ocp_warm", "ipopt", nlp,
                                             dict(IPOPT_OPTIONS, **WARM_OPTIONS, **derivs))

    def sampler(self, refine: int = 1) -> ca.Function:
        """(nodes 7 x n_nodes, rates, P) -> states at every RK4 step (``refine`` times finer), SI."""
        key = ("sampler", refine)
        if key not in self._functions:
            s, P = self.s, self._p_sym
            p = SymbolicParameters(P[:NP_PHYS])
            f = augmented_rhs(p, s.saturating, s.ramp_after)
            x, r = ca.SX.sym("x", NX), ca.SX.sym("r")
            h = P[I_T] / (s.N * s.M * refine)
            parts = []
            for flag, k, n in ((0.0, 1, s.N), (1.0, s.post_substeps, s.n_post)):
                if n:
                    steps = rk4_steps(lambda q, u, flag=flag: f(q, u, flag), x, r, h / k, s.M * refine * k)
                    one = ca.Function("steps", [x, r, P], [ca.horzcat(*steps[k - 1::k])])
                    parts.append((one.map(n), n))
            X, R = ca.MX.sym("X", NX, s.n_nodes), ca.MX.sym("R", 1, s.N + s.n_post)
            Pm = ca.MX.sym("P", NP)
            out, k0 = [], 0
            for F, n in parts:
                out.append(F(X[:, k0:k0 + n], R[:, k0:k0 + n], Pm))
                k0 += n
            self._functions[key] = ca.Function("sample", [X, R, Pm], [ca.horzcat(*out)])
        return self._functions[key]

    def post_roll(self) -> ca.Function:
        """(node state at T [7], P) -> the n_post nodes after it under the characteristic (RK4), SI."""
        if "post_roll" not in self._functions:
            s, P = self.s, self._p_sym
            f = augmented_rhs(SymbolicParameters(P[:NP_PHYS]), s.saturating, s.ramp_after)
            x = ca.SX.sym("x", NX)
            h = P[I_T] / (s.N * s.M * s.post_substeps)
            rate = P[I_RMAX] if s.ramp_after else 0.0
            step = rk4_steps(lambda q, u: f(q, u, 1.0), x, rate, h, s.M * s.post_substeps)[-1]
            one = ca.Function("post_step", [x, P], [step])
            self._functions["post_roll"] = one.mapaccum(s.n_post)
        return self._functions["post_roll"]

    # --- blocks -----------------------------------------------------------------
    def _path_terms(self, p, P, x, z, flag):
        """[envelope margin, log speed, (drum speed,) epigraph terms, capped overloads] at one RK4 step."""
        s = self.s
        ss = {"drive_torque_Nm": P[I_SS], "rope_tension_N": P[I_SS + 1], "boom_force_N": P[I_SS + 2]}
        char = p.motor_drum_torque(x[3])
        x = ca.vertcat(x[:6], applied_torque(x[6], char, flag, s.saturating, s.ramp_after))
        loads = load_of(p, x)
        terms = [] if s.saturating else [(char - x[6]) / ss["drive_torque_Nm"]]
        terms.append(x[5] / P[I_SS + 3])
        terms += [z - P[I_W + LOADS.index(n)] * loads[n] / ss[n] for n in s.weighted]
        terms += [loads[n] / ss[n] for n in s.capped]
        return terms

    def _interval_block(self, P, handover: bool) -> Block:
        """(x_k, x_k+1, [rate,] z) -> [defect; path terms] of one shooting interval."""
        s = self.s
        xk, xn, z = ca.SX.sym("xk", NX), ca.SX.sym("xn", NX), ca.SX.sym("z")
        u = ca.SX(0) if handover else ca.SX.sym("u")
        p = SymbolicParameters(P[:NP_PHYS])
        D = P[I_D:I_D + NX]
        h = (z * P[I_T] if s.free_T else P[I_T]) / (s.N * s.M)
        flag = 1.0 if handover else 0.0
        k = s.post_substeps if handover else 1
        f = augmented_rhs(p, s.saturating, s.ramp_after)
        rate = P[I_RMAX] if handover and s.ramp_after else u * P[I_RATE]
        steps = rk4_steps(lambda x, r: f(x, r, flag), D * xk, rate, h / k, s.M * k)
        path = []
        for xj in steps[k - 1:-1:k] + [D * xn]:  # every profile RK4 step; the last is the next node
            path += self._path_terms(p, P, xj, z, flag)
        v = ca.vertcat(xk, xn, z) if handover else ca.vertcat(xk, xn, u, z)
        phi = ca.Function("post" if handover else "interval", [v, P], [ca.vertcat(xn - steps[-1] / D, *path)])
        # global indices of each instance's variables, scenario by scenario
        nX, first = s.n_states, (s.N if handover else 0)
        count = s.n_post if handover else s.N
        ks = np.arange(first, first + count)
        cols = [NX * ks + i for i in range(NX)] + [NX * (ks + 1) + i for i in range(NX)]
        if not handover:
            group_of = np.empty(s.N, dtype=int)
            for g, members in enumerate(s.groups):
                group_of[members] = g
            cols.append(nX + group_of)
        cols.append(np.full(count, self.nw - 1))
        shift = np.array([NX * s.n_nodes] * (2 * NX) + ([] if handover else [0]) + [0])
        return self._per_scenario(phi, np.vstack(cols), shift)

    def _per_scenario(self, phi, idx: np.ndarray, shift: np.ndarray) -> Block:
        """The block's instances for every scenario: row i of the indices moves by ``shift[i]`` from one
        scenario to the next (states by a scenario's nodes; rates and z are shared);
        each scenario reads its own parameter column."""
        S = self.s.scenarios
        if S == 1:
            return Block(phi, idx)
        return Block(phi, np.hstack([idx + k * shift[:, None] for k in range(S)]),
                     np.repeat(np.arange(S), idx.shape[1]))


    def _handover_block(self, P) -> Block:
        """The profile ends on the characteristic: the torque is continuous at T."""
        s = self.s
        v = ca.SX.sym("v", 2)  # scaled drum speed and torque at node N
        p = SymbolicParameters(P[:NP_PHYS])
        D = P[I_D:I_D + NX]
        g = (p.motor_drum_torque(D[3] * v[0]) - D[6] * v[1]) / P[I_SS]
        idx = np.array([[NX * s.N + 3], [NX * s.N + 6]])
        return self._per_scenario(ca.Function("handover", [v, P], [g]), idx, np.array([NX * s.n_nodes] * 2))

    def _g_bounds(self):
        s = self.s
        per_step_lb = [0.0] * s.n_lead + [0.0] * len(s.weighted) + [-np.inf] * len(s.capped)
        lbs, ubs = [], []
        for b in self.blocks:
            name = b.phi.name()
            if name == "handover":
                lbs.append(np.zeros(b.n))
                ubs.append(np.zeros(b.n))
                continue
            lb = np.concatenate([np.zeros(NX), np.tile(per_step_lb, s.M)])
            ub = np.concatenate([np.zeros(NX), np.full(lb.size - NX, np.inf)])
            lbs.append(np.tile(lb, b.n))
            ubs.append(np.tile(ub, b.n))
        return np.concatenate(lbs), np.concatenate(ubs)

    def g_bounds(self, caps: dict) -> tuple[np.ndarray, np.ndarray]:
        """Constraint bounds with the caps (overload factors) in place."""
        s = self.s
        ubg = self.ubg.copy()
        row = 0
        n_lead = s.n_lead
        n_step = n_lead + len(s.weighted) + len(s.capped)
        for b in self.blocks:
            if b.phi.name() != "handover":
                for j, n in enumerate(s.capped):
                    col = n_lead + len(s.weighted) + j
                    for i in range(b.n):
                        base = row + i * b.ng + NX + col
                        ubg[base:base + s.M * n_step:n_step] = caps[n] * (1 - CAP_MARGIN)
            row += b.n * b.ng
        return self.lbg, ubg


_CACHE: dict[Structure, Transcription] = {}


def cached_transcription(s: Structure) -> Transcription:
    """The transcription of ``s``, built on first use and kept for the process."""
    if s not in _CACHE:
        _CACHE[s] = Transcription(s)
    return _CACHE[s]


def clear_cache() -> None:
    """Forget every built transcription (benchmarks time construction this way)."""
    _CACHE.clear()


def nlp_parameters(p: Parameters, T_ref: float, weights: dict,
                   rate_after: float = 0.0) -> tuple[np.ndarray, np.ndarray, float]:
    """(NLP parameter vector, state scales, rate scale [N*m/s]) for ``p`` and T_ref [s]; ``rate_after``: the
    command's rate after T [N*m/s] where the structure has ``ramp_after``."""
    ss = p.steady
    D = model.state_scales(p, T_ref)
    rate_scale = ss["drive_torque_Nm"] / T_ref
    P = np.concatenate([p.vector(), [T_ref], [weights.get(n, 0.0) for n in LOADS],
                        [ss["drive_torque_Nm"], ss["rope_tension_N"], ss["boom_force_N"], ss["log_speed_m_s"]],
                        D, [rate_scale, rate_after]])
    return P, D, rate_scale
