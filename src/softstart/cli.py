"""Command line: ``softstart simulate|run PROBLEM.yaml [--out DIR]``.

Exit codes: 0 done, 2 bad input (one line on stderr, nothing written),
3 the optimal start is infeasible, 4 the solver failed otherwise.
SOFTSTART_DEBUG=1 shows the traceback of a numerical failure instead.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import signal
import shutil
import sys
from dataclasses import replace
from pathlib import Path

from . import __version__
from .drives import AbruptStart, LinearRamp
from .optimisation import (VERIFY_TOL, SolverFailed, StartInfeasible, StartProblem, lower_bound, solve_start,
                           verify_settings)
from .plots import overlay_figures, paper_figures
from .problem import ProblemError, load
from .reports import (breakpoints_csv, comparison, problem_block, profile_csv, table1, timeseries_csv,
                      to_json)
from .simulation import LOADS, IntegrationFailed, simulate

EXIT_BAD_INPUT, EXIT_INFEASIBLE, EXIT_SOLVER = 2, 3, 4


class Failure(Exception):
    """A run that cannot produce results; ``code`` is the exit code."""

    def __init__(self, message: str, code: int):
        super().__init__(message)
        self.code = code


@contextlib.contextmanager
def atomic_dir(target: Path):
    """Yield a fresh folder beside ``target``; move it into place only on success."""
    target = Path(target)
    if target.exists() and not target.is_dir():
        raise Failure(f"{target}: --out: expected a folder, found a file", EXIT_BAD_INPUT)
    target.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale(target)
    tmp = target.parent / f".{target.name}.partial-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = target.parent / f".{target.name}.old-{os.getpid()}"
    if target.exists():
        target.rename(old)
    tmp.rename(target)
    shutil.rmtree(old, ignore_errors=True)


def _remove_stale(target: Path) -> None:
    """Remove partial folders that killed runs (SIGKILL, power loss) left beside ``target``."""
    for d in target.parent.glob(f".{target.name}.*-*"):
        kind, _, pid = d.name.rpartition("-")
        if not (kind.endswith(".partial") or kind.endswith(".old")) or not pid.isdigit():
            continue
        try:
            os.kill(int(pid), 0)
            continue  # its run is still going
        except ProcessLookupError:
            shutil.rmtree(d, ignore_errors=True)
        except PermissionError:
            continue


@contextlib.contextmanager
def quiet_numerics():
    """Keep CasADi's and CVODES's own console chatter out of the output; a failure
    is reported in one line of ours instead."""
    sink = io.StringIO()
    with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
        yield sink


def _terminate(signum, frame):
    raise KeyboardInterrupt  # unwind, so that partial results are removed


def baseline(problem):
    """Simulate the abrupt start of ``problem``; returns the trajectory."""
    return simulate(problem.params, AbruptStart.name, problem.simulation)


def write_baseline(problem, tr, out: Path) -> dict:
    """Write the baseline's CSV, figures and Table 1 into ``out``; return its summary block."""
    (out / "timeseries.csv").write_text(timeseries_csv(tr), encoding="utf-8")
    (out / "table1.md").write_text(table1(tr), encoding="utf-8")
    figures = paper_figures(tr, out)
    block = tr.summary()
    block["drive"] = AbruptStart().describe()
    block["figures"] = figures
    return block


def cmd_simulate(problem, out: Path) -> None:
    with quiet_numerics():
        tr = baseline(problem)
    with atomic_dir(out) as tmp:
        summary = {"softstart_version": __version__, "problem": problem_block(problem),
                   "baseline": write_baseline(problem, tr, tmp)}
        (tmp / "summary.json").write_text(to_json(summary), encoding="utf-8")
    print(_baseline_line(summary["baseline"], out))


def _baseline_line(b: dict, out: Path) -> str:
    ol = b["overload"]
    return (f"baseline (abrupt start): overload drive torque {ol['drive_torque_Nm']:.3f}, "
            f"rope tension {ol['rope_tension_N']:.3f}, boom force {ol['boom_force_N']:.3f} "
            f"(peak over exact steady); results in {out}")


