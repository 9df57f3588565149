"""The robust study: one profile for every scenario, against the nominal optimal profile played off nominal.

Both profiles are played as an increment over each scenario's holding torque
r*S_k0 (``TorqueProfile(increment=True)``) and verified by CVODES over
[0, T + settle window] for every scenario. The report gives the worst case
of each and the robust profile's penalty on the nominal problem.

The profile is then checked between its scenarios: on a grid of ``GRID``
values per varied key over the scenarios' box, played by ``simulation.Batch``
on the paper's model and by the hybrid simulator, one point at a time, on the
model options. While the worst weighted overload on the grid exceeds the
scenarios' by more than ``GRID_TOL``, the worst grid points (up to
``GRID_ADD``) join the scenarios (weight 1) and the robust start is solved
again, at most ``GRID_ROUNDS`` times. On the model options the next round's
scenario generation starts from the last robust start, its scenarios and the
worst grid point (``starts.robust_start``'s ``earlier``), and adds the other
grid points as they exceed its objective.
``robust.md`` reports the grid beside the scenarios.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .. import ocp
from ..errors import NumericalFailure
from ..model import LOADS
from ..plots import mark_limits, new_figure, outside_legend, save
from ..reports import SHORT, csv_text, profile_csv
from ..results import Results, header
from ..settings import phi_2
from ..scenarios import Scenario, box_grid
from ..simulation import Batch, Trajectory
from ..drives import LAWS
from ..starts import (VERIFY_TOL, VerifiedStart, batch_settings, make_law, play_each, play_scenarios,
                      robust_start)

#: the check between the scenarios: values per varied key (a 7 x 7 grid over two keys); the excess of a grid
#: point's weighted overload over the scenarios' worst that makes it a scenario; the most points added a round
#: (the worst first), and the most rounds
#: (GRID_ADD 8 on paper_robust.yaml: one added round, 11.3 s; 4: two rounds, 16.1 s; the same grid worst)
GRID_TOL, GRID_ADD, GRID_ROUNDS = 0.005, 8, 4

PROFILES = ("robust", "optimal")


def meets_characteristic(tr: Trajectory, T: float) -> float | None:
    """When [s] the command of a profile, rising on after T, first meets the characteristic on trajectory ``tr``
    (the characteristic takes over there); None if not within the window."""
    t = tr.t[tr.t >= T]
    gap = tr.sim.drive.command(tr.p, t) - tr.p.motor_drum_torque(np.interp(t, tr.t, tr["drum_speed_rad_s"]))
    hit = np.flatnonzero(gap >= 0)
    return float(t[hit[0]]) if hit.size else None


def _generation(sol) -> dict:
    """The scenario generation's solves (the model options' robust start), else nothing."""
    record = getattr(sol, "record", None)
    if record is None:
        return {}
    return {"scenario_generation": [{"scenarios_in_nlp": list(chosen), "iterations": n,
                                     "planned_worst_weighted_overload": z} for chosen, n, z, _, _ in record]}


@dataclass(frozen=True)
class RobustResult(Results):
    """The robust start of a problem's scenarios, beside its nominal optimal start."""

    problem: object
    solution: ocp.RobustStart
    trajectories: tuple     # the robust profile on each scenario (verified)
    nominal: VerifiedStart  # the nominal optimal start
    nominal_played: tuple   # the nominal optimal profile on each scenario (verified)
    refinements: tuple
    within_tolerance: bool
    grid: dict = field(default_factory=dict)  # the check between the scenarios (``grid_check``); {} if none
    feedback: tuple = ()  # (law name, its closed loop on each scenario): the feedback laws of a controller: section

    @property
    def T(self) -> float:
        return self.solution.T

    @property
    def profiles(self) -> tuple:
        """The starts compared: the robust profile, the nominal optimal one, then the feedback laws."""
        return PROFILES + tuple(name for name, _ in self.feedback)

    def overloads(self) -> dict:
        """{start: {load: [overload of each scenario]}}, verified."""
        return {name: {n: [tr.overload(n) for tr in trs] for n in LOADS}
                for name, trs in (("robust", self.trajectories), ("optimal", self.nominal_played), *self.feedback)}

    def table(self) -> dict:
        """``robust.csv`` columns: the scenario's key values, its weight, then each profile's overloads."""
        scs = self.problem.scenarios
        cols = {"scenario": [str(i) for i in range(len(scs))]}
        for j, (key, _) in enumerate(scs[0].values):
            cols[key.replace(".", "_")] = [sc.values[j][1] for sc in scs]
        cols["weight"] = [sc.weight for sc in scs]
        for name, loads in self.overloads().items():
            for n in LOADS:
                cols[f"{name}_{SHORT[n]}_overload"] = loads[n]
        return cols

    def summary(self) -> dict:
        """The ``"robust"`` block: worst cases, nominal penalty, per-scenario overloads, solver record."""
        sol, over = self.solution, self.overloads()
        w = [sc.weight for sc in self.problem.scenarios]
        worst = {name: {n: max(v) for n, v in loads.items()} for name, loads in over.items()}
        worst_weighted = {name: max(wk * max(loads[n][k] for n in sol.structure.weighted)
                                    for k, wk in enumerate(w)) for name, loads in over.items()}
        nominal = {name: {n: v[0] for n, v in loads.items()} for name, loads in over.items()}
        planned = [s.planned_overload() for s in sol.starts]
        return {
            "start_time_s": self.T,
            "drive": self.solution.profile().describe(),
            "scenarios": [{"values": dict(sc.values), "weight": sc.weight} for sc in self.problem.scenarios],
            "weighted_loads": list(sol.structure.weighted),
            "worst_overload": worst,
            "worst_weighted_overload": worst_weighted,
            "nominal_overload": nominal,
            "nominal_penalty_percent": {n: 100.0 * (nominal["robust"][n] / nominal["optimal"][n] - 1.0)
                                        for n in LOADS},
            "overload": over,
            "planned_worst_weighted_overload": sol.objective,
            "verification": {
                "max_excess_percent": max(100.0 * (over["robust"][n][k] / planned[k][n] - 1.0)
                                          for k in range(len(planned))
                                          for n in sol.structure.weighted + sol.structure.capped),
                "loads": list(sol.structure.weighted + sol.structure.capped),
                # every load, the torque too (its peak where the rising command meets the characteristic
                # can fall between two RK4 steps of the plan)
                "max_excess_percent_by_load": {n: max(100.0 * (over["robust"][n][k] / planned[k][n] - 1.0)
                                                      for k in range(len(planned))) for n in LOADS},
                "within_tolerance": self.within_tolerance, "tolerance_percent": 100.0 * VERIFY_TOL,
                "refinements": list(self.refinements)},
            "handover": {"window_after_T_s": sol.structure.n_post * self.T / sol.structure.N,
                         "command_rate_after_T_Nm_s": sol.profile().rate_after,
                         "meets_characteristic_s": [meets_characteristic(tr, self.T) for tr in self.trajectories]},
            "solver": dict({"status": sol.status, "iterations": sol.iterations}, **_generation(sol)),
            "settings": {"N": sol.structure.N, "M": sol.structure.M, "weights": sol.starts[0].settings.weights,
                         "caps": sol.starts[0].settings.caps},
        } | ({"grid": self.grid} if self.grid else {})

    def csv(self) -> str:
        return csv_text(self.table())

    def profile_csv(self) -> str:
        """``profile.csv``: today's columns for the nominal log, plus ``drum_torque_increment_Nm``."""
        tr = self.trajectories[0]
        return profile_csv(tr, self.T, self.solution.starts[0].settings.export_period,
                           hold_Nm=tr.p.r * tr.p.S_initial)

    def markdown(self) -> str:
        s = self.summary()
        scs = self.problem.scenarios
        keys = [k for k, _ in scs[0].values]
        names = self.profiles
        lines = ["# Robust start: one profile for every scenario", "",
                 f"Start of T = {self.T:.4g} s over {len(scs)} scenarios ({', '.join(keys)}), the first the nominal "
                 "problem. Both profiles are played as an increment over each scenario's holding torque r*S_k0; "
                 "after T the command rises on at the rate limit until it meets the scenario's motor "
                 "characteristic, which then takes over; overload = verified peak over the "
                 f"scenario's exact steady value (CVODES over [0, T + {self.problem.start.settle_window:g} s])."
                 + (" The feedback laws of the controller: section run in their closed loop on each scenario "
                    "(their gains: controller.gains, else their defaults)." if self.feedback else ""), "",
                 "| | " + " | ".join("nominal optimal" if n == "optimal" else n for n in names) + " |",
                 "|---" * (len(names) + 1) + "|"]
        for kind in ("worst", "nominal"):
            for n in LOADS:
                lines.append(f"| {kind} {n} | " + " | ".join(f"{s[f'{kind}_overload'][name][n]:.4f}" for name in names)
                             + " |")
        wr, wo = s["worst_weighted_overload"]["robust"], s["worst_weighted_overload"]["optimal"]
        pen = s["nominal_penalty_percent"]
        lines += ["", f"Worst weighted overload ({', '.join(s['weighted_loads'])}): robust {wr:.4f}, nominal optimal "
                  f"{wo:.4f} ({100 * (wr / wo - 1):+.1f} %). The price on the nominal problem: rope "
                  f"{pen['rope_tension_N']:+.1f} %, boom {pen['boom_force_N']:+.1f} % against its own optimum."]
        g = s.get("grid")
        if g:
            three = ("rope_tension_N", "boom_force_N", "drive_torque_Nm")
            added = len(g["added_scenarios"])
            lines += ["", f"Between the scenarios: on a grid of {g['points']} logs over their box "
                      f"({' x '.join(str(n) for n in g['shape'])}), the worst rope, boom and torque overloads are "
                      + ", ".join(f"{g['worst_overload']['robust'][n]:.4f}" for n in three)
                      + " for the robust profile, "
                      + ", ".join(f"{g['worst_overload']['optimal'][n]:.4f}" for n in three)
                      + f" for the nominal optimal one; the worst weighted on the grid is {g['worst_weighted']:.4f}, "
                      f"{g['excess_percent']:+.2f} % against the scenarios' (tolerance {100 * GRID_TOL:g} %). "
                      + (f"{added} grid point{'s' if added > 1 else ''} joined the scenarios (the last {added} "
                         "below)." if added else "No grid point had to join the scenarios.")
                      + (f" {g['note']}." if g.get("note") else "")]
        lines += ["", "## Every scenario", "",
                  "| scenario | " + " | ".join(keys) + " | weight | "
                  + " | ".join(f"{name} {w}" for name in names for w in ("rope", "boom", "torque")) + " |",
                  "|---" * (len(keys) + 2 + 3 * len(names)) + "|"]
        over = s["overload"]
        for k, sc in enumerate(scs):
            lines.append(f"| {k} | " + " | ".join(f"{v:g}" for _, v in sc.values) + f" | {sc.weight:g} | "
                         + " | ".join(f"{over[name][n][k]:.4f}" for name in names
                                      for n in ("rope_tension_N", "boom_force_N", "drive_torque_Nm")) + " |")
        return "\n".join(lines) + "\n"

    def figures(self) -> dict:
        """robust_profile.png (torque increments), robust_overloads.png (per scenario), robust_rope.png; the
        hoisting classes' phi_2 at the nominal steady log speed labelled, legends beside the axes."""
        figs = {}
        phi = phi_2(self.problem.params.steady["log_speed_m_s"])
        fig, ax = new_figure((8.5, 4), "tight")
        nom = self.nominal.solution
        ax.plot(self.solution.t, self.solution.increment * 1e-3, label="robust")
        ax.plot(nom.t, (nom.torque - nom.p.r * nom.p.S_initial) * 1e-3, "--", label="nominal optimal")
        ax.set_xlabel("time [s]"), ax.set_ylabel("torque over holding r*S_k0 [kN*m]")
        ax.set_title("Torque increment of the start"), ax.grid(alpha=0.3), outside_legend(ax)
        figs["robust_profile.png"] = fig
        fig, ax = new_figure((9, 4), "tight")
        over, k = self.overloads(), np.arange(len(self.problem.scenarios))
        for j, name in enumerate(PROFILES):
            worst = np.maximum(over[name]["rope_tension_N"], over[name]["boom_force_N"])
            ax.bar(k + (j - 0.5) * 0.4, worst, 0.4, label=name if name == "robust" else "nominal optimal")
        ax.set_xticks(k, [str(i) for i in k])
        ax.set(ylim=(1.0, max(max(phi.values()), float(np.max([np.maximum(over[n]["rope_tension_N"],
                                                                          over[n]["boom_force_N"])
                                                               for n in PROFILES]))) * 1.03))
        mark_limits(ax, "rope_tension_N", 1.0, 1.0, phi, None, ax.get_ylim())
        ax.set_xlabel("scenario (0: nominal)"), ax.set_ylabel("worse of rope and boom overload [-]")
        ax.set_title("Overload in each scenario"), ax.grid(alpha=0.3, axis="y"), outside_legend(ax)
        figs["robust_overloads.png"] = fig
        fig, ax = new_figure((10, 4.5), "tight")
        for k, (tr, sc) in enumerate(zip(self.trajectories, self.problem.scenarios)):
            t, y = tr.series("rope_tension_N")
            ax.plot(t, y / tr.steady["rope_tension_N"], lw=1.2 if k == 0 else 0.7,
                    label=sc.label if k < 10 else None)
        ax.axvline(self.T, color="k", lw=0.6, ls=":", label=f"T = {self.T:.3g} s")
        mark_limits(ax, "rope_tension_N", 1.0, 1.0, phi, None, None)
        ax.set_xlabel("time [s]"), ax.set_ylabel("rope tension / exact steady [-]")
        ax.set_title("Robust profile: rope tension in every scenario"), ax.grid(alpha=0.3)
        outside_legend(ax, fontsize=6)
        figs["robust_rope.png"] = fig
        return figs

    def plot(self, ax=None) -> list:
        return list(self.figures().values())

    def timings(self) -> dict:
        return {"robust_solve_s": self.solution.solve_seconds, "robust_build_s": self.solution.build_seconds,
                "nominal_solve_s": self.nominal.solution.solve_seconds}

    def file_summary(self) -> dict:
        return dict(header(self.problem), robust=self.summary())

    def write_files(self, tmp: Path, summary: dict) -> None:
        """``profile.csv``, ``robust.csv``, ``robust.md`` and the figures."""
        (tmp / "profile.csv").write_text(self.profile_csv(), encoding="utf-8")
        (tmp / "robust.csv").write_text(self.csv(), encoding="utf-8")
        (tmp / "robust.md").write_text(self.markdown(), encoding="utf-8")
        summary["robust"]["figures"] = save(self.figures(), tmp)


