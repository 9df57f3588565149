"""Modes, the law registry, the shapers, the comparison and its time to the caps."""

import json
from dataclasses import replace

import numpy as np
import pytest
from conftest import PAPER
from cranes import problem_file
from replay import crane, play, table_command

from softstart import Problem, model
from softstart.cli import main
from softstart.comparison import caps_of, compare, shortest_under, time_to_cap
from softstart.drives import LAWS, make_law
from softstart.drives.shapers import impulses
from softstart.modes import (
    dominant_mode,
    input_vector,
    jacobian,
    modes,
    steady_state_vector,
)
from softstart.problem import ProblemError
from softstart.starts import minmax, points_law, shortest_table, solve_verified
from softstart.starts import play as run_law

CLASSIC = [n for n in LAWS if not LAWS[n].optimised]


def fd_jacobian(p, closed_loop, h=1e-6):
    """Central finite differences of the ODE, independent of CasADi's derivatives."""
    q0 = steady_state_vector(p)

    def f(q):
        M = p.motor_drum_torque(q[3]) if closed_loop else p.steady["drive_torque_Nm"]
        return np.array(model.ode(p, q, M)).ravel()
    A = np.zeros((6, 6))
    for j in range(6):
        dq = np.zeros(6)
        dq[j] = h * max(1.0, abs(q0[j]))
        A[:, j] = (f(q0 + dq) - f(q0 - dq)) / (2 * dq[j])
    return A


@pytest.mark.parametrize("closed_loop", [False, True])
def test_modes_agree_with_finite_difference_eigenanalysis(paper, closed_loop):
    lam = np.linalg.eigvals(fd_jacobian(paper.params, closed_loop))
    which = "characteristic" if closed_loop else "torque_held"
    for m in modes(paper.params)[which]:
        if m["kind"] == "oscillatory":
            target = -m["damping_ratio"] * m["omega_n_rad_s"] + 1j * m["omega_d_rad_s"]
        elif m["kind"] == "real":
            target = m["pole_per_s"]
        else:  # a double zero (Jordan block): finite differences split it by about sqrt(their error)
            assert np.min(np.abs(lam)) < 1e-4 * np.max(np.abs(lam)), (which, m)
            continue
        assert np.min(np.abs(lam - target)) < 1e-5 * abs(target), (which, m)


def test_summary_and_api_carry_modes(paper, tmp_path):
    assert paper.modes() == modes(paper.params)
    assert main(["simulate", str(PAPER), "--out", str(tmp_path / "s")]) == 0
    s = json.loads((tmp_path / "s" / "summary.json").read_text())
    assert {"torque_held", "characteristic"} <= s["modes"].keys()


@pytest.mark.parametrize("kind, limit", [("zv", 1e-3), ("zvd", 1e-3), ("ei", 0.06)])
def test_shaper_cancels_its_design_mode_in_the_linearised_system(paper, kind, limit):
    """A torque step shaped by the shaper leaves (almost) no vibration of the design mode."""
    p = paper.params
    mode = dominant_mode(p)
    A, B = jacobian(p, closed_loop=True), input_vector(p)
    lam, V = np.linalg.eig(A)
    k = int(np.argmin(np.abs(lam - (-mode["damping_ratio"] * mode["omega_n_rad_s"] + 1j * mode["omega_d_rad_s"]))))
    w_left = np.linalg.inv(V)[k]  # the design mode's modal coordinate

    def residual(amplitudes, times):
        t_end = times[-1]
        z = 0.0
        for a, ti in zip(amplitudes, times):  # each impulse: a step of torque a at t_i, response at t_end
            tau = t_end - ti
            # response of the mode to a unit step at tau: (exp(lam tau) - 1)/lam * (w_left . B)
            z += a * (np.exp(lam[k] * tau) - 1) / lam[k] * (w_left @ B)
        # vibration: the mode's deviation from its forced steady value (-1/lam)*(w.B), after the last impulse
        return abs(z + (w_left @ B) / lam[k]) / abs((w_left @ B) / lam[k])

    A_i, t_i = impulses(kind, mode["omega_n_rad_s"], mode["damping_ratio"])
    assert np.sum(A_i) == pytest.approx(1.0)
    unshaped = residual(np.array([1.0]), np.array([0.0]))
    assert unshaped > 0.9  # a plain step rings at full amplitude
    assert residual(A_i, t_i) < limit * unshaped


