"""The Pareto front: verified points above the lower bound and close to it, the shortest start on it."""

import json
from dataclasses import replace

import numpy as np
import pytest
from reproduce import assert_reproduces
from conftest import ROOT

import softstart
from softstart import ocp
from softstart.cli import main
from softstart.problem import load


@pytest.fixture(scope="module")
def front(paper):
    return softstart.pareto(paper, T_grid=[0.6, 1.0, 1.5, 2.5])


def test_points_above_bound_and_close(front):
    tab = front.table()
    assert np.all(tab["rope_overload"] >= tab["rope_lower_bound"] * (1 - 1e-9))
    for T, gap in zip(tab["start_time_s"], tab["rope_gap_percent"]):
        if T >= 1.5:
            assert gap <= 1.0, T
        elif T >= 1.0:
            assert gap <= 2.0, T
    assert np.all(np.diff(tab["rope_overload"]) < 0)  # a longer start never costs more
    assert all(pt.within_tolerance for pt in front.points)
    for pt in front.points:  # the optimum beats the valve ramp of the same T
        assert pt.overload["rope_tension_N"] < pt.ramp_overload["rope_tension_N"]


def test_shortest_start_lies_on_the_front(paper):
    shortest = load(ROOT / "problems" / "paper_shortest.yaml")
    s = shortest.optimise()
    cap_overload = max(s.summary()["overload"][n] for n in shortest.start.caps)
    on_front = softstart.pareto(replace(paper, start=replace(paper.start, weights=shortest.start.weights)),
                                T_grid=[s.T]).points[0]
    assert max(on_front.overload[n] for n in shortest.start.caps) == pytest.approx(cap_overload, rel=3e-3)
    # and any shorter start on the front breaks the caps
    shorter = softstart.pareto(paper, T_grid=[0.95 * s.T]).points[0]
    assert max(shorter.overload[n] for n in shortest.start.caps) > max(shortest.start.caps.values())


def test_warm_start_reuses_one_transcription(paper):
    a = ocp.solve(paper.params, paper.start, 1.0)
    b = ocp.solve(paper.params, paper.start, 1.1, warm=a)
    assert a.structure == b.structure
    cold = ocp.solve(paper.params, paper.start, 1.1)
    assert b.objective == pytest.approx(cold.objective, rel=5e-4)  # warm solves stop at tol 1e-6


def test_pareto_command_regenerates_committed_front(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(ROOT)
    out = tmp_path / "pareto"
    assert main(["pareto", "problems/paper.yaml", "--out", str(out)]) == 0
    committed = ROOT / "results" / "paper" / "pareto"
    assert sorted(p.name for p in out.iterdir()) == ["pareto.csv", "pareto.json", "pareto.png", "report.html"]
    assert_reproduces(out, committed)
    header = (out / "pareto.csv").read_text().splitlines()[0]
    assert header == ("start_time_s,rope_overload,boom_overload,torque_overload,rope_lower_bound,"
                      "rope_gap_percent,iterations,seconds")
    s = json.loads((out / "pareto.json").read_text())["pareto"]
    assert len(s["points"]) == 40 and s["settings"]["T_min_s"] == 0.5 and s["settings"]["T_max_s"] == 3.0
    assert s["max_gap_percent"]["T_at_least_1.5_s"] <= 1.0 and s["max_gap_percent"]["T_at_least_1_s"] <= 2.0
    assert "timings:" in capsys.readouterr().out


def test_points_too_short_for_the_caps_are_empty_rows():
    shortest = load(ROOT / "problems" / "paper_shortest.yaml")  # rope and boom capped at 1.15
    front = softstart.pareto(shortest, T_grid=[0.6, 0.8])
    assert front.summary()["infeasible_start_times_s"] == [0.6]
    rows = front.csv().splitlines()
    assert rows[1].startswith("0.6,,,,") and "shortest feasible start" in front.points[0].infeasible
    assert front.points[1].overload["rope_tension_N"] <= 1.15
