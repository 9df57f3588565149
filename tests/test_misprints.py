"""Each deviation from the printed paper, checked by units and by its physical consequence."""

import math

import casadi as ca
import numpy as np
import pytest

from softstart import model


class Dim:
    """A quantity's dimension as exponents of (kg, m, s)."""

    def __init__(self, kg=0, m=0, s=0):
        self.e = (kg, m, s)

    def __mul__(self, o):
        return Dim(*(a + b for a, b in zip(self.e, o.e)))

    def __truediv__(self, o):
        return Dim(*(a - b for a, b in zip(self.e, o.e)))

    def __eq__(self, o):
        return self.e == o.e

    def __repr__(self):
        return f"kg^{self.e[0]} m^{self.e[1]} s^{self.e[2]}"


ONE, KG, M, S = Dim(), Dim(kg=1), Dim(m=1), Dim(s=1)
N = KG * M / (S * S)
N_PER_M = N / M
RAD = ONE


def test_boom_equation_drops_the_printed_r():
    # m_n*u_ddot is a force; the printed c*r*delta*cos(theta) is a moment
    lhs = KG * M / (S * S)
    assert N_PER_M * M == lhs                     # c*delta: used
    assert N_PER_M * M * M != lhs                 # c*r*delta: printed
    assert N_PER_M * M * M == N * M


def test_initial_boom_deflection_is_a_length():
    assert N / N_PER_M == M                       # S_k0*cos(theta)/c_n: used
    assert N != M                                 # S_k0*cos(theta): printed


def test_rope_rows_are_swapped_in_the_paper(paper, paper_baseline):
    # 0.6 m of stretch would need c*0.6 m of tension, about ten times the peak
    assert paper.params.c * 0.6 > 10 * paper_baseline.peak("rope_tension_N")[1]
    assert paper_baseline.peak("rope_stretch_m")[1] == pytest.approx(
        paper_baseline.peak("rope_tension_N")[1] / paper.params.c, rel=0.01)


def test_log_equation_as_printed_is_garbled():
    # printed: c*delta / (cos(alpha) - m*g*[...]): a pure number minus a force
    cos_alpha, weight_term = ONE, KG * M / (S * S)
    assert cos_alpha != weight_term
    # used: m*x_ddot = S/cos(alpha) - m*g*sin(lambda) - F0, every term a force
    assert [N / ONE, KG * (M / (S * S)) * ONE, N] == [KG * M / (S * S)] * 3


def _accelerations_at_rest(p, M):
    q = ca.DM(p.initial_state())
    return [float(v) for v in np.array(ca.evalf(model.ode(p, q, M))).ravel()[3:]]


def test_initial_state_is_an_equilibrium_with_holding_tension(paper):
    # with u(0) = S_k0*cos(theta)/c_n and the boom force c*delta*cos(theta), the boom
    # starts at rest; with S/cos(alpha) in the log equation, the log does too.
    p = paper.params
    beta_dd, u_dd, x_dd = _accelerations_at_rest(p, p.r * p.S_st)
    assert abs(beta_dd) < 1e-9 and abs(u_dd) < 1e-9 and abs(x_dd) < 1e-9


def test_printed_forms_would_not_be_in_equilibrium(paper):
    p = paper.params
    u0_printed = p.S_st * math.cos(p.theta)  # "u = S_k0*cos(theta)", read in metres
    u_dd_printed = (p.c * p.S_st / p.c * math.cos(p.theta) - p.c_n * u0_printed) / p.m_n
    assert abs(u_dd_printed) > 1e6
    u0 = p.initial_state()[1]
    u_dd_extra_r = (p.c * p.r * (p.S_st / p.c) * math.cos(p.theta) - p.c_n * u0) / p.m_n
    assert abs(u_dd_extra_r) > 1.0


def test_gear_ratio_and_rope_angle_names(paper):
    p = paper.params
    # the characteristic passes through M_p at rest, M_n at omega_n and zero at omega_0
    assert p.motor_drum_torque(0.0) == pytest.approx(p.M_p * p.i_w * p.eta)
    assert p.motor_drum_torque(p.omega_n / p.i_w) == pytest.approx(p.M_n * p.i_w * p.eta)
    assert p.motor_drum_torque(p.omega_0 / p.i_w) == pytest.approx(0.0, abs=1e-9)
    assert p.alpha == pytest.approx(0.109)
