"""The fit of the model options (issue 32): a slack unilateral rope and a log held by static friction.

The records come from ``tests/replay.py``'s hybrid model (LSODA restarted at every switch, the equations typed
anew). The fit switches modes exactly, where its own RK4 intervals cross the guards, with each switching time a
variable of its sample interval (``ocp.estimation.hybrid_modes``); the slack's first value comes from the
take-up the record shows.
"""

import copy
import json

import numpy as np
import yaml
from conftest import ROOT
from replay import crane, measured_hybrid_start, write_csv

from softstart.cli import main
from softstart.problem import load
from softstart.simulation import SimulationSettings, simulate
from softstart.studies.fit import SYNTHETIC_NOISE

SLACK = ROOT / "problems" / "slack_start.yaml"
TRUTH = {"rope.c_N_per_m": 4.082e5, "rope.b_N_s_per_m": 510.0, "log.f0": 0.70, "initial.slack_m": 0.05,
         "log.f_static": 0.85}
BOUNDS = {"rope.c_N_per_m": (1.0e5, 2.0e6), "rope.b_N_s_per_m": (10.0, 5000.0), "log.f0": (0.2, 1.2),
          "initial.slack_m": (0.005, 0.3), "log.f_static": (0.2, 1.5)}
T_END = 0.8  # the take-up, the breakaway and the first slack interval after the snap


def _problem(tmp_path, seed, guess=None, noise=SYNTHETIC_NOISE):
    base = yaml.safe_load(SLACK.read_text(encoding="utf-8"))
    true = copy.deepcopy(base)
    for key, v in TRUTH.items():
        sec, name = key.split(".")
        true[sec][name] = v
    (tmp_path / "true.yaml").write_text(yaml.safe_dump(true), encoding="utf-8")
    cols = measured_hybrid_start(crane(tmp_path / "true.yaml"), T_END, 1000.0, noise, seed)
    write_csv(tmp_path / "start.csv", cols)
    d = copy.deepcopy(base)
    for key, v in TRUTH.items():
        sec, name = key.split(".")
        d[sec][name] = v * (guess or {}).get(key, 1.0)
    d["fit"] = {"records": ["start.csv"], "input": "abrupt",
                "parameters": {k: {"lo": lo, "hi": hi} for k, (lo, hi) in BOUNDS.items()}}
    (tmp_path / "fit.yaml").write_text(yaml.safe_dump(d), encoding="utf-8")
    return tmp_path / "fit.yaml"


def test_a_slack_start_fits_with_its_switches(tmp_path, capsys):
    """``softstart fit`` on a record of the independent hybrid model: it converges to a stationary point, each
    estimate lies within 3 standard errors of the truth, fit.json lists the take-up and the breakaway within a
    sample of the record's own, and fitted.yaml's abrupt start, simulated by softstart with exact switching,
    reproduces the record's peak rope tension (noise-free) within 2 %."""
    f = _problem(tmp_path, 0)
    assert main(["fit", str(f), "--out", str(tmp_path / "out")]) == 0
    capsys.readouterr()
    s = json.loads((tmp_path / "out" / "fit.json").read_text(encoding="utf-8"))["fit"]
    assert s["solver"]["stationary"] and not s["warnings"], s["warnings"]
    for k, e in s["parameters"].items():
        assert abs(e["estimate"] - TRUTH[k]) < 3 * e["standard_error"], (k, e)
    events = s["solver"]["switching"]["start"]
    true = crane(tmp_path / "true.yaml")
    clean = measured_hybrid_start(true, T_END, 1000.0, {"rope_tension_N": 0.0, "log_position_m": 0.0}, 0)
    take_up = clean["t_s"][np.argmax(clean["rope_tension_N"] > 0)]
    breakaway = clean["t_s"][np.argmax(clean["log_position_m"] > 0)]
    assert events[0]["from"] == "slack/stuck" and events[0]["to"] == "taut/stuck"
    assert events[1]["from"] == "taut/stuck" and events[1]["to"] == "taut/forward"
    assert take_up - 1e-3 <= events[0]["time_s"] <= take_up and breakaway - 1e-3 <= events[1]["time_s"] <= breakaway
    fitted = load(tmp_path / "out" / "fitted.yaml")
    tr = simulate(fitted.params, "abrupt", SimulationSettings(t_end=T_END, dt_out=1e-3))
    peak = float(np.max(tr["rope_tension_N"]))
    assert abs(peak / clean["rope_tension_N"].max() - 1) < 0.02, (peak, clean["rope_tension_N"].max())
