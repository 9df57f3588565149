"""The optimal soft start: bound, verification, export, shortest start, infeasibility."""

import json
import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from softstart import ocp, starts
from softstart.cli import main
from softstart.ocp import lower_bound
from softstart.results import KEEP
from softstart.simulation import LOADS

MINMAX = ("rope_tension_N", "boom_force_N")


def solve_start(p, st):
    sol, tr, _, _ = starts.solve_verified(p, st)
    return sol, tr


@pytest.fixture(scope="session")
def optimal_1s(paper):
    return solve_start(paper.params, replace(paper.start, T=1.0))


ROOT_DIR = Path(__file__).resolve().parents[1]
# the problems whose ``softstart run`` results are committed (paper_robust commits its robust/ and map/,
# slack_start and paper_unilateral their ``simulate`` baselines only)
PROBLEMS = [p for p in sorted((ROOT_DIR / "problems").glob("*.yaml"))
            if (ROOT_DIR / "results" / p.stem / "profile.csv").exists()]
_RUNS = {}


def run_problem(tmp_path_factory, path: Path) -> Path:
    """``softstart run problems/NAME.yaml`` from the repository's root, as the README says, once per session."""
    if path.stem not in _RUNS:
        out = tmp_path_factory.mktemp("run") / path.stem
        cwd = os.getcwd()
        os.chdir(path.parents[1])
        try:
            assert main(["run", f"problems/{path.name}", "--out", str(out)]) == 0
        finally:
            os.chdir(cwd)
        _RUNS[path.stem] = out
    return _RUNS[path.stem]


@pytest.fixture(scope="session")
def run_out(tmp_path_factory, paper):
    return run_problem(tmp_path_factory, Path(paper.source))


def test_lower_bound_matches_notes(paper):
    # shared/model-notes.md: about 1.173 at T = 0.5 s, 1.087 at 1 s, 1.043 at 2 s
    for T, notes in ((0.5, 1.173), (1.0, 1.087), (2.0, 1.043)):
        assert lower_bound(paper.params, T)["rope_tension_N"] == pytest.approx(notes, abs=6e-4)


@pytest.mark.parametrize("T, within", [(1.0, 0.02), (2.0, 0.01)])
def test_verified_overloads_close_to_lower_bound(paper, optimal_1s, T, within):
    sol, tr = optimal_1s if T == 1.0 else solve_start(paper.params, replace(paper.start, T=T))
    lb = lower_bound(paper.params, T)
    for n in MINMAX:
        assert lb[n] <= tr.overload(n) <= lb[n] * (1 + within), n


def test_solution_never_beats_lower_bound(paper, optimal_1s):
    for T in (0.5, 1.0, 3.0):
        sol, tr = optimal_1s if T == 1.0 else solve_start(paper.params, replace(paper.start, T=T))
        lb = lower_bound(paper.params, T)
        for n in LOADS:
            assert tr.overload(n) >= lb[n] * (1 - 1e-9), (T, n)
            assert sol.planned_overload()[n] >= lb[n] * (1 - 1e-9), (T, n)


def test_resimulation_matches_optimiser(paper, optimal_1s):
    sol, tr = optimal_1s
    t, y = sol.sample("integrator")
    ss = paper.params.steady
    for n in ("rope_tension_N", "boom_force_N", "drive_torque_Nm", "drum_speed_rad_s", "log_speed_m_s"):
        verified = np.interp(t, tr.t, tr[n])
        assert np.max(np.abs(verified - y[n])) < 2e-3 * ss[n], n
    planned = sol.planned_overload()
    for n in LOADS:
        assert tr.overload(n) == pytest.approx(planned[n], rel=5e-3)


def test_sample_refine_agrees_with_integrator_grid(optimal_1s):
    sol, _ = optimal_1s
    t1, y1 = sol.sample("integrator")
    t2, y2 = sol.sample("integrator", refine=4)
    assert t2.size == 4 * (t1.size - 1) + 1
    assert np.allclose(y2["rope_tension_N"][::4], y1["rope_tension_N"], rtol=1e-4)
    tc, yc = sol.sample("control")
    assert tc.size == sol.N + 1 and np.allclose(yc["drive_torque_Nm"], sol.torque)


def test_ends_at_exact_steady_state(paper, optimal_1s):
    sol, tr = optimal_1s
    ss = paper.params.steady
    k = int(np.argmin(np.abs(tr.t - sol.T)))
    for n in ("drum_speed_rad_s", "log_speed_m_s", "rope_tension_N", "boom_force_N", "drive_torque_Nm"):
        assert tr[n][k] == pytest.approx(ss[n], rel=2e-3), n  # the steep characteristic amplifies speed errors
    # and stays there after the handover to the motor characteristic
    after = tr.t > sol.T + 0.01
    assert np.max(np.abs(tr["rope_tension_N"][after] / ss["rope_tension_N"] - 1)) < 2e-3


