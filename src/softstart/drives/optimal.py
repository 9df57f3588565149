"""The optimiser's laws: the optimal torque profile, and its breakpoint table for PLC ramp blocks."""

from __future__ import annotations

from .base import register
from .profile import TorqueProfile


def _optimal(problem, T):
    from ..studies.run import optimise  # the optimiser simulates, and simulation imports the laws
    return optimise(problem, T).solution.profile()


def _breakpoints(problem, T):
    from ..studies.run import breakpoint_table, optimise
    sol = breakpoint_table(problem, optimise(problem, T)).solution
    return TorqueProfile(sol.t[list(sol.knots)], sol.torque[list(sol.knots)])


register("optimal", _optimal, {}, "the verified optimal torque profile of T (min-max or the problem's objective)",
         optimised=True)
register("breakpoints", _breakpoints, {}, "the start.breakpoints-point table of the optimal profile",
         optimised=True)
