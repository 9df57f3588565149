"""The optimal start from a slack rope: a multi-phase OCP whose phase durations are free.

Phases, in the order the initial state needs them (``phases_of``):

- ``take_up``: the rope slack (no tension, the boom unloaded), the log stuck;
  it ends when the stretch reaches zero;
- ``tensioning``: the rope taut, the log held by its static resistance; it
  ends when the rope's pull along the ground reaches the breakaway force
  F_static + m*g*sin(lambda);
- ``acceleration``: the rope taut, the log moving against F0; it ends at the
  exact steady state, as the single-phase start does.

Each phase is direct multiple shooting of the augmented state [q, M] with the
torque rate piecewise constant on its own N_i intervals of M RK4 steps, the
step T_i/(N_i*M) scaled by its duration variable. The durations sum to T
(min-max), or their sum is minimised under the caps (``start.objective:
shortest``, T then the scale and first guess). Path
constraints at every RK4 step: the motor envelope, a drum that never runs
backwards, the phase's own (a slack rope, a tension that never pushes, a log
that is held, a log that does not slide back), the min-max epigraph and the
caps. The dynamics are those of ``model.rhs`` in the phase's mode, so the
verification by ``simulation.switching.HybridSimulator`` integrates the same equations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .. import interrupts
from ..model import LOADS, STATE_NAMES, rhs, rope_loads, state_scales
from ..modes import fastest_mode
from ..parameters import Parameters
from ..settings import MAX_START_S, StartSettings
from .blocks import Block, structured_nlp
from .solution import Solution
from .solver import StartInfeasible, ipopt
from .transcription import CAP_MARGIN, IPOPT_OPTIONS, NX, REG, rk4_steps

MODE = {"take_up": ("slack", "stuck"), "tensioning": ("taut", "stuck"), "acceleration": ("taut", "forward")}
PHASE_SHARE = {"take_up": 0.25, "tensioning": 0.25, "acceleration": 1.0}  # intervals per phase, times N
MIN_SHARE = 1e-3  # shortest phase, as a share of T
#: states held to the steady state at the end (boom deflection, drum speed, boom speed, log speed, torque):
#: elastically, each through the difference of two non-negative gaps whose sum is weighted by ELASTIC_WEIGHT in
#: the objective (an exact L1 penalty), so that every iterate has a feasible neighbour. A hard end condition
#: left Ipopt's first phase infeasible from most first guesses at a binding rate limit (issue 30); a gap above
#: GAP_TOL at the solution means the start cannot reach the steady state in its T
TERMINAL = (1, 3, 4, 5, 6)
ELASTIC_WEIGHT = 100.0
GAP_TOL = 1e-6
# tol 1e-7 (1e-8 before issue 16): the slack start of problems/slack_start.yaml converges in 61 iterations instead
# of 135 with the same objective to 1e-7 (relative), the unilateral start of problems/paper_unilateral.yaml in 36
# instead of 38 with its objective 5e-6 higher; the verification loop still checks every start
# max_iter 200: a solve that has not converged by then wanders (the paper's rate limit on the slack start took
# its 500 iterations, 34 s), and ``starts._by_rate_continuation`` solves it from a looser rate limit instead
# max_hessian_perturbation 1e6 (Ipopt's default 1e20): where the iterate wanders, Ipopt raised the Hessian's
# perturbation to 1e15 and MUMPS's pivoting grew with it, to seconds a factorisation: the shortest start of
# problems/slack_start.yaml from T = 0.8 s took over 150 s for 60 iterations; capped, it converges in 142
# iterations and 4.2 s
#: the RK4 step times the fastest mode's frequency, at most (per phase, at the longest the phase can last): within
#: RK4's stability (2.8 on the imaginary axis), with room
STEP_OMEGA = 2.0
PHASED_OPTIONS = {"ipopt.tol": 1e-7, "ipopt.max_iter": 200, "ipopt.max_hessian_perturbation": 1e6}
# a shortest start from a take-up of seconds (issue 30: drawn crane 1, from its min-max start at 13.2 s) took 851
# iterations to its 5.64 s; at 200 it was reported failed
SHORTEST_MAX_ITER = 1000


def phases_of(p: Parameters) -> tuple:
    """The phases the start needs: take-up only with slack, tensioning only if the log is held at rest."""
    out = []
    if p.slack > 0:
        out.append("take_up")
    S0 = 0.0 if p.slack > 0 else p.S_initial
    pull = S0 / math.cos(p.alpha) - p.m * p.g * math.sin(p.lam)
    if p.F_static - pull > 1e-9 * p.F_static:
        out.append("tensioning")
    out.append("acceleration")
    return tuple(out)


def epigraph_guess(z: float) -> float:
    """The min-max level's first guess from a simulated start's overload ``z``, rounded up to 3 decimals. Where
    the optimum is not unique (a start whose peak is the breakaway floor, issue 30), Ipopt's path from a guess
    that differs in its 10th digit ended at another optimum of the same level: a refinement of the simulated
    peaks that moved them by 1e-10 moved the slack start's drive overload by 1.4 %."""
    return math.ceil(z * 1e3) / 1e3


