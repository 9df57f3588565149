"""Feedback starts (issue 31): the closed loop, ``softstart tune``, and the controller's files replayed outside
softstart: controller.casadi in a fresh interpreter and through ``replay.py``'s own plant, controller.c compiled
by gcc and run in the loop (software in the loop), controller.st parsed by blark."""

from __future__ import annotations

import ctypes
import math
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from cranes import problem_file
from replay import crane, play_loop

import softstart
from softstart.cli import main
from softstart.control import TensionLimit
from softstart.simulation import closed_loop
from softstart.studies.tune import loop

ROOT = Path(__file__).resolve().parents[1]
FEEDBACK = ROOT / "problems" / "paper_feedback.yaml"
SENSORS = {"rope_tension_N": {"noise_std": 50.0, "quantum": 10.0}, "drum_speed_rad_s": {"noise_std": 0.01,
                                                                                        "quantum": 1.0e-3}}


def nominal_file(tmp_path: Path, gains=None) -> Path:
    """problems/paper_feedback.yaml without its scenarios (the nominal log only), with fixed ``gains``."""
    d = yaml.safe_load(FEEDBACK.read_text(encoding="utf-8"))
    d.pop("scenarios")
    d["name"] = "feedback_nominal"
    if gains is not None:
        d["controller"]["gains"] = gains
    path = tmp_path / "feedback_nominal.yaml"
    path.write_text(yaml.safe_dump(d, sort_keys=False), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    """``softstart tune`` on the nominal log with fixed gains that make the PI act: (problem file, results)."""
    tmp = tmp_path_factory.mktemp("tune")
    path = nominal_file(tmp, {"kp_Nm_per_N": 0.005, "ki_Nm_per_N_s": 0.1})
    out = tmp / "out"
    assert main(["tune", str(path), "--out", str(out)]) == 0
    return path, out


def test_the_loop_keeps_the_rate_limit_and_brings_the_log_to_speed(tuned):
    path, out = tuned
    s = json.loads((out / "summary.json").read_text(encoding="utf-8"))["tune"]
    rate = yaml.safe_load(path.read_text(encoding="utf-8"))["start"]["torque_rate_max_Nm_s"]
    for row in s["closed_loop"]:
        assert row["max_command_rate_Nm_s"] <= rate * (1 + 1e-9)
        assert 0 < row["time_to_speed_s"] < 5.0
        # a start, not an abrupt one: far below the paper's abrupt overloads (2.4 to 4.6)
        assert max(row["overload"]["rope_tension_N"], row["overload"]["boom_force_N"]) < 1.6
    assert {"controller.casadi", "controller.json", "controller.c", "controller.h", "controller.st", "tune.md",
            "closed_loop.csv", "report.html"} <= {p.name for p in out.iterdir()}


def test_controller_casadi_loads_without_softstart_and_replays_its_claims(tuned):
    """controller.casadi in a fresh interpreter gives the commands of closed_loop.csv; driven through
    replay.py's own plant (no softstart code) it gives the summary's overloads within 0.5 %."""
    path, out = tuned
    code = ("import sys, json, csv, casadi\n"
            f"f = casadi.Function.load({str(out / 'controller.casadi')!r})\n"
            f"c = json.load(open({str(out / 'controller.json')!r}))\n"
            f"rows = list(csv.DictReader(open({str(out / 'closed_loop.csv')!r})))\n"
            "x = casadi.DM(c['x_c0']); worst = 0.0\n"
            "ys = [[float(r['measured_' + n]) for n in c['y']] for r in rows]\n"
            "for k, r in enumerate(rows):\n"
            "    u, x = f(x, ys[max(k - c['delay_cycles'], 0)])\n"
            "    worst = max(worst, abs(float(u) - float(r['command_Nm'])) / abs(float(r['command_Nm'])))\n"
            "assert 'softstart' not in sys.modules\n"
            "print(worst)\n")
    worst = float(subprocess.run([sys.executable, "-I", "-c", code], check=True, capture_output=True,
                                 text=True).stdout)
    assert worst < 1e-8  # the CSV holds 10 significant digits
    s = json.loads((out / "summary.json").read_text(encoding="utf-8"))["tune"]
    claims = s["closed_loop"][0]
    import casadi
    step = casadi.Function.load(str(out / "controller.casadi"))
    controller = json.loads((out / "controller.json").read_text(encoding="utf-8"))
    replayed = play_loop(crane(path), controller, step, claims["cycles"])
    for n, v in replayed["overload"].items():
        assert v == pytest.approx(claims["overload"][n], rel=5e-3), n


@pytest.mark.skipif(shutil.which("gcc") is None and not os.environ.get("CI"),
                    reason="gcc (Debian's gcc package) is not installed; CI installs it")
def test_controller_c_in_the_loop_gives_the_python_loops_commands(tuned, tmp_path):
    """Software in the loop: controller.c built by gcc, called through ctypes once a cycle against the plant,
    gives the Python loop's command sequence within a relative 1e-9."""
    path, out = tuned
    lib = tmp_path / "controller.so"
    subprocess.run(["gcc", "-O2", "-shared", "-fPIC", "-o", str(lib), str(out / "controller.c")], check=True)
    so = ctypes.CDLL(str(lib))
    controller = json.loads((out / "controller.json").read_text(encoding="utf-8"))
    name = controller["c_function"]
    fn = getattr(so, name)
    real = ctypes.c_double
    n_x, n_y = len(controller["x_c0"]), len(controller["y"])

    def step(x_c, y):
        x_in, y_in = (real * n_x)(*np.ravel(x_c)), (real * n_y)(*np.ravel(y))
        u_out, x_out = (real * 1)(), (real * n_x)()
        ptr = ctypes.POINTER(real)
        arg = (ptr * 2)(ctypes.cast(x_in, ptr), ctypes.cast(y_in, ptr))
        res = (ptr * 2)(ctypes.cast(u_out, ptr), ctypes.cast(x_out, ptr))
        w = (real * 64)()
        iw = (ctypes.c_longlong * 64)()
        assert fn(arg, res, iw, w, 0) == 0
        return u_out[0], np.array(x_out[:])

    problem = softstart.Problem.from_yaml(path)
    c, sim = problem.controller, problem.simulation
    law = TensionLimit.of(problem, c, **{"kp": 0.005, "ki": 0.1})
    python = loop(problem, law, problem)
    in_c = closed_loop.run(problem.params, step, law.x0, c, sim.t_end, problem.start.settle_window,
                           dt_out=sim.dt_out, rtol=sim.rtol, atol=sim.atol)
    assert in_c.command.shape == python.command.shape
    assert np.allclose(in_c.command, python.command, rtol=1e-9, atol=0)


def test_controller_st_parses_with_blark(tuned):
    import blark  # noqa: F401 -- a test dependency (pyproject: test extras)
    from blark.parse import parse_source_code
    _, out = tuned
    text = (out / "controller.st").read_text(encoding="utf-8")
    parsed = parse_source_code(text)
    assert parsed.exception is None, parsed.exception
    blocks = parsed.transform().items
    assert [type(b).__name__ for b in blocks] == ["FunctionBlock"] and str(blocks[0].name) == "SOFTSTART_TENSION_LIMIT"
    assert parse_source_code(text.replace("IF started THEN", "IF started THEN THEN")).exception is not None
    for key in ("KP", "KI", "PHI_SET", "RISE", "CYCLE_S", "RATE"):
        assert f"    {key} : LREAL := " in text


@pytest.mark.parametrize("i", [3] + [pytest.param(i, marks=pytest.mark.slow) for i in (0, 1, 2, 4, 5, 6, 7, 8, 9)])
def test_tune_picks_the_best_of_its_candidates_on_a_drawn_crane(i, tmp_path):
    """A crane drawn at random (tests/cranes.py) with the file's sensors: tune keeps the candidate that reaches
    speed soonest among those within the cap phi (else the lowest worst weighted overload); its loop keeps the
    rate limit, and a candidate within the cap is within it on the crane."""
    from softstart.studies.tune import tune
    path = problem_file(i, tmp_path, laws=["abrupt"])
    d = yaml.safe_load(path.read_text(encoding="utf-8"))
    d["controller"] = {"cycle_s": 5.0e-3, "delay_cycles": 1, "seed": 2, "sensors": SENSORS}
    path.write_text(yaml.safe_dump(d, sort_keys=False), encoding="utf-8")
    result = tune(softstart.Problem.from_yaml(path))
    s = result.summary()
    reach = [c for c in s["candidates"] if c["worst_time_to_speed_s"] is not None]
    within = [c for c in reach if c["worst_weighted_overload"] <= s["phi"]]
    chosen = next(c for c in s["candidates"] if all(c[k] == v for k, v in s["gains"].items()))
    if within:
        assert chosen["worst_time_to_speed_s"] == min(c["worst_time_to_speed_s"] for c in within)
        assert s["worst_weighted_overload"] <= s["phi"]
    else:
        assert chosen["worst_weighted_overload"] == min(c["worst_weighted_overload"] for c in reach)
    assert s["closed_loop"][0]["max_command_rate_Nm_s"] <= d["start"]["torque_rate_max_Nm_s"] * (1 + 1e-9)
    assert s["gains"]["rise_Nm_s"] <= d["start"]["torque_rate_max_Nm_s"] and 1 < s["gains"]["phi_set"] <= s["phi"]
    # the tuned controller, written and loaded as a drive loads it, replayed through replay.py's own plant
    result.write(tmp_path / "out")
    import casadi
    step = casadi.Function.load(str(tmp_path / "out" / "controller.casadi"))
    controller = json.loads((tmp_path / "out" / "controller.json").read_text(encoding="utf-8"))
    claims = s["closed_loop"][0]
    replayed = play_loop(crane(path), controller, step, claims["cycles"])
    for n, v in replayed["overload"].items():
        assert v == pytest.approx(claims["overload"][n], rel=5e-3), n
    # tuned.yaml plays the tuned law wherever a law is named (here simulate --law tension-limit)
    from softstart.starts import make_law, play
    tuned = softstart.Problem.from_yaml(tmp_path / "out" / "tuned.yaml")
    assert tuned.controller.gains == pytest.approx(s["gains"])
    tr = play(tuned, make_law(tuned, "tension-limit", tuned.start.T), tuned.start.T)
    for n in ("rope_tension_N", "boom_force_N"):
        assert tr.overload(n) == pytest.approx(claims["overload"][n], rel=2e-3), n


def test_a_feedback_law_is_a_law_in_compare_and_map(tmp_path):
    """``tension-limit`` in the registry: ``compare`` gives its closed loop's figures (no start time to the
    caps), and each point of ``map`` is the closed loop on that point's log."""
    import csv
    d = yaml.safe_load(nominal_file(tmp_path, {"kp_Nm_per_N": 0.005, "ki_Nm_per_N_s": 0.1}).read_text("utf-8"))
    d["laws"] = ["tension-limit"]
    path = tmp_path / "compare.yaml"
    path.write_text(yaml.safe_dump(d, sort_keys=False), encoding="utf-8")
    assert main(["compare", str(path), "--out", str(tmp_path / "c")]) == 0
    row = json.loads((tmp_path / "c" / "summary.json").read_text("utf-8"))["comparison"]["laws"]["tension-limit"]
    problem = softstart.Problem.from_yaml(path)
    law = TensionLimit.of(problem, problem.controller, 0.005, 0.1)
    ref = loop(problem, law, problem)
    for n in ("rope_tension_N", "boom_force_N", "drive_torque_Nm"):
        # the comparison's trajectory is refined between the loop's samples: its peaks can only be higher
        assert ref.overload(n) * (1 - 1e-9) <= row["overload"][n] <= ref.overload(n) * 1.002, n
    assert "tension-limit feedback" in row["drive"]
    assert main(["map", str(path), "--x", "log.m_kg:600:2000:2", "--y", "log.f0:0.5:0.9:2", "--laws",
                 "tension-limit", "--out", str(tmp_path / "m")]) == 0
    with open(tmp_path / "m" / "map.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4
    for r in rows:
        point = problem.with_overrides({"log.m_kg": float(r["log_m_kg"]), "log.f0": float(r["log_f0"])})
        rope = loop(problem, law, point).overload("rope_tension_N")
        assert float(r["tension-limit_rope_overload"]) == pytest.approx(rope, rel=2e-3), r


def _three_logs(tmp_path) -> Path:
    d = yaml.safe_load(nominal_file(tmp_path, {"kp_Nm_per_N": 0.005, "ki_Nm_per_N_s": 0.1}).read_text("utf-8"))
    d["scenarios"] = {"values": {"log.m_kg": [1280, 900, 1600]}}
    path = tmp_path / "three.yaml"
    path.write_text(yaml.safe_dump(d, sort_keys=False), encoding="utf-8")
    return path


def test_the_grid_check_plays_the_law_between_the_scenarios(tmp_path):
    """The tuned law on the dense grid over the scenarios' box: the scenarios' own logs are grid points, so the
    grid's worst is at least theirs, and it lies on the grid."""
    from softstart.scenarios import GRID
    from softstart.studies.tune import _weighted, grid_check
    problem = softstart.Problem.from_yaml(_three_logs(tmp_path))
    law = TensionLimit.of(problem, problem.controller, 0.005, 0.1)
    trs = [loop(problem, law, sc.problem) for sc in problem.scenarios]
    g = grid_check(problem, law, trs)
    assert g["points"] == GRID and g["failed_points"] == 0
    assert g["worst_weighted"] >= max(_weighted(problem, tr) for tr in trs) * (1 - 1e-3)
    assert g["worst_point"]["log.m_kg"] in np.linspace(900, 1600, GRID)


@pytest.mark.slow  # the robust start's compile and solve: 7 s on an empty cache
def test_tune_checks_its_law_on_the_box_grid_and_compares_the_robust_profile(tmp_path):
    """With scenarios, tune plays the tuned law on the dense grid over their box (the scenarios' own logs are
    grid points, so the grid's worst is at least theirs) and compares the open-loop robust profile."""
    from softstart.scenarios import GRID
    from softstart.studies.tune import tune
    s = tune(softstart.Problem.from_yaml(_three_logs(tmp_path))).summary()
    g = s["grid"]
    assert g["points"] == GRID and g["failed_points"] == 0
    assert g["worst_weighted"] >= s["worst_weighted_overload"] * (1 - 1e-3)
    assert g["worst_point"]["log.m_kg"] in np.linspace(900, 1600, GRID)
    assert all({"oracle", "open_loop_optimal", "open_loop_robust", "feedback"} <= set(r) for r in s["comparison"])
    # each log's own optimum is the best a start can do on it: no start beats its oracle by more than the
    # verification's tolerance
    for r in s["comparison"]:
        best = max(r["oracle"]["rope_tension_N"], r["oracle"]["boom_force_N"])
        for kind in ("open_loop_optimal", "open_loop_robust", "feedback"):
            assert max(r[kind]["rope_tension_N"], r[kind]["boom_force_N"]) >= best * (1 - 5e-3), (r["scenario"], kind)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper_feedback", "paper_nmpc", "slack_feedback"])
def test_tune_command_regenerates_the_committed_result(name, tmp_path, monkeypatch):
    from reproduce import assert_reproduces
    monkeypatch.chdir(ROOT)  # the problem's source is recorded as given, as scripts/regenerate-results gives it
    assert main(["tune", f"problems/{name}.yaml", "--out", str(tmp_path / "tune")]) == 0
    assert_reproduces(tmp_path / "tune", ROOT / "results" / name / "tune")


@pytest.mark.slow  # a robust solve over three logs
def test_robust_compares_the_feedback_laws_of_a_controller_section(tmp_path):
    """``robust`` on a file with a controller: section puts each feedback law beside the robust and nominal
    profiles, its overloads those of its closed loop on each scenario."""
    from softstart.studies.robust import robust
    problem = softstart.Problem.from_yaml(_three_logs(tmp_path))
    result = robust(problem, check_grid=False)
    assert result.profiles == ("robust", "optimal", "tension-limit", "nmpc")
    over = result.overloads()["tension-limit"]
    law = TensionLimit.of(problem, problem.controller, 0.005, 0.1)
    for k, sc in enumerate(problem.scenarios):
        ref = loop(problem, law, sc.problem).overload("boom_force_N")
        assert ref * (1 - 1e-9) <= over["boom_force_N"][k] <= ref * 1.002
    assert result.markdown().splitlines()[4] == "| | robust | nominal optimal | tension-limit | nmpc |"


def nmpc_file(tmp_path: Path, base: Path | None = None, scenarios: bool = False) -> Path:
    """problems/paper_nmpc.yaml (or a drawn crane's file with its sensors), without its scenarios unless asked."""
    d = yaml.safe_load((base or ROOT / "problems" / "paper_nmpc.yaml").read_text(encoding="utf-8"))
    if not scenarios:
        d.pop("scenarios", None)
    d["controller"] = d.get("controller") or {"cycle_s": 5.0e-3, "delay_cycles": 1, "seed": 2, "sensors": SENSORS}
    d["controller"]["law"] = "nmpc"
    path = tmp_path / "nmpc.yaml"
    path.write_text(yaml.safe_dump(d, sort_keys=False), encoding="utf-8")
    return path


@pytest.mark.parametrize("i", [None] + [pytest.param(i, marks=pytest.mark.slow) for i in (0, 1, 2, 3, 4, 5)])
def test_nmpc_keeps_the_cap_and_the_rate_and_replays_its_claims(i, tmp_path):
    """The NMPC with its EKF, the file's noise and a cycle of delay, on the paper's log (None) and on drawn
    cranes: the command within the rate limit, rope and boom within 1 % of the cap phi, the log at speed; the
    same controller driving replay.py's own plant gives the same peaks within 0.5 %."""
    from softstart.control import Nmpc
    base = None if i is None else problem_file(i, tmp_path, laws=["abrupt"])
    path = nmpc_file(tmp_path, base)
    problem = softstart.Problem.from_yaml(path)
    law = Nmpc.of(problem, problem.controller)
    tr = loop(problem, law, problem)
    assert tr.max_rate <= problem.start.torque_rate_max * (1 + 1e-9)
    for n in ("rope_tension_N", "boom_force_N"):
        assert tr.overload(n) <= 1.01 * law.phi, (n, tr.overload(n), law.phi)
    assert math.isfinite(tr.time_to_speed) and tr.time_to_speed < 3.0
    assert tr.solve_time_ms() is not None
    replayed = play_loop(crane(path), {"y": list(problem.controller.order), "cycle_s": law.cycle,
                                       "delay_cycles": law.delay, "x_c0": list(law.x0)}, law.step(), tr.command.size)
    for n, v in replayed["overload"].items():
        assert v == pytest.approx(tr.overload(n), rel=5e-3), n


def test_the_nmpcs_exported_step_loads_without_softstart_and_plays_its_commands(tmp_path):
    """The NMPC's controller.casadi (its step with sqpmethod and qrqp, ``Nmpc.function``) loads with
    casadi.Function.load in a fresh interpreter without softstart, and from controller.json's x_c0 gives the
    commands the same Function gives in this process for the same measurements."""
    from softstart.control import Nmpc
    from softstart.studies.tune import write_controller
    problem = softstart.Problem.from_yaml(nmpc_file(tmp_path))
    law = Nmpc.of(problem, problem.controller)
    write_controller(law, tmp_path)
    f = law.function()
    rng = np.random.default_rng(0)
    ys = [[9086.18 + 50 * rng.standard_normal(), 0.01 * k] for k in range(4)]
    x, here = law.x0, []
    for y in ys:
        u, x = f(x, y)
        here.append(float(u))
    np.save(tmp_path / "x0.npy", law.x0)
    code = ("import sys, json, casadi, numpy as np\n"
            f"f = casadi.Function.load({str(tmp_path / 'controller.casadi')!r})\n"
            f"x = np.load({str(tmp_path / 'x0.npy')!r})\n"
            f"out = []\nfor y in {ys!r}:\n    u, x = f(x, y)\n    out.append(float(u))\n"
            "assert 'softstart' not in sys.modules\nprint(json.dumps(out))\n")
    there = json.loads(subprocess.run([sys.executable, "-I", "-c", code], check=True, capture_output=True,
                                      text=True).stdout)
    assert there == pytest.approx(here, rel=1e-12)
    assert here[0] > law.p.r * ys[0][0] * 0.99  # a command near the holding torque, rising


@pytest.mark.slow  # gcc takes 9 s on the NMPC's generated C
@pytest.mark.skipif(shutil.which("gcc") is None and not os.environ.get("CI"),
                    reason="gcc (Debian's gcc package) is not installed; CI installs it")
def test_the_nmpcs_c_in_the_loop_gives_its_functions_commands(tmp_path):
    """Software in the loop for the NMPC: its generated C (sqpmethod and qrqp), built by gcc and called through
    ctypes once a cycle against the plant, gives the command sequence of the CasADi Function within a relative
    1e-9, and keeps rope and boom within 1 % of the cap on the paper's log."""
    from softstart.control import Nmpc
    from softstart.studies.tune import write_controller
    problem = softstart.Problem.from_yaml(nmpc_file(tmp_path))
    c, sim = problem.controller, problem.simulation
    law = Nmpc.of(problem, c)
    write_controller(law, tmp_path)
    lib = tmp_path / "controller.so"
    subprocess.run(["gcc", "-O2", "-shared", "-fPIC", "-o", str(lib), str(tmp_path / "controller.c"), "-lm"],
                   check=True)
    so = ctypes.CDLL(str(lib))
    real, cint = ctypes.c_double, ctypes.c_longlong
    sizes = [cint() for _ in range(4)]
    so.softstart_controller_work(*[ctypes.byref(v) for v in sizes])
    n_arg, n_res, n_iw, n_w = (v.value for v in sizes)
    so.softstart_controller_incref()
    mem = so.softstart_controller_checkout()
    iw, w = (cint * max(n_iw, 1))(), (real * max(n_w, 1))()
    nx, ptr = law.x0.size, ctypes.POINTER(real)

    def step(x_c, y):
        x_in, y_in, u_out, x_out = (real * nx)(*np.ravel(x_c)), (real * 2)(*np.ravel(y)), (real * 1)(), (real * nx)()
        arg, res = (ptr * max(n_arg, 2))(), (ptr * max(n_res, 2))()
        arg[0], arg[1] = ctypes.cast(x_in, ptr), ctypes.cast(y_in, ptr)
        res[0], res[1] = ctypes.cast(u_out, ptr), ctypes.cast(x_out, ptr)
        assert so.softstart_controller(arg, res, iw, w, mem) == 0
        return u_out[0], np.array(x_out[:])

    run = lambda s: closed_loop.run(problem.params, s, law.x0, c, sim.t_end, problem.start.settle_window,  # noqa: E731
                                    dt_out=sim.dt_out, rtol=sim.rtol, atol=sim.atol)
    in_c, function = run(step), run(law.function())
    assert in_c.command.shape == function.command.shape
    assert np.allclose(in_c.command, function.command, rtol=1e-9, atol=0)
    for n in ("rope_tension_N", "boom_force_N"):
        assert in_c.overload(n) <= 1.01 * law.phi, n


@pytest.mark.slow  # the exported step in CasADi's virtual machine: about 6 ms a cycle, twice over 600 cycles
def test_the_nmpcs_controller_casadi_replays_its_claims_through_the_independent_plant(tmp_path):
    """The NMPC's controller.casadi, loaded as a drive loads it, drives replay.py's own plant (no softstart
    code) to the peaks it gives in softstart's closed loop, within 0.5 %."""
    import casadi
    from softstart.control import Nmpc
    from softstart.studies.tune import write_controller
    path = nmpc_file(tmp_path)
    problem = softstart.Problem.from_yaml(path)
    c, sim = problem.controller, problem.simulation
    law = Nmpc.of(problem, c)
    write_controller(law, tmp_path)
    step = casadi.Function.load(str(tmp_path / "controller.casadi"))
    claims = closed_loop.run(problem.params, step, law.x0, c, sim.t_end, problem.start.settle_window,
                             dt_out=sim.dt_out, rtol=sim.rtol, atol=sim.atol)
    replayed = play_loop(crane(path), {"y": list(c.order), "cycle_s": c.cycle, "delay_cycles": c.delay,
                                       "x_c0": list(law.x0)}, step, claims.command.size)
    for n, v in replayed["overload"].items():
        assert v == pytest.approx(claims.overload(n), rel=5e-3), n
