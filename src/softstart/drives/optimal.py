"""The optimiser's laws: the optimal torque profile, and its breakpoint table for PLC ramp blocks."""

from __future__ import annotations

from dataclasses import replace

from .base import register
from .profile import TorqueProfile


def _minmax(problem):
    """The law of a given T is the min-max start of that T (within the caps), whatever the file's objective."""
    return replace(problem, start=replace(problem.start, objective="minmax"))


def _optimal(problem, T):
    from ..studies.run import optimise  # the optimiser simulates, and simulation imports the laws
    return optimise(_minmax(problem), T).solution.profile()


def _breakpoints(problem, T):
    from ..studies.run import breakpoint_table, optimise
    problem = _minmax(problem)
    sol = breakpoint_table(problem, optimise(problem, T)).solution
    return TorqueProfile(sol.t[list(sol.knots)], sol.torque[list(sol.knots)],
                         rate_after_Nm_s=sol.settings.torque_rate_max)


register("optimal", _optimal, {}, "the verified min-max optimal torque profile of T, within the problem's caps",
         optimised=True)
register("breakpoints", _breakpoints, {}, "the start.breakpoints-point table of the optimal profile",
         optimised=True)
