"""softstart: smooth start-up torque profiles for hydraulic forest-crane winches.

The public API::

    import softstart
    problem = softstart.Problem.from_yaml("problems/paper.yaml")
    baseline = problem.simulate("abrupt")        # a SimulationResult
    start = problem.optimise(T=1.5)              # a VerifiedStart
    front = softstart.pareto(problem)            # a ParetoResult
    robust = softstart.robust(problem)           # a RobustResult (needs a scenarios section)
    fitted = problem.fit()                       # a FitResult (needs a fit section); fitted.problem

Every result has ``.summary()`` (plain data), ``.write(folder)`` (atomic) and
``.plot()`` (matplotlib Figures). Importing softstart sets no matplotlib backend.
"""

import importlib
import os

# Ipopt's linear solver (MUMPS) calls the OpenBLAS that CasADi bundles, built with OpenMP, which runs as many
# threads as the machine has cores, and its sums then round in another order: the multi-phase start's path moved
# with the core count (a drawn slack crane took 152 Ipopt iterations on 2 threads and 169 on 1, to another local
# optimum and another profile). One thread gives every machine the same path, at no cost in time (about 40 ms
# an iteration either way, its matrices being small), and no oversubscription beside worker processes. CasADi
# loads the libraries with its first solver, after these lines.
os.environ["OPENBLAS_NUM_THREADS"] = "1"
os.environ["OMP_NUM_THREADS"] = "1"

from . import interrupts  # noqa: E402
from ._version import __version__  # noqa: E402

interrupts.install()  # Ctrl-C inside a CasADi call raises KeyboardInterrupt, never a solver failure

#: the public names and the modules that hold them, imported on first use (PEP 562): ``import softstart`` and
#: the command line start at once, and a Ctrl-C while they load is the CLI's to handle
FACE = {"Problem": "problem", "ProblemError": "problem", "Failure": "errors", "Infeasible": "errors",
        "NumericalFailure": "errors", "pareto": "studies.pareto", "ParetoResult": "studies.pareto",
        "robust": "studies.robust", "RobustResult": "studies.robust", "run": "studies.run",
        "RunResult": "studies.run", "fit": "studies.fit", "FitResult": "studies.fit", "SimulationResult": "studies.run", "VerifiedStart": "studies.run"}

__all__ = ["__version__", *FACE]


def __getattr__(name: str):
    if name not in FACE:
        raise AttributeError(f"module 'softstart' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{FACE[name]}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(FACE))
