"""Weighted least squares of the model's parameters on measured starts, transcribed by multiple shooting.

Each record is cut into shooting intervals of ``block`` samples. Inside an
interval the model runs from a free node state by RK4 steps of at most
``STEP_MAX_S`` between consecutive samples, the input (the measured torque,
or a law's) linear between them; the outputs at every sample enter the
residuals ``(y_model - y_measured)/sigma``, a missing sample with weight 0.
Continuity of the nodes and each record's initial state (the log at rest,
the rope at S_k0) are the constraints. Ipopt solves it with the Gauss-Newton
Hessian J'J of the residuals (``hessian="gauss-newton"``) or the exact one.

The same intervals chained from the initial state (single shooting) give the
residuals' Jacobian in the parameters at the optimum, hence the Gauss-Newton
covariance.

Parameters are scaled by their guesses (``z = value/guess``) and node states
by the size of the guess's simulated states.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .. import interrupts
from ..drives.base import CASADI, DriveLaw
from ..model import ode
from ..parameters import DERIVED, VECTOR, Physics, SymbolicParameters
from .blocks import scatter
from .compiled import compiled_all

STEP_MAX_S = 1e-3      # longest RK4 step between two samples [s]
BLOCK_S = 0.005         # target length of a shooting interval [s]
IPOPT = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.max_iter": 300,
         "ipopt.tol": 1e-8, "ipopt.acceptable_tol": 1e-6, "ipopt.acceptable_iter": 5}


def output(name: str, p, q, M, displacement):
    """Channel ``name`` of the model at state q and drum torque M [N*m]."""
    if name == "drive_torque_Nm":
        return M
    if name == "motor_pressure_Pa":
        return 2 * math.pi * M / (p.i_w * p.eta * displacement)
    if name == "drum_speed_rad_s":
        return q[3]
    if name == "rope_tension_N":
        return p.c * (q[0] * p.r - q[2] / p.cos_alpha) + p.b * (q[3] * p.r - q[5] / p.cos_alpha)
    if name == "boom_force_N":
        return p.c_n * q[1]
    if name == "log_speed_m_s":
        return q[5]
    if name == "log_position_m":
        return q[2]
    raise KeyError(name)


class _Values(Physics):
    """The physical vector's entries as numbers or CasADi expressions, with the derived values of ``Physics``."""

    def __init__(self, values: dict):
        for k, v in values.items():
            setattr(self, k, v)


def holding_tension(values: dict):
    """S_st [N] of the entries ``values`` (``VECTOR`` without S_k0): the tension that holds the log at rest."""
    return _Values(values).S_st


def physical_vector(values: dict):
    """``VECTOR + DERIVED`` of the entries ``values`` (attribute -> number or expression), S_k0 included."""
    v = _Values(values)
    return ca.vertcat(*[values[n] for n in VECTOR], *[getattr(v, n) for n in DERIVED])


def initial_state(P):
    """[beta, u, x, beta_dot, u_dot, x_dot] at rest with the rope at S_k0 (eq. 21, corrected), of the vector P."""
    p = SymbolicParameters(P)
    S0 = p.S_k0
    return ca.vertcat(S0 / (p.c * p.r), S0 * p.cos_theta / p.c_n, 0, 0, 0, 0)


@dataclass(frozen=True)
class Drive:
    """What turns the drum: a measured channel (times a gain of the parameters) or a law of the registry."""

    channel: str | None = None       # drive_torque_Nm | motor_pressure_Pa
    law: DriveLaw | None = None
    displacement: float | None = None  # motor displacement [m^3/rev]

    @property
    def n_u(self) -> int:
        return self.law.n_u if self.law is not None else 0

    def torque(self, p, t, q, a, u):
        """Drum torque [N*m] at time t, state q, input sample value a (the measured channel), law vector u."""
        if self.law is not None:
            return self.law.torque(p, t, q, u, CASADI)
        if self.channel == "motor_pressure_Pa":
            return a * self.displacement * p.i_w * p.eta / (2 * math.pi)
        return a


