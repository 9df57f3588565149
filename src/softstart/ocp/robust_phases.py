"""The robust start on the model options: one torque command for every scenario of a slack or held start.

Every scenario keeps its own states and runs through its own phases
(``phases.phases_of``: take-up, tensioning, acceleration); the command is
shared, an increment over each scenario's holding torque r*S_k0 (zero from a
slack rope). A drum gets min(command, its own characteristic), as in the
simulator: a light log's drum runs into its characteristic while a heavy log
is still held. That min has a kink, which Ipopt does not cross; so the
stretches where a drum rides its characteristic are modes of their own. In a
riding stretch the drum gets the characteristic and the command stays at or
above it; elsewhere the drum gets the command and the command stays at or
below the characteristic.

A switching simulation of a guess profile on every scenario gives the order
of the events (rope taut, breakaway, the drum meeting or leaving its
characteristic). They split the common time axis [0, T] into segments
(``boundaries``), each with a free duration, the durations summing to T.
Events of several scenarios at one time (the same take-up, the same
breakaway force) make one boundary; each boundary puts its scenarios on their
switching surfaces. After T the command rises on at the rate limit, and the
min-max runs on over ``POST_WINDOW_ROBUST_S``: each scenario's window is its
own, a free stretch below the characteristic (unless the drum rides it at T),
then the characteristic. So the exported profile plays exactly this.
``solve_robust_phased`` re-derives the segments from the robust profile's own
simulation until they no longer change.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .. import interrupts
from ..drives import TorqueProfile
from ..model import LOADS, rhs, state_scales
from ..modes import fastest_mode
from ..parameters import Parameters
from ..settings import StartSettings
from ..simulation import Trajectory
from .blocks import Block, structured_nlp
from .phases import MIN_SHARE, MODE, epigraph_guess, guard_terms, phase_loads, phases_of, surface
from .solution import SharedCommand, Solution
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
)

EVENT_TOL = 1e-6   # events of several scenarios closer than this share of T make one boundary
RIDE_TOL = 1e-6    # the command over the characteristic, as a share of the steady torque, where a drum rides it
SEGMENT_MIN = 4    # intervals of the shortest segment
STRUCTURE_PASSES = 4  # solves with the segments re-derived from the robust profile, at most
SWITCH = {"take_up": "first_taut_s", "tensioning": "breakaway_s"}  # the switching() key that ends a phase
RIDE, LEAVE = "ride", "leave"  # the drum meets its characteristic, the command falls below it
EDGE = 1e-2  # a drum meeting or leaving its characteristic this share of T before T does so in the window after


def scenario_events(p: Parameters, tr: Trajectory, law: TorqueProfile, T: float) -> tuple[list, bool]:
    """([(time [s] or None, event)], riding at T) of one scenario's simulated start ``tr`` under ``law``: the
    phase ends (None: not before T) and the drum meeting (``RIDE``) or leaving (``LEAVE``) its characteristic
    before T."""
    sw = tr.switching()
    out = []
    for ph in phases_of(p)[:-1]:
        te = sw[SWITCH[ph]]
        out.append((float(te) if te is not None and te < T else None, ph))
    t = tr.t[tr.t <= T * (1 - EDGE)]
    gap = (law.command(p, t) - p.motor_drum_torque(tr.Q[:t.size, 3])) / p.steady["drive_torque_Nm"] - RIDE_TOL
    for i in np.flatnonzero(np.diff((gap > 0).astype(int))):
        te = t[i] + (t[i + 1] - t[i]) * gap[i] / (gap[i] - gap[i + 1])
        out.append((float(te), RIDE if gap[i + 1] > 0 else LEAVE))
    return out, bool(gap[-1] > 0)


def boundaries(ps: list[Parameters], trs: list, law: TorqueProfile, T: float) -> tuple[tuple, tuple]:
    """(boundaries, riding at T per scenario) from the scenarios' simulated starts ``trs`` under ``law``.
    A boundary: (guess time [s], ((scenario, event, surface), ...)), in time order; a phase end missing or after
    T is put last, in the scenario's order. ``surface``: whether the NLP puts the scenario on its switching
    surface there; not where an earlier member of the boundary has the same event on the same trajectory (the
    same take-up, the same log held): the constraint would repeat one already there, and Ipopt needs them
    independent."""
    events, riding = [], []
    for k, (p, tr) in enumerate(zip(ps, trs)):
        ev, ride = scenario_events(p, tr, law, T)
        riding.append(ride)
        events += [(te if te is not None else T * (1 + j + k * 1e-3), k, e) for j, (te, e) in enumerate(ev)]
    out = []
    for te, k, e in sorted(events, key=lambda v: (v[0], v[1])):
        if out and te - out[-1][0] <= EVENT_TOL * T and k not in [m[0] for m in out[-1][1]]:
            same = any(e == q and _same_path(trs[k], trs[j], te) for j, q, _ in out[-1][1])
            out[-1] = (out[-1][0], out[-1][1] + ((k, e, not same),))
        else:
            out.append((te, ((k, e, True),)))
    return tuple(out), tuple(riding)


def _same_path(a, b, te: float) -> bool:
    """Whether two simulated starts coincide over [0, te] (states to 1e-7 of their range)."""
    t = np.linspace(0.0, min(te, a.t[-1], b.t[-1]), 200)
    for j in range(a.Q.shape[1]):
        qa, qb = np.interp(t, a.t, a.Q[:, j]), np.interp(t, b.t, b.Q[:, j])
        if np.max(np.abs(qa - qb)) > 1e-7 * max(np.max(np.abs(qa)), 1e-12):
            return False
    return True


def segment_modes(ps, bounds) -> list[list[tuple]]:
    """(phase, riding) of every scenario in every segment: [segment][scenario]."""
    state = [[0, False] for _ in ps]
    out = []
    for s in range(len(bounds) + 1):
        out.append([(phases_of(p)[i], r) for p, (i, r) in zip(ps, state)])
        if s < len(bounds):
            for k, e, _ in bounds[s][1]:
                if e == RIDE or e == LEAVE:
                    state[k][1] = e == RIDE
                else:
                    state[k][0] += 1
    return out


@dataclass(frozen=True)
class Piece:
    """A stretch of one scenario's nodes in one mode."""

    phase: str
    riding: bool     # the drum gets its characteristic (else the command)
    intervals: int
    duration: float  # [s]
    steps: int       # RK4 steps per interval


