"""The Pareto front of overload against start time: one verified min-max start per T.

A start time too short for the problem's caps is a row with empty overloads
(listed in the summary as ``infeasible_start_times_s``), not a failure.

The front is solved in ``STRETCHES`` contiguous stretches of T, side by side in
worker processes; along a stretch each point starts Ipopt from its neighbour's
solution (one transcription serves every T, since T is an NLP parameter).
Each point is verified by re-simulation.
With the model options (a slack or unilateral rope, static friction) each
point is the multi-phase start, a transcription per T started from its
neighbour's nodes, rates and phase shares (cold where that fails), and the
bound is the rope's over that start's acceleration phase.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import ocp
from ..console import progress
from ..errors import Infeasible
from ..model import LOADS
from ..parallel import Jobs
from ..plots import new_figure, save
from ..reports import csv_text
from ..results import Results, header
from ..settings import ParetoSettings, phi_2
from ..starts import minmax, optimise, valve_ramp

COLUMNS = ("start_time_s", "rope_overload", "boom_overload", "torque_overload", "rope_lower_bound",
           "rope_gap_percent", "iterations", "seconds")
STRETCHES = 2  # of the front, each warm-started along itself from a cold first point
@dataclass(frozen=True)
class ParetoPoint:
    T: float
    overload: dict          # verified, keyed by LOADS (NaN where no start exists within the caps)
    lower_bound: dict
    ramp_overload: dict     # the linear valve ramp of the same T
    iterations: int
    seconds: float          # solve and verification [s] (a timing: not in committed files)
    within_tolerance: bool
    infeasible: str = ""    # why no start exists at this T (the caps), else empty
    profile: object = None  # the verified start's torque profile (a drives.TorqueProfile), None if infeasible

    def row(self) -> dict:
        return {"start_time_s": self.T, "rope_overload": self.overload["rope_tension_N"],
                "boom_overload": self.overload["boom_force_N"],
                "torque_overload": self.overload["drive_torque_Nm"],
                "rope_lower_bound": self.lower_bound["rope_tension_N"],
                "rope_gap_percent": 100.0 * (self.overload["rope_tension_N"] / self.lower_bound["rope_tension_N"]
                                             - 1.0),
                "iterations": self.iterations, "seconds": self.seconds}


@dataclass(frozen=True)
class ParetoResult(Results):
    """The front: verified min-max overloads at each start time, with bounds and yardsticks."""

    problem: object
    settings: ParetoSettings
    points: tuple
    summary_file = "pareto.json"

    def table(self) -> dict[str, np.ndarray]:
        rows = [pt.row() for pt in self.points]
        return {c: np.array([r[c] for r in rows], dtype=float) for c in COLUMNS}

    def summary(self) -> dict:
        """Plain data: the settings, each point's overloads, bounds and gaps, the yardsticks."""
        v_ss = self.problem.params.steady["log_speed_m_s"]
        return {
            "settings": {"T_min_s": self.settings.T_min, "T_max_s": self.settings.T_max,
                         "points": self.settings.points, "objective": "minmax",
                         "problem_start_time_s": self.problem.start.T,
                         "weights": self.problem.start.weights},
            "phi_2_at_v_ss": phi_2(v_ss),
            "max_gap_percent": {
                f"T_at_least_{T_lo:g}_s": max((pt.row()["rope_gap_percent"] for pt in self.points
                                               if pt.T >= T_lo and not pt.infeasible), default=None)
                for T_lo in (1.0, 1.5)},
            "all_verified_within_tolerance": all(pt.within_tolerance for pt in self.points if not pt.infeasible),
            "infeasible_start_times_s": [pt.T for pt in self.points if pt.infeasible],
            "points": [{"start_time_s": pt.T, "overload": pt.overload, "lower_bound": pt.lower_bound,
                        "valve_ramp_overload": pt.ramp_overload, "iterations": pt.iterations}
                       for pt in self.points],
        }

    def csv(self) -> str:
        """``pareto.csv``; ``seconds`` is a timing, so committed files leave it out (``timings=False``)."""
        return csv_text(self.table())

    def plot(self, ax=None) -> list:
        """Overload against T: rope and boom, the lower bound, the valve ramp, phi_2 of HC1 to HC4."""
        if ax is None:
            fig, ax = new_figure((7.5, 4.4), "tight")
        else:
            fig = ax.figure
        tab = self.table()
        T = tab["start_time_s"]
        ax.plot(T, tab["rope_overload"], "o-", ms=3, color="C0", label="optimal: rope tension")
        ax.plot(T, tab["boom_overload"], "s-", ms=2.5, color="C1", lw=0.8, label="optimal: boom force")
        ax.plot(T, tab["rope_lower_bound"], "k:", lw=1.2, label="lower bound (rope)")
        ramp = np.array([pt.ramp_overload["rope_tension_N"] for pt in self.points])
        ax.plot(T, ramp, "-", color="C3", lw=1.0, label="linear valve ramp of the same T (rope)")
        v_ss = self.problem.params.steady["log_speed_m_s"]
        for i, (hc, phi) in enumerate(phi_2(v_ss).items()):
            ax.axhline(phi, color=f"0.{3 + 2 * i}", ls="--", lw=0.8)
            ax.text(T[-1], phi, f" {hc} phi_2 = {phi:.3f}", va="bottom", ha="right", fontsize=7)
        ax.set(xlabel="start time T [s]", ylabel="overload (peak / exact steady)",
               title="Pareto front: overload against start time")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper center", fontsize=7)
        if fig.get_layout_engine() is None:  # the caller's figure
            fig.tight_layout()
        return [fig]

    def file_summary(self) -> dict:
        return dict(header(self.problem), pareto=self.summary())

    def write_files(self, tmp: Path, summary: dict) -> None:
        """``pareto.csv`` (timings left out) and ``pareto.png``, beside ``pareto.json`` (the summary)."""
        tab = self.table()
        tab["seconds"] = np.full_like(tab["seconds"], np.nan)  # timings stay out of committed files
        (tmp / "pareto.csv").write_text(csv_text(tab), encoding="utf-8")
        save({"pareto.png": self.plot()[0]}, tmp)


