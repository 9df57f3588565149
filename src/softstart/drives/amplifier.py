"""A proportional-valve amplifier card: an initial level and a ramp acting on the command.

The command is a share of the motor characteristic (what the valve passes);
in constant-time mode it rises from the initial level to 100 % in the ramp
time whatever the step. The drum torque is command x M(beta_dot).
"""

from __future__ import annotations

from .base import CASADI, DriveLaw, Option, register


class CharacteristicShare(DriveLaw):
    """Drum torque = share(t) * M(beta_dot); share from ``level`` to 1 linearly over ``ramp_s`` [s]."""

    name = "amplifier"
    n_u = 3  # [share at segment start, share rate [1/s], segment start [s]]

    def __init__(self, level: float, ramp_s: float):
        self.level, self.ramp = float(level), float(ramp_s)

    def torque(self, p, t, q, u, ops=CASADI):
        return (u[0] + u[1] * (t - u[2])) * p.motor_drum_torque(q[3])

    def segments(self):
        return [(0.0, [self.level, (1.0 - self.level) / self.ramp, 0.0]), (self.ramp, [1.0, 0.0, self.ramp])]

    def describe(self) -> str:
        return (f"amplifier card: command {100 * self.level:.4g}% of the motor characteristic, ramped to 100% "
                f"in {self.ramp:g} s (constant time)")


def holding_share(problem, T) -> float:
    """The command that holds the drum at t = 0: r*S_k0 over M(0)."""
    p = problem.params
    return p.r * p.S_initial / p.motor_drum_torque(0.0)


register("amplifier", lambda problem, T, level, ramp_s: CharacteristicShare(level, ramp_s),
         {"level": Option(lambda v: 0 < v < 1, "an initial command share in (0, 1)", holding_share),
          "ramp_s": Option(lambda v: v > 0, "a positive ramp time [s]", lambda problem, T: T)},
         "an amplifier card's level + ramp on the command (a share of the characteristic), constant time")