def breakaway_force(p: Parameters) -> float:
    """The rope's pull along the ground that breaks the log away, F_static + m*g*sin(lambda) [N]."""
    return p.F_static + p.m * p.g * math.sin(p.lam)


def surface(p, ph, x):
    """The switching function that ends phase ``ph`` (take-up or tensioning) at the augmented state ``x``, scaled;
    zero on the surface."""
    if ph == "take_up":
        return (x[0] * p.r - x[2] / math.cos(p.alpha)) / max(p.slack, 1e-3)
    S = phase_loads(p, x, MODE[ph])[0]["rope_tension_N"]
    return (S / math.cos(p.alpha) - breakaway_force(p)) / p.steady["rope_tension_N"]


def guard_terms(p, ph, x, loads, delta, D, envelope: bool = True) -> list:
    """Path terms (each >= 0) at one step of phase ``ph``: the motor envelope (unless the drum gets
    min(command, characteristic): ``envelope=False``), a drum that never runs backwards, then the phase's own: a
    slack rope, a tension that never pushes, a log that is held, a log that does not slide back. ``D``: the state
    scales."""
    ss = p.steady
    terms = [(p.motor_drum_torque(x[3]) - x[6]) / ss["drive_torque_Nm"]] if envelope else []
    terms.append(x[3] / D[3])
    if ph == "take_up":
        terms.append(-delta / max(p.slack, 1e-3))
    else:
        terms.append(loads["rope_tension_N"] / ss["rope_tension_N"])
    if ph == "tensioning":
        terms.append((breakaway_force(p) - loads["rope_tension_N"] / math.cos(p.alpha)) / ss["rope_tension_N"])
    if ph == "acceleration":
        terms.append(x[5] / ss["log_speed_m_s"])
    return terms


def phase_loads(p, x, mode):
    """({load: value}, stretch delta [m]) at the augmented state x (torque in x[6]) in a mode."""
    S, _, delta, _ = rope_loads(p, x, mode[0])
    return {"drive_torque_Nm": x[6], "rope_tension_N": S, "boom_force_N": p.c_n * x[1]}, delta


