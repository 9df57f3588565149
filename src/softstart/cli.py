"""Command line: ``softstart simulate|run|pareto|compare|modes|robust|map|fit PROBLEM.yaml``, ``softstart sweep
SWEEP.yaml``, ``softstart report DIR``, ``softstart compile [PROBLEM.yaml]``.

The CLI parses, delegates to the studies, maps failures to exit codes and
handles signals. Exit codes: 0 done, 2 bad input (one line on stderr, nothing
written), 3 infeasible, 4 a numerical failure, 130 interrupted (SIGINT, Ctrl-C)
and 143 stopped (SIGTERM), the previous results left in place (``interrupts``).
SOFTSTART_DEBUG=1 shows the traceback of a numerical failure instead.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from . import interrupts
from ._version import __version__
from .errors import EXIT_BAD_INPUT, EXIT_SOLVER, Failure

# The command's own modules (problem, solvers, studies, numpy, matplotlib) load inside ``main``, after the
# signal handlers are in place: a Ctrl-C while they load is an interrupt like any other.


def _quiet():
    """The numerics' own chatter kept off the terminal (``console.quiet_numerics``)."""
    from .console import quiet_numerics
    return quiet_numerics()


def _overloads(block: dict, names=("drive_torque_Nm", "rope_tension_N", "boom_force_N")) -> str:
    return ", ".join(f"{n} {block['overload'][n]:.4f}" for n in names)


def cmd_simulate(problem, out: Path, law: str = "abrupt", T: float | None = None) -> None:
    with _quiet():
        result = problem.simulate(law, T=T)
    result.write(out)
    what = "baseline (abrupt start)" if law == "abrupt" else f"law {law} ({result.law.describe()})"
    print(f"{what}: overload {_overloads(result.summary())} (peak over exact steady); results in {out}")


def cmd_compare(problem, out: Path) -> None:
    from .comparison import compare
    with _quiet():
        result = compare(problem)
    result.write(out)
    for line in result.warnings():
        print(f"softstart: WARNING: {line}", file=sys.stderr)
    for r in result.rows():
        ttc = "never within 30 s" if r["time_to_cap_s"] is None else f"{r['time_to_cap_s']:.4g} s to the caps"
        if r["error"]:
            print(f"{r['law']:12s} failed (see comparison.csv)  {ttc}")
            continue
        print(f"{r['law']:12s} rope {r['rope_overload']:.4f}  boom {r['boom_overload']:.4f}  "
              f"torque {r['torque_overload']:.4f}  {ttc}")
    print(f"results in {out}")


def cmd_modes(problem, out: Path | None) -> None:
    from .modes import modes
    block = modes(problem.params)
    for which in ("torque_held", "characteristic"):
        print(f"linearised with the {which.replace('_', ' ')}:")
        for m in block[which]:
            if m["kind"] == "oscillatory":
                print(f"  {m['dominant']:28s} omega_n {m['omega_n_rad_s']:9.4f} rad/s  f_n {m['f_n_Hz']:8.4f} Hz  "
                      f"zeta {m['damping_ratio']:.4f}")
            elif m["kind"] == "real":
                print(f"  {m['dominant']:28s} real pole {m['pole_per_s']:.4g} 1/s (time constant "
                      f"{m['time_constant_s']:.4g} s)")
            else:
                print(f"  {m['dominant']:28s} rigid-body mode")


def cmd_run_slack(problem, out: Path) -> None:
    from .studies.run import run_slack
    with _quiet():
        result = run_slack(problem)
    for note in result.optimal.refinements:
        print(f"softstart: WARNING: {note}", file=sys.stderr)
    result.write(out)
    o = result.optimal.summary()
    print(f"baseline (abrupt start, exact switching): overload {_overloads(result.baseline.summary())}; results in {out}")
    print(f"optimal start in {o['start_time_s']:.4g} s through " + ", ".join(
        f"{q['phase']} {q['duration_s']:.4g} s" for q in o["phases"]) + f": overload {_overloads(o)} (verified); "
          f"gap to the acceleration phase's lower bound {o['gap_percent']['rope_tension_N']:+.2f}% (rope); Ipopt "
          f"{o['solver']['status']}, {o['solver']['iterations']} iterations")
    for name, block in result.exports().items():
        if "playback_failed" in block:
            print(f"softstart: WARNING: {name} ({block['points']} points) not exported: its playback failed: "
                  f"{block['playback_failed']}", file=sys.stderr)
    print(f"timings: optimal start {result.timings()['optimal']['solve_s']:.3f} s Ipopt")


