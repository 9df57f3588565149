"""Every command and the API on the model options (issue 15): a slack unilateral rope with static friction.

The claims are replayed through ``replay.py`` (scipy, no softstart code): a profile's overloads, a map's point,
a comparison's rows. A study that has no meaning on the model says why, in one line.
"""

from __future__ import annotations

import json
import re
from dataclasses import replace
from pathlib import Path

import pytest
from reproduce import assert_reproduces
import yaml
from cranes import problem_file
from replay import crane, play, table_command

import softstart
from softstart.cli import main
from softstart.comparison import compare
from softstart.errors import Infeasible
from softstart.model import LOADS
from softstart.starts import VerifiedPhasedStart
from softstart.studies.maps import Axis, robustness_map
from softstart.studies.pareto import pareto
from softstart.studies.sweep import load_sweep, run_sweep

ROOT = Path(__file__).resolve().parents[1]
SLACK = ROOT / "problems" / "slack_start.yaml"
REL = 5e-3  # the verification's tolerance: 0.5 %
#: caps a valve ramp from a slack rope can meet: after breakaway the boom swings up to 2.3 of steady even under a
#: 10-s ramp, and HC1's 1.15 lies below the rope's tension at breakaway (1.17 of steady)
CAPS = {"rope_tension_N": 1.6, "boom_force_N": 2.6}


def replayed(k: dict, law, t_end: float, rate_after: float) -> dict:
    cmd, breaks = table_command(law.times, law.torques, rate_after)
    return play(k, t_end, command=cmd, breaks=breaks)


@pytest.fixture(scope="module")
def slack():
    return softstart.Problem.from_yaml(SLACK)


@pytest.fixture(scope="module")
def phased(slack):
    return slack.optimise()


@pytest.mark.slow  # 3 s, and the README's run of a slack start at the paper's rate is the campaign's
def test_the_slack_start_at_the_papers_rate_limit_converges_and_replays(slack):
    """At 2000 N*m/s (the paper's limit) the direct solve converges (the elastic end), and the profile replayed
    through ``replay.py`` gives the overloads the result reports."""
    q = replace(slack, start=replace(slack.start, torque_rate_max=2000.0))
    start = q.optimise()
    assert start.within_tolerance and start.solution.status == "Solve_Succeeded"
    assert max(abs(start.solution.rate)) <= 2000.0 * (1 + 1e-6)
    got = replayed(crane(SLACK), start.solution.profile(), float(start.trajectory.t[-1]), 2000.0)
    for n in LOADS:
        assert got[n] == pytest.approx(start.trajectory.overload(n), rel=REL), n


@pytest.mark.slow  # three multi-phase searches: 40 s
def test_a_slack_start_below_its_shortest_gives_that_shortest_and_it_solves(slack):
    """At the paper's 2000 N*m/s, T = 1.2 s is too short: the error names the shortest feasible start and a T
    just above it, a start of that T solves within the rate limit, and one 2 % shorter than the shortest is
    refused with the same shortest T."""
    q = replace(slack, start=replace(slack.start, torque_rate_max=2000.0))
    with pytest.raises(Infeasible, match="the shortest feasible start is") as e:
        q.optimise(T=1.2)
    m = re.search(r"shortest feasible start is ([0-9.]+) s, and a start of T_s = ([0-9.]+) s solves", str(e.value))
    T_min, T = float(m.group(1)), float(m.group(2))
    assert 1.2 < T_min <= T < 1.5
    start = q.optimise(T=T)
    assert start.within_tolerance and max(abs(start.solution.rate)) <= 2000.0 * (1 + 1e-6)
    with pytest.raises(Infeasible, match=f"shortest feasible start is {T_min:.4g} s"):
        q.optimise(T=0.98 * T_min)


def test_the_phased_start_writes_through_the_api_and_its_page_says_what_is_not_bounded(phased, tmp_path):
    """``Problem.optimise().write()`` of a slack start (its report once failed: no boom lower bound)."""
    from test_report import parsed
    out = Path(phased.write(tmp_path / "o"))
    page = parsed(out / "report.html")
    assert not page.problems and not page.stack, page.problems
    text = " ".join(page.text)
    assert "not bounded" in text and "acceleration phase" in text
    assert json.loads((out / "summary.json").read_text())["optimal"]["gap_percent"].keys() == {"rope_tension_N"}


def test_problem_optimise_is_the_verified_phased_start(slack, phased):
    assert isinstance(phased, VerifiedPhasedStart) and phased.within_tolerance
    assert [q["phase"] for q in phased.summary()["phases"]] == ["take_up", "tensioning", "acceleration"]
    got = replayed(crane(SLACK), phased.solution.profile(), float(phased.trajectory.t[-1]),
                   slack.start.torque_rate_max)
    for n in LOADS:
        assert got[n] == pytest.approx(phased.trajectory.overload(n), rel=REL), n


