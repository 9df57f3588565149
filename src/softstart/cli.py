"""Command line: ``softstart simulate|run|pareto PROBLEM.yaml [--out DIR]``.

The CLI parses, delegates to the studies, maps failures to exit codes and
handles signals. Exit codes: 0 done, 2 bad input (one line on stderr, nothing
written), 3 infeasible, 4 a numerical failure. SOFTSTART_DEBUG=1 shows the
traceback of a numerical failure instead.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import signal
import sys
from pathlib import Path

import numpy as np

from . import __version__
from .errors import EXIT_BAD_INPUT, EXIT_SOLVER, Failure
from .problem import ProblemError, load
from .simulation import IntegrationFailed


@contextlib.contextmanager
def quiet_numerics():
    """Keep CasADi's and CVODES's own console chatter out of the output; a failure
    is reported in one line of ours instead."""
    sink = io.StringIO()
    with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
        yield sink


def _terminate(signum, frame):
    raise KeyboardInterrupt  # unwind, so that partial results are removed


def _overloads(block: dict, names=("drive_torque_Nm", "rope_tension_N", "boom_force_N")) -> str:
    return ", ".join(f"{n} {block['overload'][n]:.4f}" for n in names)


def cmd_simulate(problem, out: Path) -> None:
    with quiet_numerics():
        result = problem.simulate("abrupt")
    result.write(out)
    print(f"baseline (abrupt start): overload {_overloads(result.summary())} (peak over exact steady); "
          f"results in {out}")


def cmd_run(problem, out: Path) -> None:
    from .studies.run import run
    with quiet_numerics():
        result = run(problem)
    for note in result.optimal.refinements:
        print(f"softstart: WARNING: {note}", file=sys.stderr)
    result.write(out)
    o = result.optimal.summary()
    print(f"baseline (abrupt start): overload {_overloads(result.baseline.summary())}; results in {out}")
    print(f"optimal start in {o['start_time_s']:.4g} s: overload {_overloads(o)} (verified); gap to the lower "
          f"bound {o['gap_percent']['rope_tension_N']:+.2f}% (rope); Ipopt {o['solver']['status']}, "
          f"{o['solver']['iterations']} iterations")
    t = result.timings()
    print(f"timings: optimal start {t['optimal']['build_s']:.3f} s build + {t['optimal']['solve_s']:.3f} s Ipopt; "
          f"breakpoint table {t['breakpoints']['solve_s']:.3f} s Ipopt")


def cmd_pareto(problem, out: Path) -> None:
    from .studies.pareto import pareto
    with quiet_numerics():
        result = pareto(problem)
    result.write(out)
    tab = result.table()
    gaps = result.summary()["max_gap_percent"]
    print(f"Pareto front: {len(result.points)} verified min-max starts from {tab['start_time_s'][0]:g} to "
          f"{tab['start_time_s'][-1]:g} s; rope overload {tab['rope_overload'][0]:.4f} to "
          f"{tab['rope_overload'][-1]:.4f}; largest gap to the lower bound "
          + ", ".join(f"{v:+.2f}% for {k.replace('_', ' ')}" for k, v in gaps.items() if v is not None)
          + f"; results in {out}")
    print(f"timings: {tab['seconds'].sum():.3f} s for the front (solves and verification), median "
          f"{float(np.median(tab['iterations'])):g} Ipopt iterations a point")


COMMANDS = {"simulate": (cmd_simulate, "abrupt-start baseline and the paper's Table 1 beside ours"),
            "run": (cmd_run, "baseline, optimal start, verification, export and comparison"),
            "pareto": (cmd_pareto, "the Pareto front: verified min-max overload against start time")}
#: default results folder below results/<problem name>/ (run and simulate keep it when they rewrite)
SUBFOLDER = {"pareto": "pareto"}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="softstart", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"softstart {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (_, text) in COMMANDS.items():
        sp = sub.add_parser(name, help=text)
        sp.add_argument("problem", help="problem file (YAML)")
        sp.add_argument("--out", help="results folder (default: results/<problem name>)")
    args = parser.parse_args(argv)
    import matplotlib
    matplotlib.use("Agg")  # the CLI only writes files
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        problem = load(args.problem)
        out = Path(args.out) if args.out else Path("results") / problem.name / SUBFOLDER.get(args.command, "")
        COMMANDS[args.command][0](problem, out)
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
