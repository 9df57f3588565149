"""``softstart tune``: the feedback law's gains by min-max over the file's scenarios, in the closed loop.

Every candidate runs the closed loop (``simulation.closed_loop``: the file's cycle, delay, noise and
quantisation) on every scenario (the nominal problem alone without a ``scenarios:`` section). The candidates:
the PI gains of ``GAINS`` (kp as a multiple of the drum radius r, ki of r per second) times the setpoints of
``SETPOINTS`` (phi_set - 1 as a share of phi - 1), each with the fastest ramp rate, searched by bisection of its
logarithm between ``RISE_MIN`` times the rate limit and the rate limit (``RISE_STEPS`` halvings), whose worst
weighted overload stays within the cap phi. The winner brings every log to speed soonest among the candidates
within the cap; if none is, the one of the lowest worst weighted overload. ``controller.gains`` fixes them.
The result compares, per scenario, each log's own optimal start (the oracle), the nominal optimal profile
played open loop, and the feedback law; and writes the controller as files that run without softstart.
"""

from __future__ import annotations

import copy
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np
import yaml

from .._version import __version__
from ..console import progress
from ..errors import Failure, ProblemError
from ..model import LOADS
from ..plots import figure, mark_limits, outside_legend, save
from ..reports import csv_text
from ..settings import phi_2
from ..results import Results, header
from ..control import FEEDBACK
from ..control.tension_limit import STATE, TAUT
from ..drives.feedback import FeedbackLaw
from ..scenarios import box_grid
from ..simulation import SimulationSettings, closed_loop, overloads
from ..starts import optimise, play_scenarios, robust_start

GAINS = ((0.0, 0.0), (0.05, 1.0))     # (kp [N*m/N], ki [N*m/(N*s)]) as multiples of r [m] and r per second
SETPOINTS = (1.0, 0.6)                # phi_set - 1 as shares of phi - 1
RISE_MIN, RISE_STEPS = 1.0 / 16, 4    # the ramp rate's search: from RISE_MIN times the rate limit, halvings
#: the shortest robust start's continuation in T: steps of ROBUST_STEP from start.T_s, up to ROBUST_T_MAX times it
ROBUST_STEP, ROBUST_T_MAX = 1.1, 3.0
C_NAME = "softstart_controller"
#: the starts compared per scenario
STARTS = ("oracle", "open_loop_optimal", "open_loop_robust", "feedback")


def _weighted(problem, tr) -> float:
    w = problem.start.weights
    return max(w[n] * tr.overload(n) for n in LOADS if w.get(n, 0) > 0)


def scenarios(problem) -> list:
    """(label, problem) of every scenario, nominal first; the nominal problem alone without scenarios."""
    if not problem.scenarios:
        return [("nominal", problem)]
    return [(s.label, s.problem) for s in problem.scenarios]


def loop(problem, law, system):
    """The closed loop of ``law`` (made for ``problem``) on the scenario problem ``system``."""
    c, sim = problem.controller, problem.simulation
    return closed_loop.run(system.params, law.step(), law.x0, c, sim.t_end, problem.start.settle_window,
                           dt_out=sim.dt_out, rtol=sim.rtol, atol=sim.atol)


