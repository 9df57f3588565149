"""The random slack-crane campaign (issue 30): cranes drawn as ``tests/cranes.py`` does, each from a slack
unilateral rope with its log held by static friction and the rate limit at the paper's ratio, M(0) per 1.5 s
(``cranes.draw_slack_start``), run through ``softstart run`` as a user runs a file.

Each crane gives exit 0 or exit 3. Exit 0: every file a controller loads (profile.csv, the breakpoint tables,
the .st block) replays through ``replay.py`` within 0.5 % of the result's claims, and the rope overload lies
within 3 % of the acceleration phase's bound (the larger of the mean over the phase and the tension at
breakaway). The bound knows no rate limit: where the rope misses the 3 %, the start is solved again with the
rate limit ten times looser, as ``test_cranes.py`` does, and that start must be within 3 % of its own bound
(the rest of the gap is the valve's, not the optimiser's). At a shortest start, which rides the rate limit
throughout, that is the rule that applies. Exit 3: the message names the shortest feasible start and a T
just above it that solves; a run at that T gives exit 0 and holds the same claims, and a run 2 % shorter than
the shortest gives exit 3 again.

``python tests/test_slack_campaign.py [N]`` prints the first N cranes' outcomes (the README's pass rate).
"""

from __future__ import annotations

import contextlib
import io
import json
import re
import sys
from pathlib import Path

import pytest
import yaml
from cranes import gap_with_rate_x10, problem_file
from replay import crane, play, table_command
from test_replay import _check, _exports

import softstart
from softstart.cli import main

#: the cranes of the default suite: six whose start exists at their drawn T and that solve in seconds (5 to
#: 12 s each through ``check_crane``, beside another crane); the slow test runs the other 24 of the 30
DEFAULT = (0, 6, 21, 25, 27, 29)
CAMPAIGN = 30
SHORTEST = re.compile(r"the shortest feasible start is ([0-9.e+-]+) s, and a start of T_s = ([0-9.e+-]+) s solves"
                      r"(?: \(with start.M at least ([0-9]+) there\))?")


def _run(path: Path, out: Path) -> tuple[int, str]:
    """``softstart run PATH --out OUT``: (exit code, what it wrote on stderr)."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = main(["run", str(path), "--out", str(out)])
    return code, err.getvalue().strip()


def _holds_its_claims(path: Path, out: Path) -> dict:
    """Every controller file of the result replayed within 0.5 % of its claims; the rope within 3 % of the
    bound. Returns the optimum's figures."""
    s = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    k = crane(path)
    window = k["start"]["settle_window_s"]
    files = list(_exports(out, k))
    assert {"profile.csv", "profile_table.st"} <= {f[0] for f in files}
    for label, t, M, rate, claims in files:
        cmd, breaks = table_command(t, M, rate)
        _check(claims, play(k, t[-1] + window, command=cmd, breaks=breaks), f"{path.name}/{label}")
    rope = s["optimal"]["overload"]["rope_tension_N"]
    bound = s["optimal"]["lower_bound_acceleration"]["rope_tension_N"]
    assert bound * (1 - 1e-6) <= rope, (path.name, rope, bound)
    rate_limited = None
    if rope > 1.03 * bound:
        rate_limited = gap_with_rate_x10(path)
        assert rate_limited <= 3.0, (path.name, rope, bound, rate_limited)
    return {"T_s": s["optimal"]["start_time_s"], "rope": rope, "bound": bound,
            "gap_rate_x10_percent": rate_limited}


def check_crane(i: int, folder: Path) -> dict:
    """Crane ``i`` of the campaign, run, replayed and (if too short) run again at its shortest start."""
    path = problem_file(i, folder, slack="start", laws=["abrupt"])
    code, err = _run(path, folder / "out")
    assert code in (0, 3), (i, code, err)
    if code == 0:
        return dict(_holds_its_claims(path, folder / "out"), crane=i, exit=0)
    shortest = SHORTEST.search(err)
    assert shortest, (i, err)
    T_min, T = float(shortest.group(1)), float(shortest.group(2))
    d = yaml.safe_load(path.read_text(encoding="utf-8"))
    drawn = d["start"]["T_s"]
    assert drawn < T_min <= T <= 1.1 * T_min * (1 + 1e-3), (i, T_min, T, drawn)
    if shortest.group(3):  # a longer start needs more RK4 steps per interval, as the message says
        d["start"]["M"] = int(shortest.group(3))
    d["simulation"]["t_end_s"] = max(d["simulation"]["t_end_s"], T + d["start"]["settle_window_s"] + 1.0)
    for T_s, want in ((T, 0), (round(0.98 * T_min, 4), 3)):
        d["start"]["T_s"] = T_s
        again = folder / f"at_{want}.yaml"
        again.write_text(yaml.safe_dump(d, sort_keys=False), encoding="utf-8")
        code, err = _run(again, folder / f"out_{want}")
        assert code == want, (i, T_s, code, err)
    return dict(_holds_its_claims(folder / "at_0.yaml", folder / "out_0"), crane=i, exit=3, drawn_T_s=drawn)


