"""Exports a controller loads as is: breakpoint tables of 11 and 32 points, an IEC 61131-3 array literal,
and the best level and ramp for an amplifier card that has only those two settings.

Device limits (``shared/controller-notes.md``): CODESYS ``CHARCURVE`` takes 2 to
11 points with x ascending, as an ``ARRAY[0..10] OF POINT`` whose X and Y are
INT; Beckhoff ``FB_BA_Chrct32`` up to 32 points with x strictly increasing.
"""

from __future__ import annotations

import numpy as np

from .drives import make_law
from .drives.amplifier import holding_share
from .simulation import IntegrationFailed

TABLE_POINTS = (11, 32)           # CODESYS CHARCURVE, Beckhoff FB_BA_Chrct32
INT_MAX = 32767                   # IEC 61131-3 INT: CHARCURVE's POINT holds INT
LEVEL_STEPS, RAMP_STEPS = 12, 8   # the amplifier card's search grid, refined once around the best


def structured_text(problem, name: str, t_s, torque_Nm, drum_speed_rad_s, rate_after_Nm_s: float) -> str:
    """``profile_table.st``: the table as ``ARRAY[0..n-1] OF POINT`` literals (X in ms, Y in N*m, rounded to
    INT as CHARCURVE needs), plus the characteristic share [0.1 %] and the pressure [kPa] with a displacement,
    and the rate [N*m/s] at which the command goes on rising after the last point."""
    p = problem.params
    t_ms = np.rint(np.asarray(t_s) * 1e3).astype(int)
    M = np.asarray(torque_Nm)
    if np.any(np.diff(t_ms) <= 0) or t_ms[-1] > INT_MAX or np.max(np.abs(M)) > INT_MAX:
        raise ValueError("the table does not fit CHARCURVE's INT points at 1 ms and 1 N*m")
    n = t_ms.size

    def array(var, values, what):
        pts = ", ".join(f"(X := {x}, Y := {int(round(y))})" for x, y in zip(t_ms, values))
        return [f"    (* {what} *)", f"    {var} : ARRAY[0..{n - 1}] OF POINT := [{pts}];"]

    rate = int(round(rate_after_Nm_s))
    if rate > INT_MAX:
        raise ValueError("the rate after the table does not fit an INT at 1 N*m/s")
    lines = [f"(* softstart: {n}-point start-up table of {problem.source}, start time {t_s[-1]:.6g} s. After the last",
             f"   point the setpoint goes on rising at {name}_RATE_AFTER (e.g. CODESYS RAMP_REAL, ASCEND per second)",
             "   to full scale: the motor characteristic takes over where the setpoint meets it, without a jump.",
             "   For CODESYS CHARCURVE (Util): X = time since the start command [ms], INT; Y rounded to INT.",
             "   Generated; do not edit by hand. *)",
             "VAR_GLOBAL CONSTANT"]
    lines += array(f"{name}_TORQUE", M, "drum torque setpoint [N*m]")
    lines += ["    (* rise of the setpoint after the last point [N*m/s] *)", f"    {name}_RATE_AFTER : INT := {rate};"]
    if p.motor_displacement_m3_rev:
        share = M / p.motor_drum_torque(np.asarray(drum_speed_rad_s))
        pressure = 2 * np.pi * M / (p.i_w * p.eta) / p.motor_displacement_m3_rev
        lines += array(f"{name}_SHARE", 1000 * share, "share of the motor characteristic [0.1 %]")
        lines += array(f"{name}_PRESSURE", pressure / 1e3, "motor pressure [kPa]")
    lines.append("END_VAR")
    return "\n".join(lines) + "\n"


def amplifier_settings(problem, T: float, run_law) -> dict:
    """The amplifier card's level (share of the characteristic) and ramp time [s] with the least min-max
    overload (worse of rope and boom) at start time T: a grid over level in [holding share, 1) and ramp in
    (0, T], refined once around the best. Settings whose simulation fails count as infinitely bad."""
    lo = holding_share(problem, T)
    failures = []

    def cost(level, ramp):
        try:
            tr = run_law(problem, make_law(problem, "amplifier", T, {"level": level, "ramp_s": ramp}), T)
        except IntegrationFailed as e:
            failures.append(str(e))
            return np.inf, None
        return max(tr.overload("rope_tension_N"), tr.overload("boom_force_N")), tr

    levels = np.linspace(lo, 1.0, LEVEL_STEPS + 1)[:-1]
    ramps = np.linspace(T / RAMP_STEPS, T, RAMP_STEPS)
    best = min(((cost(a, r)[0], a, r) for a in levels for r in ramps), key=lambda x: x[0])
    da, dr = levels[1] - levels[0], ramps[1] - ramps[0]
    fine = [(cost(a, r)[0], a, r) for a in np.linspace(max(lo, best[1] - da), min(best[1] + da, 1 - 1e-3), 5)
            for r in np.linspace(max(dr / 4, best[2] - dr), min(best[2] + dr, T), 5)]
    value, level, ramp = min([best] + fine, key=lambda x: x[0])
    if not np.isfinite(value):
        raise ValueError(f"no level and ramp of the search grid simulates (the first: {failures[0]})")
    _, tr = cost(level, ramp)
    return {"level_share": float(level), "ramp_ms": float(1e3 * ramp), "start_time_s": T,
            "overload": {n: tr.overload(n) for n in ("rope_tension_N", "boom_force_N", "drive_torque_Nm")},
            "search": f"grid {LEVEL_STEPS} levels x {RAMP_STEPS} ramps, refined 5 x 5 around the best",
            "holding_share": lo}
