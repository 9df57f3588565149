"""The abrupt start: the hydraulic motor's own characteristic from t = 0."""

from __future__ import annotations

from .base import CASADI, DriveLaw, register


class AbruptStart(DriveLaw):
    """M = M(beta_dot), eq. (14): full starting torque M_p*i_w*eta at once."""

    name = "abrupt"

    def torque(self, p, t, q, u, ops=CASADI):
        return p.motor_drum_torque(q[3])

    def describe(self) -> str:
        return "abrupt start: motor characteristic from t = 0 (eq. 14)"


register("abrupt", lambda problem, T: AbruptStart(), {}, "the paper's start: the motor characteristic from t = 0")
