"""The starts layer: every study and the API make and verify their starts here.

- ``optimise(problem, T)``: the verified optimal start, single-phase on the
  paper's model, multi-phase (take-up, tensioning, acceleration) where the
  model options need it;
- ``verified``: the one verification loop (re-simulate, refine the RK4 steps,
  re-solve) of single, robust and phased starts;
- ``solved``: the one place where the solver's outcome becomes the user's
  ``Infeasible`` or ``NumericalFailure``;
- ``play(problem, law, T)``: a law simulated over [0, its end + settle
  window], sampled as a verification, with exact switching where the model
  needs it; ``simulate_law`` wraps it as a ``SimulationResult``.

Each result carries ``summary()`` (plain data), ``write(folder)`` (atomic) and
``plot()`` (matplotlib Figures). Summaries hold no timings, so committed
results regenerate byte for byte; ``timings()`` gives them separately.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from . import ocp
from .drives import DriveLaw, LinearRamp, TorqueProfile, make_law
from .errors import Infeasible, NumericalFailure, ProblemError
from .model import LOADS
from .plots import paper_figures, save
from .modes import fastest_mode
from .problem import RK4_STEP_RESOLUTION, VERBS
from .reports import profile_csv, table1, timeseries_csv
from .results import KEEP, Results, header
from .control import ControllerSettings, TensionLimit
from .drives.feedback import FeedbackLaw
from .simulation import IntegrationFailed, SimulationSettings, Trajectory, simulate, verify_settings
from .settings import StartSettings
from .simulation.closed_loop import ClosedLoopSimulator

VERIFY_TOL = 0.005    # a verified peak may exceed the optimiser's by at most 0.5 %
MAX_REFINEMENTS = 3   # times the RK4 steps per interval may be doubled to pass verification
GUESS_ENDS = {3: (0.1, 0.35), 2: (0.3,), 1: ()}  # phase ends of the multi-phase initial guess, shares of T
MAP_DT, MAP_RTOL, MAP_ATOL = 2e-3, 1e-7, 1e-9     # a law played on many systems (maps, sweeps): output period [s], tolerances


def end_time(law, T: float) -> float:
    """When the law hands over to the characteristic [s] (T where it has no own end)."""
    return max(T, float(getattr(law, "T", T)))


def play(problem, law: DriveLaw, T: float, params=None) -> Trajectory:
    """The law made for T [s], simulated on the problem (or on ``params``, a scenario's) over [0, its end + settle
    window], sampled as a verification."""
    return simulate(problem.params if params is None else params, law,
                    verify_settings(problem.start, end_time(law, T)))


def batch_settings(problem, T_end: float):
    """Simulation settings of a law handing over at T_end [s] played on many systems (``simulation.overloads``):
    the verification window, sampled every ``MAP_DT`` at ``MAP_RTOL``."""
    return replace(verify_settings(problem.start, T_end), dt_out=MAP_DT, rtol=MAP_RTOL, atol=MAP_ATOL)


def minmax(problem):
    """The problem with the min-max objective: the start of a given T, within the caps, whatever the file asks."""
    return replace(problem, start=replace(problem.start, objective="minmax"))


@dataclass(frozen=True)
class SimulationResult(Results):
    """A simulated start-up law on a problem, with its trajectory."""

    problem: object
    law: DriveLaw
    trajectory: Trajectory
    keep = KEEP

    @property
    def is_baseline(self) -> bool:
        return self.law.name == "abrupt"

    def summary(self) -> dict:
        """The law's block: peak, steady, overload, settle time, the law's description."""
        return dict(self.trajectory.summary(), drive=self.law.describe())

    def plot(self, ax=None) -> list:
        """The paper's Figs. 5-12 for this start, as Figures (``ax`` is not used: one figure each)."""
        return list(paper_figures(self.trajectory, self.law.describe()).values())

    def file_summary(self) -> dict:
        return dict(header(self.problem), **{("baseline" if self.is_baseline else "law"): self.summary()})

    def write_files(self, out: Path, summary: dict | None = None) -> dict:
        """Time series, Table 1 (the paper's model's abrupt start) and figures into ``out``; the summary block
        with the figure names."""
        (out / "timeseries.csv").write_text(timeseries_csv(self.trajectory), encoding="utf-8")
        if self.is_baseline and not self.problem.params.hybrid:  # the paper's Table 1 is of its own model's start
            (out / "table1.md").write_text(table1(self.trajectory), encoding="utf-8")
        block = self.summary()
        block["figures"] = save(paper_figures(self.trajectory), out)
        if summary is not None:
            summary["baseline" if self.is_baseline else "law"] = block
        return block


def simulate_law(problem, law: str | DriveLaw = "abrupt", T: float | None = None, **options) -> SimulationResult:
    """Simulate a law of the registry (or a ``DriveLaw``) for a start of T [s] (default ``start.T_s``).

    The abrupt start runs over the problem's window and tolerances (the paper's figures);
    any other law over its end plus ``start.settle_window_s``, sampled as a verification.
    """
    T = problem.start.T if T is None else T
    if isinstance(law, str):
        law = make_law(problem, law, T, options, where="--law")
    if law.name == "abrupt":
        return SimulationResult(problem, law, simulate(problem.params, law, problem.simulation))
    return SimulationResult(problem, law, play(problem, law, T))


