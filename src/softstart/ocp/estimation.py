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

The model options (a slack unilateral rope, a log held by static friction)
switch modes (``FLAGS``) where ``simulation.switching``'s guards say
(``GUARDS``, ``switch_rules``). ``hybrid_modes`` runs the fit's own intervals
from rest at an estimate and finds each switch inside its sample interval;
``ModeSequence.layout`` gives every switch a window of shooting intervals, and
its time tau is a decision variable free over the window, with the guard at the
switch as a constraint (``block_function(..., hybrid=True)``). The covariance
and the stationarity check then come from the KKT matrix, with the switching
times eliminated like the nodes.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .. import interrupts
from ..drives.base import CASADI, DriveLaw
from ..errors import NumericalFailure
from ..model import ode, stretch
from ..parameters import DERIVED, VECTOR, Physics, SymbolicParameters
from .blocks import scatter
from .compiled import compiled_all

#: the model options' entries of a hybrid fit's vector, after ``VECTOR + DERIVED`` (then F_static [N], derived):
#: the rope's slack [m] and the static resistance coefficient
HYBRID = ("slack", "f_static")
N_P = len(VECTOR) + len(DERIVED)
STEP_MAX_S = 1e-3      # longest RK4 step between two samples [s]
BLOCK_S = 0.005         # target length of a shooting interval [s]
IPOPT = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.max_iter": 300,
         "ipopt.tol": 1e-8, "ipopt.acceptable_tol": 1e-6, "ipopt.acceptable_iter": 5}


def output(name: str, p, q, M, displacement, taut=None):
    """Channel ``name`` of the model at state q and drum torque M [N*m]; ``taut``: the rope's flag (``FLAGS``) of a
    hybrid mode (0: slack, no tension)."""
    if name == "drive_torque_Nm":
        return M
    if name == "motor_pressure_Pa":
        return 2 * math.pi * M / (p.i_w * p.eta * displacement)
    if name == "drum_speed_rad_s":
        return q[3]
    if name == "rope_tension_N":
        S = p.c * (q[0] * p.r - q[2] / p.cos_alpha) + p.b * (q[3] * p.r - q[5] / p.cos_alpha)
        return S if taut is None else taut * S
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


def physical_vector(values: dict, hybrid: bool = False):
    """``VECTOR + DERIVED`` of the entries ``values`` (attribute -> number or expression), S_k0 included; with
    ``hybrid``, then the model options' ``HYBRID`` entries and F_static [N] (eq. 13 with f_static for f0)."""
    v = _Values(values)
    out = [values[n] for n in VECTOR] + [getattr(v, n) for n in DERIVED]
    if hybrid:
        out += [values["slack"], values["f_static"], _Values({**values, "f0": values["f_static"]}).F0]
    return ca.vertcat(*out)


def symbolic(P, hybrid: bool = False) -> SymbolicParameters:
    """The entries of a fit's vector P by name; a hybrid one's with slack [m], f_static and F_static [N]."""
    p = SymbolicParameters(P)
    if hybrid:
        p.slack, p.f_static, p.F_static = P[N_P], P[N_P + 1], P[N_P + 2]
    return p


def initial_state(P, slack: bool = False):
    """[beta, u, x, beta_dot, u_dot, x_dot] at rest with the rope at S_k0 (eq. 21, corrected), of the vector P;
    with ``slack`` (a hybrid vector), the rope's stretch at -slack and nothing loaded."""
    if slack:
        p = symbolic(P, True)
        return ca.vertcat(-p.slack / p.r, 0, 0, 0, 0, 0)
    p = SymbolicParameters(P)
    S0 = p.S_k0
    return ca.vertcat(S0 / (p.c * p.r), S0 * p.cos_theta / p.c_n, 0, 0, 0, 0)


# -- the model options: modes as flags, switching functions as one vector (``simulation.switching``'s) -----------

#: a mode (rope, log) as the flags of a hybrid interval: the rope taut (1) or slack (0), the log moving (1) or
#: stuck (0), the sense of its motion (1 forward, -1 backward)
FLAGS = {(rope, log): (1.0 if rope == "taut" else 0.0, 0.0 if log == "stuck" else 1.0,
                       -1.0 if log == "backward" else 1.0)
         for rope in ("taut", "slack") for log in ("stuck", "forward", "backward")}
#: ``simulation.switching.guards`` as one vector: a switch where the mode's become positive
GUARDS = ("tension_lost", "stretched", "pulls", "breakaway", "breakaway_back", "stops", "stops_back")


def guard_vector(p, q, taut):
    """The ``GUARDS`` at state q of a mode whose rope is ``taut`` (1) or slack (0) [N, N, N, N, N, m/s, m/s]."""
    delta, delta_dot = stretch(p, q)
    S_taut = p.c * delta + p.b * delta_dot
    S, gravity = taut * S_taut, p.F_res - p.F0
    return ca.vertcat(-S_taut, p.c * delta, S_taut, S / p.cos_alpha - p.F_static - gravity,
                      gravity - p.F_static - S / p.cos_alpha, -q[5], q[5])


def switch_rules(mode, unilateral: bool) -> list:
    """(indices into ``GUARDS`` whose minimum switches, target mode) that hold in ``mode``, as
    ``simulation.switching.guards`` has them; a target log ``stop`` is decided at rest."""
    rope, log = mode
    out = []
    if unilateral:
        out.append(((0,), ("slack", log)) if rope == "taut" else ((1, 2), ("taut", log)))
    if log == "stuck":
        out += [((3,), (rope, "forward")), ((4,), (rope, "backward"))]
    else:
        out.append(((5,) if log == "forward" else (6,), (rope, "stop")))
    return out


def hybrid_rhs(p, q, M, flags):
    """dq/dt in the mode of ``flags`` (``FLAGS``) for drum torque M [N*m]: ``model.rhs`` with the mode as numbers."""
    taut, moving, sign = flags[0], flags[1], flags[2]
    delta, delta_dot = stretch(p, q)
    S = taut * (p.c * delta + p.b * delta_dot)
    gravity = p.F_res - p.F0
    return ca.vertcat(q[3], q[4], moving * q[5], (M - S * p.r) / p.J,
                      (taut * p.c * delta * p.cos_theta - p.c_n * q[1] - p.b_n * q[4]) / p.m_n,
                      moving * (S / p.cos_alpha - gravity - sign * p.F0) / p.m)