def test_optimal_no_worse_than_any_classic_law(paper):
    opt = run_law(paper, make_law(paper, "optimal", 1.0), 1.0)
    best = max(opt.overload("rope_tension_N"), opt.overload("boom_force_N"))
    for name in CLASSIC:
        tr = run_law(paper, make_law(paper, name, 1.0), 1.0)
        assert best <= min(tr.overload("rope_tension_N"), tr.overload("boom_force_N")) * (1 + 1e-9), name


SLOW = pytest.mark.slow  # suite budget: a ramp, a shaper and the optimiser's law by default


@pytest.mark.parametrize("name", ["linear", pytest.param("s-curve", marks=SLOW), "zv", pytest.param("zvd", marks=SLOW),
                                  pytest.param("ei", marks=SLOW), "optimal"])
def test_time_to_cap_is_bracketed(paper, name):
    """At time_to_cap_s the law meets the caps; at 0.98 of it, it does not (slow for the optimiser's laws)."""
    c = compare(paper.with_overrides({"laws": {name: None}}))
    T = c.laws[0].time_to_cap
    assert T is not None
    caps = caps_of(paper)
    at = run_law(paper, make_law(paper, name, T), T)
    below = run_law(paper, make_law(paper, name, 0.98 * T), 0.98 * T)
    assert all(at.overload(n) <= cap for n, cap in caps.items())
    assert any(below.overload(n) > cap for n, cap in caps.items())


def _none_at_98_percent(problem, table, caps) -> bool:
    """At 0.98 of the shortest table's T, the min-max table on the same knots exceeds a cap (an independent
    solve: the shortest table's claim to be the shortest)."""
    st = replace(problem.start, objective="minmax", T=0.98 * table.T)
    _, below, _, _ = solve_verified(problem.params, st, knots=table.solution.knots, warm=table.solution)
    return any(below.overload(n) > cap for n, cap in caps.items())


def test_table_time_to_cap_is_the_shortest_table(paper, monkeypatch):
    """The breakpoint table's time to cap is the shortest table under the caps: that table plays within them, and
    at 0.98 of its T the min-max table on the same knots does not."""
    import softstart.comparison as comparison
    found = []
    real = comparison.shortest_table
    monkeypatch.setattr(comparison, "shortest_table", lambda *a, **k: found.append(real(*a, **k)) or found[-1])
    caps, notes = caps_of(paper), []
    shortest = shortest_under(paper, caps)
    T = time_to_cap(paper, "breakpoints", {}, caps, notes, shortest)
    (table,) = found
    assert table.T == T and not notes
    at = run_law(paper, points_law(paper, table), T)
    assert all(at.overload(n) <= cap for n, cap in caps.items())
    assert _none_at_98_percent(paper, table, caps)
    assert T < shortest.T  # a table hands over to the characteristic: no steady state at T


def test_shortest_table_on_a_drawn_crane(tmp_path):
    """On a drawn crane, the shortest table under HC1, replayed from its points through the scipy model (no code
    shared with softstart), meets the caps as softstart claims, and is the shortest on its knots."""
    path = problem_file(2, tmp_path)
    problem = Problem.from_yaml(path)
    caps = caps_of(problem)
    table = shortest_table(minmax(problem), shortest_under(problem, caps))
    sol = table.solution
    knots = list(sol.knots)
    command, breaks = table_command(sol.t[knots], sol.torque[knots], problem.start.torque_rate_max)
    replayed = play(crane(path), table.T + problem.start.settle_window, command=command, breaks=breaks)
    for n, cap in caps.items():
        assert replayed[n] <= cap * (1 + 1e-4)
        assert replayed[n] == pytest.approx(table.trajectory.overload(n), rel=1e-3)
    assert _none_at_98_percent(problem, table, caps)


