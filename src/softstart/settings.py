"""Frozen settings of the optimal start and of the studies, checked where they are made.

Times in s, torques in N*m, rates in N*m/s; loads are keyed by ``LOADS``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

MAX_START_S = 100.0  # longest start the optimiser is asked for, and the longest a file may ask for [s]


def _default_weights():
    return {"rope_tension_N": 1.0, "boom_force_N": 1.0, "drive_torque_Nm": 0.0}


@dataclass(frozen=True)
class StartSettings:
    """Optimal start: objective, duration T [s], N intervals of M steps, limits."""

    objective: str = "minmax"
    T: float = 1.0
    N: int = 100
    M: int = 4
    weights: dict = field(default_factory=_default_weights)
    caps: dict = field(default_factory=dict)
    torque_min: float = 0.0
    torque_rate_max: float = 2.0e3
    settle_window: float = 3.0
    export_period: float = 0.01
    breakpoints: int = 8


@dataclass(frozen=True)
class ParetoSettings:
    """The Pareto front: min-max starts at ``points`` start times from T_min to T_max [s]."""

    T_min: float = 0.5
    T_max: float = 3.0
    points: int = 40