def test_exported_profile_respects_envelope_and_rate(paper, run_out):
    p, st = paper.params, paper.start
    rows = np.genfromtxt(run_out / "profile.csv", delimiter=",", names=True)
    t, M = rows["t_s"], rows["drum_torque_Nm"]
    assert t[0] == 0.0 and t[-1] == pytest.approx(st.T) and np.allclose(np.diff(t), st.export_period)
    assert np.all(M >= st.torque_min - 1e-9)
    char = p.motor_drum_torque(rows["drum_speed_rad_s"])
    assert np.all(M <= char * (1 + 1e-9))
    assert np.all(rows["characteristic_fraction"] <= 1 + 1e-9)
    assert np.max(np.abs(np.diff(M) / np.diff(t))) <= st.torque_rate_max * (1 + 1e-6)
    assert np.allclose(rows["motor_torque_Nm"] * p.i_w * p.eta, M)
    bp = np.genfromtxt(run_out / "profile_breakpoints.csv", delimiter=",", names=True)
    assert bp.size == st.breakpoints
    assert np.max(np.abs(np.diff(bp["drum_torque_Nm"]) / np.diff(bp["t_s"]))) <= st.torque_rate_max * (1 + 1e-6)


def test_summary_optimal_contract(run_out):
    s = json.loads((run_out / "summary.json").read_text())
    b, o = s["baseline"], s["optimal"]
    for key in ("peak", "steady", "overload", "settle_time_s"):
        assert o[key].keys() == b[key].keys()
    assert o["lower_bound"].keys() == set(LOADS) and o["gap_percent"].keys() == set(LOADS)
    assert o["solver"].keys() == {"status", "iterations"}  # timings stay out of committed files
    assert o["start_time_s"] == 1.0
    for n in MINMAX:
        assert o["overload"][n] < b["overload"][n] / 2
        assert o["gap_percent"][n] == pytest.approx(100 * (o["overload"][n] / o["lower_bound"][n] - 1))
    assert len(s["breakpoints"]["t_s"]) == 8
    # the optimum beats the conventional valve ramp of the same duration on what it minimises
    assert s["ramp"]["overload"].keys() == o["overload"].keys()
    for n in MINMAX:
        assert o["overload"][n] < s["ramp"]["overload"][n]
    assert (run_out / "comparison.md").read_text().count("|") > 20


# paper_shortest's run is the dearest (its comparison solves shortest starts under caps), paper_unilateral's
# repeats slack_start's path with fewer phases (issue 16's suite budget), and slack_start's (7.6 s) gave its
# place to a drawn slack crane run through the CLI and replayed (tests/test_slack_campaign.py, issue 30): slow;
# the others regenerate by default
SLOW_RUNS = ("paper_shortest", "paper_unilateral", "slack_start", "slack_paper_rate")


@pytest.mark.parametrize("path", [pytest.param(p, marks=pytest.mark.slow) if p.stem in SLOW_RUNS else p
                                  for p in PROBLEMS], ids=[p.stem for p in PROBLEMS])
def test_run_regenerates_committed_results(tmp_path_factory, path):
    """Every committed file of ``results/NAME/`` comes back within the reproducibility contract (byte for byte
    on the machine that made them; on any other, within the tolerances of ``softstart.reproducibility``)."""
    from reproduce import assert_reproduces
    from test_cli import ROOT
    out = run_problem(tmp_path_factory, path)
    committed_dir = ROOT / "results" / path.stem
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in committed_dir.iterdir()
                                                            if p.name not in KEEP and not p.name.startswith("."))
    assert_reproduces(out, committed_dir, skip=KEEP)


@pytest.mark.slow  # a second whole run; the default suite's byte-for-byte regeneration is the stronger check
def test_run_is_deterministic(paper, run_out, tmp_path, monkeypatch):
    from test_cli import ROOT
    monkeypatch.chdir(ROOT)
    out = tmp_path / "again"
    assert main(["run", "problems/paper.yaml", "--out", str(out)]) == 0
    names = sorted(p.name for p in run_out.iterdir())
    assert names == sorted(p.name for p in out.iterdir())
    assert "profile.csv" in names and "summary.json" in names and any(n.endswith(".png") for n in names)
    for name in names:  # CSV, Markdown, JSON and PNG alike
        assert (out / name).read_bytes() == (run_out / name).read_bytes(), name


def test_shortest_start_meets_caps(paper):
    caps = {"rope_tension_N": 1.15}
    st = replace(paper.start, objective="shortest", caps=caps)
    sol, tr = solve_start(paper.params, st)
    assert tr.overload("rope_tension_N") <= 1.15
    # and it is short: the lower bound says no start under T* can meet the cap
    lb = lower_bound(paper.params, sol.T)["rope_tension_N"]
    assert lb <= 1.15
    assert sol.T < 1.25 * ocp.shortest_bound(paper.params, caps)