def block_function(drive: Drive, channels: tuple, K: int) -> ca.Function:
    """(x0, t[K], dt[K], a[K+1], u[n_u x K], P) -> (x after K samples, outputs [n_ch x K] at the K samples):
    one RK4 step from each sample to the next, the input linear between them."""
    nP = len(VECTOR) + len(DERIVED)
    x0, P = ca.SX.sym("x0", 6), ca.SX.sym("P", nP)
    t, dt, a = ca.SX.sym("t", K), ca.SX.sym("dt", K), ca.SX.sym("a", K + 1)
    U = ca.SX.sym("u", max(drive.n_u, 1), K)
    p = SymbolicParameters(P)
    x, Y = x0, []
    for j in range(K):
        u, h = U[:, j], dt[j]

        def f(tau, q, j=j, u=u):  # tau: share of the sample interval
            return ode(p, q, drive.torque(p, t[j] + tau * dt[j], q, a[j] + tau * (a[j + 1] - a[j]), u))

        M = drive.torque(p, t[j], x, a[j], u)
        Y.append(ca.vertcat(*[output(c, p, x, M, drive.displacement) for c in channels]))
        k1 = f(0.0, x)
        k2 = f(0.5, x + h / 2 * k1)
        k3 = f(0.5, x + h / 2 * k2)
        k4 = f(1.0, x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        interrupts.check()  # CasADi's argument conversions swallow an interrupt that lands in them
    return ca.Function("block", [x0, t, dt, a, U, P], [x, ca.horzcat(*Y)],
                       ["x0", "t", "dt", "a", "u", "P"], ["xf", "y"])


@dataclass
class Series:
    """One record on its integration grid, cut into ``nb`` shooting intervals of K samples each."""

    t: np.ndarray        # K x nb sample times [s] (padding: the last time)
    dt: np.ndarray       # K x nb time to the next sample [s] (padding: 0)
    a: np.ndarray        # (K+1) x nb input samples
    u: np.ndarray        # n_u x (K*nb) law vectors (at least one row)
    y: np.ndarray        # n_ch x (K*nb) measured values (missing: 0)
    mask: np.ndarray     # n_ch x (K*nb): 1 where a sample was measured

    @property
    def nb(self) -> int:
        return self.t.shape[1]


def lay_out(t, a, u, y: dict, K: int, channels: tuple) -> Series:
    """Cut a grid (times t, input a, law vectors u [n_u x n], measured y {channel: values, NaN missing}) into
    shooting intervals of K samples."""
    n = t.size
    nb = max(1, math.ceil(n / K))
    total = nb * K + 1
    pad = total - n
    tp = np.concatenate([t, np.full(pad, t[-1])])
    ap = np.concatenate([a, np.full(pad, a[-1])])
    u = np.atleast_2d(u) if np.size(u) else np.zeros((1, n))
    up = np.concatenate([u, np.repeat(u[:, -1:], pad, axis=1)], axis=1)[:, :nb * K]
    Y = np.array([np.concatenate([y.get(c, np.full(n, np.nan)), np.full(pad, np.nan)])[:nb * K] for c in channels])
    cols = lambda v: v[:nb * K].reshape(nb, K).T  # noqa: E731
    A = np.stack([ap[b * K:(b + 1) * K + 1] for b in range(nb)], axis=1)
    return Series(cols(tp), cols(np.diff(tp)), A, up, np.where(np.isfinite(Y), Y, 0.0),
                  np.isfinite(Y).astype(float))


@dataclass
class Estimate:
    """The solved fit: the estimated scalars (scaled) and what the solver said."""

    theta: np.ndarray
    status: str
    iterations: int
    success: bool
    seconds: float


@dataclass(frozen=True)
class RecordMap:
    """How record i's physical entries follow from the estimated scalars theta (scaled):
    ``VECTOR`` = base + select @ theta, and S_k0 the holding tension S_st of those entries where ``holding``."""

    base: np.ndarray     # len(VECTOR)
    select: np.ndarray   # len(VECTOR) x n_theta
    holding: bool

    def vector(self, theta):
        """``VECTOR + DERIVED`` as an expression of theta (SX, MX or numbers)."""
        raw = ca.DM(self.base) + ca.DM(self.select) @ theta
        values = {n: raw[i] for i, n in enumerate(VECTOR)}
        if self.holding:
            values["S_k0"] = holding_tension(values)
        return physical_vector(values)


THREADS = 2  # intervals evaluated side by side


def _map(f: ca.Function, m: int) -> ca.Function:
    return f.map(m, "thread", THREADS)


class LeastSquares:
    """The multiple-shooting least-squares NLP of some records, built once, solved for any channel weights.

    Decision vector: theta (scaled estimated scalars), then every record's node states (scaled), interval by
    interval. Each interval is a block of its own variables (theta, its node, the next node): its continuity
    gap, its residuals and their derivatives are small SX functions mapped over the intervals and scattered
    into the global sparse Jacobian and Hessian by constant index maps (``blocks.scatter``), the way the
    phased starts' NLPs are built. The data of each interval (times, inputs, measurements, the record's map
    from theta) and the channel weights 1/sigma are columns of the NLP's parameter matrix.
    """

    def __init__(self, series: list, maps: list, n_theta: int, block: ca.Function, channels: tuple,
                 x_scale: np.ndarray, hessian: str = "gauss-newton", compile_blocks: bool = True):
        self.compile_blocks = compile_blocks
        self.series, self.maps, self.channels, self.n_theta = series, maps, channels, n_theta
        self.x_scale = np.asarray(x_scale, dtype=float)
        self.block, self.hessian = block, hessian
        n, nc = n_theta, len(channels)
        K = series[0].t.shape[0]
        nu = series[0].u.shape[0]
        nV = len(VECTOR)
        # rows of an interval's parameter column
        sizes = {"W": nc, "xs": 6, "base": nV, "select": nV * n, "hold": 1, "t": K, "dt": K, "a": K + 1,
                 "u": nu * K, "y": nc * K, "mask": nc * K}
        self.rows, at = {}, 0
        for k, size in sizes.items():
            self.rows[k] = (at, at + size)
            at += size
        self.p_rows = at
        q = ca.SX.sym("q", at)
        part = {k: q[a:b] for k, (a, b) in self.rows.items()}
        v = ca.SX.sym("v", n + 12)
        theta, xs = v[:n], part["xs"]
        x, xn = v[n:n + 6] * xs, v[n + 6:] * xs
        raw = part["base"] + ca.reshape(part["select"], nV, n) @ theta
        values = {name: raw[i] for i, name in enumerate(VECTOR)}
        values["S_k0"] = part["hold"] * holding_tension(values) + (1 - part["hold"]) * raw[VECTOR.index("S_k0")]
        P = physical_vector(values)
        xf, Y = block(x, part["t"], part["dt"], part["a"], ca.reshape(part["u"], nu, K), P)
        e = ca.vec((Y - ca.reshape(part["y"], nc, K)) * ca.reshape(part["mask"], nc, K)
                   * ca.repmat(part["W"], 1, K))
        vi = v[:n + 6]
        gap = ca.Function("fit_gap", [v, q], [(xf - xn) / xs])
        init = ca.Function("fit_init", [vi, q], [(x - initial_state(P)) / xs])
        res = ca.Function("fit_res", [vi, q], [e])
        self._build(series, gap, init, res, n)

    def _fast(self, f: ca.Function) -> ca.Function:
        """An interval's derivative compiled to C at -O0 from the disk cache; where the cache lacks it, built now
        if ``compile_blocks``, else in the background while the virtual machine runs it (``compiled_all``)."""
        return compiled_all([f], "-O0", now=self.compile_blocks)[0]

    def _columns(self, sigma_inv) -> np.ndarray:
        """The parameter matrix (p_rows x intervals) for channel weights ``sigma_inv``."""
        cols = []
        for s, m in zip(self.series, self.maps):
            fixed = np.concatenate([np.asarray(sigma_inv, dtype=float), self.x_scale, m.base,
                                    m.select.ravel(order="F"), [1.0 if m.holding else 0.0]])
            for b in range(s.nb):
                cols.append(np.concatenate([fixed, s.t[:, b], s.dt[:, b], s.a[:, b],
                                            s.u[:, b * s.t.shape[0]:(b + 1) * s.t.shape[0]].ravel(order="F"),
                                            s.y[:, b * s.t.shape[0]:(b + 1) * s.t.shape[0]].ravel(order="F"),
                                            s.mask[:, b * s.t.shape[0]:(b + 1) * s.t.shape[0]].ravel(order="F")]))
        return np.array(cols).T

    def _build(self, series, gap, init, res, n):
        nb_total = sum(s.nb for s in series)
        nw = n + 6 * nb_total
        self.nw = nw
        w = ca.MX.sym("w", nw)
        p = ca.MX.sym("p", self.p_rows * nb_total)
        Q = ca.reshape(p, self.p_rows, nb_total)
        lam_f = ca.MX.sym("lam_f")
        node = lambda b: list(range(n + 6 * b, n + 6 * b + 6))  # noqa: E731
        # instances: (function, var indices, parameter column, has a multiplier block)
        init_idx, init_col, gap_idx, gap_col, res_idx, res_col = [], [], [], [], [], []
        b0 = 0
        for s in series:
            init_idx.append(list(range(n)) + node(b0))
            init_col.append(b0)
            for b in range(b0, b0 + s.nb):
                res_idx.append(list(range(n)) + node(b))
                res_col.append(b)
                if b < b0 + s.nb - 1:
                    gap_idx.append(list(range(n)) + node(b) + node(b + 1))
                    gap_col.append(b)
            b0 += s.nb
        cons = [(init, np.array(init_idx).T, init_col), (gap, np.array(gap_idx).T, gap_col)] if gap_idx else [
            (init, np.array(init_idx).T, init_col)]
        ng = sum(6 * idx.shape[1] for _, idx, _ in cons)
        lam_g = ca.MX.sym("lam_g", ng)
        g_parts, j_vals, j_rows, j_cols, h_vals, h_rows, h_cols = [], [], [], [], [], [], []
        row0 = 0

        def local(fun, nv):
            vs, qs = ca.SX.sym("v", nv), ca.SX.sym("q", self.p_rows)
            return vs, qs, fun(vs, qs)

        for fun, idx, col in cons:
            nv, m = idx.shape
            V = ca.reshape(w[idx.ravel(order="F").tolist()], nv, m)
            Qb = Q[:, col]
            g_parts.append(ca.vec(_map(fun, m)(V, Qb)))
            vs, qs, gs = local(fun, nv)
            jac = self._fast(ca.Function("jac_" + fun.name(), [vs, qs], [ca.jacobian(gs, vs)]))
            jr, jc = jac.sparsity_out(0).get_triplet()
            j_vals.append(ca.vec(_map(jac, m)(V, Qb).nz[:]))
            inst = np.arange(m)
            j_rows.append((row0 + inst[:, None] * 6 + np.asarray(jr)[None, :]).ravel())
            j_cols.append(idx[np.asarray(jc, dtype=int)[None, :].repeat(m, 0), inst[:, None]].ravel())
            if self.hessian == "exact":
                ls = ca.SX.sym("lam", 6)
                hess = self._fast(ca.Function("hess_" + fun.name(), [vs, qs, ls], [ca.triu(ca.hessian(ca.dot(ls, gs), vs)[0])]))
                hr, hc = hess.sparsity_out(0).get_triplet()
                L = ca.reshape(lam_g[row0:row0 + 6 * m], 6, m)
                h_vals.append(ca.vec(_map(hess, m)(V, Qb, L).nz[:]))
                h_rows.append(idx[np.asarray(hr, dtype=int)[None, :].repeat(m, 0), inst[:, None]].ravel())
                h_cols.append(idx[np.asarray(hc, dtype=int)[None, :].repeat(m, 0), inst[:, None]].ravel())
            row0 += 6 * m
        # the objective: half the sum of squares of every interval's residuals
        idx = np.array(res_idx).T
        nv, m = idx.shape
        V = ca.reshape(w[idx.ravel(order="F").tolist()], nv, m)
        Qb = Q[:, res_col]
        vs, qs, es = local(res, nv)
        half = ca.Function("half_ss", [vs, qs], [0.5 * ca.sumsqr(es)])
        f = ca.sum2(_map(half, m)(V, Qb))
        Je = ca.jacobian(es, vs)
        grad = self._fast(ca.Function("grad_res", [vs, qs], [0.5 * ca.sumsqr(es), Je.T @ es]))
        fb, gb = _map(grad, m)(V, Qb)
        g_sp, G_sum = scatter(idx.ravel(order="F"), np.zeros(idx.size, dtype=int), (nw, 1))
        Hl = ca.triu(Je.T @ Je) if self.hessian == "gauss-newton" else ca.triu(ca.hessian(0.5 * ca.sumsqr(es), vs)[0])
        hess = self._fast(ca.Function("hess_res", [vs, qs], [Hl]))
        hr, hc = hess.sparsity_out(0).get_triplet()
        inst = np.arange(m)
        h_vals.append(lam_f * ca.vec(_map(hess, m)(V, Qb).nz[:]))
        h_rows.append(idx[np.asarray(hr, dtype=int)[None, :].repeat(m, 0), inst[:, None]].ravel())
        h_cols.append(idx[np.asarray(hc, dtype=int)[None, :].repeat(m, 0), inst[:, None]].ravel())
        g = ca.vertcat(*g_parts)
        j_sp, J_sum = scatter(np.concatenate(j_rows), np.concatenate(j_cols), (ng, nw))
        h_sp, H_sum = scatter(np.concatenate(h_rows), np.concatenate(h_cols), (nw, nw))
        J = ca.MX(j_sp, ca.mtimes(J_sum, ca.vertcat(*j_vals)))
        H = ca.MX(h_sp, ca.mtimes(H_sum, ca.vertcat(*h_vals)))
        opts = dict(IPOPT)
        opts["grad_f"] = ca.Function("fit_grad_f", [w, p], [ca.sum2(fb), ca.MX(g_sp, ca.mtimes(G_sum, ca.vec(gb)))],
                                     ["x", "p"], ["f", "grad_f_x"])
        opts["jac_g"] = ca.Function("fit_jac_g", [w, p], [g, J], ["x", "p"], ["g", "jac_g_x"])
        opts["hess_lag"] = ca.Function("fit_hess_l", [w, p, lam_f, lam_g], [H],
                                       ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
        t0 = time.perf_counter()
        self.solver = interrupts.interruptible(ca.nlpsol, "fit", "ipopt", {"x": w, "p": p, "f": f, "g": g}, opts)
        self.build_seconds = time.perf_counter() - t0
        self.n_nodes = [s.nb for s in series]
        self.n_meas = max(sum(float(s.mask.sum()) for s in series), 1.0)
        # single shooting from the initial state: the states of a guess, the outputs and the Jacobian in theta
        theta, W = ca.MX.sym("theta", n), ca.MX.sym("W", len(self.channels))
        chained, predicted, starts = [], [], []
        for s, m in zip(series, self.maps):
            P = m.vector(theta)
            x0 = initial_state(P)
            xs, ys = self.block.mapaccum(s.nb)(x0, s.t, s.dt, s.a, s.u, ca.repmat(P, 1, s.nb))
            starts.append(ca.horzcat(x0, xs[:, :-1]))
            predicted.append(ys)
            chained.append(ca.vec((ys - s.y) * s.mask * ca.repmat(W, 1, ys.shape[1])))
        r = ca.vertcat(*chained)
        Jr = interrupts.interruptible(ca.jacobian, r, theta)
        self.shooting = ca.Function("shooting", [theta, W], [r, Jr])
        self.predict = ca.Function("predict", [theta], predicted)
        self.nodes = ca.Function("nodes", [theta], [ca.horzcat(*starts)])
        #: whether any measured channel depends on each estimated scalar at all (structurally)
        col = Jr.sparsity().colind()
        self.depends = [bool(col[i + 1] > col[i]) for i in range(n)]

    def solve(self, theta0, lo, hi, sigma_inv, nodes=None) -> tuple[Estimate, np.ndarray]:
        """Solve from ``theta0`` (scaled) within [lo, hi], nodes from single shooting unless given; returns
        (estimate, node states [6 x intervals])."""
        theta0 = np.asarray(theta0, dtype=float)
        S0 = np.asarray(self.nodes(theta0) if nodes is None else nodes) / self.x_scale[:, None]
        inf = np.full(S0.size, np.inf)
        interrupts.check()
        t0, began = time.perf_counter(), time.monotonic()
        # the objective per measured sample (weights over sqrt(samples)): a plain sum of squares of that size has
        # a gradient of rounding size ~1e-3 at the optimum, more than Ipopt's absolute tolerances
        per = 1.0 / math.sqrt(self.n_meas)
        sol = self.solver(x0=np.concatenate([theta0, S0.T.ravel()]),
                          p=self._columns(np.asarray(sigma_inv) * per).ravel(order="F"),
                          lbx=np.concatenate([lo, -inf]), ubx=np.concatenate([hi, inf]), lbg=0, ubg=0)
        seconds = time.perf_counter() - t0
        interrupts.since(began)  # CasADi took an interrupt inside Ipopt for an exception: it is the user's
        st = self.solver.stats()
        x = np.asarray(sol["x"]).ravel()
        nodes = x[self.n_theta:].reshape(-1, 6).T * self.x_scale[:, None]
        return Estimate(x[:self.n_theta], st["return_status"], int(st["iter_count"]), bool(st["success"]),
                        seconds), nodes

    def residuals(self, theta, sigma_inv) -> tuple[np.ndarray, np.ndarray]:
        """(weighted residuals, their Jacobian in the scaled parameters), by single shooting from the initial
        state; padding and missing samples give 0."""
        r, J = self.shooting(theta, sigma_inv)
        r, J = np.asarray(r).ravel(), np.asarray(J)
        interrupts.check()  # a CasADi call or its conversion to numpy can swallow an interrupt
        return r, J

    def outputs(self, theta) -> list:
        """Per record, the model's channels [n_ch x samples] at the grid's samples, by single shooting."""
        out = [np.asarray(y) for y in self.predict.call([ca.DM(theta)])]
        interrupts.check()  # a CasADi call or its conversion to numpy can swallow an interrupt
        return out