def cmd_run(problem, out: Path) -> None:
    if problem.params.hybrid:
        return cmd_run_slack(problem, out)
    from .studies.run import run
    with _quiet():
        result = run(problem)
    for note in list(result.optimal.refinements) + result.warnings():
        print(f"softstart: WARNING: {note}", file=sys.stderr)
    result.write(out)
    o = result.optimal.summary()
    print(f"baseline (abrupt start): overload {_overloads(result.baseline.summary())}; results in {out}")
    print(f"optimal start in {o['start_time_s']:.4g} s: overload {_overloads(o)} (verified); gap to the lower "
          f"bound {o['gap_percent']['rope_tension_N']:+.2f}% (rope); Ipopt {o['solver']['status']}, "
          f"{o['solver']['iterations']} iterations")
    t = result.timings()
    print(f"timings: optimal start {t['optimal']['build_s']:.3f} s build + {t['optimal']['solve_s']:.3f} s Ipopt"
          + (f"; breakpoint table {t['breakpoints']['solve_s']:.3f} s Ipopt" if "breakpoints" in t else ""))


def cmd_pareto(problem, out: Path) -> None:
    import numpy as np

    from .studies.pareto import pareto
    with _quiet():
        result = pareto(problem)
    result.write(out)
    tab = result.table()
    gaps = result.summary()["max_gap_percent"]
    print(f"Pareto front: {len(result.points)} start times from {tab['start_time_s'][0]:g} to "
          f"{tab['start_time_s'][-1]:g} s; verified rope overload {np.nanmax(tab['rope_overload']):.4f} to "
          f"{np.nanmin(tab['rope_overload']):.4f}; largest gap to the lower bound "
          + ", ".join(f"{v:+.2f}% for {k.replace('_', ' ')}" for k, v in gaps.items() if v is not None)
          + f"; results in {out}")
    bad = result.summary()["infeasible_start_times_s"]
    if bad:
        print(f"no start within the caps at {len(bad)} start time(s) from {min(bad):g} to {max(bad):g} s: "
              "empty rows in pareto.csv")
    print(f"timings: {tab['seconds'].sum():.3f} s for the front (solves and verification), median "
          f"{float(np.median(tab['iterations'][tab['iterations'] > 0])):g} Ipopt iterations a point")


def _written(study, problem, out: Path, warnings):
    """``study(problem)`` run quietly, each of ``warnings(result)`` on stderr, the result written to ``out``."""
    with _quiet():
        result = study(problem)
    for note in warnings(result):
        print(f"softstart: WARNING: {note}", file=sys.stderr)
    result.write(out)
    return result


def cmd_robust(problem, out: Path) -> None:
    from .studies.robust import robust
    result = _written(robust, problem, out, lambda r: r.refinements)
    s = result.summary()
    w, pen = s["worst_weighted_overload"], s["nominal_penalty_percent"]
    print(f"robust start in {s['start_time_s']:.4g} s over {len(s['scenarios'])} scenarios: worst weighted overload "
          f"{w['robust']:.4f} (nominal optimal profile: {w['optimal']:.4f}); on the nominal problem rope "
          f"{pen['rope_tension_N']:+.1f} %, boom {pen['boom_force_N']:+.1f} % against its optimum; Ipopt "
          f"{s['solver']['status']}, {s['solver']['iterations']} iterations; results in {out}")
    t = result.timings()
    print(f"timings: robust start {t['robust_build_s']:.3f} s build + {t['robust_solve_s']:.3f} s Ipopt")


def cmd_map(problem, out: Path, x: str, y: str, laws: str | None) -> None:
    from .studies.maps import parse_axis, robustness_map
    ax, ay = parse_axis(problem.source, "--x", x), parse_axis(problem.source, "--y", y)
    names = None if laws is None else [n.strip() for n in laws.split(",") if n.strip()]
    t0 = time.perf_counter()
    with _quiet():
        result = robustness_map(problem, ax, ay, names)
    seconds = time.perf_counter() - t0
    result.write(out)
    s = result.summary()
    for name, w in s["worst_overload"].items():
        print(f"{name:12s} worst over the map: rope {w['rope_tension_N']:.4f}  boom {w['boom_force_N']:.4f}  "
              f"torque {w['drive_torque_Nm']:.4f}")
    if s["failed_points"]:
        print(f"{s['failed_points']} point(s) could not be evaluated: see the error column of map.csv")
    print(f"{len(ax.values) * len(ay.values)} points; results in {out}")
    print(f"timings: {seconds:.3f} s for the map (profiles included)")


def cmd_fit(problem, out: Path) -> None:
    from .studies.fit import fit
    result = _written(fit, problem, out, lambda r: r.warnings())
    s = result.summary()
    print(f"fit on {len(result.records)} record(s), driven by {s['input']}: Ipopt {s['status']}, {s['iterations']} "
          f"iterations ({result.solver['hessian']} Hessian); results in {out}")
    for label, e in zip(result.labels(), (result.entry(k) for k in range(len(result.unknowns)))):
        ci = (f"95 % [{e['ci95_low']:.6g}, {e['ci95_high']:.6g}]" if e["identifiable"] else "not identifiable")
        print(f"  {label:28s} {e['estimate']:.6g} {e['unit']:6s} {ci}  (guess {e['guess']:.6g})")
    print(f"timings: {result.timings()['build_s']:.3f} s build + {result.timings()['solve_s']:.3f} s Ipopt")


