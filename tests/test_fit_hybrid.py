"""The fit of the model options (issue 32): a slack unilateral rope and a log held by static friction.

The records come from ``tests/replay.py``'s hybrid model (LSODA restarted at every switch, the equations typed
anew). The fit switches modes exactly, where its own RK4 intervals cross the guards, with each switching time a
variable of its sample interval (``ocp.estimation.hybrid_modes``); the slack's first value comes from the
take-up the record shows.
"""

import copy
import json
import math

import numpy as np
import pytest
import yaml
from conftest import ROOT
from replay import crane, measured_hybrid_start, write_csv

from softstart.cli import main
from softstart.errors import NumericalFailure
from softstart.problem import load
from softstart.simulation import SimulationSettings, simulate
from softstart.studies.fit import SYNTHETIC_NOISE

SLACK = ROOT / "problems" / "slack_start.yaml"
TRUTH = {"rope.c_N_per_m": 4.082e5, "rope.b_N_s_per_m": 510.0, "log.f0": 0.70, "initial.slack_m": 0.05,
         "log.f_static": 0.85}
BOUNDS = {"rope.c_N_per_m": (1.0e5, 2.0e6), "rope.b_N_s_per_m": (10.0, 5000.0), "log.f0": (0.2, 1.2),
          "initial.slack_m": (0.005, 0.3), "log.f_static": (0.2, 1.5)}
T_END = 0.8  # the take-up, the breakaway and the first slack interval after the snap
#: guesses a factor of 3 off (f0 within its bounds, f_static at least f0 as a problem file must have it)
OFF_BY_3 = {"rope.c_N_per_m": 3.0, "rope.b_N_s_per_m": 1 / 3, "log.f0": 1.6, "initial.slack_m": 3.0,
            "log.f_static": 1.6}


#: the synthetic channels' noise with the drive torque measured at 0.5 % of its top, the input of a measured fit
MEASURED = {**SYNTHETIC_NOISE, "drive_torque_Nm": 0.005 * 2900.0}


def _problem(tmp_path, seed, guess=None, noise=SYNTHETIC_NOISE, fit_input="abrupt", rate_Hz=1000.0):
    base = yaml.safe_load(SLACK.read_text(encoding="utf-8"))
    true = copy.deepcopy(base)
    for key, v in TRUTH.items():
        sec, name = key.split(".")
        true[sec][name] = v
    (tmp_path / "true.yaml").write_text(yaml.safe_dump(true), encoding="utf-8")
    cols = measured_hybrid_start(crane(tmp_path / "true.yaml"), T_END, rate_Hz, noise, seed)
    write_csv(tmp_path / "start.csv", cols)
    d = copy.deepcopy(base)
    for key, v in TRUTH.items():
        sec, name = key.split(".")
        d[sec][name] = v * (guess or {}).get(key, 1.0)
    d["fit"] = {"records": ["start.csv"], "input": fit_input,
                "parameters": {k: {"lo": lo, "hi": hi} for k, (lo, hi) in BOUNDS.items()}}
    (tmp_path / "fit.yaml").write_text(yaml.safe_dump(d), encoding="utf-8")
    return tmp_path / "fit.yaml"