@dataclass(frozen=True)
class Layout:
    """What the robust result reports of the NLP's structure."""

    N: int
    M: int
    n_post: int           # intervals after T
    weighted: tuple
    capped: tuple
    counts: tuple         # intervals of each segment
    boundaries: tuple     # ``boundaries()``


@dataclass(frozen=True)
class ScenarioStart(Solution):
    """One scenario's part of the robust start: its nodes over the segments and the window after T."""

    p: Parameters
    settings: StartSettings
    pieces: tuple            # ``Piece``s: the segments [0, T], then the window after T
    n_profile: int           # profile intervals (the first pieces)
    X: np.ndarray = field(repr=False)      # nodes x 7, SI; x[6] the command
    rate: np.ndarray = field(repr=False)   # command rate per interval [N*m/s], the window's at the rate limit
    _planned: dict = field(default_factory=dict, repr=False, compare=False)

    def _profile_pieces(self):
        n = 0
        for pc in self.pieces:
            if n >= self.n_profile:
                return
            n += pc.intervals
            yield pc

    @property
    def T(self) -> float:
        return float(sum(pc.duration for pc in self._profile_pieces()))

    @property
    def n_profile_nodes(self) -> int:
        return self.n_profile + 1

    @property
    def durations(self) -> tuple:
        """Segment durations [s]."""
        return tuple(pc.duration for pc in self._profile_pieces())

    @property
    def t(self) -> np.ndarray:
        """Profile node times [s]."""
        return node_times([pc.intervals for pc in self._profile_pieces()], self.durations)

    def sample(self) -> tuple[np.ndarray, dict]:
        """The optimiser's own trajectory at every RK4 step, the window after T included: (t [s], {load: values})."""
        ts, Xs, kinds = [np.zeros(1)], [self.X[:1]], [self.pieces[0]]
        k0, t0 = 0, 0.0
        for pc in self.pieces:
            if pc.intervals == 0:
                continue
            h = pc.duration / (pc.intervals * pc.steps)
            x, r = ca.SX.sym("x", NX), ca.SX.sym("r")
            f = dynamics(self.p, pc.phase, pc.riding)
            steps = ca.Function("steps", [x, r], [ca.horzcat(*rk4_steps(f, x, r, h, pc.steps))]).map(pc.intervals)
            Xs.append(np.array(steps(self.X[k0:k0 + pc.intervals].T, self.rate[None, k0:k0 + pc.intervals])).T)
            ts.append(t0 + h * np.arange(1, pc.intervals * pc.steps + 1))
            kinds += [pc] * (pc.intervals * pc.steps)
            k0, t0 = k0 + pc.intervals, t0 + pc.duration
        X = np.vstack(Xs)
        ys = {n: np.empty(X.shape[0]) for n in LOADS}
        for i, (xi, pc) in enumerate(zip(X, kinds)):
            for n, v in mode_loads(self.p, xi, pc.phase, pc.riding)[0].items():
                ys[n][i] = float(v)
        return np.concatenate(ts), ys


