"""Slack rope, unilateral rope and static friction (issue 10): exact switching against an independent scipy model."""

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import softstart
from softstart.drives import AbruptStart
from softstart.problem import ProblemError
from softstart.simulation import HybridTrajectory, simulate

ROOT = Path(__file__).resolve().parents[1]


def scipy_hybrid(p, t_end, rtol=1e-10):
    """The abrupt start with a unilateral rope and a sticking log, written again from the issue's words:
    solve_ivp (Radau) with terminal events, restarted at each switch. Returns peaks and switch times."""
    ca_, ct, grav = math.cos(p.alpha), math.cos(p.theta), p.m * p.g * math.sin(p.lam)
    f_st = p.f0 if p.f_static is None else p.f_static
    F_st = f_st * p.m * p.g * (math.cos(p.lam) - (f_st * math.cos(p.lam) + math.sin(p.lam))
                               / (f_st * math.sin(p.lam) + math.cos(p.lam)) * math.sin(p.alpha))

    def torque(bd):
        w = p.i_w * bd
        K = (p.M_n - p.M_p * (1 - p.omega_n / p.omega_0)) / (p.omega_n * (p.omega_0 - p.omega_n))
        return (p.M_p + (K * p.omega_0 - p.M_p / p.omega_0) * w - K * w * w) * p.i_w * p.eta

    def tension(y, taut):
        d, dd = y[0] * p.r - y[2] / ca_, y[3] * p.r - y[5] / ca_
        return (p.c * d + p.b * dd, p.c * d * ct) if taut else (0.0, 0.0)

    def f(t, y, taut, log):
        S, boom = tension(y, taut)
        x_dd = 0.0 if log == 0 else (S / ca_ - grav - log * p.F0) / p.m
        return [y[3], y[4], 0.0 if log == 0 else y[5], (torque(y[3]) - S * p.r) / p.J,
                (boom - p.c_n * y[1] - p.b_n * y[4]) / p.m_n, x_dd]

    y = np.array(p.initial_state(), dtype=float)
    d0 = y[0] * p.r - y[2] / ca_
    taut = d0 > 0
    S0 = tension(y, taut)[0]
    log = 0 if abs(S0 / ca_ - grav) <= F_st + 1e-9 * F_st else 1
    t, peaks, switches = 0.0, {"rope": 0.0, "boom": 0.0, "torque": 0.0}, []
    while t < t_end:
        events = []
        if taut:
            e = lambda t, y: tension(y, True)[0]  # noqa: E731 -- tension reaches zero from above
            e.direction = -1
        else:
            e = lambda t, y: min(p.c * (y[0] * p.r - y[2] / ca_), tension(y, True)[0])  # noqa: E731
            e.direction = 1
        events.append(e)
        if log == 0:
            b = lambda t, y: tension(y, taut)[0] / ca_ - grav - F_st  # noqa: E731
            b.direction = 1
        else:
            b = lambda t, y: y[5]  # noqa: E731
            b.direction = -1
        events.append(b)
        for ev in events:
            ev.terminal = True
        sol = solve_ivp(lambda t, y, taut=taut, log=log: f(t, y, taut, log), (t, t_end), y, method="Radau",
                        events=events, rtol=rtol,
                        atol=1e-12, max_step=1e-3, dense_output=True)
        tt = np.linspace(t, sol.t[-1], max(2, int((sol.t[-1] - t) / 1e-5)))
        Y = sol.sol(tt)
        S = np.array([tension(Y[:, i], taut)[0] for i in range(tt.size)])
        peaks["rope"] = max(peaks["rope"], float(np.max(S)))
        peaks["boom"] = max(peaks["boom"], float(np.max(p.c_n * Y[1])))
        peaks["torque"] = max(peaks["torque"], float(np.max(torque(Y[3]))))
        t, y = float(sol.t[-1]), sol.y[:, -1].copy()
        if sol.status != 1:
            break
        if sol.t_events[0].size:
            taut = not taut
            switches.append((t, "taut" if taut else "slack"))
        else:
            if log == 0:
                log = 1
                switches.append((t, "breakaway"))
            else:
                y[5] = 0.0
                log = 0
                switches.append((t, "stop"))
    return peaks, switches


