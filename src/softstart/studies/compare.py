"""Start-up laws side by side: every law at the same T, and the shortest T at which each meets the caps.

Every overload is from a verified re-simulation over [0, end of the law +
settle window]. ``time_to_cap_s`` is found by a root search on the law's T:
a geometric scan from ``T_SCAN_MIN`` to ``T_SCAN_MAX`` for the first T whose
rope and boom overloads are both at or under the caps, then bisection to
``T_RTOL``; for the optimal start, the shortest start under the caps itself;
for the breakpoint table, bisection below that shortest start (``TABLE_RTOL``).
A start time whose simulation fails counts as over the caps and is noted. A law
that fails at the comparison's T is a row with its error, not a failure of the
comparison.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .. import __version__, ocp
from ..atomic import atomic_dir
from ..drives import LAWS, make_law
from ..errors import Failure
from ..modes import modes
from ..plots import OVERLAYS, TIME_HISTORIES, new_figure, save
from ..reports import csv_text, problem_block, to_json
from ..simulation import IntegrationFailed, Trajectory, simulate

COLUMNS = ("law", "start_time_s", "rope_overload", "boom_overload", "torque_overload", "settle_time_s",
           "rope_gap_percent", "time_to_cap_s", "min_drum_speed_rad_s", "drum_backwards_s", "error")
HC1_CAP = 1.15        # default cap on rope and boom: EN 13001-2's HC1 phi_2 near v_ss (controller-notes.md)
T_SCAN_MIN, T_SCAN_MAX, T_SCAN_FACTOR = 0.1, 30.0, 1.25
T_RTOL = 0.005        # bisection stops at 0.5 % of T
TABLE_BRACKET, TABLE_RTOL = 0.9, 0.02  # a breakpoint table costs a solve or more a try: a tight bracket, 2 %
CAPPED = ("rope_tension_N", "boom_force_N")


def end_time(law, T: float) -> float:
    """When the law hands over to the characteristic [s] (T where it has no own end)."""
    return max(T, float(getattr(law, "T", T)))


def run_law(problem, law, T: float) -> Trajectory:
    """The law made for T [s], simulated over [0, its end + settle window], sampled as a verification."""
    return simulate(problem.params, law, ocp.verify_settings(problem.start, end_time(law, T)))


def caps_of(problem) -> dict:
    caps = {n: problem.start.caps[n] for n in CAPPED if n in problem.start.caps}
    return caps or {n: HC1_CAP for n in CAPPED}


def _within(tr: Trajectory, caps: dict) -> bool:
    return all(tr.overload(n) <= cap for n, cap in caps.items())


def time_to_cap(problem, name: str, options: dict, caps: dict, notes: list) -> float | None:
    """Shortest T [s] at which law ``name`` keeps rope and boom at or under ``caps``; None past T_SCAN_MAX.

    A start time whose simulation fails (the model leaves its validity, e.g. a drum driven
    backwards) counts as not meeting the caps, and is recorded in ``notes``.
    """
    if name == "abrupt":  # no start time: the same start for every T
        return T_SCAN_MIN if _within(run_law(problem, make_law(problem, name, 1.0, options), 1.0), caps) else None
    if LAWS[name].optimised:
        st = replace(problem.start, objective="shortest", caps=dict(caps))
        try:
            shortest = ocp.solve_verified(problem.params, st)[0]
        except (ocp.StartInfeasible, ocp.SolverFailed):
            return None
        if name == "optimal":  # the optimiser's shortest start under the caps itself
            return shortest.T
        return _table_time_to_cap(problem, shortest, caps, notes)

    def ok(T):
        try:
            return _within(run_law(problem, make_law(problem, name, T, options), T), caps)
        except IntegrationFailed as e:
            notes.append((name, T, f"the simulation failed ({e})"))
            return False

    lo, T = None, T_SCAN_MIN
    while T <= T_SCAN_MAX * (1 + 1e-9):
        if ok(T):
            break
        lo, T = T, T * T_SCAN_FACTOR
    else:
        return None
    hi = T
    if lo is None:
        return hi
    while hi - lo > T_RTOL * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi


def _table_time_to_cap(problem, shortest, caps: dict, notes: list) -> float | None:
    """Bisection for the breakpoint table (the law as the registry makes it: the table of the optimal start
    of each T), bracketed from the shortest optimal start, which a table cannot miss by much."""
    def ok(T):
        try:
            return _within(run_law(problem, make_law(problem, "breakpoints", T), T), caps)
        except Failure as e:
            notes.append(("breakpoints", T, f"no table ({e})"))
            return False

    lo, hi = TABLE_BRACKET * shortest.T, shortest.T
    while not ok(hi):
        lo, hi = hi, hi / TABLE_BRACKET
        if hi > T_SCAN_MAX:
            return None
    while ok(lo):
        if lo < T_SCAN_MIN:
            return lo
        lo, hi = TABLE_BRACKET * lo, lo
    while hi - lo > TABLE_RTOL * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi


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
        lb = ocp.lower_bound(problem.params, self.T)["rope_tension_N"]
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
class Comparison:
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

    def figures(self) -> dict:
        """{file name: Figure}: one per load, every law overlaid."""
        out = {}
        for name in OVERLAYS:
            _, title, ylabel, scale = TIME_HISTORIES[name]
            fig, ax = new_figure((7.5, 3.8))
            t_max = 0.0
            for i, law in enumerate(self.laws):
                tr = law.trajectory
                if tr is None:
                    continue
                ax.plot(tr.t, tr[name] * scale, lw=0.9, color=f"C{i % 10}",
                        label=f"{law.name}: {tr.overload(name):.3f}")
                t_max = max(t_max, tr.t[-1])
            ss = self.problem.params.steady[name]
            ax.axhline(ss * scale, color="k", ls="--", lw=0.9, label=f"exact steady {ss * scale:.4g}")
            ax.set(xlabel="time [s]", ylabel=ylabel, title=f"{title}: start-up laws at T = {self.T:.3g} s",
                   xlim=(0, t_max))
            ax.grid(alpha=0.3)
            ax.legend(loc="upper right", fontsize=6, ncol=2)
            fig.tight_layout()
            out[f"laws_{name}.png"] = fig
        return out

    def plot(self, ax=None) -> list:
        return list(self.figures().values())

    def write_files(self, out: Path) -> dict:
        (out / "comparison.csv").write_text(self.csv(), encoding="utf-8")
        (out / "comparison.md").write_text(self.markdown(), encoding="utf-8")
        block = self.summary()
        block["figures"] = save(self.figures(), out)
        return block

    def write(self, folder) -> Path:
        """Atomically: ``summary.json`` (``"modes"``, a block per law), ``comparison.csv``, ``comparison.md``, figures."""
        self.summary(), modes(self.problem.params)  # CasADi first: it would catch a Ctrl-C while writing
        with atomic_dir(Path(folder)) as tmp:
            block = self.write_files(tmp)
            (tmp / "summary.json").write_text(to_json({"softstart_version": __version__,
                                                       "problem": problem_block(self.problem),
                                                       "modes": block.pop("modes"), "comparison": block}),
                                              encoding="utf-8")
        return Path(folder)


def compare(problem, T: float | None = None, optimal=None) -> Comparison:
    """Every law of ``problem.laws`` at T [s] (default ``start.T_s``); ``optimal``: a verified start to reuse."""
    problem.require_paper_model("softstart compare")
    T = problem.start.T if T is None else T
    caps = caps_of(problem)
    results, notes = [], []
    for name, options in problem.laws.items():
        law, tr, error = None, None, None
        try:
            if name == "optimal" and optimal is not None and optimal.T == T:
                law, tr = optimal.solution.profile(), optimal.trajectory
            else:
                law = make_law(problem, name, T, options)
                tr = run_law(problem, law, T)
        except (Failure, IntegrationFailed) as e:  # one law's failure is its row, not the comparison's
            error = f"law {name} at T = {T:.4g} s: {e}"
        results.append(LawResult(name, law.describe() if law is not None else LAWS[name].description, T,
                                 end_time(law, T) if law is not None else T, tr,
                                 time_to_cap(problem, name, options, caps, notes), error))
    return Comparison(problem, T, caps, tuple(results), tuple(notes))
