"""Physical parameters of the crane-winch system, in SI units.

Names follow the paper's nomenclature (Loveikin et al.). This module is the one
place where paper symbols, Python attribute names and problem-file keys are
mapped to each other (``SYMBOLS``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import casadi as ca
import numpy as np

# attribute -> (paper symbol, problem-file key, unit, meaning)
SYMBOLS: dict[str, tuple[str, str, str, str]] = {
    "m": ("m", "log.m_kg", "kg", "log mass"),
    "f0": ("f_0", "log.f0", "1", "log motion resistance coefficient"),
    "g": ("g", "site.g_m_s2", "m/s^2", "gravitational acceleration"),
    "lam": ("lambda", "site.lambda_rad", "rad", "terrain inclination angle"),
    "alpha": ("alpha", "rope.alpha_rad", "rad",
              "rope inclination to the log's direction of motion (printed as beta = 0.109 rad)"),
    "c": ("c", "rope.c_N_per_m", "N/m", "rope stiffness (or E_k*pi*d^2/(4*L_k))"),
    "b": ("b", "rope.b_N_s_per_m", "N*s/m", "rope damping coefficient"),
    "theta": ("theta", "boom.theta_rad", "rad", "angle of the rope force to the boom's deflection direction"),
    "m_n": ("m_n", "boom.m_n_kg", "kg", "boom mass reduced to the guide pulley (or m_c/(2 sin^2(pi a/L)))"),
    "c_n": ("c_n", "boom.c_n_N_per_m", "N/m",
            "boom stiffness reduced to the guide pulley (or pi^4 EI/(2 L^3 sin^2(pi a/L)))"),
    "b_n": ("b_n", "boom.b_n_N_s_per_m", "N*s/m", "boom damping coefficient"),
    "J": ("J", "drive.J_kg_m2", "kg*m^2", "drive inertia reduced to the drum axis"),
    "r": ("r", "drive.r_m", "m", "drum radius"),
    "i_w": ("i_w", "drive.i_w", "1", "winch transmission ratio (printed as u in eq. 20)"),
    "eta": ("eta", "drive.eta", "1", "winch drive efficiency"),
    "omega_0": ("omega_0", "drive.omega_0_rad_s", "rad/s", "motor synchronous (no-load) speed"),
    "omega_n": ("omega_n", "drive.omega_n_rad_s", "rad/s", "motor nominal speed"),
    "M_n": ("M_n", "drive.M_n_Nm", "N*m", "motor nominal torque"),
    "M_p": ("M_p", "drive.M_p_Nm", "N*m", "motor starting torque"),
    "S_k0": ("S_k0", "initial.S_k0_N", "N", "initial rope tension ('holding' = S_st)"),
    "motor_displacement_m3_rev": ("-", "drive.motor_displacement_m3_rev", "m^3/rev",
                                  "motor displacement, optional (for the pressure column)"),
}


#: order of the physical parameters in the vector form (``Parameters.vector``); S_k0 is the tension used
VECTOR = ("m", "f0", "g", "lam", "alpha", "c", "b", "theta", "m_n", "c_n", "b_n", "J", "r", "i_w", "eta",
          "omega_0", "omega_n", "M_n", "M_p", "S_k0")
#: derived values appended to the vector, so that a CasADi graph on it computes none of them
DERIVED = ("K", "F0", "F_res", "S_st", "cos_alpha", "cos_theta", "char0", "char1", "char2")


def forward(beta_dot):
    """max(beta_dot, 0) for floats, numpy arrays and CasADi symbols: the speed the motor characteristic sees."""
    if isinstance(beta_dot, (ca.SX, ca.MX, ca.DM)):
        return ca.fmax(beta_dot, 0)
    if isinstance(beta_dot, np.ndarray):
        return np.maximum(beta_dot, 0.0)
    return max(beta_dot, 0.0)


class Physics:
    """Derived quantities, written once for floats, numpy arrays and CasADi symbols alike."""

    @property
    def K(self) -> float:
        """Coefficient of the motor characteristic, eq. (15) [N*m*s^2/rad^2]."""
        return (self.M_n - self.M_p * (1 - self.omega_n / self.omega_0)) / (
            self.omega_n * (self.omega_0 - self.omega_n))

    @property
    def F0(self) -> float:
        """Resistance to log motion, eq. (13) [N]."""
        fl, sl, cl = self.f0, ca.sin(self.lam), ca.cos(self.lam)
        return self.f0 * self.m * self.g * (cl - (fl * cl + sl) / (fl * sl + cl) * ca.sin(self.alpha))

    @property
    def F_res(self) -> float:
        """Total constant resistance along the ground, F0 + m*g*sin(lambda) [N]."""
        return self.F0 + self.m * self.g * ca.sin(self.lam)

    @property
    def S_st(self) -> float:
        """Static holding (and steady) rope tension, cos(alpha)*F_res [N]."""
        return ca.cos(self.alpha) * self.F_res

    @property
    def cos_alpha(self):
        return ca.cos(self.alpha)

    @property
    def cos_theta(self):
        return ca.cos(self.theta)

    @property
    def char0(self):
        """Motor characteristic at the drum as char0 + char1*beta_dot + char2*beta_dot^2: char0 [N*m]."""
        return self.M_p * self.i_w * self.eta

    @property
    def char1(self):
        """... char1 [N*m*s/rad]."""
        return (self.K * self.omega_0 - self.M_p / self.omega_0) * self.i_w * self.i_w * self.eta

    @property
    def char2(self):
        """... char2 [N*m*s^2/rad^2]."""
        return -self.K * self.i_w ** 3 * self.eta

    def motor_drum_torque(self, beta_dot):
        """Motor characteristic reduced to the drum [N*m] at every drum speed ``beta_dot`` [rad/s].

        Eqs. (14)-(15) for beta_dot >= 0. Below zero speed the fit no longer holds: a motor the load drives
        backwards pumps against its relief valve and holds its stall torque, so the characteristic is
        continued flat at M(0) (continuous, with a kink in its slope). Works on floats, numpy arrays and
        CasADi symbols.
        """
        w = self.i_w * forward(beta_dot)
        return (self.M_p + (self.K * self.omega_0 - self.M_p / self.omega_0) * w
                - self.K * w * w) * self.i_w * self.eta


@dataclass(frozen=True)
class Parameters(Physics):
    """Reduced parameter set of the 3-DOF model (SI units, see ``SYMBOLS``)."""

    m: float
    f0: float
    g: float
    lam: float
    alpha: float
    c: float
    b: float
    theta: float
    m_n: float
    c_n: float
    b_n: float
    J: float
    r: float
    i_w: float
    eta: float
    omega_0: float
    omega_n: float
    M_n: float
    M_p: float
    S_k0: float | None = None  # None: the holding tension S_st
    motor_displacement_m3_rev: float | None = None
    rope_model: str = "linear"       # 'unilateral': tension only while stretched, never negative
    f_static: float | None = None    # static resistance coefficient (None: the paper's model, no sticking)
    slack: float = 0.0               # rope slack to take up before it tightens [m]

    @property
    def hybrid(self) -> bool:
        """Whether a model option switches the dynamics (slack rope, sticking log): simulated by ``simulation.switching``."""
        return self.rope_model != "linear" or self.f_static is not None or self.slack > 0

    @property
    def F_static(self) -> float:
        """Static resistance to log motion: eq. (13) with f_static in place of f0 [N]."""
        f = self.f0 if self.f_static is None else self.f_static
        fl, sl, cl = f, math.sin(self.lam), math.cos(self.lam)
        return f * self.m * self.g * (cl - (fl * cl + sl) / (fl * sl + cl) * math.sin(self.alpha))

    @property
    def S_breakaway(self) -> float:
        """The rope tension at which the log breaks away, cos(alpha)*(F_static + m*g*sin(lambda)) [N]."""
        return math.cos(self.alpha) * (self.F_static + self.m * self.g * math.sin(self.lam))

    @property
    def S_initial(self) -> float:
        """Initial rope tension S_k0 actually used [N]."""
        return self.S_st if self.S_k0 is None else self.S_k0

    @property
    def initial_tension_label(self) -> str:
        return "holding tension S_st" if self.S_k0 is None else "set in the problem file"

    @property
    def motor_peak(self) -> tuple[float, float]:
        """(drum speed [rad/s], drum torque [N*m]) at the characteristic's maximum."""
        K = self.K
        if K <= 0:
            return 0.0, self.motor_drum_torque(0.0)
        w = (K * self.omega_0 - self.M_p / self.omega_0) / (2 * K)
        w = min(max(w, 0.0), self.omega_0)
        return w / self.i_w, self.motor_drum_torque(w / self.i_w)

    @property
    def steady(self) -> dict[str, float]:
        """Exact steady state under the motor characteristic, keyed like the outputs."""
        target = self.r * self.S_st / (self.i_w * self.eta)  # motor torque at steady state
        # -K w^2 + (K w0 - Mp/w0) w + Mp - target = 0 ; highest root in (0, w0)
        a, bq, cq = -self.K, self.K * self.omega_0 - self.M_p / self.omega_0, self.M_p - target
        if abs(a) < 1e-15:
            roots = [-cq / bq]
        else:
            disc = bq * bq - 4 * a * cq
            sq = math.sqrt(max(disc, 0.0))
            roots = [(-bq + sq) / (2 * a), (-bq - sq) / (2 * a)]
        roots = [min(w, self.omega_0) for w in roots if 0 < w <= self.omega_0 * (1 + 1e-12)]
        if not roots:
            raise ValueError("the motor characteristic has no steady state holding the log")
        beta_dot = max(roots) / self.i_w
        S = self.S_st
        return {
            "drive_torque_Nm": self.r * S,
            "rope_tension_N": S,
            "boom_force_N": S * math.cos(self.theta),
            "drum_speed_rad_s": beta_dot,
            "log_speed_m_s": self.r * beta_dot * math.cos(self.alpha),
            "boom_deflection_m": S * math.cos(self.theta) / self.c_n,
            "boom_speed_m_s": 0.0,
            "rope_stretch_m": S / self.c,
            "rope_stretch_rate_m_s": 0.0,
        }

    def initial_state(self) -> list[float]:
        """[beta, u, x, beta_dot, u_dot, x_dot] at t = 0 (eq. 21, corrected)."""
        S0 = self.S_initial
        if self.slack > 0:  # the rope's stretch starts at -slack: beta*r - x/cos(alpha) = -slack
            return [-self.slack / self.r, 0.0, 0.0, 0.0, 0.0, 0.0]
        # The paper prints u(0) = S_k0*cos(theta); dividing by c_n makes it a length [m].
        return [S0 / (self.c * self.r), S0 * math.cos(self.theta) / self.c_n, 0.0, 0.0, 0.0, 0.0]

    def vector(self) -> np.ndarray:
        """The parameters in ``VECTOR`` order (S_k0 as used: the holding tension if None), then ``DERIVED``."""
        return np.array([self.S_initial if n == "S_k0" else getattr(self, n) for n in VECTOR + DERIVED],
                        dtype=float)

    def as_dict(self) -> dict[str, float | None]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