def optimise(problem):
    """Optimal start, verified, and its breakpoint table; failures become ``Failure``."""
    p, st = problem.params, problem.start
    try:
        sol, tr = solve_start(p, st)
    except StartInfeasible:
        try:
            shortest = StartProblem(p, st).shortest_feasible()
        except (StartInfeasible, SolverFailed):
            raise Failure(f"{problem.source}: start: infeasible: no torque profile within the motor envelope "
                          f"and caps {st.caps or '{}'} reaches the steady state; relax start.caps or "
                          "start.torque_rate_max_Nm_s", EXIT_INFEASIBLE) from None
        raise Failure(f"{problem.source}: start.T_s: infeasible: T_s = {st.T:g} s is too short for the motor "
                      f"envelope{' and caps' if st.caps else ''}; the shortest feasible start is {shortest:.4g} s",
                      EXIT_INFEASIBLE) from None
    except SolverFailed as e:
        raise Failure(f"{problem.source}: start: Ipopt failed ({e.status}); try more intervals (start.N), "
                      "a longer start (start.T_s) or a looser torque_rate_max_Nm_s", EXIT_SOLVER) from None
    try:
        # the table is for the start just found: min-max at its T, within the same caps
        table, tr_table = solve_start(p, replace(st, objective="minmax", T=sol.T), knots=st.breakpoints,
                                      warm=sol)
    except (StartInfeasible, SolverFailed) as e:
        raise Failure(f"{problem.source}: start.breakpoints: no {st.breakpoints}-point table found ({e}); "
                      "try more breakpoints", EXIT_SOLVER) from None
    return sol, tr, table, tr_table


def optimal_block(sol, tr) -> dict:
    """The ``"optimal"`` summary block: like ``"baseline"``, plus the start's own figures."""
    p = sol.problem.p
    block = tr.summary()
    lb = lower_bound(p, sol.T)
    planned = sol.planned_overload()
    block.update({
        "drive": f"optimal torque profile ({sol.problem.settings.objective}), then motor characteristic",
        "objective": sol.problem.settings.objective,
        "start_time_s": sol.T,
        "lower_bound": lb,
        "gap_percent": {n: 100.0 * (block["overload"][n] / lb[n] - 1.0) for n in LOADS},
        "planned_overload": planned,
        "verified_window_s": float(tr.t[-1]),
        "verification": {
            "max_excess_percent": max(100.0 * (block["overload"][n] / planned[n] - 1.0) for n in LOADS),
            "within_tolerance": sol.verified_within_tolerance,
            "tolerance_percent": 100.0 * VERIFY_TOL,
            "refinements": sol.refinements},
        "solver": {"status": sol.status, "iterations": sol.iterations, "seconds": sol.solve_seconds,
                   "build_seconds": sol.build_seconds},
        "settings": {"N": sol.problem.settings.N, "M": sol.problem.settings.M,
                     "torque_min_Nm": sol.problem.settings.torque_min,
                     "torque_rate_max_Nm_s": sol.problem.settings.torque_rate_max,
                     "weights": sol.problem.settings.weights, "caps": sol.problem.settings.caps},
    })
    return block


def valve_ramp(problem, T: float):
    """The conventional start to compare with: the torque limit ramped linearly over T."""
    p = problem.params
    law = LinearRamp(T, p.r * p.S_initial, p.motor_drum_torque(0.0))
    return law, simulate(p, law, verify_settings(problem.start, T))