@dataclass
class TuneResult(Results):
    """The tuned law, its closed loops per scenario, the candidates tried and the comparison."""

    problem: object
    law: object
    loops: list              # (label, ClosedLoopTrajectory), nominal first
    candidates: list         # {"kp_Nm_per_N", "ki_Nm_per_N_s", "worst_weighted_overload", "worst_time_to_speed_s"}
    comparison: list         # per scenario: oracle, open-loop nominal optimum (and robust profile), feedback
    grid: dict | None = None  # the tuned law on the dense grid over the scenarios' box
    notes: list = field(default_factory=list)  # starts left out of the comparison, and why
    shortest_robust: dict | None = None  # the shortest open-loop robust start within the cap (``shortest_robust``)
    keep = ()

    def summary(self) -> dict:
        c = self.problem.controller
        return {"law": self.law.name, "gains": self.law.gains, "phi": self.law.phi, "cycle_s": c.cycle,
                "delay_cycles": c.delay, "seed": c.seed, "sensors": list(c.order),
                "handover_drum_speed_rad_s": self.law.w_hand, "closed_loop": [dict(scenario=label, **tr.summary())
                                                                              for label, tr in self.loops],
                "worst_weighted_overload": max(_weighted(self.problem, tr) for _, tr in self.loops),
                "candidates": self.candidates, "comparison": self.comparison,
                **({"grid": self.grid} if self.grid is not None else {}),
                **({"shortest_robust": self.shortest_robust} if self.shortest_robust is not None else {}),
                "notes": self.notes}

    def file_summary(self) -> dict:
        return dict(header(self.problem), tune=self.summary())

    def markdown(self) -> str:
        s = self.summary()
        if hasattr(self.law, "structured_text"):
            p = self.problem.params
            base = ("the holding tension" if p.S_initial >= TAUT * p.steady["rope_tension_N"] else
                    f"the file's log's steady tension (the rope is slack at the start, and the load cell reads no "
                    f"holding tension); the slack is taken up at the drum speed {self.law.w_take:.4g} rad/s first")
            design = (f"Gains kp = {self.law.kp:.6g} N*m/N, ki = {self.law.ki:.6g} N*m/(N*s); ramp "
                      f"{self.law.rise:.6g} N*m/s (the rate limit: {self.law.rate:.6g}); tension setpoint "
                      f"{self.law.phi_set:.4f} and cap phi = {self.law.phi:.4f} of {base}")
        else:
            design = (", ".join(f"{k.replace('_', ' ')} {v:g}" for k, v in self.law.gains.items())
                      + f"; the cap phi = {self.law.phi:.4f} of the holding tension. The loops below solve by "
                      "fatrop, which CasADi cannot generate as C; controller.casadi and controller.c hold the same "
                      "law solved by sqpmethod with qrqp (no IEC 61131-3 block)")
        lines = [f"# Feedback start: {self.law.name}", "",
                 f"{design}; cycle {s['cycle_s'] * 1e3:g} ms, measurement delay "
                 f"{s['delay_cycles']} cycle(s), sensors {', '.join(s['sensors'])}.", "",
                 "Per scenario: each log's own optimal start (the oracle), the nominal optimal profile played "
                 "open loop, and the feedback law in the loop (peaks over steady; time until the log's speed "
                 "stays within 2 % of steady).", "",
                 "| scenario | start | rope | boom | torque | time to speed [s] |", "|---|---|---|---|---|---|"]
        for row in self.comparison:
            for kind in [k for k in STARTS if k in row]:
                r = row[kind]
                lines.append(f"| {row['scenario']} | {kind.replace('_', ' ')} | {r['rope_tension_N']:.4f} | "
                             f"{r['boom_force_N']:.4f} | {r['drive_torque_Nm']:.4f} | {r['time_to_speed_s']:.3f} |")
        lines += ["", f"Worst weighted overload of the feedback law: {s['worst_weighted_overload']:.4f} (the cap: "
                  f"{self.law.phi:.4f}); worst time to speed {max(tr.time_to_speed for _, tr in self.loops):.3f} s. "
                  f"{len(self.candidates)} candidates were tried (summary.json, `candidates`).", ""]
        lines += [f"- {n}" for n in self.notes] + ([""] if self.notes else [])
        sr = self.shortest_robust
        if sr is not None:
            slowest = max(tr.time_to_speed for _, tr in self.loops)
            tried = ", ".join(f"{T:.3f} s: {v:.4f}" for T, v in sr["steps_T_s_objective"])
            if sr["within_cap"]:
                verdict = (f"The shortest open-loop robust start within the cap {sr['cap']:.4f} over the scenarios is "
                           f"T = {sr['T_s']:.3f} s, its logs at speed within {sr['worst_time_to_speed_s']:.3f} s; the "
                           f"feedback law's within {slowest:.3f} s ({'shorter' if slowest < sr['worst_time_to_speed_s'] else 'not shorter'}).")
            else:
                how = (f"the robust NLP failed at T = {sr['failed']['T_s']:.3f} s" if sr["failed"] else
                       f"the search stops at {ROBUST_T_MAX:g} times T_s")
                verdict = (f"No open-loop robust start up to T = {sr['longer_than_T_s']:.3f} s keeps the scenarios within "
                           f"the cap {sr['cap']:.4f} ({how}): the shortest that does lasts longer than that. The "
                           f"feedback law brings every log to speed within {slowest:.3f} s, "
                           + ("sooner." if slowest < sr["longer_than_T_s"] else "which this bound does not show shorter."))
            lines += [verdict + f" Robust starts tried (T: worst weighted overload over the scenarios): {tried}.", ""]
        if self.grid is not None:
            g = self.grid
            lines += [f"On the {' x '.join(map(str, g['shape']))} grid over the scenarios' box: worst rope "
                      f"{g['worst_overload']['rope_tension_N']:.4f}, boom {g['worst_overload']['boom_force_N']:.4f}; "
                      f"worst weighted {g['worst_weighted']:.4f} at "
                      + ", ".join(f"{k} = {v:.4g}" for k, v in g["worst_point"].items())
                      + f" ({g['excess_percent']:+.2f} % against the scenarios' worst).", ""]
        return "\n".join(lines)

    def csv(self) -> str:
        """The nominal closed loop, a row a cycle: time, command, the measurements and the controller's state."""
        tr = self.loops[0][1]
        n = tr.command.size
        cols = {"t_s": tr.t[:n], "command_Nm": tr.command}
        for j, name in enumerate(self.problem.controller.order):
            cols[f"measured_{name}"] = tr.measured[:n, j]
        if hasattr(self.law, "structured_text"):  # the NMPC's state is its EKF and warm start: not a column each
            for j, name in enumerate(STATE):
                cols[f"state_{name}"] = tr.controller_state[:n, j]
        return csv_text(cols)

    def controller_json(self) -> dict:
        c = self.problem.controller
        if not hasattr(self.law, "structured_text"):
            return {"softstart_version": __version__, "law": self.law.name,
                    "function": "step(x_c, y) -> (u, x_c_next)", "u": "drum torque command [N*m]",
                    "x_c0": [float(v) for v in self.law.x0],
                    "x_c": "the EKF's mean (7) and covariance (49), the NLP's warm start, the command, the holding "
                           "tension, the steady drum speed, handed over, the commands sent, started",
                    "y": list(c.order), "cycle_s": c.cycle, "delay_cycles": c.delay, "design": self.law.gains,
                    "phi": self.law.phi, "torque_rate_max_Nm_s": self.law.rate, "c_function": C_NAME,
                    "c_memory": "call softstart_controller_incref() and softstart_controller_checkout() once, then "
                                "softstart_controller(arg, res, iw, w, mem) with arg, res, iw and w of the sizes "
                                "softstart_controller_work gives",
                    "solver": "the exported step solves its NLP by sqpmethod with qrqp (3 iterations a cycle); the "
                              "closed loops of tune.md by fatrop, which CasADi cannot generate as C",
                    "rule": "call step once a cycle with the measurement of delay_cycles cycles ago; hold u over the "
                            "cycle"}
        return {"softstart_version": __version__, "law": self.law.name, "function": "step(x_c, y) -> (u, x_c_next)",
                "u": "drum torque command [N*m]",
                "x_c0": [float(v) for v in self.law.x0], "x_c": list(STATE), "y": list(c.order),
                "cycle_s": c.cycle, "delay_cycles": c.delay, "gains": self.law.gains, "phi": self.law.phi,
                "torque_rate_max_Nm_s": self.law.rate, "c_function": C_NAME,
                "rule": "call step once a cycle with the measurement of delay_cycles cycles ago; hold u over the cycle"}

    def figures(self) -> dict:
        """closed_loop.png: the command and the loads over steady in every scenario's loop."""
        _, (ax0, ax1) = _two_axes()
        for k, (label, tr) in enumerate(self.loops):
            lw = 1.2 if k == 0 else 0.6
            ax0.step(tr.t[:-1], tr.command * 1e-3, where="post", lw=lw, label=label if k < 10 else None)
            for name, ls in (("rope_tension_N", "-"), ("boom_force_N", ":")):
                ax1.plot(tr.t_fine, tr.signal(name) / tr.p.steady[name], ls, lw=lw)
        ax0.set_ylabel("command [kN*m]"), ax0.grid(alpha=0.3), outside_legend(ax0, fontsize=6)
        ax0.set_title(f"Feedback start ({self.law.name}) in every scenario's loop")
        mark_limits(ax1, "rope_tension_N", 1.0, 1.0, phi_2(self.problem.params.steady["log_speed_m_s"]), None, None)
        ax1.set_xlabel("time [s]"), ax1.set_ylabel("rope (solid), boom (dotted) / steady [-]"), ax1.grid(alpha=0.3)
        return {"closed_loop.png": ax0.figure}

    def plot(self, ax=None) -> list:
        return list(self.figures().values())

    def tuned_yaml(self) -> str:
        """The problem file with the tuned gains in ``controller.gains``: ``compare``, ``map``, ``sweep`` and
        ``simulate --law tension-limit`` on it play the tuned law."""
        data = copy.deepcopy(self.problem.data)
        data["name"] = f"{self.problem.name}_tuned"
        data["controller"] = dict(data["controller"], gains={k: float(v) for k, v in self.law.gains.items()})
        s = self.summary()
        head = [f"# {self.problem.name}, its {self.law.name} feedback start tuned by softstart tune: worst weighted "
                f"overload {s['worst_weighted_overload']:.4f} over {len(self.loops)} scenario(s), the cap phi "
                f"{self.law.phi:.4f}"]
        return "\n".join(head) + "\n" + yaml.safe_dump(data, sort_keys=False, allow_unicode=False, width=100)

    def write_files(self, tmp: Path, summary: dict) -> None:
        """tune.md, closed_loop.csv, controller.casadi, controller.json, controller.c/.h, controller.st,
        tuned.yaml and the figure."""
        if hasattr(self.law, "structured_text"):  # a law with gains to put in controller.gains
            (tmp / "tuned.yaml").write_text(self.tuned_yaml(), encoding="utf-8")
        (tmp / "tune.md").write_text(self.markdown(), encoding="utf-8")
        summary["tune"]["figures"] = save(self.figures(), tmp)
        (tmp / "closed_loop.csv").write_text(self.csv(), encoding="utf-8")
        write_controller(self.law, tmp)
        (tmp / "controller.json").write_text(json.dumps(self.controller_json(), indent=2) + "\n", encoding="utf-8")