def test_laws_take_options_and_reject_bad_ones(paper):
    slow = make_law(paper, "exponential", 1.0, {"time_constant_s": 0.5})
    assert slow.tau == 0.5 and make_law(paper, "exponential", 1.0).tau == pytest.approx(1 / 3)
    with pytest.raises(ProblemError, match=r"laws.s-curve.rounding: expected a share of T in \(0, 1\]"):
        make_law(paper, "s-curve", 1.0, {"rounding": 2.0})
    with pytest.raises(ProblemError, match="laws.linear.slope: expected an option of law linear: it takes none"):
        make_law(paper, "linear", 1.0, {"slope": 1.0})
    with pytest.raises(ProblemError, match="did you mean 'zvd'"):
        make_law(paper, "zvdd", 1.0)


def test_amplifier_starts_at_the_holding_torque(paper):
    tr = run_law(paper, make_law(paper, "amplifier", 1.0), 1.0)
    p = paper.params
    assert tr["drive_torque_Nm"][0] == pytest.approx(p.r * p.S_initial, rel=1e-12)


def test_simulate_any_law_from_the_cli(tmp_path, capsys):
    out = tmp_path / "zv"
    assert main(["simulate", str(PAPER), "--law", "zv", "--T", "1.5", "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert "law" in s and "ZV-shaped" in s["law"]["drive"] and not (out / "table1.md").exists()
    assert main(["simulate", str(PAPER), "--law", "nope", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--law: expected one of the laws" in err and not (tmp_path / "x").exists()
    assert main(["simulate", str(PAPER), "--law", "linear", "--T", "-1", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--T: expected a start time in (0, 100] s" in err and not (tmp_path / "x").exists()


def test_modes_command_prints_both_linearisations(capsys):
    assert main(["modes", str(PAPER)]) == 0
    out = capsys.readouterr().out
    assert "linearised with the torque held:" in out and "linearised with the characteristic:" in out
    m = dominant_mode(load_paper())
    assert f"{m['omega_n_rad_s']:9.4f} rad/s" in out


def load_paper():
    from softstart.problem import load
    return load(PAPER).params


def test_compare_command_writes_the_table(tmp_path):
    problem = tmp_path / "p.yaml"
    problem.write_text(PAPER.read_text() + "laws:\n  abrupt:\n  linear:\n  ei: {vibration: 0.1}\n")
    out = tmp_path / "cmp"
    assert main(["compare", str(problem), "--out", str(out)]) == 0
    rows = (out / "comparison.csv").read_text().splitlines()
    assert rows[0] == ("law,start_time_s,rope_overload,boom_overload,torque_overload,settle_time_s,"
                       "rope_gap_percent,time_to_cap_s,min_drum_speed_rad_s,drum_backwards_s,error")
    assert [r.split(",")[0] for r in rows[1:]] == ["abrupt", "linear", "ei"]
    assert rows[1].endswith(",")  # the abrupt start never meets the caps: empty
    assert "| ei |" in (out / "comparison.md").read_text()


@pytest.mark.parametrize("name", ["abrupt", "exponential"])
def test_laws_that_never_meet_the_caps_are_empty(paper, name):
    c = compare(paper.with_overrides({"laws": {name: None}}))
    assert c.laws[0].time_to_cap is None
    tr = run_law(paper, make_law(paper, name, 30.0), 30.0)  # not even at the longest start searched
    assert any(tr.overload(n) > cap for n, cap in caps_of(paper).items())
    assert f"never meet the caps within 30 s: {name}" in c.markdown()
