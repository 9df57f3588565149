"""The system's modes: the model linearised about its exact steady state.

Two linearisations: with the torque held at r*S_st (``torque_held``, as while a
profile is played) and with the motor characteristic's slope (``characteristic``,
after the handover). Each oscillatory mode is a complex pair: natural frequency
omega_n = |lambda| [rad/s], damping ratio zeta = -Re(lambda)/|lambda|, damped
frequency |Im(lambda)|; a real pole is a first-order mode (time constant
-1/lambda [s]); the zero pole of the torque-held chain (drum and log moving
together) is the rigid-body mode. Mode shapes are the eigenvector's
displacements in metres (drum as rope length r*beta, boom deflection u, log
travel x), normalised to the largest, and each mode is named by its dominant
coordinates.
"""

from __future__ import annotations

import copy
import functools
import math

import casadi as ca
import numpy as np

from . import interrupts, model
from .parameters import Parameters

COORDINATES = ("drum_m", "boom_m", "log_m")  # r*beta, u, x
RIGID_TOL = 1e-6  # |lambda| below this share of the fastest |lambda| is the rigid-body mode


def steady_state_vector(p: Parameters) -> np.ndarray:
    """[beta, u, x, beta_dot, u_dot, x_dot] of the steady state (x = 0 and beta from the stretch)."""
    ss = p.steady
    return np.array([ss["rope_stretch_m"] / p.r, ss["boom_deflection_m"], 0.0, ss["drum_speed_rad_s"], 0.0,
                     ss["log_speed_m_s"]])


def jacobian(p: Parameters, closed_loop: bool) -> np.ndarray:
    """A = d(dq/dt)/dq at the steady state; ``closed_loop``: the characteristic drives the drum."""
    q = ca.SX.sym("q", 6)
    M = p.motor_drum_torque(q[3]) if closed_loop else p.steady["drive_torque_Nm"]
    A = ca.Function("A", [q], [ca.jacobian(model.ode(p, q, M), q)])
    interrupts.check()  # CasADi's argument conversions swallow an interrupt that lands in them
    return np.array(A(steady_state_vector(p)))


def fastest_mode(p: Parameters, closed_loop: bool) -> float:
    """Largest |eigenvalue| [1/s] of the dynamics linearised at the steady state.

    ``closed_loop=False``: the torque is an input (as during a profile); ``True``: the
    motor characteristic drives the drum (after the handover), which adds the fast real
    pole of its slope.
    """
    return float(np.max(np.abs(np.linalg.eigvals(jacobian(p, closed_loop)))))


def input_vector(p: Parameters) -> np.ndarray:
    """B = d(dq/dt)/dM with the torque held: the drum torque enters the drum equation only."""
    return np.array([0.0, 0.0, 0.0, 1.0 / p.J, 0.0, 0.0])


def _name(shape: dict) -> str:
    big = [k for k, v in shape.items() if abs(v) >= 0.1]
    if big == ["boom_m"]:
        return "boom"
    if "boom_m" in big and len(big) > 1:
        return "drum-rope-log with boom" if abs(shape["boom_m"]) < 1.0 else "boom with drum-rope-log"
    return "drum-rope-log"


def analyse(A: np.ndarray, p: Parameters) -> list[dict]:
    """Modes of the linear system ``A``, slowest first; pairs counted once."""
    lam, V = np.linalg.eig(A)
    out, rigid = [], False
    for i in np.argsort(np.abs(lam), kind="stable"):
        lm = lam[i]
        if lm.imag < 0:
            continue  # the conjugate of a listed pair
        if abs(lm) < RIGID_TOL * np.max(np.abs(lam)):
            if rigid:
                continue  # the rigid-body mode's second (velocity) pole
            rigid = True
        disp = V[:3, i] * np.array([p.r, 1.0, 1.0])
        disp = disp / disp[np.argmax(np.abs(disp))]
        shape = {k: float(np.real(d)) for k, d in zip(COORDINATES, disp)}
        mag = float(abs(lm))
        if rigid and abs(lm) < RIGID_TOL * np.max(np.abs(lam)):
            out.append({"kind": "rigid", "dominant": "drum and log together", "shape": shape})
        elif abs(lm.imag) > 1e-9 * mag:
            out.append({"kind": "oscillatory", "omega_n_rad_s": mag, "f_n_Hz": mag / (2 * math.pi),
                        "damping_ratio": float(-lm.real / mag), "omega_d_rad_s": float(abs(lm.imag)),
                        "dominant": _name(shape), "shape": shape})
        else:
            out.append({"kind": "real", "pole_per_s": float(lm.real), "time_constant_s": float(-1.0 / lm.real),
                        "dominant": _name(shape), "shape": shape})
    return out


def modes(p: Parameters) -> dict:
    """The ``"modes"`` block: both linearisations, each a list of modes (computed once per parameter set)."""
    return copy.deepcopy(_modes(p))


@functools.lru_cache(maxsize=64)
def _modes(p: Parameters) -> dict:
    return {"about": "linearised about the exact steady state; omega_n = |lambda|, "
                     "zeta = -Re(lambda)/|lambda|; shapes in metres (r*beta, u, x), largest = 1",
            "torque_held": analyse(jacobian(p, closed_loop=False), p),
            "characteristic": analyse(jacobian(p, closed_loop=True), p)}


def dominant_mode(p: Parameters) -> dict:
    """The mode an input shaper is designed on: the slowest oscillatory drum-rope-log mode under the
    characteristic (every start ends under it, and the abrupt start rings at it)."""
    osc = [m for m in analyse(jacobian(p, closed_loop=True), p) if m["kind"] == "oscillatory"]
    chain = [m for m in osc if m["dominant"].startswith("drum-rope-log")]
    return (chain or osc)[0]
