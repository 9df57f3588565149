"""A measured input with noise of its own (issue 32): estimated as a signal, errors in variables.

The records come from ``tests/replay.py`` (an independent model): a valve ramp over 1 s, the drum torque
measured as the input with Gaussian noise of 0.5 % of its top, beside the drum speed, the rope tension and the
boom force. Taken as exact, such an input put the estimates tens of standard errors from the truth (the drum
speed integrates its noise); estimated, the intervals hold the truth as often as they promise.
"""

import math

import numpy as np
import pytest
from conftest import PAPER
from replay import crane, table_command
from test_fit import fit_problem, standardised

from softstart.studies.fit import Calibration

INPUT_NOISE = 0.005  # of the ramp's top torque


def _ramp():
    k = crane(PAPER)
    hold, top = k["r"] * k["S_k0"], 0.9 * k["Mp"] * k["iw"] * k["eta"]
    cmd, _ = table_command([0.0, 1.0], [hold, top], None)
    return (lambda t: cmd(t) if t <= 1.0 else top), top


def _problem(tmp_path, seed, t_end=2.0):
    ramp, top = _ramp()
    noise = {"drive_torque_Nm": INPUT_NOISE * top, "drum_speed_rad_s": 0.02, "rope_tension_N": 150.0,
             "boom_force_N": 150.0}
    return fit_problem(tmp_path, seed, channels=noise, fit_input="drive_torque_Nm", command=ramp, t_end=t_end)


def _estimated(summary: dict) -> None:
    assert summary["solver"]["input"] == "estimated" and not summary["warnings"], summary["warnings"]


def _standardised(tmp_path, seeds) -> dict:
    return standardised(tmp_path, seeds, _problem, _estimated)


@pytest.mark.slow  # suite budget: the default suite's measured input, estimated, is test_fit_hybrid.py's
def test_a_measured_noisy_input_is_estimated_and_its_fit_holds_the_truth(tmp_path):
    """One noise seed (suite budget): the input is estimated, no warning, and every estimate lies within 3
    standard errors of the truth. The coverage tests are slow: three seeds pooled below, 20 per parameter."""
    z = _standardised(tmp_path, range(1))
    assert all(abs(v) < 3.0 for zs in z.values() for v in zs), z


@pytest.mark.slow  # suite budget (11.5 s on an empty cache)
def test_intervals_cover_the_truth_with_a_measured_noisy_input(tmp_path):
    """Three noise seeds (0-2): the 15 intervals pooled hold the truth at least 85 % of the time, and the
    standardised errors have a mean square within chi-square's 99.8 % range for 15 values (0.23 to 2.51), so
    that intervals too wide fail as well as too narrow. The rate per parameter is the next test's, over 20
    seeds."""
    from scipy.stats import chi2  # here: scipy.stats is 0.4 s of each worker's collection, for a slow test
    z = _standardised(tmp_path, range(3))
    values = [v for zs in z.values() for v in zs]
    assert sum(abs(v) <= 1.959964 for v in values) >= math.ceil(0.85 * len(values)), z
    lo, hi = chi2.ppf([0.001, 0.999], len(values)) / len(values)
    assert lo <= np.mean(np.square(values)) <= hi, z


@pytest.mark.slow
def test_intervals_cover_the_truth_with_a_measured_noisy_input_over_twenty_seeds(tmp_path):
    """Twenty noise seeds (0-19): each parameter's 95 % interval holds the truth in at least 85 % of the fits."""
    z = _standardised(tmp_path, range(20))
    assert all(sum(abs(v) <= 1.959964 for v in zs) >= 17 for zs in z.values()), z


def test_the_kkt_covariance_is_the_single_shooting_one_for_an_exact_input(tmp_path):
    """The covariance an estimated input gets (the parameters' block of the sparse KKT inverse, nodes
    eliminated under the continuity constraints) is, for an exact input, (J'J)^-1 of the single-shooting
    Jacobian: the same matrix by two routes."""
    cal = Calibration(fit_problem(tmp_path, 3, t_end=1.0))
    w = cal._weights(cal.sigma)
    est, warm = cal.ls.solve(cal.theta0, cal.lo, cal.hi, w)
    _, J = cal.ls.residuals(est.theta, w)
    single = np.linalg.inv(J.T @ J)
    kkt = cal.ls.covariance(est.theta, warm, w, [False] * est.theta.size)
    assert np.max(np.abs(kkt - single) / np.sqrt(np.outer(np.diag(single), np.diag(single)))) < 1e-6


def test_the_hold_between_samples_has_finite_derivatives_in_a_records_padding(paper):
    """The cubic hold's slopes where a record's last interval is padded (intervals of length 0 on both sides of a
    sample): the block's values, its derivatives in every input, the intervals' lengths too, and its second
    derivatives in the input samples and everything else are finite and below 1e12. (A divisor of 1e-300 there
    made them 1e300 or NaN where the padding's samples differ, and Ipopt's multipliers and the Gauss-Newton
    check after them failed.)"""
    import casadi as ca

    from softstart.ocp.estimation import Drive, block_function, physical_vector
    from softstart.parameters import VECTOR
    K = 3
    block = block_function(Drive(channel="drive_torque_Nm"), ("rope_tension_N",), K)
    x0, t, dt, a = ca.SX.sym("x0", 6), ca.SX.sym("t", K), ca.SX.sym("dt", K + 2), ca.SX.sym("a", K + 3)
    P = ca.SX.sym("P", block.size1_in(5))
    xf, y = block(x0, t, dt, a, ca.SX.zeros(1, K), P)
    out = ca.vertcat(xf, ca.vec(y))
    every = ca.vertcat(x0, dt, a, P)
    J = ca.Function("J", [x0, t, dt, a, P], [out, ca.jacobian(out, every),
                                             ca.jacobian(ca.vec(ca.jacobian(out, a)), every)])
    P0 = physical_vector({n: paper.params.S_initial if n == "S_k0" else getattr(paper.params, n) for n in VECTOR})
    torque = 0.9 * paper.params.r * paper.params.S_st
    value, jac, second = J(np.zeros(6), [0.0, 1e-3, 2e-3], [1e-3, 1e-3, 0.0, 0.0, 0.0],
                   # the padding's samples: variables of their own where the input is estimated, a little apart
                   [torque, torque, 1.01 * torque, 1.02 * torque, 1.03 * torque, 1.04 * torque], P0)
    assert all(np.all(np.isfinite(np.asarray(v))) and np.abs(np.asarray(v)).max() < 1e12 for v in (value, jac, second))
