"""Scenarios, the robust start, robustness maps and sweeps (issue 9)."""

import json
import os
from pathlib import Path

import numpy as np
import pytest
from reproduce import assert_reproduces

from softstart.reproducibility import compare_bytes

import softstart
from softstart.cli import main
from softstart.problem import ProblemError
from softstart.simulation import LOADS, Batch, Simulator, verify_settings
from softstart.starts import VERIFY_TOL
from softstart.starts import batch_settings as _batch_settings
from softstart.studies.maps import Axis, parse_axis, robustness_map

settings = _batch_settings
from softstart.studies.robust import robust
from softstart.studies.sweep import journal_path, load_sweep, run_sweep

ROOT = Path(__file__).resolve().parents[1]
ROBUST = ROOT / "problems" / "paper_robust.yaml"


@pytest.fixture(scope="module")
def problem():
    return softstart.Problem.from_yaml(ROBUST)


@pytest.fixture(scope="module")
def result(problem):
    """The robust start of the file's nine scenarios (without the grid's rounds: the committed result has them,
    and the slow regeneration test runs them)."""
    return robust(problem, check_grid=False)


def test_scenarios_every_combination_nominal_first(problem):
    scs = problem.scenarios
    assert len(scs) == 9
    assert scs[0].params == problem.params
    assert [dict(s.values)["log.m_kg"] for s in scs[:3]] == [1280.0] * 3  # the first key varies slowest
    assert {dict(s.values)["log.f0"] for s in scs} == {0.5, 0.7, 0.9}
    assert all(s.weight == 1.0 for s in scs)
    assert scs[4].params.m == 600.0 and scs[4].params.f0 == 0.5


def test_scenario_cases_and_weights(problem):
    p = problem.with_overrides({"scenarios": {"cases": [{"log.m_kg": 1280}, {"log.m_kg": 2000, "log.f0": 0.9}],
                                              "weights": [1, 0.5]}})
    assert [s.weight for s in p.scenarios] == [1.0, 0.5]
    assert dict(p.scenarios[0].values) == {"log.m_kg": 1280.0, "log.f0": 0.7}  # a key left out keeps the nominal
    with pytest.raises(ProblemError, match=r"scenarios.cases\[0\].log.m_kg: expected the problem's own value"):
        problem.with_overrides({"scenarios": {"cases": [{"log.m_kg": 900}]}})


def test_robust_beats_nominal_profile_over_the_scenarios(result):
    s = result.summary()
    for n in ("rope_tension_N", "boom_force_N"):
        assert s["worst_overload"]["robust"][n] < s["worst_overload"]["optimal"][n]
    # the price: the nominal problem is served worse than by its own optimum, and the report says by how much
    assert s["nominal_penalty_percent"]["rope_tension_N"] > 0
    assert s["nominal_overload"]["optimal"]["rope_tension_N"] == pytest.approx(
        result.nominal.trajectory.overload("rope_tension_N"))


def test_every_scenario_verified(result):
    assert result.within_tolerance
    for start, tr in zip(result.solution.starts, result.trajectories):
        planned = start.planned_overload()
        for n in ("rope_tension_N", "boom_force_N"):
            assert tr.overload(n) <= planned[n] * (1 + VERIFY_TOL)
        # the motor never runs the drum backwards, the log never slides back
        assert np.min(tr["drum_speed_rad_s"]) >= -1e-6 and np.min(tr["log_speed_m_s"]) >= -1e-6