class SymbolicParameters:
    """The parameters as entries of a CasADi vector ``P`` (``VECTOR + DERIVED``): one graph serves every value.

    The derived values are entries too, so each RK4 stage of a graph computes none of them.
    """

    def __init__(self, P):
        for i, name in enumerate(VECTOR + DERIVED):
            setattr(self, name, P[i])
        self.S_initial = self.S_k0

    def motor_drum_torque(self, beta_dot):
        """The motor characteristic at the drum [N*m], as a polynomial in beta_dot [rad/s], flat at M(0) below
        zero speed (see ``Physics.motor_drum_torque``)."""
        w = ca.fmax(beta_dot, 0)
        return self.char0 + w * (self.char1 + w * self.char2)


def boom_from_geometry(L: float, a: float, m_c: float, EI: float) -> tuple[float, float]:
    """Rayleigh reduction of a simply supported boom to the pulley at ``a`` [m].

    Returns (m_n [kg], c_n [N/m]). The paper's eqs. (9) and (11) disagree with
    its own (8) and (7); the consistent forms are used:
    m_n = m_c/(2 sin^2(pi a/L)), c_n = pi^4 EI/(2 L^3 sin^2(pi a/L)).
    """
    s2 = math.sin(math.pi * a / L) ** 2
    return m_c / (2 * s2), math.pi ** 4 * EI / (2 * L ** 3 * s2)


def rope_stiffness(E_k: float, d: float, L_k: float) -> float:
    """Rope stiffness c = E_k*pi*d^2/(4*L_k) [N/m], eq. (12)."""
    return E_k * math.pi * d * d / (4 * L_k)