def valve_ramp(problem, T: float) -> SimulationResult:
    """The conventional start to compare with: the torque limit ramped linearly over T [s]."""
    p = problem.params
    law = LinearRamp(T, p.r * p.S_initial, p.motor_drum_torque(0.0))
    return SimulationResult(problem, law, play(problem, law, T))


def solved(problem, solve, infeasible: str | None, failed: str):
    """``solve()``, with the solver's outcome as the user's error, ``problem.source`` first.

    ``infeasible``: the message where Ipopt finds no admissible profile, or a function that makes it (None: that
    is a failure too, with Ipopt's words); ``failed``: the message where Ipopt stops otherwise (``{status}`` and
    ``{error}`` are filled in).
    """
    try:
        return solve()
    except ocp.StartInfeasible as e:
        if infeasible is None:
            raise NumericalFailure(f"{problem.source}: {failed.format(status='infeasible', error=e)}") from None
        raise Infeasible(f"{problem.source}: {infeasible() if callable(infeasible) else infeasible}") from None
    except ocp.SolverFailed as e:
        raise NumericalFailure(f"{problem.source}: {failed.format(status=e.status, error=e)}") from None


def verified(solve, st):
    """The verification loop: ``solve(st, previous)`` -> a solution whose ``verify_all()`` gives
    [(label, planned overloads, trajectory)]; while a verified peak of a weighted or capped load exceeds the
    optimiser's by more than ``VERIFY_TOL``, solve again with twice the RK4 steps per interval (up to
    ``MAX_REFINEMENTS`` times). Returns (solution, trajectories, refinement notes, within tolerance)."""
    max_refinements, tol = MAX_REFINEMENTS, VERIFY_TOL  # read at the call: tests patch them
    sol, notes = solve(st, None), []
    judged = tuple(n for n in LOADS if st.weights.get(n, 0) > 0 or n in st.caps)
    while True:
        checks = sol.verify_all()
        worst = max((tr.overload(n) / planned[n] - 1.0, n, label) for label, planned, tr in checks for n in judged)
        within = worst[0] <= tol
        if within or len(notes) == max_refinements:
            if not within:
                notes.append(f"verified {worst[1]} peak{worst[2]} still {100 * worst[0]:.2f}% above the optimiser's "
                             f"after {max_refinements} refinements: the reported (verified) overloads stand; try "
                             "more intervals (start.N)")
            return sol, [tr for _, _, tr in checks], notes, within
        notes.append(f"verified {worst[1]} peak{worst[2]} {100 * worst[0]:.2f}% above the optimiser's with "
                     f"M = {st.M}; refined to M = {2 * st.M}")
        st = replace(st, M=2 * st.M)
        sol = solve(st, sol)


class _One:
    """A single solution's verification: one trajectory, no label (``settings``: its simulation settings, else
    the solution's own window)."""

    def __init__(self, sol, settings=None):
        self.sol, self.settings = sol, settings

    def verify_all(self):
        return [("", self.sol.planned_overload(), self.sol.verify(self.settings))]


def _single(p, knots, warm, compiled):
    """``solve(st, previous)`` of the single start, for ``verified``; ``knots``: a count (placed where ``warm``
    bends most) or the node indices themselves."""
    idx = ocp.select_knots(warm.torque, knots) if isinstance(knots, int) else knots

    def solve(st, previous):
        if previous is None:
            return _One(ocp.solve(p, st, st.T, knots=idx, warm=warm, compiled=compiled))
        sol = previous.sol
        try:
            return _One(ocp.solve(p, st, sol.T, knots=idx, warm=sol, compiled=compiled))
        except (ocp.StartInfeasible, ocp.SolverFailed):  # the warm start can mislead Ipopt: once more from the guess
            return _One(ocp.solve(p, st, sol.T, knots=idx, compiled=compiled))
    return solve


def solve_verified(p, st, knots: int | None = None, warm=None, compiled: bool = False):
    """Solve the single start, re-simulate and refine until verified: (solution, trajectory, notes, within).

    ``knots``: restrict the torque to that many linear breakpoints (PLC ramp blocks), placed where the ``warm``
    solution's torque bends most (``ocp.select_knots``), their torques optimised again; or a tuple of the node
    indices of the breakpoints.
    """
    one, trs, notes, within = verified(_single(p, knots, warm, compiled), st)
    return one.sol, trs[0], notes, within


