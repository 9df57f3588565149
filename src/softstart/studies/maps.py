"""Robustness maps: profiles made once on the nominal problem, played over a 2-D grid of any two key paths.

Each profile is played by time, as a controller does, as an increment over
each point's holding torque r*S_k0 (``DriveLaw.increment_of``); a law given as
a share of the motor characteristic (abrupt, amplifier) plays as it is. The
points are evaluated by ``simulation.overloads``: CVODES mapped over the
parameter vectors, in threads, on the paper's model; one point at a time
through the switching simulator with the model options. Peaks are sampled every ``MAP_DT`` s over
[0, T + settle window] at rtol ``MAP_RTOL``: within 1e-4 (relative) of a
verification's refined peaks (tests/test_robust.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..console import progress
from ..drives import check_options, make_law
from ..errors import ProblemError
from ..model import LOADS
from ..plots import new_figure, save
from ..problem import SCHEMA
from ..reports import SHORT, csv_text
from ..results import Results, header
from ..scenarios import PHYSICAL, nominal_value
from ..settings import phi_2
from ..simulation import overloads
from ..starts import MAP_ATOL, MAP_DT, MAP_RTOL, batch_settings, end_time, robust_start

MAX_AXIS = 200


@dataclass(frozen=True)
class Axis:
    """One axis of a map: a problem-file key path and its values."""

    key: str
    values: tuple

    @property
    def column(self) -> str:
        return self.key.replace(".", "_")


def parse_axis(source, option: str, text: str) -> Axis:
    """``KEY:LO:HI:N`` (N values from LO to HI) as ``--x``/``--y`` give it; ``ProblemError`` otherwise."""
    parts = str(text).split(":")
    words = f"KEY:LO:HI:N with KEY a key path of {', '.join(PHYSICAL)}, LO < HI numbers and N an integer in [2, {MAX_AXIS}]"
    if len(parts) != 4:
        raise ProblemError(source, option, words, text)
    key = parts[0]
    sec, _, name = key.partition(".")
    if sec not in PHYSICAL or not isinstance(SCHEMA.get(sec), dict) or name not in SCHEMA[sec]:
        raise ProblemError(source, option, words, text)
    try:
        lo, hi, n = float(parts[1]), float(parts[2]), int(parts[3])
    except ValueError:
        raise ProblemError(source, option, words, text) from None
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi and 2 <= n <= MAX_AXIS):
        raise ProblemError(source, option, words, text)
    return Axis(key, tuple(float(v) for v in np.linspace(lo, hi, n)))


def profiles(problem, names, T: float) -> dict:
    """{name: the law as played off nominal}: ``robust`` (needs scenarios), ``optimal`` or any registry law."""
    for name in names:  # every name checked before any solve
        if name != "robust":
            check_options(name, None, problem.source, where="--laws")
    out = {}
    for name in names:
        if name == "robust":
            if not problem.scenarios:
                raise ProblemError(problem.source, "--laws", "'robust' only with a scenarios section", name)
            out[name] = robust_start(problem, T)[1].profile()
        else:
            out[name] = make_law(problem.with_overrides({"scenarios": None}), name, T, where="--laws") \
                .increment_of(problem.params)
    return out


@dataclass(frozen=True)
class MapResult(Results):
    """Overloads of each profile over the grid of ``x`` by ``y``."""

    problem: object
    x: Axis
    y: Axis
    T: float
    laws: dict                # name -> DriveLaw as played
    overload: dict            # name -> {load: array (ny, nx)}
    errors: dict              # (i_y, i_x) -> one line, for points that could not be evaluated

    def table(self) -> dict:
        X, Y = np.meshgrid(self.x.values, self.y.values)
        cols = {self.x.column: X.ravel(), self.y.column: Y.ravel()}
        for name, loads in self.overload.items():
            for n in LOADS:
                cols[f"{name}_{SHORT[n]}_overload"] = loads[n].ravel()
        if self.errors:
            cols["error"] = [self.errors.get((i, j), "") for i in range(len(self.y.values))
                             for j in range(len(self.x.values))]
        return cols

    def summary(self) -> dict:
        worst = {name: {n: float(np.nanmax(v[n])) for n in LOADS} for name, v in self.overload.items()}
        return {"start_time_s": self.T, "x": {"key": self.x.key, "values": list(self.x.values)},
                "y": {"key": self.y.key, "values": list(self.y.values)},
                "laws": {name: law.describe() for name, law in self.laws.items()},
                "worst_overload": worst, "failed_points": len(self.errors),
                "evaluation": {"dt_out_s": MAP_DT, "rtol": MAP_RTOL, "atol": MAP_ATOL,
                               "window_s": self.T + self.problem.start.settle_window}}

    def figures(self) -> dict:
        """map_LAW.png: the worse of rope and boom overload over the grid, the hoisting classes' phi_2 (at the
        nominal steady log speed) as labelled contours, the scenarios and the nominal point; legend below."""
        figs = {}
        phi = phi_2(self.problem.params.steady["log_speed_m_s"])
        for name, loads in self.overload.items():
            fig, ax = new_figure((7, 5.6), "tight")
            worst = np.fmax(loads["rope_tension_N"], loads["boom_force_N"])
            mesh = ax.pcolormesh(self.x.values, self.y.values, worst, shading="nearest", cmap="viridis")
            fig.colorbar(mesh, ax=ax, label="worse of rope and boom overload [-]")
            levels = sorted(v for v in phi.values() if np.nanmin(worst) < v < np.nanmax(worst))
            if levels:
                cs = ax.contour(self.x.values, self.y.values, worst, levels=levels, colors="w", linewidths=0.7)
                names = {v: hc for hc, v in phi.items()}
                ax.clabel(cs, fontsize=7, fmt=lambda v: f"{names.get(v, '')} {v:.3f}")
            scs = [dict(sc.values) for sc in self.problem.scenarios]
            if scs and all(self.x.key in s and self.y.key in s for s in scs):
                ax.plot([s[self.x.key] for s in scs], [s[self.y.key] for s in scs], "s", mfc="none", mec="r",
                        label="scenarios")
            p = self.problem
            ax.plot([nominal_value(p, self.x.key)], [nominal_value(p, self.y.key)], "r*", ms=12,
                    label="nominal")
            ax.plot([], [], color="w", lw=0.7, label="hoisting classes' phi_2 at the nominal steady speed")
            ax.set_xlabel(self.x.key), ax.set_ylabel(self.y.key)
            ax.set_title(f"{name}: start of {self.T:g} s played on every point")
            ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=3, facecolor="0.85")
            figs[f"map_{name}.png"] = fig
        return figs

    def plot(self, ax=None) -> list:
        return list(self.figures().values())

    def file_summary(self) -> dict:
        return dict(header(self.problem, with_modes=False), map=self.summary())

    def write_files(self, tmp: Path, summary: dict) -> None:
        """``map.csv`` and ``map_LAW.png`` per law."""
        (tmp / "map.csv").write_text(csv_text(self.table()), encoding="utf-8")
        summary["map"]["figures"] = save(self.figures(), tmp)


def robustness_map(problem, x: Axis, y: Axis, laws=None, T: float | None = None, threads: int = 2) -> MapResult:
    """Every law of ``laws`` (default: optimal, and robust with scenarios) over the grid ``x`` by ``y``."""
    T = problem.start.T if T is None else T
    if laws is None:
        laws = ["optimal"] + (["robust"] if problem.scenarios else [])
    if x.key == y.key:
        raise ProblemError(problem.source, "--y", "a key path other than --x's", y.key)
    played = profiles(problem, laws, T)
    base = problem.with_overrides({"scenarios": None})
    ps, errors, where = [], {}, []
    for i, yv in enumerate(y.values):
        for j, xv in enumerate(x.values):
            try:
                ps.append(base.with_overrides({x.key: xv, y.key: yv}).params)
                where.append((i, j))
            except ProblemError as e:
                errors[(i, j)] = f"not a valid problem: {e.key}: expected {e.expected}"
    shape = (len(y.values), len(x.values))
    overload = {}
    for name, law in progress(played.items(), "map", "law", total=len(played)):
        values, errs = overloads(law, batch_settings(problem, end_time(law, T)), ps, threads)
        overload[name] = {n: np.full(shape, np.nan) for n in LOADS}
        for k, (i, j) in enumerate(where):
            for n in LOADS:
                overload[name][n][i, j] = values[n][k]
            if errs[k]:
                errors.setdefault((i, j), f"{name}: {errs[k]}")
    return MapResult(problem, x, y, T, played, overload, errors)
