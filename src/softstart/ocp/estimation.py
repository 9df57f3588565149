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

A measured input that carries noise of its own is estimated as a signal
(errors in variables, ``input_scale``): every sample of the input is a
decision variable with a residual ``(a - a_measured)/sigma_a`` of its own, so
that the model follows the input the drum got, not its noisy record. The
covariance of the estimates is then the parameters' block of the inverse of
the sparse Gauss-Newton KKT matrix over all variables (``covariance``): the
inputs, like the nodes, are eliminated exactly.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .. import interrupts
from ..drives.base import CASADI, DriveLaw
from ..errors import NumericalFailure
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


def block_function(drive: Drive, channels: tuple, K: int, substeps: int = 1) -> ca.Function:
    """(x0, t[K], dt[K], a[K+1], u[n_u x K], P) -> (x after K samples, outputs [n_ch x K] at the K samples):
    ``substeps`` RK4 steps from each sample to the next, the input linear between them."""
    nP = len(VECTOR) + len(DERIVED)
    x0, P = ca.SX.sym("x0", 6), ca.SX.sym("P", nP)
    t, dt, a = ca.SX.sym("t", K), ca.SX.sym("dt", K), ca.SX.sym("a", K + 1)
    U = ca.SX.sym("u", max(drive.n_u, 1), K)
    p = SymbolicParameters(P)
    x, Y = x0, []
    for j in range(K):
        u, h = U[:, j], dt[j] / substeps

        def f(tau, q, j=j, u=u):  # tau: share of the sample interval
            return ode(p, q, drive.torque(p, t[j] + tau * dt[j], q, a[j] + tau * (a[j + 1] - a[j]), u))

        M = drive.torque(p, t[j], x, a[j], u)
        Y.append(ca.vertcat(*[output(c, p, x, M, drive.displacement) for c in channels]))
        for s in range(substeps):
            s0, d = s / substeps, 1.0 / substeps
            k1 = f(s0, x)
            k2 = f(s0 + d / 2, x + h / 2 * k1)
            k3 = f(s0 + d / 2, x + h / 2 * k2)
            k4 = f(s0 + d, x + h * k3)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        interrupts.check()  # CasADi's argument conversions swallow an interrupt that lands in them
    return ca.Function("block", [x0, t, dt, a, U, P], [x, ca.horzcat(*Y)],
                       ["x0", "t", "dt", "a", "u", "P"], ["xf", "y"])


@dataclass
class Series:
    """One record on its integration grid, cut into ``nb`` shooting intervals of K samples each."""

    t: np.ndarray        # K x nb sample times [s] (padding: the last time)
    dt: np.ndarray       # K x nb time to the next sample [s] (padding: 0)
    ap: np.ndarray       # K*nb+1 input samples in a row (padding: the last)
    u: np.ndarray        # n_u x (K*nb) law vectors (at least one row)
    y: np.ndarray        # n_ch x (K*nb) measured values (missing: 0)
    mask: np.ndarray     # n_ch x (K*nb): 1 where a sample was measured

    @property
    def nb(self) -> int:
        return self.t.shape[1]

    @property
    def windows(self) -> np.ndarray:
        """(K+1) x nb indices into ``ap`` of each interval's input samples."""
        K = self.t.shape[0]
        return np.arange(K + 1)[:, None] + K * np.arange(self.nb)[None, :]

    @property
    def a(self) -> np.ndarray:
        """(K+1) x nb input samples of each interval."""
        return self.ap[self.windows]

    @property
    def amask(self) -> np.ndarray:
        """(K+1) x nb: 1 where the interval holds an input sample's residual (an estimated input's): each
        sample's belongs to the interval it opens, the last one to the last interval; the padding's hold it at
        the last sample."""
        owned = np.zeros(self.windows.shape)
        owned[:-1, :] = 1.0
        owned[-1, -1] = 1.0
        return owned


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
    return Series(cols(tp), cols(np.diff(tp)), ap, up, np.where(np.isfinite(Y), Y, 0.0),
                  np.isfinite(Y).astype(float))


