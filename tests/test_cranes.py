"""The random-crane campaign: ``softstart run`` on cranes drawn around the paper's (``cranes.py``), each checked
against the independent scipy model of ``replay.py``.

Each crane must give exit 0 with: the baseline within 1 % of the scipy model; the optimal start's profile.csv,
replayed by the scipy model, within 1 % of its claims; the rope within 3 % of the lower bound; every law row
present, or an error row with its reason. The lower bound (model-notes.md) ignores the valve's rate limit: where
a crane's optimum misses the 3 % and the rate limit binds, the start is solved again with the rate limit ten
times looser, and that start must be within 3 % (the rest of the gap is the valve's, not the optimiser's). Exit 3 is allowed only with the shortest feasible T in the message,
checked by solving at that T. The default suite runs ``DEFAULT`` cranes, ``-m slow`` ``SLOW`` more.
"""

import contextlib
import io
import json
import math
import re
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pytest
from cranes import ISSUE, gap_with_rate_x10, problem_file
from replay import crane, play, read_csv, table_command

DEFAULT, SLOW = 1, 47  # each crane is a whole run: the default suite keeps one and the issue crane (issue 16)
LOADS = ("rope_tension_N", "boom_force_N", "drive_torque_Nm")


def campaign_one(i: int, folder: str, laws=None) -> dict:
    """Run crane ``i`` through the CLI (``laws``: its comparison's laws, default every law) and check it; returns
    {"exit": code, "faults": [...], ...}."""
    from softstart import Problem
    from softstart.cli import main
    from softstart.drives import LAWS
    folder = Path(folder)
    path = problem_file(i, folder, laws=laws)
    out = folder / f"out_{path.stem}"
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(["run", str(path), "--out", str(out)])
    faults = []
    if code == 3:
        m = re.search(r"shortest feasible start is ([0-9.eE+-]+) s", err.getvalue())
        if not m:
            return {"exit": code, "faults": [f"exit 3 without the shortest feasible T: {err.getvalue()!r}"]}
        shortest = float(m.group(1))
        Problem.from_yaml(path).optimise(T=shortest * 1.001)  # the message's T (to its printed digits) solves
        return {"exit": code, "faults": faults, "shortest_s": shortest}
    if code != 0:
        return {"exit": code, "faults": [f"exit {code}: {err.getvalue().strip()}"]}
    s = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    k = crane(path)
    window = k["start"]["settle_window_s"]
    base = play(k, k["t_end"], command=lambda t: math.inf)  # the abrupt start: the characteristic from t = 0
    for n in LOADS:
        if abs(base[n] / s["baseline"]["overload"][n] - 1) > 0.01:
            faults.append(f"baseline {n}: scipy {base[n]:.4f}, softstart {s['baseline']['overload'][n]:.4f}")
    prof = read_csv(out / "profile.csv")
    cmd, breaks = table_command(prof["t_s"], prof["drum_torque_Nm"], k["start"]["torque_rate_max_Nm_s"])
    opt = play(k, prof["t_s"][-1] + window, command=cmd, breaks=breaks)
    for n in LOADS:
        if abs(opt[n] / s["optimal"]["overload"][n] - 1) > 0.01:
            faults.append(f"optimal {n}: scipy replay {opt[n]:.4f}, claimed {s['optimal']['overload'][n]:.4f}")
    gap = s["optimal"]["gap_percent"]["rope_tension_N"]
    rate_limited = None
    if gap > 3.0:
        rate_limited = gap_with_rate_x10(path)
        if rate_limited > 3.0:
            faults.append(f"rope {gap:+.2f}% above the lower bound ({rate_limited:+.2f}% with the rate limit x10)")
    rows = {r["law"]: r for r in _rows(out / "comparison.csv")}
    for name in laws or LAWS:
        r = rows.get(name)
        if r is None:
            faults.append(f"law {name}: no row")
        elif not r["error"] and r["rope_overload"] == "":
            faults.append(f"law {name}: neither overloads nor an error")
    return {"exit": code, "faults": faults, "gap_percent": gap, "gap_rate_x10_percent": rate_limited,
            "backwards_s": s["baseline"]["drum_backwards_s"],
            "errors": [r["law"] for r in rows.values() if r["error"]], "warnings": err.getvalue()}


