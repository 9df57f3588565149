"""Optimal soft start: direct multiple shooting with Ipopt, and its verification.

The drive torque M [N*m] is a state whose rate (piecewise constant on N
intervals) is the control, so M is continuous and piecewise linear. Each
interval is integrated by M fixed RK4 steps, written out as one SX function
and mapped over the intervals of the NLP; the path constraints (motor
envelope, overload epigraph and caps, log not sliding back) hold at every RK4
step, not only at the shooting nodes. The start begins in the baseline's
initial state with the drum held by M = r*S_k0, and ends at the exact steady
state at T, where the motor's own characteristic takes over.

A breakpoint table (``knots``) shares one rate between consecutive knots and,
instead of the steady state at T, hands over with a continuous torque and keeps
the min-max for ``POST_WINDOW`` after T under the characteristic.

``StartProblem`` is the problem, ``OptimalStart`` its solution (with
``sample`` between nodes, ``profile`` and ``verify``), ``solve_start`` the
short front end that also verifies and refines.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from . import model
from .drives import TorqueProfile
from .parameters import Parameters
from .problem import MAX_START_S, StartSettings
from .simulation import LOADS, SimulationSettings, Simulator, Trajectory

NX = 7  # [beta, u, x, beta_dot, u_dot, x_dot, M]
REG = 1e-6  # weight of the smoothing term on the (scaled) torque rate
VERIFY_TOL = 0.005  # a verified peak may exceed the optimiser's by at most 0.5 %
# MUMPS, sequential, fixed options and a fixed initial guess: the same input gives the same iterates
IPOPT_OPTIONS = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.max_iter": 500,
                 "ipopt.tol": 1e-8, "ipopt.linear_solver": "mumps", "ipopt.mu_strategy": "adaptive"}
POST_WINDOW = 1.0  # [s] after the handover kept in a breakpoint table's min-max
POST_STEP = 0.5  # RK4 step times the fastest closed-loop |eigenvalue| after the handover
MAX_REFINEMENTS = 3  # times the RK4 steps per interval may be doubled to pass verification
CAP_MARGIN = 1e-3  # caps are imposed 0.1 % tighter, so that verified peaks meet them
LOAD_OF = {"drive_torque_Nm": lambda p, x: x[6],
           "rope_tension_N": lambda p, x: model.outputs(p, x, x[6])["rope_tension_N"],
           "boom_force_N": lambda p, x: p.c_n * x[1]}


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


def _rk4_steps(f, x, u, h, n):
    """States after each of ``n`` RK4 steps of size ``h``."""
    out = []
    for _ in range(n):
        k1 = f(x, u)
        k2 = f(x + h / 2 * k1, u)
        k3 = f(x + h / 2 * k2, u)
        k4 = f(x + h * k3, u)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(x)
    return out


@dataclass
class OptimalStart:
    """Solution of a ``StartProblem``: nodes, torque profile, solver record."""

    problem: "StartProblem"
    T: float
    X: np.ndarray              # (N+N_post+1) x 7 node states, SI
    rate: np.ndarray           # N+N_post torque rates [N*m/s] (0 after the handover)
    objective: float
    status: str
    iterations: int
    solve_seconds: float
    build_seconds: float
    refinements: list = field(default_factory=list)
    verified_within_tolerance: bool | None = None  # set by solve_start
    _planned: dict | None = field(default=None, repr=False)

    @property
    def N(self) -> int:
        return self.problem.settings.N

    @property
    def t(self) -> np.ndarray:
        """Shooting-node times of the profile, 0 to T [s]."""
        return np.linspace(0.0, self.T, self.N + 1)

    @property
    def torque(self) -> np.ndarray:
        """Drum torque of the profile at its nodes [N*m]."""
        return self.X[:self.N + 1, 6]

    def profile(self) -> TorqueProfile:
        """The torque profile as a drive law (linear between nodes, characteristic after T)."""
        return TorqueProfile(self.t, self.torque)

    def sample(self, grid: str = "integrator", refine: int = 1) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The optimiser's own trajectory between the nodes.

        ``grid='control'``: at the nodes; ``'integrator'``: at every RK4 step,
        ``refine`` times finer (re-integrated with RK4 from each node).
        """
        p, N = self.problem.p, self.N
        dt = self.T / N
        n_int = self.X.shape[0] - 1
        t_nodes = dt * np.arange(n_int + 1)
        handover = (np.arange(n_int) >= N).astype(float)
        if grid == "control":
            t, X = t_nodes, self.X
            flag = np.append(handover, 1.0 if n_int > N else 0.0)
        elif grid == "integrator":
            rows, times, flags = [self.X[0]], [0.0], [0.0]
            for k in range(n_int):
                steps = self.problem.settings.M * refine * (self.problem.post_substeps if handover[k] else 1)
                h = dt / steps
                f = lambda x, u, k=k: self.problem.f_aug(x, u, handover[k])  # noqa: E731
                xs = _rk4_steps(f, ca.DM(self.X[k]), self.rate[k], h, steps)
                rows += [np.array(x).ravel() for x in xs]
                times += [t_nodes[k] + (j + 1) * h for j in range(steps)]
                flags += [handover[k]] * steps
            t, X, flag = np.array(times), np.array(rows), np.array(flags)
        else:
            raise ValueError("grid must be 'control' or 'integrator'")
        M_eff = (1 - flag) * X[:, 6] + flag * p.motor_drum_torque(X[:, 3])
        y = model.outputs(p, X[:, :6].T, M_eff)
        return t, {k: np.asarray(v, dtype=float) * np.ones_like(t) for k, v in y.items()}

    def planned_overload(self) -> dict[str, float]:
        """Overload factors of the optimiser's own trajectory at its RK4 steps."""
        if self._planned is None:
            _, y = self.sample("integrator")
            ss = self.problem.p.steady
            self._planned = {n: float(np.max(y[n]) / ss[n]) for n in LOADS}
        return dict(self._planned)

    def verify(self, settings: SimulationSettings | None = None) -> Trajectory:
        """Re-simulate the profile with CVODES over [0, T + settle window]."""
        s = settings or verify_settings(self.problem.settings, self.T)
        return Simulator(self.problem.p, self.profile(), s).run()


