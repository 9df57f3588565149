"""The paper's (tight) model simulated with CasADi's CVODES integrator, and its trajectory.

The integrator runs over the whole output grid in one call, restarted only
where the drive law's torque may jump (``DriveLaw.discontinuities``). The
law's parameters ``u`` are piecewise constant between grid points and every
breakpoint of the law is a grid point, so no kink of the torque falls inside
an output interval. Peaks are refined between grid points by re-integrating
the intervals around them (``Trajectory.sample_interval``), because a peak can
hide between two samples.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .. import interrupts, model
from ..drives import DriveLaw
from ..drives.base import NUMPY
from ..model import REPORTED
from ..parameters import DERIVED, VECTOR, Parameters, SymbolicParameters

SETTLE_BAND = 0.02  # +-2 % band around the exact steady value


@dataclass(frozen=True)
class SimulationSettings:
    """Integration window [s], output period [s] and CVODES tolerances."""

    t_end: float = 12.0
    dt_out: float = 1e-3
    rtol: float = 1e-9
    atol: float = 1e-10
    refine: int = 200  # samples per grid interval when refining peaks


_CACHE: dict = {}
_CACHE_SIZE = 16


def cached(key, build):
    """CasADi integrators are costly to build: keep the last few, keyed by what defines them."""
    if key not in _CACHE:
        if len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = build()
    return _CACHE[key]


def clear_cache() -> None:
    """Forget every built integrator (benchmarks time construction this way)."""
    _CACHE.clear()


class IntegrationFailed(RuntimeError):
    """CVODES could not integrate the start; the message says where and, if it can, why."""


def _symbolic(drive: DriveLaw):
    """(t, q, u, P, ode, power names, power) of a drive law on a parameter vector P, built once per law."""
    def build():
        q, t, u = ca.SX.sym("q", 6), ca.SX.sym("t"), ca.SX.sym("u", drive.n_u)
        P = ca.SX.sym("P", len(VECTOR) + len(DERIVED))
        ps = SymbolicParameters(P)
        M = drive.torque(ps, t, q, u)
        power = model.power_flows(ps, q, M)
        return t, q, u, P, model.ode(ps, q, M), tuple(power), ca.vertcat(*power.values())
    return cached(("symbolic", drive.cache_key(), drive.n_u), build)


class Simulator:
    """CasADi integrators for a drive law, the physical parameters an input: one integrator (per law
    structure, settings and grid) serves every parameter set; integrators are cached."""

    def __init__(self, p: Parameters, drive: DriveLaw, settings: SimulationSettings):
        self.p, self.drive, self.settings = p, drive, settings
        t, q, u, P, self._ode, self.power_names, self._power = _symbolic(drive)
        self._sym = (t, q, u, P)
        self._P = p.vector()
        self._key = (drive.cache_key(), drive.n_u, settings)

    def _opts(self):
        s = self.settings
        return {"reltol": s.rtol, "abstol": s.atol, "max_num_steps": 1000000}

    def outputs(self, t, Q, U) -> dict[str, np.ndarray]:
        """Named outputs on samples ``t`` (n), states ``Q`` (n x 6), law parameters ``U`` (n_u x n)."""
        q, u = Q.T, U
        M = self.drive.torque(self.p, t, q, u, NUMPY) * np.ones_like(t)
        return {k: np.asarray(v, dtype=float) * np.ones_like(t) for k, v in model.outputs(self.p, q, M).items()}

    def grid(self) -> np.ndarray:
        """Uniform output grid with every breakpoint of the drive law added [s]."""
        s = self.settings
        n = int(round(s.t_end / s.dt_out))
        tg = np.linspace(0.0, s.t_end, n + 1)
        bps = [t0 for t0, _ in self.drive.segments() if 0.0 < t0 < s.t_end]
        if bps:
            tg = np.union1d(tg, np.asarray(bps))
            # drop grid points closer than 1e-9 s to a breakpoint
            keep = np.concatenate([[True], np.diff(tg) > 1e-9])
            tg = tg[keep]
        return tg

    def u_on(self, t_left: np.ndarray) -> np.ndarray:
        """Drive-law parameters for intervals starting at ``t_left`` (n_u x len)."""
        segs = self.drive.segments()
        starts = np.array([s for s, _ in segs])
        idx = np.searchsorted(starts, t_left + 1e-12, side="right") - 1
        idx = np.clip(idx, 0, len(segs) - 1)
        table = np.array([u for _, u in segs], dtype=float).reshape(len(segs), self.drive.n_u)
        return table[idx].T

    def run(self, energy: bool = False) -> "Trajectory":
        """Integrate over the output grid; CVODES restarts at each jump of the drive law."""
        tg = self.grid()
        U_left = self.u_on(tg)  # U_left[:, k] acts on [t_k, t_{k+1})
        Q = np.zeros((tg.size, 6))
        W = np.zeros((tg.size, len(self.power_names))) if energy else None
        Q[0] = self.p.initial_state()
        cuts = [0] + [int(np.argmin(np.abs(tg - tj))) for tj in self.drive.discontinuities()
                      if tg[0] < tj < tg[-1]] + [tg.size - 1]
        for a, b in zip(cuts[:-1], cuts[1:]):
            interrupts.check()
            began = time.monotonic()
            try:
                self._integrate(tg[a:b + 1], U_left[:, a:b], Q[a:b + 1], None if W is None else W[a:b + 1])
                if not np.all(np.isfinite(Q[a:b + 1])):
                    raise RuntimeError("non-finite states")
            except RuntimeError:
                interrupts.since(began)  # CasADi took the user's interrupt for an integrator error
                why = self._diagnose(tg[a:b + 1], U_left[:, a:b], Q[a])
                interrupts.since(began)
                raise IntegrationFailed(why) from None
        return Trajectory(self, tg, Q, U_left, W)

    def _diagnose(self, tg, U_left, q0, chunk: int = 50) -> str:
        """Why CVODES gave up: integrate ``chunk`` samples at a time up to the failure, then sample by sample."""
        q = np.array(q0, dtype=float)
        t_ok = tg[0]
        a = 0
        while a < tg.size - 1:
            b = min(a + chunk, tg.size - 1)
            Q = np.zeros((b - a + 1, 6))
            Q[0] = q
            try:
                self._integrate(tg[a:b + 1], U_left[:, a:b], Q, None)
                failed = not np.all(np.isfinite(Q))
            except RuntimeError:
                failed = True
            if failed:
                if chunk == 1:
                    break
                chunk = 1  # close in on the failure
                continue
            q, t_ok, a = Q[-1], tg[b], b
        return (f"CVODES gave up after t = {t_ok:.4g} s with drum speed {q[3]:.4g} rad/s and log speed "
                f"{q[5]:.4g} m/s; check the problem's parameters and simulation tolerances")

    def _integrate(self, tg, U_left, Q, W) -> None:
        """One CVODES run over ``tg`` from ``Q[0]``, writing states (and work) in place."""
        t, q, u, P = self._sym
        energy = W is not None
        dae = {"x": q, "t": t, "u": u, "p": P, "ode": self._ode}
        if energy:
            dae["quad"] = self._power
        F = cached(("sim", self._key, energy, tg.tobytes()),
                    lambda: ca.integrator("sim", "cvodes", dae, float(tg[0]), tg, self._opts()))
        # CasADi applies column k of u on (t_{k-1}, t_k]; column 0 is unused
        U = np.zeros((tg.size, self.drive.n_u))
        U[1:] = U_left.T
        x0 = Q[0].copy()
        q_out = np.zeros((tg.size, 6))
        w_out = np.zeros((tg.size, len(self.power_names))) if energy else None
        buf, call = F.buffer()  # zero-copy: CasADi writes straight into the numpy buffers
        buf.set_arg(0, memoryview(x0))
        buf.set_arg(2, memoryview(self._P))
        buf.set_arg(3, memoryview(U))
        buf.set_res(0, memoryview(q_out))
        if energy:
            buf.set_res(2, memoryview(w_out))
        call()
        Q[:] = q_out
        if energy:
            W[:] = w_out + W[0]

    def refiner(self, n: int):
        """``n`` parallel integrators over one grid interval each, in scaled time, fine output."""
        def build():
            t, q, u, P = self._sym
            tau, t0, h = ca.SX.sym("tau"), ca.SX.sym("t0"), ca.SX.sym("h")
            ode = h * ca.substitute(self._ode, t, t0 + tau * h)
            dae = {"x": q, "t": tau, "p": ca.vertcat(t0, h, u, P), "ode": ode}
            grid = np.linspace(0.0, 1.0, self.settings.refine + 1)
            return ca.integrator("refine", "cvodes", dae, 0.0, grid, self._opts())
        one = cached(("refine", self._key), build)
        return one if n == 1 else cached(("refine", self._key, n), lambda: one.map(n))


def vertex(t, y) -> tuple[float, float]:
    """Maximum of samples ``y(t)``, sharpened by the parabola through the top three."""
    j = int(np.argmax(y))
    if 0 < j < y.size - 1:
        a, b, c = y[j - 1], y[j], y[j + 1]
        den = a - 2 * b + c
        if den < 0:
            x = 0.5 * (a - c) / den  # offset in steps, within [-0.5, 0.5]
            h = t[j + 1] - t[j]
            return float(t[j] + x * h), float(b - 0.25 * (a - c) * x)
    return float(t[j]), float(y[j])


class Trajectory:
    """Time series of one simulated start, with peaks, steady values and overloads.

    ``U[:, k]`` holds the drive law's parameters on [t_k, t_{k+1}).
    """

    def __init__(self, sim: Simulator, t, Q, U, work=None):
        self.sim, self.t, self.Q, self.U = sim, t, Q, U
        self.p = sim.p
        self.y = sim.outputs(t, Q, U)
        self.work = work
        self._peaks: dict[tuple[str, int], tuple[float, float]] = {}
        self._fine: dict[int, tuple[np.ndarray, dict]] = {}

    def __getitem__(self, name: str) -> np.ndarray:
        return self.y[name]

    # --- sampling between grid points --------------------------------------
    def _refine(self, intervals) -> None:
        """Re-integrate grid intervals [t_k, t_{k+1}] on a fine grid, in one batched call."""
        ks = sorted(set(int(k) for k in intervals) - self._fine.keys())
        if not ks:
            return
        F = self.sim.refiner(len(ks))
        n = self.sim.settings.refine + 1
        X0 = self.Q[ks].T
        P = np.vstack([self.t[ks], self.t[[k + 1 for k in ks]] - self.t[ks], self.U[:, ks],
                       np.tile(self.sim._P[:, None], (1, len(ks)))])
        Xf = F(x0=X0, p=P)["xf"].full()  # 6 x (n * len(ks))
        tau = np.linspace(0.0, 1.0, n)
        for j, k in enumerate(ks):
            Qf = Xf[:, j * n:(j + 1) * n].T
            tf = self.t[k] + (self.t[k + 1] - self.t[k]) * tau
            self._fine[k] = (tf, self.sim.outputs(tf, Qf, np.tile(self.U[:, k:k + 1], (1, n))))

    def sample_interval(self, k: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Outputs on a fine grid over [t_k, t_{k+1}] (``settings.refine`` steps), by re-integration."""
        self._refine([k])
        return self._fine[k]

    def _candidates(self, name: str, sign: int, candidates: int, within: float):
        y = sign * self.y[name]
        i = int(np.argmax(y))
        interior = np.flatnonzero((y[1:-1] >= y[:-2]) & (y[1:-1] >= y[2:])) + 1
        interior = interior[y[interior] >= y[i] - within * max(abs(y[i]), 1e-300)]
        return i, interior[np.argsort(-y[interior], kind="stable")][:candidates]

    def peaks(self, names, sign: int = 1, candidates: int = 3, within: float = 0.02) -> dict:
        """{name: (time [s], value)} of the maxima (``sign=-1``: minima) of ``names``.

        Each is refined between grid points around up to ``candidates`` local grid
        maxima lying within ``within`` (relative) of the grid maximum.
        """
        todo = [n for n in names if (n, sign) not in self._peaks]
        found = {n: self._candidates(n, sign, candidates, within) for n in todo}
        self._refine([k for _, order in found.values() for i in order for k in (i - 1, i)])
        for n, (i, order) in found.items():
            y = sign * self.y[n]
            best = (float(self.t[i]), float(y[i]))
            for i in order:
                for k in (i - 1, i):
                    tf, yf = self._fine[k]
                    yk = sign * yf[n]
                    cand = vertex(tf, yk)
                    if cand[1] > best[1]:
                        best = cand
            self._peaks[(n, sign)] = (best[0], sign * best[1])
        return {n: self._peaks[(n, sign)] for n in names}

    def peak(self, name: str, sign: int = 1) -> tuple[float, float]:
        """(time [s], value) of the maximum of ``name`` (``sign=-1``: the minimum), refined."""
        return self.peaks([name], sign)[name]

    def series(self, name: str, t_max: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(t [s], values) of ``name`` for a figure: the output grid up to ``t_max`` with the refined maximum and
        minimum inserted at their times, so that a curve shows the peak the summary states (between grid points
        a short spike such as the abrupt start's torque peak would be missed)."""
        t, y = self.t, self[name]
        keep = t <= (t_max if t_max is not None else t[-1])
        t, y = t[keep], y[keep]
        extra = [pt for pt in (self.peak(name), self.peak(name, sign=-1)) if pt[0] <= t[-1]]
        if not extra:
            return t, y
        te, ye = np.array([e[0] for e in extra]), np.array([e[1] for e in extra])
        order = np.argsort(np.concatenate([t, te]), kind="stable")
        return np.concatenate([t, te])[order], np.concatenate([y, ye])[order]

    def amplitude(self, name: str) -> float:
        """Largest magnitude of ``name``, refined between grid points."""
        return max(abs(self.peak(name)[1]), abs(self.peak(name, sign=-1)[1]))

    # --- design figures ------------------------------------------------------
    @property
    def steady(self) -> dict[str, float]:
        """Exact steady values under the motor characteristic."""
        return self.p.steady

    def overload(self, name: str) -> float | None:
        """Peak over exact steady value, where the steady value is not zero."""
        ss = self.steady[name]
        return self.peak(name)[1] / ss if ss > 0 else None

    def settle_time(self, name: str, band: float = SETTLE_BAND) -> float | None:
        """Time [s] of the last exit from the +-band around the steady value.

        0 if never outside it; None where the steady value is zero or the
        quantity is still outside the band at the end of the window.
        """
        ss = self.steady[name]
        if ss <= 0:
            return None
        outside = np.flatnonzero(np.abs(self.y[name] - ss) > band * ss)
        if outside.size == 0:
            return 0.0
        if outside[-1] == self.t.size - 1:
            return None
        return float(self.t[outside[-1] + 1])

    def summary(self) -> dict:
        """The ``summary.json`` block: peak, steady, overload, settle time."""
        self.peaks(REPORTED)
        return {
            "peak": {n: self.peak(n)[1] for n in REPORTED},
            "peak_time_s": {n: self.peak(n)[0] for n in REPORTED},
            "steady": {n: self.steady[n] for n in REPORTED},
            "overload": {n: self.overload(n) for n in REPORTED if self.steady[n] > 0},
            "settle_time_s": {n: self.settle_time(n) for n in REPORTED if self.steady[n] > 0},
            "final": {n: float(self.y[n][-1]) for n in REPORTED},
            # flags of the model's validity: a log sliding back (the constant F0 would not
            # hold it) and a rope pushing (a real rope goes slack)
            "min_log_speed_after_start_m_s": float(np.min(self.y["log_speed_m_s"][1:])),
            "min_rope_tension_N": self.peak("rope_tension_N", sign=-1)[1],
            # a drum the rope drives backwards: the motor holds its stall torque M(0) there
            "min_drum_speed_rad_s": self.peak("drum_speed_rad_s", sign=-1)[1],
            "drum_backwards_s": self.time_below("drum_speed_rad_s", 0.0),
        }

    def time_below(self, name: str, level: float) -> float:
        """Total time [s] during which ``name`` is below ``level``, crossings located linearly between samples."""
        y, h = self.y[name] - level, np.diff(self.t)
        a, b = y[:-1], y[1:]
        cross = (a < 0) != (b < 0)
        f = np.where(cross, a / np.where(cross, a - b, 1.0), 0.0)  # the zero's place in a crossing interval
        inside = np.where(a < 0, f, 1.0 - f)
        return float(h[(a < 0) & (b < 0)].sum() + (h * inside)[cross].sum())

    def energy_balance(self) -> dict[str, float]:
        """Energy terms [J] at the end of the window (needs ``run(energy=True)``)."""
        if self.work is None:
            raise ValueError("simulate with energy=True to get the energy balance")
        p = self.p
        e_end = {k: float(v) for k, v in model.stored_energy(p, self.Q[-1]).items()}
        e_0 = {k: float(v) for k, v in model.stored_energy(p, self.Q[0]).items()}
        w = dict(zip(self.sim.power_names, self.work[-1]))
        out = dict(w)
        out.update({"delta_" + k: e_end[k] - e_0[k] for k in e_end})
        return out