def node_times(counts, durations) -> np.ndarray:
    """Node times [s]: each segment's nodes evenly spaced over its duration."""
    out = [0.0]
    for n, d in zip(counts, durations):
        out += list(out[-1] + d * np.arange(1, n + 1) / n)
    return np.array(out)


def drum_torque(p, x, riding: bool):
    """The torque [N*m] the drum gets at the augmented state ``x``: its characteristic where it rides it, else
    the command x[6]."""
    return p.motor_drum_torque(x[3]) if riding else x[6]


def mode_loads(p, x, phase: str, riding: bool):
    """({load: value}, stretch delta [m]) at the augmented state ``x`` in a phase, riding or not."""
    xa = ca.vertcat(x[:6], drum_torque(p, x, riding)) if isinstance(x, (ca.SX, ca.MX)) else \
        np.concatenate([x[:6], [drum_torque(p, x, riding)]])
    return phase_loads(p, xa, MODE[phase])


def dynamics(p, phase: str, riding: bool):
    """The augmented dynamics (states, then the command) in a phase, riding or not."""
    def f(x, rate):
        return ca.vertcat(rhs(p, x[:6], drum_torque(p, x, riding), MODE[phase]), rate)
    return f


def ride_surface(p, x):
    """The command over the characteristic at ``x``, scaled: zero where the drum meets or leaves it."""
    return (x[6] - p.motor_drum_torque(x[3])) / p.steady["drive_torque_Nm"]


@dataclass(frozen=True)
class RobustPhasedStart(SharedCommand):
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