def verify_settings(settings: StartSettings, T: float) -> SimulationSettings:
    """CVODES over [0, T + settle window], output at least every RK4 step (1 ms at most)."""
    dt = min(1e-3, T / settings.N / settings.M)
    t_end = T + settings.settle_window
    return SimulationSettings(t_end=round(t_end / dt) * dt, dt_out=dt, rtol=1e-9, atol=1e-10)


class StartProblem:
    """Minimum-overload (or shortest) start of a given system, as an NLP for Ipopt."""

    def __init__(self, p: Parameters, settings: StartSettings, knots: list[int] | None = None):
        self.p, self.settings = p, settings
        # None: a free rate on every interval; else the node indices of a piecewise-linear torque
        self.knots = None if knots is None else sorted(set(int(k) for k in knots) | {0, settings.N})
        q = ca.SX.sym("q", NX)
        rate, flag = ca.SX.sym("rate"), ca.SX.sym("handover")
        # flag 0: torque is the state q[6], its rate the control; 1: the motor characteristic drives
        M_eff = (1 - flag) * q[6] + flag * p.motor_drum_torque(q[3])
        self.f_aug = ca.Function("f_aug", [q, rate, flag],
                                 [ca.vertcat(model.ode(p, q[:6], M_eff), (1 - flag) * rate)])
        self.ss = p.steady
        self.n_post = 0  # intervals after the handover at T inside the NLP (breakpoint tables only)
        # RK4 sub-steps per profile step after the handover, where the characteristic's slope adds a fast pole
        self.post_substeps = 1

    # --- helpers --------------------------------------------------------------
    def initial_torque(self) -> float:
        """Torque holding the drum at rest at t = 0: r*S_k0 [N*m]."""
        return self.p.r * self.p.S_initial

    def _scales(self, T):
        ss, p = self.ss, self.p
        w_boom = math.sqrt(p.c_n / p.m_n)
        return np.array([max(1.0, ss["drum_speed_rad_s"] * T), ss["boom_deflection_m"],
                         max(0.1, ss["log_speed_m_s"] * T), ss["drum_speed_rad_s"],
                         ss["boom_deflection_m"] * w_boom, ss["log_speed_m_s"], ss["drive_torque_Nm"]])

    def _groups(self):
        """Intervals sharing one torque rate: one group between knots, else one each."""
        if self.knots is None:
            return [[k] for k in range(self.settings.N)]
        return [list(range(a, b)) for a, b in zip(self.knots[:-1], self.knots[1:])]

    # --- transcription ----------------------------------------------------------
    def _interval(self, free_T: bool, D, rate_scale, weights, caps, handover: bool):
        """SX function of one shooting interval: (x_k, x_k+1, rate, z, h) -> (defect, path terms).

        ``h`` is the RK4 step of the profile; after the handover each step is cut into
        ``post_substeps`` (the characteristic's fast pole), the path checked as often as before.
        """
        p, ss, M = self.p, self.ss, self.settings.M
        xk, xn = ca.SX.sym("xk", NX), ca.SX.sym("xn", NX)
        u, z, h = ca.SX.sym("u"), ca.SX.sym("z"), ca.SX.sym("h")
        flag = 1.0 if handover else 0.0
        k = self.post_substeps if handover else 1
        Dm = ca.DM(D)

        def path_terms(x):
            char = p.motor_drum_torque(x[3])
            x = ca.vertcat(x[:6], (1 - flag) * x[6] + flag * char)
            terms = [(char - x[6]) / ss["drive_torque_Nm"], x[5] / ss["log_speed_m_s"]]
            for n in LOADS:
                ol = LOAD_OF[n](p, x) / ss[n]
                if not free_T and n in weights:
                    terms.append(z - weights[n] * ol)
                if n in caps:
                    terms.append(caps[n] * (1 - CAP_MARGIN) - ol)
            return terms

        steps = _rk4_steps(lambda x, r: self.f_aug(x, r, flag), Dm * xk, u * rate_scale, h / k, M * k)
        path = []
        for xj in steps[k - 1:-1:k] + [Dm * xn]:  # every (profile) RK4 step; the last is the next node
            path += path_terms(xj)
        return ca.Function("interval", [xk, xn, u, z, h], [xn - steps[-1] / Dm, ca.vertcat(*path)])

    def _build(self, free_T: bool, T_ref: float):
        st, ss = self.settings, self.ss
        N, M = st.N, st.M
        D = self._scales(T_ref)
        rate_scale = ss["drive_torque_Nm"] / T_ref
        weights = {n: w for n, w in st.weights.items() if w > 0}
        groups = self._groups()
        n_int = N + self.n_post
        Xs = ca.MX.sym("X", NX, n_int + 1)
        Us = ca.MX.sym("U", len(groups))
        z = ca.MX.sym("z")  # s (min-max epigraph) or T / T_ref (shortest start)
        h = (z * T_ref if free_T else T_ref) / (N * M)
        U_int = ca.horzcat(*[Us[g] for g, ks in enumerate(groups) for _ in ks])
        F = self._interval(free_T, D, rate_scale, weights, st.caps, handover=False).map(N)
        defect, path = F(Xs[:, :N], Xs[:, 1:N + 1], U_int, z, h)
        defects, paths = [defect], [path]
        if self.n_post:
            F_post = self._interval(free_T, D, rate_scale, weights, st.caps, handover=True).map(self.n_post)
            defect, path = F_post(Xs[:, N:-1], Xs[:, N + 1:], 0, z, h)
            defects.append(defect)
            paths.append(path)
        g_list = [ca.vec(ca.horzcat(*defects))]
        if self.knots is not None:
            # handover: the profile ends on the characteristic, so the torque is continuous at T
            g_list.append((self.p.motor_drum_torque(D[3] * Xs[3, N]) - D[6] * Xs[6, N]) / ss["drive_torque_Nm"])
        n_eq = sum(g.numel() for g in g_list)
        g_list.append(ca.vec(ca.horzcat(*paths)))
        g_all = ca.vertcat(*g_list)
        n_cont = n_eq
        w = ca.vertcat(ca.vec(Xs), Us, z)
        f = z + REG * ca.sumsqr(Us) / Us.numel()
        solver = ca.nlpsol("softstart_ocp", "ipopt", {"x": w, "f": f, "g": g_all}, dict(IPOPT_OPTIONS))
        lbg = np.zeros(g_all.numel())
        ubg = np.concatenate([np.zeros(n_cont), np.full(g_all.numel() - n_cont, np.inf)])
        return solver, D, rate_scale, lbg, ubg, len(groups)

    def _bounds(self, D, rate_scale, n_u, free_T, T_ref):
        """Bounds: initial state, torque floor, steady state at T (not for tables), rate limit."""
        st, p, ss = self.settings, self.p, self.ss
        N = st.N
        lbX = np.full((NX, N + self.n_post + 1), -np.inf)
        ubX = np.full((NX, N + self.n_post + 1), np.inf)
        lbX[6, :N + 1] = st.torque_min
        x0 = np.array(p.initial_state() + [self.initial_torque()])
        lbX[:, 0] = ubX[:, 0] = x0
        if self.knots is None:  # the exact steady state at T
            end = {3: ss["drum_speed_rad_s"], 1: ss["boom_deflection_m"], 4: 0.0, 5: ss["log_speed_m_s"],
                   6: ss["drive_torque_Nm"]}
            for i, v in end.items():
                lbX[i, N] = ubX[i, N] = v
        lbX, ubX = lbX / D[:, None], ubX / D[:, None]
        r = st.torque_rate_max / rate_scale
        if free_T:
            z_lb, z_ub = 1e-3, MAX_START_S / T_ref
        else:
            z_lb, z_ub = 0.0, np.inf
        lbx = np.concatenate([lbX.ravel(order="F"), np.full(n_u, -r), [z_lb]])
        ubx = np.concatenate([ubX.ravel(order="F"), np.full(n_u, r), [z_ub]])
        return lbx, ubx

    def _guess(self, D, rate_scale, T_ref, free_T, warm: OptimalStart | None):
        """Initial guess: the ``warm`` solution, or smooth speed ramps to the steady state."""
        T = T_ref
        p, ss, N = self.p, self.ss, self.settings.N
        if warm is not None and warm.N == N:
            X = warm.X[:N + 1].T
            U = np.array([np.mean(warm.rate[ks]) for ks in self._groups()])
            z = warm.T / T_ref if free_T else max(1.0, float(np.max(list(warm.planned_overload().values()))))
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
            M = self.initial_torque() + (ss["drive_torque_Nm"] - self.initial_torque()) * tau
            X = np.vstack([beta, u, x, ss["drum_speed_rad_s"] * speed, np.zeros_like(tau),
                           ss["log_speed_m_s"] * speed, M])
            U = np.diff(M)[[ks[0] for ks in self._groups()]] / (T / N)
            z = 1.0 if free_T else 1.0 + 2 * (lower_bound(p, T)["rope_tension_N"] - 1)
        if self.n_post:  # after the handover: roll the characteristic forward with RK4
            M = self.settings.M * self.post_substeps
            h = T / N / M
            cols, x = [], ca.DM(X[:, -1])
            for _ in range(self.n_post):
                x = _rk4_steps(lambda xx, r: self.f_aug(xx, r, 1.0), x, 0.0, h, M)[-1]
                cols.append(np.array(x).ravel())
            X = np.hstack([X, np.array(cols).T])
        return np.concatenate([(X / D[:, None]).ravel(order="F"), U / rate_scale, [z]])

    # --- solving ------------------------------------------------------------------
    def solve(self, T: float | None = None, warm: OptimalStart | None = None) -> OptimalStart:
        """Solve for duration ``T`` [s] (min-max), or the shortest ``T`` (objective 'shortest')."""
        st = self.settings
        free_T = st.objective == "shortest"
        T = st.T if T is None else T
        T_ref = T
        if free_T:
            T_ref = max(T, self.shortest_bound())
            if T_ref > MAX_START_S:
                raise StartInfeasible(f"the caps {self.settings.caps} need a start longer than "
                                      f"{MAX_START_S:g} s by the lower bound alone")
        self.n_post = 0 if self.knots is None else int(round(min(st.settle_window, POST_WINDOW) / (T_ref / st.N)))
        if self.n_post:
            h = T_ref / (st.N * st.M)
            self.post_substeps = max(1, math.ceil(h * model.fastest_mode(self.p, closed_loop=True) / POST_STEP))
        t0 = time.perf_counter()
        solver, D, rate_scale, lbg, ubg, n_u = self._build(free_T, T_ref)
        lbx, ubx = self._bounds(D, rate_scale, n_u, free_T, T_ref)
        w0 = self._guess(D, rate_scale, T_ref, free_T, warm)
        build = time.perf_counter() - t0
        t0 = time.perf_counter()
        sol = solver(x0=w0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        seconds = time.perf_counter() - t0
        stats = solver.stats()
        status = stats["return_status"]
        w = np.array(sol["x"]).ravel()
        n_nodes = st.N + self.n_post + 1
        X = (w[:NX * n_nodes].reshape(n_nodes, NX) * D)
        U = w[NX * n_nodes:NX * n_nodes + n_u] * rate_scale
        rate = np.zeros(n_nodes - 1)
        for g, ks in enumerate(self._groups()):
            rate[ks] = U[g]
        z = float(w[-1])
        T_sol = z * T_ref if free_T else T
        res = OptimalStart(self, T_sol, X, rate, z, status, int(stats["iter_count"]), seconds, build)
        if status in ("Infeasible_Problem_Detected", "Restoration_Failed", "Local_Infeasibility"):
            raise StartInfeasible(f"Ipopt: {status}")
        if not stats["success"]:
            raise SolverFailed(f"Ipopt stopped with status {status} after {res.iterations} iterations", status)
        return res

    def shortest_bound(self) -> float:
        """Shortest T [s] the overload caps allow by the lower bound (0 without caps)."""
        p = self.p
        T = 0.0
        for n, cap in self.settings.caps.items():
            lb1 = lower_bound(p, 1.0)[n] - 1.0  # every bound's excess over 1 scales exactly as 1/T
            if cap > 1 and lb1 > 0:
                T = max(T, lb1 / (cap - 1.0))
        return T

    def shortest_feasible(self) -> float:
        """Shortest start [s] the motor envelope allows, ignoring the overload objective."""
        relaxed = replace(self.settings, objective="shortest")
        return StartProblem(self.p, relaxed).solve(T=self.settings.T).T


def select_knots(torque: np.ndarray, K: int) -> list[int]:
    """K node indices whose piecewise-linear interpolation follows ``torque`` best.

    Greedy, as Douglas-Peucker: start with both ends, add the node farthest
    from the current interpolation until K are chosen.
    """
    idx = np.arange(torque.size)
    chosen = [0, torque.size - 1]
    while len(chosen) < min(K, torque.size):
        dev = np.abs(torque - np.interp(idx, chosen, torque[chosen]))
        dev[chosen] = -1.0
        chosen = sorted(chosen + [int(np.argmax(dev))])
    return chosen


def solve_start(p: Parameters, settings: StartSettings, T: float | None = None, knots: int | None = None,
                warm: OptimalStart | None = None) -> tuple[OptimalStart, Trajectory]:
    """Solve, re-simulate and refine until verified; returns (solution, verified trajectory).

    If a verified peak exceeds the optimiser's own by more than 0.5 %, the
    problem is solved again with twice the RK4 steps per interval (up to
    ``MAX_REFINEMENTS`` times); each refinement is recorded in ``solution.refinements``.
    ``knots``: restrict the torque to that many linear breakpoints (PLC ramp
    blocks), placed where the ``warm`` solution's torque bends most
    (``select_knots``), their torques optimised again.
    """
    if knots is not None:
        knots = select_knots(warm.torque, knots)
    prob = StartProblem(p, settings, knots=knots)
    sol = prob.solve(T, warm=warm)
    notes = []
    for _ in range(MAX_REFINEMENTS + 1):
        tr = sol.verify()
        planned = sol.planned_overload()
        worst = max((tr.overload(n) / planned[n] - 1.0, n) for n in LOADS if settings.weights.get(n, 0) > 0
                    or n in settings.caps)
        within = worst[0] <= VERIFY_TOL
        if within:
            break
        if len(notes) == MAX_REFINEMENTS:
            notes.append(f"verified {worst[1]} peak still {100 * worst[0]:.2f}% above the optimiser's after "
                         f"{MAX_REFINEMENTS} refinements: the reported (verified) overloads stand; try more "
                         "intervals (start.N)")
            break
        notes.append(f"verified {worst[1]} peak {100 * worst[0]:.2f}% above the optimiser's with "
                     f"M = {prob.settings.M}; refined to M = {2 * prob.settings.M}")
        prob = StartProblem(p, replace(prob.settings, M=2 * prob.settings.M), knots=knots)
        try:
            sol = prob.solve(sol.T, warm=sol)
        except (StartInfeasible, SolverFailed):
            sol = prob.solve(sol.T)  # the warm start can mislead Ipopt: once more from the smooth guess
    sol.refinements = notes
    sol.verified_within_tolerance = within
    return sol, tr
