"""Simulation with exact switching: a rope that goes slack, a log held by static friction.

Modes are (rope, log): the rope ``taut`` (S = c*delta + b*delta_dot, the boom
loaded by c*delta*cos(theta)) or ``slack`` (S = 0, the boom unloaded; only
with ``rope.model: unilateral``); the log ``stuck`` (at rest, held by its
static resistance), ``forward`` or ``backward`` (kinetic resistance F0 against
the motion). Each mode is integrated by CVODES over the output grid; where a
switching function changes sign between two samples, its root is found by
regula falsi (Illinois) on the step from the earlier sample, the state there
becomes a grid point and the integrator restarts in the new mode. Nothing is
smoothed. Switching functions (a switch when one becomes positive):

- taut -> slack: -S (the tension would become negative);
- slack -> taut: min(c*delta, S) (the rope is stretched and would pull);
- stuck -> forward: S/cos(alpha) - F_static - m*g*sin(lambda) (breakaway);
- stuck -> backward: m*g*sin(lambda) - F_static - S/cos(alpha);
- forward -> stop: -x_dot; backward -> stop: x_dot. At a stop x_dot is set to 0
  and the log sticks if its static resistance holds it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .. import interrupts, model
from ..drives import DriveLaw
from ..drives.base import NUMPY
from ..model import power, rhs, rope_loads
from ..parameters import Parameters
from .tight import IntegrationFailed, SimulationSettings, Simulator, Trajectory

MAX_EVENTS = 2000
CHUNK = 50  # output samples integrated in one mode before its guards are checked
ROOT_TOL = 1e-12  # [s] width of the final bracket of a switching time
SHIFTED_KEPT = 64  # integrators kept per simulator for the grids of a time-invariant drive
POWER = ("motor_work_J", "rope_dissipation_J", "resistance_work_J", "boom_input_work_J", "boom_dissipation_J")


def guards(p: Parameters, q, mode):
    """Switching functions of ``mode``: a switch where one becomes positive, with its target."""
    rope, log = mode
    S, _, delta, _ = rope_loads(p, q, rope)
    ca_ = math.cos(p.alpha)
    out = []
    if p.rope_model == "unilateral":
        if rope == "taut":
            out.append((-S, ("slack", log)))
        else:
            out.append((ca.fmin(p.c * delta, rope_loads(p, q, "taut")[0]), ("taut", log)))
    gravity = p.m * p.g * math.sin(p.lam)
    if log == "stuck":
        out.append((S / ca_ - p.F_static - gravity, (rope, "forward")))
        out.append((gravity - p.F_static - S / ca_, (rope, "backward")))
    elif log == "forward":
        out.append((-q[5], (rope, "stop")))
    else:
        out.append((q[5], (rope, "stop")))
    return out


@dataclass
class Path:
    """A hybrid integration so far: its time [s], state and mode, and its samples (times, states, work, the mode
    of each interval) and switching events (time, from, to)."""

    t: float
    q: np.ndarray
    mode: tuple
    ts: list
    Qs: list
    Ws: list
    modes: list
    events: list


class HybridSimulator(Simulator):
    """A drive law on a system with model options (``Parameters.hybrid``): CVODES per mode, exact switching."""

    def __init__(self, p: Parameters, drive: DriveLaw, settings: SimulationSettings):
        super().__init__(p, drive, settings)
        self._modes: dict = {}
        #: the drive's torque does not depend on time (a held command): the integrators of each mode and grid
        #: serve every start time (the closed loop's cycles)
        self.time_invariant = False

    def _mode(self, mode):
        """(ode, power, guard Function) of a mode, built once."""
        if mode not in self._modes:
            t, q, u, _ = self._sym
            M = self.drive.torque(self.p, t, q, u)
            g = guards(self.p, q, mode)
            gf = ca.Function("guards", [t, q, u], [ca.vertcat(*[e for e, _ in g])]) if g else None
            self._modes[mode] = (rhs(self.p, q, M, mode), power(self.p, q, M, mode), gf, [m for _, m in g])
        return self._modes[mode]

    def initial_mode(self, q0) -> tuple:
        p = self.p
        S, _, delta, _ = rope_loads(p, np.asarray(q0), "taut")
        rope = "taut" if p.rope_model == "linear" or (delta > 0 and S > 0) else "slack"
        return rope, self._log_after_rest(q0, rope)

    def _log_after_rest(self, q, rope) -> str:
        """The log's mode when it is at rest in state ``q``: stuck while its static resistance holds it."""
        p = self.p
        S = rope_loads(p, np.asarray(q), rope)[0]
        pull = float(S) / math.cos(p.alpha) - p.m * p.g * math.sin(p.lam)
        if pull > p.F_static:
            return "forward"
        if pull < -p.F_static:
            return "backward"
        return "stuck"

    def _integrator(self, mode, tg, energy):
        t, q, u, _ = self._sym
        ode, pw, _, _ = self._mode(mode)
        dae = {"x": q, "t": t, "u": u, "ode": ode}
        if energy:
            dae["quad"] = pw
        if self.time_invariant and not energy:  # one integrator per mode and grid, shifted to each start
            key = ("shifted", mode, tuple(np.round(tg - tg[0], 12)))
            if key not in self._modes:
                assert not ca.depends_on(ode, t), "a drive whose torque depends on time is not time invariant"
                if len(self._modes) > SHIFTED_KEPT:
                    for k in [k for k in self._modes if k[0] == "shifted"][:SHIFTED_KEPT // 2]:
                        del self._modes[k]
                self._modes[key] = ca.integrator("hybrid", "cvodes", dae, 0.0, tg - tg[0], self._opts())
            return self._modes[key]
        return ca.integrator("hybrid", "cvodes", dae, float(tg[0]), tg, self._opts())

    def _stepper(self, mode):
        """x(t0 + h) from x(t0): CVODES in scaled time, p = [t0, h, u]."""
        key = ("step", mode)
        if key not in self._modes:
            t, q, u, _ = self._sym
            ode = self._mode(mode)[0]
            tau, t0, h = ca.SX.sym("tau"), ca.SX.sym("t0"), ca.SX.sym("h")
            dae = {"x": q, "t": tau, "p": ca.vertcat(t0, h, u), "ode": h * ca.substitute(ode, t, t0 + tau * h)}
            self._modes[key] = ca.integrator("step", "cvodes", dae, 0.0, 1.0, self._opts())
        return self._modes[key]

    def run(self, energy: bool = False) -> "HybridTrajectory":
        """Integrate over the output grid, switching modes exactly where the guards say."""
        path = self.start()
        self.advance(path, self.grid(), energy)
        return self.trajectory(path, energy)

    def start(self) -> "Path":
        """The path at t = 0: the initial state, in its mode."""
        q = np.array(self.p.initial_state(), dtype=float)
        return Path(0.0, q, self.initial_mode(q), [0.0], [q.copy()], [np.zeros(len(POWER))], [], [])

    def trajectory(self, path: "Path", energy: bool = False) -> "HybridTrajectory":
        """The trajectory of the samples of ``path``."""
        return HybridTrajectory(self, np.array(path.ts), np.array(path.Qs), self.u_on(np.array(path.ts)),
                                path.modes + [path.modes[-1]], path.events,
                                np.array(path.Ws) if energy else None)

    def advance(self, path: "Path", tg0: np.ndarray, energy: bool = False) -> None:
        """Carry ``path`` over the samples ``tg0`` (from its time on), switching modes where the guards say."""
        forced = sorted(tj for tj in self.drive.discontinuities() if tg0[0] < tj < tg0[-1])
        t, q, mode = path.t, path.q, path.mode
        ts, Qs, Ws, modes, events = path.ts, path.Qs, path.Ws, path.modes, path.events
        while t < tg0[-1]:
            if len(events) > MAX_EVENTS:
                raise IntegrationFailed(f"more than {MAX_EVENTS} mode switches before t = {t:.4g} s (the log or "
                                        "the rope chatters); check the problem's parameters")
            stop = next((tj for tj in forced if tj > t + 1e-12), tg0[-1])
            ahead = tg0[(tg0 > t + 1e-12) & (tg0 < stop - 1e-12)]
            if ahead.size > CHUNK:  # a mode is checked every CHUNK samples: it may not hold for long
                ahead, stop = ahead[:CHUNK - 1], float(ahead[CHUNK - 1])
            tg = np.concatenate([[t], ahead, [stop]])
            U = self.u_on(tg)
            Q, W = self._integrate_mode(mode, tg, U, q, energy, Ws[-1])
            k = self._first_switch(mode, tg, Q, U)
            if k is None:  # no switch before ``stop``
                ts += list(tg[1:])
                Qs += list(Q[1:])
                Ws += list(W[1:])
                modes += [mode] * (tg.size - 1)
                t, q = float(tg[-1]), Q[-1].copy()
                continue
            h, target = self._locate(mode, tg[k - 1], tg[k], Q[k - 1], U[:, k - 1])
            te = tg[k - 1] + h
            h = te - tg[k - 1]  # the step to the switch time as it is reported
            if k > 1:  # again up to the switch: CVODES's steps past it would leak the next mode into the samples
                tg_e = np.concatenate([tg[:k], [te]])
                Q[:k], W[:k] = (a[:k] for a in self._integrate_mode(mode, tg_e, U[:, :k + 1], q, energy, Ws[-1]))
            qe = self._at(mode, tg[k - 1], h, Q[k - 1], U[:, k - 1])
            we = (W[k - 1] + self._work_over(mode, tg[k - 1], h, Q[k - 1], U[:, k - 1]) if energy
                  else np.zeros(len(POWER)))
            new = target
            if target[1] == "stop":  # the log stops: it sticks if its static resistance holds it
                qe[5] = 0.0
                new = (target[0], self._log_after_rest(qe, target[0]))
            ts += list(tg[1:k]) + [te]
            Qs += list(Q[1:k]) + [qe]
            Ws += list(W[1:k]) + [we]
            modes += [mode] * k
            events.append((te, mode, new))
            mode, t, q = new, te, qe.copy()
        path.t, path.q, path.mode = t, q, mode

    def _integrate_mode(self, mode, tg, U, q0, energy, w0):
        F = self._integrator(mode, tg, energy)
        Uc = np.zeros((self.drive.n_u, tg.size))
        Uc[:, 1:] = U[:, :-1]
        interrupts.check()
        began = time.monotonic()
        try:
            out = F(x0=q0, u=Uc)
        except RuntimeError:
            interrupts.since(began)  # CasADi took the user's interrupt for an integrator error
            raise IntegrationFailed(f"CVODES gave up in mode {mode} after t = {tg[0]:.4g} s; check the problem's "
                                    "parameters and simulation tolerances") from None
        Q = np.array(out["xf"]).T
        if mode[1] == "stuck":  # held exactly (CVODES's Newton corrections leave 1e-25 noise in them)
            Q[:, 2], Q[:, 5] = q0[2], 0.0
        W = (np.array(out["qf"]).T + w0) if energy else np.zeros((tg.size, len(POWER)))
        if not np.all(np.isfinite(Q)):
            raise IntegrationFailed(f"the states diverged in mode {mode} after t = {tg[0]:.4g} s")
        return Q, W

    def _guard_values(self, mode, t, Q, U):
        gf = self._mode(mode)[2]
        if gf is None:
            return np.zeros((0, np.size(t)))
        return np.array(gf.map(np.size(t))(np.atleast_1d(t)[None, :], Q.T, U))

    def _first_switch(self, mode, tg, Q, U):
        """The first sample index at which a guard is positive, or None."""
        G = self._guard_values(mode, tg, Q, U)
        if G.shape[0] == 0:
            return None
        cols = np.flatnonzero((G[:, 1:] > 0).any(axis=0))
        return int(cols[0]) + 1 if cols.size else None

    def _locate(self, mode, ta, tb, qa, ua):
        """The earliest root of the guards in (ta, tb]: (its step h from ta, the target mode)."""
        targets = self._mode(mode)[3]

        def g_all(h):
            return self._guard_values(mode, np.array([ta + h]), self._at(mode, ta, h, qa, ua)[:, None].T,
                                      ua[:, None]).ravel()

        lo, hi = 0.0, tb - ta
        # the guard that switches first: regula falsi on the maximum of all guards (positive = switched)
        f_lo, f_hi = float(np.max(g_all(lo))), float(np.max(g_all(hi)))
        if f_lo > 0:  # already switched at the sample (a guard exactly at zero there)
            hi = lo
        side = 0
        while hi - lo > ROOT_TOL * max(1.0, ta):
            m = hi - f_hi * (hi - lo) / (f_hi - f_lo) if f_hi != f_lo else 0.5 * (lo + hi)
            if not lo < m < hi:
                m = 0.5 * (lo + hi)
            fm = float(np.max(g_all(m)))
            if fm > 0:
                hi, f_hi = m, fm
                if side == 1:
                    f_lo *= 0.5
                side = 1
            else:
                lo, f_lo = m, fm
                if side == -1:
                    f_hi *= 0.5
                side = -1
        return hi, targets[int(np.argmax(g_all(hi)))]

    def refiner(self, mode, n: int):
        """``n`` parallel integrators in ``mode`` over one interval each, in scaled time, p = [t0, h, u]: the
        state at ``settings.refine`` + 1 evenly spaced times of each."""
        key = ("refine", mode, n)
        if key not in self._modes:
            one = self._modes.get(("refine", mode, 1))
            if one is None:
                t, q, u, _ = self._sym
                tau, t0, h = ca.SX.sym("tau"), ca.SX.sym("t0"), ca.SX.sym("h")
                dae = {"x": q, "t": tau, "p": ca.vertcat(t0, h, u),
                       "ode": h * ca.substitute(self._mode(mode)[0], t, t0 + tau * h)}
                grid = np.linspace(0.0, 1.0, self.settings.refine + 1)
                one = self._modes[("refine", mode, 1)] = ca.integrator("refine", "cvodes", dae, 0.0, grid,
                                                                       self._opts())
            self._modes[key] = one if n == 1 else one.map(n)
        return self._modes[key]

    def _at(self, mode, ta, h, qa, ua):
        """The state at ta + h from qa at ta, in ``mode``."""
        q = np.array(self._stepper(mode)(x0=qa, p=np.concatenate([[ta, h], ua]))["xf"]).ravel()
        if mode[1] == "stuck":
            q[2], q[5] = qa[2], 0.0
        return q

    def _work_over(self, mode, ta, h, qa, ua):
        key = ("work", mode)
        if key not in self._modes:
            t, q, u, _ = self._sym
            ode, pw = self._mode(mode)[:2]
            tau, t0, hh = ca.SX.sym("tau"), ca.SX.sym("t0"), ca.SX.sym("h")
            sub = lambda e: hh * ca.substitute(e, t, t0 + tau * hh)  # noqa: E731
            dae = {"x": q, "t": tau, "p": ca.vertcat(t0, hh, u), "ode": sub(ode), "quad": sub(pw)}
            self._modes[key] = ca.integrator("work", "cvodes", dae, 0.0, 1.0, self._opts())
        return np.array(self._modes[key](x0=qa, p=np.concatenate([[ta, h], ua]))["qf"]).ravel()

    def outputs_in(self, t, Q, U, modes) -> dict:
        """Named outputs with the tension and boom load of each sample's mode."""
        M = self.drive.torque(self.p, t, Q.T, U, NUMPY) * np.ones_like(t)
        y = {k: np.asarray(v, dtype=float) * np.ones_like(t) for k, v in model.outputs(self.p, Q.T, M).items()}
        slack = np.array([m[0] == "slack" for m in modes])
        y["rope_tension_N"] = np.where(slack, 0.0, y["rope_tension_N"])
        return y


class HybridTrajectory(Trajectory):
    """A trajectory with its modes and switching events; refined between samples in each interval's mode."""

    def __init__(self, sim: HybridSimulator, t, Q, U, modes, events, work=None):
        self.modes, self.events = list(modes), list(events)
        super().__init__(sim, t, Q, U, work)
        self.y = sim.outputs_in(t, Q, U, self.modes)

    def energy_balance(self) -> dict[str, float]:
        """Energy terms [J] at the end of the window; a unilateral rope stores c*max(delta, 0)^2/2."""
        if self.work is None:
            raise ValueError("simulate with energy=True to get the energy balance")
        p = self.p

        def stored(q, mode):
            delta = model.stretch(p, q)[0]
            rope = 0.5 * p.c * (delta if p.rope_model == "linear" else max(delta, 0.0)) ** 2
            return {"chain_kinetic_J": 0.5 * p.J * q[3] ** 2 + 0.5 * p.m * q[5] ** 2,
                    "chain_potential_J": rope + p.m * p.g * math.sin(p.lam) * q[2],
                    "boom_kinetic_J": 0.5 * p.m_n * q[4] ** 2, "boom_potential_J": 0.5 * p.c_n * q[1] ** 2}
        e_end, e_0 = stored(self.Q[-1], self.modes[-1]), stored(self.Q[0], self.modes[0])
        out = dict(zip(POWER, (float(v) for v in self.work[-1])))
        out.update({"delta_" + k: e_end[k] - e_0[k] for k in e_end})
        return out

    def _refine(self, intervals) -> None:
        """Re-integrate grid intervals [t_k, t_{k+1}] on a fine grid in their modes, one batched call a mode."""
        ks = sorted(k for k in set(int(k) for k in intervals) - self._fine.keys() if 0 <= k < self.t.size - 1)
        n = self.sim.settings.refine + 1
        tau = np.linspace(0.0, 1.0, n)
        for mode in sorted({self.modes[k] for k in ks}):
            group = [k for k in ks if self.modes[k] == mode]
            h = self.t[[k + 1 for k in group]] - self.t[group]
            P = np.vstack([self.t[group], h, self.U[:, group]])
            Xf = self.sim.refiner(mode, len(group))(x0=self.Q[group].T, p=P)["xf"].full()  # 6 x (n * len(group))
            for j, k in enumerate(group):
                Qf = Xf[:, j * n:(j + 1) * n].T
                if mode[1] == "stuck":  # as ``_at``: the log held where it is
                    Qf[:, 2], Qf[:, 5] = self.Q[k, 2], 0.0
                tf = self.t[k] + h[j] * tau
                self._fine[k] = (tf, self.sim.outputs_in(tf, Qf, np.tile(self.U[:, k:k + 1], (1, n)), [mode] * n))

    def peaks(self, names, sign: int = 1, candidates: int = 3, within: float = 0.02) -> dict:
        out = super().peaks(names, sign, candidates, within)
        if sign < 0 and "rope_tension_N" in out and self.p.rope_model == "unilateral":
            # a unilateral rope's tension is never negative; a parabola through the samples at the
            # switch to slack can dip below zero by round-off (1e-8 N), which is not a tension
            t, v = out["rope_tension_N"]
            out["rope_tension_N"] = (t, max(v, 0.0))
            self._peaks[("rope_tension_N", sign)] = out["rope_tension_N"]
        return out

    def switching(self) -> dict:
        """The summary's ``"switching"`` block: taut, slack intervals, breakaway, stops, the snap peak."""
        taut = [te for te, a, b in self.events if a[0] == "slack" and b[0] == "taut"]
        slack_from = [te for te, a, b in self.events if a[0] == "taut" and b[0] == "slack"]
        first_taut = 0.0 if self.modes[0][0] == "taut" else (taut[0] if taut else None)
        intervals = []
        for t0 in slack_from:
            t1 = next((t for t in taut if t > t0), None)
            intervals.append([t0, t1])
        breakaway = next((te for te, a, b in self.events if a[1] == "stuck" and b[1] != "stuck"), None)
        if breakaway is None and self.modes[0][1] != "stuck":
            breakaway = 0.0
        stops = [te for te, a, b in self.events if a[1] != "stuck" and b[1] == "stuck"]
        snap = None
        if first_taut is not None and first_taut > 0:
            i0 = int(np.searchsorted(self.t, first_taut))
            nxt = next((t for t in slack_from if t > first_taut), self.t[-1])
            i1 = int(np.searchsorted(self.t, nxt))
            seg = self.y["rope_tension_N"][i0:i1 + 1]
            if seg.size:
                j = i0 + int(np.argmax(seg))
                snap = {"time_s": float(self.t[j]), "rope_tension_N": float(self.y["rope_tension_N"][j]),
                        "overload": float(self.y["rope_tension_N"][j] / self.steady["rope_tension_N"])}
        return {"first_taut_s": first_taut, "slack_intervals_s": intervals, "breakaway_s": breakaway,
                "log_stops_s": stops, "snap_after_take_up": snap, "switches": len(self.events),
                "min_log_speed_m_s": float(np.min(self.y["log_speed_m_s"])),
                "min_rope_tension_N": float(np.min(self.y["rope_tension_N"]))}

    def summary(self) -> dict:
        out = super().summary()
        out["switching"] = self.switching()
        return out
