"""``run`` for the model options of issue 10: the abrupt start with exact switching, the optimal multi-phase
start (take-up, tensioning, acceleration; ``ocp/phases.py``) verified by the same switching simulation, and
a comparison of the paper's tight start, the unilateral rope, the problem's own abrupt start and its optimum.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .. import __version__, ocp
from ..atomic import atomic_dir
from ..drives import TorqueProfile, make_law
from ..exports import TABLE_POINTS, structured_text
from ..errors import Infeasible, NumericalFailure
from ..modes import modes
from ..ocp.phases import PhasedTranscription, lower_bound_acceleration, phases_of
from ..plots import overlay_figures, save
from ..reports import breakpoints_csv, csv_text, problem_block, profile_csv, timeseries_csv, to_json
from ..simulation import LOADS, IntegrationFailed, simulate
from .robust import SHORT
from .run import KEEP, SimulationResult, simulate_law

GUESS_ENDS = {3: (0.1, 0.35), 2: (0.3,), 1: ()}  # phase ends of the initial guess, shares of T


@dataclass(frozen=True)
class PhasedResult:
    """The verified optimal multi-phase start."""

    problem: object
    solution: object       # ocp.phases.PhasedStart
    trajectory: object     # its HybridTrajectory
    refinements: tuple
    within_tolerance: bool

    @property
    def T(self) -> float:
        return self.solution.T

    def summary(self) -> dict:
        sol, tr = self.solution, self.trajectory
        block = tr.summary()
        planned = sol.planned_overload()
        lb = lower_bound_acceleration(sol.p, sol.durations[-1])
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
            "verification": {
                "max_excess_percent": max(100.0 * (block["overload"][n] / planned[n] - 1.0) for n in LOADS),
                "within_tolerance": self.within_tolerance, "tolerance_percent": 100.0 * ocp.VERIFY_TOL,
                "refinements": list(self.refinements)},
            "solver": {"status": sol.status, "iterations": sol.iterations},
            "settings": {"N_per_phase": list(sol.counts), "M": sol.M, "torque_min_Nm": sol.settings.torque_min,
                         "torque_rate_max_Nm_s": sol.settings.torque_rate_max, "weights": sol.settings.weights,
                         "caps": sol.settings.caps},
        })
        return block


def optimise_phased(problem, T: float | None = None) -> PhasedResult:
    """The verified optimal start through the phases the initial state needs, at T [s] (else start.T_s)."""
    st = problem.start if T is None else replace(problem.start, T=T)
    p, T = problem.params, st.T
    phases = phases_of(p)
    guess_tr = simulate(p, make_law(problem, "abrupt", T), ocp.verify_settings(st, T))
    notes, sol = [], None
    for _ in range(ocp.MAX_REFINEMENTS + 1):
        tx = PhasedTranscription(p, st, T, phases)
        x0 = tx.guess(guess_tr, [e * T for e in GUESS_ENDS[len(phases)]] if sol is None else list(sol.phase_ends[:-1]))
        try:
            sol = tx.solve(x0)
        except ocp.StartInfeasible:
            raise Infeasible(f"{problem.source}: start.T_s: infeasible: no torque profile within the motor envelope"
                             f"{' and caps' if st.caps else ''} takes up the slack, breaks the log away and reaches "
                             f"the steady state in T_s = {T:g} s; try a longer start or a higher "
                             "start.torque_rate_max_Nm_s") from None
        except ocp.SolverFailed as e:
            raise NumericalFailure(f"{problem.source}: start: Ipopt failed ({e.status}) on the multi-phase start; try "
                                   "more intervals (start.N) or a longer start (start.T_s)") from None
        try:
            tr = simulate(p, sol.profile(), ocp.verify_settings(st, T))
        except IntegrationFailed as e:
            raise NumericalFailure(f"{problem.source}: the optimal start's verification failed: {e}") from None
        planned = sol.planned_overload()
        worst = max((tr.overload(n) / planned[n] - 1.0, n) for n in LOADS if st.weights.get(n, 0) > 0 or n in st.caps)
        if worst[0] <= ocp.VERIFY_TOL:
            return PhasedResult(problem, sol, tr, tuple(notes), True)
        notes.append(f"verified {worst[1]} peak {100 * worst[0]:.2f}% above the optimiser's with M = {st.M}; "
                     f"refined to M = {2 * st.M}")
        st = replace(st, M=2 * st.M)
    return PhasedResult(problem, sol, tr, tuple(notes), False)


def tables_of(problem, opt: PhasedResult) -> dict:
    """{points: (times [s], torques [N*m], played-back HybridTrajectory)}: the optimal profile's breakpoint tables
    for PLC blocks, the nodes where its torque bends most (``ocp.select_knots``), not re-optimised; and the
    11-point table rounded to ms and N*m as ``profile_table.st`` holds it (key ``"st"``)."""
    sol = opt.solution
    st = ocp.verify_settings(sol.settings, sol.T)

    def played(t, M):
        try:
            return simulate(problem.params, TorqueProfile(t, M, rate_after_Nm_s=sol.settings.torque_rate_max), st)
        except IntegrationFailed as e:  # a table that drives the drum backwards is not exported
            return str(e)
    out = {}
    for k in TABLE_POINTS:
        knots = list(ocp.select_knots(sol.torque, k, forced=np.cumsum(sol.counts)[:-1]))  # the phase ends too
        t, M = sol.t[knots], sol.torque[knots]
        out[k] = (t, M, played(t, M))
    t, M, tr = out[TABLE_POINTS[0]]
    t_r, M_r = np.rint(1e3 * t) / 1e3, np.rint(M)
    out["st"] = (t_r, M_r, f"the {TABLE_POINTS[0]}-point table it rounds: {tr}" if isinstance(tr, str)
                 else played(t_r, M_r))
    return out


@dataclass(frozen=True)
class SlackRunResult:
    """What ``softstart run`` reports for a problem with the model options of issue 10."""

    problem: object
    baseline: SimulationResult
    optimal: PhasedResult
    rows: tuple             # (label, SimulationResult or PhasedResult) of the comparison
    tables: dict            # ``tables_of``

    def exports(self) -> dict:
        """The ``"exports"`` block: each controller file and the overloads it plays back to (switching model)."""
        out = {}
        for k, (t, M, tr) in self.tables.items():
            name = "profile_table_st" if k == "st" else f"profile_table_{k}"
            block = {"file": "profile_table.st" if k == "st" else f"{name}.csv", "points": int(len(t)),
                     "t_s": [float(v) for v in t], "drum_torque_Nm": [float(v) for v in M],
                     "chosen": "the phase ends and the nodes of the optimal profile where its torque bends most, "
                               "not re-optimised"}
            if isinstance(tr, str):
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
        return {"softstart_version": __version__, "problem": problem_block(self.problem),
                "modes": modes(self.problem.params), "baseline": self.baseline.summary(),
                "optimal": self.optimal.summary(),
                "comparison": {label: {n: r.trajectory.overload(n) for n in LOADS} for label, r in self.rows},
                "exports": self.exports()}

    def timings(self) -> dict:
        return {"optimal": {"solve_s": self.optimal.solution.solve_seconds}}

    def write(self, folder) -> Path:
        summary = self.summary()  # CasADi first: it would catch a Ctrl-C while writing
        o = self.optimal
        with atomic_dir(Path(folder), keep=KEEP) as tmp:
            summary["baseline"] = self.baseline.write_files(tmp)
            (tmp / "profile.csv").write_text(profile_csv(o.trajectory, o.T, o.solution.settings.export_period),
                                             encoding="utf-8")
            (tmp / "optimal_timeseries.csv").write_text(timeseries_csv(o.trajectory), encoding="utf-8")
            (tmp / "comparison.csv").write_text(csv_text(self.table()), encoding="utf-8")
            for k in TABLE_POINTS:
                t, M, tr = self.tables[k]
                if not isinstance(tr, str):
                    (tmp / f"profile_table_{k}.csv").write_text(breakpoints_csv(self.problem.params, t, M),
                                                                encoding="utf-8")
            t, M, tr = self.tables["st"]
            if not isinstance(tr, str):
                (tmp / "profile_table.st").write_text(structured_text(
                    self.problem, "SOFTSTART", t, M, np.interp(t, tr.t, tr["drum_speed_rad_s"]),
                    self.optimal.solution.settings.torque_rate_max), encoding="utf-8")
            (tmp / "comparison.md").write_text(self.markdown(), encoding="utf-8")
            lb = {"rope_tension_N": summary["optimal"]["lower_bound_acceleration"]["rope_tension_N"]}
            gap = {"rope_tension_N": summary["optimal"]["gap_percent"]["rope_tension_N"]}
            summary["optimal"]["figures"] = save(overlay_figures(
                {label: r.trajectory for label, r in self.rows}, o.T, lb, gap, window=o.trajectory.t[-1]), tmp)
            (tmp / "summary.json").write_text(to_json(summary), encoding="utf-8")
        return Path(folder)


def run_slack(problem) -> SlackRunResult:
    """Baseline with exact switching, the optimal multi-phase start, and the four-way comparison."""
    base = simulate_law(problem, "abrupt")
    opt = optimise_phased(problem)
    tight = problem.with_overrides({"rope.model": "linear", "initial.slack_m": 0.0, "log.f_static": None})
    unilateral = problem.with_overrides({"rope.model": "unilateral", "initial.slack_m": 0.0, "log.f_static": None})
    rows = [("paper's tight abrupt start", simulate_law(tight, "abrupt")),
            ("tight abrupt start, unilateral rope", simulate_law(unilateral, "abrupt"))]
    if problem.params.slack > 0 or problem.params.f_static is not None:
        rows.append(("this problem's abrupt start", base))
    rows.append((f"optimal start of {opt.T:.4g} s", opt))
    return SlackRunResult(problem, base, opt, tuple(rows), tables_of(problem, opt))