@dataclass
class Estimate:
    """The solved fit: the estimated scalars (scaled) and what the solver said."""

    theta: np.ndarray
    status: str
    iterations: int
    success: bool
    seconds: float
    inputs: np.ndarray | None = None  # the estimated input samples, every record's ``ap`` in a row (free input)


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
#: the KKT system [[H, C'], [C, 0]] of the covariance is solved as [[H + rho C'C, C'], [C, 0]] (the same
#: solution for a right-hand side without a constraint part, rho scaling C'C to H): its first block is positive
#: definite where the records identify the estimates, even where H is singular (states no channel sees). Scaled
#: symmetrically to unit row sums and shifted by -KKT_SHIFT in its constraint block, it is quasi-definite, and a
#: sparse LDL in AMD order factorises it without pivoting; iterative refinement removes the shift. CasADi's QR
#: filled in past 4 GB on a 13641-row KKT, and its MUMPS prints on stdout.
KKT_SHIFT, KKT_RESIDUAL, KKT_REFINE = 1e-12, 1e-10, 20


def _median_diagonal(M: ca.DM) -> float:
    """The median of the nonzero magnitudes on M's diagonal (1 where there are none)."""
    d = np.abs(np.asarray(ca.diag(M)).ravel())
    return float(np.median(d[d > 0])) if np.any(d > 0) else 1.0


