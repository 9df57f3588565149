"""The drive at every drum speed: eq. (14) forward, its starting torque M(0) when the rope drives the drum
backwards. softstart continues the characteristic flat (a kink, no mode switch); a scipy model that switches
mode exactly at zero drum speed (terminal events) bounds the error of doing so."""

import math

import numpy as np
import pytest
from cranes import problem_file
from replay import characteristic, crane
from scipy.integrate import solve_ivp

from softstart import Problem
from softstart.simulation import SimulationSettings, simulate


def switched_abrupt_start(k: dict, t_end: float) -> dict:
    """The abrupt start with the motor in one of two modes, switched at beta_dot = 0 by events: 'forward'
    (eq. 14) and 'stalled' (M(0), the relief valve holding its pressure)."""
    ca, ct = math.cos(k["alpha"]), math.cos(k["theta"])
    M0 = characteristic(k, 0.0)
    K, iw, eta, Mp, w0 = k["K"], k["iw"], k["eta"], k["Mp"], k["w0"]

    def poly(bd):  # eq. (14), no continuation: only called in the forward mode
        w = iw * bd
        return (Mp + (K * w0 - Mp / w0) * w - K * w * w) * iw * eta

    def f(t, y, stalled):
        d, dd = y[0] * k["r"] - y[2] / ca, y[3] * k["r"] - y[5] / ca
        S = k["c"] * d + k["b"] * dd
        M = M0 if stalled else poly(y[3])
        return [y[3], y[4], y[5], (M - S * k["r"]) / k["J"],
                (k["c"] * d * ct - k["c_n"] * y[1] - k["b_n"] * y[4]) / k["m_n"], (S / ca - k["grav"] - k["F0"]) / k["m"]]

    y = np.array([k["S_k0"] / (k["c"] * k["r"]), k["S_k0"] * ct / k["c_n"], 0, 0, 0, 0], float)
    t, stalled, lo, back, switches = 0.0, False, 0.0, 0.0, 0
    peaks = {"rope_tension_N": -np.inf, "boom_force_N": -np.inf}
    while t < t_end:
        ev = lambda t, y: y[3]  # noqa: E731 -- zero drum speed
        ev.terminal, ev.direction = True, (1 if stalled else -1)
        # the first forward leg starts at zero speed and rises: skip its start
        sol = solve_ivp(lambda t, y: f(t, y, stalled), (t, t_end), y, method="LSODA", rtol=1e-10, atol=1e-12,
                        max_step=1e-3, events=ev if t > 0 or stalled else _after(ev, 1e-6), dense_output=True)
        tt = np.linspace(t, sol.t[-1], max(3, int((sol.t[-1] - t) / 1e-5)))
        Y = sol.sol(tt)
        S = k["c"] * (Y[0] * k["r"] - Y[2] / ca) + k["b"] * (Y[3] * k["r"] - Y[5] / ca)
        peaks["rope_tension_N"] = max(peaks["rope_tension_N"], float(S.max()))
        peaks["boom_force_N"] = max(peaks["boom_force_N"], float((k["c_n"] * Y[1]).max()))
        lo = min(lo, float(Y[3].min()))
        if stalled:
            back += sol.t[-1] - t
        t, y = float(sol.t[-1]), sol.y[:, -1].copy()
        if sol.status != 1:
            break
        stalled, switches = not stalled, switches + 1
    return {"peaks": peaks, "min_drum_speed": lo, "backwards_s": back, "switches": switches}


def _after(ev, t0):
    def e(t, y):
        return ev(t, y) if t > t0 else 1.0
    e.terminal, e.direction = ev.terminal, ev.direction
    return e


@pytest.mark.parametrize("i", [3])
def test_flat_continuation_matches_exact_switching(tmp_path, i):
    path = problem_file(i, tmp_path)
    k = crane(path)
    ref = switched_abrupt_start(k, 3.0)
    assert ref["switches"] >= 2, "this crane's rope must drive the drum backwards for the test to mean something"
    tr = simulate(Problem.from_yaml(path).params, "abrupt", SimulationSettings(t_end=3.0, dt_out=1e-3))
    s = tr.summary()
    ss = {"rope_tension_N": k["S_st"], "boom_force_N": k["S_st"] * math.cos(k["theta"])}
    for n, v in ref["peaks"].items():
        assert s["overload"][n] == pytest.approx(v / ss[n], rel=1e-4), n
    assert s["min_drum_speed_rad_s"] == pytest.approx(ref["min_drum_speed"], rel=1e-3)
    assert s["drum_backwards_s"] == pytest.approx(ref["backwards_s"], abs=2e-3)  # to the output grid's 1 ms
    assert s["drum_backwards_s"] > 0


def test_every_law_simulates_where_the_drum_runs_backwards(tmp_path):
    """On a crane whose rope drives the drum backwards, every law of the registry simulates."""
    from softstart.drives import LAWS
    problem = Problem.from_yaml(problem_file(3, tmp_path))
    for name in LAWS:
        if LAWS[name].optimised:
            continue
        s = problem.simulate(name).summary()
        assert s["overload"]["rope_tension_N"] > 1.0, name
        assert s["min_drum_speed_rad_s"] <= 0.0 and s["drum_backwards_s"] >= 0.0, name