@dataclass(frozen=True)
class VerifiedStart(Results):
    """An optimal start verified by re-simulation: the solution, its trajectory and the record."""

    problem: object
    solution: ocp.OptimalStart
    trajectory: Trajectory
    refinements: tuple
    within_tolerance: bool

    @property
    def T(self) -> float:
        return self.solution.T

    def lower_bound(self) -> dict:
        return ocp.lower_bound(self.problem.params, self.T)

    def verification(self, planned: dict, overload: dict) -> dict:
        return {"max_excess_percent": max(100.0 * (overload[n] / planned[n] - 1.0) for n in LOADS),
                "within_tolerance": self.within_tolerance, "tolerance_percent": 100.0 * VERIFY_TOL,
                "refinements": list(self.refinements)}

    def summary(self) -> dict:
        """The ``"optimal"`` block: like the baseline's, plus the start's own figures."""
        sol, st = self.solution, self.solution.settings
        block = self.trajectory.summary()
        lb = self.lower_bound()
        planned = sol.planned_overload()
        block.update({
            "drive": f"optimal torque profile ({st.objective}), then motor characteristic",
            "objective": st.objective,
            "start_time_s": sol.T,
            "lower_bound": lb,
            "gap_percent": {n: 100.0 * (block["overload"][n] / lb[n] - 1.0) for n in LOADS},
            "planned_overload": planned,
            "verified_window_s": float(self.trajectory.t[-1]),
            "verification": self.verification(planned, block["overload"]),
            "solver": {"status": sol.status, "iterations": sol.iterations},
            "settings": {"N": st.N, "M": st.M, "torque_min_Nm": st.torque_min,
                         "torque_rate_max_Nm_s": st.torque_rate_max, "weights": st.weights, "caps": st.caps},
        })
        return block

    def timings(self) -> dict:
        return {"solve_s": self.solution.solve_seconds, "build_s": getattr(self.solution, "build_seconds", 0.0)}

    def breakpoint_block(self) -> dict:
        """A breakpoint table's ``"breakpoints"`` block: its points, verified and planned overloads."""
        sol = self.solution
        return {"points": len(sol.knots), "t_s": [float(sol.t[k]) for k in sol.knots],
                "drum_torque_Nm": [float(sol.torque[k]) for k in sol.knots],
                "overload": {n: self.trajectory.overload(n) for n in LOADS},
                "planned_overload": sol.planned_overload(),
                "solver": {"status": sol.status, "iterations": sol.iterations}}

    def profile_csv(self) -> str:
        """``profile.csv``: the command the controller plays (the law's), with the trajectory's speeds."""
        return profile_csv(self.trajectory, self.T, self.solution.settings.export_period)

    def plot(self, ax=None) -> list:
        """The paper's Figs. 5-12 for the verified optimal start, as Figures."""
        return list(paper_figures(self.trajectory, "optimal start").values())

    def file_summary(self) -> dict:
        return dict(header(self.problem), optimal=self.summary())

    def write_files(self, tmp: Path, summary: dict) -> None:
        """``profile.csv`` and ``optimal_timeseries.csv``."""
        (tmp / "profile.csv").write_text(self.profile_csv(), encoding="utf-8")
        (tmp / "optimal_timeseries.csv").write_text(timeseries_csv(self.trajectory), encoding="utf-8")


@dataclass(frozen=True)
class VerifiedPhasedStart(VerifiedStart):
    """The verified optimal multi-phase start (take-up, tensioning, acceleration: ``ocp.phases``)."""

    def lower_bound(self) -> dict:
        """The bound of the rope over the acceleration phase (``ocp.lower_bound_acceleration``)."""
        return ocp.lower_bound_acceleration(self.solution.p, self.solution.durations[-1])

    def summary(self) -> dict:
        sol, tr = self.solution, self.trajectory
        block = tr.summary()
        planned = sol.planned_overload()
        lb = self.lower_bound()
        sw = block["switching"]
        ends = dict(zip(sol.phases, sol.phase_ends))
        block.update({
            "drive": f"optimal multi-phase torque profile ({sol.settings.objective}), then motor characteristic",
            "objective": sol.settings.objective,
            "start_time_s": sol.T,
            "phases": [{"phase": ph, "duration_s": d, "end_s": e, "intervals": n}
                       for ph, d, e, n in zip(sol.phases, sol.durations, sol.phase_ends, sol.counts)],
            "phase_ends_verified_s": {"take_up": sw["first_taut_s"] if "take_up" in ends else None,
                                      "tensioning": sw["breakaway_s"] if "tensioning" in ends else None},
            "lower_bound_acceleration": lb,
            "gap_percent": {"rope_tension_N": 100.0 * (block["overload"]["rope_tension_N"] / lb["rope_tension_N"]
                                                       - 1.0)},
            "planned_overload": planned,
            "verified_window_s": float(tr.t[-1]),
            "verification": self.verification(planned, block["overload"]),
            "solver": {"status": sol.status, "iterations": sol.iterations},
            "settings": {"N_per_phase": list(sol.counts), "M": sol.M, "torque_min_Nm": sol.settings.torque_min,
                         "torque_rate_max_Nm_s": sol.settings.torque_rate_max, "weights": sol.settings.weights,
                         "caps": sol.settings.caps},
        })
        return block

    def table(self, points: int):
        """The ``points``-point breakpoint table of the profile: the phase ends and the nodes where the torque
        bends most (``ocp.select_knots``), not re-optimised: (times [s], torques [N*m])."""
        sol = self.solution
        knots = list(ocp.select_knots(sol.torque, points, forced=np.cumsum(sol.counts)[:-1]))
        return sol.t[knots], sol.torque[knots]