def test_the_shortest_search_tries_the_same_starts_whatever_the_files_T_and_steps(tmp_path, monkeypatch):
    """The shortest search's min-max tries depend on the crane alone: a file at the T an exit 3 names, with
    start.M raised, tries the same T on the same RK4 steps as the file that was too short (drawn crane 5 found
    8.472 s where the first run had named 8.424 s, its search starting from its own T_s). The take-up start's T
    (crane 10's: 7.9 s, without its simulation) comes last where it is longer than the others."""
    from softstart import ocp, starts
    monkeypatch.setattr(starts, "take_up_time", lambda problem: 7.9)
    starts._SHORTEST.clear()
    path = problem_file(10, tmp_path, slack="start", laws=["abrupt"])
    first = softstart.Problem.from_yaml(path)
    rerun = first.with_overrides({"start.T_s": 4.1, "start.M": 9})
    calls = {}

    def phased(problem, T, take_up_first=False, last_resort=True):
        def solve(st, previous):
            calls[key].append((T, st.T, st.M, problem.start.T, problem.start.M, take_up_first, last_resort))
            raise ocp.SolverFailed("no", "Maximum_Iterations_Exceeded")
        return solve

    monkeypatch.setattr(starts, "_phased", phased)
    for key, problem in (("first", first), ("rerun", rerun)):
        calls[key] = []
        with pytest.raises(ocp.SolverFailed):
            starts.shortest_phased_start(problem, problem.start)
    assert calls["first"] == calls["rerun"]
    estimate = starts.shortest_estimate(first)
    Ts = [k * estimate for k in starts.SHORTEST_TRIES] + [starts.TAKE_UP_MARGIN * 7.9]
    assert [c[0] for c in calls["first"]] == pytest.approx(Ts)
    assert not any(c[-1] for c in calls["first"])  # no last resort within the search: it would recurse
    assert [c[-2] for c in calls["first"]] == [starts._long_take_up(first, T) for T in Ts]


def test_an_exit_3_names_the_first_T_above_the_shortest_at_which_a_start_converged(tmp_path, monkeypatch):
    """The exit-3 message names the shortest start and the first of RUN_MARGINS times it (rounded up to its
    printed digits) at which the min-max start converged from the shortest start, on the RK4 steps a file of
    that T needs; where none converged, it says so. The solves are stand-ins that fail at the first margin."""
    from types import SimpleNamespace

    from softstart import ocp, starts
    problem = softstart.Problem.from_yaml(problem_file(10, tmp_path, slack="start", laws=["abrupt"]))
    shortest = SimpleNamespace(T=4.0273, phases=("take_up", "tensioning", "acceleration"))
    monkeypatch.setattr(starts, "shortest_phased_start", lambda problem, st: shortest)
    tried = []

    def solve(self, x0):
        tried.append((self.T, self.st.M))
        if len(tried) == 1 or outcome == "none":
            raise ocp.SolverFailed("no", "Maximum_Iterations_Exceeded")
    def init(self, p, st, T, phases):
        self.T, self.st = T, st
    monkeypatch.setattr(ocp.PhasedTranscription, "__init__", init)
    monkeypatch.setattr(ocp.PhasedTranscription, "warm_from", lambda self, sol: None)
    monkeypatch.setattr(ocp.PhasedTranscription, "solve", solve)
    for outcome in ("second", "none"):
        tried.clear()
        err = str(starts._too_short_phased(problem, problem.start, failed=False))
        Ts = [starts._up(m * shortest.T) for m in starts.RUN_MARGINS]
        assert [T for T, _ in tried] == (Ts[:2] if outcome == "second" else Ts)
        assert all(M == max(problem.start.M, starts._steps_needed(problem, problem.start, T)) for T, M in tried)
        assert "the shortest feasible start is 4.028 s" in err
        if outcome == "second":
            m = SHORTEST.search(err)
            assert m and float(m.group(2)) == Ts[1] == 4.149, err
        else:
            assert not SHORTEST.search(err) and f"no min-max start up to {Ts[-1]:g} s converged" in err, err


@pytest.mark.parametrize("i", DEFAULT)
def test_drawn_slack_cranes(i, tmp_path):
    check_crane(i, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("i", [i for i in range(CAMPAIGN) if i not in DEFAULT])
def test_the_slack_crane_campaign(i, tmp_path):
    check_crane(i, tmp_path)


if __name__ == "__main__":
    import tempfile

    for i in range(int(sys.argv[1]) if len(sys.argv) > 1 else CAMPAIGN):
        with tempfile.TemporaryDirectory() as d:
            try:
                r = check_crane(i, Path(d))
                line = (f"crane {i}: pass, exit {r['exit']}, T = {r['T_s']:.3f} s, rope {r['rope']:.4f}, "
                        f"{100 * (r['rope'] / r['bound'] - 1):+.2f} % over its bound"
                        + (f" ({r['gap_rate_x10_percent']:+.3f} % with the rate limit x10)"
                           if r["gap_rate_x10_percent"] is not None else ""))
            except AssertionError as e:
                line = f"crane {i}: FAIL {str(e)[:200]}"
        print(line, flush=True)
