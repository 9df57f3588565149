"""The ``nmpc`` feedback law: a receding-horizon start on the model, with an EKF of the log's state and mass.

Once a cycle:

- The EKF (the model's six states and the log mass m) takes the measurement: the load cell's rope tension and
  the drum encoder's speed, with the sensors' noise and quantisation as its measurement noise. The log's
  resistance F_res follows from the holding tension read at the first cycle, S_hold/cos(alpha), so the mass
  is the one unknown of the log. The estimate is carried forward over the measurement's delay under the
  commands sent since.
- The NMPC solves, by direct multiple shooting, ``HORIZON`` intervals of ``INTERVAL`` seconds (RK4 steps no
  longer than 1/omega of the fastest mode), warm-started from the previous cycle's solution, with fatrop:
  the torque M as a state, its rate (at most the rate limit) as the control, M at most the motor
  characteristic, rope tension and boom force at most ``MARGIN`` times the cap phi times S_hold (soft, with
  a large penalty), the cost the log speed's error to its steady value, and a terminal cost to the steady
  state. The command is the applied torque plus the first interval's rate times the cycle.
- Once the drum reads 98 % of its steady speed, the command rises on at the rate limit and the characteristic
  takes over (as ``tension-limit`` hands over).

The steady speed comes from S_hold and the motor characteristic: the drum speed at which it gives r*S_hold.
The controller's state x_c is a flat vector: the EKF's mean and covariance, the warm start, the command, S_hold,
the steady speeds and two flags. Its step is Python around CasADi Functions (the EKF's) and the fatrop solver:
fatrop cannot be generated as C, so the NMPC exports no C (``tune`` says so).
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..modes import fastest_mode
from ..model import ode, outputs, state_scales
from ..parameters import DERIVED, VECTOR, Parameters, SymbolicParameters
from .tension_limit import HANDOVER, characteristic_peak

HORIZON, INTERVAL = 20, 0.025   # intervals of the prediction, and their length [s]
MARGIN = 0.98                   # the caps the NMPC keeps, as a share of phi: room for the EKF's error
MAX_ITER, FIRST_ITER = 10, 200  # fatrop's iterations a cycle (warm), and at the first cycle
#: the exported step (``function``): sqpmethod with qrqp, which CasADi generates as C: SQP_ITER iterations a
#: cycle (10 failed: the QP's line search wandered), SQP_FIRST such solves chained at the first cycle
SQP_ITER, SQP_FIRST = 3, 15
CAP_PENALTY = (1e3, 1e4)        # linear and quadratic weights of a cap's slack
MASS_PRIOR, MASS_WALK = 0.5, 0.02  # the mass's prior standard deviation and random walk per sqrt(s), over its nominal


def _params(p: Parameters, m, S_hold) -> SymbolicParameters:
    """``p`` with the log mass ``m`` and the resistance S_hold/cos(alpha) as CasADi expressions."""
    names, vec = VECTOR + DERIVED, p.vector()
    P = [ca.SX(float(v)) for v in vec]
    P[names.index("m")] = m
    P[names.index("F_res")] = S_hold / p.cos_alpha
    return SymbolicParameters(ca.vertcat(*P))


def _rk4(f, x, h, n):
    for _ in range(n):
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


@dataclass(frozen=True)
class Nmpc:
    """The NMPC's constants: the nominal system ``p`` (its log mass the EKF's prior), cycle [s], rate limit
    [N*m/s], the cap phi, command limits [N*m], the sensors' indices in y and their noise (sd, quantum)."""

    p: Parameters
    cycle: float
    delay: int
    rate: float
    phi: float
    u_min: float
    u_max: float
    i_tension: int
    i_speed: int
    n_y: int
    noise: tuple   # ((sd, quantum) of the tension, (sd, quantum) of the drum speed)

    name = "nmpc"

    @classmethod
    def of(cls, problem, settings) -> "Nmpc":
        p, st = problem.params, problem.start
        order = settings.order
        it, iw = order.index("rope_tension_N"), order.index("drum_speed_rad_s")
        sens = settings.sensors
        return cls(p=p, cycle=settings.cycle, delay=settings.delay, rate=st.torque_rate_max,
                   phi=settings.cap(p.steady["log_speed_m_s"]), u_min=st.torque_min,
                   u_max=characteristic_peak(p), i_tension=it, i_speed=iw, n_y=len(order),
                   noise=((sens[it].noise_std, sens[it].quantum), (sens[iw].noise_std, sens[iw].quantum)))

    @property
    def w_hand(self) -> float:
        """The hand-over drum speed of the nominal log [rad/s] (each log's own follows from its S_hold)."""
        return HANDOVER * self.p.steady["drum_speed_rad_s"]

    @property
    def gains(self) -> dict:
        return {"horizon_intervals": HORIZON, "interval_s": INTERVAL, "cap_margin": MARGIN}

    # --- the pieces, built once per law and process (every scenario's loop shares them) --------------------
    @functools.lru_cache(maxsize=4)
    def _ekf(self):
        p = self.p
        z, M, Sh = ca.SX.sym("z", 7), ca.SX.sym("M"), ca.SX.sym("S_hold")
        ps = _params(p, z[6], Sh)
        n = max(1, math.ceil(2 * self.cycle * fastest_mode(p, False)))
        zn = _rk4(lambda x: ca.vertcat(ode(ps, x[:6], M), 0), z, self.cycle / n, n)
        h = ca.vertcat(outputs(ps, z[:6], M)["rope_tension_N"], z[3])
        return (ca.Function("ekf_predict", [z, M, Sh], [zn, ca.jacobian(zn, z)]),
                ca.Function("ekf_output", [z, M, Sh], [h, ca.jacobian(h, z)]))

    @functools.lru_cache(maxsize=4)
    def _ocp(self, plugin: str = "fatrop"):
        """(first solver, warm solver, lbw, ubw, lbg, ubg, state scales): the NLP in stage order, as fatrop's
        structure detection wants it; ``plugin="ipopt"``: the same NLP by Ipopt (the benchmark's peer)."""
        p, H = self.p, HORIZON
        D = np.array(state_scales(p, 1.0), float)
        ss = p.steady
        x, u, th = ca.SX.sym("x", 7), ca.SX.sym("u"), ca.SX.sym("th", 2)
        ps = _params(p, th[0], th[1])
        sub = max(1, math.ceil(INTERVAL * fastest_mode(p, False)))
        F = ca.Function("F", [x, u, th], [_rk4(lambda v: ca.vertcat(ode(ps, v[:6], v[6]), u), x, INTERVAL / sub, sub)])
        P = ca.SX.sym("P", 10)  # x0 (7), m, S_hold, v_ss
        x0, thp, vss, Sh = P[:7], P[7:9], P[9], P[8]
        cap = MARGIN * self.phi

        def caps(xk, s):
            S = outputs(ps, xk[:6], xk[6])["rope_tension_N"]
            return [(S - cap * Sh) / Sh - s, (p.c_n * xk[1] - cap * Sh * p.cos_theta) / Sh - s,
                    (xk[6] - p.motor_drum_torque(xk[3])) / ss["drive_torque_Nm"]]
        X = [ca.SX.sym(f"X{k}", 7) for k in range(H + 1)]
        U = [ca.SX.sym(f"U{k}", 2) for k in range(H)]  # the torque rate (over the rate limit), a cap's slack
        w, lbw, ubw, g, lbg, ubg, eq, J = [], [], [], [], [], [], [], 0
        for k in range(H + 1):
            w.append(X[k])
            lbw += [-np.inf] * 6 + [self.u_min / D[6] if k > 0 else -np.inf]
            ubw += [np.inf] * 7
            if k < H:
                w.append(U[k])
                lbw += [-1.0, 0.0]
                ubw += [1.0, np.inf]
        a, b = CAP_PENALTY
        for k in range(H):
            g.append(X[k + 1] - F(D * X[k], U[k][0] * self.rate, thp) / D)
            lbg += [0] * 7
            ubg += [0] * 7
            eq += [True] * 7
            if k == 0:
                g.append(X[0] - x0 / D)
                lbg += [0] * 7
                ubg += [0] * 7
                eq += [True] * 7
            else:
                g += caps(D * X[k], U[k][1])
                lbg += [-np.inf] * 3
                ubg += [0] * 3
                eq += [False] * 3
            J += ((D[5] * X[k + 1][5] - vss) / ss["log_speed_m_s"]) ** 2 + 1e-2 * U[k][0] ** 2 + a * U[k][1] \
                + b * U[k][1] ** 2
        xe = D * X[H]
        J += 10 * ((xe[5] - vss) / ss["log_speed_m_s"]) ** 2 + 10 * (xe[4] / D[4]) ** 2 \
            + 10 * ((xe[6] - p.r * Sh) / ss["drive_torque_Nm"]) ** 2
        nlp = {"x": ca.vertcat(*w), "p": P, "f": J, "g": ca.vertcat(*g)}

        def solver(iters):
            if plugin == "sqpmethod":
                quiet = {"print_iter": False, "print_header": False, "print_info": False, "error_on_fail": False}
                return ca.nlpsol("nmpc", "sqpmethod", nlp, {"qpsol": "qrqp", "max_iter": SQP_ITER,
                                                            "print_header": False, "print_iteration": False,
                                                            "print_time": False, "print_status": False,
                                                            "error_on_fail": False, "qpsol_options": quiet,
                                                            "convexify_strategy": "regularize"})
            if plugin == "ipopt":
                return ca.nlpsol("nmpc", "ipopt", nlp, {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
                                                        "ipopt.max_iter": iters, "ipopt.tol": 1e-6,
                                                        "ipopt.warm_start_init_point": "yes"})
            return ca.nlpsol("nmpc", "fatrop", nlp, {"structure_detection": "auto", "equality": eq, "expand": True,
                                                     "print_time": False,
                                                     "fatrop": {"print_level": 0, "max_iter": iters, "tol": 1e-6}})
        return solver(FIRST_ITER), solver(MAX_ITER), np.array(lbw), np.array(ubw), np.array(lbg, float), \
            np.array(ubg, float), D

    @property
    def sizes(self) -> tuple:
        """(decision variables, constraints) of the NMPC's NLP."""
        H = HORIZON
        return 7 * (H + 1) + 2 * H, 7 * (H + 1) + 3 * (H - 1)

    @property
    def x0(self) -> np.ndarray:
        """The controller's state before the start: zeros, its last entry (started) 0; the first cycle reads
        S_hold and sets the rest up."""
        nw, ng = self.sizes
        return np.zeros(7 + 49 + 2 * nw + ng + 4 + self.delay + 1 + 1)

    def step(self, plugin: str = "fatrop"):
        """``step(x_c, y) -> (u, x_c_next)``; its ``solve_times`` lists each cycle's NMPC solve [s];
        ``plugin``: see ``_ocp``."""
        p = self.p
        predict, output = self._ekf()
        first, warm, lbw, ubw, lbg, ubg, D = self._ocp(plugin)
        nw, ng = lbw.size, lbg.size
        assert (nw, ng) == self.sizes
        (sd_S, q_S), (sd_w, q_w) = self.noise
        Rm = np.diag([max(sd_S, 1e-3) ** 2 + q_S ** 2 / 12, max(sd_w, 1e-6) ** 2 + q_w ** 2 / 12])
        Qz = np.diag([1e-12, 1e-14, 1e-12, 1e-6, 1e-8, 1e-8, (MASS_WALK * p.m) ** 2 * self.cycle])
        omega = np.linspace(0.0, p.omega_0 / p.i_w, 20001)
        char = p.motor_drum_torque(omega)
        times = []

        def unpack(x_c):
            k = 0
            out = {}
            for name, n in (("z", 7), ("P", 49), ("w", nw), ("lam_g", ng), ("lam_x", nw), ("scalars", 4),
                            ("sent", self.delay + 1)):
                out[name] = x_c[k:k + n]
                k += n
            return out

        def step(x_c, y):
            y = np.asarray(y, float).ravel()
            S, w = y[self.i_tension], y[self.i_speed]
            x_c = np.asarray(x_c, float).ravel()
            if x_c[-1] < 0.5:  # the first cycle: the holding tension, the steady speeds, the EKF's prior
                S_hold = S
                w_ss = float(omega[np.argmin(np.abs(char - p.r * S_hold))])
                z = np.array([S_hold / (p.c * p.r), S_hold * p.cos_theta / p.c_n, 0, 0, 0, 0, p.m])
                P = np.diag([1e-10, 1e-12, 1e-10, 1e-8, 1e-8, 1e-8, (MASS_PRIOR * p.m) ** 2])
                cmd = p.r * S_hold
                xw = np.concatenate([z[:6], [cmd]]) / D
                wk = np.concatenate([np.concatenate([xw, [0.0, 0.0]]) for _ in range(HORIZON)] + [xw])
                lam_g, lam_x, handed, fresh = np.zeros(ng), np.zeros(nw), 0.0, True
                sent = np.full(self.delay + 1, cmd)
            else:
                s = unpack(x_c)
                z, P, wk, lam_g, lam_x = s["z"], s["P"].reshape(7, 7), s["w"], s["lam_g"], s["lam_x"]
                (cmd, S_hold, w_ss, handed), sent = s["scalars"], s["sent"]
                if handed:  # the characteristic has taken over: the command rises on, the estimate rests
                    u = float(min(cmd + self.rate * self.cycle, self.u_max))
                    x_next = x_c.copy()
                    x_next[7 + 49 + 2 * nw + ng] = u
                    return u, x_next
                fresh = False
                # from the last measurement's time to this one's: the command sent delay + 1 cycles ago
                zp, A = predict(z, min(sent[0], float(p.motor_drum_torque(z[3]))), S_hold)
                z, A = np.array(zp).ravel(), np.array(A)
                P = A @ P @ A.T + Qz
            M = min(cmd, float(p.motor_drum_torque(z[3])))
            h, Hm = output(z, M, S_hold)
            h, Hm = np.array(h).ravel(), np.array(Hm)
            K = P @ Hm.T @ np.linalg.inv(Hm @ P @ Hm.T + Rm)
            z = z + K @ (np.array([S, w]) - h)
            P = (np.eye(7) - K @ Hm) @ P
            z[6] = max(z[6], 0.2 * p.m)
            zn = z.copy()
            for c in sent[1:]:  # the estimate carried over the measurement's delay, under the commands sent since
                zn = np.array(predict(zn, min(c, float(p.motor_drum_torque(zn[3]))), S_hold)[0]).ravel()
            if w >= HANDOVER * w_ss:
                handed = 1.0
            applied = min(cmd, float(p.motor_drum_torque(zn[3])))
            if handed:
                u = cmd + self.rate * self.cycle
            else:
                solver = first if fresh else warm
                t0 = time.perf_counter()
                sol = solver(x0=wk, p=np.concatenate([zn[:6], [applied, zn[6], S_hold,
                                                               w_ss * p.r * p.cos_alpha]]),
                             lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg, lam_g0=lam_g, lam_x0=lam_x)
                times.append(time.perf_counter() - t0)
                wk, lam_g, lam_x = (np.array(sol[k]).ravel() for k in ("x", "lam_g", "lam_x"))
                u = applied + wk[7] * self.rate * self.cycle
            du = self.rate * self.cycle
            u = float(min(max(u, cmd - du, self.u_min), cmd + du, self.u_max))
            x_next = np.concatenate([z, P.ravel(), wk, lam_g, lam_x, [u, S_hold, w_ss, handed], sent[1:], [u], [1.0]])
            return u, x_next
        step.solve_times = times
        return step

    def function(self) -> ca.Function:
        """The step as one CasADi Function ``step(x_c, y) -> (u, x_c_next)``, its NLP solved by sqpmethod with
        qrqp (``SQP_ITER`` iterations a cycle, ``SQP_FIRST`` solves at the first): what ``controller.casadi`` and
        the generated C hold. The same EKF, caps, hand-over and rate limit as ``step``; only the solver differs."""
        p, d = self.p, self.delay
        predict, output = self._ekf()
        _, warm, lbw, ubw, lbg, ubg, D = self._ocp("sqpmethod")
        nw, ng = self.sizes
        x_c, y = ca.MX.sym("x_c", self.x0.size), ca.MX.sym("y", self.n_y)
        parts, k = [], 0
        for n in (7, 49, nw, ng, nw, 4, d + 1, 1):
            parts.append(x_c[k:k + n])
            k += n
        z, Pf, wk, lam_g, lam_x, sc, sent, started = parts
        first = started < 0.5
        S, w = y[self.i_tension], y[self.i_speed]
        S_hold = ca.if_else(first, S, sc[1], True)
        # the steady drum speed: the characteristic char0 + w*(char1 + w*char2) = r*S_hold
        root = (-p.char1 - ca.sqrt(p.char1 ** 2 - 4 * p.char2 * (p.char0 - p.r * S_hold))) / (2 * p.char2)
        w_ss = ca.if_else(first, root, sc[2], True)
        z0 = ca.vertcat(S_hold / (p.c * p.r), S_hold * p.cos_theta / p.c_n, 0, 0, 0, 0, p.m)
        hold = p.r * S_hold
        cmd = ca.if_else(first, hold, sc[0], True)
        sent = ca.if_else(first, ca.repmat(hold, d + 1, 1), sent, True)
        Qz = ca.diag(ca.DM([1e-12, 1e-14, 1e-12, 1e-6, 1e-8, 1e-8, (MASS_WALK * p.m) ** 2 * self.cycle]))
        P0 = ca.diag(ca.DM([1e-10, 1e-12, 1e-10, 1e-8, 1e-8, 1e-8, (MASS_PRIOR * p.m) ** 2]))
        zp, A = predict(z, ca.fmin(sent[0], p.motor_drum_torque(z[3])), S_hold)
        P = ca.reshape(Pf, 7, 7)
        z = ca.if_else(first, z0, zp, True)
        P = ca.if_else(first, P0, A @ P @ A.T + Qz, True)
        (sd_S, q_S), (sd_w, q_w) = self.noise
        Rm = ca.diag(ca.DM([max(sd_S, 1e-3) ** 2 + q_S ** 2 / 12, max(sd_w, 1e-6) ** 2 + q_w ** 2 / 12]))
        h, Hm = output(z, ca.fmin(cmd, p.motor_drum_torque(z[3])), S_hold)
        K = P @ Hm.T @ ca.inv(Hm @ P @ Hm.T + Rm)
        z = z + K @ (ca.vertcat(S, w) - h)
        P = (ca.DM.eye(7) - K @ Hm) @ P
        z = ca.vertcat(z[:6], ca.fmax(z[6], 0.2 * p.m))
        zn = z
        for j in range(1, d + 1):
            zn = predict(zn, ca.fmin(sent[j], p.motor_drum_torque(zn[3])), S_hold)[0]
        handed = ca.fmax(sc[3], w >= HANDOVER * w_ss)
        applied = ca.fmin(cmd, p.motor_drum_torque(zn[3]))
        xw = ca.vertcat(z0[:6], hold) / D
        wk = ca.if_else(first, ca.vertcat(*([ca.vertcat(xw, 0, 0)] * HORIZON + [xw])), wk, True)
        lam_g = ca.if_else(first, ca.DM.zeros(ng), lam_g, True)
        lam_x = ca.if_else(first, ca.DM.zeros(nw), lam_x, True)
        wv, lg, lx, pv = ca.MX.sym("w", nw), ca.MX.sym("lam_g", ng), ca.MX.sym("lam_x", nw), ca.MX.sym("p", 10)
        r = warm(x0=wv, p=pv, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg, lam_g0=lg, lam_x0=lx)
        once = ca.Function("nmpc_once", [wv, lg, lx, pv], [r["x"], r["lam_g"], r["lam_x"]])
        chain = (wv, lg, lx)
        for _ in range(SQP_FIRST):
            chain = once(*chain, pv)
        many = ca.Function("nmpc_first", [wv, lg, lx, pv], list(chain))
        pvv = ca.vertcat(zn[:6], applied, zn[6], S_hold, w_ss * p.r * p.cos_alpha)
        r1, r2 = once(wk, lam_g, lam_x, pvv), many(wk, lam_g, lam_x, pvv)
        wk, lam_g, lam_x = (ca.if_else(first, b, a, True) for a, b in zip(r1, r2))
        du = self.rate * self.cycle
        u = ca.if_else(handed > 0.5, cmd + du, applied + wk[7] * du)
        u = ca.fmin(ca.fmax(ca.fmax(u, cmd - du), self.u_min), ca.fmin(cmd + du, self.u_max))
        x_mpc = ca.vertcat(z, ca.vec(P), wk, lam_g, lam_x, u, S_hold, w_ss, handed, sent[1:], u, 1.0)
        i_cmd = 7 + 49 + 2 * nw + ng
        was = x_c[i_cmd + 3] > 0.5  # handed over at the last cycle: the command rises on, the rest stands
        u_hand = ca.fmin(x_c[i_cmd] + du, self.u_max)
        x_hand = ca.vertcat(x_c[:i_cmd], u_hand, x_c[i_cmd + 1:])
        return ca.Function("step", [x_c, y], [ca.if_else(was, u_hand, u, True), ca.if_else(was, x_hand, x_mpc, True)],
                           ["x_c", "y"], ["u", "x_c_next"])