def test_a_slack_start_fits_with_its_switches_from_guesses_three_times_off(tmp_path, capsys):
    """``softstart fit`` on a record of the independent hybrid model with noise on every channel, the drive
    torque measured (0.5 %) and estimated as the input, every estimated parameter guessed a factor of 3 off: the
    first stage (the drum tracking the measured drum speed) converges, the fit converges to a stationary point,
    each estimate lies within 3 standard errors of the truth, fit.json lists the take-up and the breakaway within
    a sample of the record's own, and fitted.yaml's abrupt start, simulated by softstart with exact switching,
    reproduces the record's peak rope tension (noise-free) within 2 %."""
    f = _problem(tmp_path, 0, OFF_BY_3, MEASURED, "drive_torque_Nm")
    assert main(["fit", str(f), "--out", str(tmp_path / "out")]) == 0
    capsys.readouterr()
    s = json.loads((tmp_path / "out" / "fit.json").read_text(encoding="utf-8"))["fit"]
    assert s["solver"]["stationary"] and not s["warnings"], s["warnings"]
    assert s["solver"]["input"] == "estimated" and s["solver"]["first_stage"]["converged"]
    assert s["solver"]["starts"][0]["from"] == s["solver"]["first_stage"]["reached"]
    for k, e in s["parameters"].items():
        assert abs(e["estimate"] - TRUTH[k]) < 3 * e["standard_error"], (k, e)
    events = s["solver"]["switching"]["start"]
    true = crane(tmp_path / "true.yaml")
    clean = measured_hybrid_start(true, T_END, 1000.0, {"rope_tension_N": 0.0, "log_position_m": 0.0}, 0)
    take_up = clean["t_s"][np.argmax(clean["rope_tension_N"] > 0)]
    breakaway = clean["t_s"][np.argmax(clean["log_position_m"] > 0)]
    assert events[0]["from"] == "slack/stuck" and events[0]["to"] == "taut/stuck"
    assert events[1]["from"] == "taut/stuck" and events[1]["to"] == "taut/forward"
    # each within a sample of the sample interval where the record switches, (t - 1 ms, t]
    assert all(t - 2e-3 < e["time_s"] <= t + 1e-3 for e, t in zip(events, (take_up, breakaway))), events
    md = (tmp_path / "out" / "fit.md").read_text(encoding="utf-8")
    assert f"| start | {events[0]['time_s']:.6g} | slack/stuck | taut/stuck |" in md
    fitted = load(tmp_path / "out" / "fitted.yaml")
    tr = simulate(fitted.params, "abrupt", SimulationSettings(t_end=T_END, dt_out=1e-3))
    peak = float(np.max(tr["rope_tension_N"]))
    assert abs(peak / clean["rope_tension_N"].max() - 1) < 0.02, (peak, clean["rope_tension_N"].max())


def _standardised(tmp_path, seeds, guess=None, measured=False, rate_Hz=1000.0) -> tuple[dict, int]:
    """({key: [(estimate - truth)/standard error of each fit]}, fits that failed) over noise seeds; ``measured``:
    the drum torque measured at 0.5 % of its top and estimated as the input."""
    z, failed = {k: [] for k in TRUTH}, 0
    for seed in seeds:
        folder = tmp_path / str(seed)
        folder.mkdir()
        f = (_problem(folder, seed, guess, MEASURED, "drive_torque_Nm", rate_Hz) if measured
             else _problem(folder, seed, guess, rate_Hz=rate_Hz))
        try:
            s = load(f).fit().summary()
        except NumericalFailure:
            failed += 1
            continue
        assert s["solver"]["stationary"], seed
        for k, e in s["parameters"].items():
            z[k].append((e["estimate"] - TRUTH[k]) / e["standard_error"])
    return z, failed


@pytest.mark.slow
def test_guesses_three_times_off_cover_the_truth_over_twenty_seeds(tmp_path):
    """Twenty noise seeds, every parameter guessed 3 times off, the abrupt start's law as the input: every fit
    converges, and each parameter's 95 % interval holds the truth in at least 85 % of the fits. (Seed 13 takes
    minutes: its rope only just goes slack after the snap, docs/commands/fit.md.)"""
    z, failed = _standardised(tmp_path, range(20), OFF_BY_3)
    assert failed == 0, failed
    n = 20 - failed
    assert all(sum(abs(v) <= 1.959964 for v in zs) >= math.ceil(0.85 * n) for zs in z.values()), z


@pytest.mark.slow
def test_a_measured_input_covers_the_truth_over_twenty_seeds(tmp_path):
    """Twenty noise seeds, the torque measured at 0.5 % noise and estimated as the input, every parameter guessed 3
    times off: every fit converges, and every parameter's interval, the slack's too, holds the truth in at least 17
    of 20 fits. (With a linear hold between the 1-kHz samples the slack's held it 15 times: the torque runs up the
    motor's characteristic in the free take-up's first 3 ms, and the hold lost 1 % of the drum's impulse there;
    the cubic hold, 0.3 %.)"""
    z, failed = _standardised(tmp_path, range(20), OFF_BY_3, measured=True)
    assert failed == 0
    assert all(sum(abs(v) <= 1.959964 for v in zs) >= 17 for zs in z.values()), z


@pytest.mark.slow
def test_a_measured_input_sampled_at_4_khz_covers_every_parameter(tmp_path):
    """The same twenty fits (torque measured at 0.5 %, estimated, guesses 3 times off) on records sampled at
    4 kHz: every fit converges, and every parameter's interval holds the truth in at least 17 of 20."""
    z, failed = _standardised(tmp_path, range(20), OFF_BY_3, measured=True, rate_Hz=4000.0)
    assert failed == 0
    assert all(sum(abs(v) <= 1.959964 for v in zs) >= 17 for zs in z.values()), z


