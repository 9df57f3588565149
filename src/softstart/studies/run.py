"""The run study: abrupt baseline, verified optimal start, breakpoint table, valve ramp.

Each result carries ``summary()`` (plain data, the blocks of ``summary.json``),
``write(folder)`` (atomic) and ``plot()`` (matplotlib Figures). Summaries hold
no timings, so committed results regenerate byte for byte; ``timings()``
gives them separately.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .. import __version__, ocp
from ..atomic import atomic_dir
from ..drives import DriveLaw, LinearRamp, TorqueProfile, make_law
from ..exports import TABLE_POINTS, amplifier_settings, structured_text
from ..errors import Failure, Infeasible, NumericalFailure
from ..modes import modes
from ..plots import overlay_figures, paper_figures, save
from ..reports import breakpoints_csv, comparison, problem_block, profile_csv, table1, timeseries_csv, to_json
from ..simulation import LOADS, IntegrationFailed, Trajectory, simulate


#: subfolders of a results folder that other commands write, kept when run or simulate rewrite it
KEEP = ("pareto", "compare", "robust", "map")


def write_json(path: Path, obj) -> None:
    path.write_text(to_json(obj), encoding="utf-8")


@dataclass(frozen=True)
class SimulationResult:
    """A simulated start-up law on a problem, with its trajectory."""

    problem: object
    law: DriveLaw
    trajectory: Trajectory

    @property
    def is_baseline(self) -> bool:
        return self.law.name == "abrupt"

    def summary(self) -> dict:
        """The law's block: peak, steady, overload, settle time, the law's description."""
        return dict(self.trajectory.summary(), drive=self.law.describe())

    def plot(self, ax=None) -> list:
        """The paper's Figs. 5-12 for this start, as Figures (``ax`` is not used: one figure each)."""
        return list(paper_figures(self.trajectory, self.law.describe()).values())

    def write_files(self, out: Path) -> dict:
        """Time series, Table 1 and figures into ``out``; the summary block with the figure names."""
        (out / "timeseries.csv").write_text(timeseries_csv(self.trajectory), encoding="utf-8")
        if self.is_baseline and not self.problem.params.hybrid:  # the paper's Table 1 is of its own model's start
            (out / "table1.md").write_text(table1(self.trajectory), encoding="utf-8")
        block = self.summary()
        block["figures"] = save(paper_figures(self.trajectory), out)
        return block

    def write(self, folder) -> Path:
        """Atomically: ``summary.json`` (``"modes"``, ``"baseline"`` or ``"law"``), ``timeseries.csv``,
        ``table1.md`` (the abrupt start only) and the figures."""
        self.summary(), modes(self.problem.params)  # CasADi first: it would catch a Ctrl-C while writing
        with atomic_dir(Path(folder), keep=KEEP) as tmp:
            summary = {"softstart_version": __version__, "problem": problem_block(self.problem),
                       "modes": modes(self.problem.params),
                       ("baseline" if self.is_baseline else "law"): self.write_files(tmp)}
            write_json(tmp / "summary.json", summary)
        return Path(folder)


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
    return SimulationResult(problem, law, simulate(problem.params, law, ocp.verify_settings(
        problem.start, max(T, float(getattr(law, "T", T))))))