@pytest.mark.slow  # suite budget (7 s): pareto keeps its default test on the paper's model (test_pareto.py)
def test_pareto_front_of_a_slack_start(slack):
    front = pareto(slack, T_grid=[1.2])  # a front of one point: the two-point front runs through the CLI (below)
    k = crane(SLACK)
    assert [pt.T for pt in front.points] == [1.2]
    for pt in front.points:
        assert not pt.infeasible and pt.within_tolerance
        assert pt.overload["rope_tension_N"] >= pt.lower_bound["rope_tension_N"]
        got = replayed(k, pt.profile, pt.T + slack.start.settle_window, slack.start.torque_rate_max)
        for n in LOADS:
            assert got[n] == pytest.approx(pt.overload[n], rel=REL), (pt.T, n)
        # from a slack rope the rope's bound is its tension at breakaway: these starts stay within 3 % of it
        assert pt.overload["rope_tension_N"] <= 1.03 * pt.lower_bound["rope_tension_N"]


@pytest.mark.slow  # compare on the slack start runs in the default suite through the CLI (below)
def test_compare_on_a_slack_start(slack, phased):
    problem = replace(slack.with_overrides({"start.caps": CAPS}), laws={"abrupt": {}, "linear": {}, "optimal": {}})
    result = compare(problem, optimal=phased)
    rows = {r["law"]: r for r in result.rows()}
    assert set(rows) == {"abrupt", "linear", "optimal"} and not any(r["error"] for r in rows.values())
    k = crane(SLACK)
    p = slack.params
    T = slack.start.T
    ramp = replayed(k, softstart.drives.TorqueProfile([0.0, T], [0.0, p.motor_drum_torque(0.0)]),
                    T + slack.start.settle_window, 0.0)
    assert ramp["rope_tension_N"] == pytest.approx(rows["linear"]["rope_overload"], rel=REL)
    assert rows["optimal"]["rope_overload"] == pytest.approx(phased.trajectory.overload("rope_tension_N"))
    assert rows["optimal"]["rope_overload"] < rows["linear"]["rope_overload"] < rows["abrupt"]["rope_overload"]
    # the time to the caps: at it the ramp meets them, a little below it not (through the independent model)
    caps = result.caps
    ttc = rows["linear"]["time_to_cap_s"]
    for Tc, within in ((ttc, True), (0.98 * ttc, False)):
        got = replayed(k, softstart.drives.TorqueProfile([0.0, Tc], [0.0, p.motor_drum_torque(0.0)]),
                       Tc + slack.start.settle_window, 0.0)
        assert all(got[n] <= cap * (1 + 1e-3) for n, cap in caps.items()) == within, Tc
    # the optimal start's time to the caps is the shortest multi-phase start under them: no law is quicker
    assert rows["optimal"]["time_to_cap_s"] <= ttc


@pytest.mark.slow  # suite budget: map keeps its default tests on the paper's model (test_robust.py)
def test_map_of_a_slack_start(slack, phased):
    x, y = Axis("log.m_kg", (1000.0, 1600.0)), Axis("log.f0", (0.6, 0.8))
    result = robustness_map(slack, x, y, laws=["optimal"])
    assert not result.errors
    law = result.laws["optimal"]
    for i, f0 in enumerate(y.values):
        for j, m in enumerate(x.values):
            got = replayed(crane(SLACK, {"log.m_kg": m, "log.f0": f0}), law,
                           slack.start.T + slack.start.settle_window, slack.start.torque_rate_max)
            for n in LOADS:
                assert got[n] == pytest.approx(result.overload["optimal"][n][i, j], rel=REL), (m, f0, n)


@pytest.mark.slow  # suite budget (4.5 s): sweeps keep default tests (test_robust.py, test_every_result_writes.py)
def test_sweep_over_a_slack_problem(tmp_path):
    (tmp_path / "s.yaml").write_text(f"problem: {SLACK}\nstudy: simulate\nlaw: linear\n"
                                     "points:\n  - {log.m_kg: 900}\n  - {log.m_kg: 1800}\n", encoding="utf-8")
    result = run_sweep(load_sweep(tmp_path / "s.yaml"), tmp_path / "out", workers=1, progress=False)
    result.write(tmp_path / "out")
    rows = result.rows
    assert not any(r["error"] for r in rows)
    T = softstart.Problem.from_yaml(SLACK).start.T
    for r, m in zip(rows, (900, 1800)):
        k = crane(SLACK, {"log.m_kg": m})
        p = softstart.Problem.from_yaml(SLACK).with_overrides({"log.m_kg": m}).params
        got = replayed(k, softstart.drives.TorqueProfile([0.0, T], [0.0, p.motor_drum_torque(0.0)]),
                       T + 3.0, 0.0)
        assert got["rope_tension_N"] == pytest.approx(r["rope_overload"], rel=REL)
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["failed_points"] == 0


