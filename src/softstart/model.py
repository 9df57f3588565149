"""The 3-DOF drum-boom-rope-log model in CasADi symbolics.

State ``q = [beta, u, x, beta_dot, u_dot, x_dot]``: drum angle [rad], boom
deflection at the guide pulley [m], log travel [m] and their rates. The drive
torque at the drum, ``M`` [N*m], is an input, so any start-up law can drive it.

Deviations from the printed eq. (20), each checked by units:

* boom: the paper prints ``c*r*(beta*r - x/cos(alpha))*cos(theta)``; the extra
  ``r`` would make a force into N*m, so it is dropped;
* log: the typeset equation is garbled; the form used follows from the
  potential energy (18) and dissipation (19):
  ``m*x_ddot = S/cos(alpha) - m*g*sin(lambda) - F0`` with the full rope
  tension ``S`` (elastic plus damping);
* the gear ratio printed as ``u`` in eq. (20) is ``i_w``, and the angle printed
  as ``beta = 0.109 rad`` is the rope angle ``alpha``.

The boom enters the rope stretch nowhere in eq. (18), so the rope force acts on
the boom as an external load (the generalised force ``F`` of eq. 16) and the
boom does not act back on the rope.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from .parameters import Parameters

#: the quantities reported in summaries, with their SI units in the names
REPORTED = ("drive_torque_Nm", "rope_tension_N", "boom_force_N", "drum_speed_rad_s",
            "log_speed_m_s", "boom_deflection_m", "boom_speed_m_s", "rope_stretch_m")
#: quantities whose overload factor (peak over exact steady) is a design figure
LOADS = ("drive_torque_Nm", "rope_tension_N", "boom_force_N")

STATE_NAMES = ("beta_rad", "u_m", "x_m", "beta_dot_rad_s", "u_dot_m_s", "x_dot_m_s")

#: output name -> meaning; every name carries its SI unit.
OUTPUT_NAMES = {
    "drive_torque_Nm": "drive torque at the drum M",
    "rope_tension_N": "rope tension S = c*delta + b*delta_dot",
    "boom_force_N": "boom elastic force c_n*u",
    "drum_speed_rad_s": "drum speed beta_dot",
    "log_speed_m_s": "log speed x_dot",
    "boom_deflection_m": "boom deflection at the guide pulley u",
    "boom_speed_m_s": "boom deflection rate u_dot",
    "rope_stretch_m": "rope stretch delta = beta*r - x/cos(alpha)",
    "rope_stretch_rate_m_s": "rope stretch rate delta_dot",
    "drum_angle_rad": "drum angle beta",
    "log_travel_m": "log travel x",
}


def stretch(p, q):
    """Rope stretch delta [m] and its rate [m/s]."""
    ca_ = p.cos_alpha
    return q[0] * p.r - q[2] / ca_, q[3] * p.r - q[5] / ca_


def ode(p, q, M):
    """Right-hand side dq/dt for drum torque ``M`` [N*m]."""
    delta, delta_dot = stretch(p, q)
    S = p.c * delta + p.b * delta_dot
    beta_dd = (M - S * p.r) / p.J
    u_dd = (p.c * delta * p.cos_theta - p.c_n * q[1] - p.b_n * q[4]) / p.m_n
    x_dd = (S / p.cos_alpha - p.F_res) / p.m
    return ca.vertcat(q[3], q[4], q[5], beta_dd, u_dd, x_dd)


def outputs(p, q, M) -> dict:
    """Named outputs (see ``OUTPUT_NAMES``) as expressions of the state and torque."""
    delta, delta_dot = stretch(p, q)
    return {
        "drive_torque_Nm": M,
        "rope_tension_N": p.c * delta + p.b * delta_dot,
        "boom_force_N": p.c_n * q[1],
        "drum_speed_rad_s": q[3],
        "log_speed_m_s": q[5],
        "boom_deflection_m": q[1],
        "boom_speed_m_s": q[4],
        "rope_stretch_m": delta,
        "rope_stretch_rate_m_s": delta_dot,
        "drum_angle_rad": q[0],
        "log_travel_m": q[2],
    }


def power_flows(p: Parameters, q, M) -> dict:
    """Power terms [W] whose time integrals close the energy balance."""
    delta, delta_dot = stretch(p, q)
    return {
        "motor_work_J": M * q[3],
        "rope_dissipation_J": p.b * delta_dot ** 2,
        "resistance_work_J": p.F0 * q[5],
        "boom_input_work_J": p.c * delta * p.cos_theta * q[4],
        "boom_dissipation_J": p.b_n * q[4] ** 2,
    }


def stored_energy(p: Parameters, q) -> dict:
    """Kinetic and potential energy [J] of the drive-rope-log chain and of the boom."""
    delta, _ = stretch(p, q)
    return {
        "chain_kinetic_J": 0.5 * p.J * q[3] ** 2 + 0.5 * p.m * q[5] ** 2,
        "chain_potential_J": 0.5 * p.c * delta ** 2 + p.m * p.g * ca.sin(p.lam) * q[2],
        "boom_kinetic_J": 0.5 * p.m_n * q[4] ** 2,
        "boom_potential_J": 0.5 * p.c_n * q[1] ** 2,
    }


# The modes of the model options (a unilateral rope that goes slack, a log held by static friction): the
# simulator with exact switching (``simulation.switching``) and the multi-phase start (``ocp.phases``) use these.

def rope_loads(p: Parameters, q, rope: str):
    """(S, boom load c*delta*cos(theta) [N], delta [m], delta_dot [m/s]) in a rope mode."""
    delta, delta_dot = stretch(p, q)
    if rope == "slack":
        return 0 * delta, 0 * delta, delta, delta_dot
    return p.c * delta + p.b * delta_dot, p.c * delta * math.cos(p.theta), delta, delta_dot


def rhs(p: Parameters, q, M, mode):
    """dq/dt in ``mode`` = (rope, log) for drum torque M [N*m]."""
    rope, log = mode
    S, boom, _, _ = rope_loads(p, q, rope)
    ca_ = math.cos(p.alpha)
    beta_dd = (M - S * p.r) / p.J
    u_dd = (boom - p.c_n * q[1] - p.b_n * q[4]) / p.m_n
    gravity = p.m * p.g * math.sin(p.lam)
    if log == "stuck":
        x_d, x_dd = 0 * q[5], 0 * q[5]
    else:
        sign = 1.0 if log == "forward" else -1.0
        x_d, x_dd = q[5], (S / ca_ - gravity - sign * p.F0) / p.m
    return ca.vertcat(q[3], q[4], x_d, beta_dd, u_dd, x_dd)


def power(p: Parameters, q, M, mode):
    """Power terms [W] of the energy balance in ``mode``: the rope dissipates (S - c*delta+)*delta_dot, so that
    with its stored c*delta+^2/2 (delta+ = max(delta, 0)) the balance closes in every mode."""
    rope, log = mode
    S, boom, delta, delta_dot = rope_loads(p, q, rope)
    elastic = p.c * delta if rope == "taut" else p.c * ca.fmax(delta, 0)  # a slack rope still unloads its stretch
    moving = 0.0 if log == "stuck" else 1.0
    sign = -1.0 if log == "backward" else 1.0
    return ca.vertcat(M * q[3], (S - elastic) * delta_dot, moving * sign * p.F0 * q[5], boom * q[4],
                      p.b_n * q[4] ** 2)


def state_scales(p: Parameters, T: float) -> np.ndarray:
    """Scales of the 6 states and the drum torque for a start of T [s]: the optimisers (``ocp``, the NMPC of
    ``control``) work on values of order one."""
    ss = p.steady
    w_boom = math.sqrt(p.c_n / p.m_n)
    return np.array([max(1.0, ss["drum_speed_rad_s"] * T), ss["boom_deflection_m"],
                     max(0.1, ss["log_speed_m_s"] * T), ss["drum_speed_rad_s"],
                     ss["boom_deflection_m"] * w_boom, ss["log_speed_m_s"], ss["drive_torque_Nm"]])
