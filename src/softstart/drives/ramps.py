"""Ramps of the torque limit: linear (a proportional-valve ramp), jerk-limited (s-curve), first-order lag.

Each rises from the holding torque r*S_k0 to the motor's starting torque
M(0) = M_p*i_w*eta at the drum; the motor gives the smaller of the limit and
its characteristic, and its characteristic alone after the ramp.
"""

from __future__ import annotations

from .base import CASADI, DriveLaw, Option, register
from .profile import TorqueProfile


def _ends(problem) -> tuple[float, float]:
    """(holding torque r*S_k0, starting torque M(0)) at the drum [N*m]."""
    p = problem.params
    return p.r * p.S_initial, p.motor_drum_torque(0.0)


class LinearRamp(TorqueProfile):
    """Torque limit from ``start_Nm`` at t = 0 to ``end_Nm`` at ``T_s`` [s], linearly.

    What a ramped pressure-relief setpoint does: the motor gives the smaller of
    the limit and its characteristic, and its characteristic alone after T.
    """

    name = "ramp"

    def __init__(self, T_s: float, start_Nm: float, end_Nm: float):
        super().__init__([0.0, T_s], [start_Nm, end_Nm])

    def describe(self) -> str:
        return (f"linear torque ramp from {self.torques[0]:.6g} to {self.torques[1]:.6g} N*m over "
                f"{self.T:g} s, then motor characteristic")


class SCurve(TorqueProfile):
    """Jerk-limited ramp of the limit over T [s]: constant jerk for ``rounding*T/2`` at each end, linear between."""

    name = "s-curve"

    def __init__(self, T_s: float, start_Nm: float, end_Nm: float, rounding: float):
        Tj = 0.5 * rounding * T_s
        rate = (end_Nm - start_Nm) / (T_s - Tj)  # the largest rate, in the linear middle
        j = rate / Tj
        t = [0.0, Tj, T_s - Tj, T_s]
        M = [start_Nm, start_Nm + 0.5 * j * Tj ** 2, end_Nm - 0.5 * j * Tj ** 2, end_Nm]
        curvature = [0.5 * j, 0.0, -0.5 * j]
        if rounding >= 1.0:  # no linear middle
            t, M, curvature = [t[0], t[1], t[3]], [M[0], M[1], M[3]], [0.5 * j, -0.5 * j]
        super().__init__(t, M, curvature)
        self.rounding = rounding

    def describe(self) -> str:
        return (f"s-curve (jerk-limited) torque ramp from {self.torques[0]:.6g} to {self.torques[-1]:.6g} N*m "
                f"over {self.T:g} s, corners {100 * self.rounding:g}% of it, then motor characteristic")


class ExponentialLag(DriveLaw):
    """Torque limit M_end + (M_0 - M_end)*exp(-t/tau): a first-order lag of the setpoint [N*m, s]."""

    name = "exponential"
    n_u = 4  # [M_0, M_end, tau, -over or 0]: inputs, so that one integrator serves every lag

    def __init__(self, start_Nm: float, end_Nm: float, tau_s: float, over_Nm: float | None = None):
        self.start, self.end, self.tau = float(start_Nm), float(end_Nm), float(tau_s)
        self.over = over_Nm  # None: absolute; else the torques are increments over r*S_k0 minus this

    def torque(self, p, t, q, u, ops=CASADI):
        limit = u[1] + (u[0] - u[1]) * ops.exp(-t / u[2])
        if self.over is not None:
            limit = limit + p.r * p.S_initial + u[3]
        return ops.fmin(limit, p.motor_drum_torque(q[3]))

    def segments(self):
        return [(0.0, [self.start, self.end, self.tau, 0.0 if self.over is None else -float(self.over)])]

    def cache_key(self) -> tuple:
        return super().cache_key() + (self.over is not None,)

    def increment_of(self, p):
        return self if self.over is not None else ExponentialLag(self.start, self.end, self.tau, p.r * p.S_initial)

    def describe(self) -> str:
        return (f"first-order lag of the torque limit from {self.start:.6g} to {self.end:.6g} N*m, "
                f"time constant {self.tau:g} s")


register("linear", lambda problem, T: LinearRamp(T, *_ends(problem)), {},
         "the torque limit ramped linearly from r*S_k0 to M(0) over T: a proportional-valve ramp")
register("s-curve", lambda problem, T, rounding: SCurve(T, *_ends(problem), rounding),
         {"rounding": Option(lambda v: 0 < v <= 1, "a share of T in (0, 1] spent in the two rounded corners",
                             0.5)},
         "a jerk-limited ramp of the limit over T (constant jerk in the corners)")
register("exponential", lambda problem, T, time_constant_s: ExponentialLag(*_ends(problem), time_constant_s),
         {"time_constant_s": Option(lambda v: v > 0, "a positive time constant [s]", lambda problem, T: T / 3)},
         "a first-order lag of the limit, time constant T/3 (95 % at T) unless set")
