"""The random slack-crane campaign (issue 30): cranes drawn as ``tests/cranes.py`` does, each from a slack
unilateral rope with its log held by static friction and the rate limit at the paper's ratio, M(0) per 1.5 s
(``cranes.draw_slack_start``), run through ``softstart run`` as a user runs a file.

Each crane gives exit 0 or exit 3. Exit 0: every file a controller loads (profile.csv, the breakpoint tables,
the .st block) replays through ``replay.py`` within 0.5 % of the result's claims, and the rope overload lies
within 3 % of the acceleration phase's bound (the larger of the mean over the phase and the tension at
breakaway). The bound knows no rate limit: where the rope misses the 3 %, the start is solved again with the
rate limit ten times looser, as ``test_cranes.py`` does, and that start must be within 3 % of its own bound
(the rest of the gap is the valve's, not the optimiser's). At a shortest start, which rides the rate limit
throughout, that is the rule that applies. Exit 3: the message names the shortest feasible start; a run at
that T gives exit 0 and holds the same claims, and a run 2 % shorter gives exit 3 again.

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

#: the crane of the default suite: crane 0, whose start exists at its drawn T (1.75 s; crane 6, 2.06 s, is the
#: other of the first ten that does; each takes 7 s of the 2-minute budget); the slow test runs 30
DEFAULT = (0,)
CAMPAIGN = 30
SHORTEST = re.compile(r"the shortest feasible start is ([0-9.e+-]+) s(?: \(with start.M at least ([0-9]+) there\))?")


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
    T = float(shortest.group(1))
    d = yaml.safe_load(path.read_text(encoding="utf-8"))
    drawn = d["start"]["T_s"]
    assert T > drawn, (i, T, drawn)
    if shortest.group(2):  # a longer start needs more RK4 steps per interval, as the message says
        d["start"]["M"] = int(shortest.group(2))
    d["simulation"]["t_end_s"] = max(d["simulation"]["t_end_s"], T + d["start"]["settle_window_s"] + 1.0)
    for T_s, want in ((T, 0), (round(0.98 * T, 4), 3)):
        d["start"]["T_s"] = T_s
        again = folder / f"at_{want}.yaml"
        again.write_text(yaml.safe_dump(d, sort_keys=False), encoding="utf-8")
        code, err = _run(again, folder / f"out_{want}")
        assert code == want, (i, T_s, code, err)
    return dict(_holds_its_claims(folder / "at_0.yaml", folder / "out_0"), crane=i, exit=3, drawn_T_s=drawn)


def test_the_shortest_search_falls_back_below_a_long_take_up(tmp_path, monkeypatch):
    """Where the slack's take-up outlasts the shortest search's geometric tries (drawn crane 10: a take-up start of
    7.9 s), the take-up start's T is tried first and the geometric tries below it follow: at 10.3 s the min-max
    start failed and the search ended in exit 4, where one of 5 s converged (the shortest start: 4.028 s)."""
    from softstart import starts
    problem = softstart.Problem.from_yaml(problem_file(10, tmp_path, slack="start", laws=["abrupt"]))
    monkeypatch.setattr(starts, "take_up_time", lambda problem: 7.9)  # crane 10's, without its simulation
    tries = starts._shortest_tries(problem, problem.start)
    T_take = starts.TAKE_UP_MARGIN * 7.9
    geometric = [problem.start.T * starts.SHORTEST_GROWTH ** k for k in range(1, starts.SHORTEST_TRIES + 1)]
    assert tries[0] == (pytest.approx(T_take), True)
    assert [T for T, _ in tries[1:]] == pytest.approx([T for T in geometric if T < T_take])
    assert len(tries) > 1 and not any(take for _, take in tries[1:])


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
