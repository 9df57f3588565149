"""Frozen settings of the optimal start and of the studies, checked where they are made.

Times in s, torques in N*m, rates in N*m/s; loads are keyed by ``LOADS``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

MAX_START_S = 100.0  # longest start the optimiser is asked for, and the longest a file may ask for [s]
#: hoisting classes' dynamic factor phi_2 = phi_2,min + beta_2*v [m/s] (EN 13001-2 / ISO 8686-1, quoted in
#: shared/controller-notes.md): class -> (phi_2,min [-], beta_2 [s/m])
HOISTING_CLASSES = {"HC1": (1.05, 0.17), "HC2": (1.10, 0.34), "HC3": (1.15, 0.51), "HC4": (1.20, 0.68)}


def phi_2(v: float) -> dict[str, float]:
    """Hoisting classes' dynamic factors at speed v [m/s] (EN 13001-2's phi_2,min and beta_2)."""
    return {hc: lo + beta * v for hc, (lo, beta) in HOISTING_CLASSES.items()}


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
