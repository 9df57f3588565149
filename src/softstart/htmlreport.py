"""report.html: one self-contained page per results folder, built from the folder's own files.

The page opens with the answer of its study (for ``run``: the before/after table of the overloads, the
gap to the lower bound and the hoisting class each start stays within), then the figures with their
captions, the controller exports with links to the files beside the page, the problem's parameters with
their units, the modes, the solver and verification details and the softstart version. Every number is
read from the folder's summary file; figures are PNGs inlined as data URIs; the page needs no network and
no JavaScript. The same folder gives the same bytes.

The template is ``templates/report.html.j2`` (Jinja2, autoescaped).
"""

from __future__ import annotations

import base64
import csv
import json
import os
from pathlib import Path

import jinja2

from .errors import ProblemError
from .parameters import SYMBOLS
from .plots import TIME_HISTORIES
from .settings import phi_2

SUMMARY_FILES = ("summary.json", "pareto.json", "fit.json")
REPORT = "report.html"
LOADS = ("rope_tension_N", "boom_force_N", "drive_torque_Nm")

_ENV = jinja2.Environment(loader=jinja2.PackageLoader("softstart", "templates"),
                          autoescape=jinja2.select_autoescape(["html", "j2"]), trim_blocks=True,
                          lstrip_blocks=True, undefined=jinja2.StrictUndefined, keep_trailing_newline=True)


def _f(v, digits: int = 4) -> str:
    """A number as the tables show it (``-`` for none)."""
    if v is None or isinstance(v, jinja2.Undefined):
        return "-"
    if isinstance(v, str):
        return v
    return f"{v:.{digits}g}"


_ENV.filters["num"] = _f


def summary_of(folder: Path) -> tuple[str, dict]:
    """(file name, decoded summary) of a softstart results folder; ``ProblemError`` if it is none."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ProblemError(folder, "(folder)", "a softstart results folder")
    for name in SUMMARY_FILES:
        f = folder / name
        if f.is_file():
            try:
                data = json.loads(f.read_text(encoding="utf-8"))
            except (OSError, UnicodeDecodeError, json.JSONDecodeError):
                continue
            if isinstance(data, dict) and "softstart_version" in data:
                return name, data
    raise ProblemError(folder, "(folder)", "a softstart results folder (with a summary.json, pareto.json or "
                       "fit.json that softstart wrote)")


def kind_of(summary: dict) -> str:
    """Which study wrote the summary: run, simulate, optimal, pareto, compare, robust, map, sweep, fit or tune."""
    for key in ("fit", "pareto", "robust", "map", "sweep", "tune"):
        if key in summary:
            return key
    if "optimal" in summary and "baseline" in summary:
        return "run"
    if "comparison" in summary:
        return "compare"
    if "optimal" in summary:
        return "optimal"
    return "simulate"


def hoisting_class(overload: float, v_h: float) -> str:
    """The lowest hoisting class whose phi_2 at the hoisting speed v_h [m/s] the overload stays within."""
    return next((name for name, phi in phi_2(v_h).items() if overload <= phi), "above HC4")


def _caption(name: str) -> str:
    stem = name[:-4]
    for key, (num, title, _, _) in TIME_HISTORIES.items():
        if stem == f"fig{num:02d}_{key}":
            return f"Abrupt start: {title.lower()} (cf. the paper's Fig. {num})"
    if stem.startswith("fig08"):
        return "Abrupt start: phase portrait of the boom (cf. the paper's Fig. 8)"
    if stem.startswith("fig09"):
        return "Abrupt start: phase portrait of the log on the rope (cf. the paper's Fig. 9)"
    for prefix, words in (("compare_", "Before and after: {q}, abrupt and optimal start, with the lower bound"),
                          ("laws_", "Every law of the comparison at the same start time: {q}"),
                          ("map_", "Worse of rope and boom overload over the map: {q}"),
                          ("fit_", "Measured and fitted channels of record {q}, residuals below each")):
        if stem.startswith(prefix):
            return words.format(q=stem[len(prefix):].replace("_", " "))
    return {"pareto": "The Pareto front: verified overload against start time, beside the lower bound",
            "robust_profile": "Torque increment of the robust and the nominal optimal start",
            "robust_overloads": "Worse of rope and boom overload in each scenario",
            "robust_rope": "Rope tension of the robust start in every scenario",
            "export_playback": "The controller table profile_table.st as played back, beside the optimal start, "
                               "with the hoisting classes' phi_2"}.get(stem, stem.replace("_", " "))


def _figures(folder: Path, names: list) -> list:
    out = []
    for name in names:
        data = (folder / name).read_bytes()
        out.append({"name": name, "caption": _caption(name),
                    "src": "data:image/png;base64," + base64.b64encode(data).decode("ascii")})
    return out


def _figure_names(folder: Path, summary: dict) -> list:
    """Every PNG of the folder, those the summary lists first, in its order."""
    listed = []

    def walk(x):
        if isinstance(x, dict):
            for k, v in x.items():
                if k == "figures" and isinstance(v, list):
                    listed.extend(n for n in v if isinstance(n, str))
                else:
                    walk(v)
        elif isinstance(x, list):
            for v in x:
                walk(v)
    walk(summary)
    present = sorted(p.name for p in folder.glob("*.png"))
    ordered = [n for n in dict.fromkeys(listed) if n in present]
    return ordered + [n for n in present if n not in ordered]


def _before_after(s: dict) -> dict:
    """The run's opening table: abrupt, the best classic law, the optimal start, the controller table played."""
    v_h = s["optimal"]["steady"]["log_speed_m_s"]
    rows = [("abrupt start (the paper's)", s["baseline"]["overload"])]
    laws = s.get("comparison", {}).get("laws", {})  # a slack start's comparison: its abrupt starts, no laws
    classic = {n: b for n, b in laws.items() if n not in ("abrupt", "optimal", "breakpoints") and "overload" in b}
    best = min(classic, key=lambda n: max(classic[n]["overload"]["rope_tension_N"],
                                          classic[n]["overload"]["boom_force_N"]), default=None)
    if best is not None:
        rows.append((f"best classic law: {best}", classic[best]["overload"]))
    rows.append(("optimal start (verified)", s["optimal"]["overload"]))
    st = s.get("exports", {}).get("profile_table_st")
    if st and "overload" in st:
        rows.append((f"controller table {st['file']} as played ({st['points']} points)", st["overload"]))
    bound = s["optimal"].get("lower_bound") or s["optimal"].get("lower_bound_acceleration")
    table = []
    for label, ol in rows:
        worst = max(ol["rope_tension_N"], ol["boom_force_N"])
        table.append({"label": label, "overload": [ol[n] for n in LOADS], "optimal": label.startswith("optimal"),
                      "gap": None if not bound else 100.0 * (ol["rope_tension_N"] / bound["rope_tension_N"] - 1),
                      "hoisting_class": hoisting_class(worst, v_h)})
    phi = phi_2(v_h)
    return {"rows": table, "lower_bound": [bound.get(n) for n in LOADS] if bound else None, "v_h": v_h, "phi": phi,
            "T": s["optimal"]["start_time_s"]}