class RobustPhasedTranscription:
    """The robust multi-phase NLP of scenarios ``ps`` (nominal first) and a start of T [s] on segments ``bounds``
    (``boundaries()``)."""

    def __init__(self, ps: list[Parameters], weights: list[float], st: StartSettings, T: float, bounds: tuple):
        self.ps, self.weights, self.st, self.T, self.bounds = ps, list(weights), st, T, bounds
        self.modes = segment_modes(ps, bounds)
        self.riding = tuple(self.modes[-1][k][1] for k in range(len(ps)))  # as the segments leave them at T
        self.guess_durations = _guess_durations(bounds, T)
        self.counts = tuple(max(SEGMENT_MIN, int(round(st.N * d / T))) for d in self.guess_durations)
        n_int, n_seg, K = sum(self.counts), len(self.counts), len(ps)
        self.n_post, self.post_sub = post_window(st, T, max(fastest_mode(p, closed_loop=True) for p in ps),
                                                 POST_WINDOW_ROBUST_S, POST_STEP_ROBUST)
        self.window = self.n_post * T / st.N
        self.n_below = max(SEGMENT_MIN, self.n_post // 4)  # intervals of the window's stretch below the characteristic
        self.n_nodes = n_int + 1 + self.n_post
        self.nX = NX * self.n_nodes
        self.i_U = K * self.nX
        self.i_T = self.i_U + n_int
        self.i_tau = self.i_T + n_seg
        self.nw = self.i_tau + K + 1
        self.D = [state_scales(p, T) for p in ps]
        self.rate_scale = ps[0].steady["drive_torque_Nm"] / T
        self.weighted = tuple(n for n in LOADS if st.weights.get(n, 0) > 0)
        self.capped = tuple(n for n in LOADS if n in st.caps)
        blocks, lbg, ubg = [], [], []
        cache = {}

        def add(key, make, idx):
            if key not in cache:
                cache[key] = make()
            phi, lb, ub = cache[key]
            blocks.append(Block(phi, idx))
            lbg.append(np.tile(lb, idx.shape[1])), ubg.append(np.tile(ub, idx.shape[1]))

        z = self.nw - 1
        ending = [{k: e for k, e, _ in members} for _, members in bounds] + [{}]  # [segment]{scenario: its event}
        for k in range(K):
            k0 = 0
            for s, n_i in enumerate(self.counts):
                ph, ride = self.modes[s][k]
                end = ending[s].get(k)
                for ks, drop in ((np.arange(k0, k0 + n_i - 1), None), (np.array([k0 + n_i - 1]), end)):
                    idx = np.vstack(self._xs(k, ks) + self._xs(k, ks + 1)
                                    + [self.i_U + ks, np.full(ks.size, self.i_T + s), np.full(ks.size, z)])
                    add((k, ph, ride, n_i, drop), lambda: self._interval(k, ph, ride, n_i, "profile", drop), idx)
                k0 += n_i
            for part, ks in self._post_parts(k):
                drop = RIDE if part == "below" else None
                for ks_, d in ((ks[:-1], None), (ks[-1:], drop)):
                    idx = np.vstack(self._xs(k, ks_) + self._xs(k, ks_ + 1) + [np.full(ks_.size, self.i_tau + k),
                                                                              np.full(ks_.size, z)])
                    add((k, part, d), lambda: self._interval(k, "acceleration", part == "ride", ks.size, part, d),
                        idx)
            if not self.riding[k]:  # the window's first stretch ends where the command meets the characteristic
                self._surface(blocks, lbg, ubg, k, RIDE, n_int + self.n_below)
        ends = np.cumsum(self.counts)
        for s, (_, members) in enumerate(bounds):  # each boundary puts its scenarios on their switching surfaces
            for k, e, on_surface in members:
                if on_surface:
                    self._surface(blocks, lbg, ubg, k, e, ends[s])
        v = ca.SX.sym("v", n_seg)
        blocks.append(Block(ca.Function("durations", [v, ca.SX.sym("p", 1)], [ca.sum1(v) - 1.0]),
                            np.arange(self.i_T, self.i_T + n_seg)[:, None]))
        lbg.append([0.0]), ubg.append([0.0])
        w, pp = ca.SX.sym("w", self.nw), ca.SX.sym("p", 1)
        f_fun = ca.Function("f", [w, pp], [w[-1] + REG * ca.sumsqr(w[self.i_U:self.i_T]) / n_int])
        # the virtual machine, no compile cache: the blocks are this NLP's own (each scenario's constants, its
        # segments' intervals), and hashing them for the cache took a sixth of a robust start (issue 30)
        nlp, derivs = structured_nlp(self.nw, ca.MX.sym("p", 1), blocks, f_fun, "softstart_robust_phases",
                                     compile_blocks=None)
        self.lbg = np.concatenate([np.asarray(a, float) for a in lbg])
        self.ubg = np.concatenate([np.asarray(a, float) for a in ubg])
        self.solver = interrupts.interruptible(ca.nlpsol, "softstart_robust_phases", "ipopt", nlp,
                                               dict(IPOPT_OPTIONS, **ROBUST_OPTIONS, **derivs))

    def steps(self, riding: bool) -> int:
        """RK4 steps per profile interval: where the drum rides its characteristic, whose slope closes a fast
        loop on the drum speed, as many as after T."""
        return self.st.M * (self.post_sub if riding else 1)

    def _xs(self, k, nodes) -> list:
        """Indices of the 7 states of scenario k at ``nodes``: one row each."""
        base = k * self.nX + NX * np.asarray(nodes)
        return [base + j for j in range(NX)]

    def _post_parts(self, k):
        """(part, intervals) of scenario k's window after T: ``ride`` only, or ``below`` then ``ride``."""
        n_int = sum(self.counts)
        if self.riding[k]:
            return [("ride", np.arange(n_int, n_int + self.n_post))]
        return [("below", np.arange(n_int, n_int + self.n_below)),
                ("ride", np.arange(n_int + self.n_below, n_int + self.n_post))]

    def _surface(self, blocks, lbg, ubg, k, event, node):
        p, D = self.ps[k], self.D[k]
        v = ca.SX.sym("v", NX)
        g = ride_surface(p, D * v) if event in (RIDE, LEAVE) else surface(p, event, D * v)
        blocks.append(Block(ca.Function(f"end_{event}_{k}", [v, ca.SX.sym("p", 1)], [g]),
                            np.vstack(self._xs(k, np.array([node])))))
        lbg.append([0.0]), ubg.append([0.0])

    def _terms(self, k, z, loads):
        """Epigraph (``z``: the min-max variable) and cap terms of scenario k at one step, with their bounds."""
        p, st = self.ps[k], self.st
        ss = p.steady
        terms = [z - self.weights[k] * st.weights[n] * loads[n] / ss[n] for n in self.weighted]
        terms += [loads[n] / ss[n] for n in self.capped]
        lb = np.concatenate([np.zeros(len(self.weighted)), np.full(len(self.capped), -np.inf)])
        ub = np.concatenate([np.full(len(self.weighted), np.inf), [st.caps[n] * (1 - CAP_MARGIN) for n in self.capped]])
        return terms, lb, ub

    def _interval(self, k, ph, riding, n_i, part, drop=None):
        """(block function, bounds) of one interval of scenario k in phase ``ph``, riding or not. ``part``:
        ``profile`` (inputs xk, xn, rate, segment share, z), or the window after T, where the command rises at
        the rate limit: ``below`` (inputs xk, xn, the stretch's share tau of the window, z) or ``ride`` (the rest
        of the window, 1 - tau, or all of it where the drum rides at T). ``drop``: the event that ends the
        segment at this interval's end node; its switching surface is an equality there, so the guard it would
        make active is left out at that node (Ipopt needs the active constraints independent)."""
        p, D, st = self.ps[k], self.D[k], self.st
        xk, xn, u, share, z = (ca.SX.sym("xk", NX), ca.SX.sym("xn", NX), ca.SX.sym("u"), ca.SX.sym("share"),
                               ca.SX.sym("z"))
        f = dynamics(p, ph, riding)
        if part == "profile":
            m = self.steps(riding)
            steps = rk4_steps(f, D * xk, u * self.rate_scale, share * self.T / (n_i * m), m)
            v = ca.vertcat(xk, xn, u, share, z)
        else:
            m = st.M * self.post_sub
            length = share if part == "below" else 1 - share  # tau is 0 where the drum rides at T
            steps = rk4_steps(f, D * xk, st.torque_rate_max, length * self.window / (n_i * m), m)
            v = ca.vertcat(xk, xn, share, z)
        g, lb, ub = [xn - steps[-1] / D], [np.zeros(NX)], [np.zeros(NX)]
        for j, x in enumerate(steps[:-1] + [D * xn]):
            loads, delta = mode_loads(p, x, ph, riding)
            lead = guard_terms(p, ph, x, loads, delta, D, envelope=not riding)
            if riding:
                lead.append(ride_surface(p, x))
            if drop is not None and j == len(steps) - 1:
                del lead[_guard_of(drop, riding, len(lead))]
            terms, lo, hi = self._terms(k, z, loads)
            g.append(ca.vertcat(*lead, *terms))
            lb.append(np.concatenate([np.zeros(len(lead)), lo]))
            ub.append(np.concatenate([np.full(len(lead), np.inf), hi]))
        return (ca.Function(f"{part}_{ph}_{int(riding)}_{k}", [v, ca.SX.sym("p", 1)], [ca.vertcat(*g)]),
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
        tau_lb = [0.0 if ride else MIN_SHARE for ride in self.riding]
        tau_ub = [0.0 if ride else 1 - MIN_SHARE for ride in self.riding]
        return (np.concatenate(lbs + [np.full(n_int, -r), np.full(n_seg, MIN_SHARE), tau_lb, [0.0]]),
                np.concatenate(ubs + [np.full(n_int, r), np.ones(n_seg), tau_ub, [np.inf]]))

    def guess(self, law: TorqueProfile, trs: list) -> np.ndarray:
        """Nodes from the increment profile ``law`` played on every scenario (``trs``), the segments at the
        boundaries' guess times, each window's first stretch up to where the command meets the characteristic."""
        T, W = self.T, self.window
        durations = np.array(self.guess_durations)
        t = node_times(self.counts, durations)
        xs, taus, z = [], [], 0.0
        for k, (p, tr, D) in enumerate(zip(self.ps, trs, self.D)):
            if self.riding[k]:
                tau, t_post = 0.0, T + W * np.arange(1, self.n_post + 1) / self.n_post
            else:
                after = tr.t[(tr.t > T) & (tr.t <= T + W)]
                hit = after[law.command(p, after) >= p.motor_drum_torque(np.interp(after, tr.t, tr.Q[:, 3]))]
                tau = float(np.clip(((hit[0] if hit.size else T + W / 2) - T) / W, 2 * MIN_SHARE, 0.95))
                nb, nr = self.n_below, self.n_post - self.n_below
                t_post = np.concatenate([T + tau * W * np.arange(1, nb + 1) / nb,
                                         T + tau * W + (1 - tau) * W * np.arange(1, nr + 1) / nr])
            t_all = np.concatenate([t, t_post])
            X = np.column_stack([np.interp(t_all, tr.t, tr.Q[:, j]) for j in range(6)] + [law.command(p, t_all)])
            xs.append((X / D).ravel())
            taus.append(tau)
            z = max([z] + [self.weights[k] * self.st.weights[n] * tr.overload(n) for n in self.weighted])
        cmd = law.command(self.ps[0], t)
        r = self.st.torque_rate_max
        U = np.clip(np.diff(cmd) / np.diff(t), -r, r) / self.rate_scale
        return np.concatenate(xs + [U, durations / T, taus, [epigraph_guess(z)]])

    def solve(self, x0, build_seconds: float = 0.0) -> RobustPhasedStart:
        lbx, ubx = self.bounds_x()
        sol, stats, seconds = ipopt(self.solver, x0=np.clip(x0, lbx, ubx), lbx=lbx, ubx=ubx, lbg=self.lbg,
                                    ubg=self.ubg, p=0.0)
        w = np.array(sol["x"]).ravel()
        n_int = sum(self.counts)
        shares = w[self.i_T:self.i_T + len(self.counts)]
        rate = np.concatenate([w[self.i_U:self.i_T] * self.rate_scale, np.full(self.n_post, self.st.torque_rate_max)])
        starts = []
        for k, p in enumerate(self.ps):
            pieces = [Piece(ph, ride, n_i, float(d) * self.T, self.steps(ride))
                      for (ph, ride), n_i, d in zip([m[k] for m in self.modes], self.counts, shares)]
            m = self.st.M * self.post_sub
            if self.riding[k]:
                pieces.append(Piece("acceleration", True, self.n_post, self.window, m))
            else:
                tau = float(w[self.i_tau + k])
                pieces += [Piece("acceleration", False, self.n_below, tau * self.window, m),
                           Piece("acceleration", True, self.n_post - self.n_below, (1 - tau) * self.window, m)]
            starts.append(ScenarioStart(p=p, settings=self.st, pieces=tuple(pieces), n_profile=n_int,
                                        X=w[k * self.nX:(k + 1) * self.nX].reshape(self.n_nodes, NX) * self.D[k],
                                        rate=rate))
        layout = Layout(N=self.st.N, M=self.st.M, n_post=self.n_post, weighted=self.weighted, capped=self.capped,
                        counts=self.counts, boundaries=self.bounds)
        return RobustPhasedStart(starts=tuple(starts), weights=tuple(self.weights), structure=layout,
                                 objective=float(w[-1]), status=stats["return_status"],
                                 iterations=int(stats["iter_count"]), solve_seconds=seconds,
                                 build_seconds=build_seconds, w=w)


def _guard_of(event: str, riding: bool, n_lead: int) -> int:
    """Index in ``guard_terms`` (+ the ride term) of the guard that ``event`` makes active: the motor envelope
    (the drum meets its characteristic), the ride term (it leaves it), the slack guard (take-up ends), the
    held-log guard (breakaway)."""
    env = 0 if riding else 1
    return {RIDE: 0, LEAVE: n_lead - 1, "take_up": env + 1, "tensioning": env + 2}[event]


def _guess_durations(bounds, T: float) -> list:
    """Segment durations [s] from the boundaries' guess times, kept in order within T."""
    ends = np.maximum.accumulate(np.clip([b[0] for b in bounds], 0.02 * T, 0.95 * T))
    d = np.maximum(np.diff(np.concatenate([[0.0], ends, [T]])), 2 * MIN_SHARE * T)
    return list(d * T / d.sum())


def _key(bounds) -> tuple:
    """The segment structure without its times: what a re-derivation must reproduce."""
    return tuple(tuple((k, e) for k, e, _ in members) for _, members in bounds)


def solve_robust_phased(ps, weights, st, T, law: TorqueProfile, trs: list) -> RobustPhasedStart:
    """Solve the robust multi-phase start of T [s] over the scenarios ``ps`` (nominal first), from the increment
    profile ``law`` played on them (``trs``). The segments come from those simulations; then from the robust
    profile's own, re-solved until they hold (at most ``STRUCTURE_PASSES`` solves)."""
    t0 = time.perf_counter()
    bounds, _ = boundaries(ps, trs, law, T)
    for n in range(1, STRUCTURE_PASSES + 1):
        tx = RobustPhasedTranscription(ps, weights, st, T, bounds)
        sol = tx.solve(tx.guess(law, trs), time.perf_counter() - t0)
        law = sol.profile()
        trs = sol.verify()
        new, riding = boundaries(ps, trs, law, T)
        if _key(new) == _key(bounds) and riding == tx.riding or n == STRUCTURE_PASSES:
            return sol
        bounds = new
        t0 = time.perf_counter()


@dataclass(frozen=True)
class Excluded:
    """A scenario that scenario generation left out of the NLP: under the robust profile its verified peaks
    stayed within the objective. Its planned overloads are the bounds it met."""

    p: Parameters
    settings: StartSettings
    bound: dict            # {load: planned overload}

    def planned_overload(self) -> dict:
        return dict(self.bound)


@dataclass(frozen=True)
class GeneratedStart:
    """The robust start over every scenario from scenario generation (``generated_scenarios``): the NLP's
    solution over the subset ``chosen``, and every scenario's part (``ScenarioStart`` or ``Excluded``)."""

    solved: RobustPhasedStart
    chosen: tuple
    starts: tuple
    record: tuple          # [(subset, iterations, objective, solve [s], build [s])] of each solve
    trajectories: tuple = field(repr=False)  # every scenario under the profile, verified

    T = property(lambda self: self.solved.T)
    t = property(lambda self: self.solved.t)
    increment = property(lambda self: self.solved.increment)
    structure = property(lambda self: self.solved.structure)
    objective = property(lambda self: self.solved.objective)
    status = property(lambda self: self.solved.status)
    weights = property(lambda self: self.solved.weights)

    @property
    def iterations(self) -> int:
        """Ipopt iterations of every solve."""
        return sum(n for _, n, _, _, _ in self.record)

    @property
    def solve_seconds(self) -> float:
        return sum(v for _, _, _, v, _ in self.record)

    @property
    def build_seconds(self) -> float:
        return sum(v for _, _, _, _, v in self.record)

    def profile(self) -> TorqueProfile:
        return self.solved.profile()

    def verify(self) -> list[Trajectory]:
        return list(self.trajectories)


def generated_scenarios(ps, weights, st, T, law: TorqueProfile, play, first: list, tol: float) -> GeneratedStart:
    """Scenario generation: the robust start over the scenarios ``first`` (indices into ``ps``), then with the
    excluded scenario whose verified weighted overload under that profile exceeds the objective most, until
    none exceeds it by more than ``tol``: the start over the subset then holds every scenario within its
    objective. ``play(law)``: every scenario's simulated start."""
    chosen, record = sorted(set(first)), []
    weighted = tuple(n for n in LOADS if st.weights.get(n, 0) > 0)
    trs = play(law)
    while True:
        sol = solve_robust_phased([ps[i] for i in chosen], [weights[i] for i in chosen], st, T, law,
                                  [trs[i] for i in chosen])
        law = sol.profile()
        trs = play(law)
        record.append((tuple(chosen), sol.iterations, sol.objective, sol.solve_seconds, sol.build_seconds))
        worst = {i: max(weights[i] * st.weights[n] * trs[i].overload(n) for n in weighted)
                 for i in range(len(ps)) if i not in chosen}
        j = max(worst, key=worst.get, default=None)
        if j is None or worst[j] <= sol.objective * (1 + tol):
            break
        chosen = sorted(chosen + [j])
    starts = []
    for i, (p, tr) in enumerate(zip(ps, trs)):
        if i in chosen:
            starts.append(sol.starts[chosen.index(i)])
            continue
        bound = {n: tr.overload(n) for n in LOADS}
        bound.update({n: sol.objective / (weights[i] * st.weights[n]) for n in weighted})
        bound.update({n: st.caps[n] for n in st.caps})
        starts.append(Excluded(p, st, bound))
    return GeneratedStart(sol, tuple(chosen), tuple(starts), tuple(record), tuple(trs))
