"""A proportional-valve ramp: the torque limit rises linearly, then the characteristic."""

from __future__ import annotations

from .profile import TorqueProfile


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