def cmd_tune(problem, out: Path) -> None:
    from .studies.tune import tune
    result = _written(tune, problem, out, lambda r: r.notes)
    s = result.summary()
    g = ", ".join(f"{k} = {v:.4g}" for k, v in s["gains"].items())
    print(f"feedback start {s['law']}: {g}; the cap phi = {s['phi']:.4f}; worst "
          f"weighted overload in the loop {s['worst_weighted_overload']:.4f}, worst time to speed "
          f"{max(r['time_to_speed_s'] for r in s['closed_loop']):.3f} s over {len(s['closed_loop'])} scenario(s) "
          f"({len(s['candidates'])} candidates tried); results in {out}")
    solve = result.loops[0][1].solve_time_ms()
    if solve is not None:
        print(f"timings: the controller's solve per cycle on the nominal log: median {solve['median']:.2f} ms, p99 "
              f"{solve['p99']:.2f} ms, max {solve['max']:.2f} ms (the cycle: {s['cycle_s'] * 1e3:g} ms)")


def cmd_compile(problem) -> None:
    from .studies.run import warm_cache
    s = warm_cache(problem)
    print(f"compiled {s['built']} block(s) in {s['seconds']:.1f} s"
          + (f" ({s['failed']} did not compile and stay in the virtual machine)" if s["failed"] else "")
          + f"; the cache {s['cache']} holds {s['cache_MB']:.1f} MB")


def cmd_report(folder: str) -> None:
    from .htmlreport import write
    print(f"report in {write(Path(folder))}")


def cmd_sweep(path: str, out: str | None, dask: str | None, workers: int) -> None:

    from .studies.sweep import load_sweep, run_sweep
    sweep = load_sweep(path)
    out = Path(out) if out else Path("results") / "sweeps" / sweep.name
    t0 = time.perf_counter()
    result = run_sweep(sweep, out, workers=workers, dask=dask)
    seconds = time.perf_counter() - t0
    result.write(out)
    s = result.summary()
    print(f"sweep of {s['points']} points ({sweep.study}{' ' + sweep.law if sweep.study == 'simulate' else ''}): "
          f"{result.computed} computed, {s['points'] - result.computed} from the journal, {s['failed_points']} "
          f"failed; results in {out}")
    print(f"timings: {seconds:.3f} s for the sweep")


COMMANDS = {"simulate": (cmd_simulate, "abrupt-start baseline and Table 1, or any law with --law"),
            "run": (cmd_run, "baseline, optimal start, verification, export and comparison of every law"),
            "pareto": (cmd_pareto, "the Pareto front: verified min-max overload against start time"),
            "compare": (cmd_compare, "every start-up law at the same T, and the start time each needs for the caps"),
            "modes": (cmd_modes, "natural frequencies, damping and mode shapes about the steady state"),
            "robust": (cmd_robust, "one profile for every scenario: min-max of the worst weighted overload"),
            "map": (cmd_map, "overloads of profiles over a 2-D grid of two key paths (--x, --y)"),
            "fit": (cmd_fit, "calibrate the model's parameters on measured starts (the fit: section), with 95 % intervals"),
            "tune": (cmd_tune, "a feedback start's gains by min-max over the scenarios in the closed loop (the controller: "
                     "section), exported as CasADi, C and IEC 61131-3")}
#: default results folder below results/<problem name>/ (run and simulate keep them when they rewrite)
SUBFOLDER = {"pareto": "pareto", "compare": "compare", "robust": "robust", "map": "map", "fit": "fit", "tune": "tune"}


def _source(args) -> str:
    return getattr(args, "problem", None) or getattr(args, "sweep", None) or getattr(args, "folder", "softstart")


