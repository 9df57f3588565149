"""Command line: ``softstart simulate|run PROBLEM.yaml [--out DIR]``.

Exit codes: 0 done, 2 bad input (one line on stderr, nothing written),
3 the optimal start is infeasible, 4 the solver failed otherwise.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import sys
from pathlib import Path

from . import __version__
from .drives import AbruptStart
from .plots import paper_figures
from .problem import ProblemError, load
from .reports import problem_block, table1, timeseries_csv, to_json
from .simulation import Simulator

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
    target.parent.mkdir(parents=True, exist_ok=True)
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


def baseline(problem):
    """Simulate the abrupt start of ``problem``; returns the trajectory."""
    return Simulator(problem.params, AbruptStart(), problem.simulation).run()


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


COMMANDS = {"simulate": cmd_simulate}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="softstart", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"softstart {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    helps = {"simulate": "abrupt-start baseline and the paper's Table 1 beside ours"}
    for name, text in helps.items():
        sp = sub.add_parser(name, help=text)
        sp.add_argument("problem", help="problem file (YAML)")
        sp.add_argument("--out", help="results folder (default: results/<problem name>)")
    args = parser.parse_args(argv)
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