@pytest.mark.slow  # scenario generation solves the robust multi-phase NLP on one, then two scenarios, then refines
def test_robust_slack_start_replays(tmp_path):
    """The robust start over a light and a heavy log from a slack rope: the profile, played on each log through
    ``replay.py``, gives the overloads the result reports, and beats the nominal optimal profile's worst case,
    on the two logs and on the 7 masses between them that the grid check plays (its worst join the logs)."""
    data = yaml.safe_load(SLACK.read_text(encoding="utf-8"))
    data["start"]["N"] = 30
    data.pop("pareto", None)  # its T_max_s of 3 s would need more RK4 steps at N = 30
    data["scenarios"] = {"values": {"log.m_kg": [1280, 600]}}
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    problem = softstart.Problem.from_yaml(path)
    result = softstart.robust(problem)
    assert result.within_tolerance
    over, law = result.overloads()["robust"], result.solution.profile()
    for k, (sc, tr) in enumerate(zip(problem.scenarios, result.trajectories)):
        got = replayed(crane(path, dict(sc.values)), law, float(tr.t[-1]), law.rate_after)
        for n in LOADS:
            assert got[n] == pytest.approx(over[n][k], rel=REL), (k, n)
    worst = result.summary()["worst_weighted_overload"]
    assert worst["robust"] < worst["optimal"]
    g = result.grid
    assert g["shape"] == [7] and g["excess_percent"] <= 0.5 and "note" not in g, g
    for n in ("rope_tension_N", "boom_force_N"):
        assert g["worst_overload"]["robust"][n] < g["worst_overload"]["optimal"][n], (n, g)


@pytest.mark.slow  # a robust multi-phase start and its grid rounds on a drawn crane: minutes
def test_robust_slack_start_on_a_drawn_crane_holds_between_its_logs(tmp_path):
    """Drawn slack crane 0 of the campaign (``cranes.draw_slack_start``) with its log and one of 0.6 times its
    mass: after the grid rounds, the grid's worst lies within 0.5 % of the logs', the robust profile's worst
    rope and boom on the grid lie below the nominal optimal profile's, and the profile played at the grid's worst
    point through ``replay.py`` gives the overloads the grid claims."""
    path = problem_file(0, tmp_path, slack="start", laws=["abrupt"])
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    m = data["log"]["m_kg"]
    data["start"]["N"] = 30
    data["scenarios"] = {"values": {"log.m_kg": [m, 0.6 * m]}}
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    problem = softstart.Problem.from_yaml(path)
    result = softstart.robust(problem)
    g = result.grid
    assert g["shape"] == [7] and g["excess_percent"] <= 0.5 and "note" not in g, g
    for n in ("rope_tension_N", "boom_force_N"):
        assert g["worst_overload"]["robust"][n] < g["worst_overload"]["optimal"][n], (n, g)
    law = result.solution.profile()
    t_end = float(result.trajectories[0].t[-1])
    got = replayed(crane(path, g["worst_point"]), law, t_end, law.rate_after)
    weighted = max(problem.start.weights.get(n, 0.0) * got[n] for n in result.solution.structure.weighted)
    assert weighted == pytest.approx(g["worst_weighted"], rel=REL)


def _slack_file(tmp_path):
    data = yaml.safe_load(SLACK.read_text(encoding="utf-8"))
    data["start"]["caps"] = CAPS
    data.update(pareto={"T_min_s": 1.4, "T_max_s": 1.6, "points": 2}, laws={"abrupt": {}})  # time to caps: above
    (tmp_path / "p.yaml").write_text(yaml.safe_dump(data), encoding="utf-8")
    return tmp_path / "p.yaml"


@pytest.mark.slow  # the front of a slack start is in the default suite through the API (test_pareto_front_...)
def test_cli_pareto_on_a_slack_start(tmp_path, capsys):
    f = _slack_file(tmp_path)
    assert main(["pareto", str(f), "--out", str(tmp_path / "pf")]) == 0
    front = json.loads((tmp_path / "pf" / "pareto.json").read_text())["pareto"]
    assert [pt["start_time_s"] for pt in front["points"]] == [1.4, 1.6]
    assert front["all_verified_within_tolerance"] is True