#: guesses of the drawn cranes' fits, a factor of 2 off (f_static's and f0's alike, so that f_static >= f0 holds)
DRAWN_GUESS = {"rope.c_N_per_m": 2.0, "rope.b_N_s_per_m": 0.5, "log.f0": 1.3, "initial.slack_m": 2.0,
               "log.f_static": 1.3}
DRAWN = 6


def _drawn_fit(folder, i, guess=None) -> tuple[dict, dict]:
    """Slack crane ``i`` of the slack-start campaign (``cranes.draw_slack_start``): a 1-s record of the
    independent hybrid model, noise on every channel scaled to the crane (1.5 % of its holding tension on the
    rope and boom, 0.5 % of M(0) on the measured torque, the input), fitted from ``DRAWN_GUESS`` within bounds a
    factor of 4 (f0, f_static: 3 below, 1.5 above) about the truth; ``guess``: other factors. (fit.json's
    summary, the truth.)"""
    from cranes import draw_slack_start
    d = draw_slack_start(i)
    d["start"]["M"] = 8
    (folder / "true.yaml").write_text(yaml.safe_dump(d), encoding="utf-8")
    k = crane(folder / "true.yaml")
    noise = {"drive_torque_Nm": 0.005 * k["Mp"] * k["iw"] * k["eta"], "drum_speed_rad_s": 0.02,
             "rope_tension_N": 0.015 * k["S_st"], "boom_force_N": 0.015 * k["S_st"]}
    write_csv(folder / "start.csv", measured_hybrid_start(k, 1.0, 1000.0, noise, i))
    truth = {key: d[key.split(".")[0]][key.split(".")[1]] for key in TRUTH}
    bounds = {key: (v / 4, v * 4) for key, v in truth.items()}
    bounds["log.f0"] = (truth["log.f0"] / 3, truth["log.f0"] * 1.5)
    bounds["log.f_static"] = (truth["log.f0"] / 3, truth["log.f_static"] * 1.5)
    for key, v in truth.items():
        d[key.split(".")[0]][key.split(".")[1]] = v * (guess or DRAWN_GUESS)[key]
    d["fit"] = {"records": ["start.csv"], "input": "drive_torque_Nm",
                "parameters": {key: {"lo": lo, "hi": hi} for key, (lo, hi) in bounds.items()}}
    (folder / "fit.yaml").write_text(yaml.safe_dump(d), encoding="utf-8")
    return load(folder / "fit.yaml").fit().summary(), truth


@pytest.mark.slow
def test_drawn_slack_cranes_fit_from_a_measured_input(tmp_path):
    """The first six cranes of the slack-start campaign, each fitted on its measured torque from guesses 2 times
    off: at least five converge, stationary, with every estimate within 4 standard errors of the truth. (Crane
    3 ends with f_static on f0, started at the truth too: the next test.)"""
    passed = []
    for i in range(DRAWN):
        (tmp_path / str(i)).mkdir()
        try:
            s, truth = _drawn_fit(tmp_path / str(i), i)
        except NumericalFailure:
            continue
        if s["solver"]["stationary"] and all(abs(e["estimate"] - truth[k]) < 4 * e["standard_error"]
                                             for k, e in s["parameters"].items()):
            passed.append(i)
    assert len(passed) >= 5, passed


@pytest.mark.slow
def test_a_breakaway_the_record_cannot_tell_from_f0_ends_on_f0_with_a_warning(tmp_path):
    """Drawn slack crane 3 (take-up and breakaway 10 ms apart), fitted from the truth: the fit puts f_static on
    f0 (0.480 against a truth of 0.545), a few 1e-4 above it where Ipopt stops. The covariance holds it there
    (its KKT solve failed with the row free), and the fit says that the records do not separate the two."""
    s, truth = _drawn_fit(tmp_path, 3, {k: 1.0 for k in DRAWN_GUESS})
    assert s["solver"]["stationary"] and s["solver"]["f_static_on_f0"]
    p = s["parameters"]
    assert p["log.f_static"]["estimate"] - p["log.f0"]["estimate"] < 1e-3 < truth["log.f_static"] - truth["log.f0"]
    assert any(w.startswith("log.f_static ended on log.f0") for w in s["warnings"]), s["warnings"]
    for k in ("rope.c_N_per_m", "rope.b_N_s_per_m", "log.f0", "initial.slack_m"):
        assert abs(p[k]["estimate"] - truth[k]) < 3 * p[k]["standard_error"], k