def _stretch(problem, Ts) -> list:
    """The ``ParetoPoint`` of each T of ``Ts`` [s] (ascending): each start from its neighbour's solution, the
    first cold (and any whose neighbour was infeasible)."""
    mm, hybrid = minmax(problem), problem.params.hybrid
    points, warm = [], None
    for T in Ts:
        t0 = time.perf_counter()
        ramp = valve_ramp(mm, float(T)).trajectory
        bound = ({"rope_tension_N": ocp.lower_bound_acceleration(problem.params, float(T))["rope_tension_N"]}
                 if hybrid else ocp.lower_bound(problem.params, float(T)))
        common = dict(T=float(T), lower_bound=bound,
                      ramp_overload={n: ramp.overload(n) for n in LOADS})
        try:
            v = optimise(mm, T=float(T), warm=warm, compiled=not hybrid)  # 40 solves of one structure
        except Infeasible as e:  # too short for the caps: a row of its own, the front goes on
            points.append(ParetoPoint(overload={n: np.nan for n in LOADS}, iterations=0,
                                      seconds=time.perf_counter() - t0, within_tolerance=False,
                                      infeasible=str(e).split(": ", 2)[-1], **common))
            continue
        if hybrid:  # the bound of this start's own acceleration phase
            common["lower_bound"] = {"rope_tension_N": v.lower_bound()["rope_tension_N"]}
        points.append(ParetoPoint(overload={n: v.trajectory.overload(n) for n in LOADS},
                                  iterations=v.solution.iterations, seconds=time.perf_counter() - t0,
                                  within_tolerance=v.within_tolerance, profile=v.solution.profile(), **common))
        warm = v.solution
    return points


def pareto(problem, T_grid=None) -> ParetoResult:
    """The min-max start at each T of ``T_grid`` [s] (default: the problem's ``pareto:`` section).

    The sorted grid is solved in ``STRETCHES`` contiguous stretches (each warm along itself from a cold first
    point), in worker processes (``parallel.Jobs``): the same stretches whatever the number of workers, so the
    same front."""
    ps = problem.pareto
    if T_grid is None:
        T_grid = np.linspace(ps.T_min, ps.T_max, ps.points)
    else:
        T_grid = np.asarray(T_grid, dtype=float)
        ps = ParetoSettings(T_min=float(T_grid.min()), T_max=float(T_grid.max()), points=int(T_grid.size))
    Ts = np.sort(T_grid)
    parts = np.array_split(Ts, min(STRETCHES, Ts.size))
    with Jobs() as jobs:
        handles = [jobs.submit(_stretch, problem, [float(T) for T in part]) for part in parts]
        points = [pt for h in progress(handles, "pareto", "stretch") for pt in h.get()]
    return ParetoResult(problem, ps, tuple(points))