#: rows of a hybrid interval's mode data: the flags of the modes before and after its window's switch, the
#: interval's first sample (its index in the record), the weights of the ``GUARDS`` in the switch's condition
HYB_ROWS = 3 + 3 + 1 + len(GUARDS)


@dataclass(frozen=True)
class Drive:
    """What turns the drum: a measured channel (times a gain of the parameters) or a law of the registry."""

    channel: str | None = None       # drive_torque_Nm | motor_pressure_Pa
    law: DriveLaw | None = None
    displacement: float | None = None  # motor displacement [m^3/rev]
    #: the time [s] in which the drum tracks the measured drum speed: the measured channel's torque plus J/track_s
    #: times that speed less the model's (the law vector: that speed as u[0] + u[1]*t over the sample interval)
    track_s: float | None = None

    @property
    def n_u(self) -> int:
        return self.law.n_u if self.law is not None else 2 if self.track_s else 0

    def torque(self, p, t, q, a, u):
        """Drum torque [N*m] at time t, state q, input sample value a (the measured channel), law vector u."""
        if self.law is not None:
            return self.law.torque(p, t, q, u, CASADI)
        M = a * self.displacement * p.i_w * p.eta / (2 * math.pi) if self.channel == "motor_pressure_Pa" else a
        if self.track_s:
            M = M + p.J / self.track_s * (u[0] + u[1] * t - q[3])
        return M


def _rk4(f, x, h, tau0, span, substeps):
    """``substeps`` RK4 steps of length h from x, over the share [tau0, tau0 + span] of a sample interval
    (f(tau, q): the right-hand side at share tau)."""
    for s in range(substeps):
        s0, d = tau0 + span * s / substeps, span / substeps
        k1 = f(s0, x)
        k2 = f(s0 + d / 2, x + h / 2 * k1)
        k3 = f(s0 + d / 2, x + h / 2 * k2)
        k4 = f(s0 + d, x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def _hermite(s, h, a0, a1, d0, d1):
    """The cubic Hermite at share s of an interval of length h [s], from value a0 (slope d0 per second) to a1
    (slope d1)."""
    return ((2 * s - 3) * s * s + 1) * a0 + ((s - 2) * s + 1) * s * h * d0 + (3 - 2 * s) * s * s * a1 \
        + (s - 1) * s * s * h * d1


def _slope(dt_before, dt_after, a_before, a_after):
    """The input's slope at a sample [per second]: the secant over its two intervals (one at a record's end, where
    the other has length 0 and its sample is the same one). In a record's padding both have length 0: the
    divisor is then 1, so that the slope and its derivatives stay finite (it multiplies intervals of length 0).
    A divisor of 1e-300 there gave derivatives of 1e300 and NaN."""
    span = dt_before + dt_after
    return (a_after - a_before) / (span + (span == 0))


def cubic_hold(t, ts, a) -> np.ndarray:
    """The input between its samples (times ``ts`` [s], values ``a``) at the times t, as the fit's blocks take it:
    the cubic Hermite with ``_slope``'s slopes (Catmull-Rom on even samples)."""
    ts, a = np.asarray(ts, dtype=float), np.asarray(a, dtype=float)
    if ts.size < 2:
        return np.full(np.shape(t), a[0] if a.size else 0.0)
    h = np.diff(ts)
    hp, ap = np.concatenate([[0.0], h, [0.0]]), np.concatenate([a[:1], a, a[-1:]])  # as a block's ends
    d = _slope(hp[:-1], hp[1:], ap[:-2], ap[2:])
    j = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, ts.size - 2)
    s = (np.asarray(t, dtype=float) - ts[j]) / h[j]
    return np.asarray(_hermite(s, h[j], a[j], a[j + 1], d[j], d[j + 1]), dtype=float)


