"""softstart: smooth start-up torque profiles for hydraulic forest-crane winches.

The public API::

    import softstart
    problem = softstart.Problem.from_yaml("problems/paper.yaml")
    baseline = problem.simulate("abrupt")        # a SimulationResult
    start = problem.optimise(T=1.5)              # a VerifiedStart
    front = softstart.pareto(problem)            # a ParetoResult
    robust = softstart.robust(problem)           # a RobustResult (needs a scenarios section)

Every result has ``.summary()`` (plain data), ``.write(folder)`` (atomic) and
``.plot()`` (matplotlib Figures). Importing softstart sets no matplotlib backend.
"""

from ._version import __version__  # noqa: E402
from .errors import Failure, Infeasible, NumericalFailure  # noqa: E402
from .problem import Problem, ProblemError  # noqa: E402
from .studies.pareto import ParetoResult, pareto  # noqa: E402
from .studies.robust import RobustResult, robust  # noqa: E402
from .studies.run import RunResult, SimulationResult, VerifiedStart, run  # noqa: E402

__all__ = ["__version__", "Problem", "ProblemError", "Failure", "Infeasible", "NumericalFailure", "pareto", "run", "robust",
           "ParetoResult", "RobustResult", "RunResult", "SimulationResult", "VerifiedStart"]