def check_start_time(problem, T):
    """``--T``: a positive start time within the optimiser's range, else a one-line error."""
    from .problem import ProblemError
    from .settings import MAX_START_S
    if T is not None and not (0 < T <= MAX_START_S):
        raise ProblemError(problem.source, "--T", f"a start time in (0, {MAX_START_S:g}] s", T)
    return T


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="softstart", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"softstart {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (_, text) in COMMANDS.items():
        sp = sub.add_parser(name, help=text.replace("%", "%%"))  # argparse formats help with %
        sp.add_argument("problem", help="problem file (YAML)")
        if name != "modes":
            sp.add_argument("--out", help="results folder (default: results/<problem name>)")
        if name == "simulate":
            sp.add_argument("--law", default="abrupt", help="a start-up law of the registry (default: abrupt)")
            sp.add_argument("--T", type=float, default=None, dest="T",
                            help="start time for the law [s] (default: start.T_s)")
        if name == "map":
            sp.add_argument("--x", required=True, help="KEY:LO:HI:N, e.g. log.m_kg:300:2500:20")
            sp.add_argument("--y", required=True, help="KEY:LO:HI:N, e.g. log.f0:0.3:0.9:20")
            sp.add_argument("--laws", default=None,
                            help="comma-separated laws (default: optimal, and robust with scenarios)")
    sp = sub.add_parser("compile", help="warm the compile cache: build the blocks that earlier commands (or a "
                        "run of PROBLEM, its results discarded) ran in CasADi's virtual machine")
    sp.add_argument("problem", nargs="?", default=None, help="problem file (YAML) to run first (optional)")
    sp = sub.add_parser("report", help="rebuild report.html of a results folder from its files")
    sp.add_argument("folder", help="a results folder that softstart wrote")
    sp = sub.add_parser("sweep", help="a grid or list of overrides of a base problem, simulated or optimised")
    sp.add_argument("sweep", help="sweep file (YAML)")
    sp.add_argument("--out", help="results folder (default: results/sweeps/<sweep name>)")
    sp.add_argument("--dask", default=None, help="address of a Dask scheduler (default: local processes)")
    sp.add_argument("--workers", type=int, default=2, help="local worker processes (default: 2)")
    args = parser.parse_args(argv)
    with interrupts.job() as began:
        try:
            code = _dispatch(args, began)
            interrupts.check()  # one that a library swallowed, and that no later check met
            return code
        except BaseException as e:  # unwound: partial results removed, the previous ones in place
            stop = interrupts.of(e, began)
            if stop is None:
                raise
            print(f"softstart: interrupted ({stop}); previous results left untouched", file=sys.stderr)
            return stop.exit_code


def _dispatch(args, began: float) -> int:
    """Run the command; failures as exit codes, unless the user interrupted the job since ``began``
    (``time.monotonic()``): CasADi can take an interrupt for a failure."""
    from .problem import ProblemError, load
    from .simulation import IntegrationFailed
    try:
        if args.command == "report":
            cmd_report(args.folder)
            return 0
        if args.command == "compile":
            cmd_compile(None if args.problem is None else load(args.problem))
            return 0
        if args.command == "sweep":
            if args.workers < 1:
                raise ProblemError(args.sweep, "--workers", "a positive number of processes", args.workers)
            cmd_sweep(args.sweep, args.out, args.dask, args.workers)
            return 0
        problem = load(args.problem)
        if args.command == "modes":
            cmd_modes(problem, None)
            return 0
        out = Path(args.out) if args.out else Path("results") / problem.name / SUBFOLDER.get(args.command, "")
        if args.command == "simulate":
            if args.law != "abrupt" and not args.out:
                out = Path("results") / problem.name / f"law_{args.law}"
            cmd_simulate(problem, out, args.law, check_start_time(problem, args.T))
        elif args.command == "map":
            cmd_map(problem, out, args.x, args.y, args.laws)
        else:
            COMMANDS[args.command][0](problem, out)
    except ProblemError as e:
        interrupts.since(began)
        print(f"softstart: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Failure as e:
        interrupts.since(began)
        print(f"softstart: error: {e}", file=sys.stderr)
        return e.code
    except IntegrationFailed as e:
        interrupts.since(began)
        print(f"softstart: error: {_source(args)}: the simulation failed: {e}", file=sys.stderr)
        return EXIT_SOLVER
    except RuntimeError as e:  # CasADi: an integrator or solver that gave up
        interrupts.since(began)
        if os.environ.get("SOFTSTART_DEBUG"):
            raise
        first = " ".join(str(e).split())[:300]
        print(f"softstart: error: {_source(args)}: the numerical solution failed ({first}); check the "
              "problem's parameters and simulation tolerances", file=sys.stderr)
        return EXIT_SOLVER
    except BrokenPipeError:  # stdout's reader left (softstart run ... | head): every file was written before
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # the last flush goes nowhere
        return 0
    except OSError as e:
        interrupts.since(began)
        print(f"softstart: error: cannot write results: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return 0


def command() -> None:
    """The ``softstart`` command: ``main()``, then at once the exit with its code. The job is complete when
    ``main`` returns (its folders written atomically, its worker processes stopped); the interpreter's teardown
    of the CasADi objects would take another 0.3 s, and an interrupt meanwhile would end a finished job by its
    signal."""
    code = main()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass  # a closed pipe: nothing more can reach it
    os._exit(code)


if __name__ == "__main__":
    command()