def block_function(drive: Drive, channels: tuple, K: int, substeps: int = 1, hybrid: bool = False) -> ca.Function:
    """(x0, t[K], dt[K+2], a[K+3], u[n_u x K], P) -> (x after K samples, outputs [n_ch x K] at the K samples):
    ``substeps`` RK4 steps from each sample to the next. ``dt`` and ``a`` reach one interval and one sample
    beyond the block on each side (``Series.dte``, ``Series.windows``): the input between two samples is the
    cubic Hermite through them with each sample's slope the secant over its two intervals (``cubic_hold``). A linear
    hold lost 1 % of the drum's impulse in the slack take-up's first 3 ms at 1 kHz, where the torque runs up
    the motor's characteristic; this one 0.3 %.

    ``hybrid``: the model options' modes, two more inputs and outputs. Inputs: the interval's mode data
    (``HYB_ROWS``: modes A before and B after the switch of its window) and tau, that switch's time in samples of
    the record (the switch at t_k + (tau - k)*dt_k for k = floor(tau)). Each sample interval k runs in A up to
    the switch and in B after it: A throughout if tau lies beyond it, B if before. Outputs: the switch's
    condition (the weighted ``GUARDS`` at the switch) if it lies in this interval, else 0, and the state at the
    switch. Exact at the switch, nothing smoothed; tau may lie anywhere in its window."""
    nP = N_P + (3 if hybrid else 0)
    x0, P = ca.SX.sym("x0", 6), ca.SX.sym("P", nP)
    t, dt, a = ca.SX.sym("t", K), ca.SX.sym("dt", K + 2), ca.SX.sym("a", K + 3)
    U = ca.SX.sym("u", max(drive.n_u, 1), K)
    p = symbolic(P, hybrid)
    # sample i of the block is a[i + 1]; the interval from it to the next has length dt[i + 1]
    d = [_slope(dt[i], dt[i + 1], a[i], a[i + 2]) for i in range(K + 1)]
    if hybrid:
        H, tau = ca.SX.sym("h", HYB_ROWS), ca.SX.sym("tau")
        A, B, k0, weights = H[0:3], H[3:6], H[6], H[7:]
        xe, inside = ca.SX.zeros(6), 0
    x, Y = x0, []
    for j in range(K):
        u, h = U[:, j], dt[j + 1]

        def f(tau_, q, j=j, u=u, h=h, flags=None):  # tau_: share of the sample interval
            M = drive.torque(p, t[j] + tau_ * h, q, _hermite(tau_, h, a[j + 1], a[j + 2], d[j], d[j + 1]), u)
            return ode(p, q, M) if flags is None else hybrid_rhs(p, q, M, flags)

        M = drive.torque(p, t[j], x, a[j + 1], u)
        if not hybrid:
            Y.append(ca.vertcat(*[output(c, p, x, M, drive.displacement) for c in channels]))
            x = _rk4(f, x, h / substeps, 0, 1, substeps)
        else:
            k = k0 + j
            taut = ca.if_else(tau > k, A[0], B[0])  # the mode at the sample
            Y.append(ca.vertcat(*[output(c, p, x, M, drive.displacement, taut) for c in channels]))
            first = ca.fmin(ca.fmax(tau - k, 0), 1)  # the share before the switch
            x = _rk4(lambda s_, q, f=f: f(s_, q, flags=A), x, first * h / substeps, 0, first, substeps)
            here = ca.if_else(tau >= k, 1, 0) * ca.if_else(tau < k + 1, 1, 0)
            xe, inside = xe + here * x, inside + here
            x = _rk4(lambda s_, q, f=f: f(s_, q, flags=B), x, (1 - first) * h / substeps, first, 1 - first,
                     substeps)
        interrupts.check()  # CasADi's argument conversions swallow an interrupt that lands in them
    if not hybrid:
        return ca.Function("block", [x0, t, dt, a, U, P], [x, ca.horzcat(*Y)],
                           ["x0", "t", "dt", "a", "u", "P"], ["xf", "y"])
    event = inside * ca.dot(weights, guard_vector(p, xe, A[0]))
    return ca.Function("hybrid_block", [x0, t, dt, a, U, P, H, tau], [x, ca.horzcat(*Y), event, xe],
                       ["x0", "t", "dt", "a", "u", "P", "h", "tau"], ["xf", "y", "event", "xe"])


@dataclass
class Series:
    """One record on its integration grid, cut into ``nb`` shooting intervals of K samples each."""

    t: np.ndarray        # K x nb sample times [s] (padding: the last time)
    dt: np.ndarray       # K x nb time to the next sample [s] (padding: 0)
    ap: np.ndarray       # K*nb+1 input samples in a row (padding: the last)
    u: np.ndarray        # n_u x (K*nb) law vectors (at least one row)
    y: np.ndarray        # n_ch x (K*nb) measured values (missing: 0)
    mask: np.ndarray     # n_ch x (K*nb): 1 where a sample was measured
    hyb: np.ndarray | None = None   # HYB_ROWS x nb: each interval's modes (``ModeSequence.layout``)
    slot: np.ndarray | None = None  # nb: the switch of each interval's window (index into the record's)
    n_events: int = 0               # the record's switches

    @property
    def nb(self) -> int:
        return self.t.shape[1]

    @property
    def windows(self) -> np.ndarray:
        """(K+3) x nb indices into ``ap`` of each interval's input samples: its K+1, and one more on each side
        (the record's first or last one again at its ends)."""
        K = self.t.shape[0]
        return np.clip(np.arange(-1, K + 2)[:, None] + K * np.arange(self.nb)[None, :], 0, self.ap.size - 1)

    @functools.cached_property
    def _dt_padded(self) -> np.ndarray:
        """Every sample interval [s] in a row, with one of length 0 before and after the record."""
        return np.concatenate([[0.0], self.dt.ravel(order="F"), [0.0]])

    @property
    def dte(self) -> np.ndarray:
        """(K+2) x nb: each interval's K sample intervals [s], and the one before and after it (0 beyond the
        record)."""
        K = self.t.shape[0]
        return self._dt_padded[np.arange(K + 2)[:, None] + K * np.arange(self.nb)[None, :]]

    def around(self, j: int, inputs) -> tuple[np.ndarray, np.ndarray]:
        """Sample interval j of the record (its ``ap`` index) as a block of one takes it: (dt [3], a [4]) from
        ``inputs`` (an ``ap``)."""
        return self._dt_padded[j:j + 3], np.asarray(inputs)[np.clip(np.arange(j - 1, j + 3), 0, self.ap.size - 1)]

    @property
    def a(self) -> np.ndarray:
        """(K+3) x nb input samples of each interval (``windows``)."""
        return self.ap[self.windows]

    @property
    def amask(self) -> np.ndarray:
        """(K+3) x nb: 1 where the interval holds an input sample's residual (an estimated input's): each
        sample's belongs to the interval it opens, the last one to the last interval; the padding's hold it at
        the last sample."""
        owned = np.zeros(self.windows.shape)
        owned[1:-2, :] = 1.0
        owned[-2, -1] = 1.0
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
    cost: float = math.nan            # the NLP's objective at the estimate

    @property
    def converged(self) -> bool:
        """Ipopt succeeded or stopped at its acceptable level."""
        return bool(self.success or self.status == "Solved_To_Acceptable_Level")


@dataclass(frozen=True)
class RecordMap:
    """How record i's physical entries follow from the estimated scalars theta (scaled):
    ``VECTOR`` = base + select @ theta, and S_k0 the holding tension S_st of those entries where ``holding``."""

    base: np.ndarray     # len(names)
    select: np.ndarray   # len(names) x n_theta
    holding: bool
    hybrid: bool = False  # the entries are VECTOR + HYBRID, else VECTOR

    @property
    def names(self) -> tuple:
        return VECTOR + (HYBRID if self.hybrid else ())

    def vector(self, theta):
        """``VECTOR + DERIVED`` (and a hybrid fit's entries) as an expression of theta (SX, MX or numbers)."""
        raw = ca.DM(self.base) + ca.DM(self.select) @ theta
        values = {n: raw[i] for i, n in enumerate(self.names)}
        if self.holding:
            values["S_k0"] = holding_tension(values)
        return physical_vector(values, self.hybrid)