def test_cli_compare_on_a_slack_start(tmp_path, capsys):
    f = _slack_file(tmp_path)
    assert main(["compare", str(f), "--out", str(tmp_path / "c")]) == 0
    laws = json.loads((tmp_path / "c" / "summary.json").read_text())["comparison"]["laws"]
    assert set(laws) == {"abrupt"} and "error" not in laws["abrupt"]
    assert laws["abrupt"]["overload"]["rope_tension_N"] > 2 and laws["abrupt"]["time_to_cap_s"] is None


@pytest.mark.slow
@pytest.mark.parametrize("command", ["pareto", "compare"])
def test_committed_slack_studies_regenerate(command, tmp_path, monkeypatch):
    """results/slack_start/pareto/ (3 minutes) and compare/ regenerate within the reproducibility contract."""
    monkeypatch.chdir(ROOT)
    out = tmp_path / command
    assert main([command, "problems/slack_start.yaml", "--out", str(out)]) == 0
    committed = ROOT / "results" / "slack_start" / command
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in committed.iterdir())
    assert_reproduces(out, committed)


@pytest.mark.slow  # scenario generation over nine scenarios of the robust multi-phase NLP
def test_committed_slack_robust_regenerates(tmp_path, monkeypatch):
    """results/slack_robust/robust/ regenerates within the reproducibility contract."""
    monkeypatch.chdir(ROOT)
    out = tmp_path / "robust"
    assert main(["robust", "problems/slack_robust.yaml", "--out", str(out)]) == 0
    committed = ROOT / "results" / "slack_robust" / "robust"
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in committed.iterdir())
    assert_reproduces(out, committed)


def test_committed_slack_front_sits_on_the_breakaway_bound():
    """The committed front of the slack start: every point verified, its rope within 0.5 % of the tension at
    breakaway, and far below the valve ramp of the same T."""
    s = json.loads((ROOT / "results" / "slack_start" / "pareto" / "pareto.json").read_text())["pareto"]
    assert s["all_verified_within_tolerance"] and not s["infeasible_start_times_s"]
    for pt in s["points"]:
        assert 1.0 <= pt["overload"]["rope_tension_N"] / pt["lower_bound"]["rope_tension_N"] < 1.005
        assert pt["valve_ramp_overload"]["rope_tension_N"] > 1.2 * pt["overload"]["rope_tension_N"]


def test_committed_paper_rate_front_is_verified_and_reaches_the_breakaway_floor():
    """results/slack_paper_rate/pareto (the slack start at the paper's 2000 N*m/s, from just above its shortest
    start to 3 s): every point verified and none infeasible; the rope never below its bound, falling with T, and
    once within 0.5 % of the bound (the tension at breakaway) it stays there; the valve ramp far above."""
    s = json.loads((ROOT / "results" / "slack_paper_rate" / "pareto" / "pareto.json").read_text())["pareto"]
    assert s["all_verified_within_tolerance"] and not s["infeasible_start_times_s"] and len(s["points"]) == 20
    problem = yaml.safe_load((ROOT / "problems" / "slack_paper_rate.yaml").read_text())
    assert problem["start"]["torque_rate_max_Nm_s"] == 2000.0  # the paper's
    ropes = [pt["overload"]["rope_tension_N"] for pt in s["points"]]
    ratios = [pt["overload"]["rope_tension_N"] / pt["lower_bound"]["rope_tension_N"] for pt in s["points"]]
    assert all(r >= 1 - 1e-6 for r in ratios)
    assert all(b <= a * (1 + 1e-4) for a, b in zip(ropes, ropes[1:])), ropes
    on = next(i for i, r in enumerate(ratios) if r < 1.005)
    assert 0 < on < len(ratios) - 1 and all(r < 1.005 for r in ratios[on:]), ratios
    for pt in s["points"]:
        assert pt["valve_ramp_overload"]["rope_tension_N"] > 1.2 * pt["overload"]["rope_tension_N"]


