"""Every file a controller loads, from every committed result, replayed through ``replay.py`` (scipy, no softstart
code): rope, boom and torque overloads must match what the result claims within 0.5 %."""

import json
from pathlib import Path

import numpy as np
import pytest
from replay import (
    amplifier_torque,
    crane,
    play,
    read_csv,
    read_structured_text,
    table_command,
)

ROOT = Path(__file__).resolve().parents[1]
TOL = 0.005
RUNS = [d.name for d in sorted((ROOT / "results").iterdir()) if (d / "profile.csv").exists()]


def _check(claims: dict, got: dict, what: str) -> None:
    for n in ("rope_tension_N", "boom_force_N", "drive_torque_Nm"):
        if n not in claims:
            continue
        v = claims[n]
        assert got[n] == pytest.approx(v, rel=TOL), f"{what}: {n} replays to {got[n]:.5f}, the result claims {v:.5f}"


def _exports(folder: Path, k: dict | None = None):
    """(label, times, torques, rate after, claims) of every table file of a run result (``k``: its crane, else
    read from the problem file the result names, relative to the repository)."""
    s = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    k = k or crane(ROOT / s["problem"]["source"])
    rate = k["start"]["torque_rate_max_Nm_s"]
    prof = read_csv(folder / "profile.csv")
    yield "profile.csv", prof["t_s"], prof["drum_torque_Nm"], rate, s["optimal"]["overload"]
    if (folder / "profile_breakpoints.csv").exists():
        b = read_csv(folder / "profile_breakpoints.csv")
        yield "profile_breakpoints.csv", b["t_s"], b["drum_torque_Nm"], rate, s["breakpoints"]["overload"]
    for name, block in s["exports"].items():
        if name == "amplifier" or not block.get("file"):
            continue
        path = folder / block["file"]
        if path.suffix == ".st":
            t, M, r = read_structured_text(path)
            yield block["file"], t, M, r, block["overload"]
        else:
            tab = read_csv(path)
            yield block["file"], tab["t_s"], tab["drum_torque_Nm"], rate, block["overload"]


@pytest.mark.parametrize("name", RUNS)
def test_run_exports_deliver_their_claims(name):
    folder = ROOT / "results" / name
    s = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    k = crane(ROOT / s["problem"]["source"])
    window = k["start"]["settle_window_s"]
    files = list(_exports(folder))
    assert len(files) >= 4, [f[0] for f in files]  # profile, tables of 11 and 32 points, .st
    assert "profile_table.st" in [f[0] for f in files]
    for label, t, M, rate, claims in files:
        cmd, breaks = table_command(t, M, rate)
        _check(claims, play(k, t[-1] + window, command=cmd, breaks=breaks), f"{name}/{label}")
    amp = s["exports"].get("amplifier")
    if amp:
        T = amp["start_time_s"]
        got = play(k, T + window, share=amplifier_torque(amp["level_share"], amp["ramp_ms"] / 1e3),
                   breaks=[amp["ramp_ms"] / 1e3])
        _check(amp["overload"], got, f"{name}/amplifier settings")


# suite budget: the default suite replays paper_robust's nominal scenario and those of its worst rope, boom and
# torque; every scenario of both robust results replays in the slow suite
@pytest.mark.parametrize("name, rows", [("paper_robust", "worst"),
                                        pytest.param("paper_robust", "all", marks=pytest.mark.slow),
                                        pytest.param("slack_robust", "all", marks=pytest.mark.slow)])
def test_robust_profile_delivers_robust_csv_in_every_scenario(name, rows):
    folder = ROOT / "results" / name / "robust"
    s = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    prof, claims = read_csv(folder / "profile.csv"), read_csv(folder / "robust.csv")
    rate = s["robust"]["handover"]["command_rate_after_T_Nm_s"]
    window = crane(ROOT / s["problem"]["source"])["start"]["settle_window_s"]
    scenarios = s["robust"]["scenarios"]
    chosen = range(len(scenarios)) if rows == "all" else sorted(
        {0} | {int(np.argmax(claims[f"robust_{short}_overload"])) for short in ("rope", "boom", "torque")})
    for i in chosen:
        sc = scenarios[i]
        k = crane(ROOT / s["problem"]["source"], sc["values"])
        hold = k["r"] * k["S_k0"]
        cmd, breaks = table_command(prof["t_s"], hold + prof["drum_torque_increment_Nm"], rate)
        got = play(k, prof["t_s"][-1] + window, command=cmd, breaks=breaks)
        _check({n: claims[f"robust_{short}_overload"][i] for n, short in
                (("rope_tension_N", "rope"), ("boom_force_N", "boom"), ("drive_torque_Nm", "torque"))},
               got, f"robust scenario {i} {sc['values']}")


