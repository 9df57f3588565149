"""One Ipopt call and its outcome: a solution, ``StartInfeasible`` or ``SolverFailed``.

``starts`` turns these into the user's ``Infeasible`` and ``NumericalFailure``.
"""

from __future__ import annotations

import time

from .. import interrupts

INFEASIBLE = ("Infeasible_Problem_Detected", "Restoration_Failed", "Local_Infeasibility")


class StartInfeasible(RuntimeError):
    """No admissible torque profile for the requested start."""


class SolverFailed(RuntimeError):
    """Ipopt stopped without a solution for another reason (``status``)."""

    def __init__(self, message: str, status: str):
        super().__init__(message)
        self.status = status


def ipopt(solver, **args):
    """(solution, stats, seconds) of one Ipopt call; ``StartInfeasible`` or ``SolverFailed`` if it has none, and
    ``interrupts.Interrupted`` if the user interrupted it."""
    interrupts.check()
    t0, began = time.perf_counter(), time.monotonic()
    sol = solver(**args)
    seconds = time.perf_counter() - t0
    interrupts.since(began)  # CasADi took an interrupt inside Ipopt for an exception: it is the user's
    stats = solver.stats()
    status = stats["return_status"]
    if status in INFEASIBLE:
        raise StartInfeasible(f"Ipopt: {status}")
    if not stats["success"]:
        raise SolverFailed(f"Ipopt stopped with status {status} after {stats['iter_count']} iterations", status)
    return sol, stats, seconds
