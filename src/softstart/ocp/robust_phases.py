"""The robust start on the model options: one torque command for every scenario of a slack or held start.

Every scenario keeps its own states and runs through its own phases
(``phases.phases_of``: take-up, tensioning, acceleration); the command is
shared, an increment over each scenario's holding torque r*S_k0 (zero from a
slack rope). The scenarios' switching events (the rope going taut, the log
breaking away) split the common time axis into segments, in the order a
switching simulation of a guess profile gives them (``boundaries``). Events of
several scenarios at one time (the same take-up, the same breakaway force)
make one boundary. Each segment is shot as a phase of ``phases`` is, its
duration free and the durations summing to T. In a segment every scenario
runs in its own mode, under that mode's guards, and each boundary puts its
scenarios on their switching surfaces. Each drum gets min(command, its own
characteristic), as in the robust start of the tight rope (``robust``): a
light log's drum may run into its characteristic while a heavy log is still
held. After T the command rises on at the rate limit and the min-max runs on
over ``POST_WINDOW_ROBUST_S``. So the exported profile plays exactly this.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..drives import TorqueProfile
from ..model import LOADS, rhs
from ..modes import fastest_mode
from ..parameters import Parameters
from ..settings import StartSettings
from ..simulation import Trajectory, simulate, verify_settings
from .blocks import Block, structured_nlp
from .phases import (
    MIN_SHARE,
    MODE,
    PHASE_SHARE,
    guard_terms,
    phase_loads,
    phases_of,
    surface,
)
from .solution import Solution
from .solver import ipopt
from .transcription import (
    CAP_MARGIN,
    IPOPT_OPTIONS,
    NX,
    POST_STEP_ROBUST,
    POST_WINDOW_ROBUST_S,
    REG,
    ROBUST_OPTIONS,
    post_window,
    rk4_steps,
    scales,
)

SMOOTH_MIN = 1e-3  # the NLP's min(command, characteristic) is rounded over this share of the steady torque [-]
EXCESS = 1e-2      # weight of the command's excess over the characteristic in the objective: without it the
                   # command is free wherever a drum rides its characteristic, and Ipopt's reduced Hessian singular
EVENT_TOL = 1e-6  # events of several scenarios closer than this share of T make one boundary
SWITCH = {"take_up": "first_taut_s", "tensioning": "breakaway_s"}  # the switching() key that ends a phase


def boundaries(ps: list[Parameters], trs: list, T: float) -> tuple:
    """The segment boundaries from the scenarios' simulated starts ``trs``: ((guess time [s], ((scenario, phase it
    ends, surface), ...)), ...) in time order. An event missing or after T is put last, in the scenario's order.
    ``surface``: whether the NLP puts the scenario on its switching surface there; not where an earlier member
    of the boundary ends the same phase on the same trajectory (the same take-up, the same log held): the
    constraint would repeat one already there, and Ipopt needs them independent."""
    events = []
    for k, (p, tr) in enumerate(zip(ps, trs)):
        sw = tr.switching()
        for j, ph in enumerate(phases_of(p)[:-1]):
            te = sw[SWITCH[ph]]
            events.append((te if te is not None and te < T else T * (1 + j + k * 1e-3), k, ph))
    out = []
    for te, k, ph in sorted(events):
        if out and te - out[-1][0] <= EVENT_TOL * T and k not in [m[0] for m in out[-1][1]]:
            same = any(ph == q and _same_path(trs[k], trs[j], te) for j, q, _ in out[-1][1])
            out[-1] = (out[-1][0], out[-1][1] + ((k, ph, not same),))
        else:
            out.append((te, ((k, ph, True),)))
    return tuple(out)


def _same_path(a, b, te: float) -> bool:
    """Whether two simulated starts coincide over [0, te] (states to 1e-7 of their range)."""
    t = np.linspace(0.0, min(te, a.t[-1], b.t[-1]), 200)
    for j in range(a.Q.shape[1]):
        qa, qb = np.interp(t, a.t, a.Q[:, j]), np.interp(t, b.t, b.Q[:, j])
        if np.max(np.abs(qa - qb)) > 1e-7 * max(np.max(np.abs(qa)), 1e-12):
            return False
    return True


def scenario_phases(ps, bounds) -> list[list[str]]:
    """The phase of every scenario in every segment: [segment][scenario]."""
    k_phase = [0] * len(ps)
    out = []
    for s in range(len(bounds) + 1):
        out.append([phases_of(p)[i] for p, i in zip(ps, k_phase)])
        if s < len(bounds):
            for k, _, _ in bounds[s][1]:
                k_phase[k] += 1
    return out


@dataclass(frozen=True)
class Layout:
    """What the robust result reports of the NLP's structure."""

    N: int
    M: int
    n_post: int           # intervals of T/N after T
    weighted: tuple
    capped: tuple
    counts: tuple         # intervals of each segment
    boundaries: tuple     # ``boundaries()``


