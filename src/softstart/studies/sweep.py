"""Sweeps: a base problem and a grid or list of overrides of any key paths, each point simulated or optimised.

A sweep file (YAML)::

    problem: paper.yaml        # the base problem, relative to the sweep file
    study: simulate            # simulate: play one law on every point; optimise: each point's own optimum
    law: optimal               # (simulate) a law of the registry, made once on the base problem
    T_s: 1.0                   # optional: the start time (default the base problem's start.T_s)
    grid:                      # every combination, the first key varying slowest ...
      log.m_kg: [600, 1000, 1400]
      log.f0: {from: 0.3, to: 0.9, points: 7}
    # points:                  # ... or an explicit list of overrides
    #   - {log.m_kg: 600, start.T_s: 1.5}

``simulate`` plays the law by time as an increment over each point's holding
torque (the convention of maps and robust starts), a chunk of points in one
mapped CasADi call (``simulation.Batch``). Work goes out in chunks of plain data
(the base problem's document and the overrides) to local processes, or to a
Dask cluster. Each finished point is appended to a journal beside the results
folder (``.NAME.sweep.jsonl``), keyed by a hash of what defines it, so a rerun
skips the points already done. A point that fails is a row with its error.
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import itertools
import json
import math
import multiprocessing
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import interrupts
from .._version import __version__
from ..console import quiet_numerics
from ..drives import check_options, make_law
from ..errors import Failure, ProblemError
from ..parallel import alone
from ..problem import SCHEMA, Problem, read
from ..reports import csv_text
from ..results import Results
from ..settings import MAX_START_S
from ..simulation import overloads
from ..starts import batch_settings, end_time

STUDIES = ("simulate", "optimise")
FIGURES = {"simulate": ("rope_overload", "boom_overload", "torque_overload"),
           "optimise": ("rope_overload", "boom_overload", "torque_overload", "rope_gap_percent",
                        "start_time_s", "iterations")}
SIM_CHUNK, MAX_POINTS = 50, 1_000_000
DASK_TIMEOUT_S = 10  # [s] to reach a scheduler
_LAWS: dict = {}  # the laws a worker process has made, by (base problem, law, T)


@dataclass(frozen=True)
class Sweep:
    """A validated sweep: the base problem's document, what to do and the points."""

    source: str
    name: str
    base: dict               # the base problem's decoded document
    base_source: str
    study: str
    law: str
    T: float | None
    keys: tuple              # override key paths, in column order
    points: tuple            # one dict of overrides per point

    def key_of(self, i: int) -> str:
        """A hash of everything that defines point i's row."""
        blob = json.dumps([__version__, self.base, self.study, self.law, self.T, self.points[i]], sort_keys=True,
                          default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:24]


def _values(file, key, spec):
    if isinstance(spec, dict):
        if set(spec) != {"from", "to", "points"}:
            raise ProblemError(file, f"grid.{key}", "a list of values or {from: LO, to: HI, points: N}", spec)
        lo, hi, n = spec["from"], spec["to"], spec["points"]
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in (lo, hi)):
            raise ProblemError(file, f"grid.{key}", "finite numbers from and to", spec)
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ProblemError(file, f"grid.{key}.points", "a positive integer", n)
        return [float(v) for v in np.linspace(lo, hi, n)]
    if not isinstance(spec, list) or not spec:
        raise ProblemError(file, f"grid.{key}", "a non-empty list of values or {from: LO, to: HI, points: N}", spec)
    return list(spec)