def _phased(problem, T, warm=None, take_up_first: bool = False, last_resort: bool = True):
    """``solve(st, previous)`` of the multi-phase start, for ``verified``: each solve starts from the abrupt
    start's trajectory with the phase ends of the previous solution (or shares of T), then (from a slack rope)
    from ``take_up_guess``'s; the first from ``warm`` (a ``PhasedStart`` of a neighbouring T, same phases and
    intervals) where given, and cold if that fails. ``take_up_first``: from ``take_up_guess`` first.
    ``last_resort``: where every first guess fails or Ipopt calls the start infeasible, from the shortest start
    (``_from_shortest``; not within the shortest search itself)."""
    p = problem.params
    phases = ocp.phases_of(p)

    def solution(tx, st, previous):
        if previous is None and warm is not None and warm.counts == tx.counts and warm.phases == phases:
            try:
                return tx.solve(tx.warm_from(warm))
            except (ocp.StartInfeasible, ocp.SolverFailed):
                pass  # cold, as without a neighbour
        if take_up_first and previous is None:
            try:
                return tx.solve(tx.guess(take_up_guess(problem)))
            except ocp.SolverFailed:
                pass  # from the abrupt start's, as without it
        guess_tr = play(problem, make_law(problem, "abrupt", T), T)
        ends = [e * T for e in GUESS_ENDS[len(phases)]] if previous is None else list(previous.sol.phase_ends[:-1])
        try:
            return tx.solve(tx.guess(guess_tr, ends))
        except ocp.StartInfeasible:
            # Ipopt's verdict from one first guess, not a proof: just above the shortest start the feasible set
            # is thin, and the shortest start's own trajectory is the guess nearest it
            if not last_resort:
                raise
            return _from_shortest(problem, st, tx, T)
        except ocp.SolverFailed as failed:  # a start may exist, from another first guess
            if _long_take_up(problem, T) and not take_up_first and last_resort:
                # the rate continuation and the take-up guess failed slowly near the shortest start of a long
                # take-up (drawn crane 3: over 20 minutes at its shortest T); the shortest start is a start of
                # T's phases and intervals
                return _from_shortest(problem, st, tx, T)
            try:
                return _by_rate_continuation(p, st, T, phases, tx, guess_tr, ends, failed)
            except ocp.SolverFailed:
                if "take_up" not in phases or take_up_first:
                    raise
            try:
                return tx.solve(tx.guess(take_up_guess(problem)))
            except ocp.SolverFailed:
                if not last_resort:
                    raise
            return _from_shortest(problem, st, tx, T)  # the last resort

    def solve(st, previous):
        return _One(solution(ocp.PhasedTranscription(p, st, T, phases), st, previous), verify_settings(st, T))
    return solve


def _from_shortest(problem, st, tx, T: float):
    """The start of ``tx`` (T [s]) from the shortest start (``shortest_phased_start``), a start of the same
    phases and intervals; ``ocp.StartInfeasible`` where that is longer than T. An exit 3 checks the T it names
    this way (``_a_start_that_solves``)."""
    shortest = shortest_phased_start(problem, replace(st, objective="minmax"))
    if shortest.T > T * (1 + 1e-9):
        raise ocp.StartInfeasible(f"T = {T:g} s is shorter than the shortest start, {shortest.T:.4g} s")
    return tx.solve(tx.warm_from(shortest))


def take_up_guess(problem) -> Trajectory:
    """A start from a slack rope that meets the rope slowly: the ``tension-limit`` law's closed loop, noise-free and
    without delay, its ramp at the rate limit and its cap out of the way (phi = 5), over its take-up at the drum
    speed R/(c*r^2) and 3 T_s more. A drum that meets the rope faster than 2R/(c*r^2) is thrown back by it, so on
    cranes whose slack that speed takes seconds to take up, the abrupt start's trajectory (the slack gone in a
    fraction of a second) is far from every start; from this one the min-max start converged on drawn cranes
    where the abrupt start's did not in 10 minutes (issue 30)."""
    sim = problem.simulation
    t_end = 3.0 * _take_up_bound(problem) + 3.0 * problem.start.T  # the loop takes up at half the bound's speed
    key = (repr(problem.params), problem.start.torque_rate_max, t_end, sim.dt_out, sim.rtol, sim.atol)
    if key not in _TAKE_UP:  # a search asks for it up to three times
        c = ControllerSettings(phi=5.0, delay=0)
        law = TensionLimit.of(problem, c, 0.0, 0.0)
        _TAKE_UP.clear()
        _TAKE_UP[key] = ClosedLoopSimulator(problem.params, FeedbackLaw(law, c), SimulationSettings(
            t_end=t_end, dt_out=sim.dt_out, rtol=sim.rtol, atol=sim.atol)).run()
    return _TAKE_UP[key]


_TAKE_UP: dict = {}  # the last take-up start simulated


def _take_up_bound(problem) -> float:
    """The shortest the take-up can last [s]: the slack taken up at the fastest the drum may meet the rope,
    2R/(c*r^2) (docs/slack.md)."""
    p = problem.params
    return p.slack / (p.r * 2 * problem.start.torque_rate_max / (p.c * p.r ** 2))


def take_up_time(problem) -> float:
    """When ``take_up_guess``'s log first comes within 2 % of its steady speed [s]: a start that exists."""
    tr = take_up_guess(problem)
    v = tr["log_speed_m_s"] / problem.params.steady["log_speed_m_s"]
    near = np.flatnonzero(np.abs(v - 1.0) < 0.02)
    return float(tr.t[near[0]]) if near.size else float(tr.t[-1])