def grid_check(problem, sol, nominal, trajectories) -> tuple[dict, list]:
    """(the ``"grid"`` block, the values of the grid points above the tolerance, worst first, at most
    ``GRID_ADD``) of the robust profile ``sol`` and the nominal optimal start played on the box grid, against
    the robust profile's verified ``trajectories`` on the scenarios."""
    T = sol.T
    shape, cases = box_grid(problem)
    base = problem.with_overrides({"scenarios": None})
    ps = [base.with_overrides(case).params for case in cases]
    rob = _grid_overloads(problem, sol.profile(), ps, cases, T)
    nom = _grid_overloads(problem, nominal.solution.profile().increment_of(problem.params), ps, cases, T)
    weights = problem.start.weights
    weighted = np.max([weights.get(n, 0.0) * rob[n] for n in sol.structure.weighted], axis=0)
    worst = int(np.nanargmax(weighted))
    scenario_worst = max(sc.weight * max(tr.overload(n) for n in sol.structure.weighted)
                         for sc, tr in zip(problem.scenarios, trajectories))
    return ({"points": len(cases), "shape": list(shape),
             "worst_overload": {"robust": {n: float(np.nanmax(rob[n])) for n in LOADS},
                                "optimal": {n: float(np.nanmax(nom[n])) for n in LOADS}},
             "worst_weighted": float(weighted[worst]), "worst_point": cases[worst],
             "excess_percent": 100.0 * (float(weighted[worst]) / scenario_worst - 1.0)},
            [cases[i] for i in np.argsort(-weighted, kind="stable")[:GRID_ADD]
             if weighted[i] > (1.0 + GRID_TOL) * scenario_worst])