def load_sweep(path) -> Sweep:
    """Read and validate a sweep file (``ProblemError`` naming the file and key on any fault)."""
    path = Path(path)
    data = read(path)
    if not isinstance(data, dict):
        raise ProblemError(path, "(top level)", "a mapping with problem, study and grid or points", data)
    known = {"problem", "study", "law", "T_s", "grid", "points", "name"}
    for k in data:
        if k not in known:
            raise ProblemError(path, str(k), f"one of the keys {', '.join(sorted(known))}", k)
    if not isinstance(data.get("problem"), str):
        raise ProblemError(path, "problem", "the base problem file, a path relative to the sweep file",
                           data.get("problem"))
    base_path = path.parent / data["problem"]
    base = Problem.from_yaml(base_path)  # its own errors name its file
    study = data.get("study", "simulate")
    if study not in STUDIES:
        raise ProblemError(path, "study", f"one of {', '.join(STUDIES)}", study)
    law = data.get("law", "optimal")
    if study == "simulate":
        check_options(str(law), None, path, where="law")
    T = data.get("T_s")
    if T is not None and (isinstance(T, bool) or not isinstance(T, (int, float)) or not 0 < T <= MAX_START_S):
        raise ProblemError(path, "T_s", f"a start time in (0, {MAX_START_S:g}] s", T)
    if ("grid" in data) == ("points" in data):
        raise ProblemError(path, "grid", "either grid (every combination) or points (a list), one of them")
    if "grid" in data:
        grid = data["grid"]
        if not isinstance(grid, dict) or not grid:
            raise ProblemError(path, "grid", "a mapping of key paths to values", grid)
        lists = {str(k): _values(path, k, v) for k, v in grid.items()}
        count = math.prod(len(v) for v in lists.values())
        if count > MAX_POINTS:
            raise ProblemError(path, "grid", f"at most {MAX_POINTS} points", count)
        points = [dict(zip(lists, c)) for c in itertools.product(*lists.values())]
    else:
        points = data["points"]
        if not isinstance(points, list) or not points or not all(isinstance(p, dict) and p for p in points):
            raise ProblemError(path, "points", "a non-empty list of mappings of key paths to values", points)
        points = [{str(k): v for k, v in p.items()} for p in points]
    keys = tuple(dict.fromkeys(k for p in points for k in p))
    for k in keys:  # the key paths themselves
        sec, _, name = k.partition(".")
        if not (isinstance(SCHEMA.get(sec), dict) and name in SCHEMA[sec]):
            raise ProblemError(path, f"grid.{k}" if "grid" in data else f"points: {k}",
                               "a key path SECTION.KEY of the problem file", k)
    name = data.get("name", path.stem)
    return Sweep(str(path), str(name), base.data, str(base_path), study, str(law), None if T is None else float(T),
                 keys, tuple(points))


def run_chunk(task: dict) -> list[dict]:
    """Rows of a chunk of points (plain data in, plain data out: what crosses process boundaries)."""
    base = Problem.from_dict(task["base"], task["base_source"])
    with quiet_numerics(), alone():  # the sweep distributes the chunks: no workers of a chunk's own
        if task["study"] == "optimise":
            return [_optimise_point(base, i, ov, task["T"]) for i, ov in task["points"]]
        return _simulate_points(base, task["law"], task["T"], task["points"])


def _problem(base, overrides):
    try:
        return base.with_overrides(overrides), None
    except ProblemError as e:
        return None, f"not a valid problem: {e.key}: expected {e.expected}"


def _optimise_point(base, i, overrides, T):
    prob, err = _problem(base, overrides)
    row = {"index": i, "error": err}
    if prob is None:
        return row
    try:
        s = prob.optimise(T).summary()
    except Failure as e:
        row["error"] = str(e).split(": ", 1)[-1]
        return row
    row.update({"rope_overload": s["overload"]["rope_tension_N"], "boom_overload": s["overload"]["boom_force_N"],
                "torque_overload": s["overload"]["drive_torque_Nm"],
                "rope_gap_percent": s["gap_percent"]["rope_tension_N"], "start_time_s": s["start_time_s"],
                "iterations": s["solver"]["iterations"]})
    return row


def _simulate_points(base, law_name, T, points):
    T = base.start.T if T is None else T
    key = (json.dumps(base.data, sort_keys=True, default=str), law_name, T)
    if key not in _LAWS:  # a worker makes the law once (an optimal profile is a solve)
        _LAWS[key] = make_law(base.with_overrides({"scenarios": None}), law_name, T, where="law") \
            .increment_of(base.params)
    law = _LAWS[key]
    rows, ps, where = [], [], []
    for i, ov in points:
        prob, err = _problem(base, ov)
        rows.append({"index": i, "error": err})
        if prob is not None:
            ps.append(prob.params)
            where.append(len(rows) - 1)
    values, errors = overloads(law, batch_settings(base, end_time(law, T)), ps, threads=1)
    for k, r in enumerate(where):
        if errors[k]:
            rows[r]["error"] = errors[k]
            continue
        rows[r].update({"rope_overload": values["rope_tension_N"][k], "boom_overload": values["boom_force_N"][k],
                        "torque_overload": values["drive_torque_Nm"][k]})
    return rows


