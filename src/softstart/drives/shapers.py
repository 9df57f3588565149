"""Input shapers (ZV, ZVD, EI) convolved with the linear ramp of the same T.

Designed on the dominant mode of the modal analysis (``modes.dominant_mode``:
natural frequency omega_n [rad/s], damping ratio zeta). With
K = exp(-zeta*pi/sqrt(1 - zeta^2)) and dt = pi/(omega_n*sqrt(1 - zeta^2))
(Singer and Seering 1990, as in shared/model-notes.md):

- ZV: amplitudes [1, K]/(1 + K) at [0, dt];
- ZVD: [1, 2K, K^2]/(1 + K)^2 at [0, dt, 2 dt];
- EI at tolerable vibration V (undamped form, shared/controller-notes.md):
  [(1 + V)/4, (1 - V)/2, (1 + V)/4] at [0, T_d/2, T_d], T_d = 2 dt.

The shaped limit is sum_i A_i * ramp(t - t_i): piecewise linear, ending at
T + t_last, then the characteristic.
"""

from __future__ import annotations

import math

import numpy as np

from ..modes import dominant_mode
from .base import Option, register
from .profile import TorqueProfile
from .ramps import _ends


def impulses(kind: str, omega_n: float, zeta: float, V: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """(amplitudes, times [s]) of the shaper ``kind`` for a mode omega_n [rad/s], zeta."""
    root = math.sqrt(1.0 - zeta * zeta)
    K = math.exp(-zeta * math.pi / root)
    dt = math.pi / (omega_n * root)
    if kind == "zv":
        return np.array([1.0, K]) / (1 + K), np.array([0.0, dt])
    if kind == "zvd":
        return np.array([1.0, 2 * K, K * K]) / (1 + K) ** 2, np.array([0.0, dt, 2 * dt])
    if kind == "ei":
        return np.array([(1 + V) / 4, (1 - V) / 2, (1 + V) / 4]), np.array([0.0, dt, 2 * dt])
    raise ValueError(f"unknown shaper {kind!r}")


class ShapedRamp(TorqueProfile):
    """The linear ramp of the limit over T [s], convolved with impulses (A_i, t_i)."""

    name = "shaped"

    def __init__(self, kind: str, T_s: float, start_Nm: float, end_Nm: float, A, t_i, mode: dict):
        knots = np.union1d(t_i, np.asarray(t_i) + T_s)
        share = np.array([np.sum(A * np.clip((tk - t_i) / T_s, 0.0, 1.0)) for tk in knots])
        super().__init__(knots, start_Nm + (end_Nm - start_Nm) * share)
        self.kind, self.amplitudes, self.impulse_times, self.mode = kind, np.asarray(A), np.asarray(t_i), mode

    def describe(self) -> str:
        return (f"{self.kind.upper()}-shaped linear torque ramp over {self.T:g} s (shaper on the "
                f"{self.mode['omega_n_rad_s']:.4g} rad/s mode, zeta {self.mode['damping_ratio']:.3g}), "
                "then motor characteristic")


def _make(kind):
    def make(problem, T, **opts):
        mode = dominant_mode(problem.params)
        A, t_i = impulses(kind, mode["omega_n_rad_s"], mode["damping_ratio"], opts.get("vibration", 0.05))
        return ShapedRamp(kind, T, *_ends(problem), A, t_i, mode)
    return make


register("zv", _make("zv"), {}, "the linear ramp of T with a zero-vibration shaper on the dominant mode")
register("zvd", _make("zvd"), {}, "the linear ramp of T with a ZVD shaper on the dominant mode")
register("ei", _make("ei"), {"vibration": Option(lambda v: 0 < v < 1, "a tolerable vibration share in (0, 1)",
                                                 0.05)},
         "the linear ramp of T with an extra-insensitive shaper (5 % vibration) on the dominant mode")