def _two_axes():
    fig = figure(figsize=(10, 6.5), layout="tight")
    return fig, fig.subplots(2, 1, sharex=True)


def write_controller(law, folder: Path) -> None:
    """``controller.casadi`` (``casadi.Function.load``), ``controller.c`` and ``.h`` (CasADi's C of the same
    step, named ``softstart_controller``) and, for the tension-limit law, ``controller.st`` (IEC 61131-3) in
    ``folder``. The NMPC's online step is Python around its EKF and fatrop, which CasADi cannot generate as C:
    its exported step is ``Nmpc.function()``, the same law with sqpmethod and qrqp."""
    text = getattr(law, "structured_text", None)
    step = law.step() if text is not None else law.function()
    step.save(str(folder / "controller.casadi"))
    ins = [step.sx_in(i) for i in range(2)] if step.is_a("SXFunction") else [step.mx_in(i) for i in range(2)]
    named = ca.Function(C_NAME, ins, step.call(ins), ["x_c", "y"], ["u", "x_c_next"])
    gen = ca.CodeGenerator("controller.c", {"with_header": True})
    gen.add(named)
    gen.generate(str(folder) + "/")
    if text is not None:
        (folder / "controller.st").write_text(text(), encoding="utf-8")


def _figures(tr) -> dict:
    """A closed loop's peaks over steady and time to speed."""
    return {**tr.summary()["overload"], "time_to_speed_s": tr.time_to_speed}


