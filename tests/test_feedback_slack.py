"""Feedback starts on the model options (issue 31): the tension-limit law from a slack rope, with the log held by
static friction. The loop takes the slack up at the drum speed R/(c r^2), breaks the log away and brings it to
speed; its controller.casadi and its controller.st (run by ``tests/st.py``, as a PLC runs it) drive
``replay.py``'s own hybrid plant to the overloads the summary claims; and it runs on slack cranes drawn at
random."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import casadi
import numpy as np
import pytest
import yaml
from cranes import draw_slack_start
from replay import crane, play_loop
from st import FunctionBlock

import softstart
from softstart.cli import main
from softstart.control import TensionLimit
from softstart.studies.tune import loop

ROOT = Path(__file__).resolve().parents[1]
SLACK = ROOT / "problems" / "slack_feedback.yaml"
GAINS = {"kp_Nm_per_N": 0.005, "ki_Nm_per_N_s": 0.1, "rise_Nm_s": 1414.0, "phi_set": 1.186}


def st_step(path: Path, order: list):
    """controller.st as a PLC runs it, called as ``step(x_c, y) -> (u, x_c)`` (its state stays in the block)."""
    fb = FunctionBlock(path.read_text(encoding="utf-8"))
    i_s, i_w = order.index("rope_tension_N"), order.index("drum_speed_rad_s")

    def step(x_c, y):
        return fb(enable=True, tension_N=y[i_s], drum_speed_rad_s=y[i_w])["command_Nm"], x_c
    return step


@pytest.fixture(scope="module")
def slack_tuned(tmp_path_factory):
    """``softstart tune`` on problems/slack_feedback.yaml with fixed gains: (problem file, results)."""
    tmp = tmp_path_factory.mktemp("slack_tune")
    d = yaml.safe_load(SLACK.read_text(encoding="utf-8"))
    d["name"], d["controller"]["gains"] = "slack_fixed", GAINS
    path = tmp / "slack_fixed.yaml"
    path.write_text(yaml.safe_dump(d, sort_keys=False), encoding="utf-8")
    out = tmp / "out"
    assert main(["tune", str(path), "--out", str(out)]) == 0
    return path, out


def test_the_slack_loop_takes_up_at_the_take_up_speed_breaks_away_and_reaches_speed(slack_tuned):
    path, out = slack_tuned
    s = json.loads((out / "summary.json").read_text(encoding="utf-8"))["tune"]
    row = s["closed_loop"][0]
    rate = yaml.safe_load(path.read_text(encoding="utf-8"))["start"]["torque_rate_max_Nm_s"]
    assert row["max_command_rate_Nm_s"] <= rate * (1 + 1e-9)
    assert math.isfinite(row["time_to_speed_s"]) and row["time_to_speed_s"] > 0
    assert max(row["overload"]["rope_tension_N"], row["overload"]["boom_force_N"]) < 1.6
    problem = softstart.Problem.from_yaml(path)
    law = TensionLimit.of(problem, problem.controller, GAINS["kp_Nm_per_N"], GAINS["ki_Nm_per_N_s"],
                          GAINS["rise_Nm_s"], GAINS["phi_set"])
    tr = loop(problem, law, problem)
    assert tr.command.size == row["cycles"]
    events = tr.hybrid[1].events
    t_taut, before, after = events[0]
    assert before == ("slack", "stuck") and after == ("taut", "stuck")
    i = int(np.searchsorted(tr.t_fine, t_taut))
    # the drum met the rope near the take-up speed R/(c r^2) (its PI loop overshoots a little), below the 2R/(c r^2)
    # above which the rope throws it back
    assert 0.5 * law.w_take <= tr.Q[i, 3] <= 1.5 * law.w_take
    assert any(a[1] == "stuck" and b[1] == "forward" for _, a, b in events)  # broken away
    # the load cell sees the rope taut a few cycles after it is (at TAUT of the steady tension, the measurement a
    # cycle old); until then the command is the take-up's, near zero, and the rope swings the drum back a little
    assert np.min(tr.Q[:, 3]) >= -0.25 * law.w_take
    assert tr.controller_state[-1, 4] == 1.0  # the law saw the slack taken up


def test_the_slack_controller_casadi_replays_through_the_independent_hybrid_plant(slack_tuned):
    path, out = slack_tuned
    claims = json.loads((out / "summary.json").read_text(encoding="utf-8"))["tune"]["closed_loop"][0]
    controller = json.loads((out / "controller.json").read_text(encoding="utf-8"))
    step = casadi.Function.load(str(out / "controller.casadi"))
    replayed = play_loop(crane(path), controller, step, claims["cycles"])
    for n, v in replayed["overload"].items():
        assert v == pytest.approx(claims["overload"][n], rel=5e-3), n


@pytest.mark.parametrize("which", ["slack", "tight"])
def test_controller_st_run_as_a_plc_runs_it_plays_its_claims(which, slack_tuned, tmp_path):
    """controller.st, interpreted by tests/st.py once a cycle: it gives closed_loop.csv's commands from its
    measurements, and in the loop it drives replay.py's plant to the summary's overloads within 0.5 %."""
    if which == "slack":
        path, out = slack_tuned
    else:  # the paper's tight start, its nominal log, with the same gains
        d = yaml.safe_load((ROOT / "problems" / "paper_feedback.yaml").read_text(encoding="utf-8"))
        d.pop("scenarios")
        d["name"], d["controller"]["gains"] = "tight_fixed", {k: GAINS[k] for k in ("kp_Nm_per_N", "ki_Nm_per_N_s")}
        path, out = tmp_path / "tight_fixed.yaml", tmp_path / "out"
        path.write_text(yaml.safe_dump(d, sort_keys=False), encoding="utf-8")
        assert main(["tune", str(path), "--out", str(out)]) == 0
    controller = json.loads((out / "controller.json").read_text(encoding="utf-8"))
    order = controller["y"]
    step = st_step(out / "controller.st", order)
    with open(out / "closed_loop.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    ys = [[float(r[f"measured_{n}"]) for n in order] for r in rows]
    worst = 0.0
    for k, r in enumerate(rows):
        u, _ = step(None, ys[max(k - controller["delay_cycles"], 0)])
        worst = max(worst, abs(u - float(r["command_Nm"])) / max(abs(float(r["command_Nm"])), 1.0))
    assert worst < 1e-8  # the CSV holds 10 significant digits
    claims = json.loads((out / "summary.json").read_text(encoding="utf-8"))["tune"]["closed_loop"][0]
    replayed = play_loop(crane(path), controller, st_step(out / "controller.st", order), claims["cycles"])
    for n, v in replayed["overload"].items():
        assert v == pytest.approx(claims["overload"][n], rel=5e-3), n


def test_the_interpreter_refuses_what_it_cannot_read():
    text = (ROOT / "results" / "slack_feedback" / "tune" / "controller.st").read_text(encoding="utf-8")
    for broken in (text.replace("END_IF;", "", 1), text.replace("u := MIN(", "u := MIN_(", 1),
                   text.replace("command_Nm := u;", "CYCLE_S := u;")):
        with pytest.raises((SyntaxError, NameError)):
            FunctionBlock(broken)


@pytest.mark.parametrize("i", [0] + [pytest.param(i, marks=pytest.mark.slow) for i in (1, 2, 3, 4, 5)])
def test_the_slack_loop_runs_on_a_drawn_slack_crane(i, tmp_path):
    """A slack crane drawn at random (tests/cranes.draw_slack_start), its cap 0.1 above its breakaway tension, the
    ramp at a quarter of the rate limit: the loop takes the slack up, breaks the log away, brings it to speed within
    the rate limit (the log's speed near steady: some drawn cranes ring on the motor's characteristic for longer
    than the settle window), and replays through replay.py's hybrid plant within 0.5 %."""
    d = draw_slack_start(i)
    d["simulation"]["t_end_s"] = 40.0  # a long take-up: slack / (r * R / (c r^2)) is up to 15 s on these cranes
    path = tmp_path / "crane.yaml"
    path.write_text(yaml.safe_dump(d, sort_keys=False), encoding="utf-8")
    p = softstart.Problem.from_yaml(path).params
    phi = round(p.S_breakaway / p.steady["rope_tension_N"] + 0.1, 4)
    rate = d["start"]["torque_rate_max_Nm_s"]
    d["controller"] = {"cycle_s": 5.0e-3, "delay_cycles": 1, "seed": i, "phi": phi,
                       "sensors": {"rope_tension_N": {"noise_std": 20.0, "quantum": 5.0},
                                   "drum_speed_rad_s": {"noise_std": 0.005, "quantum": 1.0e-3}},
                       "gains": {"kp_Nm_per_N": 0.0, "ki_Nm_per_N_s": 0.0, "rise_Nm_s": rate / 4}}
    path.write_text(yaml.safe_dump(d, sort_keys=False), encoding="utf-8")
    problem = softstart.Problem.from_yaml(path)
    law = TensionLimit.of(problem, problem.controller, 0.0, 0.0, rate / 4)
    tr = loop(problem, law, problem)
    events = tr.hybrid[1].events
    assert events[0][1:] == (("slack", "stuck"), ("taut", "stuck"))
    assert any(a[1] == "stuck" and b[1] == "forward" for _, a, b in events)
    assert tr.controller_state[-1, 5] == 1.0  # the drum reached the hand-over speed, 98 % of steady
    assert tr.max_rate <= rate * (1 + 1e-9)
    step = law.step()
    controller = {"y": list(problem.controller.order), "x_c0": list(law.x0), "cycle_s": problem.controller.cycle,
                  "delay_cycles": problem.controller.delay}
    replayed = play_loop(crane(path), controller, step, tr.command.size)
    for n in replayed["overload"]:
        assert replayed["overload"][n] == pytest.approx(tr.overload(n), rel=5e-3), n
