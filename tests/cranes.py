"""Plausible cranes drawn at random around the paper's (issue 14's ranges), as problem files.

Log 300 to 3000 kg, f0 0.3 to 1.0, slope 0 to 0.3 rad; rope and boom stiffness, damping and mass x0.3 to x3
(log-uniform); drum radius 0.07 to 0.15 m, gear 25 to 60, efficiency 0.75 to 0.95; the motor sized to start
its load: its starting torque M(0) at the drum 1.4 to 3 times the holding torque r*S_st, the paper's
characteristic scaled (M_p and M_n together); the valve's rate limit M(0) per 1.5 s, as the paper's file
sets it; T 0.7 to 2.5 s. The draw is seeded: crane i is the same on every run.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]


def _holding_torque(d: dict) -> float:
    """r*S_st [N*m] of a problem dict, from model-notes.md."""
    m, f0, g, lam, al = (d["log"]["m_kg"], d["log"]["f0"], d["site"]["g_m_s2"], d["site"]["lambda_rad"],
                         d["rope"]["alpha_rad"])
    F0 = f0 * m * g * (math.cos(lam) - (f0 * math.cos(lam) + math.sin(lam)) / (f0 * math.sin(lam) + math.cos(lam))
                       * math.sin(al))
    return d["drive"]["r_m"] * math.cos(al) * (F0 + m * g * math.sin(lam))


ISSUE = -1  # crane -1: issue 14's crane, the paper's with a stiffer rope and a lighter, softer boom
ISSUE_CHANGES = {"rope": {"c_N_per_m": 8.0e5, "b_N_s_per_m": 1500},
                 "boom": {"m_n_kg": 500, "c_n_N_per_m": 8.0e5, "b_n_N_s_per_m": 800}}


def draw(i: int) -> dict:
    """Crane ``i`` as a problem dict (the paper's file with the drawn values; ``ISSUE``: issue 14's crane)."""
    rng = np.random.default_rng(1000 + i)
    d = yaml.safe_load((ROOT / "problems" / "paper.yaml").read_text(encoding="utf-8"))
    d = copy.deepcopy(d)
    if i == ISSUE:
        d["name"] = "issue_14_crane"
        for sec, values in ISSUE_CHANGES.items():
            d[sec].update(values)
        return d
    d["name"] = f"crane_{i:02d}"
    d["description"] = f"crane {i} drawn at random around the paper's (tests/cranes.py)"

    def scale():
        return float(10 ** rng.uniform(math.log10(0.3), math.log10(3.0)))
    d["log"].update(m_kg=float(rng.uniform(300, 3000)), f0=float(rng.uniform(0.3, 1.0)))
    d["site"]["lambda_rad"] = float(rng.uniform(0.0, 0.3))
    for sec, keys in (("rope", ("c_N_per_m", "b_N_s_per_m")), ("boom", ("m_n_kg", "c_n_N_per_m", "b_n_N_s_per_m"))):
        for k in keys:
            d[sec][k] = float(d[sec][k] * scale())
    d["drive"].update(r_m=float(rng.uniform(0.07, 0.15)), i_w=float(rng.uniform(25, 60)),
                      eta=float(rng.uniform(0.75, 0.95)))
    start_torque = float(rng.uniform(1.4, 3.0)) * _holding_torque(d)  # M(0) at the drum [N*m]
    k = start_torque / (d["drive"]["M_p_Nm"] * d["drive"]["i_w"] * d["drive"]["eta"])
    d["drive"].update(M_p_Nm=d["drive"]["M_p_Nm"] * k, M_n_Nm=d["drive"]["M_n_Nm"] * k)
    d["start"].update(T_s=float(rng.uniform(0.7, 2.5)), torque_rate_max_Nm_s=start_torque / 1.5)
    d["simulation"]["t_end_s"] = 6.0
    return d


def draw_slack(i: int) -> dict:
    """Crane ``i`` starting from a slack unilateral rope with its log held by static friction (issue 15): slack
    1 to 10 cm, f_static 1.05 to 1.3 times f0, T 1.2 to 2.5 s, and twice the rate limit (from a slack rope the
    tension must rise from zero past the breakaway pull, as ``problems/slack_start.yaml`` sets it)."""
    d = draw(i)
    rng = np.random.default_rng(2000 + i)
    d["name"] = f"slack_crane_{i:02d}"
    d["description"] = f"crane {i} drawn at random around the paper's, from a slack rope (tests/cranes.py)"
    d["rope"]["model"] = "unilateral"
    d["log"]["f_static"] = float(d["log"]["f0"] * rng.uniform(1.05, 1.3))
    d["initial"] = {"slack_m": float(rng.uniform(0.01, 0.1))}
    d["start"].update(T_s=float(rng.uniform(1.2, 2.5)), torque_rate_max_Nm_s=2 * d["start"]["torque_rate_max_Nm_s"])
    return d


def draw_slack_start(i: int) -> dict:
    """Crane ``i`` of the slack-start campaign (issue 30): drawn as ``draw`` does, from a slack unilateral rope
    (slack 0.01 to 0.15 m) with its log held by static friction (f_static f0 + 0.05 to f0 + 0.3), T 1.2 to
    2.5 s, and the rate limit at the paper's ratio, M(0) per 1.5 s (``draw``'s own)."""
    d = draw(i)
    rng = np.random.default_rng(3000 + i)
    d["name"] = f"slack_start_{i:02d}"
    d["description"] = f"crane {i} drawn at random around the paper's, from a slack rope at the paper's rate ratio"
    d["rope"]["model"] = "unilateral"
    d["log"]["f_static"] = float(d["log"]["f0"] + rng.uniform(0.05, 0.3))
    d["initial"] = {"slack_m": float(rng.uniform(0.01, 0.15))}
    d["start"]["T_s"] = float(rng.uniform(1.2, 2.5))
    return d


def problem_file(i: int, folder: Path, slack: bool | str = False, laws=None) -> Path:
    """Crane ``i`` (``slack``: from a slack rope, ``draw_slack``; ``"start"``: ``draw_slack_start``) written as a problem file (PyYAML's dump: its
    numbers are numbers to every YAML reader), with start.M raised where the fastest mode needs it; ``laws``: the
    laws of its comparison (default: every law)."""
    from softstart import Problem
    from softstart.errors import ProblemError
    d = {False: draw, True: draw_slack, "start": draw_slack_start}[slack](i)
    if laws is not None:
        d["laws"] = list(laws)
    path = Path(folder) / f"{d['name']}.yaml"
    for M in (4, 8, 16, 32):
        d["start"]["M"] = M
        path.write_text(yaml.safe_dump(d, sort_keys=False), encoding="utf-8")
        try:
            Problem.from_yaml(path)
            return path
        except ProblemError as e:
            if "start.M" not in str(e):
                raise
    raise AssertionError(f"crane {i}: no start.M up to 32 resolves its fastest mode")


def gap_with_rate_x10(path: Path) -> float:
    """The rope's gap to its bound [%] of crane file ``path``'s optimal start with the rate limit ten times
    looser: the campaigns' check where a start misses the 3 % (the bound knows no rate limit)."""
    from softstart import Problem
    problem = Problem.from_yaml(path)
    loose = problem.with_overrides({"start.torque_rate_max_Nm_s": 10 * problem.start.torque_rate_max})
    return loose.optimise().summary()["gap_percent"]["rope_tension_N"]