#: rate limits, as multiples of the problem's, whose optimum starts the problem's own solve when the abrupt
#: start's guess does not converge
RATE_CONTINUATION = (2.0, 4.0)


def _by_rate_continuation(p, st, T, phases, tx, guess_tr, ends, failed):
    """The multi-phase start of ``st`` solved from the optimum of the same start with a looser rate limit.

    Where the rate limit binds over much of the start (the paper's 2000 N*m/s on problems/slack_start.yaml),
    Ipopt wanders from the abrupt start's first guess, whose torque rates the limit clips; with twice the limit
    the same guess converges, and from that optimum the problem's own solve converges in tens of iterations.
    ``failed``: the direct solve's error, raised if no continuation converges either."""
    for factor in RATE_CONTINUATION:
        relaxed = replace(st, torque_rate_max=factor * st.torque_rate_max)
        rtx = ocp.PhasedTranscription(p, relaxed, T, phases)
        try:
            start = rtx.solve(rtx.guess(guess_tr, ends))
            return tx.solve(tx.warm_from(start))
        except ocp.SolverFailed:
            continue
    raise failed


def _too_short(p, st) -> str:
    """Why the single start of ``st`` is infeasible: too short (with the shortest feasible T), or none at all."""
    try:
        shortest = ocp.shortest_feasible(p, st)
    except (ocp.StartInfeasible, ocp.SolverFailed):
        return ("start: infeasible: no torque profile within the motor envelope and caps "
                f"{st.caps or '{}'} reaches the steady state; relax start.caps or start.torque_rate_max_Nm_s")
    return (f"start.T_s: infeasible: T_s = {st.T:g} s is too short for the motor envelope"
            f"{' and caps' if st.caps else ''}; the shortest feasible start is {shortest:.4g} s")


#: the shortest multi-phase start is searched from a min-max start at these multiples of ``shortest_estimate``,
#: in turn: the first that converges is the first guess of the shortest start (from the abrupt start's guess,
#: Ipopt's shortest start failed on 8 of 10 drawn slack cranes; from a converged min-max start it converged on 5
#: of the 6 that had one, in 23 to 133 iterations). On the first 20 drawn slack cranes of the campaign
#: (``tests/cranes.py``) the shortest start lay at 1.03 to 1.50 times the estimate. The last try is the take-up
#: start's T (TAKE_UP_MARGIN times ``take_up_time``), from its trajectory: a start that exists
SHORTEST_TRIES = (1.3, 1.6, 2.0, 2.6)
TAKE_UP_MARGIN = 1.3  # the last try's T over the take-up start's time to speed (``take_up_time``)
LONG_TAKE_UP = 0.5    # a take-up of more than this share of T: the take-up start is the first guess (``_phased``)


def shortest_phased(problem, st) -> float:
    """The shortest feasible multi-phase start [s] of ``problem`` within ``st``'s envelope, rate limit and caps;
    ``ocp.StartInfeasible`` or ``ocp.SolverFailed`` if none was found."""
    return shortest_phased_start(problem, st).T


_SHORTEST: dict = {}  # the last shortest multi-phase starts found, by system and settings: one search a process


def shortest_estimate(problem) -> float:
    """A short start [s]: the slack taken up at the fastest the drum may meet the rope (``_take_up_bound``), then
    the torque ramped to its steady value at the rate limit."""
    p = problem.params
    ramp = p.steady["drive_torque_Nm"] / problem.start.torque_rate_max
    return ramp + (_take_up_bound(problem) if p.slack > 0 else 0.0)


def shortest_phased_start(problem, st) -> "ocp.PhasedStart":
    """The shortest feasible multi-phase start of ``problem`` within ``st``'s envelope, rate limit and caps
    (``shortest_phased``), from the first min-max start of ``_shortest_tries`` that converges.

    The search depends on the problem alone, not on ``st``'s T or RK4 steps: each try is solved on the steps a
    file of its T needs (at least the default start.M), and so is the shortest start. A run at the T an exit 3
    names (another T_s and start.M in the same file) then finds the same shortest start."""
    base = replace(st, T=0.0, M=StartSettings.M, objective="minmax")
    key = (repr(problem.params), repr(base))
    if key in _SHORTEST:
        return _SHORTEST[key]
    p, failure = problem.params, None
    for T, from_take_up in _shortest_tries(problem):
        at = replace(base, T=T, M=max(base.M, _steps_needed(problem, base, T)))
        try:
            sol = _phased(replace(problem, start=at), T, take_up_first=from_take_up, last_resort=False)(
                at, None).sol
            short = replace(at, objective="shortest")
            tx = ocp.PhasedTranscription(p, short, sol.T, sol.phases)
            out = tx.solve(tx.warm_from(sol))
            need = _steps_needed(problem, base, _up(out.T))
            if need != at.M or out.T < 0.8 * sol.T:
                # again on the RK4 steps a file of the shortest T needs, and the phases' steps for that T
                again = replace(base, T=out.T, M=max(base.M, need), objective="shortest")
                tx = ocp.PhasedTranscription(p, again, out.T, out.phases)
                out = tx.solve(tx.warm_from(out))
            if len(_SHORTEST) > 8:
                _SHORTEST.clear()
            _SHORTEST[key] = out
            return out
        except (ocp.StartInfeasible, ocp.SolverFailed) as e:
            failure = e
    raise failure


