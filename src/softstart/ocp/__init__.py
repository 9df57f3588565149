"""Optimal soft start as NLPs on a parameter vector: the single start, the robust start, the multi-phase start
and the robust multi-phase start,
their solutions and the lower bounds. This face only hands names on; the verification loop is ``starts``'.
"""

from .bounds import lower_bound, shortest_bound
from .phases import (
           PhasedStart,
           PhasedTranscription,
           lower_bound_acceleration,
           phases_of,
)
from .robust import RobustStart, solve_robust
from .robust_phases import RobustPhasedStart, solve_robust_phased
from .single import shortest_feasible, solve, structure_of
from .solution import OptimalStart, Solution, select_knots
from .solver import SolverFailed, StartInfeasible

__all__ = ["OptimalStart", "PhasedStart", "PhasedTranscription", "RobustPhasedStart", "RobustStart", "Solution", "SolverFailed",
           "StartInfeasible", "lower_bound", "lower_bound_acceleration", "phases_of", "select_knots",
           "shortest_bound", "shortest_feasible", "solve", "solve_robust", "solve_robust_phased", "structure_of"]