def test_too_short_start_is_infeasible_with_shortest_time(paper, paper_copy, tmp_path, capsys):
    """Too short for the motor envelope: Ipopt finds no profile (``StartInfeasible``, which the CLI turns into the
    one-line error with the shortest feasible start)."""
    text = paper_copy.read_text().replace("T_s: 1.0 ", "T_s: 0.1 ")
    paper_copy.write_text(text)
    out = tmp_path / "out"
    assert main(["run", str(paper_copy), "--out", str(out)]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "infeasible" in err and "shortest feasible start" in err
    assert "start.T_s" in err and "Traceback" not in err
    assert not out.exists()


def test_verification_excess_triggers_refinement(paper, monkeypatch):
    monkeypatch.setattr(starts, "VERIFY_TOL", -1.0)  # every verification now "fails"
    monkeypatch.setattr(starts, "MAX_REFINEMENTS", 1)
    sol, tr, notes, within = starts.solve_verified(paper.params, replace(paper.start, N=20, M=3))
    assert sol.settings.M == 6 and sol.structure.M == 6 and not within
    assert len(notes) == 2
    assert "refined to M = 6" in notes[0] and "still" in notes[1]


@pytest.mark.slow  # 8 s of a whole run; the refinement itself is test_verification_excess_triggers_refinement
def test_refinement_is_reported_loudly(paper_copy, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(starts, "VERIFY_TOL", -1.0)
    monkeypatch.setattr(starts, "MAX_REFINEMENTS", 1)
    # one law in the comparison: the refinements reported are the optimal start's, and every other solve of the
    # comparison would refine too (about 80 s of the suite)
    paper_copy.write_text(paper_copy.read_text().replace("N: 100 ", "N: 20 ").replace("M: 4 ", "M: 5 ")
                          + "laws: [abrupt]\n")
    out = tmp_path / "out"
    assert main(["run", str(paper_copy), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert err.count("WARNING") == 2 and "refined to M = 10" in err
    s = json.loads((out / "summary.json").read_text())["optimal"]["verification"]
    assert len(s["refinements"]) == 2 and s["within_tolerance"] is False


def test_pressure_column_from_motor_displacement(paper, optimal_1s):
    from softstart.reports import _profile_rows
    _, tr = optimal_1s
    p = replace(paper.params, motor_displacement_m3_rev=2.0e-5)  # 20 cm^3 per revolution
    t = np.array([0.0, 0.5, 1.0])
    M = np.interp(t, tr.t, tr["drive_torque_Nm"])
    cols = _profile_rows(p, t, M, np.interp(t, tr.t, tr["drum_speed_rad_s"]), np.interp(t, tr.t, tr["log_speed_m_s"]))
    assert np.allclose(cols["pressure_Pa"] * 2.0e-5 / (2 * np.pi), M / (p.i_w * p.eta))
    assert "pressure_Pa" not in _profile_rows(paper.params, t, M, None, None)


def test_controller_exports_play_back(tmp_path_factory, paper):
    """The 11- and 32-point tables and the ST literal re-simulate to the overloads reported for them."""
    import re as _re

    from softstart.drives import TorqueProfile, make_law
    from softstart.starts import play as run_law
    out = run_problem(tmp_path_factory, Path(paper.source))  # the session's run, shared with the tests above
    ex = json.loads((out / "summary.json").read_text())["exports"]
    for k in (11, 32):
        rows = np.genfromtxt(out / f"profile_table_{k}.csv", delimiter=",", names=True)
        assert rows.size == k and np.all(np.diff(rows["t_s"]) > 0)
        tr = run_law(paper, TorqueProfile(rows["t_s"], rows["drum_torque_Nm"]), paper.start.T)
        for n, v in ex[f"profile_table_{k}"]["overload"].items():
            assert tr.overload(n) == pytest.approx(v, rel=1e-6), (k, n)
    st = (out / "profile_table.st").read_text()
    pts = [(int(x), int(y)) for x, y in _re.findall(r"\(X := (\d+), Y := (-?\d+)\)", st)]
    assert "ARRAY[0..10] OF POINT" in st and len(pts) == 11
    assert [x for x, _ in pts] == ex["profile_table_st"]["t_ms"]
    assert [y for _, y in pts] == ex["profile_table_st"]["drum_torque_Nm"]
    t, M = np.array(pts, dtype=float).T
    tr = run_law(paper, TorqueProfile(t / 1e3, M), paper.start.T)
    assert tr.overload("rope_tension_N") == pytest.approx(ex["profile_table_st"]["overload"]["rope_tension_N"],
                                                          rel=1e-9)
    amp = ex["amplifier"]
    assert amp["holding_share"] <= amp["level_share"] < 1 and 0 < amp["ramp_ms"] <= 1e3 * paper.start.T
    tr = run_law(paper, make_law(paper, "amplifier", 1.0, {"level": amp["level_share"],
                                                           "ramp_s": amp["ramp_ms"] / 1e3}), 1.0)
    assert tr.overload("boom_force_N") == pytest.approx(amp["overload"]["boom_force_N"], rel=1e-9)