def _shortest_tries(problem) -> list[tuple[float, bool]]:
    """(T [s], from ``take_up_guess`` first) of each min-max start that ``shortest_phased`` solves, in turn, to
    start its search from: SHORTEST_TRIES times ``shortest_estimate``, then (from a slack rope) the take-up
    start's T where it is longer. A try whose take-up alone fills more than LONG_TAKE_UP of it starts from the
    take-up start's trajectory."""
    estimate = shortest_estimate(problem)
    Ts = [k * estimate for k in SHORTEST_TRIES]
    if problem.params.slack > 0:
        T_take = TAKE_UP_MARGIN * take_up_time(problem)
        if T_take > Ts[-1]:
            Ts.append(T_take)
    return [(T, _long_take_up(problem, T)) for T in Ts]


def _long_take_up(problem, T: float) -> bool:
    """Whether the slack alone takes more than LONG_TAKE_UP of T [s] to take up (``_take_up_bound``): the abrupt
    start's guess, which takes it up at once, is far from every start then."""
    return problem.params.slack > 0 and _take_up_bound(problem) > LONG_TAKE_UP * T


def _too_short_phased(problem, st, failed: bool) -> Infeasible | NumericalFailure:
    """The user's error where the multi-phase start of ``st`` has no solution (``failed``: Ipopt failed, rather
    than finding the start infeasible): exit 3 with the shortest feasible start where it is longer than T_s."""
    caps = " and caps" if st.caps else ""
    where = (f"T_s = {st.T:g} s is too short to take up the slack, break the log away and reach the steady state "
             f"within the motor envelope{caps} and start.torque_rate_max_Nm_s")
    try:
        shortest = shortest_phased(problem, st)
    except (ocp.StartInfeasible, ocp.SolverFailed):
        searched = max(T for T, _ in _shortest_tries(problem))
        if failed:
            return NumericalFailure(f"{problem.source}: start: Ipopt failed on the multi-phase start, and found no "
                                    f"start up to T_s = {searched:.3g} s either; try more intervals (start.N), a "
                                    "longer start (start.T_s) or a higher start.torque_rate_max_Nm_s")
        return Infeasible(f"{problem.source}: start.T_s: infeasible: {where}, and no start was found up to "
                          f"{searched:.3g} s; try a higher start.torque_rate_max_Nm_s or a stronger motor")
    if shortest > st.T:
        run = _a_start_that_solves(problem, st)
        if run is None:
            return Infeasible(f"{problem.source}: start.T_s: infeasible: {where}; the shortest feasible start is "
                              f"{_up(shortest):g} s, but no min-max start up to {_up(RUN_MARGINS[-1] * shortest):g} "
                              "s converged from it; try a longer start (start.T_s)")
        steps = f" (with start.M at least {run.M} there)" if run.M > st.M else ""
        return Infeasible(f"{problem.source}: start.T_s: infeasible: {where}; the shortest feasible start is "
                          f"{_up(shortest):g} s, and a start of T_s = {run.T:g} s solves{steps}")
    return NumericalFailure(f"{problem.source}: start: Ipopt failed on the multi-phase start at T_s = {st.T:g} s, "
                            f"though a start exists from {_up(shortest):g} s; try more intervals (start.N) or "
                            "another T_s")


#: the T [s] an exit 3 offers the user, as multiples of the shortest start: the first at which the min-max start
#: converged from the shortest start. At the shortest T itself the feasible set is a point, and the min-max NLP
#: has no interior there (drawn crane 10: exit 4 at its shortest 4.028 s, exit 0 at 4.05 s); and a run's own
#: search may end in another local shortest start, up to 0.6 % longer (drawn crane 5: 8.472 s against 8.424 s)
RUN_MARGINS = (1.01, 1.03, 1.1)


def _a_start_that_solves(problem, st) -> StartSettings | None:
    """The settings (T [s], start.M) of the first min-max start of RUN_MARGINS that converged from the shortest
    start, solved as a run of that T solves it last (``_from_shortest``, start.M raised where the check on load
    asks it); None if none did."""
    shortest = shortest_phased_start(problem, replace(st, objective="minmax"))
    for margin in RUN_MARGINS:
        T = _up(margin * shortest.T)
        run = replace(st, T=T, M=max(st.M, _steps_needed(problem, st, T)))
        try:
            _from_shortest(problem, run, ocp.PhasedTranscription(problem.params, run, T, shortest.phases), T)
            return run
        except (ocp.StartInfeasible, ocp.SolverFailed):
            continue
    return None


def _steps_needed(problem, st, T: float) -> int:
    """The RK4 steps per interval a problem file of start T [s] needs (the check on load: T/(N*M) at most
    RK4_STEP_RESOLUTION/omega)."""
    return math.ceil(T * fastest_mode(problem.params, closed_loop=False) / (st.N * RK4_STEP_RESOLUTION))