def _grid_overloads(problem, law, ps, cases, T: float) -> dict:
    """{load: overload at each grid point} of ``law`` on the systems ``ps`` (the grid's ``cases``): by
    ``simulation.Batch`` on the paper's model, one hybrid simulation a point on the model options."""
    if not problem.params.hybrid:
        return Batch(law, batch_settings(problem, T)).overloads(ps)[0]
    trs = play_each(problem, law, T, [(f"the grid check at {case}", p) for p, case in zip(ps, cases)])
    return {n: np.array([tr.overload(n) for tr in trs]) for n in LOADS}


def robust(problem, T: float | None = None, compiled: bool = True, check_grid: bool = True) -> RobustResult:
    """The verified robust start of the problem's scenarios (at ``T`` [s], else ``start.T_s``), checked on the
    box grid between them, whose worst points join the scenarios (``check_grid=False``: the scenarios' start
    alone)."""
    added, nominal, rates, earlier, grid = [], None, None, None, {}
    for round_ in range(GRID_ROUNDS + 1):  # each round from the last's nominal start and robust start
        try:
            nominal, sol, trs, notes, within = robust_start(problem, T, compiled, nominal, rates, earlier)
        except NumericalFailure:
            if round_ == 0:
                raise
            again = None
            if not problem.params.hybrid:  # the paper's model: once more from the nominal start's rates
                with contextlib.suppress(NumericalFailure):
                    again = robust_start(problem, T, compiled, nominal)
            if again is None:  # the last round that converged stands, and says why
                problem, added = last
                grid = dict(grid, added_scenarios=added,
                            note=f"Ipopt failed on the robust start with {len(problem.scenarios) + len(worst)} "
                                 "scenarios: the last start that converged stands")
                break
            nominal, sol, trs, notes, within = again
        if not check_grid:
            break
        grid, worst = grid_check(problem, sol, nominal, trs)
        if not worst or round_ == GRID_ROUNDS:
            break
        base = problem.with_overrides({"scenarios": None})
        keys = [k for k, _ in problem.scenarios[0].values]
        new = tuple(Scenario(values=tuple((k, case[k]) for k in keys), weight=1.0, problem=base.with_overrides(case))
                    for case in worst)
        last = (problem, list(added))
        earlier = (sol, len(problem.scenarios))  # the model options: the worst grid point joins the NLP first
        problem = replace(problem, scenarios=problem.scenarios + new)
        added += worst
        rates = sol.starts[0].rate[:sol.structure.N]
    if grid:
        grid.setdefault("added_scenarios", added)
    played = play_scenarios(problem, nominal.solution.profile().increment_of(problem.params), sol.T)
    feedback = tuple((name, tuple(play_scenarios(problem, make_law(problem, name, sol.T), sol.T)))
                     for name, law in LAWS.items() if law.feedback and problem.controller is not None
                     and not problem.params.hybrid)
    return RobustResult(problem, sol, tuple(trs), nominal, tuple(played), tuple(notes), within, grid, feedback)
