"""Exports a controller loads as is: breakpoint tables of 11 and 32 points and an IEC 61131-3 array literal
(the best level and ramp for an amplifier card is a search over laws: ``comparison.amplifier_settings``).

Device limits (``shared/controller-notes.md``): CODESYS ``CHARCURVE`` takes 2 to
11 points with x ascending, as an ``ARRAY[0..10] OF POINT`` whose X and Y are
INT; Beckhoff ``FB_BA_Chrct32`` up to 32 points with x strictly increasing.
"""

from __future__ import annotations

import numpy as np

TABLE_POINTS = (11, 32)           # CODESYS CHARCURVE, Beckhoff FB_BA_Chrct32
INT_MAX = 32767                   # IEC 61131-3 INT: CHARCURVE's POINT holds INT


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