def test_profile_csv_increment_column(result):
    lines = result.profile_csv().splitlines()
    head = lines[0].split(",")
    assert head[-2:] == ["drum_torque_increment_Nm", "nominal_applied_drum_torque_Nm"] and "drum_torque_Nm" in head
    p = result.problem.params
    inc = result.solution.increment
    rows = [dict(zip(head, map(float, line.split(",")))) for line in lines[1:]]
    for cells in rows:
        assert cells["drum_torque_increment_Nm"] == pytest.approx(cells["drum_torque_Nm"] - p.r * p.S_initial,
                                                                  abs=1e-6)
        # the command, not the torque the nominal log received: never above it where the motor caps it
        assert cells["nominal_applied_drum_torque_Nm"] <= cells["drum_torque_Nm"] + 1e-6
    # the increment column is the optimiser's shared increment, to its last node
    assert rows[-1]["drum_torque_increment_Nm"] == pytest.approx(inc[-1], abs=1e-6)


def test_increment_profile_plays_the_same_torque_over_each_holding_torque(result):
    law = result.solution.profile()
    for start, tr in zip(result.solution.starts[:3], result.trajectories[:3]):
        i = tr.t <= result.T
        expect = np.minimum(np.interp(tr.t[i], law.times, law.torques) + start.p.r * start.p.S_initial,
                            start.p.motor_drum_torque(tr["drum_speed_rad_s"][i]))
        assert np.max(np.abs(tr["drive_torque_Nm"][i] - expect)) < 1e-6


def test_batch_agrees_with_a_verification(problem, result):
    law = result.nominal.solution.profile().increment_of(problem.params)
    ps = [sc.params for sc in problem.scenarios]
    values, errors = Batch(law, settings(problem, result.T)).overloads(ps)
    assert errors == [None] * len(ps)
    for k, p in enumerate(ps):
        tr = Simulator(p, law, verify_settings(problem.start, result.T)).run()
        for n in LOADS:
            # the drive torque min(command, characteristic) peaks at a corner where the command, rising on
            # after T, meets a heavy log's characteristic: the batch's parabola through three 1 ms samples is
            # not exact there (within the verification tolerance); rope and boom peak smoothly
            rel = 5e-3 if n == "drive_torque_Nm" else 1e-4
            assert values[n][k] == pytest.approx(tr.overload(n), rel=rel), (k, n)


def test_robust_no_worse_on_a_finer_grid(problem, result):
    """On a grid finer than the scenarios, the robust profile's worst min-max objective (the worse of rope and
    boom) stays below the nominal profile's. Per load it need not: with the rate-limited handover the robust
    profile carries a heavy log's torque inside T, and between the scenario masses its rope alone can exceed
    the nominal profile's worst rope (issue 14's closing note)."""
    x = Axis("log.m_kg", tuple(np.linspace(600, 2000, 7)))
    y = Axis("log.f0", tuple(np.linspace(0.5, 0.9, 7)))
    m = robustness_map(problem, x, y, laws=["optimal"])
    law = result.solution.profile()
    ps = [problem.with_overrides({"scenarios": None, x.key: a, y.key: b}).params for b in y.values for a in x.values]
    rob, _ = Batch(law, settings(problem, result.T)).overloads(ps)
    nominal = np.fmax(m.overload["optimal"]["rope_tension_N"], m.overload["optimal"]["boom_force_N"])
    assert np.max(np.maximum(rob["rope_tension_N"], rob["boom_force_N"])) < np.nanmax(nominal)


def test_axis_errors(problem):
    assert parse_axis("f", "--x", "log.m_kg:300:2500:5").values[-1] == 2500.0
    for bad in ("log.m_kg:300:2500", "log.m_kg:2500:300:5", "start.T_s:1:2:3", "log.m_kg:a:b:3", "log.m_kg:1:2:1"):
        with pytest.raises(ProblemError, match="--x: expected KEY:LO:HI:N"):
            parse_axis("f", "--x", bad)