@dataclass(frozen=True)
class ScenarioStart(Solution):
    """One scenario's part of the robust start: its nodes over the segments and the window after T."""

    p: Parameters
    settings: StartSettings
    phases: tuple            # its phase in each segment
    counts: tuple
    durations: tuple         # [s]
    X: np.ndarray = field(repr=False)      # nodes x 7 (profile nodes, then the window's), SI; x[6] the command
    rate: np.ndarray = field(repr=False)   # torque rate per interval [N*m/s], the window's at the rate limit
    n_post: int
    post_steps: int          # RK4 steps per interval after T
    M: int
    smooth: float            # [N*m], see ``applied``
    _planned: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def T(self) -> float:
        return float(sum(self.durations))

    @property
    def n_profile_nodes(self) -> int:
        return sum(self.counts) + 1

    @property
    def t(self) -> np.ndarray:
        """Profile node times [s]."""
        return node_times(self.counts, self.durations)

    def sample(self) -> tuple[np.ndarray, dict]:
        """The optimiser's own trajectory at every RK4 step, the window after T included: (t [s], {load: values})."""
        ts, Xs, modes = [np.zeros(1)], [self.X[:1]], [MODE[self.phases[0]]]
        k0, t0 = 0, 0.0
        pieces = [(dynamics(self.p, MODE[ph], self.smooth), n_i, d / (n_i * self.M), self.M, MODE[ph])
                  for ph, n_i, d in zip(self.phases, self.counts, self.durations)]
        last = MODE[self.phases[-1]]
        pieces.append((dynamics(self.p, last, self.smooth), self.n_post, self.T / self.settings.N / self.post_steps,
                       self.post_steps, last))
        for f, n_i, h, m, mode in pieces:
            x, r = ca.SX.sym("x", NX), ca.SX.sym("r")
            steps = ca.Function("steps", [x, r], [ca.horzcat(*rk4_steps(f, x, r, h, m))]).map(n_i)
            Xs.append(np.array(steps(self.X[k0:k0 + n_i].T, self.rate[None, k0:k0 + n_i])).T)
            ts.append(t0 + h * np.arange(1, n_i * m + 1))
            modes += [mode] * (n_i * m)
            k0, t0 = k0 + n_i, t0 + h * n_i * m
        X = np.vstack(Xs)
        t = np.concatenate(ts)
        ys = {n: np.empty(X.shape[0]) for n in LOADS}
        for i, (xi, mode) in enumerate(zip(X, modes)):
            loads, _ = phase_loads(self.p, xi, mode)
            for n in LOADS:
                ys[n][i] = loads[n]
        ys["drive_torque_Nm"] = applied(self.p, X.T, self.smooth)
        return t, ys


def node_times(counts, durations) -> np.ndarray:
    """Node times [s]: each segment's nodes evenly spaced over its duration."""
    out = [0.0]
    for n, d in zip(counts, durations):
        out += list(out[-1] + d * np.arange(1, n + 1) / n)
    return np.array(out)


def applied(p, x, smooth: float):
    """The torque [N*m] the drum gets at the augmented state ``x``: min(command x[6], characteristic), rounded over
    ``smooth`` [N*m] so that Ipopt meets no kink where the profile rides the characteristic (CasADi or numpy)."""
    y = (x[6] - p.motor_drum_torque(x[3])) / smooth
    fmax, log1p, exp, fabs = (ca.fmax, ca.log1p, ca.exp, ca.fabs) if isinstance(y, (ca.SX, ca.MX)) else \
        (np.maximum, np.log1p, np.exp, np.abs)
    return x[6] - smooth * (fmax(y, 0.0) + log1p(exp(-fabs(y))))


def dynamics(p, mode, smooth: float):
    """The augmented dynamics in a mode, the drum getting ``applied``."""
    def f(x, rate):
        return ca.vertcat(rhs(p, x[:6], applied(p, x, smooth), mode), rate)
    return f


