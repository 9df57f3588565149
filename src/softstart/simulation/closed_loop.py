"""A feedback start in the loop: the controller's ``step`` once a cycle, the plant between samples.

The plant is integrated by CVODES over each cycle with the command held; the drum gets min(command,
M(beta_dot)). On the paper's model one integrator serves every cycle; on the model options (slack, a
unilateral rope, static friction) the switching simulator (``simulation.switching``) carries the start on from
cycle to cycle, its modes switching exactly where their guards say, within a cycle as anywhere. The measurement of cycle k is the true signal at t_k with the sensors' noise and
quantisation (``control.sensors``); the command it gives is held over cycle k + delay (the first cycles use
the measurement at t = 0: the system is at rest before the start). The loop runs until the law has handed
over to the characteristic and the settle window has passed, or to ``simulation.t_end_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..drives.held import HeldCommand
from ..model import LOADS, ode, outputs
from ..parameters import DERIVED, VECTOR, Parameters, SymbolicParameters
from .switching import HybridSimulator
from .tight import SimulationSettings, Simulator, Trajectory, cached

SETTLED = 0.02  # the log is at speed when its speed stays within 2 % of steady


def settled_time(t: np.ndarray, v: np.ndarray, v_ss: float) -> float:
    """The first time [s] of ``t`` from which the log speed ``v`` stays within ``SETTLED`` of ``v_ss`` (inf:
    it is outside at the end)."""
    out = np.abs(v / v_ss - 1.0) > SETTLED
    if out[-1]:
        return math.inf
    last = np.nonzero(out)[0]
    return float(t[last[-1] + 1]) if last.size else 0.0


@dataclass(frozen=True)
class ClosedLoopTrajectory:
    """A closed-loop start: cycle times t [s], the command held over each cycle [N*m], the measurements (sensor
    order) and the controller's state at each cycle; the plant sampled every ``dt_out`` (t_fine, states, applied
    drum torque)."""

    p: Parameters
    t: np.ndarray
    command: np.ndarray
    measured: np.ndarray
    controller_state: np.ndarray
    t_fine: np.ndarray = field(repr=False)
    Q: np.ndarray = field(repr=False)
    torque: np.ndarray = field(repr=False)
    solve_times: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)  # a solver's per cycle [s]
    hybrid: tuple | None = field(default=None, repr=False)  # on the model options: (HybridSimulator, its Path)

    def signal(self, name: str) -> np.ndarray:
        """A named output (``model.outputs``) on the fine grid (a slack rope's tension zero)."""
        if name == "drive_torque_Nm":
            return self.torque
        y = np.array(outputs(self.p, self.Q.T, self.torque)[name], float).ravel()
        if name == "rope_tension_N" and self.hybrid is not None:
            path = self.hybrid[1]
            y = np.where([m[0] == "slack" for m in path.modes + path.modes[-1:]], 0.0, y)
        return y

    def overload(self, name: str) -> float:
        """Peak of a load over the start, over its steady value."""
        return float(np.max(self.signal(name)) / self.p.steady[name])

    @property
    def time_to_speed(self) -> float:
        """The first time [s] from which the log's speed stays within 2 % of steady (inf: never)."""
        return settled_time(self.t_fine, self.signal("log_speed_m_s"), self.p.steady["log_speed_m_s"])

    @property
    def max_rate(self) -> float:
        """The fastest change of the command between cycles [N*m/s]."""
        dt = self.t[1] - self.t[0]
        return float(np.max(np.abs(np.diff(self.command))) / dt) if self.command.size > 1 else 0.0

    def summary(self) -> dict:
        return {"overload": {n: self.overload(n) for n in LOADS}, "time_to_speed_s": self.time_to_speed,
                "cycles": int(self.command.size), "max_command_rate_Nm_s": self.max_rate}

    def solve_time_ms(self) -> dict | None:
        """The controller's solve per cycle [ms] (median, p99, max; the first cycle's cold solve apart), if it
        solves one: a timing, so no committed file holds it."""
        if self.solve_times.size < 2:
            return None
        ms = 1e3 * self.solve_times[1:]
        return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99)), "max": float(np.max(ms)),
                "cycles": int(ms.size)}


def plant(cycle: float, samples: int, rtol: float, atol: float) -> ca.Function:
    """One cycle of the plant, for any system: ``F(x0, p=[command, the system's parameter vector]) -> states at
    samples`` equal steps over the cycle; built once per cycle, sampling and tolerances (``tight.cached``)."""
    def build():
        q, u = ca.SX.sym("q", 6), ca.SX.sym("u")
        P = ca.SX.sym("P", len(VECTOR) + len(DERIVED))
        ps = SymbolicParameters(P)
        M = ca.fmin(u, ps.motor_drum_torque(q[3]))
        grid = list(np.linspace(0.0, cycle, samples + 1)[1:])
        return ca.integrator("plant", "cvodes", {"x": q, "p": ca.vertcat(u, P), "ode": ode(ps, q, M)}, 0.0, grid,
                             {"abstol": atol, "reltol": rtol})
    return cached(("closed_loop_plant", cycle, samples, rtol, atol), build)


def true_signals(p: Parameters, q: np.ndarray, M: float, order: tuple, slack: bool = False) -> np.ndarray:
    """The signals the sensors of ``order`` read at state q under the applied drum torque M [N*m] (``slack``:
    the rope is slack, and its tension zero)."""
    out = []
    for name in order:
        if name == "rope_tension_N":
            out.append(0.0 if slack else float(outputs(p, q, M)["rope_tension_N"]))
        elif name == "drum_speed_rad_s":
            out.append(float(q[3]))
        else:  # the motor's pressure: its torque over its displacement per radian
            out.append(2 * math.pi * M / (p.i_w * p.eta) / p.motor_displacement_m3_rev)
    return np.array(out)