@pytest.fixture(scope="module")
def slack():
    return softstart.Problem.from_yaml(ROOT / "problems" / "slack_start.yaml")


@pytest.fixture(scope="module")
def unilateral():
    return softstart.Problem.from_yaml(ROOT / "problems" / "paper_unilateral.yaml")


# suite budget: the slack rope (a unilateral rope that starts slack) keeps the switching check in the default suite
@pytest.mark.parametrize("name", ["slack", pytest.param("unilateral", marks=pytest.mark.slow)])
def test_peaks_agree_with_an_independent_implementation(name, slack, unilateral):
    prob = slack if name == "slack" else unilateral
    p = prob.params
    window = 2.0  # every peak lies in the first second
    tr = simulate(p, AbruptStart(), softstart.simulation.SimulationSettings(t_end=window, dt_out=1e-3))
    ref, switches = scipy_hybrid(p, window)
    ss = p.steady
    assert tr.peak("rope_tension_N")[1] == pytest.approx(ref["rope"], rel=5e-3)
    assert tr.peak("boom_force_N")[1] == pytest.approx(ref["boom"], rel=5e-3)
    assert tr.peak("drive_torque_Nm")[1] == pytest.approx(ref["torque"], rel=5e-3)
    sw = tr.switching()
    ours = [te for te, a, b in tr.events]
    assert len(ours) == len(switches)
    for a, (b, _) in zip(ours, switches):
        assert a == pytest.approx(b, abs=1e-5)
    assert ref["rope"] / ss["rope_tension_N"] > 2  # the slack and tight starts both overload the rope
    if name == "slack":
        assert sw["first_taut_s"] > 0 and sw["breakaway_s"] > sw["first_taut_s"]
        assert sw["snap_after_take_up"]["overload"] == pytest.approx(tr.overload("rope_tension_N"), rel=1e-3)


def test_nothing_forbidden_appears(slack, unilateral):
    for prob in (slack, unilateral):
        tr = simulate(prob.params, AbruptStart(), prob.simulation)
        assert isinstance(tr, HybridTrajectory)
        assert np.min(tr["rope_tension_N"]) >= 0.0
        assert tr.peak("rope_tension_N", sign=-1)[1] >= 0.0
        assert np.min(tr["log_speed_m_s"]) >= -1e-9  # no backward motion while the static resistance holds
        stuck = np.array([m[1] == "stuck" for m in tr.modes])
        assert np.all(tr["log_speed_m_s"][stuck] == 0.0)
        slack_rope = np.array([m[0] == "slack" for m in tr.modes])
        assert np.all(tr["rope_tension_N"][slack_rope] == 0.0)


def test_energy_balance_closes(slack, unilateral):
    for prob in (slack, unilateral):
        tr = simulate(prob.params, AbruptStart(), prob.simulation, energy=True)
        e = tr.energy_balance()
        chain = (e["motor_work_J"] - e["rope_dissipation_J"] - e["resistance_work_J"] - e["delta_chain_kinetic_J"]
                 - e["delta_chain_potential_J"])
        boom = e["boom_input_work_J"] - e["boom_dissipation_J"] - e["delta_boom_kinetic_J"] - e["delta_boom_potential_J"]
        assert abs(chain) < 1e-6 * e["motor_work_J"] and abs(boom) < 1e-6 * e["motor_work_J"]


def test_defaults_keep_the_paper_model():
    paper = softstart.Problem.from_yaml(ROOT / "problems" / "paper.yaml")
    assert not paper.params.hybrid
    assert paper.params.F_static == pytest.approx(paper.params.F0)