@dataclass(frozen=True)
class VerifiedStart:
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
            "verification": {
                "max_excess_percent": max(100.0 * (block["overload"][n] / planned[n] - 1.0) for n in LOADS),
                "within_tolerance": self.within_tolerance,
                "tolerance_percent": 100.0 * ocp.VERIFY_TOL,
                "refinements": list(self.refinements)},
            "solver": {"status": sol.status, "iterations": sol.iterations},
            "settings": {"N": st.N, "M": st.M, "torque_min_Nm": st.torque_min,
                         "torque_rate_max_Nm_s": st.torque_rate_max, "weights": st.weights, "caps": st.caps},
        })
        return block

    def timings(self) -> dict:
        return {"solve_s": self.solution.solve_seconds, "build_s": self.solution.build_seconds}

    def breakpoint_block(self) -> dict:
        """A breakpoint table's ``"breakpoints"`` block: its points, verified and planned overloads."""
        sol = self.solution
        return {"points": len(sol.knots), "t_s": [float(sol.t[k]) for k in sol.knots],
                "drum_torque_Nm": [float(sol.torque[k]) for k in sol.knots],
                "overload": {n: self.trajectory.overload(n) for n in LOADS},
                "planned_overload": sol.planned_overload(),
                "solver": {"status": sol.status, "iterations": sol.iterations}}

    def profile_csv(self) -> str:
        return profile_csv(self.trajectory, self.T, self.solution.settings.export_period)

    def plot(self, ax=None) -> list:
        """The paper's Figs. 5-12 for the verified optimal start, as Figures."""
        return list(paper_figures(self.trajectory, "optimal start").values())

    def write(self, folder) -> Path:
        """Atomically: ``summary.json`` (``"optimal"``), ``profile.csv``, ``optimal_timeseries.csv``."""
        self.summary(), modes(self.problem.params)  # CasADi first: it would catch a Ctrl-C while writing
        with atomic_dir(Path(folder)) as tmp:
            (tmp / "profile.csv").write_text(self.profile_csv(), encoding="utf-8")
            (tmp / "optimal_timeseries.csv").write_text(timeseries_csv(self.trajectory), encoding="utf-8")
            write_json(tmp / "summary.json", {"softstart_version": __version__,
                                              "problem": problem_block(self.problem),
                                              "modes": modes(self.problem.params), "optimal": self.summary()})
        return Path(folder)


def optimise(problem, T: float | None = None, warm: ocp.OptimalStart | None = None,
             compiled: bool = False) -> VerifiedStart:
    """The verified optimal start of ``problem`` (at ``T`` [s] if given); failures as one-line errors.

    ``warm``: a neighbouring solution to start from; ``compiled``: see ``ocp.solve``.
    """
    problem.require_paper_model("this optimal start (Problem.optimise)")
    p, st = problem.params, problem.start
    if T is not None:
        st = replace(st, T=T)
    try:
        sol, tr, notes, within = ocp.solve_verified(p, st, warm=warm, compiled=compiled)
    except ocp.StartInfeasible:
        try:
            shortest = ocp.shortest_feasible(p, st)
        except (ocp.StartInfeasible, ocp.SolverFailed):
            raise Infeasible(f"{problem.source}: start: infeasible: no torque profile within the motor envelope "
                             f"and caps {st.caps or '{}'} reaches the steady state; relax start.caps or "
                             "start.torque_rate_max_Nm_s") from None
        raise Infeasible(f"{problem.source}: start.T_s: infeasible: T_s = {st.T:g} s is too short for the motor "
                         f"envelope{' and caps' if st.caps else ''}; the shortest feasible start is "
                         f"{shortest:.4g} s") from None
    except ocp.SolverFailed as e:
        raise NumericalFailure(f"{problem.source}: start: Ipopt failed ({e.status}); try more intervals "
                               "(start.N), a longer start (start.T_s) or a looser torque_rate_max_Nm_s") from None
    return VerifiedStart(problem, sol, tr, tuple(notes), within)


def breakpoint_table(problem, start: VerifiedStart, points: int | None = None) -> VerifiedStart:
    """The ``points``-point (default ``start.breakpoints``) table for ``start``: min-max at its T, same caps."""
    st = replace(problem.start, objective="minmax", T=start.T)
    points = min(points or st.breakpoints, st.N + 1)
    try:
        sol, tr, notes, within = ocp.solve_verified(problem.params, st, knots=points, warm=start.solution)
    except (ocp.StartInfeasible, ocp.SolverFailed) as e:
        raise NumericalFailure(f"{problem.source}: start.breakpoints: no {points}-point table found "
                               f"({e}); try more breakpoints") from None
    return VerifiedStart(problem, sol, tr, tuple(notes), within)


def valve_ramp(problem, T: float) -> SimulationResult:
    """The conventional start to compare with: the torque limit ramped linearly over T [s]."""
    p = problem.params
    law = LinearRamp(T, p.r * p.S_initial, p.motor_drum_torque(0.0))
    return SimulationResult(problem, law, simulate(p, law, ocp.verify_settings(problem.start, T)))


