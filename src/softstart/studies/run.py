"""The run study: the abrupt baseline, the verified optimal start, its breakpoint tables and controller exports,
the valve ramp and every law of the registry side by side.

On the paper's model: the single-phase start, its re-optimised breakpoint table, the amplifier card's best
setting and the comparison of laws (``RunResult``). With the model options (a slack or unilateral rope, static
friction): the abrupt start with exact switching, the optimal multi-phase start (take-up, tensioning,
acceleration), its tables, and a comparison of the paper's tight start, the unilateral rope, the problem's own
abrupt start and its optimum (``SlackRunResult``).
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..comparison import amplifier_settings, caps_of, compare, searches
from ..console import progress, quiet_numerics
from ..drives import TorqueProfile
from ..errors import Failure
from ..exports import TABLE_POINTS, structured_text
from ..model import LOADS
from ..ocp import cache as compile_cache
from ..ocp import compiled
from ..parallel import Jobs
from ..plots import data_limits, overlay_figures, playback_figure, preload, save
from ..reports import SHORT, breakpoints_csv, comparison, csv_text, timeseries_csv
from ..results import KEEP, Results, header
from ..settings import phi_2
from ..simulation import IntegrationFailed
from ..starts import (
    SimulationResult,
    VerifiedPhasedStart,
    VerifiedStart,
    breakpoint_table,
    optimise,
    play,
    simulate_law,
    valve_ramp,
)


def st_export(problem, played: SimulationResult) -> str:
    """``profile_table.st`` of the rounded 11-point table ``played``: the command it plays (ValueError where it
    does not fit CHARCURVE's INT points)."""
    law, tr = played.law, played.trajectory
    return structured_text(problem, "SOFTSTART", law.times, law.torques,
                           np.interp(law.times, tr.t, tr["drum_speed_rad_s"]), law.rate_after)


def _played_st(problem, rounded: TorqueProfile, T: float) -> SimulationResult:
    played = SimulationResult(problem, rounded, play(problem, rounded, T))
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
class RunResult(Results):
    """Everything ``softstart run`` reports: baseline, optimal start, its table, the valve ramp, every law.

    Every part but the baseline and the optimal start may be a ``SideFailed`` (its error) instead."""

    problem: object
    baseline: SimulationResult
    optimal: VerifiedStart
    table: VerifiedStart | SideFailed
    ramp: SimulationResult | SideFailed
    laws: object  # a comparison.Comparison
    tables: dict  # points -> VerifiedStart (or SideFailed): the 11- and 32-point tables for PLC blocks
    st_table: SimulationResult | SideFailed  # the 11-point table rounded as profile_table.st holds it, played back
    amplifier: dict | SideFailed  # the amplifier card's best level and ramp
    keep = KEEP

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
        laws.pop("modes")
        return {**header(self.problem), "baseline": self.baseline.summary(),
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
        return overlay_figures(starts, T, lb, gap, window=o.trajectory.t[-1],
                               phi=phi_2(self.problem.params.steady["log_speed_m_s"]), caps=self.problem.start.caps,
                               ylim=self._limits())

    def _limits(self) -> dict:
        """y-limits shared by the before/after figures and the laws' figures: they compare starts."""
        starts = [self.baseline.trajectory, self.optimal.trajectory]
        starts += [r.trajectory for r in (self.ramp, self.table) if not isinstance(r, SideFailed)]
        laws = [law.trajectory for law in self.laws.laws if law.trajectory is not None]
        return data_limits([starts, laws], t_max=self.optimal.trajectory.t[-1])

    def plot(self, ax=None) -> list:
        """Before/after overlays of torque, rope tension, boom force and log speed, as Figures."""
        return list(self._overlays().values())

    def timings(self) -> dict:
        out = {"optimal": self.optimal.timings()}
        if not isinstance(self.table, SideFailed):
            out["breakpoints"] = self.table.timings()
        return out

    def file_summary(self) -> dict:
        return self.summary()

    def write_files(self, tmp: Path, summary: dict) -> None:
        """Every file of ``softstart run``; a side part that failed has its error in the summary and no file."""
        st_text = None if isinstance(self.st_table, SideFailed) else st_export(self.problem, self.st_table)
        summary["baseline"] = self.baseline.write_files(tmp)
        k = summary["breakpoints"]
        (tmp / "profile.csv").write_text(self.optimal.profile_csv(), encoding="utf-8")
        if "error" not in k:
            (tmp / "profile_breakpoints.csv").write_text(
                breakpoints_csv(self.problem.params, k["t_s"], k["drum_torque_Nm"]), encoding="utf-8")
        (tmp / "optimal_timeseries.csv").write_text(timeseries_csv(self.optimal.trajectory), encoding="utf-8")
        summary["optimal"]["figures"] = save(self._overlays(), tmp)
        summary["comparison"]["figures"] = save(self.laws.figures(self._limits(), self.optimal.trajectory.t[-1]),
                                                tmp)
        for n in self.tables:
            b = summary["exports"][f"profile_table_{n}"]
            if b["file"]:
                (tmp / b["file"]).write_text(
                    breakpoints_csv(self.problem.params, b["t_s"], b["drum_torque_Nm"]), encoding="utf-8")
        if st_text is not None:
            (tmp / "profile_table.st").write_text(st_text, encoding="utf-8")
            summary["exports"]["profile_table_st"]["figures"] = save(playback_figure(
                self.st_table, self.optimal, phi_2(self.problem.params.steady["log_speed_m_s"]),
                "profile_table.st"), tmp)
        (tmp / "comparison.csv").write_text(self.laws.csv(), encoding="utf-8")
        failed = self.warnings()
        (tmp / "comparison.md").write_text(comparison(summary) + "\n" + self.laws.markdown().replace(
            "# Start-up laws side by side", "## Start-up laws side by side")
            + ("\n## Parts that failed\n\n" + "".join(f"- {w}\n" for w in failed) if failed else ""),
            encoding="utf-8")


def _reusable(table):
    """The run's table as the comparison's ``breakpoints`` law: the row is the table ``profile_breakpoints.csv``
    holds, the table of the run's optimal start (min-max, or the shortest start under the file's caps, where
    only that start exists)."""
    return None if isinstance(table, SideFailed) else table


def _is_shortest_under_caps(problem) -> bool:
    """Whether the run's optimal start is the comparison's shortest start under the caps (the file asks for the
    shortest start under caps on rope and boom alone): then its breakpoint table is the shortest table's first
    guess too, and the search solves neither again."""
    return problem.start.objective == "shortest" and problem.start.caps == caps_of(problem)


def _table_task(problem, start, points: int):
    """The ``points``-point table of ``start``, for a worker: without its trajectory, which does not pickle
    (``_replayed`` simulates it again)."""
    return replace(breakpoint_table(problem, start, points), trajectory=None)


def _replayed(table):
    """A table of ``_table_task`` with its verified trajectory: the same re-simulation, so the same numbers."""
    return replace(table, trajectory=table.solution.verify())


def run(problem) -> RunResult:
    """Baseline, verified optimal start, its breakpoint table and the valve ramp of the same T; with the
    model options, ``run_slack`` (a ``SlackRunResult``)."""
    if problem.params.hybrid:
        return run_slack(problem)
    base = simulate_law(problem, "abrupt")
    reuse = _is_shortest_under_caps(problem)
    with Jobs() as jobs:  # the searches and the export tables in worker processes, the optimum and its table here
        if not reuse:  # started first: they need nothing of the optimum
            searching = searches(problem, jobs)
        opt = optimise(problem)
        light = replace(opt, trajectory=None)  # for the workers: a trajectory's CasADi functions do not pickle
        exporting = {k: jobs.submit(_table_task, problem, light, k) for k in TABLE_POINTS}
        amplifier = jobs.submit(amplifier_settings, problem, opt.T)
        table = side(f"the {problem.start.breakpoints}-point breakpoint table", lambda: breakpoint_table(problem, opt))
        if reuse:  # the run's start is the shortest start, its table the shortest table's first guess
            searching = searches(problem, jobs, light,
                                 None if isinstance(table, SideFailed) else replace(table, trajectory=None))
        preload()  # matplotlib, while the workers compute: the figures come next
        tables = {k: side(f"export profile_table_{k}.csv", lambda k=k: _replayed(exporting[k].get()))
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
                         compare(problem, opt.T, optimal=opt, table=_reusable(table), searching=searching),
                         tables, st_table, side("the amplifier settings", amplifier.get))


def tables_of(problem, opt: VerifiedPhasedStart) -> dict:
    """{points: (times [s], torques [N*m], played-back HybridTrajectory)}: the optimal profile's breakpoint tables
    for PLC blocks, the nodes where its torque bends most (``ocp.select_knots``), not re-optimised; and the
    11-point table rounded to ms and N*m as ``profile_table.st`` holds it (key ``"st"``)."""
    sol = opt.solution

    def played(t, M):
        law = TorqueProfile(t, M, rate_after_Nm_s=sol.settings.torque_rate_max)
        return side(f"export of the {len(t)}-point table", lambda: play(problem, law, sol.T))
    out = {}
    for k in TABLE_POINTS:
        t, M = opt.table(k)
        out[k] = (t, M, played(t, M))
    t, M, tr = out[TABLE_POINTS[0]]
    t_r, M_r = np.rint(1e3 * t) / 1e3, np.rint(M)
    out["st"] = (t_r, M_r, SideFailed(f"the {TABLE_POINTS[0]}-point table it rounds: {tr}")
                 if isinstance(tr, SideFailed) else played(t_r, M_r))
    return out


@dataclass(frozen=True)
class SlackRunResult(Results):
    """What ``softstart run`` reports for a problem with the model options of issue 10."""

    problem: object
    baseline: SimulationResult
    optimal: VerifiedPhasedStart
    rows: tuple             # (label, SimulationResult or VerifiedPhasedStart) of the comparison
    tables: dict            # ``tables_of``
    keep = KEEP

    def exports(self) -> dict:
        """The ``"exports"`` block: each controller file and the overloads it plays back to (switching model)."""
        out = {}
        for k, (t, M, tr) in self.tables.items():
            name = "profile_table_st" if k == "st" else f"profile_table_{k}"
            block = {"file": "profile_table.st" if k == "st" else f"{name}.csv", "points": int(len(t)),
                     "t_s": [float(v) for v in t], "drum_torque_Nm": [float(v) for v in M],
                     "chosen": "the phase ends and the nodes of the optimal profile where its torque bends most, "
                               "not re-optimised"}
            if isinstance(tr, SideFailed):
                block.update(file=None, playback_failed=tr)
            else:
                block["overload"] = {n: tr.overload(n) for n in LOADS}
            out[name] = block
        return out

    def table(self) -> dict:
        cols = {"start": [label for label, _ in self.rows]}
        for n in LOADS:
            cols[f"{SHORT[n]}_overload"] = [r.trajectory.overload(n) for _, r in self.rows]
        blocks = [r.trajectory.summary() for _, r in self.rows]
        sw = [b.get("switching") for b in blocks]
        cols["min_rope_tension_N"] = [b["min_rope_tension_N"] for b in blocks]
        cols["first_taut_s"] = [s["first_taut_s"] if s else 0.0 for s in sw]
        cols["breakaway_s"] = [s["breakaway_s"] if s else np.nan for s in sw]
        return cols

    def markdown(self) -> str:
        tab = self.table()
        o = self.optimal.summary()
        lines = ["# Tight, unilateral and slack starts", "",
                 f"Abrupt starts (the motor characteristic from t = 0) and the optimal start of T = {o['start_time_s']:.4g} s; "
                 "overload = verified peak over the exact steady value. The paper's linear rope also pushes "
                 "(negative tension); the unilateral rope never does.", "",
                 "| start | rope | boom | torque | min tension [N] | rope taut at [s] | breakaway at [s] |",
                 "|---|---|---|---|---|---|---|"]
        for i, label in enumerate(tab["start"]):
            ba = tab["breakaway_s"][i]
            lines.append(f"| {label} | {tab['rope_overload'][i]:.4f} | {tab['boom_overload'][i]:.4f} | "
                         f"{tab['torque_overload'][i]:.4f} | {tab['min_rope_tension_N'][i]:.4g} | "
                         f"{tab['first_taut_s'][i]:.4g} | {'-' if ba != ba else f'{ba:.4g}'} |")
        lb = o["lower_bound_acceleration"]
        ph = ", ".join(f"{q['phase']} {q['duration_s']:.4g} s" for q in o["phases"])
        lines += ["", f"Optimal start phases: {ph}. Lower bound of the rope over the acceleration phase: "
                  f"{lb['rope_tension_N']:.4f} (mean over the phase {lb['mean_over_phase']:.4f}, tension at "
                  f"breakaway {lb['at_breakaway']:.4f}); the verified optimum is {o['gap_percent']['rope_tension_N']:+.2f}% "
                  "above it."]
        return "\n".join(lines) + "\n"

    def summary(self) -> dict:
        return {**header(self.problem), "baseline": self.baseline.summary(),
                "optimal": self.optimal.summary(),
                "comparison": {label: {n: r.trajectory.overload(n) for n in LOADS} for label, r in self.rows},
                "exports": self.exports()}

    def timings(self) -> dict:
        return {"optimal": {"solve_s": self.optimal.solution.solve_seconds}}

    def file_summary(self) -> dict:
        return self.summary()

    def write_files(self, tmp: Path, summary: dict) -> None:
        o = self.optimal
        summary["baseline"] = self.baseline.write_files(tmp)
        (tmp / "profile.csv").write_text(o.profile_csv(),
                                         encoding="utf-8")
        (tmp / "optimal_timeseries.csv").write_text(timeseries_csv(o.trajectory), encoding="utf-8")
        (tmp / "comparison.csv").write_text(csv_text(self.table()), encoding="utf-8")
        for k in TABLE_POINTS:
            t, M, tr = self.tables[k]
            if not isinstance(tr, SideFailed):
                (tmp / f"profile_table_{k}.csv").write_text(breakpoints_csv(self.problem.params, t, M),
                                                            encoding="utf-8")
        t, M, tr = self.tables["st"]
        if not isinstance(tr, SideFailed):
            (tmp / "profile_table.st").write_text(structured_text(
                self.problem, "SOFTSTART", t, M, np.interp(t, tr.t, tr["drum_speed_rad_s"]),
                self.optimal.solution.settings.torque_rate_max), encoding="utf-8")
        (tmp / "comparison.md").write_text(self.markdown(), encoding="utf-8")
        lb = {"rope_tension_N": summary["optimal"]["lower_bound_acceleration"]["rope_tension_N"]}
        gap = {"rope_tension_N": summary["optimal"]["gap_percent"]["rope_tension_N"]}
        summary["optimal"]["figures"] = save(overlay_figures(
            {label: r.trajectory for label, r in self.rows}, o.T, lb, gap, window=o.trajectory.t[-1],
            phi=phi_2(self.problem.params.steady["log_speed_m_s"]), caps=self.problem.start.caps), tmp)


def run_slack(problem) -> SlackRunResult:
    """Baseline with exact switching, the optimal multi-phase start, and the four-way comparison."""
    base = simulate_law(problem, "abrupt")
    opt = optimise(problem)
    tight = problem.with_overrides({"rope.model": "linear", "initial.slack_m": 0.0, "log.f_static": None})
    unilateral = problem.with_overrides({"rope.model": "unilateral", "initial.slack_m": 0.0, "log.f_static": None})
    rows = [("paper's tight abrupt start", simulate_law(tight, "abrupt")),
            ("tight abrupt start, unilateral rope", simulate_law(unilateral, "abrupt"))]
    if problem.params.slack > 0 or problem.params.f_static is not None:
        rows.append(("this problem's abrupt start", base))
    rows.append((f"optimal start of {opt.T:.4g} s", opt))
    return SlackRunResult(problem, base, opt, tuple(rows), tables_of(problem, opt))


def warm_cache(problem=None) -> dict:
    """``softstart compile``: run ``problem`` (if given; its results discarded) so that its blocks are queued,
    then compile the cache's whole queue in the foreground, with a progress bar on a terminal.
    ``{"built", "failed", "seconds", "cache", "cache_MB"}``."""
    if problem is not None:
        with tempfile.TemporaryDirectory() as tmp, quiet_numerics():
            (run_slack if problem.params.hybrid else run)(problem).write(Path(tmp) / "r")
    jobs = compiled.queued()
    bar = progress(None, desc="compile", unit="block", total=len(jobs))
    try:
        s = compiled.build_queue(lambda done, total: bar.update(1))
    finally:
        bar.close()
    cache = compiled.cache_dir()
    return dict(s, cache=str(cache), cache_MB=compile_cache.size_bytes(cache) / 1e6)