def _up(T: float) -> float:
    """``T`` [s] rounded up to 4 significant digits, the float its printed digits read as: a start of the
    printed T is feasible."""
    scale = 10.0 ** (math.floor(math.log10(T)) - 3)
    return float(f"{math.ceil(T / scale) * scale:.4g}")


def verified_start(problem, T: float | None = None, warm=None, compiled: bool = False) -> VerifiedStart:
    """``optimise`` without the user's wording: ``ocp.StartInfeasible``, ``ocp.SolverFailed`` and
    ``IntegrationFailed`` propagate as they are (a search that only asks whether a start exists)."""
    p, st = problem.params, problem.start
    if T is not None:
        st = replace(st, T=T)
    if p.hybrid:
        one, trs, notes, within = verified(_phased(problem, st.T, warm), st)
        return VerifiedPhasedStart(problem, one.sol, trs[0], tuple(notes), within)
    sol, tr, notes, within = solve_verified(p, st, warm=warm, compiled=compiled)
    return VerifiedStart(problem, sol, tr, tuple(notes), within)


def optimise(problem, T: float | None = None, warm=None, compiled: bool = False) -> VerifiedStart:
    """The verified optimal start of ``problem`` (at ``T`` [s] if given); failures as one-line errors.

    On the paper's model, the single-phase start (``warm``: a neighbouring solution to start from;
    ``compiled``: see ``ocp.solve``); with a slack or unilateral rope or static friction, the multi-phase start
    through the phases the initial state needs (a ``VerifiedPhasedStart``).
    """
    st = problem.start if T is None else replace(problem.start, T=T)
    if problem.params.hybrid:
        try:
            return verified_start(problem, T, warm, compiled)
        except ocp.StartInfeasible:
            raise _too_short_phased(problem, st, failed=False) from None
        except ocp.SolverFailed:
            raise _too_short_phased(problem, st, failed=True) from None
        except IntegrationFailed as e:
            raise NumericalFailure(f"{problem.source}: the optimal start's verification failed: {e}") from None
    infeasible = lambda: _too_short(problem.params, st)  # noqa: E731 -- a solve: only where needed
    failed = ("start: Ipopt failed ({status}); try more intervals (start.N), a longer start (start.T_s) or a "
              "looser torque_rate_max_Nm_s")
    try:
        return solved(problem, lambda: verified_start(problem, T, warm, compiled), infeasible, failed)
    except IntegrationFailed as e:
        raise NumericalFailure(f"{problem.source}: the optimal start's verification failed: {e}") from None


def breakpoint_table(problem, start: VerifiedStart, points: int | None = None) -> VerifiedStart:
    """The ``points``-point (default ``start.breakpoints``) table for ``start``: min-max at its T, same caps."""
    st = replace(problem.start, objective="minmax", T=start.T)
    points = min(points or st.breakpoints, st.N + 1)
    sol, tr, notes, within = solved(
        problem, lambda: solve_verified(problem.params, st, knots=points, warm=start.solution), None,
        f"start.breakpoints: no {points}-point table found ({{error}}); try more breakpoints")
    return VerifiedStart(problem, sol, tr, tuple(notes), within)


def shortest_table(problem, shortest: VerifiedStart, points: int | None = None,
                   first: VerifiedStart | None = None) -> VerifiedStart:
    """The shortest start of a ``points``-point (default ``start.breakpoints``) table within the caps of
    ``shortest``, the optimiser's shortest start under them (``shortest.problem`` has the objective 'shortest'
    and those caps): a free-T table NLP on the knots of the min-max table of ``shortest``'s T (``first`` if
    already solved: ``breakpoint_table(problem, shortest, points)``), which is its first guess. On the paper's
    problem Ipopt takes 23 + 24 iterations this way, and 143 from the shortest start. A table hands over to the
    characteristic instead of reaching the steady state at T, so it may be shorter than ``shortest``."""
    first = breakpoint_table(problem, shortest, points) if first is None else first
    sp = shortest.problem
    st = replace(sp.start, T=shortest.T)
    sol, tr, notes, within = solved(
        sp, lambda: solve_verified(sp.params, st, knots=first.solution.knots, warm=first.solution), None,
        f"the shortest {len(first.solution.knots)}-point table failed ({{error}})")
    return VerifiedStart(sp, sol, tr, tuple(notes), within)


def points_law(problem, table: VerifiedStart) -> TorqueProfile:
    """A solved breakpoint table (``breakpoint_table``, ``shortest_table``) as the drive law a PLC plays: its
    points, linear between them, then the command rising at the rate limit."""
    knots = list(table.solution.knots)
    return TorqueProfile(table.solution.t[knots], table.solution.torque[knots],
                         rate_after_Nm_s=problem.start.torque_rate_max)


def table_law(problem, start: VerifiedStart, points: int | None = None) -> TorqueProfile:
    """The breakpoint table of ``start`` as the drive law a PLC plays: re-optimised on the paper's model, the
    phase ends and bends of the profile for a multi-phase start."""
    if isinstance(start, VerifiedPhasedStart):
        t, M = start.table(points or problem.start.breakpoints)
        return TorqueProfile(t, M, rate_after_Nm_s=problem.start.torque_rate_max)
    return points_law(problem, breakpoint_table(problem, start, points))