@pytest.mark.parametrize("name", ["paper_robust", "slack_robust"])
def test_the_grid_check_replays_at_its_worst_point(name):
    """summary.json's check between the scenarios: the robust profile played at the grid's worst point through
    the scipy model gives the claimed worst weighted overload (within 0.5 %), on the paper's model and on the
    model options."""
    folder = ROOT / "results" / name / "robust"
    summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    s, g = summary["robust"], summary["robust"]["grid"]
    prof = read_csv(folder / "profile.csv")
    k = crane(ROOT / summary["problem"]["source"], g["worst_point"])
    cmd, breaks = table_command(prof["t_s"], k["r"] * k["S_k0"] + prof["drum_torque_increment_Nm"],
                                s["handover"]["command_rate_after_T_Nm_s"])
    got = play(k, prof["t_s"][-1] + k["start"]["settle_window_s"], command=cmd, breaks=breaks)
    weighted = max(s["settings"]["weights"].get(n, 0.0) * got[n] for n in s["weighted_loads"])
    assert abs(weighted / g["worst_weighted"] - 1.0) < 0.005, (name, weighted, g["worst_weighted"])


@pytest.mark.parametrize("name", ["paper_robust", "slack_robust"])
def test_the_robust_profile_beats_the_nominal_one_on_the_grid(name):
    """On both models, the robust profile's worst rope and boom overloads on the 7 x 7 grid lie below the nominal
    optimal profile's (issue 30), and the grid's worst weighted overload lies within the check's 0.5 % of the
    scenarios' (the grid points it needed joined them)."""
    s = json.loads((ROOT / "results" / name / "robust" / "summary.json").read_text())["robust"]
    g = s["grid"]
    assert g["shape"] == [7, 7] and "note" not in g
    for load in ("rope_tension_N", "boom_force_N"):
        assert g["worst_overload"]["robust"][load] < g["worst_overload"]["optimal"][load], load
    assert g["excess_percent"] <= 0.5
    scenarios = [sc["values"] for sc in s["scenarios"]]
    assert all(added in scenarios for added in g["added_scenarios"])


def test_the_robust_profile_beats_the_nominal_profile_on_the_worst_scenario():
    tab = read_csv(ROOT / "results" / "paper_robust" / "robust" / "robust.csv")
    worst = {name: np.max(np.maximum(tab[f"{name}_rope_overload"], tab[f"{name}_boom_overload"]))
             for name in ("robust", "optimal")}
    assert worst["robust"] < worst["optimal"]


def test_replay_rejects_a_file_that_does_not_deliver(tmp_path):
    """The replay can fail: the old robust file (the torque the nominal log received, the characteristic from
    the file's end on, with its jump) does not deliver robust.csv's claims on the heavy log."""
    folder = ROOT / "results" / "paper_robust" / "robust"
    s = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    prof, claims = read_csv(folder / "profile.csv"), read_csv(folder / "robust.csv")
    heavy = max(range(len(s["robust"]["scenarios"])), key=lambda i: s["robust"]["scenarios"][i]["values"]["log.m_kg"])
    k = crane(ROOT / s["problem"]["source"], s["robust"]["scenarios"][heavy]["values"])
    nominal = crane(ROOT / s["problem"]["source"])
    applied = prof["nominal_applied_drum_torque_Nm"] - nominal["r"] * nominal["S_k0"]
    cmd, breaks = table_command(prof["t_s"], k["r"] * k["S_k0"] + applied, None)  # the old file's mistakes
    got = play(k, prof["t_s"][-1] + nominal["start"]["settle_window_s"], command=cmd, breaks=breaks)
    with pytest.raises(AssertionError, match="replays to"):
        _check({n: claims[f"robust_{short}_overload"][heavy] for n, short in
                (("rope_tension_N", "rope"), ("boom_force_N", "boom"), ("drive_torque_Nm", "torque"))}, got, "old")