def _rows(path: Path) -> list:
    import csv
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _campaign(cranes, folder: Path, laws=None) -> dict:
    with ProcessPoolExecutor(max_workers=2) as pool:  # two cores: two cranes at a time
        return dict(zip(cranes, pool.map(campaign_one, cranes, [str(folder)] * len(cranes),
                                         [laws] * len(cranes))))


#: the default suite's crane compares every law but the breakpoint table, whose search for the time to the caps
#: (a table NLP at every probe) is half of a run; the slow campaign compares every law on its cranes
DEFAULT_LAWS = ("abrupt", "linear", "s-curve", "exponential", "amplifier", "optimal", "zv", "zvd", "ei")


@pytest.fixture(scope="module")
def default_campaign(tmp_path_factory):
    return _campaign(list(range(DEFAULT)), tmp_path_factory.mktemp("cranes"), DEFAULT_LAWS)


@pytest.mark.parametrize("i", range(DEFAULT))
def test_random_crane(default_campaign, i):
    r = default_campaign[i]
    assert r["exit"] in (0, 3), r
    assert not r["faults"], r


@pytest.mark.slow  # issue 16's suite budget: the default suite keeps one drawn crane
def test_the_issue_crane_runs_with_every_law_row(tmp_path):
    """Issue 14's crane (stiffer rope, lighter and softer boom; 0.3 exited 4 on its amplifier row): exit 0,
    every law row present with its overloads, no warning."""
    r = _campaign([ISSUE], tmp_path)[ISSUE]
    assert r["exit"] == 0 and not r["faults"], r
    assert r["errors"] == [] and "WARNING" not in r["warnings"], r


@pytest.mark.slow
def test_random_crane_campaign(tmp_path):
    """SLOW more cranes; the pass rate must be 100 %."""
    results = _campaign(list(range(DEFAULT, DEFAULT + SLOW)), tmp_path)
    bad = {i: r for i, r in results.items() if r["exit"] not in (0, 3) or r["faults"]}
    assert not bad, bad


if __name__ == "__main__":  # python tests/test_cranes.py [N]: the campaign's table and pass rate, for the README
    import sys
    import tempfile
    n = int(sys.argv[1]) if len(sys.argv) > 1 else DEFAULT + SLOW
    with tempfile.TemporaryDirectory() as tmp:
        results = _campaign(list(range(n)), Path(tmp))
    ok = [i for i, r in results.items() if r["exit"] in (0, 3) and not r["faults"]]
    for i, r in results.items():
        x10 = r.get("gap_rate_x10_percent")
        print(f"crane {i:2d}: exit {r['exit']}, rope gap to bound {r.get('gap_percent', float('nan')):+.2f}%"
              + (f" ({x10:+.2f}% with the rate limit x10)" if x10 is not None else "") + ", "
              f"baseline drum backwards {r.get('backwards_s', float('nan')):.3g} s, failed law rows "
              f"{r.get('errors') or 'none'}" + (f", faults {r['faults']}" if r["faults"] else ""))
    gaps = [r["gap_percent"] for r in results.values() if "gap_percent" in r]
    back = sum(1 for r in results.values() if r.get("backwards_s", 0) > 0)
    limited = sum(1 for r in results.values() if r.get("gap_rate_x10_percent") is not None)
    print(f"{len(ok)} of {n} cranes pass ({100 * len(ok) / n:.0f} %); exit 3: "
          f"{sum(r['exit'] == 3 for r in results.values())}; largest rope gap {max(gaps):+.2f}%, over 3 % where the "
          f"rate limit binds: {limited}; baselines driving the drum backwards: {back}")
