"""Interface every start-up law implements."""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..parameters import Parameters


class Ops:
    """The few non-arithmetic operations a law may use, for CasADi or for numpy."""

    def __init__(self, if_else, fmin, fmax):
        self.if_else, self.fmin, self.fmax = if_else, fmin, fmax


CASADI = Ops(ca.if_else, ca.fmin, ca.fmax)
NUMPY = Ops(np.where, np.minimum, np.maximum)


class DriveLaw:
    """Drum torque as a function of time, state and a piecewise-constant ``u``."""

    name = "base"
    #: length of the per-segment parameter vector u
    n_u = 0

    def torque(self, p: Parameters, t, q, u, ops: Ops = CASADI):
        """Drum torque [N*m]: a CasADi expression, or numpy arrays with ``ops=NUMPY``."""
        raise NotImplementedError

    def segments(self) -> list[tuple[float, list[float]]]:
        """[(start time [s], u)], sorted; the last segment runs to the end."""
        return [(0.0, [])]

    def discontinuities(self) -> list[float]:
        """Times [s] where the torque may jump: the integrator restarts there."""
        return []

    def cache_key(self) -> tuple:
        """Everything the torque expression depends on besides ``u`` (for caching integrators)."""
        return (type(self).__module__, type(self).__qualname__)

    def describe(self) -> str:
        return self.name
