"""Reports: the paper's Table 1 beside ours, summaries and time-series files.

Figures quoted from the paper are kept in ``PAPER_TABLE1`` and always
labelled as the paper's; every other number is computed.
"""

from __future__ import annotations

import csv
import io
import json
import math
from typing import NamedTuple

import numpy as np

from .parameters import SYMBOLS, Parameters
from .simulation import REPORTED, Trajectory

DIFF_LIMIT = 3.0  # percent; larger differences get a stated reason

#: the loads' short names in table columns (``rope_overload``...)
SHORT = {"rope_tension_N": "rope", "boom_force_N": "boom", "drive_torque_Nm": "torque"}


class Row(NamedTuple):
    """A row of the paper's Table 1 as printed, with our quantity and the reason for a peak difference."""

    label: str
    name: str          # our output
    scale: float       # ours to the row's unit
    unit: str
    peak: float
    steady: float | None
    factor: float | None
    stabilisation: str
    reason: str


# Table 1 of the paper, as printed (values in the units of the row, kilo for loads).
PAPER_TABLE1 = [Row(*r) for r in [
    ("Angular velocity of the drive drum", "drum_speed_rad_s", 1.0, "rad/s", 6.8, 6.2, 1.10, "within 4.0 s",
     "rounding to two figures"),
    ("Velocity of the equivalent boom mass (amplitude)", "boom_speed_m_s", 1.0, "m/s", 0.3, 0.0, None,
     "amplitude < 0.01 m/s by 12 s", "rounding to one figure"),
    ("Velocity of the log", "log_speed_m_s", 1.0, "m/s", 1.20, 0.61, 1.97, "fully decayed by 6th s",
     "read off the paper's Fig. 7; the first log-speed swing depends on the initial tension S_k0, "
     "which the paper never gives (ours: S_k0 = S_st)"),
    ("Deformation of the rope", "rope_stretch_m", 1.0, "m", 0.6, None, None, "-", "swapped"),
    ("Deformation velocity of the rope", "rope_stretch_rate_m_s", 1.0, "m/s", 0.054, None, None, "-", "swapped"),
    ("Deformation of the boom's elastic element", "boom_deflection_m", 1.0, "m", 0.020, None, None, "-",
     "rounding to two figures"),
    ("Peak deformation velocity of the boom's elastic element", "boom_speed_m_s", 1.0, "m/s", 0.32, None, None,
     "-", "read off the paper's Fig. 6 (ours: largest magnitude)"),
    ("Driving torque (winch drum shaft)", "drive_torque_Nm", 1e-3, "kN*m", 4.25, 0.95, 4.47,
     "reaches steady state near 6th s", "rounding; the peak is the characteristic's maximum"),
    ("Tension force in the traction rope", "rope_tension_N", 1e-3, "kN", 22.0, 9.0, 2.44, "stabilises around 6th s",
     "rounding; read off the paper's Fig. 11"),
    ("Force in the elastic element of the boom", "boom_force_N", 1e-3, "kN", 26.5, 9.1, 2.91,
     "attains steady state by 12th s", "rounding; read off the paper's Fig. 12"),
]]
SWAP = {"rope_stretch_m": "rope_stretch_rate_m_s", "rope_stretch_rate_m_s": "rope_stretch_m"}


def _pct(ours, paper):
    if paper is None or ours is None or paper == 0:
        return None
    return 100.0 * (ours - paper) / paper


def _fmt(v, digits=4):
    if v is None:
        return "-"
    return f"{v:.{digits}g}"


def _fmt_pct(v):
    return "-" if v is None else f"{v:+.1f}%"


def _ours_peak(tr: Trajectory, name: str) -> float:
    if name == "boom_speed_m_s":
        return tr.amplitude(name)
    return tr.peak(name)[1]