THREADS = 2  # intervals evaluated side by side
#: f_static - f0 at most this: on its bound (``LeastSquares._order``), a constraint of the covariance. Ipopt's interior
#: point leaves a row whose multiplier is small a few 1e-4 off its bound (a drawn slack crane: 2.9e-4), where the
#: free problem's covariance is singular and its KKT solve failed
ORDER_ACTIVE = 1e-3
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
                 input_scale: float | None = None, slack: bool = False, modes: list | None = None):
        self.compile_blocks, self._compiled = compile_blocks, {}
        self.series, self.maps, self.channels, self.n_theta = series, maps, channels, n_theta
        self.x_scale = np.asarray(x_scale, dtype=float)
        self.block, self.hessian, self.input_scale, self.slack = block, hessian, input_scale, slack
        free = input_scale is not None
        self.hybrid = hybrid = block.n_in() == 8  # ``block_function(..., hybrid=True)``'s
        n, nc = n_theta, len(channels)
        K = series[0].t.shape[0]
        nu = series[0].u.shape[0]
        names = maps[0].names
        nV = len(names)
        nf = K + 3 if free else 0
        # rows of an interval's parameter column
        sizes = {"W": nc, "Wa": 1 if free else 0, "xs": 6, "base": nV, "select": nV * n, "hold": 1, "t": K,
                 "dt": K + 2, "a": K + 3, "u": nu * K, "y": nc * K, "mask": nc * K, "amask": nf,
                 "hyb": HYB_ROWS if hybrid else 0}
        self.rows, at = {}, 0
        for k, size in sizes.items():
            self.rows[k] = (at, at + size)
            at += size
        self.p_rows = at
        q = ca.SX.sym("q", at)
        part = {k: q[a:b] for k, (a, b) in self.rows.items()}
        v = ca.SX.sym("v", n + 12 + nf + (1 if hybrid else 0))
        theta, xs = v[:n], part["xs"]
        x, xn = v[n:n + 6] * xs, v[n + 6:n + 12] * xs
        a = part["a"] + v[n + 12:n + 12 + nf] * input_scale if free else part["a"]
        raw = part["base"] + ca.reshape(part["select"], nV, n) @ theta
        values = {name: raw[i] for i, name in enumerate(names)}
        values["S_k0"] = part["hold"] * holding_tension(values) + (1 - part["hold"]) * raw[VECTOR.index("S_k0")]
        P = physical_vector(values, hybrid)
        if hybrid:
            xf, Y, ev, _ = block(x, part["t"], part["dt"], a, ca.reshape(part["u"], nu, K), P, part["hyb"],
                                 v[n + 12 + nf])
        else:
            xf, Y = block(x, part["t"], part["dt"], a, ca.reshape(part["u"], nu, K), P)
        e = ca.vec((Y - ca.reshape(part["y"], nc, K)) * ca.reshape(part["mask"], nc, K)
                   * ca.repmat(part["W"], 1, K))
        if free:
            e = ca.vertcat(e, (a - part["a"]) * part["Wa"] * part["amask"])
        vx = v[:n + 6]
        own = ca.vertcat(vx, v[n + 12:]) if free or hybrid else vx  # an interval's variables but the next node
        gap = ca.Function("fit_gap", [v, q], [(xf - xn) / xs])
        init = ca.Function("fit_init", [vx, q], [(x - initial_state(P, slack)) / xs])
        res = ca.Function("fit_res", [own, q], [e])
        event = ca.Function("fit_event", [own, q], [ev]) if hybrid else None
        if hybrid:
            self.set_modes(modes)
        self._build(series, gap, init, res, n, event)

    def _fast(self, f: ca.Function) -> ca.Function:
        """An interval's derivative compiled to C at -O0 from the disk cache; where the cache lacks it, built now
        if ``compile_blocks``, else in the background while the virtual machine runs it (``compiled_all``)."""
        if f.name() not in self._compiled:  # the NLP is built again when a hybrid fit's windows move: same functions
            self._compiled[f.name()] = compiled_all([f], "-O0", now=self.compile_blocks)[0]
        return self._compiled[f.name()]

    def _columns(self, sigma_inv) -> np.ndarray:
        """The parameter matrix (p_rows x intervals) for channel weights ``sigma_inv``."""
        cols = []
        free = self.input_scale is not None
        for s, m in zip(self.series, self.maps):
            fixed = np.concatenate([np.asarray(sigma_inv, dtype=float), self.x_scale, m.base,
                                    m.select.ravel(order="F"), [1.0 if m.holding else 0.0]])
            K = s.t.shape[0]
            for b in range(s.nb):
                cols.append(np.concatenate([fixed, s.t[:, b], s.dte[:, b], s.a[:, b],
                                            s.u[:, b * K:(b + 1) * K].ravel(order="F"),
                                            s.y[:, b * K:(b + 1) * K].ravel(order="F"),
                                            s.mask[:, b * K:(b + 1) * K].ravel(order="F")]
                                           + ([s.amask[:, b]] if free else [])
                                           + ([s.hyb[:, b]] if self.hybrid else [])))
        return np.array(cols).T

    def _build(self, series, gap, init, res, n, event=None):
        """The NLP over the records' intervals (again when a hybrid fit's windows change), then, once, the single
        shooting functions."""
        self._blocks = (gap, init, res, n, event)
        self._build_nlp()
        self._build_shooting()

    def _build_nlp(self):
        series, (gap, init, res, n, event) = self.series, self._blocks
        nb_total = sum(s.nb for s in series)
        free = self.input_scale is not None
        self.n_inputs = sum(s.ap.size for s in series) if free else 0
        # a hybrid fit: each record's switching times (one fixed time where a record has none), after the inputs
        self.n_tau = sum(max(s.n_events, 1) for s in series) if self.hybrid else 0
        nw = n + 6 * nb_total + self.n_inputs + self.n_tau
        self.nw = nw
        w = ca.MX.sym("w", nw)
        p = ca.MX.sym("p", self.p_rows * nb_total)
        Q = ca.reshape(p, self.p_rows, nb_total)
        lam_f = ca.MX.sym("lam_f")
        node = lambda b: list(range(n + 6 * b, n + 6 * b + 6))  # noqa: E731
        # instances: (function, var indices, parameter column, the constraint row of each instance or None: its own)
        init_idx, init_col, gap_idx, gap_col, res_idx, res_col = [], [], [], [], [], []
        ev_idx, ev_col, ev_row = [], [], []
        b0, a0, tau0, ev0 = 0, n + 6 * nb_total, n + 6 * nb_total + self.n_inputs, 0
        for s in series:
            init_idx.append(list(range(n)) + node(b0))
            init_col.append(b0)
            for b in range(b0, b0 + s.nb):
                inp = ((a0 + s.windows[:, b - b0]).tolist() if free else []) + (
                    [tau0 + int(s.slot[b - b0])] if self.hybrid else [])
                res_idx.append(list(range(n)) + node(b) + inp)
                res_col.append(b)
                if b < b0 + s.nb - 1:
                    gap_idx.append(list(range(n)) + node(b) + node(b + 1) + inp)
                    gap_col.append(b)
                if self.hybrid and s.n_events:  # its part of its window's switching condition
                    ev_idx.append(res_idx[-1])
                    ev_col.append(b)
                    ev_row.append(ev0 + int(s.slot[b - b0]))
            b0 += s.nb
            a0 += s.ap.size if free else 0
            if self.hybrid:
                tau0 += max(s.n_events, 1)
                ev0 += s.n_events
        cons = [(init, np.array(init_idx).T, init_col, None)]
        if gap_idx:
            cons.append((gap, np.array(gap_idx).T, gap_col, None))
        if ev_idx:  # each switch's condition: the sum of its window's intervals' parts (one holds the switch)
            cons.append((event, np.array(ev_idx).T, ev_col, np.array(ev_row)))
        ng = sum(fun.size1_out(0) * idx.shape[1] if target is None else int(target.max()) + 1
                 for fun, idx, _, target in cons)
        self.n_eq, order = ng, self._order()
        ng += len(order)

        lam_g = ca.MX.sym("lam_g", ng)
        g_parts, j_vals, j_rows, j_cols, h_vals, h_rows, h_cols = [], [], [], [], [], [], []
        row0 = 0

        def local(fun, nv):
            vs, qs = ca.SX.sym("v", nv), ca.SX.sym("q", self.p_rows)
            return vs, qs, fun(vs, qs)

        for fun, idx, col, target in cons:
            nv, m = idx.shape
            rows = fun.size1_out(0)
            V = ca.reshape(w[idx.ravel(order="F").tolist()], nv, m)
            Qb = Q[:, col]
            inst = np.arange(m)
            first = row0 + (inst * rows if target is None else target)  # each instance's first row
            out = ca.vec(_map(fun, m)(V, Qb))
            size = rows * m if target is None else int(target.max()) + 1
            if target is not None:  # the instances' parts summed onto their rows
                out = ca.mtimes(ca.DM(ca.Sparsity.triplet(size, m, target.tolist(), inst.tolist()), 1.0), out)
            g_parts.append(out)
            vs, qs, gs = local(fun, nv)
            jac = self._fast(ca.Function("jac_" + fun.name(), [vs, qs], [ca.jacobian(gs, vs)]))
            jr, jc = jac.sparsity_out(0).get_triplet()
            j_vals.append(ca.vec(_map(jac, m)(V, Qb).nz[:]))
            j_rows.append((first[:, None] + np.asarray(jr)[None, :]).ravel())
            j_cols.append(idx[np.asarray(jc, dtype=int)[None, :].repeat(m, 0), inst[:, None]].ravel())
            if self.hessian == "exact":
                ls = ca.SX.sym("lam", rows)
                hess = self._fast(ca.Function("hess_" + fun.name(), [vs, qs, ls], [ca.triu(ca.hessian(ca.dot(ls, gs), vs)[0])]))
                hr, hc = hess.sparsity_out(0).get_triplet()
                L = ca.reshape(lam_g[(first[None, :] + np.arange(rows)[:, None]).ravel(order="F").tolist()], rows, m)
                h_vals.append(ca.vec(_map(hess, m)(V, Qb, L).nz[:]))
                h_rows.append(idx[np.asarray(hr, dtype=int)[None, :].repeat(m, 0), inst[:, None]].ravel())
                h_cols.append(idx[np.asarray(hc, dtype=int)[None, :].repeat(m, 0), inst[:, None]].ravel())
            row0 += size
        # a static resistance at least the kinetic one, in every record (rows >= their constant's negative)
        self.order_lb = np.array([-c for _, c in order])
        for k, (d, _) in enumerate(order):
            cols = np.flatnonzero(d)
            g_parts.append(ca.dot(ca.DM(d[cols]), w[cols.tolist()]))
            j_vals.append(ca.MX(ca.DM(d[cols])))
            j_rows.append(np.full(cols.size, self.n_eq + k))
            j_cols.append(cols)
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
        self._jac_g, self._hess_lag, self._grad_f, self.n_g = opts["jac_g"], opts["hess_lag"], opts["grad_f"], ng
        self.n_nodes = [s.nb for s in series]
        self.n_meas = max(sum(float(s.mask.sum()) for s in series), 1.0)

    def _order(self) -> list:
        """The rows (d over theta, constant c) of f_static - f0 = c + d @ theta >= 0, one per distinct pair in the
        records where theta moves it (a hybrid fit's): below f0, a log that stops breaks away again at once."""
        if not self.hybrid:
            return []
        rows = []
        for m in self.maps:
            j, j0 = m.names.index("f_static"), m.names.index("f0")
            d = np.zeros(self.nw)
            d[:self.n_theta] = m.select[j] - m.select[j0]
            row = (d, float(m.base[j] - m.base[j0]))
            if np.any(d) and not any(np.array_equal(d, r[0]) and row[1] == r[1] for r in rows):
                rows.append(row)
        return rows

    def _build_shooting(self):
        """Single shooting from the initial state: the states of a guess, the outputs and the Jacobian in theta,
        with the input samples (every record's ``ap`` in a row) an argument, the measured or estimated ones; a
        hybrid fit's intervals' modes and switching times too."""
        series, n = self.series, self.n_theta
        nb_total = sum(s.nb for s in series)
        theta, W = ca.MX.sym("theta", n), ca.MX.sym("W", len(self.channels))
        self.a_measured = np.concatenate([s.ap for s in series])
        A = ca.MX.sym("a", self.a_measured.size)
        modes = [ca.MX.sym("h", HYB_ROWS, nb_total), ca.MX.sym("tau", 1, nb_total)] if self.hybrid else []
        chained, predicted, starts, at, b0 = [], [], [], 0, 0
        for s, m in zip(series, self.maps):
            P = m.vector(theta)
            x0 = initial_state(P, self.slack)
            As = ca.reshape(A[(at + s.windows.ravel(order="F")).tolist()], s.windows.shape[0], s.nb)
            at += s.ap.size
            own = [M[:, b0:b0 + s.nb] for M in modes]
            b0 += s.nb
            xs, ys = self.block.mapaccum(s.nb)(x0, s.t, s.dte, As, s.u, ca.repmat(P, 1, s.nb), *own)[:2]
            starts.append(ca.horzcat(x0, xs[:, :-1]))
            predicted.append(ys)
            chained.append(ca.vec((ys - s.y) * s.mask * ca.repmat(W, 1, ys.shape[1])))
        r = ca.vertcat(*chained)
        Jr = interrupts.interruptible(ca.jacobian, r, theta)
        self.shooting = ca.Function("shooting", [theta, W, A] + modes, [r, Jr])
        self.predict = ca.Function("predict", [theta, A] + modes, predicted)
        self.nodes = ca.Function("nodes", [theta, A] + modes, [ca.horzcat(*starts)])
        #: whether any measured channel depends on each estimated scalar at all (structurally)
        col = Jr.sparsity().colind()
        self.depends = [bool(col[i + 1] > col[i]) for i in range(n)]

    def _modes(self) -> list:
        """The hybrid shooting functions' last arguments: the intervals' modes and switching times (none for a
        fit of the paper's model)."""
        if not self.hybrid:
            return []
        taus = np.concatenate([self.tau[o + s.slot] for s, o in zip(self.series, self._tau_offsets())])
        return [ca.DM(np.hstack([s.hyb for s in self.series])), ca.DM(taus[None, :])]

    def _tau_offsets(self) -> list:
        return list(np.cumsum([0] + [max(s.n_events, 1) for s in self.series])[:-1])

    def set_modes(self, seqs: list) -> None:
        """A hybrid fit's modes from every record's ``ModeSequence``: its intervals' windows, modes and switching
        times; the NLP is built again where the windows moved."""
        K = self.series[0].t.shape[0]
        before = [(None if s.slot is None else s.slot.copy(), s.n_events) for s in self.series]
        taus, lo, hi = [], [], []
        for s, q in zip(self.series, seqs):
            s.hyb, s.slot, tau, l_, h_ = q.layout(K, s.nb, max(1, int(round(REACH_S / np.median(s.dt[s.dt > 0])))))
            s.n_events = len(q.events)
            taus.append(tau)
            lo.append(l_)
            hi.append(h_)
        self.tau, self.tau_lo, self.tau_hi = np.concatenate(taus), np.concatenate(lo), np.concatenate(hi)
        if hasattr(self, "solver") and any(b[0] is None or b[1] != s.n_events or not np.array_equal(b[0], s.slot)
                                           for b, s in zip(before, self.series)):
            self._build_nlp()

    def solve(self, theta0, lo, hi, sigma_inv, warm=None) -> tuple[Estimate, np.ndarray]:
        """Solve from ``theta0`` (scaled) within [lo, hi]; ``sigma_inv``: the channels' weights, then the input's
        where it is estimated. ``warm``: the last solve's other variables (nodes, inputs, switching times), else
        the nodes from single shooting, the measured inputs and the times set. Returns (estimate, its other
        variables)."""
        theta0 = np.asarray(theta0, dtype=float)
        if warm is None:
            S0 = np.asarray(self.nodes(theta0, self.a_measured, *self._modes())) / self.x_scale[:, None]
            warm = np.concatenate([S0.T.ravel(), np.zeros(self.n_inputs), self.tau if self.hybrid else []])
        lbx, ubx = np.full(warm.size, -np.inf), np.full(warm.size, np.inf)
        if self.hybrid:  # a switch stays in its window
            lbx[-self.n_tau:], ubx[-self.n_tau:] = self.tau_lo, self.tau_hi
        interrupts.check()
        t0, began = time.perf_counter(), time.monotonic()
        lbg, ubg = np.zeros(self.n_g), np.zeros(self.n_g)
        lbg[self.n_eq:], ubg[self.n_eq:] = self.order_lb, np.inf
        sol = self.solver(x0=np.concatenate([theta0, warm]), p=self._parameters(sigma_inv),
                          lbx=np.concatenate([lo, lbx]), ubx=np.concatenate([hi, ubx]), lbg=lbg, ubg=ubg)
        seconds = time.perf_counter() - t0
        interrupts.since(began)  # CasADi took an interrupt inside Ipopt for an exception: it is the user's
        st = self.solver.stats()
        x = np.asarray(sol["x"]).ravel()
        end = self.nw - self.n_tau
        inputs = self.a_measured + x[end - self.n_inputs:end] * self.input_scale if self.n_inputs else None
        if self.hybrid:
            self.tau = x[end:].copy()
        return Estimate(x[:self.n_theta], st["return_status"], int(st["iter_count"]), bool(st["success"]),
                        seconds, inputs, float(sol["f"])), x[self.n_theta:]

    def _parameters(self, sigma_inv) -> np.ndarray:
        """The NLP's parameter vector for the weights ``sigma_inv``: the objective per measured sample (weights
        over sqrt(samples)), since a plain sum of squares of that size has a gradient of rounding size ~1e-3 at
        the optimum, more than Ipopt's absolute tolerances."""
        per = 1.0 / math.sqrt(self.n_meas)
        return self._columns(np.asarray(sigma_inv, dtype=float) * per).ravel(order="F")

    def on_order(self, theta, warm, sigma_inv) -> np.ndarray:
        """The order rows (``_order``) on their bound at (theta, warm): f_static within ``ORDER_ACTIVE`` of f0."""
        g, _ = self._jac_g(np.concatenate([theta, warm]), self._parameters(sigma_inv))
        return self._on_order(g)

    def _on_order(self, g) -> np.ndarray:
        """``on_order`` of the constraint values g."""
        return np.flatnonzero(np.asarray(g).ravel()[self.n_eq:] - self.order_lb <= ORDER_ACTIVE)

    def _kkt(self, theta, warm, sigma_inv, fixed) -> tuple:
        """(Gauss-Newton Hessian, constraint Jacobian with rows holding the ``fixed`` parameters, objective
        gradient, held indices) at (theta, warm)."""
        x = np.concatenate([theta, warm])
        P = self._parameters(sigma_inv)
        g, C = self._jac_g(x, P)
        # the order rows that hold with room are no constraints here; one on its bound holds
        active = self._on_order(g)
        C = C[list(range(self.n_eq)) + (self.n_eq + active).tolist(), :]
        H = self._hess_lag(x, P, 1.0, np.zeros(self.n_g))
        H = H + H.T - ca.diag(ca.diag(H))
        if self.hybrid:  # a switch's condition reads every interval of its window, but only the one holding the
            # switch has nonzero derivatives: dense rows of structural zeros would fill the factors in
            H, C = ca.sparsify(H), ca.sparsify(C)
        held = [k for k in range(self.n_theta) if fixed[k]]
        if held:
            C = ca.vertcat(C, ca.DM(ca.Sparsity.triplet(len(held), self.nw, list(range(len(held))), held),
                                    np.ones(len(held))))
        return H, C, np.asarray(self._grad_f(x, P)[1]).ravel(), held

    def covariance(self, theta, warm, sigma_inv, fixed, step: bool = False):
        """The Gauss-Newton covariance of the scaled parameters at the solution (theta, warm) for the weights
        ``sigma_inv`` (the noise levels'), the nodes, estimated inputs and switching times eliminated under the
        constraints: the parameters' block of the inverse of the sparse KKT matrix. ``fixed``: parameters held
        at their guess (rows and columns of NaN). ``step``: also the parameters' part of the Gauss-Newton step
        there (scaled), the check of a solution whose single-shooting Jacobian leaves out the switching times."""
        H, C, grad, held = self._kkt(theta, warm, sigma_inv, fixed)
        n = self.n_theta
        rhs = np.zeros((self.nw, n + int(step)))
        rhs[:n, :n] = np.eye(n)
        if step:
            rhs[:, n] = -grad
        X = _kkt_solve(H, C, rhs)[:n, :]
        cov = X[:, :n] / self.n_meas  # the objective's weights carry 1/sqrt(samples)
        cov[held, :] = np.nan
        cov[:, held] = np.nan
        return (cov, X[:, n]) if step else cov

    def residuals(self, theta, sigma_inv, inputs=None) -> tuple[np.ndarray, np.ndarray]:
        """(weighted residuals of the channels, their Jacobian in the scaled parameters), by single shooting
        from the initial state on the measured inputs or ``inputs``; padding and missing samples give 0."""
        A = self.a_measured if inputs is None else inputs
        r, J = self.shooting(theta, np.asarray(sigma_inv)[:len(self.channels)], A, *self._modes())
        r, J = np.asarray(r).ravel(), np.asarray(J)
        interrupts.check()  # a CasADi call or its conversion to numpy can swallow an interrupt
        return r, J

    def outputs(self, theta, inputs=None) -> list:
        """Per record, the model's channels [n_ch x samples] at the grid's samples, by single shooting on the
        measured inputs or ``inputs``."""
        A = self.a_measured if inputs is None else inputs
        out = [np.asarray(y) for y in self.predict.call([ca.DM(theta), ca.DM(A)] + self._modes())]
        interrupts.check()  # a CasADi call or its conversion to numpy can swallow an interrupt
        return out

    def split(self, inputs) -> list:
        """Every record's part of an input vector (``Series.ap`` each)."""
        at = np.cumsum([0] + [s.ap.size for s in self.series])
        return [np.asarray(inputs)[a:b] for a, b in zip(at[:-1], at[1:])]