def tune(problem) -> TuneResult:
    """The tuned feedback law of ``problem``'s ``controller:`` section, checked on its scenarios."""
    c = problem.controller
    if c is None:
        raise ProblemError(problem.source, "controller", "a controller: section (cycle_s, sensors, law) to tune")
    make = FEEDBACK[c.law]
    systems = scenarios(problem)
    r, R = problem.params.r, problem.start.torque_rate_max
    cap = c.cap(problem.params.steady["log_speed_m_s"])
    candidates, tried = [], {}

    def evaluate(*gains):
        """(within the cap and at speed, worst weighted overload, worst time to speed, law, loops)."""
        key = gains
        if key not in tried:
            law = make.of(problem, c, *gains)
            trs = [loop(problem, law, system) for _, system in systems]
            worst = max(_weighted(problem, tr) for tr in trs)
            slowest = max(tr.time_to_speed for tr in trs)
            candidates.append({**law.gains, "worst_weighted_overload": worst,
                               "worst_time_to_speed_s": slowest if math.isfinite(slowest) else None})
            tried[key] = (worst <= cap and math.isfinite(slowest), worst, slowest, law, trs)
        return tried[key]

    if c.law == "nmpc":  # its weights are the design's: one candidate, checked as the others
        results = [evaluate()]
    elif c.gains is not None:
        g = c.gains
        results = [evaluate(g["kp_Nm_per_N"], g["ki_Nm_per_N_s"], g.get("rise_Nm_s", R), g.get("phi_set", cap))]
    else:
        results = []
        for (a, b), share in progress([(g, sh) for g in GAINS for sh in SETPOINTS], "tune", "candidates"):
            args, phi_set = (a * r, b * r), 1.0 + share * (cap - 1.0)
            fast = evaluate(*args, R, phi_set)
            if fast[0]:
                results.append(fast)
                continue
            lo, hi = math.log(RISE_MIN * R), math.log(R)
            best_here = evaluate(*args, math.exp(lo), phi_set)
            if best_here[0]:
                for _ in range(RISE_STEPS):
                    mid = evaluate(*args, math.exp(0.5 * (lo + hi)), phi_set)
                    if mid[0]:
                        lo, best_here = 0.5 * (lo + hi), mid
                    else:
                        hi = 0.5 * (lo + hi)
            results.append(best_here)
    within = [x for x in results if x[0]]
    reach = [x for x in results if math.isfinite(x[2])]
    if not reach:
        raise Failure(f"{problem.source}: controller: no candidate brings every log to speed within "
                      f"simulation.t_end_s = {problem.simulation.t_end:g} s; lengthen it or set controller.gains")
    best = min(within, key=lambda x: (x[2], x[1])) if within else min(reach, key=lambda x: (x[1], x[2]))
    law, trs = best[3], best[4]

    notes, open_loop, shortest = [], {}, None
    nominal = _attempt(lambda: optimise(problem), "the nominal optimal start", notes)
    if nominal is not None:
        law_nominal = nominal.solution.profile().increment_of(problem.params)
        open_loop["open_loop_optimal"] = (play_scenarios(problem, law_nominal, nominal.T) if problem.scenarios
                                          else [nominal.trajectory])
        rob = _attempt(lambda: robust_start(problem)[1], "the robust start", notes) if problem.scenarios else None
        if rob is not None:
            open_loop["open_loop_robust"] = play_scenarios(problem, rob.profile(), rob.T)
            shortest = shortest_robust(problem, cap, rob)
    comparison = []
    for k, ((label, system), tr) in enumerate(zip(systems, trs)):
        own = nominal if system is problem else _attempt(lambda: optimise(system), f"{label}: its own optimal start",
                                                        notes)
        row = {"scenario": label} | ({"oracle": _open_loop(own.trajectory, system)} if own is not None else {})
        row.update({kind: _open_loop(played[k], system) for kind, played in open_loop.items()})
        row["feedback"] = _figures(tr)
        comparison.append(row)
    return TuneResult(problem=problem, law=law, loops=[(label, tr) for (label, _), tr in zip(systems, trs)],
                      candidates=candidates, comparison=comparison,
                      grid=grid_check(problem, law, trs) if problem.scenarios else None, notes=notes,
                      shortest_robust=shortest)