def cmd_run(problem, out: Path) -> None:
    with quiet_numerics():
        tr_base = baseline(problem)
        sol, tr, table, tr_table = optimise(problem)
        ramp, tr_ramp = valve_ramp(problem, sol.T)
    for note in sol.refinements:
        print(f"softstart: WARNING: {note}", file=sys.stderr)
    with atomic_dir(out) as tmp:
        summary = {"softstart_version": __version__, "problem": problem_block(problem),
                   "baseline": write_baseline(problem, tr_base, tmp), "optimal": optimal_block(sol, tr)}
        k_block = {"points": len(table.problem.knots), "t_s": [float(table.t[k]) for k in table.problem.knots],
                   "drum_torque_Nm": [float(table.torque[k]) for k in table.problem.knots],
                   "overload": {n: tr_table.overload(n) for n in LOADS},
                   "planned_overload": table.planned_overload(),
                   "solver": {"status": table.status, "iterations": table.iterations,
                              "seconds": table.solve_seconds}}
        summary["breakpoints"] = k_block
        summary["ramp"] = dict(tr_ramp.summary(), drive=ramp.describe())
        (tmp / "profile.csv").write_text(profile_csv(tr, sol.T, problem.start.export_period), encoding="utf-8")
        (tmp / "profile_breakpoints.csv").write_text(
            breakpoints_csv(problem.params, k_block["t_s"], k_block["drum_torque_Nm"]), encoding="utf-8")
        (tmp / "optimal_timeseries.csv").write_text(timeseries_csv(tr), encoding="utf-8")
        o = summary["optimal"]
        o["figures"] = overlay_figures({"abrupt start": tr_base, f"valve ramp over {sol.T:.3g} s": tr_ramp,
                                        "optimal": tr, f"{k_block['points']}-point table": tr_table}, tmp, sol.T,
                                       o["lower_bound"], o["gap_percent"], window=tr.t[-1])
        (tmp / "comparison.md").write_text(comparison(summary), encoding="utf-8")
        (tmp / "summary.json").write_text(to_json(summary), encoding="utf-8")
    print(_baseline_line(summary["baseline"], out))
    ol = o["overload"]
    print(f"optimal start in {sol.T:.4g} s: overload rope tension {ol['rope_tension_N']:.4f}, boom force "
          f"{ol['boom_force_N']:.4f}, drive torque {ol['drive_torque_Nm']:.4f} (verified); gap to the lower "
          f"bound {o['gap_percent']['rope_tension_N']:+.2f}% (rope); Ipopt {sol.status}, "
          f"{sol.iterations} iterations")


COMMANDS = {"simulate": cmd_simulate, "run": cmd_run}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="softstart", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"softstart {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    helps = {"simulate": "abrupt-start baseline and the paper's Table 1 beside ours",
             "run": "baseline, optimal start, verification, export and comparison"}
    for name, text in helps.items():
        sp = sub.add_parser(name, help=text)
        sp.add_argument("problem", help="problem file (YAML)")
        sp.add_argument("--out", help="results folder (default: results/<problem name>)")
    args = parser.parse_args(argv)
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        problem = load(args.problem)
        out = Path(args.out) if args.out else Path("results") / problem.name
        COMMANDS[args.command](problem, out)
    except ProblemError as e:
        print(f"softstart: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Failure as e:
        print(f"softstart: error: {e}", file=sys.stderr)
        return e.code
    except KeyboardInterrupt:
        print("softstart: interrupted; previous results left untouched", file=sys.stderr)
        return 130
    except IntegrationFailed as e:
        print(f"softstart: error: {args.problem}: the simulation failed: {e}", file=sys.stderr)
        return EXIT_SOLVER
    except RuntimeError as e:  # CasADi: an integrator or solver that gave up
        if os.environ.get("SOFTSTART_DEBUG"):
            raise
        first = " ".join(str(e).split())[:300]
        print(f"softstart: error: {args.problem}: the numerical solution failed ({first}); check the "
              "problem's parameters and simulation tolerances", file=sys.stderr)
        return EXIT_SOLVER
    except OSError as e:
        print(f"softstart: error: cannot write results: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    finally:
        signal.signal(signal.SIGTERM, previous)
    return 0


if __name__ == "__main__":
    sys.exit(main())
