"""Start-up laws for the winch drive, registered by name.

A law gives the drum torque [N*m] as a CasADi expression of time, state and a
per-segment parameter vector ``u``, and the segments on which ``u`` is constant
(their start times are the law's breakpoints, where the integrator restarts).
"""

from __future__ import annotations

from .base import DriveLaw
from .abrupt import AbruptStart
from .profile import TorqueProfile
from .ramps import LinearRamp

DRIVES: dict[str, type[DriveLaw]] = {law.name: law for law in (AbruptStart, LinearRamp, TorqueProfile)}

__all__ = ["DRIVES", "DriveLaw", "AbruptStart", "LinearRamp", "TorqueProfile"]