@pytest.mark.parametrize("overrides, key", [
    ({"initial.slack_m": 0.05}, "initial.slack_m"),                                   # slack with the linear rope
    ({"rope.model": "unilateral", "initial.slack_m": 0.05, "initial.S_k0_N": 500.0}, "initial.S_k0_N"),
    ({"log.f_static": 0.5}, "log.f_static"),                                          # below f0 = 0.7
    ({"rope.model": "unilateral", "initial.slack_m": -0.01}, "initial.slack_m"),
    ({"rope.model": "elastic"}, "rope.model"),
])
def test_bad_combinations(overrides, key):
    paper = softstart.Problem.from_yaml(ROOT / "problems" / "paper.yaml")
    with pytest.raises(ProblemError, match=key.replace(".", r"\.")):
        paper.with_overrides(overrides)


def test_optimal_slack_start_near_the_acceleration_bound(slack):
    """Issue 10's acceptance: within 3 % of the acceleration phase's lower bound at T = 1.5 s."""
    from softstart.starts import optimise as optimise_phased
    assert slack.start.T == 1.5
    res = optimise_phased(slack)
    s = res.summary()
    assert [q["phase"] for q in s["phases"]] == ["take_up", "tensioning", "acceleration"]
    assert sum(q["duration_s"] for q in s["phases"]) == pytest.approx(1.5, rel=1e-9)
    assert 0 <= s["gap_percent"]["rope_tension_N"] < 3.0
    assert res.within_tolerance
    # the verified switches are where the optimiser ended its phases
    ends = [q["end_s"] for q in s["phases"]]
    assert s["phase_ends_verified_s"]["take_up"] == pytest.approx(ends[0], abs=2e-3)
    assert s["phase_ends_verified_s"]["tensioning"] == pytest.approx(ends[1], abs=2e-3)
    tr = res.trajectory
    assert np.min(tr["rope_tension_N"]) >= 0 and np.min(tr["log_speed_m_s"]) >= -1e-9
    # far below the slack abrupt start
    base = simulate(slack.params, AbruptStart(), slack.simulation)
    assert tr.overload("rope_tension_N") < 0.6 * base.overload("rope_tension_N")


@pytest.mark.slow  # suite budget (7 s on an empty cache); the shortest multi-phase start keeps slow tests only
def test_shortest_slack_start_meets_its_caps(slack):
    from softstart.starts import optimise as optimise_phased
    caps = {"rope_tension_N": 1.25, "boom_force_N": 1.25}
    res = optimise_phased(slack.with_overrides({"start.objective": "shortest", "start.caps": caps}))
    s = res.summary()
    assert s["objective"] == "shortest" and s["start_time_s"] < slack.start.T
    for n, cap in caps.items():
        assert res.trajectory.overload(n) <= cap
    assert s["start_time_s"] == pytest.approx(sum(q["duration_s"] for q in s["phases"]))
    # and it is short: the min-max start of 90 % of it cannot keep rope and boom under the caps
    shorter = optimise_phased(slack, T=0.9 * s["start_time_s"])
    assert max(shorter.trajectory.overload(n) for n in caps) > 1.25


def test_unilateral_optimum_matches_the_paper_optimum(unilateral):
    from softstart.starts import optimise as optimise_phased
    paper = softstart.Problem.from_yaml(ROOT / "problems" / "paper.yaml")
    a = optimise_phased(unilateral).trajectory.overload("rope_tension_N")
    b = paper.optimise().trajectory.overload("rope_tension_N")
    assert a == pytest.approx(b, rel=1e-3)  # the paper's optimum never slackens the rope


def test_slack_exports_are_played_back_or_withheld():
    """Every controller table of the committed slack start is either written with its played-back overloads,
    or withheld with the reason (a table that drives the drum backwards is not exported)."""
    import json
    folder = ROOT / "results" / "slack_start"
    exports = json.loads((folder / "summary.json").read_text())["exports"]
    assert set(exports) == {"profile_table_11", "profile_table_32", "profile_table_st"}
    for name, block in exports.items():
        written = (folder / ("profile_table.st" if name.endswith("_st") else f"{name}.csv")).exists()
        if "playback_failed" in block:
            assert block["file"] is None and not written and "overload" not in block
        else:
            assert written and block["overload"]["rope_tension_N"] >= 1.0