def shortest_robust(problem, cap: float, first) -> dict:
    """The shortest open-loop robust start whose worst weighted overload over the scenarios stays within the cap:
    robust starts at T_s * ``ROBUST_STEP``^k, each from the previous one's rates stretched to its T, until one is
    within the cap, the robust NLP fails, or T passes ``ROBUST_T_MAX`` times T_s. A failure leaves a bracket: the
    longest T solved is over the cap, so the shortest start is longer (over the box as well, since the scenarios
    are points of it). ``first``: the robust start at T_s."""
    N, T0 = problem.start.N, problem.start.T
    T, sol, steps, failed = T0, first, [[T0, first.objective]], None
    while sol.objective > cap and T * ROBUST_STEP <= ROBUST_T_MAX * T0 * (1 + 1e-9):
        T_next = T * ROBUST_STEP
        try:
            sol_next = robust_start(problem, T_next, rates=sol.starts[0].rate[:N] * T / T_next)[1]
        except Failure as e:
            failed = {"T_s": T_next, "error": str(e)}
            break
        T, sol = T_next, sol_next
        steps.append([T, sol.objective])
    out = {"cap": cap, "steps_T_s_objective": steps, "failed": failed, "within_cap": sol.objective <= cap,
           "T_s": T if sol.objective <= cap else None, "longer_than_T_s": None if sol.objective <= cap else T}
    if sol.objective <= cap:
        played = play_scenarios(problem, sol.profile(), T)
        out["worst_time_to_speed_s"] = max(_open_loop(tr, sc.problem)["time_to_speed_s"]
                                           for tr, sc in zip(played, problem.scenarios))
    return out