def st_export(problem, played: SimulationResult) -> str:
    """``profile_table.st`` of the rounded 11-point table ``played``: the command it plays (ValueError where it
    does not fit CHARCURVE's INT points)."""
    law, tr = played.law, played.trajectory
    return structured_text(problem, "SOFTSTART", law.times, law.torques,
                           np.interp(law.times, tr.t, tr["drum_speed_rad_s"]), law.rate_after)


def _played_st(problem, rounded: TorqueProfile, T: float) -> SimulationResult:
    from .compare import run_law
    played = SimulationResult(problem, rounded, run_law(problem, rounded, T))
    st_export(problem, played)  # it must fit the file, or it is a side part that failed
    return played


class SideFailed(str):
    """A side part of ``run`` that failed (a law row, a table, an export): its one-line error, kept in the
    results in place of the part."""


def side(what: str, make):
    """``make()``, or a ``SideFailed`` naming ``what`` if it fails: only the baseline and the optimal start are
    essential to ``run``."""
    try:
        return make()
    except (Failure, IntegrationFailed, ValueError) as e:
        return SideFailed(f"{what}: {e}")


@dataclass(frozen=True)
class RunResult:
    """Everything ``softstart run`` reports: baseline, optimal start, its table, the valve ramp, every law.

    Every part but the baseline and the optimal start may be a ``SideFailed`` (its error) instead."""

    problem: object
    baseline: SimulationResult
    optimal: VerifiedStart
    table: VerifiedStart | SideFailed
    ramp: SimulationResult | SideFailed
    laws: object  # a studies.compare.Comparison
    tables: dict  # points -> VerifiedStart (or SideFailed): the 11- and 32-point tables for PLC blocks
    st_table: SimulationResult | SideFailed  # the 11-point table rounded as profile_table.st holds it, played back
    amplifier: dict | SideFailed  # the amplifier card's best level and ramp

    def warnings(self) -> list[str]:
        """One line per side part that failed (the results hold its error in its place)."""
        parts = [self.table, self.ramp, *self.tables.values(), self.st_table, self.amplifier]
        return [str(p) for p in parts if isinstance(p, SideFailed)] + self.laws.warnings()

    def exports(self) -> dict:
        """The ``"exports"`` block: each controller file and the verified overloads it plays back to."""
        out = {f"profile_table_{k}": ({"file": None, "error": v} if isinstance(v, SideFailed) else
                                      dict(v.breakpoint_block(), file=f"profile_table_{k}.csv"))
               for k, v in self.tables.items()}
        if isinstance(self.st_table, SideFailed):
            out["profile_table_st"] = {"file": None, "error": self.st_table}
        else:
            law = self.st_table.law
            out["profile_table_st"] = {"file": "profile_table.st", "points": int(law.times.size),
                                       "t_ms": [int(round(1e3 * t)) for t in law.times],
                                       "drum_torque_Nm": [int(round(M)) for M in law.torques],
                                       "command_rate_after_end_Nm_s": law.rate_after,
                                       "overload": {n: self.st_table.trajectory.overload(n) for n in LOADS}}
        out["amplifier"] = {"error": self.amplifier} if isinstance(self.amplifier, SideFailed) else self.amplifier
        return out

    def summary(self) -> dict:
        laws = self.laws.summary()
        return {"softstart_version": __version__, "problem": problem_block(self.problem),
                "modes": laws.pop("modes"), "baseline": self.baseline.summary(),
                "optimal": self.optimal.summary(),
                "breakpoints": ({"error": self.table} if isinstance(self.table, SideFailed)
                                else self.table.breakpoint_block()),
                "ramp": {"error": self.ramp} if isinstance(self.ramp, SideFailed) else self.ramp.summary(),
                "comparison": laws, "exports": self.exports()}

    def _overlays(self) -> dict:
        o, T = self.optimal, self.optimal.T
        lb = o.lower_bound()
        gap = {n: 100.0 * (o.trajectory.overload(n) / lb[n] - 1.0) for n in LOADS}
        starts = {"abrupt start": self.baseline.trajectory}
        if not isinstance(self.ramp, SideFailed):
            starts[f"valve ramp over {T:.3g} s"] = self.ramp.trajectory
        starts["optimal"] = o.trajectory
        if not isinstance(self.table, SideFailed):
            starts[f"{len(self.table.solution.knots)}-point table"] = self.table.trajectory
        return overlay_figures(starts, T, lb, gap, window=o.trajectory.t[-1])

    def plot(self, ax=None) -> list:
        """Before/after overlays of torque, rope tension, boom force and log speed, as Figures."""
        return list(self._overlays().values())

    def timings(self) -> dict:
        out = {"optimal": self.optimal.timings()}
        if not isinstance(self.table, SideFailed):
            out["breakpoints"] = self.table.timings()
        return out

    def write(self, folder) -> Path:
        """Atomically: every file of ``softstart run``; a side part that failed has its error in the summary
        and no file."""
        summary = self.summary()  # every CasADi evaluation first: it would catch a Ctrl-C while writing
        st_text = None if isinstance(self.st_table, SideFailed) else st_export(self.problem, self.st_table)
        with atomic_dir(Path(folder), keep=KEEP) as tmp:
            summary["baseline"] = self.baseline.write_files(tmp)
            k = summary["breakpoints"]
            (tmp / "profile.csv").write_text(self.optimal.profile_csv(), encoding="utf-8")
            if "error" not in k:
                (tmp / "profile_breakpoints.csv").write_text(
                    breakpoints_csv(self.problem.params, k["t_s"], k["drum_torque_Nm"]), encoding="utf-8")
            (tmp / "optimal_timeseries.csv").write_text(timeseries_csv(self.optimal.trajectory), encoding="utf-8")
            summary["optimal"]["figures"] = save(self._overlays(), tmp)
            summary["comparison"]["figures"] = save(self.laws.figures(), tmp)
            for n in self.tables:
                b = summary["exports"][f"profile_table_{n}"]
                if b["file"]:
                    (tmp / b["file"]).write_text(
                        breakpoints_csv(self.problem.params, b["t_s"], b["drum_torque_Nm"]), encoding="utf-8")
            if st_text is not None:
                (tmp / "profile_table.st").write_text(st_text, encoding="utf-8")
            (tmp / "comparison.csv").write_text(self.laws.csv(), encoding="utf-8")
            failed = self.warnings()
            (tmp / "comparison.md").write_text(comparison(summary) + "\n" + self.laws.markdown().replace(
                "# Start-up laws side by side", "## Start-up laws side by side")
                + ("\n## Parts that failed\n\n" + "".join(f"- {w}\n" for w in failed) if failed else ""),
                encoding="utf-8")
            write_json(tmp / "summary.json", summary)
        return Path(folder)


