"""The optimiser's laws: the optimal torque profile, and its breakpoint table for PLC ramp blocks."""

from __future__ import annotations

from .base import register


def _optimal(problem, T):
    from ..starts import (  # lazy: the starts layer simulates, and simulation imports the laws
        minmax,
        optimise,
    )
    return optimise(minmax(problem), T).solution.profile()


def _breakpoints(problem, T):
    from ..starts import minmax, optimise, table_law  # lazy, as above
    problem = minmax(problem)
    return table_law(problem, optimise(problem, T))


register("optimal", _optimal, {}, "the verified min-max optimal torque profile of T, within the problem's caps",
         optimised=True)
register("breakpoints", _breakpoints, {}, "the start.breakpoints-point table of the optimal profile",
         optimised=True)