@dataclass(frozen=True)
class PhasedStart(Solution):
    """Solution of the multi-phase start: nodes, torque rates, phase durations [s]."""

    p: Parameters
    settings: StartSettings
    phases: tuple
    counts: tuple            # intervals of each phase
    durations: tuple         # [s]
    X: np.ndarray = field(repr=False)      # nodes x 7, SI
    rate: np.ndarray = field(repr=False)   # torque rate per interval [N*m/s]
    objective: float
    status: str
    iterations: int
    solve_seconds: float
    M: int
    terminal_gap: tuple = ()  # the end's distance from the steady state in TERMINAL's states, scaled
    Ms: tuple = ()            # RK4 steps per interval of each phase (default: M in every phase)
    _planned: dict = field(default_factory=dict, repr=False, compare=False)  # planned_overload, once

    @property
    def T(self) -> float:
        return float(sum(self.durations))

    @property
    def t(self) -> np.ndarray:
        """Node times [s]: each phase's nodes evenly spaced over its duration."""
        out = [0.0]
        for n, d in zip(self.counts, self.durations):
            out += list(out[-1] + d * np.arange(1, n + 1) / n)
        return np.array(out)

    @property
    def n_profile_nodes(self) -> int:
        return self.X.shape[0]

    @property
    def phase_ends(self) -> list:
        """End time of each phase [s]."""
        return list(np.cumsum(self.durations))

    def sample(self) -> tuple[np.ndarray, dict]:
        """The optimiser's own trajectory at every RK4 step: (t [s], {load: values})."""
        ts, Xs = [np.zeros(1)], [self.X[:1]]
        k0, t0 = 0, 0.0
        Ms = self.Ms or (self.M,) * len(self.phases)
        for ph, n_i, d, M in zip(self.phases, self.counts, self.durations, Ms):
            x, r = ca.SX.sym("x", NX), ca.SX.sym("r")
            h = d / (n_i * M)
            steps = ca.Function("steps", [x, r], [ca.horzcat(*rk4_steps(_augmented(self.p, MODE[ph]), x, r, h,
                                                                         M))]).map(n_i)
            Xs.append(np.array(steps(self.X[k0:k0 + n_i].T, self.rate[None, k0:k0 + n_i])).T)
            ts.append(t0 + h * np.arange(1, n_i * M + 1))
            k0, t0 = k0 + n_i, t0 + d
        modes = [MODE[self.phases[0]]] + [MODE[ph] for ph, n_i, M in zip(self.phases, self.counts, Ms)
                                          for _ in range(n_i * M)]
        X = np.vstack(Xs)
        ys = {n: np.empty(X.shape[0]) for n in LOADS}
        for i, (xi, mode) in enumerate(zip(X, modes)):
            loads, _ = phase_loads(self.p, xi, mode)
            for n in LOADS:
                ys[n][i] = loads[n]
        return np.concatenate(ts), ys



def _augmented(p, mode):
    def f(x, rate):
        return ca.vertcat(rhs(p, x[:6], x[6], mode), rate)
    return f


