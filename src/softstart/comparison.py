"""Start-up laws side by side: every law at the same T, the shortest T at which each meets the caps, and the
best setting of an amplifier card. It sits beside ``starts``, below the studies: ``softstart compare`` is this,
and ``softstart run`` includes it.

Every overload is from a verified re-simulation over [0, end of the law +
settle window]. ``time_to_cap_s`` is found by a root search on the law's T:
a geometric scan from ``T_SCAN_MIN`` to ``T_SCAN_MAX`` for the first T whose
rope and boom overloads are both at or under the caps, then the bracket shrunk
to ``T_RTOL`` by probes aimed past the interpolated root (``_shrink``: two
probes where bisection takes six); for the optimal start, the shortest start
under the caps itself; for the breakpoint table, the shortest start of a table
under the caps (one free-T table NLP, ``starts.shortest_table``), and on the
model options a bisection on the law below the shortest start. A start time whose
simulation fails counts as over the caps and is noted. A law
that fails at the comparison's T is a row with its error, not a failure of the
comparison. With the model options (a slack or unilateral rope, static
friction) every law plays through the switching simulator, the optimised laws
are the multi-phase start and its table, and the rope's gap is to the bound
over an acceleration phase of T (``ocp.lower_bound_acceleration``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from . import ocp
from .console import progress
from .drives import LAWS, make_law
from .drives.amplifier import holding_share
from .errors import Failure
from .modes import modes
from .parallel import Jobs
from .plots import (
    OVERLAYS,
    TIME_HISTORIES,
    data_limits,
    mark_limits,
    new_figure,
    outside_legend,
    save,
    time_limits,
)
from .reports import csv_text
from .results import Results, header
from .settings import phi_2
from .simulation import IntegrationFailed, Trajectory, simulate, verify_settings
from .starts import (
    end_time,
    minmax,
    optimise,
    play,
    points_law,
    shortest_table,
    table_law,
    verified_start,
)

COLUMNS = ("law", "start_time_s", "rope_overload", "boom_overload", "torque_overload", "settle_time_s",
           "rope_gap_percent", "time_to_cap_s", "min_drum_speed_rad_s", "drum_backwards_s", "error")
HC1_CAP = 1.15        # default cap on rope and boom: EN 13001-2's HC1 phi_2 near v_ss (controller-notes.md)
T_SCAN_MIN, T_SCAN_MAX, T_SCAN_FACTOR = 0.1, 30.0, 1.25
T_RTOL = 0.005        # the bracket shrinks to 0.5 % of T
# a probe of a classic law first plays to 0.5 s past the law's end, or to 2 s if that is sooner: a sampled peak 1e-6
# over a cap there fails it without the rest of its window (on the paper's problem every law that fails a cap
# exceeds it within 1.5 s of the start)
EARLY_WINDOW_S, EARLY_MAX_S, EARLY_MARGIN = 0.5, 2.0, 1e-6
TABLE_BRACKET, TABLE_RTOL = 0.9, 0.02  # a breakpoint table costs a solve or more a try: a tight bracket, 2 %
CAPPED = ("rope_tension_N", "boom_force_N")
LEVEL_STEPS, RAMP_STEPS = 12, 8   # the amplifier card's search grid, refined once around the best


def caps_of(problem) -> dict:
    caps = {n: problem.start.caps[n] for n in CAPPED if n in problem.start.caps}
    return caps or {n: HC1_CAP for n in CAPPED}


def _within(tr: Trajectory, caps: dict) -> bool:
    return all(tr.overload(n) <= cap for n, cap in caps.items())


def _excess(tr: Trajectory, caps: dict) -> float:
    """The worst of rope and boom overload over its cap, minus 1: at or below 0 within the caps."""
    return max(tr.overload(n) / cap for n, cap in caps.items()) - 1.0


def _shrink(excess, lo: float, g_lo: float, hi: float, g_hi: float, rtol: float, interpolate: bool = True) -> float:
    """Shrink the bracket [lo, hi] of start times [s] (``excess`` > 0 at lo, <= 0 at hi) below ``rtol * hi``;
    returns hi, where the law meets the caps.

    Each probe aims just past the root interpolated linearly between the ends' excesses, on the side opposite the
    end moved last, so that two good probes close the bracket (bisection needs log2(width / rtol)); a probe that
    lands on the other side than aimed, or an end whose excess is unknown (a failed simulation), is followed by a
    bisection step, so the bracket never shrinks slower than every other bisection. ``interpolate=False``:
    bisection alone (for an excess that jumps with T)."""
    aim, interpolating = 1, interpolate
    while hi - lo > rtol * hi:
        w = hi - lo
        T = 0.5 * (lo + hi)
        if interpolating and math.isfinite(g_lo):
            root = hi - g_hi * w / (g_hi - g_lo)
            T = min(max(root + aim * 0.4 * rtol * hi, lo + 0.02 * w), hi - 0.02 * w)
        g = excess(T)
        moved = 1 if g <= 0 else -1
        if moved > 0:
            hi, g_hi = T, g
        else:
            lo, g_lo = T, g
        interpolating = interpolate and not (interpolating and moved != aim)
        aim = -moved
    return hi


def time_to_cap(problem, name: str, options: dict, caps: dict, notes: list, shortest=None,
                first=None) -> float | None:
    """Shortest T [s] at which law ``name`` keeps rope and boom at or under ``caps``; None past T_SCAN_MAX.

    A start time whose simulation fails (the model leaves its validity, e.g. a drum driven
    backwards) counts as not meeting the caps, and is recorded in ``notes``. ``shortest``: for the optimiser's
    laws, the shortest start under the caps if already solved (``shortest_under``); ``first``: the breakpoint
    table of that start if already solved (``starts.shortest_table``'s first guess).
    """
    if name == "abrupt" or LAWS[name].feedback:  # no start time: the same start for every T
        return T_SCAN_MIN if _within(play(problem, make_law(problem, name, 1.0, options), 1.0), caps) else None
    if LAWS[name].optimised:
        shortest = shortest_under(problem, caps) if shortest is None else shortest
        if shortest is False:
            return None
        if name == "optimal":  # the optimiser's shortest start under the caps itself
            return shortest.T
        return _table_time_to_cap(problem, shortest, caps, notes, first)

    def excess(T):
        law = make_law(problem, name, T, options)
        try:  # over a cap early already: over it, whatever follows (a lower bound of the excess)
            early = _early_peaks(problem, law, T)
            if early is not None:
                g = max(early[n] / cap for n, cap in caps.items()) - 1.0
                if g > EARLY_MARGIN:
                    return g
            return _excess(play(problem, law, T), caps)
        except IntegrationFailed as e:
            notes.append((name, T, f"the simulation failed ({e})"))
            return math.inf

    lo, g_lo, T = None, math.inf, T_SCAN_MIN
    while T <= T_SCAN_MAX * (1 + 1e-9):
        g = excess(T)
        if g <= 0:
            break
        lo, g_lo, T = T, g, T * T_SCAN_FACTOR
    else:
        return None
    return T if lo is None else _shrink(excess, lo, g_lo, T, g, T_RTOL)


def _early_peaks(problem, law, T: float) -> dict | None:
    """{rope, boom: sampled peak over the exact steady value} of ``law`` made for T [s], played to
    ``EARLY_WINDOW_S`` past its end or to ``EARLY_MAX_S``, whichever is sooner: lower bounds of its overloads;
    None where that is no shorter than its verification window."""
    full = verify_settings(problem.start, end_time(law, T))
    t_early = round(min(end_time(law, T) + EARLY_WINDOW_S, EARLY_MAX_S) / full.dt_out) * full.dt_out
    if t_early >= full.t_end:
        return None
    tr = simulate(problem.params, law, replace(full, t_end=t_early))
    return {n: float(np.max(tr[n])) / problem.params.steady[n] for n in CAPPED}


def shortest_under(problem, caps: dict):
    """The verified shortest start under ``caps``, or False where none exists (only whether a start exists: no
    second solve for the user's message)."""
    try:
        return verified_start(replace(problem, start=replace(problem.start, objective="shortest", caps=dict(caps))))
    except (ocp.StartInfeasible, ocp.SolverFailed, IntegrationFailed):
        return False


def _table_time_to_cap(problem, shortest, caps: dict, notes: list, first=None) -> float | None:
    """The breakpoint table's time to the caps: the shortest start of a ``start.breakpoints``-point table under
    them (``starts.shortest_table``: one free-T table NLP, like the optimal start's own), where its play meets the
    caps; else, and with the model options (whose tables are picked from the profile, not re-optimised), the
    bisection on the law as the registry makes it (``_table_bisection``)."""
    if not problem.params.hybrid:
        try:
            table = shortest_table(minmax(problem), shortest, first=first)
            g = _excess(play(problem, points_law(problem, table), table.T), caps)
            if g <= 0:
                return table.T
            notes.append(("breakpoints", table.T, f"the shortest table plays {100 * g:.2f}% over a cap: bisected "
                          "on the law instead"))
        except (Failure, IntegrationFailed) as e:
            notes.append(("breakpoints", shortest.T, f"no shortest table ({e}): bisected on the law instead"))
    return _table_bisection(problem, shortest, caps, notes)


def _table_bisection(problem, shortest, caps: dict, notes: list) -> float | None:
    """The root search for the breakpoint table as the registry makes it (the table of the min-max optimal start
    of each T), bracketed from the shortest optimal start, which a table cannot miss by much.

    Where the problem's own caps are the ones searched for, no min-max start, so no table, exists below the
    shortest start: the search does not look there. The table's excess jumps with T (its knots and its window
    after T move), so the bracket is bisected, not interpolated, and the root found is one crossing of the caps,
    not necessarily the shortest. Each T's min-max start takes its first guess from the shortest start's nodes:
    at the shortest T under the problem's own caps only that start is feasible, and from the default guess Ipopt
    took 129 iterations to find it (problems/paper_shortest.yaml)."""
    mm = minmax(problem)

    def excess(T):
        try:
            start = verified_start(mm, T, warm=shortest.solution)
            return _excess(play(problem, table_law(mm, start), T), caps)
        except (ocp.StartInfeasible, ocp.SolverFailed, IntegrationFailed, Failure) as e:
            notes.append(("breakpoints", T, f"no table ({e})"))
            return math.inf

    lo, hi = TABLE_BRACKET * shortest.T, shortest.T
    g_lo, g_hi = math.inf, excess(hi)
    if g_hi <= 0:
        if all(n in problem.start.caps for n in caps):
            return hi
        g_lo = excess(lo)
        while g_lo <= 0:
            if lo < T_SCAN_MIN:
                return lo
            lo, hi, g_hi = TABLE_BRACKET * lo, lo, g_lo
            g_lo = excess(lo)
    while g_hi > 0:
        lo, g_lo, hi = hi, g_hi, hi / TABLE_BRACKET
        if hi > T_SCAN_MAX:
            return None
        g_hi = excess(hi)
    return _shrink(excess, lo, g_lo, hi, g_hi, TABLE_RTOL, interpolate=False)


def rope_bound(p, T: float) -> float:
    """The rope's lower bound for a start of T [s]: the paper's model's, or over an acceleration phase of T."""
    return (ocp.lower_bound_acceleration(p, T) if p.hybrid else ocp.lower_bound(p, T))["rope_tension_N"]


@dataclass(frozen=True)
class LawResult:
    name: str
    description: str
    T: float                 # the start time the law was made for [s]
    T_end: float             # when it hands over to the characteristic [s]
    trajectory: Trajectory | None  # None: the law failed (``error``)
    time_to_cap: float | None
    error: str | None = None

    def row(self, problem) -> dict:
        tr = self.trajectory
        if tr is None:
            return {c: None for c in COLUMNS} | {"law": self.name, "start_time_s": self.T, "error": self.error,
                                                  "time_to_cap_s": self.time_to_cap}
        lb = rope_bound(problem.params, self.T)
        s = tr.summary()
        return {"law": self.name, "start_time_s": self.T, "rope_overload": tr.overload("rope_tension_N"),
                "boom_overload": tr.overload("boom_force_N"), "torque_overload": tr.overload("drive_torque_Nm"),
                "settle_time_s": tr.settle_time("rope_tension_N"),
                "rope_gap_percent": 100.0 * (tr.overload("rope_tension_N") / lb - 1.0),
                "time_to_cap_s": self.time_to_cap, "min_drum_speed_rad_s": s["min_drum_speed_rad_s"],
                "drum_backwards_s": s["drum_backwards_s"], "error": ""}

    def block(self) -> dict:
        """The law's block of the summary: its trajectory's, or its error."""
        if self.trajectory is None:
            return {"drive": self.description, "error": self.error, "time_to_cap_s": self.time_to_cap}
        return dict(self.trajectory.summary(), drive=self.description, time_to_cap_s=self.time_to_cap)


@dataclass(frozen=True)
class Comparison(Results):
    """Every law of the problem's ``laws:`` set at the same T, verified, with its time to the caps."""

    problem: object
    T: float
    caps: dict
    laws: tuple
    notes: tuple = ()

    def rows(self) -> list[dict]:
        return [dict(law.row(self.problem), T_end=law.T_end) for law in self.laws]

    def warnings(self) -> list[str]:
        """One line per law that failed at T (its row holds the error)."""
        return [f"comparison row {law.error}" for law in self.laws if law.error]

    def summary(self) -> dict:
        return {"start_time_s": self.T, "caps": self.caps, "modes": modes(self.problem.params),
                "notes": [{"law": law, "start_time_s": T, "what": why} for law, T, why in self.notes],
                "laws": {law.name: law.block() for law in self.laws}}

    def csv(self) -> str:
        rows = self.rows()
        cols = {c: [r[c] for r in rows] for c in COLUMNS}  # T_end stays out: the columns
        return csv_text({c: (v if c in ("law", "error") else [np.nan if x is None else x for x in v])
                         for c, v in cols.items()})

    def markdown(self) -> str:
        rows = self.rows()
        best = {r["law"]: max(r["rope_overload"], r["boom_overload"]) for r in rows if not r["error"]}
        lines = ["# Start-up laws side by side", "",
                 f"Every law at T = {self.T:.4g} s; overload = verified peak over the exact steady value; time to "
                 f"cap = the shortest T at which rope and boom stay at or under "
                 f"{', '.join(f'{n} {c:g}' for n, c in self.caps.items())} "
                 f"(empty: not within {T_SCAN_MAX:g} s).", "",
                 "| law | T [s] | rope | boom | torque | settle [s] | rope gap to bound | time to cap [s] |",
                 "|---|---|---|---|---|---|---|---|"]
        for r in rows:
            settle = "-" if r["settle_time_s"] is None else f"{r['settle_time_s']:.3f}"
            ttc = "-" if r["time_to_cap_s"] is None else f"{r['time_to_cap_s']:.4g}"
            if r["error"]:
                lines.append(f"| {r['law']} | {r['T_end']:.4g} | failed: {r['error']} | | | | | {ttc} |")
                continue
            lines.append(f"| {r['law']} | {r['T_end']:.4g} | {r['rope_overload']:.4f} | "
                         f"{r['boom_overload']:.4f} | {r['torque_overload']:.4f} | {settle} | "
                         f"{r['rope_gap_percent']:+.2f}% | {ttc} |")
        lines += ["", "T [s] is where the law hands over to the motor characteristic: a shaped ramp ends one "
                  "shaper length after T.", ""]
        back = [r for r in rows if not r["error"] and r["drum_backwards_s"] > 0]
        if back:
            lines += ["Laws that drive the drum backwards for a moment (the motor holds its stall torque M(0) "
                      "there): " + ", ".join(f"{r['law']} (down to {r['min_drum_speed_rad_s']:.3g} rad/s for "
                                             f"{r['drum_backwards_s']:.3g} s)" for r in back) + ".", ""]
        if "optimal" in best:
            classic = {k: v for k, v in best.items() if not LAWS[k].optimised}
            if classic:
                k = min(classic, key=classic.get)
                lines.append(f"At T = {self.T:.4g} s the optimal start's worse of rope and boom overload is "
                             f"{best['optimal']:.4f}; the best classic law, {k}, leaves {classic[k]:.4f} "
                             f"({100 * (classic[k] / best['optimal'] - 1):+.1f}%), the abrupt start "
                             + (f"{best['abrupt']:.4f}." if "abrupt" in best else "is not in the set."))
        never = [r["law"] for r in rows if r["time_to_cap_s"] is None]
        if never:
            lines.append(f"Laws that never meet the caps within {T_SCAN_MAX:g} s: {', '.join(never)}.")
        floor = rope_bound(self.problem.params, T_SCAN_MAX)
        if "rope_tension_N" in self.caps and self.caps["rope_tension_N"] < floor:
            lines.append(f"The rope's cap {self.caps['rope_tension_N']:g} lies below its lower bound for a start of "
                         f"{T_SCAN_MAX:g} s, {floor:.4f}" + (" (the tension at breakaway)" if self.problem.params.hybrid
                                                             else "") + ": no start meets it.")
        if self.notes:
            lines += ["", "Start times that failed during the search for the time to cap (counted as over the caps):",
                      ""]
            by_law: dict = {}
            for law, T, why in self.notes:
                by_law.setdefault(law, []).append((T, why))
            for law, items in by_law.items():
                Ts = [T for T, _ in items]
                lines.append(f"- {law}: {len(items)} start time(s) from {min(Ts):.4g} to {max(Ts):.4g} s; the first: "
                             f"{items[0][1]}")
        return "\n".join(lines) + "\n"

    def figures(self, ylim: dict | None = None, window: float | None = None) -> dict:
        """{file name: Figure}: one per load, every law overlaid, with the steady value, the caps and (rope,
        boom) the hoisting classes' phi_2 labelled; ``ylim`` {name: limits} and ``window`` [s] shared with the
        before/after figures (default: this comparison's own data)."""
        out = {}
        trs = [law.trajectory for law in self.laws if law.trajectory is not None]
        t_max = window or max((tr.t[-1] for tr in trs), default=None)
        ylim = ylim or data_limits([trs], t_max=t_max)
        p = self.problem.params
        phi = phi_2(p.steady["log_speed_m_s"])
        for name in OVERLAYS:
            _, title, ylabel, scale = TIME_HISTORIES[name]
            fig, ax = new_figure((9.0, 3.8), "tight")
            for i, law in enumerate(self.laws):
                tr = law.trajectory
                if tr is None:
                    continue
                t, y = tr.series(name)
                ax.plot(t, y * scale, lw=0.9, color=f"C{i % 10}", label=f"{law.name}: overload {tr.overload(name):.3f}")
            mark_limits(ax, name, p.steady[name], scale, phi, self.problem.start.caps, ylim.get(name))
            ax.set(xlabel="time [s]", ylabel=ylabel, title=f"{title}: start-up laws at T = {self.T:.3g} s",
                   xlim=time_limits(t_max))
            ax.grid(alpha=0.3)
            outside_legend(ax, fontsize=6)
            out[f"laws_{name}.png"] = fig
        return out

    def plot(self, ax=None) -> list:
        return list(self.figures().values())

    def file_summary(self) -> dict:
        block = self.summary()
        block.pop("modes")
        return dict(header(self.problem), comparison=block)

    def write_files(self, out: Path, summary: dict | None = None) -> dict:
        """``comparison.csv``, ``comparison.md`` and the figures; the comparison's block with the figure names."""
        (out / "comparison.csv").write_text(self.csv(), encoding="utf-8")
        (out / "comparison.md").write_text(self.markdown(), encoding="utf-8")
        block = summary["comparison"] if summary is not None else self.summary()
        block["figures"] = save(self.figures(), out)
        return block


def _search(problem, name: str, options: dict, caps: dict) -> tuple:
    """(time to cap [s] or None, notes) of law ``name``: one task of ``searches``."""
    notes: list = []
    return time_to_cap(problem, name, options, caps, notes), notes


def _search_optimised(problem, names: list, caps: dict, shortest=None, first=None) -> dict:
    """{law: (time to cap [s] or None, notes)} of the optimiser's laws ``names``, from one shortest start
    (``shortest``, else solved here; ``first``: its breakpoint table, if solved)."""
    shortest, out = shortest_under(problem, caps) if shortest is None else shortest, {}
    for name in names:
        notes: list = []
        out[name] = (time_to_cap(problem, name, problem.laws[name], caps, notes, shortest, first), notes)
    return out


class _Part:
    """One law's result of a task that searched several."""

    def __init__(self, handle, name):
        self.handle, self.name = handle, name

    def get(self):
        return self.handle.get()[self.name]


def searches(problem, jobs, shortest=None, first=None) -> dict:
    """{law: handle of (time to cap [s] or None, notes)}: every law's search for its time to the caps, started in
    ``jobs`` (``parallel.Jobs``): the optimiser's laws in one task (the longest, first: they share the shortest
    start under the caps, ``shortest`` if already solved, and ``first``, its breakpoint table, if solved), each
    other law in its own. Empty where the caps lie below the rope's lower bound for the longest start searched:
    no time to the caps exists."""
    caps = caps_of(problem)
    if caps.get("rope_tension_N", math.inf) < rope_bound(problem.params, T_SCAN_MAX):
        return {}
    optimised = [name for name in problem.laws if LAWS[name].optimised]
    out = {}
    if optimised:
        both = jobs.submit(_search_optimised, problem, optimised, caps, shortest, first)
        out = {name: _Part(both, name) for name in optimised}
    return out | {name: jobs.submit(_search, problem, name, problem.laws[name], caps)
                  for name in problem.laws if name not in out}


def compare(problem, T: float | None = None, optimal=None, table=None, searching: dict | None = None) -> Comparison:
    """Every law of ``problem.laws`` at T [s] (default ``start.T_s``).

    ``optimal``: a verified start of T to reuse as the ``optimal`` row; ``table``: its verified breakpoint table
    (a ``VerifiedStart`` of ``start.breakpoints`` knots) to reuse as the ``breakpoints`` law, so that ``run``
    solves neither twice; ``searching``: the laws' searches for the time to cap already started (``searches``),
    else they run in worker processes here. With caps below the rope's lower bound for the longest start
    searched, no time to the caps is searched: none exists (``comparison.md`` says so).
    """
    if searching is None:
        with Jobs() as jobs:
            return compare(problem, T, optimal, table, searches(problem, jobs))
    T = problem.start.T if T is None else T
    caps = caps_of(problem)
    results, notes = [], []
    once = {}  # the min-max optimal start of T, solved once for both optimised laws

    def optimal_start():
        if "start" not in once:
            once["start"] = optimal if optimal is not None and optimal.T == T else optimise(minmax(problem), T)
        return once["start"]
    for name, options in progress(problem.laws.items(), "compare", "law", total=len(problem.laws)):
        law, tr, error = None, None, None
        try:
            if name == "optimal":
                law, tr = optimal_start().solution.profile(), optimal_start().trajectory
            else:
                if name == "breakpoints" and table is not None and table.T == T:
                    law = points_law(problem, table)
                elif name == "breakpoints" and optimal is None:
                    law = table_law(minmax(problem), optimal_start())
                else:
                    law = make_law(problem, name, T, options)
                tr = play(problem, law, T)
        except (Failure, IntegrationFailed) as e:  # one law's failure is its row, not the comparison's
            error = f"law {name} at T = {T:.4g} s: {e}"
        ttc, law_notes = searching[name].get() if name in searching else (None, [])
        notes += law_notes
        results.append(LawResult(name, law.describe() if law is not None else LAWS[name].description, T,
                                 end_time(law, T) if law is not None else T, tr, ttc, error))
    return Comparison(problem, T, caps, tuple(results), tuple(notes))


def amplifier_settings(problem, T: float) -> dict:
    """The amplifier card's level (share of the characteristic) and ramp time [s] with the least min-max
    overload (worse of rope and boom) at start time T: a grid over level in [holding share, 1) and ramp in
    (0, T], refined once around the best. Settings whose simulation fails count as infinitely bad; a setting
    already worse than the best so far early in its start (``EARLY_MAX_S``) is not played on."""
    lo = holding_share(problem, T)
    failures = []

    def cost(level, ramp, bound=np.inf):
        """(worse overload of rope and boom, trajectory); where it exceeds ``bound`` early already, that early
        value (a lower bound) and no trajectory: it cannot be the best."""
        law = make_law(problem, "amplifier", T, {"level": level, "ramp_s": ramp})
        try:
            early = _early_peaks(problem, law, T) if np.isfinite(bound) else None
            if early is not None and max(early.values()) > bound:
                return max(early.values()), None
            tr = play(problem, law, T)
        except IntegrationFailed as e:
            failures.append(str(e))
            return np.inf, None
        return max(tr.overload("rope_tension_N"), tr.overload("boom_force_N")), tr

    def search(settings, best):
        for a, r in settings:
            value = cost(a, r, best[0])[0]
            if value < best[0]:
                best = (value, a, r)
        return best

    levels = np.linspace(lo, 1.0, LEVEL_STEPS + 1)[:-1]
    ramps = np.linspace(T / RAMP_STEPS, T, RAMP_STEPS)
    best = search([(a, r) for a in levels for r in ramps], (np.inf, levels[0], ramps[0]))
    da, dr = levels[1] - levels[0], ramps[1] - ramps[0]
    value, level, ramp = search([(a, r) for a in np.linspace(max(lo, best[1] - da), min(best[1] + da, 1 - 1e-3), 5)
                                 for r in np.linspace(max(dr / 4, best[2] - dr), min(best[2] + dr, T), 5)], best)
    if not np.isfinite(value):
        raise ValueError(f"no level and ramp of the search grid simulates (the first: {failures[0]})")
    _, tr = cost(level, ramp)
    return {"level_share": float(level), "ramp_ms": float(1e3 * ramp), "start_time_s": T,
            "overload": {n: tr.overload(n) for n in ("rope_tension_N", "boom_force_N", "drive_torque_Nm")},
            "search": f"grid {LEVEL_STEPS} levels x {RAMP_STEPS} ramps, refined 5 x 5 around the best",
            "holding_share": lo}