@pytest.mark.slow  # 20 multi-phase solves at the paper's rate (2 to 4 minutes)
def test_committed_paper_rate_front_regenerates(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    out = tmp_path / "pareto"
    assert main(["pareto", "problems/slack_paper_rate.yaml", "--out", str(out)]) == 0
    assert_reproduces(out, ROOT / "results" / "slack_paper_rate" / "pareto")


def check_slack_crane(i: int, folder: Path) -> dict:
    """Crane ``i`` from a slack rope: its verified multi-phase start, replayed through the independent model,
    above the acceleration phase's bound and below the abrupt start; and the valve ramp of the same T compared."""
    path = problem_file(i, folder, slack=True)
    problem = softstart.Problem.from_yaml(path)
    try:
        start = problem.optimise()
    except Infeasible:  # too short for this crane's motor and rate limit: the start of twice the time
        problem = problem.with_overrides({"start.T_s": round(2 * problem.start.T, 3)})
        start = problem.optimise()
    assert isinstance(start, VerifiedPhasedStart)
    s = start.summary()
    got = replayed(crane(path), start.solution.profile(), float(start.trajectory.t[-1]),
                   problem.start.torque_rate_max)
    for n in LOADS:
        assert got[n] == pytest.approx(start.trajectory.overload(n), rel=REL), (i, n)
    rope, bound = s["overload"]["rope_tension_N"], s["lower_bound_acceleration"]["rope_tension_N"]
    assert rope >= bound * (1 - 1e-6), i
    abrupt = problem.simulate("abrupt").trajectory
    ramp = problem.simulate("linear").trajectory
    worst = max(s["overload"]["rope_tension_N"], s["overload"]["boom_force_N"])
    assert worst < max(abrupt.overload("rope_tension_N"), abrupt.overload("boom_force_N")), i
    return {"crane": i, "T_s": problem.start.T, "phases": [q["phase"] for q in s["phases"]], "rope": rope,
            "bound": bound, "boom": s["overload"]["boom_force_N"], "within": start.within_tolerance,
            "ramp_worst": max(ramp.overload("rope_tension_N"), ramp.overload("boom_force_N"))}


@pytest.mark.slow  # the continuation rarely fires since the elastic end (issue 30); crane 0 took 1.8 s of the budget
@pytest.mark.parametrize("i, N", [(0, 40), pytest.param(1, None, marks=pytest.mark.slow),
                                  pytest.param(2, None, marks=pytest.mark.slow)])
def test_the_rate_continuation_on_drawn_slack_cranes(i, N, tmp_path):
    """The continuation that rescues a failed multi-phase solve (``starts._by_rate_continuation``), run as if the
    direct solve had failed: a start within the crane's own rate limit, its min-max overload within 0.5 % of the
    direct solve's (another local optimum may differ by that much: 0.12 % on crane 1). ``N``: fewer intervals in
    the default suite (the claim is the continuation's, not the resolution's)."""
    from softstart import ocp, starts
    problem = softstart.Problem.from_yaml(problem_file(i, tmp_path, slack=True))
    if N is not None:
        problem = problem.with_overrides({"start.N": N})
    p, st, T = problem.params, problem.start, problem.start.T
    phases = ocp.phases_of(p)
    guess = starts.play(problem, starts.make_law(problem, "abrupt", T), T)
    ends = [e * T for e in starts.GUESS_ENDS[len(phases)]]
    tx = ocp.PhasedTranscription(p, st, T, phases)
    direct = tx.solve(tx.guess(guess, ends))
    cont = starts._by_rate_continuation(p, st, T, phases, tx, guess, ends, RuntimeError("not raised"))
    assert cont.status == "Solve_Succeeded" and max(abs(cont.rate)) <= st.torque_rate_max * (1 + 1e-6)
    assert cont.objective == pytest.approx(direct.objective, rel=5e-3)


@pytest.mark.slow  # the default suite runs two cranes of the campaign at the paper's rate (test_slack_campaign)
@pytest.mark.parametrize("i", [0])
def test_slack_cranes(i, tmp_path):
    """Random cranes from a slack rope at twice the paper's rate ratio (tests/cranes.py, ``draw_slack``)."""
    check_slack_crane(i, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("i", range(1, 7))  # crane 7's solve ran over 4 minutes (README, random cranes)
def test_more_slack_cranes(i, tmp_path):
    check_slack_crane(i, tmp_path)


if __name__ == "__main__":  # python tests/test_every_model.py [N]: the slack cranes' lines for the README
    import sys
    import tempfile

    for i in range(int(sys.argv[1]) if len(sys.argv) > 1 else 7):
        with tempfile.TemporaryDirectory() as d:
            r = check_slack_crane(i, Path(d))
            drawn = softstart.Problem.from_yaml(problem_file(i, Path(d), slack=True)).start.T
        again = "" if r["T_s"] == drawn else f"infeasible at {drawn:.3f} s; "
        print(f"crane {i}: {again}T {r['T_s']:.3f} s, rope {r['rope']:.4f} (bound {r['bound']:.4f}), boom "
              f"{r['boom']:.4f}, valve ramp's worse {r['ramp_worst']:.4f}", flush=True)
