"""Lower bounds of the overload factors over a start of duration T, and the shortest T the caps allow."""

from __future__ import annotations

import math

from ..model import LOADS  # noqa: F401  (the keys of every bound)
from ..parameters import Parameters


def lower_bound(p: Parameters, T: float) -> dict[str, float]:
    """Smallest possible overload factor of each load over a start of duration T [s].

    From the log's equation the mean of S over [0, T] is
    cos(alpha)*(F_res + m*v_ss/T); the means of c*delta, of the boom force
    c_n*u and of the drive torque follow from the rope, boom and drum
    equations integrated over [0, T] (rest at 0, steady state at T). No peak
    can lie below its mean.
    """
    ss = p.steady
    mean_S = math.cos(p.alpha) * (p.F_res + p.m * ss["log_speed_m_s"] / T)
    delta0, u0 = p.S_initial / p.c, p.initial_state()[1]
    mean_cdelta = mean_S - p.b * (ss["rope_stretch_m"] - delta0) / T
    mean_boom = math.cos(p.theta) * mean_cdelta - p.b_n * (ss["boom_deflection_m"] - u0) / T
    mean_M = p.J * ss["drum_speed_rad_s"] / T + p.r * mean_S
    return {"drive_torque_Nm": mean_M / ss["drive_torque_Nm"], "rope_tension_N": mean_S / ss["rope_tension_N"],
            "boom_force_N": mean_boom / ss["boom_force_N"]}


def shortest_bound(p: Parameters, caps: dict) -> float:
    """Shortest T [s] the overload caps allow by the lower bound (0 without caps)."""
    T = 0.0
    for n, cap in caps.items():
        lb1 = lower_bound(p, 1.0)[n] - 1.0  # every bound's excess over 1 scales exactly as 1/T
        if cap > 1 and lb1 > 0:
            T = max(T, lb1 / (cap - 1.0))
    return T