@dataclass(frozen=True)
class RobustPhasedStart:
    """Solution of the robust multi-phase NLP: the shared command and every scenario's own start (nominal first)."""

    starts: tuple          # one ScenarioStart per scenario
    weights: tuple
    structure: Layout
    objective: float
    status: str
    iterations: int
    solve_seconds: float
    build_seconds: float
    w: np.ndarray = field(repr=False)

    @property
    def T(self) -> float:
        return self.starts[0].T

    @property
    def t(self) -> np.ndarray:
        return self.starts[0].t

    @property
    def increment(self) -> np.ndarray:
        """Command over the holding torque at the profile's nodes [N*m], common to every scenario."""
        s = self.starts[0]
        return s.torque - s.p.r * s.p.S_initial

    def profile(self) -> TorqueProfile:
        return TorqueProfile(self.t, self.increment, increment=True,
                             rate_after_Nm_s=self.starts[0].settings.torque_rate_max)

    def verify(self) -> list[Trajectory]:
        """Every scenario re-simulated over [0, T + settle window] with exact switching."""
        law, st = self.profile(), self.starts[0].settings
        return [simulate(s.p, law, verify_settings(st, self.T)) for s in self.starts]


class RobustPhasedTranscription:
    """The robust multi-phase NLP of scenarios ``ps`` (nominal first) and a start of T [s] on segments ``bounds``."""

    def __init__(self, ps: list[Parameters], weights: list[float], st: StartSettings, T: float, bounds: tuple):
        self.ps, self.weights, self.st, self.T, self.bounds = ps, list(weights), st, T, bounds
        self.seg_phases = scenario_phases(ps, bounds)
        n_seg = len(bounds) + 1
        share = PHASE_SHARE["tensioning"]
        self.counts = tuple([max(10, int(round(share * st.N)))] * (n_seg - 1) + [st.N])
        n_int = sum(self.counts)
        self.n_post, self.post_sub = post_window(st, T, max(fastest_mode(p, closed_loop=True) for p in ps),
                                                 POST_WINDOW_ROBUST_S, POST_STEP_ROBUST)
        self.n_nodes = n_int + 1 + self.n_post
        K = len(ps)
        self.nX = NX * self.n_nodes
        self.i_U = K * self.nX
        self.i_T = self.i_U + n_int
        self.nw = self.i_T + n_seg + 1
        self.D = [scales(p, T) for p in ps]
        self.smooth = SMOOTH_MIN * ps[0].steady["drive_torque_Nm"]
        self.rate_scale = ps[0].steady["drive_torque_Nm"] / T
        self.weighted = tuple(n for n in LOADS if st.weights.get(n, 0) > 0)
        self.capped = tuple(n for n in LOADS if n in st.caps)
        blocks, lbg, ubg = [], [], []
        for k in range(K):
            k0 = 0
            for s, n_i in enumerate(self.counts):
                phi, lb, ub = self._interval(k, self.seg_phases[s][k], n_i)
                ks = np.arange(k0, k0 + n_i)
                idx = np.vstack([self._x(k, ks) + j for j in range(NX)] + [self._x(k, ks + 1) + j for j in range(NX)]
                                + [self.i_U + ks, np.full(n_i, self.i_T + s), np.full(n_i, self.nw - 1)])
                blocks.append(Block(phi, idx)), lbg.append(np.tile(lb, n_i)), ubg.append(np.tile(ub, n_i))
                k0 += n_i
            phi, lb, ub = self._interval(k, self.seg_phases[-1][k], self.n_post, post=True)
            ks = np.arange(n_int, n_int + self.n_post)
            idx = np.vstack([self._x(k, ks) + j for j in range(NX)] + [self._x(k, ks + 1) + j for j in range(NX)]
                            + [np.full(self.n_post, self.nw - 1)])
            blocks.append(Block(phi, idx)), lbg.append(np.tile(lb, self.n_post)), ubg.append(np.tile(ub, self.n_post))
        ends = np.cumsum(self.counts)
        for s, (_, members) in enumerate(bounds):  # each boundary puts its scenarios on their switching surfaces
            for k, ph, on_surface in members:
                if not on_surface:
                    continue
                v = ca.SX.sym("v", NX)
                g = surface(ps[k], ph, self.D[k] * v)
                blocks.append(Block(ca.Function(f"end_{ph}_{k}", [v, ca.SX.sym("p", 1)], [g]),
                                    (self._x(k, np.array([ends[s]])) + np.arange(NX)[:, None])))
                lbg.append([0.0]), ubg.append([0.0])
        v = ca.SX.sym("v", n_seg)
        blocks.append(Block(ca.Function("durations", [v, ca.SX.sym("p", 1)], [ca.sum1(v) - 1.0]),
                            np.arange(self.i_T, self.i_T + n_seg)[:, None]))
        lbg.append([0.0]), ubg.append([0.0])
        w, pp = ca.SX.sym("w", self.nw), ca.SX.sym("p", 1)
        excess = []  # the command over each drum's characteristic at the profile's nodes: it changes nothing there
        for k, (p, D) in enumerate(zip(ps, self.D)):
            for node in range(n_int + 1):
                x = D * w[self._x(k, node):self._x(k, node) + NX]
                excess.append((x[6] - applied(p, x, self.smooth)) / ps[0].steady["drive_torque_Nm"])
        f_fun = ca.Function("f", [w, pp], [w[-1] + REG * ca.sumsqr(w[self.i_U:self.i_T]) / n_int
                                           + EXCESS * ca.sumsqr(ca.vertcat(*excess)) / len(excess)])
        nlp, derivs = structured_nlp(self.nw, ca.MX.sym("p", 1), blocks, f_fun, "softstart_robust_phases")
        self.lbg = np.concatenate([np.asarray(a, float) for a in lbg])
        self.ubg = np.concatenate([np.asarray(a, float) for a in ubg])
        self.solver = ca.nlpsol("softstart_robust_phases", "ipopt", nlp, dict(IPOPT_OPTIONS, **ROBUST_OPTIONS,
                                                                               **derivs))

    def _x(self, k, nodes):
        """Index of state 0 of scenario k at ``nodes``."""
        return k * self.nX + NX * np.asarray(nodes)

    def _terms(self, k, z, loads):
        """Epigraph (``z``: the min-max variable) and cap terms of scenario k at one step, with their bounds."""
        p, st = self.ps[k], self.st
        ss = p.steady
        terms = [z - self.weights[k] * st.weights[n] * loads[n] / ss[n] for n in self.weighted]
        terms += [loads[n] / ss[n] for n in self.capped]
        lb = np.concatenate([np.zeros(len(self.weighted)), np.full(len(self.capped), -np.inf)])
        ub = np.concatenate([np.full(len(self.weighted), np.inf), [st.caps[n] * (1 - CAP_MARGIN) for n in self.capped]])
        return terms, lb, ub

    def _interval(self, k, ph, n_i, post: bool = False):
        """(block function, bounds) of one interval of segment phase ``ph`` for scenario k; after T (``post``)
        the command rises at the rate limit over T/N in more RK4 steps."""
        p, D = self.ps[k], self.D[k]
        xk, xn, u, Ti, z = ca.SX.sym("xk", NX), ca.SX.sym("xn", NX), ca.SX.sym("u"), ca.SX.sym("Ti"), ca.SX.sym("z")
        f = dynamics(p, MODE[ph], self.smooth)
        if post:
            m = self.st.M * self.post_sub
            steps = rk4_steps(f, D * xk, self.st.torque_rate_max, self.T / self.st.N / m, m)
            v = ca.vertcat(xk, xn, z)
        else:
            m = self.st.M
            steps = rk4_steps(f, D * xk, u * self.rate_scale, Ti * self.T / (n_i * m), m)
            v = ca.vertcat(xk, xn, u, Ti, z)
        g, lb, ub = [xn - steps[-1] / D], [np.zeros(NX)], [np.zeros(NX)]
        for x in steps[:-1] + [D * xn]:
            loads, delta = phase_loads(p, x, MODE[ph])
            loads["drive_torque_Nm"] = applied(self.ps[k], x, self.smooth)
            lead = guard_terms(p, ph, x, loads, delta, D, envelope=False)
            terms, lo, hi = self._terms(k, z, loads)
            g.append(ca.vertcat(*lead, *terms))
            lb.append(np.concatenate([np.zeros(len(lead)), lo]))
            ub.append(np.concatenate([np.full(len(lead), np.inf), hi]))
        return (ca.Function(f"{'post' if post else 'seg'}_{ph}_{k}", [v, ca.SX.sym("p", 1)], [ca.vertcat(*g)]),
                np.concatenate(lb), np.concatenate(ub))

    def bounds_x(self):
        lbs, ubs = [], []
        n_prof = sum(self.counts) + 1
        for p, D in zip(self.ps, self.D):
            lb = np.full((self.n_nodes, NX), -np.inf)
            ub = np.full((self.n_nodes, NX), np.inf)
            lb[:n_prof, 6] = self.st.torque_min
            lb[0] = ub[0] = np.array(p.initial_state() + [p.r * p.S_initial])
            lbs.append((lb / D).ravel()), ubs.append((ub / D).ravel())
        r = self.st.torque_rate_max / self.rate_scale
        n_int, n_seg = sum(self.counts), len(self.counts)
        return (np.concatenate(lbs + [np.full(n_int, -r), np.full(n_seg, MIN_SHARE), [0.0]]),
                np.concatenate(ubs + [np.full(n_int, r), np.ones(n_seg), [np.inf]]))

    def guess(self, law: TorqueProfile, trs: list) -> np.ndarray:
        """Nodes from the increment profile ``law`` played on every scenario (``trs``), the segments at the
        boundaries' guess times (kept in order, within T)."""
        T = self.T
        ends = np.maximum.accumulate(np.clip([b[0] for b in self.bounds], 0.02 * T, 0.9 * T))
        durations = np.maximum(np.diff(np.concatenate([[0.0], ends, [T]])), 2 * MIN_SHARE * T)
        durations *= T / durations.sum()
        t = node_times(self.counts, durations)
        t_all = np.concatenate([t, T + T / self.st.N * np.arange(1, self.n_post + 1)])
        xs, z = [], 0.0
        for k, (p, tr, D) in enumerate(zip(self.ps, trs, self.D)):
            X = np.column_stack([np.interp(t_all, tr.t, tr.Q[:, j]) for j in range(6)] + [law.command(p, t_all)])
            xs.append((X / D).ravel())
            z = max([z] + [self.weights[k] * self.st.weights[n] * tr.overload(n) for n in self.weighted])
        cmd = law.command(self.ps[0], t)
        r = self.st.torque_rate_max
        U = np.clip(np.diff(cmd) / np.diff(t), -r, r) / self.rate_scale
        return np.concatenate(xs + [U, durations / T, [z]])

    def solve(self, x0, build_seconds: float = 0.0) -> RobustPhasedStart:
        lbx, ubx = self.bounds_x()
        sol, stats, seconds = ipopt(self.solver, x0=np.clip(x0, lbx, ubx), lbx=lbx, ubx=ubx, lbg=self.lbg,
                                    ubg=self.ubg, p=0.0)
        w = np.array(sol["x"]).ravel()
        durations = tuple(float(v) * self.T for v in w[self.i_T:self.i_T + len(self.counts)])
        rate = np.concatenate([w[self.i_U:self.i_T] * self.rate_scale, np.full(self.n_post, self.st.torque_rate_max)])
        starts = tuple(ScenarioStart(p=p, settings=self.st, phases=tuple(seg[k] for seg in self.seg_phases),
                                     counts=self.counts, durations=durations,
                                     X=w[k * self.nX:(k + 1) * self.nX].reshape(self.n_nodes, NX) * self.D[k],
                                     rate=rate, n_post=self.n_post, post_steps=self.st.M * self.post_sub, M=self.st.M,
                                     smooth=self.smooth)
                       for k, p in enumerate(self.ps))
        layout = Layout(N=self.st.N, M=self.st.M, n_post=self.n_post, weighted=self.weighted, capped=self.capped,
                        counts=self.counts, boundaries=self.bounds)
        return RobustPhasedStart(starts=starts, weights=tuple(self.weights), structure=layout, objective=float(w[-1]),
                                 status=stats["return_status"], iterations=int(stats["iter_count"]),
                                 solve_seconds=seconds, build_seconds=build_seconds, w=w)


def solve_robust_phased(ps, weights, st, T, law: TorqueProfile, trs: list, bounds: tuple | None = None,
                        previous: RobustPhasedStart | None = None) -> RobustPhasedStart:
    """Solve the robust multi-phase start of T [s] over the scenarios ``ps`` (nominal first), from the increment
    profile ``law`` played on them (``trs``), or from ``previous`` (same boundaries, e.g. before a refinement)."""
    t0 = time.perf_counter()
    bounds = bounds if bounds is not None else boundaries(ps, trs, T)
    tx = RobustPhasedTranscription(ps, weights, st, T, bounds)
    x0 = previous.w if previous is not None else tx.guess(law, trs)
    return tx.solve(x0, time.perf_counter() - t0)