def run(p: Parameters, step: ca.Function, x0: np.ndarray, settings, t_end: float, settle: float,
        dt_out: float = 1e-3, rtol: float = 1e-9, atol: float = 1e-10) -> ClosedLoopTrajectory:
    """The closed loop of ``step`` (``control`` settings ``settings``) on the system ``p``: until the law has
    handed over (its state's last entry) and ``settle`` [s] have passed (inf: never), or to ``t_end`` [s]."""
    cycle = settings.cycle
    samples = max(1, int(math.ceil(cycle / dt_out - 1e-9)))
    plant_ = _Hybrid(p, samples, dt_out, rtol, atol) if p.hybrid else _Tight(p, cycle, samples, rtol, atol)
    K = int(math.floor(t_end / cycle + 1e-9))
    e = settings.noise(K)
    q = np.array(p.initial_state(), float)
    M = p.r * p.S_initial
    x_c = np.array(x0, float)
    ys, us, xs, qs, Ms = [], [], [x_c.copy()], [q[None, :]], [np.array([M])]
    end = K
    for k in range(K):
        ys.append(settings.measure(true_signals(p, q, M, settings.order, plant_.slack), e[k]))
        u, x_next = step(x_c, ys[max(k - settings.delay, 0)])
        u, x_c = float(u), np.array(x_next, float).ravel()
        Q = plant_.cycle(q, u, cycle * k, cycle * (k + 1))
        torque = np.minimum(u, p.motor_drum_torque(Q[:, 3]))
        us.append(u), xs.append(x_c.copy()), qs.append(Q), Ms.append(torque)
        q, M = Q[-1], float(torque[-1])
        if x_c[-1] > 0.5 and end == K and math.isfinite(settle):
            end = min(K, k + 1 + int(math.ceil(settle / cycle)))
        if k + 1 >= end:
            break
    n = len(us)
    ys.append(settings.measure(true_signals(p, q, M, settings.order, plant_.slack), e[n]))
    t_fine = (np.array(plant_.path.ts) if p.hybrid else np.concatenate(
        [[0.0]] + [cycle * k + np.linspace(0, cycle, samples + 1)[1:] for k in range(n)]))
    return ClosedLoopTrajectory(p=p, t=cycle * np.arange(n + 1), command=np.array(us), measured=np.array(ys),
                                controller_state=np.array(xs), t_fine=t_fine, Q=np.vstack(qs),
                                torque=np.concatenate(Ms), solve_times=np.array(getattr(step, "solve_times", []),
                                                                                 float),
                                hybrid=(plant_.sim, plant_.path) if p.hybrid else None)


class _Tight:
    """The paper's model over a cycle: one integrator (``plant``) for every cycle and system."""

    slack = False

    def __init__(self, p, cycle, samples, rtol, atol):
        self.F, self.P = plant(cycle, samples, rtol, atol), p.vector()

    def cycle(self, q, u, t0, t1) -> np.ndarray:
        """The states at the cycle's samples after t0 [s] under the command u [N*m]."""
        return np.array(self.F(x0=q, p=np.concatenate([[u], self.P]))["xf"], float).T


class _Hybrid:
    """The model options over a cycle: the switching simulator carries its path on, the command held."""

    def __init__(self, p, samples, dt_out, rtol, atol):
        self.samples = samples
        self.sim = HybridSimulator(p, HeldCommand([0.0, 1.0], [0.0, 0.0]),
                                   SimulationSettings(dt_out=dt_out, rtol=rtol, atol=atol))
        self.sim.time_invariant = True
        self.path = self.sim.start()

    @property
    def slack(self) -> bool:
        return self.path.mode[0] == "slack"

    def cycle(self, q, u, t0, t1) -> np.ndarray:
        """The states at the cycle's samples (and its switches) after t0 [s] under the command u [N*m]."""
        self.sim.drive = HeldCommand([t0], [u])
        n = len(self.path.ts)
        self.sim.advance(self.path, np.linspace(t0, t1, self.samples + 1))
        return np.array(self.path.Qs[n:], float)


class ClosedLoopSimulator(Simulator):
    """A sampled feedback law (``drives.feedback.FeedbackLaw``) on the system ``p``: ``run`` runs its closed loop
    over ``settings.t_end``, and returns the ``Trajectory`` of the command it held (its samples the loop's own,
    refined between them by re-integration under the held command, as any trajectory is)."""

    def __init__(self, p: Parameters, feedback, settings):
        super().__init__(p, HeldCommand([0.0, 1.0], [0.0, 0.0]), settings)
        self.feedback = feedback

    def run(self, energy: bool = False) -> Trajectory:
        if energy:
            raise ValueError("a feedback law's closed loop gives no energy balance")
        s, law = self.settings, self.feedback.law
        loop = run(self.p, law.step(), law.x0, self.feedback.settings, s.t_end, math.inf, dt_out=s.dt_out,
                   rtol=s.rtol, atol=s.atol)
        self.drive = HeldCommand(loop.t[:-1], loop.command, self.feedback.describe())
        if loop.hybrid is not None:  # the switching simulator's trajectory, with its modes and events
            sim, path = loop.hybrid
            sim.drive, sim.settings = self.drive, s
            return sim.trajectory(path)
        per = (loop.t_fine.size - 1) // loop.command.size
        U = np.concatenate([np.repeat(loop.command, per), loop.command[-1:]])[None, :]
        return Trajectory(self, loop.t_fine, loop.Q, U, None)