def table1(tr: Trajectory) -> str:
    """Markdown: the paper's Table 1 beside this reproduction, with reasons."""
    p = tr.p
    ss = tr.steady
    lines = [
        "# Table 1 of the paper beside softstart",
        "",
        f"Abrupt start, {tr.t[-1]:g} s window, CVODES with rtol = {tr.sim.settings.rtol:g}. "
        f"Initial rope tension S_k0 = {p.S_initial:.6g} N ({p.initial_tension_label}); "
        "the paper never gives S_k0.",
        "Columns headed *paper* are quoted from the paper's Table 1; "
        "every other number is computed by softstart. Our steady values are exact "
        "(motor characteristic M(beta_dot) = r*S_st), not read off a plot.",
        "",
        "## Peaks and steady values",
        "",
        "| quantity (as printed) | unit | paper peak | ours peak | diff | paper steady | exact steady | diff |",
        "|---|---|---|---|---|---|---|---|",
    ]
    reasons = []
    for label, name, scale, unit, pk, st, _, _, why in PAPER_TABLE1:
        ours = _ours_peak(tr, name) * scale
        ours_ss = ss[name] * scale if st is not None else None
        d_pk, d_ss = _pct(ours, pk), _pct(ours_ss, st)
        lines.append(f"| {label} | {unit} | {_fmt(pk)} | {_fmt(ours)} | {_fmt_pct(d_pk)} | {_fmt(st)} | "
                     f"{_fmt(ours_ss)} | {_fmt_pct(d_ss)} |")
        if d_pk is not None and abs(d_pk) > DIFF_LIMIT:
            if why == "swapped":
                other = SWAP[name]
                ours_sw = tr.peak(other)[1]
                reasons.append(
                    f"- **{label}** ({_fmt_pct(d_pk)}): the paper's text and Table 1 swap rope stretch and its "
                    f"rate. Our peak of the other quantity ({other}) is {_fmt(ours_sw)}, "
                    f"{_fmt_pct(_pct(ours_sw, pk))} from the printed {pk:g}. A stretch of 0.6 m would need "
                    f"c*0.6 m = {p.c * 0.6 / 1e3:.4g} kN of tension; the peak tension over c is "
                    f"{tr.peak('rope_tension_N')[1] / p.c:.4g} m.")
            else:
                reasons.append(f"- **{label}**, peak ({_fmt_pct(d_pk)}): {why}.")
        if d_ss is not None and abs(d_ss) > DIFF_LIMIT:
            reasons.append(f"- **{label}**, steady ({_fmt_pct(d_ss)}): the paper's steady value is read off its "
                           f"plot and rounded; ours is the exact steady state.")
    lines += ["", "## Overload factors and settling", "",
              "| quantity | paper factor (printed) | paper peak / paper steady | ours: peak / exact steady | "
              "diff to printed | paper: stabilisation | ours: last exit from +-2% band |",
              "|---|---|---|---|---|---|---|"]
    for label, name, _, _, pk, st, fac, stab, _ in PAPER_TABLE1:
        if fac is None:
            continue
        ratio = pk / st
        ours = tr.overload(name)
        d = _pct(ours, fac)
        settle = tr.settle_time(name)
        lines.append(f"| {label} | {fac:g} | {ratio:.3g} | {ours:.3g} | {_fmt_pct(d)} | {stab} | "
                     f"{'-' if settle is None else f'{settle:.2f} s'} |")
        if d is not None and abs(d) > DIFF_LIMIT:
            reasons.append(f"- **{label}**, overload factor ({_fmt_pct(d)}): the paper's factor is the ratio of "
                           f"its rounded, read-off values ({pk:g}/{st:g} = {ratio:.3g}); ours is the refined "
                           f"peak over the exact steady value.")
    lines += ["", f"## Differences over {DIFF_LIMIT:g}% and their reasons", ""]
    lines += reasons or ["- none"]
    lines += ["", "## Other deviations from the printed paper", "",
              "- boom equation: the printed c*r*(...)*cos(theta) has units of N*m; the extra r is dropped.",
              "- initial boom deflection: the printed u(0) = S_k0*cos(theta) is a force; u(0) = "
              "S_k0*cos(theta)/c_n is used.",
              "- the log equation (20) is garbled in print; m*x_ddot = S/cos(alpha) - m*g*sin(lambda) - F0 "
              "follows from the potential energy (18).",
              "- eq. (20) and the parameter list write u for the gear ratio i_w and beta = 0.109 rad for the "
              "rope angle alpha.", ""]
    return "\n".join(lines)