class PhasedTranscription:
    """The multi-phase NLP of one problem (numbers baked in: it serves one problem and T)."""

    def __init__(self, p: Parameters, st: StartSettings, T: float, phases: tuple, compiled: bool = False):
        self.p, self.st, self.T, self.phases = p, st, T, phases
        self.counts = tuple(max(10, int(round(PHASE_SHARE[ph] * st.N))) for ph in phases)
        self.shortest = st.objective == "shortest"
        # RK4 steps per interval: start.M, or more where a phase as long as T (the longest a min-max start's can
        # be; a shortest start's is shorter than its first guess's T) would step past STEP_OMEGA/omega of the
        # fastest mode
        # (the boom's, on most cranes): beyond RK4's stability (h*omega about 2.8 on the imaginary axis) a step
        # multiplies a mode by up to 200, an interval's Jacobian grows by 1e9, and Ipopt's restoration failed
        # (issue 30: drawn slack cranes whose take-up and tensioning last seconds)
        omega = fastest_mode(p, closed_loop=False)
        self.Ms = tuple(max(st.M, math.ceil(T * omega / (n_i * STEP_OMEGA))) for n_i in self.counts)
        n_int = sum(self.counts)
        self.n_nodes = n_int + 1
        self.nX = NX * self.n_nodes
        self.i_U, self.i_T = self.nX, self.nX + n_int
        self.i_E = self.i_T + len(phases)  # the terminal gaps' positive and negative parts
        self.nw = self.i_E + 2 * len(TERMINAL) + 1
        ss = p.steady
        self.D = state_scales(p, T)
        self.rate_scale = ss["drive_torque_Nm"] / T
        self.ss = ss
        blocks, lbg, ubg = [], [], []
        k0 = 0
        for i, (ph, n_i, M) in enumerate(zip(phases, self.counts, self.Ms)):
            phi, lb, ub = self._interval(ph, n_i, M)
            ks = np.arange(k0, k0 + n_i)
            idx = np.vstack([NX * ks + j for j in range(NX)] + [NX * (ks + 1) + j for j in range(NX)]
                            + [self.i_U + ks, np.full(n_i, self.i_T + i), np.full(n_i, self.nw - 1)])
            blocks.append(Block(phi, idx))
            lbg.append(np.tile(lb, n_i)), ubg.append(np.tile(ub, n_i))
            k0 += n_i
            if ph != "acceleration":  # the phase ends on its switching surface
                v = ca.SX.sym("v", NX)
                blocks.append(Block(ca.Function(f"end_{ph}", [v, ca.SX.sym("p", 1)], [surface(p, ph, self.D * v)]),
                                    np.array([[NX * k0 + j] for j in range(NX)])))
                lbg.append([0.0]), ubg.append([0.0])
        nE = len(TERMINAL)
        v = ca.SX.sym("v", 3 * nE)  # the last node's terminal states, then the gaps' parts
        steady = self._steady()
        target = np.array([steady[i] for i in TERMINAL]) / self.D[list(TERMINAL)]
        blocks.append(Block(ca.Function("terminal", [v, ca.SX.sym("p", 1)],
                                        [v[:nE] - target - (v[nE:2 * nE] - v[2 * nE:])]),
                            np.array([[NX * (self.n_nodes - 1) + i] for i in TERMINAL]
                                     + [[self.i_E + k] for k in range(2 * nE)])))
        lbg.append(np.zeros(nE)), ubg.append(np.zeros(nE))
        w, pp = ca.SX.sym("w", self.nw), ca.SX.sym("p", 1)
        U = w[self.i_U:self.i_T]
        elastic = ELASTIC_WEIGHT * ca.sum1(w[self.i_E:self.i_E + 2 * nE])
        if self.shortest:  # the total duration (in units of T) is the objective
            f_fun = ca.Function("f", [w, pp], [ca.sum1(w[self.i_T:self.i_T + len(phases)])
                                               + REG * ca.sumsqr(U) / n_int + elastic])
        else:  # the durations sum to T; the min-max overload z is the objective
            v = ca.SX.sym("v", len(phases))
            blocks.append(Block(ca.Function("durations", [v, ca.SX.sym("p", 1)], [ca.sum1(v) - 1.0]),
                                np.arange(self.i_T, self.i_T + len(phases))[:, None]))
            lbg.append([0.0]), ubg.append([0.0])
            f_fun = ca.Function("f", [w, pp], [w[-1] + REG * ca.sumsqr(U) / n_int + elastic])
        nlp, derivs = structured_nlp(self.nw, ca.MX.sym("p", 1), blocks, f_fun, "softstart_phases",
                                     compile_blocks=compiled)
        self.lbg, self.ubg = np.concatenate([np.asarray(a, float) for a in lbg]), \
            np.concatenate([np.asarray(a, float) for a in ubg])
        opts = dict(IPOPT_OPTIONS, **PHASED_OPTIONS, **derivs)
        if self.shortest:
            opts["ipopt.max_iter"] = SHORTEST_MAX_ITER
        self.solver = interrupts.interruptible(ca.nlpsol, "softstart_phases", "ipopt", nlp, opts)

    def _interval(self, ph, n_i, M):
        """(block function, lower and upper bounds of its outputs) of one interval of phase ``ph`` (M RK4 steps)."""
        p, st, D, ss = self.p, self.st, self.D, self.ss
        mode = MODE[ph]
        xk, xn, u, z, Ti = (ca.SX.sym("xk", NX), ca.SX.sym("xn", NX), ca.SX.sym("u"), ca.SX.sym("z"),
                            ca.SX.sym("Ti"))
        h = Ti * self.T / (n_i * M)
        steps = rk4_steps(_augmented(p, mode), D * xk, u * self.rate_scale, h, M)
        g, lb, ub = [xn - steps[-1] / D], [np.zeros(NX)], [np.zeros(NX)]
        weighted = [] if st.objective == "shortest" else [n for n in LOADS if st.weights.get(n, 0) > 0]
        for x in steps[:-1] + [D * xn]:
            loads, delta = phase_loads(p, x, mode)
            terms = guard_terms(p, ph, x, loads, delta, D)
            n_lead = len(terms)
            terms += [z - st.weights[n] * loads[n] / ss[n] for n in weighted]
            caps = [n for n in LOADS if n in st.caps]
            terms += [loads[n] / ss[n] for n in caps]
            g.append(ca.vertcat(*terms))
            lb.append(np.concatenate([np.zeros(n_lead + len(weighted)), np.full(len(caps), -np.inf)]))
            ub.append(np.concatenate([np.full(n_lead + len(weighted), np.inf),
                                      [st.caps[n] * (1 - CAP_MARGIN) for n in caps]]))
        v = ca.vertcat(xk, xn, u, Ti, z)
        return (ca.Function(f"phase_{ph}", [v, ca.SX.sym("p", 1)], [ca.vertcat(*g)]),
                np.concatenate(lb), np.concatenate(ub))

    def bounds(self):
        p, st, D = self.p, self.st, self.D
        lbX = np.full((self.n_nodes, NX), -np.inf)
        ubX = np.full((self.n_nodes, NX), np.inf)
        lbX[:, 6] = st.torque_min
        x0 = np.array(p.initial_state() + [p.r * p.S_initial])
        lbX[0] = ubX[0] = x0
        r = st.torque_rate_max / self.rate_scale
        n_int = self.n_nodes - 1
        top = MAX_START_S / self.T if self.shortest else 1.0
        nE2 = 2 * len(TERMINAL)
        lbx = np.concatenate([(lbX / D).ravel(), np.full(n_int, -r), np.full(len(self.phases), MIN_SHARE),
                              np.zeros(nE2), [0.0]])
        ubx = np.concatenate([(ubX / D).ravel(), np.full(n_int, r), np.full(len(self.phases), top),
                              np.full(nE2, np.inf), [np.inf]])
        return lbx, ubx

    def _steady(self) -> dict:
        """The exact steady state the start ends in, by state index (SI)."""
        ss = self.ss
        return {3: ss["drum_speed_rad_s"], 1: ss["boom_deflection_m"], 4: 0.0, 5: ss["log_speed_m_s"],
                6: ss["drive_torque_Nm"]}

    def guess(self, tr, ends=None) -> np.ndarray:
        """Nodes from a simulated start ``tr`` (a HybridTrajectory); the phase ends [s] are ``ends``, or its
        switching times."""
        T = self.T
        if ends is None:
            ends, sw = [], tr.switching()
            for ph in self.phases[:-1]:
                e = sw["first_taut_s"] if ph == "take_up" else sw["breakaway_s"]
                ends.append(e if e is not None and 0 < e < T else None)
        default = np.cumsum([PHASE_SHARE[ph] for ph in self.phases])
        default = default / default[-1] * T
        ends = [e if e is not None else d for e, d in zip(ends, default[:-1])]
        ends = list(np.maximum.accumulate(np.clip(ends, 0.02 * T, 0.9 * T))) + [T]
        durations = np.diff([0.0] + ends)
        durations = np.maximum(durations, MIN_SHARE * T * 2)
        durations *= T / durations.sum()
        t = [0.0]
        for n, d in zip(self.counts, durations):
            t += list(t[-1] + d * np.arange(1, n + 1) / n)
        t = np.array(t)
        X = np.column_stack([np.interp(t, tr.t, tr.Q[:, j]) for j in range(6)]
                            + [np.interp(t, tr.t, tr["drive_torque_Nm"])])
        ss = self.ss
        X[-1, 3], X[-1, 5], X[-1, 6] = ss["drum_speed_rad_s"], ss["log_speed_m_s"], ss["drive_torque_Nm"]
        U = np.diff(X[:, 6]) / np.diff(t)
        z = epigraph_guess(max(1.0, max(tr.overload(n) for n in LOADS if self.st.weights.get(n, 0) > 0)))
        r = self.st.torque_rate_max
        return np.concatenate([(X / self.D).ravel(), np.clip(U, -r, r) / self.rate_scale, durations / T,
                               np.zeros(2 * len(TERMINAL)), [z]])

    def warm_from(self, sol: PhasedStart) -> np.ndarray:
        """The NLP vector of ``sol``, a solution of the same phases and intervals (another rate limit, say)."""
        gap = np.array(sol.terminal_gap)
        return np.concatenate([(sol.X / self.D).ravel(), sol.rate / self.rate_scale,
                               np.array(sol.durations) / self.T, np.maximum(gap, 0), np.maximum(-gap, 0),
                               [sol.objective]])

    def solve(self, x0) -> PhasedStart:
        lbx, ubx = self.bounds()
        sol, stats, seconds = ipopt(self.solver, x0=np.clip(x0, lbx, ubx), lbx=lbx, ubx=ubx, lbg=self.lbg,
                                    ubg=self.ubg, p=0.0)
        status = stats["return_status"]
        w = np.array(sol["x"]).ravel()
        X = w[:self.nX].reshape(self.n_nodes, NX) * self.D
        nE = len(TERMINAL)
        gap = w[self.i_E:self.i_E + nE] - w[self.i_E + nE:self.i_E + 2 * nE]
        if np.max(np.abs(gap)) > GAP_TOL:
            worst = TERMINAL[int(np.argmax(np.abs(gap)))]
            raise StartInfeasible(f"the start ends {abs(gap).max():.3g} (scaled) off the steady state in "
                                  f"{(*STATE_NAMES, 'drive_torque_Nm')[worst]}")
        return PhasedStart(p=self.p, settings=self.st, phases=self.phases, counts=self.counts,
                           durations=tuple(float(v) * self.T for v in w[self.i_T:self.i_T + len(self.phases)]),
                           X=X, rate=w[self.i_U:self.i_T] * self.rate_scale, objective=float(w[-1]),
                           status=status, iterations=int(stats["iter_count"]), solve_seconds=seconds, M=self.st.M,
                           terminal_gap=tuple(float(g) for g in gap), Ms=self.Ms)


def lower_bound_acceleration(p: Parameters, T3: float) -> dict:
    """The rope's lower bound over the acceleration phase of T3 [s], as an overload factor.

    From the log's equation over the phase (at rest at breakaway, at v_ss at its end) the mean
    of S is cos(alpha)*(F_res + m*v_ss/T3); and at breakaway S is already cos(alpha) times the
    breakaway force. No peak lies below either.
    """
    ss = p.steady
    mean = math.cos(p.alpha) * (p.F_res + p.m * ss["log_speed_m_s"] / T3) / ss["rope_tension_N"]
    at_breakaway = math.cos(p.alpha) * breakaway_force(p) / ss["rope_tension_N"]
    return {"mean_over_phase": mean, "at_breakaway": at_breakaway, "rope_tension_N": max(mean, at_breakaway)}