@dataclass(frozen=True)
class SweepResult(Results):
    sweep: Sweep
    rows: tuple               # one dict per point, in point order
    computed: int             # points computed in this run (the rest came from the journal)

    def table(self) -> dict:
        sw = self.sweep
        cols = {"index": [r["index"] for r in self.rows]}
        for k in sw.keys:
            cols[k.replace(".", "_")] = [sw.points[r["index"]].get(k, np.nan) for r in self.rows]
        for f in FIGURES[sw.study]:
            cols[f] = [r.get(f, np.nan) if r.get(f) is not None else np.nan for r in self.rows]
        cols["error"] = [r.get("error") or "" for r in self.rows]
        return cols

    def summary(self) -> dict:
        sw = self.sweep
        failed = sum(1 for r in self.rows if r.get("error"))
        return {"softstart_version": __version__, "sweep": sw.source, "problem": sw.base_source,
                "study": sw.study, "law": sw.law if sw.study == "simulate" else None, "start_time_s": sw.T,
                "keys": list(sw.keys), "points": len(self.rows), "failed_points": failed}

    def file_summary(self) -> dict:
        return self.summary()

    def write_files(self, tmp: Path, summary: dict) -> None:
        """``sweep.csv``: a row per point, beside ``summary.json``."""
        (tmp / "sweep.csv").write_text(csv_text(self.table()), encoding="utf-8")


def journal_path(folder: Path) -> Path:
    folder = Path(folder)
    return folder.parent / f".{folder.name}.sweep.jsonl"


def _journal(path: Path) -> dict:
    done = {}
    if path.exists():
        for line in path.read_text(encoding="utf-8").splitlines():
            try:
                entry = json.loads(line)
                done[entry["key"]] = entry["row"]
            except (ValueError, KeyError, TypeError):
                continue  # a line cut short by an interruption
    return done


def _client(address: str, source):
    """A ``dask.distributed`` client of the scheduler at ``address``; ``ProblemError`` if none answers."""
    from dask.distributed import Client
    try:
        return Client(address, timeout=DASK_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as e:
        raise ProblemError(source, "--dask", "the address of a running Dask scheduler, e.g. tcp://HOST:8786 (no "
                           f"answer within {DASK_TIMEOUT_S} s: {type(e).__name__})", address) from None


def run_sweep(sweep: Sweep, folder, workers: int = 2, dask: str | None = None, progress: bool = True) -> SweepResult:
    """Every point not yet in the journal, in parallel; the rows of all, in point order."""
    from tqdm import tqdm
    jpath = journal_path(folder)
    jpath.parent.mkdir(parents=True, exist_ok=True)
    done = _journal(jpath)
    keys = [sweep.key_of(i) for i in range(len(sweep.points))]
    todo = [i for i, k in enumerate(keys) if k not in done]
    size = 1 if sweep.study == "optimise" else max(1, min(SIM_CHUNK, math.ceil(len(todo) / max(1, 2 * workers))))
    tasks = [{"base": sweep.base, "base_source": sweep.base_source, "study": sweep.study, "law": sweep.law,
              "T": sweep.T, "points": [(i, sweep.points[i]) for i in todo[a:a + size]]}
             for a in range(0, len(todo), size)]
    client = _client(dask, sweep.source) if tasks and dask else None  # before anything is written
    bar = tqdm(total=len(todo), unit="point", disable=None if progress else True, desc="sweep")
    with jpath.open("a", encoding="utf-8") as journal:
        def record(rows):
            for r in rows:
                r = {k: (float(v) if isinstance(v, (np.floating, np.integer)) else v) for k, v in r.items()}
                done[keys[r["index"]]] = r
                journal.write(json.dumps({"key": keys[r["index"]], "row": r}) + "\n")
            journal.flush()
            bar.update(len(rows))
        if client is not None:
            from dask.distributed import as_completed
            with client:
                for fut in as_completed(client.map(run_chunk, tasks, pure=False)):
                    record(fut.result())
        elif tasks and workers > 1:
            ctx = multiprocessing.get_context("spawn")  # CasADi's threads do not survive a fork
            with cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
                pending = {pool.submit(run_chunk, t) for t in tasks}
                while pending:  # the signal handler runs between waits, whichever thread took the signal
                    finished, pending = cf.wait(pending, timeout=interrupts.POLL_S, return_when=cf.FIRST_COMPLETED)
                    for fut in finished:
                        record(fut.result())
        else:
            for t in tasks:
                record(run_chunk(t))
    bar.close()
    rows = tuple(dict(done[k], index=i) for i, k in enumerate(keys))
    return SweepResult(sweep, rows, len(todo))
