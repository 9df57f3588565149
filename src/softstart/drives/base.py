"""Interface every start-up law implements, and the registry of laws by name.

Two layers. A ``DriveLaw`` gives the drum torque [N*m] as an expression of
time, state and a piecewise-constant parameter vector ``u``. A *law* of the
registry (``LAWS``) is what a user names: a factory ``make(problem, T,
**options)`` that returns a ``DriveLaw`` for a start of T [s], with its
options declared (``Option``) and validated like a problem file.

Contract for adding a law: one module in ``softstart/drives/`` that defines
its factory and calls ``register(name, factory, options, description)``; the
package imports every module in it, so nothing else changes. A factory gets a
validated ``options`` dict with every default filled in.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from typing import Callable

import casadi as ca
import numpy as np

from ..errors import ProblemError
from ..parameters import Parameters


class Ops:
    """The few non-arithmetic operations a law may use, for CasADi or for numpy."""

    def __init__(self, if_else, fmin, fmax, exp):
        self.if_else, self.fmin, self.fmax, self.exp = if_else, fmin, fmax, exp


CASADI = Ops(ca.if_else, ca.fmin, ca.fmax, ca.exp)
NUMPY = Ops(np.where, np.minimum, np.maximum, np.exp)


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

    #: a sampled feedback law (``drives.feedback``): the simulator runs its closed loop instead
    sampled = False

    def increment_of(self, p: Parameters) -> "DriveLaw":
        """The law as played on another system: torques set in N*m become increments over its holding
        torque r*S_k0 (set as on ``p``). A law given as a share of the characteristic plays as it is."""
        return self


@dataclass(frozen=True)
class Option:
    """A law's option: a check on a number, the words for what is expected, a default.

    ``default`` is a number or a function of (problem, T) giving one.
    """

    ok: Callable[[float], bool]
    words: str
    default: object


@dataclass(frozen=True)
class Law:
    name: str
    make: Callable          # (problem, T [s], **options) -> DriveLaw
    options: dict           # option name -> Option
    description: str
    optimised: bool = False  # made by the optimiser (its T is the start's)
    feedback: bool = False   # a sampled feedback law: no start time of its own


LAWS: dict[str, Law] = {}


def register(name: str, make, options: dict | None = None, description: str = "", optimised: bool = False,
             feedback: bool = False):
    LAWS[name] = Law(name, make, dict(options or {}), description, optimised, feedback)


def check_options(name: str, given, source, where: str = "laws") -> dict:
    """``given`` (a mapping, or None) checked against the law's options; ``ProblemError`` otherwise."""
    if name not in LAWS:
        near = difflib.get_close_matches(name, list(LAWS), n=1, cutoff=0.6)
        raise ProblemError(source, where if where.startswith("--") else f"{where}.{name}",
                           f"one of the laws {', '.join(LAWS)}"
                           + (f" (did you mean '{near[0]}'?)" if near else ""), name)
    law = LAWS[name]
    if given is None:
        given = {}
    if not isinstance(given, dict):
        raise ProblemError(source, f"{where}.{name}", f"a mapping of law {name}'s options, or nothing", given)
    out = {}
    for key, v in given.items():
        if key not in law.options:
            raise ProblemError(source, f"{where}.{name}.{key}", f"an option of law {name}: "
                               + (", ".join(law.options) or "it takes none"), key)
        opt = law.options[key]
        if v is None:
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not opt.ok(v):
            raise ProblemError(source, f"{where}.{name}.{key}", f"{opt.words} (an option of law {name})", v)
        out[key] = float(v)
    return out


def law_options(name: str, given: dict | None, problem, T: float, where: str = "laws") -> dict:
    """``given`` checked against the law's options, every default filled in; ``ProblemError`` otherwise."""
    out = check_options(name, given, getattr(problem, "source", "<problem>"), where)
    for key, opt in LAWS[name].options.items():
        if key not in out:
            out[key] = opt.default(problem, T) if callable(opt.default) else opt.default
    return out


def make_law(problem, name: str, T: float, options: dict | None = None, where: str = "laws") -> DriveLaw:
    """The law ``name`` for a start of T [s] on ``problem``, its options validated."""
    options = law_options(name, options, problem, T, where)
    return LAWS[name].make(problem, T, **options)
