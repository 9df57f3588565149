"""A command held constant over each cycle of a sampled controller, then min(command, characteristic).

What a drive that runs a feedback law gives its valve: the command computed once a cycle, held over it.
A feedback law's trajectory (``simulation.closed_loop.ClosedLoopSimulator``) is that of the command it held.
"""

from __future__ import annotations

import numpy as np

from .base import CASADI, DriveLaw


class HeldCommand(DriveLaw):
    """Drum torque min(commands_Nm[k], M(beta_dot)) on [times_s[k], times_s[k+1]); the last held on."""

    name = "held"
    n_u = 1

    def __init__(self, times_s, commands_Nm, description: str = "held command"):
        self.times = np.asarray(times_s, dtype=float)
        self.commands = np.asarray(commands_Nm, dtype=float)
        if self.times.ndim != 1 or self.times.shape != self.commands.shape or np.any(np.diff(self.times) <= 0):
            raise ValueError("a held command needs matching 1-D times (strictly increasing) and commands")
        self.description = description

    def torque(self, p, t, q, u, ops=CASADI):
        return ops.fmin(u[0], p.motor_drum_torque(q[3]))

    def segments(self):
        return [(float(t), [float(u)]) for t, u in zip(self.times, self.commands)]

    def describe(self) -> str:
        return self.description