def _attempt(solve, what: str, notes: list):
    """``solve()``, or None with a note where it fails (a start infeasible at T_s, say): the comparison leaves
    that start out and says why."""
    try:
        return solve()
    except Failure as e:
        notes.append(f"{what} is left out of the comparison: {e}")
        return None


def _open_loop(tr, system) -> dict:
    return {**{n: tr.overload(n) for n in LOADS},
            "time_to_speed_s": closed_loop.settled_time(tr.t, tr["log_speed_m_s"], system.params.steady["log_speed_m_s"])}


def grid_check(problem, law, trs) -> dict:
    """The tuned ``law`` in the closed loop on the dense grid over the scenarios' box (``scenarios.box_grid``),
    against its worst weighted overload over the scenarios' loops ``trs``. Each grid loop runs 1.5 times as long
    as the longest scenario loop (to the hand-over and the settle window), at most ``simulation.t_end_s``."""
    shape, cases = box_grid(problem)
    base = problem.with_overrides({"scenarios": None})
    ps = [base.with_overrides(case).params for case in cases]
    sim = problem.simulation
    t_end = min(sim.t_end, 1.5 * max(tr.t[-1] for tr in trs))
    over, errors = overloads(FeedbackLaw(law, problem.controller),
                             SimulationSettings(t_end=t_end, dt_out=sim.dt_out, rtol=sim.rtol, atol=sim.atol), ps)
    w = problem.start.weights
    weighted = np.max([w[n] * over[n] for n in LOADS if w.get(n, 0) > 0], axis=0)
    worst = int(np.nanargmax(weighted))
    scenario_worst = max(_weighted(problem, tr) for tr in trs)
    return {"points": len(cases), "shape": list(shape), "failed_points": sum(e is not None for e in errors),
            "worst_overload": {n: float(np.nanmax(over[n])) for n in LOADS},
            "worst_weighted": float(weighted[worst]), "worst_point": cases[worst],
            "excess_percent": 100.0 * (float(weighted[worst]) / scenario_worst - 1.0)}