ROOT_SHARE = 1e-12  # width of the final bracket of a switching time, as a share of its sample interval
REACH_S = 0.05      # a solve moves a switch by this much at most [s]


@dataclass
class Switch:
    """A mode switch inside sample interval ``k`` of a record's grid, at share ``share`` of it."""

    k: int
    share: float
    before: tuple        # (rope, log)
    after: tuple
    weights: np.ndarray  # of the ``GUARDS`` in its condition (one nonzero: 1/the guard's scale)

    @property
    def tau(self) -> float:
        """The switch's time in samples of the record."""
        return self.k + self.share

    def same(self, other: "Switch") -> bool:
        return self.before == other.before and self.after == other.after and np.array_equal(self.weights,
                                                                                             other.weights)


@dataclass
class ModeSequence:
    """One record's modes on its grid, as the fit's own intervals switch them (``hybrid_modes``)."""

    mode0: tuple          # the mode at rest at t = 0
    events: list          # Switch, in time order
    nodes: np.ndarray     # 6 x nb: the state at each shooting interval's first sample
    times: np.ndarray     # the grid's sample times [s] that open an interval (padding excluded)
    steps: np.ndarray     # their intervals' lengths [s]

    @property
    def intervals(self) -> int:
        return self.times.size

    def switching(self) -> list:
        """(time [s], mode before, mode after) of each switch."""
        return [(float(self.times[e.k] + e.share * self.steps[e.k]), e.before, e.after) for e in self.events]

    def holds(self, taus) -> bool:
        """Whether switching times ``taus`` [samples] put these switches in the same sample intervals."""
        return len(taus) == len(self.events) and all(e.k == int(math.floor(t)) for e, t in zip(self.events, taus))

    def same_kinds(self, other: "ModeSequence") -> bool:
        return len(self.events) == len(other.events) and all(a.same(b) for a, b in zip(self.events, other.events))

    def layout(self, K: int, nb: int, reach: int) -> tuple:
        """(mode data HYB_ROWS x nb, each interval's switch (its window's), the switching times [samples], their
        lower and upper bounds): the shooting intervals shared out among the switches, each interval to the
        nearest switch by interval (a window), a switch free in its window up to ``reach`` samples from where it
        was found."""
        E = len(self.events)
        hyb, slot = np.zeros((HYB_ROWS, nb)), np.zeros(nb, dtype=int)
        hyb[6] = np.arange(nb) * K
        if E == 0:
            flags = np.array(FLAGS[self.mode0])[:, None]
            hyb[:3], hyb[3:6] = flags, flags
            return hyb, slot, np.zeros(1), np.zeros(1), np.zeros(1)
        blocks = [e.k // K for e in self.events]
        for a, b, e in zip(blocks, blocks[1:], self.events[1:]):
            if b <= a:
                raise NumericalFailure(f"two mode switches within one shooting interval of {K} samples, at sample "
                                       f"{e.k} (the rope or the log chatters there): the fit cannot place them")
        starts = [0] + [(a + b + 1) // 2 for a, b in zip(blocks, blocks[1:])] + [nb]
        lo, hi = np.zeros(E), np.zeros(E)
        for i, e in enumerate(self.events):
            cols = slice(starts[i], starts[i + 1])
            hyb[:3, cols] = np.array(FLAGS[e.before])[:, None]
            hyb[3:6, cols] = np.array(FLAGS[e.after])[:, None]
            hyb[7:, cols] = e.weights[:, None]
            slot[cols] = i
            # a switch stays within ``reach`` samples of where it was found: further off, its condition can have
            # other roots (a tension that rises through the breakaway force again after the snap)
            lo[i] = max(starts[i] * K, e.k - reach)
            hi[i] = min(starts[i + 1] * K, self.intervals, e.k + 1 + reach) - 1e-9
        return hyb, slot, np.array([e.tau for e in self.events]), lo, hi


def guard_function(hybrid_block: ca.Function) -> ca.Function:
    """(q, P, taut) -> the ``GUARDS`` at state q of a mode whose rope is ``taut``, for the vector of
    ``hybrid_block``'s parameters."""
    q, P, taut = ca.SX.sym("q", 6), ca.SX.sym("P", hybrid_block.size1_in(5)), ca.SX.sym("taut")
    return ca.Function("fit_guards", [q, P, taut], [guard_vector(symbolic(P, True), q, taut)])


def hybrid_modes(step: ca.Function, guards: ca.Function, P, x0, s: Series, inputs, unilateral: bool,
                 scales) -> ModeSequence:
    """Record ``s`` simulated by the fit's own RK4 intervals (``step``: ``block_function(..., K=1,
    hybrid=True)``) from x0 under the parameters P and the input samples ``inputs`` (its ``ap``), switching
    modes where ``switch_rules`` say: a guard's root inside a sample interval found by bisection on the share
    before it. ``scales``: each guard's size, so that its condition is of order one."""
    K, nb = s.t.shape
    t, dt, n = s.t.ravel(order="F"), s.dt.ravel(order="F"), K * nb
    nodes, events = np.zeros((6, nb)), []
    P, scales = ca.DM(P), np.asarray(scales, dtype=float)
    x = np.asarray(x0, dtype=float).ravel()

    def G(q, taut):  # the guards over their scales
        return np.asarray(guards(q, P, taut)).ravel() / scales

    def at_rest(q, rope):
        g = G(q, FLAGS[(rope, "stuck")][0])
        return "forward" if g[3] > 0 else "backward" if g[4] > 0 else "stuck"

    g0 = G(x, 1.0)
    rope = "taut" if not unilateral or (g0[1] > 0 and g0[2] > 0) else "slack"
    mode = mode0 = (rope, at_rest(x, rope))
    none = np.zeros(len(GUARDS))
    for j in range(n):
        if j % K == 0:
            nodes[:, j // K] = x
            interrupts.check()
        if dt[j] <= 0:  # padding
            continue
        fb = np.array(FLAGS[mode])
        args = (t[j], *s.around(j, inputs), s.u[:, j], P)
        rules = switch_rules(mode, unilateral)

        def worst(g):
            return max(min(g[i] for i in idx) for idx, _ in rules)

        xf = np.asarray(step(x, *args, np.concatenate([fb, fb, [0.0], none]), 1.0)[0]).ravel()
        if worst(G(xf, fb[0])) <= 0:
            x = xf
            continue

        def state(share):
            return np.asarray(step(x, *args, np.concatenate([fb, fb, [0.0], none]), share)[3]).ravel()

        lo, hi = 0.0, 1.0
        if worst(G(x, fb[0])) > 0:  # switched at the sample already
            hi = 0.0
        while hi - lo > ROOT_SHARE:
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if worst(G(state(mid), fb[0])) > 0 else (mid, hi)
        hi = min(hi, 1.0 - 1e-15)  # inside its interval: a share of 1 is the next interval's start
        xe = state(hi)
        g = G(xe, fb[0])
        k = int(np.argmax([min(g[i] for i in idx) for idx, _ in rules]))
        idx, target = rules[k]
        which = idx[int(np.argmin([g[i] for i in idx]))]
        if target[1] == "stop":
            q = xe.copy()
            q[5] = 0.0
            target = (target[0], at_rest(q, target[0]))
        w = none.copy()
        w[which] = 1.0 / scales[which]
        x = np.asarray(step(x, *args, np.concatenate([fb, FLAGS[target], [0.0], w]), hi)[0]).ravel()
        events.append(Switch(j, hi, mode, target, w))
        mode = target
    real = dt > 0
    return ModeSequence(mode0, events, nodes, t[real], dt[real])