def clean(v):
    """JSON-safe value: floats rounded to 12 significant digits, NaN/inf as null."""
    if isinstance(v, dict):
        return {k: clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [clean(x) for x in v]
    if isinstance(v, (float, np.floating)):
        v = float(v)
        return float(f"{v:.12g}") if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    return v


def problem_block(problem) -> dict:
    p: Parameters = problem.params
    params = {}
    for attr, (_, key, _, _) in SYMBOLS.items():
        params[key] = getattr(p, attr) if attr != "S_k0" else p.S_initial
    block = {
        "name": problem.name,
        "source": str(problem.source),
        "initial_tension": {"S_k0_N": p.S_initial, "choice": p.initial_tension_label},
        "parameters": params,
        "derived": {"K_Nm_s2_per_rad2": p.K, "F0_N": p.F0, "S_st_N": p.S_st,
                    "motor_peak_drum_torque_Nm": p.motor_peak[1],
                    "motor_peak_drum_speed_rad_s": p.motor_peak[0]},
        "steady_values": "exact: M(beta_dot_ss) = r*S_st with S_st = cos(alpha)*(F0 + m*g*sin(lambda))",
    }
    if p.hybrid:  # model options beyond the paper's (absent for the paper's model, so its files stay as they were)
        block["model"] = {"rope.model": p.rope_model, "log.f_static": p.f0 if p.f_static is None else p.f_static,
                          "initial.slack_m": p.slack, "F_static_N": p.F_static,
                          "breakaway_rope_tension_N": p.S_breakaway}
    return block


def to_json(obj) -> str:
    return json.dumps(clean(obj), indent=2) + "\n"


def timeseries_csv(tr: Trajectory, names=REPORTED + ("rope_stretch_rate_m_s", "drum_angle_rad",
                                                     "log_travel_m")) -> str:
    """CSV text: ``t_s`` and the named outputs on the output grid, 10 significant digits."""
    return csv_text({"t_s": tr.t, **{n: tr[n] for n in names}})


def motor_shaft_torque(p: Parameters, drum_torque):
    """Torque at the hydraulic motor's shaft [N*m] for a drum torque [N*m]."""
    return drum_torque / (p.i_w * p.eta)


def _profile_rows(p: Parameters, t, drum_torque, drum_speed, log_speed):
    cols = {"t_s": t, "drum_torque_Nm": drum_torque, "motor_torque_Nm": motor_shaft_torque(p, drum_torque)}
    if drum_speed is not None:
        char = p.motor_drum_torque(drum_speed)
        cols.update({"drum_speed_rad_s": drum_speed, "log_speed_m_s": log_speed,
                     "characteristic_fraction": drum_torque / char})
    if p.motor_displacement_m3_rev:
        # ideal motor: torque = pressure * displacement / (2*pi)
        cols["pressure_Pa"] = 2 * math.pi * cols["motor_torque_Nm"] / p.motor_displacement_m3_rev
    return cols


def csv_text(cols: dict) -> str:
    """CSV text of equal-length columns, 10 significant digits; NaN (no value) as an empty cell, text as is."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols.keys())
    for row in zip(*cols.values()):
        w.writerow([v if isinstance(v, str) else "" if v != v else f"{v:.10g}" for v in row])
    return buf.getvalue()


def export_times(T: float, period: float) -> np.ndarray:
    """Sample times 0, period, ..., T [s] (T always included)."""
    n = int(math.floor(T / period + 1e-9))
    t = period * np.arange(n + 1)
    return t if abs(t[-1] - T) < 1e-9 else np.append(t, T)


def profile_csv(tr: Trajectory, T: float, period: float, hold_Nm: float | None = None) -> str:
    """``profile.csv`` of a verified trajectory of a torque profile, sampled every ``period`` over [0, T]:
    ``drum_torque_Nm`` is the profile's *command* (what a controller plays), the speeds those of the
    trajectory. With ``hold_Nm`` (the holding torque r*S_k0 of the log the trajectory is of) also
    ``drum_torque_increment_Nm``, the command over it, and ``nominal_applied_drum_torque_Nm``, the torque that
    log received, min(command, characteristic). The profile's own nodes are rows too, so that the
    file, read linearly between its rows, is the command itself."""
    law = tr.sim.drive
    t = np.union1d(export_times(T, period), law.times[(law.times > 0) & (law.times < T)])
    t = t[np.concatenate([[True], np.diff(t) > 1e-9])]
    command = law.command(tr.p, t)
    cols = _profile_rows(tr.p, t, command, *(np.interp(t, tr.t, tr[n]) for n in
                                             ("drum_speed_rad_s", "log_speed_m_s")))
    if hold_Nm is not None:
        cols["drum_torque_increment_Nm"] = command - hold_Nm
        cols["nominal_applied_drum_torque_Nm"] = np.interp(t, tr.t, tr["drive_torque_Nm"])
    return csv_text(cols)


def breakpoints_csv(p: Parameters, t, torque) -> str:
    """``profile_breakpoints.csv``: the K (time, torque) points of a PLC ramp table."""
    return csv_text(_profile_rows(p, np.asarray(t), np.asarray(torque), None, None))


def comparison(summary: dict) -> str:
    """Markdown: overload factors before (abrupt start) and after (optimal, breakpoint table)."""
    b, o, k, r = summary["baseline"], summary["optimal"], summary.get("breakpoints"), summary.get("ramp")
    k, r = (None if x is None or "error" in x else x for x in (k, r))  # a side part that failed: no column
    T = o["start_time_s"]
    lines = ["# Overload factors before and after", "",
             f"Start of T = {T:.4g} s ({o['objective']}); overload = verified peak over the exact steady "
             f"value; lower bound = 1 + m*v_ss/(T*F_res) for the rope and its counterparts for boom and torque. "
             f"Verified by CVODES over [0, T + {o['verified_window_s'] - T:.4g} s].", "",
             "| quantity | abrupt start |" + (" valve ramp over T |" if r else "")
             + " optimal | gap to bound | lower bound |" + (f" {k['points']}-point table |" if k else ""),
             "|---|---|" + ("---|" if r else "") + "---|---|---|" + ("---|" if k else "")]
    for n in LOADS_ORDER:
        row = (f"| {n} | {b['overload'][n]:.4f} |" + (f" {r['overload'][n]:.4f} |" if r else "")
               + f" {o['overload'][n]:.4f} | {o['gap_percent'][n]:+.2f}% | {o['lower_bound'][n]:.4f} |")
        if k:
            row += f" {k['overload'][n]:.4f} |"
        lines.append(row)
    if r:
        lines += ["", f"Valve ramp: {r['drive']} (a ramped pressure-relief setpoint, for comparison)."]
    lines += ["", "| quantity | abrupt: peak | optimal: peak | exact steady | abrupt: settle | optimal: settle |",
              "|---|---|---|---|---|---|"]
    for n in REPORTED:
        st_b, st_o = b["settle_time_s"].get(n), o["settle_time_s"].get(n)
        lines.append(f"| {n} | {b['peak'][n]:.5g} | {o['peak'][n]:.5g} | {b['steady'][n]:.5g} | "
                     f"{'-' if st_b is None else f'{st_b:.3f} s'} | {'-' if st_o is None else f'{st_o:.3f} s'} |")
    s = o["solver"]
    lines += ["", f"Solver: Ipopt {s['status']} in {s['iterations']} iterations.",
              f"Largest excess of a verified peak over the optimiser's own: "
              f"{o['verification']['max_excess_percent']:+.3f}%."]
    if o["verification"]["refinements"]:
        lines += ["", "**Refined:** " + "; ".join(o["verification"]["refinements"])]
    if k:
        lines += ["", f"The {k['points']}-point breakpoint table hands over to the motor characteristic at T with "
                  "a continuous torque but not at the steady state, so the lower bound (which assumes the steady "
                  "state at T) does not bind it; its overloads are verified the same way."]
    return "\n".join(lines) + "\n"


LOADS_ORDER = ("rope_tension_N", "boom_force_N", "drive_torque_Nm")