def _parameters(summary: dict) -> list:
    units = {path: (unit, meaning, sym) for _, (sym, path, unit, meaning) in SYMBOLS.items()}
    out = []
    problem = summary.get("problem")
    for key, v in (problem.get("parameters", {}) if isinstance(problem, dict) else {}).items():
        unit, meaning, sym = units.get(key, ("", "", ""))
        out.append({"key": key, "symbol": sym, "value": v, "unit": unit, "meaning": meaning})
    return out


def _exports(folder: Path, s: dict) -> list:
    out = []
    for name, block in s.get("exports", {}).items():
        if not isinstance(block, dict):
            continue
        f = block.get("file")
        out.append({"name": name, "file": f if f and (folder / f).is_file() else None,
                    "points": block.get("points"), "overload": [block.get("overload", {}).get(n) for n in LOADS]
                    if "overload" in block else None, "error": block.get("error") or block.get("playback_failed"),
                    "about": ""})
    return out


WORST_POINTS = 10  # rows of a sweep's table that the page shows


def _sweep_worst(folder: Path) -> dict:
    """The sweep's points of the largest rope overload, read from its sweep.csv: {"columns", "rows"}."""
    with open(folder / "sweep.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    ok = [r for r in rows if not r.get("error") and r.get("rope_overload")]
    ok.sort(key=lambda r: (-float(r["rope_overload"]), int(r["index"])))
    columns = [c for c in (rows[0].keys() if rows else []) if c != "error"]
    return {"columns": columns, "rows": [[r[c] for c in columns] for r in ok[:WORST_POINTS]]}


def template() -> jinja2.Template:
    """The page's template, compiled on first use (a tenth of a second) and kept for the process."""
    return _ENV.get_template("report.html.j2")


def render(folder) -> str:
    """The report page of a results folder, from its files."""
    folder = Path(folder)
    summary_file, s = summary_of(folder)
    kind = kind_of(s)
    files = sorted(p.name for p in folder.iterdir() if p.is_file() and p.name != REPORT
                   and not p.name.endswith(".png") and not p.name.startswith("."))
    context = {"kind": kind, "s": s, "summary_file": summary_file, "files": files,
               "figures": _figures(folder, _figure_names(folder, s)), "parameters": _parameters(s),
               "loads": LOADS, "exports": _exports(folder, s)}
    if kind == "run":
        context["before_after"] = _before_after(s)
    if kind == "sweep" and (folder / "sweep.csv").is_file():
        context["worst"] = _sweep_worst(folder)
    return template().render(**context)


def write(folder) -> Path:
    """Write ``report.html`` into the folder, atomically (a temporary file renamed into place)."""
    folder = Path(folder)
    text = render(folder)
    tmp = folder / f".{REPORT}.{os.getpid()}"
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, folder / REPORT)
    return folder / REPORT