def _kkt_solve(H: ca.DM, C: ca.DM, rhs: np.ndarray) -> np.ndarray:
    """The variables' part of [[H, C'], [C, 0]]^-1 [rhs; 0]: H [nw x nw] the Hessian, C the constraints'
    Jacobian."""
    nw, m = H.shape[0], C.shape[0]
    CC = ca.mtimes(C.T, C)
    A = ca.blockcat([[H + (_median_diagonal(H) / _median_diagonal(CC)) * CC, C.T], [C, ca.DM(m, m)]])
    d = 1.0 / np.sqrt(np.maximum(np.asarray(ca.mtimes(ca.fabs(A), ca.DM.ones(nw + m, 1))).ravel(), 1e-300))
    D = ca.DM(ca.Sparsity.diag(nw + m), d)
    A = ca.mtimes(ca.mtimes(D, A), D)
    R = A + ca.DM(ca.Sparsity.diag(nw + m), np.concatenate([np.zeros(nw), np.full(m, -KKT_SHIFT)]))
    ldl = ca.Linsol("fit_kkt", "ldl", R.sparsity(), {"preordering": True})
    ldl.sfact(R)
    ldl.nfact(R)
    b = np.vstack([rhs, np.zeros((m, rhs.shape[1]))]) * d[:, None]
    X = np.zeros_like(b)
    for _ in range(KKT_REFINE):
        res = b - np.asarray(ca.mtimes(A, ca.DM(X)))
        if np.max(np.abs(res)) < KKT_RESIDUAL * np.max(np.abs(b)):
            break
        X = X + np.asarray(ldl.solve(R, ca.DM(res)))
        interrupts.check()  # a CasADi call or its conversion to numpy can swallow an interrupt
    else:
        raise NumericalFailure("the fit's covariance: the KKT system did not solve to a residual of "
                               f"{KKT_RESIDUAL:g} in {KKT_REFINE} refinements; the estimates are too poorly "
                               "determined for intervals (fix the parameters the records cannot identify)")
    return (X * d[:, None])[:nw]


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

    ``input_scale`` [the input's unit]: the input is estimated (errors in variables). Every record's input
    samples (``Series.ap``) follow the nodes in the decision vector as their corrections to the measured ones
    in units of ``input_scale`` (the input's noise level: the input's residuals are then of size 1), an
    interval's K+1 samples are variables of its blocks, and the weight of the input's residuals is the last of
    the channel weights.
    """

    def __init__(self, series: list, maps: list, n_theta: int, block: ca.Function, channels: tuple,
                 x_scale: np.ndarray, hessian: str = "gauss-newton", compile_blocks: bool = True,
                 input_scale: float | None = None):
        self.compile_blocks = compile_blocks
        self.series, self.maps, self.channels, self.n_theta = series, maps, channels, n_theta
        self.x_scale = np.asarray(x_scale, dtype=float)
        self.block, self.hessian, self.input_scale = block, hessian, input_scale
        free = input_scale is not None
        n, nc = n_theta, len(channels)
        K = series[0].t.shape[0]
        nu = series[0].u.shape[0]
        nV = len(VECTOR)
        nf = K + 1 if free else 0
        # rows of an interval's parameter column
        sizes = {"W": nc, "Wa": 1 if free else 0, "xs": 6, "base": nV, "select": nV * n, "hold": 1, "t": K,
                 "dt": K, "a": K + 1, "u": nu * K, "y": nc * K, "mask": nc * K, "amask": nf}
        self.rows, at = {}, 0
        for k, size in sizes.items():
            self.rows[k] = (at, at + size)
            at += size
        self.p_rows = at
        q = ca.SX.sym("q", at)
        part = {k: q[a:b] for k, (a, b) in self.rows.items()}
        v = ca.SX.sym("v", n + 12 + nf)
        theta, xs = v[:n], part["xs"]
        x, xn = v[n:n + 6] * xs, v[n + 6:n + 12] * xs
        a = part["a"] + v[n + 12:] * input_scale if free else part["a"]
        raw = part["base"] + ca.reshape(part["select"], nV, n) @ theta
        values = {name: raw[i] for i, name in enumerate(VECTOR)}
        values["S_k0"] = part["hold"] * holding_tension(values) + (1 - part["hold"]) * raw[VECTOR.index("S_k0")]
        P = physical_vector(values)
        xf, Y = block(x, part["t"], part["dt"], a, ca.reshape(part["u"], nu, K), P)
        e = ca.vec((Y - ca.reshape(part["y"], nc, K)) * ca.reshape(part["mask"], nc, K)
                   * ca.repmat(part["W"], 1, K))
        if free:
            e = ca.vertcat(e, (a - part["a"]) * part["Wa"] * part["amask"])
        vx = v[:n + 6]
        gap = ca.Function("fit_gap", [v, q], [(xf - xn) / xs])
        init = ca.Function("fit_init", [vx, q], [(x - initial_state(P)) / xs])
        res = ca.Function("fit_res", [ca.vertcat(vx, v[n + 12:]) if free else vx, q], [e])
        self._build(series, gap, init, res, n)

    def _fast(self, f: ca.Function) -> ca.Function:
        """An interval's derivative compiled to C at -O0 from the disk cache; where the cache lacks it, built now
        if ``compile_blocks``, else in the background while the virtual machine runs it (``compiled_all``)."""
        return compiled_all([f], "-O0", now=self.compile_blocks)[0]

    def _columns(self, sigma_inv) -> np.ndarray:
        """The parameter matrix (p_rows x intervals) for channel weights ``sigma_inv``."""
        cols = []
        free = self.input_scale is not None
        for s, m in zip(self.series, self.maps):
            fixed = np.concatenate([np.asarray(sigma_inv, dtype=float), self.x_scale, m.base,
                                    m.select.ravel(order="F"), [1.0 if m.holding else 0.0]])
            K = s.t.shape[0]
            for b in range(s.nb):
                cols.append(np.concatenate([fixed, s.t[:, b], s.dt[:, b], s.a[:, b],
                                            s.u[:, b * K:(b + 1) * K].ravel(order="F"),
                                            s.y[:, b * K:(b + 1) * K].ravel(order="F"),
                                            s.mask[:, b * K:(b + 1) * K].ravel(order="F")]
                                           + ([s.amask[:, b]] if free else [])))
        return np.array(cols).T

    def _build(self, series, gap, init, res, n):
        nb_total = sum(s.nb for s in series)
        free = self.input_scale is not None
        self.n_inputs = sum(s.ap.size for s in series) if free else 0
        nw = n + 6 * nb_total + self.n_inputs
        self.nw = nw
        w = ca.MX.sym("w", nw)
        p = ca.MX.sym("p", self.p_rows * nb_total)
        Q = ca.reshape(p, self.p_rows, nb_total)
        lam_f = ca.MX.sym("lam_f")
        node = lambda b: list(range(n + 6 * b, n + 6 * b + 6))  # noqa: E731
        # instances: (function, var indices, parameter column, has a multiplier block)
        init_idx, init_col, gap_idx, gap_col, res_idx, res_col = [], [], [], [], [], []
        b0, a0 = 0, n + 6 * nb_total
        for s in series:
            init_idx.append(list(range(n)) + node(b0))
            init_col.append(b0)
            for b in range(b0, b0 + s.nb):
                inp = (a0 + s.windows[:, b - b0]).tolist() if free else []
                res_idx.append(list(range(n)) + node(b) + inp)
                res_col.append(b)
                if b < b0 + s.nb - 1:
                    gap_idx.append(list(range(n)) + node(b) + node(b + 1) + inp)
                    gap_col.append(b)
            b0 += s.nb
            a0 += s.ap.size if free else 0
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
        self._jac_g, self._hess_lag, self.n_g = opts["jac_g"], opts["hess_lag"], ng
        self.n_nodes = [s.nb for s in series]
        self.n_meas = max(sum(float(s.mask.sum()) for s in series), 1.0)
        # single shooting from the initial state: the states of a guess, the outputs and the Jacobian in theta,
        # with the input samples (every record's ``ap`` in a row) an argument: the measured or estimated ones
        theta, W = ca.MX.sym("theta", n), ca.MX.sym("W", len(self.channels))
        self.a_measured = np.concatenate([s.ap for s in series])
        A = ca.MX.sym("a", self.a_measured.size)
        chained, predicted, starts, at = [], [], [], 0
        for s, m in zip(series, self.maps):
            P = m.vector(theta)
            x0 = initial_state(P)
            As = ca.reshape(A[(at + s.windows.ravel(order="F")).tolist()], s.windows.shape[0], s.nb)
            at += s.ap.size
            xs, ys = self.block.mapaccum(s.nb)(x0, s.t, s.dt, As, s.u, ca.repmat(P, 1, s.nb))
            starts.append(ca.horzcat(x0, xs[:, :-1]))
            predicted.append(ys)
            chained.append(ca.vec((ys - s.y) * s.mask * ca.repmat(W, 1, ys.shape[1])))
        r = ca.vertcat(*chained)
        Jr = interrupts.interruptible(ca.jacobian, r, theta)
        self.shooting = ca.Function("shooting", [theta, W, A], [r, Jr])
        self.predict = ca.Function("predict", [theta, A], predicted)
        self.nodes = ca.Function("nodes", [theta, A], [ca.horzcat(*starts)])
        #: whether any measured channel depends on each estimated scalar at all (structurally)
        col = Jr.sparsity().colind()
        self.depends = [bool(col[i + 1] > col[i]) for i in range(n)]

    def solve(self, theta0, lo, hi, sigma_inv, warm=None) -> tuple[Estimate, np.ndarray]:
        """Solve from ``theta0`` (scaled) within [lo, hi]; ``sigma_inv``: the channels' weights, then the input's
        where it is estimated. ``warm``: the last solve's other variables (nodes, inputs), else the nodes from
        single shooting and the measured inputs. Returns (estimate, its other variables)."""
        theta0 = np.asarray(theta0, dtype=float)
        if warm is None:
            S0 = np.asarray(self.nodes(theta0, self.a_measured)) / self.x_scale[:, None]
            warm = np.concatenate([S0.T.ravel(), np.zeros(self.n_inputs)])
        inf = np.full(warm.size, np.inf)
        interrupts.check()
        t0, began = time.perf_counter(), time.monotonic()
        sol = self.solver(x0=np.concatenate([theta0, warm]), p=self._parameters(sigma_inv),
                          lbx=np.concatenate([lo, -inf]), ubx=np.concatenate([hi, inf]), lbg=0, ubg=0)
        seconds = time.perf_counter() - t0
        interrupts.since(began)  # CasADi took an interrupt inside Ipopt for an exception: it is the user's
        st = self.solver.stats()
        x = np.asarray(sol["x"]).ravel()
        inputs = self.a_measured + x[self.nw - self.n_inputs:] * self.input_scale if self.n_inputs else None
        return Estimate(x[:self.n_theta], st["return_status"], int(st["iter_count"]), bool(st["success"]),
                        seconds, inputs), x[self.n_theta:]

    def _parameters(self, sigma_inv) -> np.ndarray:
        """The NLP's parameter vector for the weights ``sigma_inv``: the objective per measured sample (weights
        over sqrt(samples)), since a plain sum of squares of that size has a gradient of rounding size ~1e-3 at
        the optimum, more than Ipopt's absolute tolerances."""
        per = 1.0 / math.sqrt(self.n_meas)
        return self._columns(np.asarray(sigma_inv, dtype=float) * per).ravel(order="F")

    def covariance(self, theta, warm, sigma_inv, fixed) -> np.ndarray:
        """The Gauss-Newton covariance of the scaled parameters at the solution (theta, warm) for the weights
        ``sigma_inv`` (the noise levels'), the nodes and estimated inputs eliminated under the continuity
        constraints: the parameters' block of the inverse of the sparse KKT matrix. ``fixed``: parameters held
        at their guess (rows and columns of NaN)."""
        x = np.concatenate([theta, warm])
        P = self._parameters(sigma_inv)
        _, C = self._jac_g(x, P)
        H = self._hess_lag(x, P, 1.0, np.zeros(self.n_g))
        H = H + H.T - ca.diag(ca.diag(H))
        n = self.n_theta
        held = [k for k in range(n) if fixed[k]]
        if held:
            C = ca.vertcat(C, ca.DM(ca.Sparsity.triplet(len(held), self.nw, list(range(len(held))), held),
                                    np.ones(len(held))))
        rhs = np.zeros((self.nw, n))
        rhs[:n, :n] = np.eye(n)
        X = _kkt_solve(H, C, rhs)[:n, :]
        cov = X / self.n_meas  # the objective's weights carry 1/sqrt(samples)
        cov[held, :] = np.nan
        cov[:, held] = np.nan
        return cov

    def residuals(self, theta, sigma_inv, inputs=None) -> tuple[np.ndarray, np.ndarray]:
        """(weighted residuals of the channels, their Jacobian in the scaled parameters), by single shooting
        from the initial state on the measured inputs or ``inputs``; padding and missing samples give 0."""
        A = self.a_measured if inputs is None else inputs
        r, J = self.shooting(theta, np.asarray(sigma_inv)[:len(self.channels)], A)
        r, J = np.asarray(r).ravel(), np.asarray(J)
        interrupts.check()  # a CasADi call or its conversion to numpy can swallow an interrupt
        return r, J

    def outputs(self, theta, inputs=None) -> list:
        """Per record, the model's channels [n_ch x samples] at the grid's samples, by single shooting on the
        measured inputs or ``inputs``."""
        A = self.a_measured if inputs is None else inputs
        out = [np.asarray(y) for y in self.predict.call([ca.DM(theta), ca.DM(A)])]
        interrupts.check()  # a CasADi call or its conversion to numpy can swallow an interrupt
        return out

    def split(self, inputs) -> list:
        """Every record's part of an input vector (``Series.ap`` each)."""
        at = np.cumsum([0] + [s.ap.size for s in self.series])
        return [np.asarray(inputs)[a:b] for a, b in zip(at[:-1], at[1:])]