def run(problem) -> RunResult:
    """Baseline, verified optimal start, its breakpoint table and the valve ramp of the same T; with the
    model options of issue 10, ``studies.slack.run_slack`` (a ``SlackRunResult``)."""
    if problem.params.hybrid:
        from .slack import run_slack
        return run_slack(problem)
    base = simulate_law(problem, "abrupt")
    from .compare import compare, run_law
    opt = optimise(problem)
    table = side(f"the {problem.start.breakpoints}-point breakpoint table", lambda: breakpoint_table(problem, opt))
    tables = {k: side(f"export profile_table_{k}.csv", lambda k=k: breakpoint_table(problem, opt, k))
              for k in TABLE_POINTS}
    t11 = tables[TABLE_POINTS[0]]
    if isinstance(t11, SideFailed):
        st_table = SideFailed(f"export profile_table.st: it rounds the {TABLE_POINTS[0]}-point table, which failed")
    else:
        knots = list(t11.solution.knots)
        rounded = TorqueProfile(np.rint(1e3 * t11.solution.t[knots]) / 1e3, np.rint(t11.solution.torque[knots]),
                                rate_after_Nm_s=problem.start.torque_rate_max)
        st_table = side("export profile_table.st", lambda: _played_st(problem, rounded, opt.T))
    return RunResult(problem, base, opt, table, side("the valve ramp", lambda: valve_ramp(problem, opt.T)),
                     compare(problem, opt.T, optimal=opt), tables, st_table,
                     side("the amplifier settings", lambda: amplifier_settings(problem, opt.T, run_law)))