def test_map_cli_bad_axis_writes_nothing(tmp_path, capsys):
    out = tmp_path / "m"
    assert main(["map", str(ROBUST), "--x", "log.m_kg:300", "--y", "log.f0:0.3:0.9:3", "--out", str(out)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "--x: expected KEY:LO:HI:N" in err[0] and not out.exists()
    assert main(["map", str(ROBUST), "--x", "log.m_kg:300:900:2", "--y", "log.f0:0.3:0.9:2", "--laws", "optimum",
                 "--out", str(out)]) == 2
    assert "--laws: expected one of the laws" in capsys.readouterr().err and not out.exists()


def test_robust_without_scenarios_is_bad_input(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["robust", str(ROOT / "problems" / "paper.yaml"), "--out", str(out)]) == 2
    assert "scenarios: expected a scenarios section" in capsys.readouterr().err and not out.exists()


def _regenerate(tmp_path, args, sub):
    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        assert main(args + ["--out", str(tmp_path / sub)]) == 0
    finally:
        os.chdir(cwd)
    committed = ROOT / "results" / "paper_robust" / sub
    names = sorted(p.name for p in committed.iterdir())
    assert names == sorted(p.name for p in (tmp_path / sub).iterdir())
    assert_reproduces(tmp_path / sub, committed)


@pytest.mark.slow  # 16 s with the grid's rounds; the default suite runs the study through the API (``result``)
def test_robust_regenerates_committed_results(tmp_path):
    _regenerate(tmp_path, ["robust", "problems/paper_robust.yaml"], "robust")


@pytest.mark.slow  # the 400-point map; its corners regenerate in a cheaper slow test (below)
def test_map_regenerates_committed_results(tmp_path):
    _regenerate(tmp_path, ["map", "problems/paper_robust.yaml", "--x", "log.m_kg:300:2500:20",
                           "--y", "log.f0:0.3:0.9:20"], "map")


@pytest.mark.slow  # suite budget: the map command runs by default in test_feedback.py (a feedback law's map)
def test_map_corners_regenerate_committed_rows(tmp_path):
    """A 2 x 2 map on the committed map's axes: its points are the committed grid's corners, and its rows are
    the committed rows within the reproducibility contract (a point's figures do not depend on the points beside
    it)."""
    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        assert main(["map", "problems/paper_robust.yaml", "--x", "log.m_kg:300:2500:2", "--y", "log.f0:0.3:0.9:2",
                     "--out", str(tmp_path / "map")]) == 0
    finally:
        os.chdir(cwd)
    rows = (tmp_path / "map" / "map.csv").read_text().splitlines()
    committed = (ROOT / "results" / "paper_robust" / "map" / "map.csv").read_text().splitlines()
    assert rows[0] == committed[0] and len(rows) == 5
    at = {tuple(r.split(",")[:2]): r for r in committed[1:]}  # the grid's coordinates: the same decimals
    corners = [at[tuple(r.split(",")[:2])] for r in rows[1:]]
    f = compare_bytes("map/map.csv", "\n".join([committed[0]] + corners).encode(), "\n".join(rows).encode())
    assert f.ok, f.line()


def _sweep_file(tmp_path, body):
    f = tmp_path / "s.yaml"
    f.write_text(f"problem: {ROOT / 'problems' / 'paper.yaml'}\n" + body, encoding="utf-8")
    return f


def test_sweep_local_processes_resumable_and_failed_rows(tmp_path):
    f = _sweep_file(tmp_path, "law: linear\ngrid:\n  log.m_kg: [-5, 600, 1280, 2000]\n  log.f0: [0.5, 0.7]\n")
    sw = load_sweep(f)
    out = tmp_path / "out"
    res = run_sweep(sw, out, workers=2, progress=False)
    res.write(out)
    assert res.computed == 8
    tab = res.table()
    assert tab["error"][0].startswith("not a valid problem: log.m_kg") and tab["error"][1]
    assert all(e == "" for e in tab["error"][2:])
    # a row agrees with the law simulated on that point
    p = sw_problem = softstart.Problem.from_yaml(ROOT / "problems" / "paper.yaml")
    law = softstart.drives.make_law(p, "linear", p.start.T).increment_of(p.params)
    q = sw_problem.with_overrides({"log.m_kg": 2000, "log.f0": 0.7}).params
    tr = Simulator(q, law, verify_settings(p.start, p.start.T)).run()
    assert tab["rope_overload"][7] == pytest.approx(tr.overload("rope_tension_N"), rel=1e-4)
    first = (out / "sweep.csv").read_bytes()
    again = run_sweep(sw, out, workers=2, progress=False)  # every point from the journal
    assert again.computed == 0
    again.write(out)
    assert (out / "sweep.csv").read_bytes() == first
    assert journal_path(out).exists()


def test_sweep_on_a_dask_local_cluster(tmp_path):
    from dask.distributed import LocalCluster
    f = _sweep_file(tmp_path, "law: optimal\ngrid:\n  log.m_kg: [600, 1280]\n  log.f0: [0.5, 0.9]\n")
    sw = load_sweep(f)
    serial = run_sweep(sw, tmp_path / "serial", workers=1, progress=False)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        res = run_sweep(sw, tmp_path / "dask", dask=cluster.scheduler_address, progress=False)
    assert res.computed == 4
    assert res.table() == serial.table()


def test_sweep_optimise_points(tmp_path):
    f = _sweep_file(tmp_path, "study: optimise\npoints:\n  - {log.m_kg: 900}\n  - {start.T_s: 0.2}\n")
    res = run_sweep(load_sweep(f), tmp_path / "o", workers=1, progress=False)
    tab = res.table()
    assert tab["error"][0] == "" and tab["rope_gap_percent"][0] > 0
    assert "infeasible" in tab["error"][1]
    res.write(tmp_path / "o")
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["failed_points"] == 1


def test_sweep_bad_options_are_one_line_errors(tmp_path, capsys, monkeypatch):
    import softstart.studies.sweep as sweep_mod
    f = _sweep_file(tmp_path, "law: linear\ngrid:\n  log.m_kg: [600, 1280]\n")
    out = tmp_path / "out"
    assert main(["sweep", str(f), "--out", str(out), "--workers", "0"]) == 2
    assert "--workers: expected a positive number" in capsys.readouterr().err and not out.exists()
    monkeypatch.setattr(sweep_mod, "DASK_TIMEOUT_S", 1)
    assert main(["sweep", str(f), "--out", str(out), "--dask", "tcp://127.0.0.1:9"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "--dask: expected the address of a running Dask scheduler" in err[0]
    assert not out.exists() and not journal_path(out).exists()


def test_the_committed_robust_start_holds_between_its_scenarios():
    """Issue 30: on the 7 x 7 grid over the scenarios' box (bench_robust.py's), the robust profile's worst rope
    and boom lie below the nominal optimal profile's, and its worst weighted overload within 0.5 % of the
    scenarios' (the grid points that were worse joined the scenarios)."""
    s = json.loads((ROOT / "results" / "paper_robust" / "robust" / "summary.json").read_text())["robust"]
    g = s["grid"]
    assert g["points"] == 49 and g["shape"] == [7, 7]
    for n in ("rope_tension_N", "boom_force_N"):
        assert g["worst_overload"]["robust"][n] < g["worst_overload"]["optimal"][n], n
    assert g["excess_percent"] <= 0.5
    assert len(s["scenarios"]) == 9 + len(g["added_scenarios"])
    assert [dict(sc["values"]) for sc in s["scenarios"][9:]] == g["added_scenarios"]


def test_the_box_grid_spans_the_scenarios():
    from softstart.scenarios import GRID, box_grid
    prob = softstart.Problem.from_yaml(ROOT / "problems" / "paper_robust.yaml")
    shape, cases = box_grid(prob)
    assert shape == (GRID, GRID) and len(cases) == GRID * GRID
    assert {c["log.m_kg"] for c in cases} >= {600.0, 2000.0} and {c["log.f0"] for c in cases} >= {0.5, 0.9}


def test_the_grid_finds_the_nine_scenarios_profile_wanting(problem, result):
    """The check between the scenarios, on the profile of the nine alone: some grid logs lie more than 0.5 %
    above its scenarios' worst (1.3006 on the rope in the issue), and they are the ones returned to join."""
    from softstart.studies.robust import GRID_ADD, GRID_TOL, grid_check
    g, worse = grid_check(problem, result.solution, result.nominal, result.trajectories)
    assert g["excess_percent"] > 100 * GRID_TOL and 0 < len(worse) <= GRID_ADD
    assert worse[0] == g["worst_point"]


def test_on_the_model_options_the_grids_worst_points_join_from_the_last_robust_start(monkeypatch):
    """On the model options the grid's worst points join the scenarios too (the grid was a check only there),
    and the next round's robust start starts from the last one with the grid's worst point, the first of the
    points added (``earlier``). The solves and the grid are stand-ins: the committed results/slack_robust has
    the real rounds (test_replay.py)."""
    from types import SimpleNamespace

    import softstart.studies.robust as study
    problem = softstart.Problem.from_yaml(ROOT / "problems" / "slack_robust.yaml")
    assert problem.params.hybrid
    calls, sols = [], []
    law = SimpleNamespace(increment_of=lambda p: None)
    nominal = SimpleNamespace(solution=SimpleNamespace(profile=lambda: law))

    def robust_start(problem, T, compiled, nominal_, rates, earlier=None):
        calls.append((len(problem.scenarios), earlier))
        sols.append(SimpleNamespace(T=1.5, structure=SimpleNamespace(N=30), starts=[SimpleNamespace(rate=np.zeros(30))]))
        return nominal, sols[-1], [], [], True

    worst = [{"log.m_kg": 833.3, "log.f0": 0.5}, {"log.m_kg": 1066.7, "log.f0": 0.5}]

    def grid_check(problem, sol, nominal_, trs):
        return {"points": 49, "excess_percent": 50.0 if len(calls) == 1 else 0.0}, worst if len(calls) == 1 else []

    monkeypatch.setattr(study, "robust_start", robust_start)
    monkeypatch.setattr(study, "grid_check", grid_check)
    monkeypatch.setattr(study, "play_scenarios", lambda problem, law, T: [])
    r = study.robust(problem)
    assert calls == [(9, None), (11, (sols[0], 9))]
    assert r.grid["added_scenarios"] == worst and "check_only" not in r.grid
    assert [dict(sc.values) for sc in r.problem.scenarios[9:]] == worst


@pytest.mark.slow  # a robust start and its grid rounds on each drawn crane
@pytest.mark.parametrize("i", [0, 1])
def test_the_grid_check_on_drawn_cranes(i, tmp_path):
    """The check between the scenarios on cranes drawn at random (tests/cranes.py), their log mass x0.5 to x1.5
    and f0 -0.15 to +0.15 as scenarios: after the rounds, no grid log lies more than 0.5 % above the scenarios'
    worst within GRID_ROUNDS rounds, and the grid's worst rope and boom are no worse than the nominal profile's."""
    import yaml
    from cranes import problem_file
    from softstart.studies.robust import GRID_TOL
    path = problem_file(i, tmp_path)
    d = yaml.safe_load(path.read_text(encoding="utf-8"))
    m, f0 = d["log"]["m_kg"], d["log"]["f0"]
    d["scenarios"] = {"values": {"log.m_kg": [m, 0.5 * m, 1.5 * m], "log.f0": [f0, max(0.2, f0 - 0.15), f0 + 0.15]}}
    path.write_text(yaml.safe_dump(d, sort_keys=False), encoding="utf-8")
    r = robust(softstart.Problem.from_yaml(path))
    g = r.grid
    assert g["excess_percent"] <= 100 * GRID_TOL, (i, g["excess_percent"], len(g["added_scenarios"]))
    for n in ("rope_tension_N", "boom_force_N"):
        assert g["worst_overload"]["robust"][n] <= g["worst_overload"]["optimal"][n] * (1 + 1e-6), (i, n)