class _Scenarios:
    """A robust solution's verification: every scenario, labelled."""

    def __init__(self, sol):
        self.sol = sol

    def verify_all(self):
        return [(f" of scenario {k}", s.planned_overload(), tr)
                for k, (s, tr) in enumerate(zip(self.sol.starts, self.sol.verify()))]


def _robust_phased(problem, nominal, ps, weights, T, earlier=None):
    """``solve(st, previous)`` of the robust multi-phase start, for ``verified``: scenario generation from the
    nominal scenario and the one that takes the most pull to break away, whose optimal start, as an increment, is
    the first guess (it breaks every log away before T, so its simulation on every scenario orders all their
    switching events). A refinement starts from the previous robust profile and its scenarios. ``earlier``:
    (an earlier robust start over the first of these scenarios, the scenario to add to its NLP): generation
    starts from that start's profile and scenarios with the one added (the grid check's worst point)."""
    if earlier is not None:
        law, first_chosen = earlier[0].profile(), sorted(set(earlier[0].chosen) | {earlier[1]})
    else:
        k = max(range(len(ps)), key=lambda i: (ocp.phases.breakaway_force(ps[i]), -i))
        first = nominal if k == 0 else optimise(replace(minmax(problem), params=ps[k]), T)
        law, first_chosen = first.solution.profile().increment_of(ps[k]), [0, k]

    def solve(st, previous):
        start, chosen = (law, first_chosen) if previous is None else (previous.sol.profile(),
                                                                      list(previous.sol.chosen))
        return _Scenarios(ocp.robust_phases.generated_scenarios(
            ps, weights, st, T, start, lambda lw: play_scenarios(problem, lw, T), chosen, VERIFY_TOL))
    return solve


def play_scenarios(problem, law, T: float) -> list[Trajectory]:
    """``law`` simulated on every scenario of ``problem`` over [0, T + settle window]; a failure names its
    scenario."""
    return play_each(problem, law, T, [(f"scenario {k} ({sc.label})", sc.params)
                                       for k, sc in enumerate(problem.scenarios)])


def play_each(problem, law, T: float, systems: list) -> list[Trajectory]:
    """``law`` simulated on each system of ``systems`` [(label, params)] over [0, T + settle window]; a failure
    is the user's error of the ``scenarios`` section, with its label."""
    out = []
    for label, params in systems:
        try:
            out.append(play(problem, law, T, params))
        except IntegrationFailed as e:
            raise NumericalFailure(f"{problem.source}: scenarios: {label}: {e}") from None
    return out


def robust_start(problem, T: float | None = None, compiled: bool = True, nominal=None, rates=None, earlier=None):
    """The nominal optimal start, then the robust start of the problem's scenarios at T [s] (else ``start.T_s``),
    verified on every scenario: (nominal ``VerifiedStart``, ``ocp.RobustStart``, trajectories, refinement notes,
    within tolerance); failures as one-line errors. ``nominal``: the nominal start, if already solved;
    ``rates``: the first guess of the shared torque rates on the paper's model [N*m/s] (default the nominal's);
    ``earlier``: on the model options, (an earlier robust start over the first scenarios, the index of the
    scenario to add to its NLP), whose RK4 steps it starts from."""
    if not problem.scenarios:
        raise ProblemError(problem.source, "scenarios", "a scenarios section for the robust start (values per "
                           "key path, nominal first, or a list of cases)")
    T = problem.start.T if T is None else T
    if nominal is None:
        nominal = optimise(minmax(problem), T)
    st = replace(problem.start, objective="minmax", T=T)
    ps = [sc.params for sc in problem.scenarios]
    weights = [sc.weight for sc in problem.scenarios]
    if problem.params.hybrid:
        solve = _robust_phased(problem, nominal, ps, weights, T, earlier)
        if earlier is not None:
            st = replace(st, M=earlier[0].structure.M)
    else:
        rates = nominal.solution.rate[:st.N] if rates is None else rates

        def solve(st_, previous):
            if previous is None:
                return _Scenarios(ocp.solve_robust(ps, weights, st_, T, rates, compiled=compiled))
            sol = previous.sol
            return _Scenarios(ocp.solve_robust(ps, weights, st_, T, sol.starts[0].rate[:st_.N],
                                               X_guess=[s.X for s in sol.starts], compiled=compiled))
    try:
        wrapped, trs, notes, within = solved(
            problem, lambda: verified(solve, st),
            "scenarios: infeasible: no one torque increment keeps every scenario within the motor envelope"
            f"{' and caps' if st.caps else ''} over T_s = {T:g} s; try a longer start (start.T_s), fewer or "
            "closer scenarios, or relax start.caps",
            "scenarios: Ipopt failed ({status}) on the robust start; try more intervals (start.N), a longer start "
            "(start.T_s) or closer scenarios")
    except IntegrationFailed as e:
        raise NumericalFailure(f"{problem.source}: scenarios: the robust profile's re-simulation failed: {e}") from None
    return nominal, wrapped.sol, trs, notes, within


VERBS.update(simulate=simulate_law, optimise=optimise)  # Problem.simulate and Problem.optimise
