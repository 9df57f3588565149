"""The fit: the model's parameters calibrated on measured starts, with Gauss-Newton confidence intervals.

``fit(problem)`` reads the records of the problem's ``fit:`` section
(``calibration``), transcribes weighted least squares by multiple shooting
(``ocp.estimation``) and solves it with Ipopt. Channels without a given noise
level get theirs from the residuals: the fit is solved again with the new
weights until they settle, so that the covariance is scaled by the residual
variance of each channel. The result carries the estimates, their standard
errors, 95 % intervals (normal approximation) and correlations, warnings
for what the records cannot identify, and the fitted problem.
"""

from __future__ import annotations

import copy
import csv
import math
import time
from dataclasses import dataclass, replace
from pathlib import Path

import casadi as ca
import numpy as np
import yaml

from ..console import progress
from ..drives import TorqueProfile, make_law
from ..errors import NumericalFailure, ProblemError, read_text
from ..modes import fastest_mode
from ..ocp.estimation import (
    BLOCK_S,
    FLAGS,
    GUARDS,
    HYBRID,
    ORDER_ACTIVE,
    STEP_MAX_S,
    Drive,
    LeastSquares,
    RecordMap,
    block_function,
    cubic_hold,
    guard_function,
    hybrid_modes,
    initial_state,
    lay_out,
)
from ..parameters import SYMBOLS, VECTOR
from ..plots import figure, save
from ..problem import VERBS, Problem
from ..records import CHANNELS, Record, cell, read_record
from ..reports import csv_text
from ..results import Results, header
from ..simulation import SimulationSettings, simulate

Z95 = 1.959963984540054  # two-sided 95 % quantile of the normal distribution
CORRELATED = 0.95        # |correlation| above which two estimates are reported as not separable
SIGMA_RTOL = 0.1         # solved again with the residuals' noise levels when one moves by more than this
MAX_SOLVES = 3           # solves with re-estimated noise levels, at most
LACK_OF_FIT = 1.1        # residual RMS over the samples' own noise above which a channel is not explained
STATIONARY = 1e-2        # a solution's Gauss-Newton step is below this many standard errors
#: where the first solve leaves a channel unexplained (its residual RMS above LACK_OF_FIT times its samples'
#: noise), the fit is solved again from STARTS points over the bounds (a Latin hypercube in the logarithm of each
#: parameter, seeded by STARTS_SEED) and goes on from the lowest cost: with a rope load cell alone and the
#: stiffness guessed 2 or 3 times too stiff, the first solve stopped in a local minimum (tests/test_fit_inputs.py)
STARTS, STARTS_SEED = 6, 0
STEP_RESOLUTION = 1.0   # RK4 step times the fastest mode's |eigenvalue| at most
#: a measured input whose samples scatter (``scatter``) by less than this share of its largest value is taken as
#: exact; above it (or with fit.noise given for it) the input is estimated as a signal (errors in variables)
EXACT_INPUT = 1e-4
#: what pins each parameter down: the channel that sees it first, and the words for the instrument
INSTRUMENTS = {"rope_tension_N": "a load cell in the rope (rope_tension_N)",
               "boom_force_N": "a load pin in the boom (boom_force_N)",
               "log_position_m": "the log's travel (log_position_m, e.g. a draw-wire sensor)",
               "drum_speed_rad_s": "a drum encoder (drum_speed_rad_s)",
               "drive_torque_Nm": "the motor pressure (drive_torque_Nm or motor_pressure_Pa)"}
SEES = {"c": ("rope_tension_N", "log_position_m"), "b": ("rope_tension_N",),
        "m_n": ("boom_force_N",), "c_n": ("boom_force_N",), "b_n": ("boom_force_N",), "theta": ("boom_force_N",),
        "m": ("log_position_m", "rope_tension_N"), "f0": ("log_position_m", "rope_tension_N"),
        "lam": ("log_position_m", "rope_tension_N"), "alpha": ("log_position_m", "rope_tension_N"),
        "slack": ("rope_tension_N", "drum_speed_rad_s"), "f_static": ("rope_tension_N", "log_position_m")}
#: units of the model options' keys (``SYMBOLS`` holds the paper's)
OPTION_UNITS = {"initial.slack_m": "m", "log.f_static": "1"}
MODE_ROUNDS = 10  # a hybrid fit's solves with the modes of the last estimate, at most
#: a hybrid fit on a measured input first fits with the input taken as exact plus the drum's tracking of the
#: measured drum speed in this time [s] (``Drive.track_s``): open loop, wrong parameters give the model switches
#: the record does not have
TRACK_S = 0.005


@dataclass(frozen=True)
class Unknown:
    """One estimated scalar: the key path, the record it belongs to (None: shared), bounds, guess, scale."""

    key: str
    attr: str
    record: int | None
    lo: float
    hi: float
    guess: float

    @property
    def scale(self) -> float:
        return abs(self.guess) if self.guess != 0 else max(abs(self.lo), abs(self.hi))

    def label(self, records) -> str:
        return self.key if self.record is None else f"{self.key}[{records[self.record].name}]"


def _unit(key: str) -> str:
    if key == "initial.S_k0_N":
        return "N"
    if key in OPTION_UNITS:
        return OPTION_UNITS[key]
    return next(u for _, path, u, _ in SYMBOLS.values() if path == key)


def _grid(t: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """(integration grid: the samples and points between them so that no step exceeds h, index of each sample)."""
    gaps = np.diff(t)
    extra = np.maximum(np.ceil(gaps / h * (1 - 1e-9)).astype(int) - 1, 0)
    pieces, idx, k = [], [], 0
    for i in range(t.size - 1):
        n = extra[i] + 1
        pieces.append(t[i] + gaps[i] * np.arange(n) / n)
        idx.append(k)
        k += n
    pieces.append(t[-1:])
    idx.append(k)
    return np.concatenate(pieces), np.array(idx)


def _input(record: Record, channel: str) -> np.ndarray:
    v = record.channels[channel]
    ok = np.isfinite(v)
    if ok.sum() < 2:
        raise ProblemError(record.path, f"column {channel}", "at least two samples of the input channel (fit.input)")
    return np.interp(record.t, record.t[ok], v[ok])


def _profile_law(path: str, problem) -> TorqueProfile:
    rec = Path(path)
    rows = list(csv.reader(read_text(rec, "an existing profile CSV (fit.input)").splitlines()))
    head = [c.strip() for c in rows[0]] if rows else []
    for col in ("t_s", "drum_torque_Nm"):
        if col not in head:
            raise ProblemError(rec, "line 1", f"a column {col} (a profile as softstart writes it)")
    it, im = head.index("t_s"), head.index("drum_torque_Nm")
    t, M = [], []
    for n, r in enumerate(rows[1:], start=2):
        if not any(c.strip() for c in r):
            continue
        t.append(cell(rec, n, "t_s", r[it]))
        M.append(cell(rec, n, "drum_torque_Nm", r[im]))
    t, M = np.array(t), np.array(M)
    if t.size < 2 or not np.all(np.isfinite(t)) or not np.all(np.isfinite(M)) or np.any(np.diff(t) <= 0):
        raise ProblemError(rec, "t_s", "at least two rows of increasing times, every cell a number")
    return TorqueProfile(t, M, rate_after_Nm_s=problem.start.torque_rate_max)


class _Layout:
    """The fit's unknowns and records, and the map from the estimated scalars to each record's parameters."""

    def __init__(self, problem, records: list):
        s = problem.calibration
        self.problem, self.settings, self.records = problem, s, records
        self.bases = [problem.with_overrides({"fit": None, **{k: v[i] for k, v in s.per_record.items()}})
                      for i in range(len(records))]
        unknowns = []
        for e in s.parameters:
            if e.per_record:
                unknowns += [Unknown(e.key, e.attr, i, e.lo, e.hi, getattr(b.params, e.attr))
                             for i, b in enumerate(self.bases)]
            else:
                unknowns.append(Unknown(e.key, e.attr, None, e.lo, e.hi, getattr(problem.params, e.attr)))
        if s.initial_tension == "estimated":
            for i, b in enumerate(self.bases):
                unknowns.append(Unknown("initial.S_k0_N", "S_k0", i, 0.0, 3.0 * b.params.S_st, b.params.S_initial))
        self.unknowns = unknowns
        self.scale = np.array([u.scale for u in unknowns])

    def maps(self) -> list:
        """Per record, its ``RecordMap``: the physical entries as base + select @ theta (theta scaled)."""
        out, hybrid = [], self.problem.params.hybrid
        names = VECTOR + (HYBRID if hybrid else ())
        for i, b in enumerate(self.bases):
            p = b.params
            f_static = p.f0 if p.f_static is None else p.f_static
            base = np.array([p.S_initial if n == "S_k0" else f_static if n == "f_static" else getattr(p, n)
                             for n in names], dtype=float)
            select = np.zeros((len(names), len(self.unknowns)))
            for k, u in enumerate(self.unknowns):
                if u.record in (None, i):
                    j = names.index(u.attr)
                    base[j], select[j, k] = 0.0, u.scale
            if hybrid and p.f_static is None:  # the static resistance is the kinetic one: it follows f0
                j, j0 = names.index("f_static"), names.index("f0")
                base[j], select[j] = base[j0], select[j0]
            tension = any(u.attr == "S_k0" and u.record == i for u in self.unknowns)
            out.append(RecordMap(base, select, holding=p.S_k0 is None and not tension, hybrid=hybrid))
        return out


def _drive(problem, settings) -> Drive:
    kind, what = settings.input
    if kind == "channel":
        return Drive(channel=what, displacement=problem.params.motor_displacement_m3_rev)
    law = make_law(problem, what, problem.start.T) if kind == "law" else _profile_law(what, problem)
    return Drive(law=law, displacement=problem.params.motor_displacement_m3_rev)


def _check_channels(problem, records: list) -> tuple:
    """The channels the residuals compare (every measured channel but the input), checked against the records."""
    s = problem.calibration
    kind, what = s.input
    for r in records:
        if kind == "channel" and what not in r.channels:
            raise ProblemError(r.path, f"column {what}", "the input channel that fit.input names")
    channels = tuple(c for c in CHANNELS if c != (what if kind == "channel" else None)
                     and any(r.has(c) for r in records))
    if not channels:
        raise ProblemError(problem.source, "fit.records", "records with at least one measured channel beside the "
                           f"input {what}")
    for c in s.noise:
        if c not in channels and c != (what if kind == "channel" else None):
            raise ProblemError(problem.source, f"fit.noise.{c}", "a channel that a record measures, or the "
                               f"measured input: one of {', '.join(channels + ((what,) if kind == 'channel' else ()))}",
                               c)
    if "motor_pressure_Pa" in channels and problem.params.motor_displacement_m3_rev is None:
        raise ProblemError(problem.source, "drive.motor_displacement_m3_rev", "the motor displacement, for the "
                           "measured channel motor_pressure_Pa")
    return channels


def _series(layout: _Layout, drive: Drive, channels: tuple, h: float, K: int, samples_only: bool) -> tuple[list, list]:
    """Every record on its grid (``samples_only``: its samples, the RK4 steps between them in the block), cut
    into intervals of K; and where each record's samples lie on its grid."""
    series, where = [], []
    for r in layout.records:
        t = r.t - r.t[0]  # the start begins at the record's first sample
        grid, idx = (t, np.arange(t.size)) if samples_only else _grid(t, h)
        a = cubic_hold(grid, t, _input(r, drive.channel)) if drive.channel else np.zeros(grid.size)
        if drive.track_s:  # the measured drum speed, linear over each interval of the grid: u[0] + u[1]*t
            w = np.interp(grid, t, _input(r, "drum_speed_rad_s"))
            slope = np.append(np.diff(w) / np.diff(grid), 0.0)
            u = np.vstack([w - slope * grid, slope])
        elif drive.law is not None and drive.law.n_u:
            segs = drive.law.segments()
            starts = np.array([s for s, _ in segs])
            k = np.clip(np.searchsorted(starts, grid, side="right") - 1, 0, len(segs) - 1)
            u = np.array([u for _, u in segs], dtype=float)[k].T
        else:
            u = np.zeros((1, grid.size))
        y = {}
        for c in channels:
            v = np.full(grid.size, np.nan)
            if c in r.channels:
                v[idx] = r.channels[c]
            y[c] = v
        series.append(lay_out(grid, a, u, y, K, channels))
        where.append(idx)
    return series, where


TAKE_UP_NOISE = 5.0  # a load channel above this many times its samples' noise carries load


def take_up_time(record) -> float | None:
    """When the record's rope (else its boom) began to carry load [s from its first sample]: the first run of
    four samples above TAKE_UP_NOISE times the channel's scatter, extrapolated back to zero along the rise to four
    times that level; None without a load channel or a rise."""
    for c in ("rope_tension_N", "boom_force_N"):
        if c not in record.channels:
            continue
        ok = np.isfinite(record.channels[c])
        t, y = (record.t - record.t[0])[ok], record.channels[c][ok]
        level = TAKE_UP_NOISE * scatter([record], c)
        above = y > level
        run = np.flatnonzero(above[:-3] & above[1:-2] & above[2:-1] & above[3:])
        if not run.size:
            continue
        i = int(run[0])
        high = np.flatnonzero(y[i:] > 4 * level)
        j = i + int(high[0]) if high.size else i
        return float(t[i] if j == i else max(0.0, t[i] - y[i] * (t[j] - t[i]) / (y[j] - y[i])))
    return None


def scatter(records, channel: str) -> float:
    """The noise of a channel's samples from their own scatter [its unit]: white noise of standard deviation s
    gives second differences of standard deviation s*sqrt(6); the median absolute deviation keeps the start's
    fast transients out of it. Independent of any model."""
    d2 = np.concatenate([np.diff(v[np.isfinite(v)], 2) for r in records if channel in r.channels
                         for v in [r.channels[channel]]])
    scale = max(float(np.max([np.nanmax(np.abs(r.channels[channel])) for r in records if channel in r.channels])),
                1e-300)
    return max(1.4826 * float(np.median(np.abs(d2))) / math.sqrt(6.0), 1e-9 * scale)


@dataclass(frozen=True)
class FitResult(Results):
    """A fit: estimates with intervals, residuals, the fitted problem (``.problem``) and the problem as given."""

    problem: object         # the fitted problem (estimates in place, no fit section)
    given: object           # the problem as given, with its fit section
    records: tuple
    unknowns: tuple
    estimate: np.ndarray    # physical values of the unknowns
    covariance: np.ndarray  # of the physical values (NaN rows: not identifiable)
    identifiable: tuple     # per unknown: whether a measured channel depends on it at all
    sigma: dict             # channel -> (noise standard deviation, estimated?)
    spread: dict            # channel -> noise of the samples from their own scatter (``scatter``)
    residual_rms: dict      # record -> channel -> RMS
    samples: dict           # record -> channel -> number of measured samples
    fitted: tuple           # per record: {channel: model values at the record's samples}
    channels: tuple
    solver: dict
    reduced_chi2: float
    summary_file = "fit.json"

    @property
    def input_label(self) -> str:
        kind, what = self.given.calibration.input
        if kind == "channel":
            return f"the measured {what}, " + ("estimated as a signal (its own residuals and noise)"
                                               if self.solver["input"] == "estimated" else "taken as exact")
        return {"law": f"the law {what}", "profile": f"the profile {what}"}[kind]

    def timings(self) -> dict:
        return {"build_s": self.solver["build_s"], "solve_s": self.solver["solve_s"],
                **({"first_stage_s": self.solver["first_stage_s"]} if "first_stage_s" in self.solver else {})}

    # -- numbers ------------------------------------------------------------------------------------------------
    @property
    def standard_error(self) -> np.ndarray:
        return np.sqrt(np.diag(self.covariance))

    def correlation(self) -> np.ndarray:
        se = self.standard_error
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.covariance / np.outer(se, se)

    def labels(self) -> list:
        return [u.label(self.records) for u in self.unknowns]

    def warnings(self) -> list:
        """One plain sentence for every estimate the records cannot pin down, and what would; and for every
        channel whose residuals exceed the noise its samples show (the model misses part of it)."""
        out, measured = [], set(self.channels)
        if self.solver.get("mode_boundary"):
            out.append("the least squares lies on the boundary between two mode sequences (a pair of switches "
                       "appears or vanishes there, such as a rope that just goes slack): the estimate is the better "
                       "of the two, and its intervals take that one's switches as they are")
        if self.solver.get("f_static_on_f0"):
            out.append(f"log.f_static ended on log.f0 (within {ORDER_ACTIVE:g}): the records show no static friction "
                       "apart from the kinetic one, and f_static's interval is f0's, held to it; a record whose log "
                       "stays stuck longer after the take-up would separate them")
        for c, (sd, est) in self.sigma.items():
            rms = max(v[c] for v in self.residual_rms.values() if c in v)
            if rms > LACK_OF_FIT * self.spread[c]:
                out.append(f"{c}: the residuals (RMS up to {rms:.4g}) exceed the noise of its samples "
                           f"({self.spread[c]:.4g}, from their scatter): the model misses part of this channel (an "
                           "input that carries noise of its own, such as a measured torque, or dynamics the model "
                           "lacks), so the intervals, which take the model as exact, are too narrow")
        corr, labels = self.correlation(), self.labels()
        for k, u in enumerate(self.unknowns):
            label, est, se = labels[k], self.estimate[k], self.standard_error[k]
            need = next((INSTRUMENTS[c] for c in SEES.get(u.attr, ()) if c not in measured), None)
            hint = (f"; add {need}" if need else "; records that excite it more (another log mass, a longer "
                    "record) would pin it down")
            if not self.identifiable[k]:
                out.append(f"{label} is not identifiable: no measured channel depends on it, so it stays at its "
                           f"guess {u.guess:.6g} {_unit(u.key)}" + hint)
                continue
            partners = [labels[j] for j in range(len(labels)) if j != k and abs(corr[k, j]) > CORRELATED]
            if partners:
                out.append(f"{label} is not identifiable apart from {', '.join(partners)} (correlation above "
                           f"{CORRELATED:g})" + hint)
            elif 2 * Z95 * se > abs(est):
                out.append(f"{label} is poorly identified: its 95 % interval is wider than the estimate" + hint)
            if min(est - u.lo, u.hi - est) <= 1e-6 * max(abs(u.hi - u.lo), 1e-300):
                out.append(f"{label} ended at a bound ({est:.6g} {_unit(u.key)} in [{u.lo:g}, {u.hi:g}]): widen "
                           "the bounds in fit.parameters; its interval does not hold there")
        return out

    def entry(self, k: int) -> dict:
        """The k-th unknown's estimate, standard error, interval, guess, bounds and unit."""
        u, est, se = self.unknowns[k], float(self.estimate[k]), float(self.standard_error[k])
        known = self.identifiable[k] and math.isfinite(se)
        return {"estimate": est, "standard_error": se if known else None,
                "ci95_low": est - Z95 * se if known else None, "ci95_high": est + Z95 * se if known else None,
                "guess": u.guess, "lo": u.lo, "hi": u.hi, "unit": _unit(u.key), "identifiable": bool(known)}

    def summary(self) -> dict:
        """Parameters (by key path; per record below ``records``), correlations, noise, residuals, solver."""
        params = {}
        for k, u in enumerate(self.unknowns):
            if u.record is None:
                params[u.key] = self.entry(k)
            else:
                block = params.setdefault(u.key, {"per_record": True, "records": {}})
                block["records"][self.records[u.record].name] = self.entry(k)
        corr = self.correlation()
        return {
            "parameters": params,
            "correlation": {"parameters": self.labels(),
                            "matrix": [[None if not math.isfinite(v) else float(v) for v in row] for row in corr]},
            "residuals": {r.name: {c: {"rms": self.residual_rms[r.name][c], "samples": self.samples[r.name][c]}
                                   for c in self.residual_rms[r.name]} for r in self.records},
            "noise": {c: {"standard_deviation": s, "estimated": est, "from_scatter": self.spread[c]}
                      for c, (s, est) in self.sigma.items()},
            "reduced_chi2": self.reduced_chi2,
            "warnings": self.warnings(),
            "records": [{"name": r.name, "file": r.path, "samples": int(r.t.size),
                         "duration_s": float(r.t[-1] - r.t[0]), "channels": list(r.channels)} for r in self.records],
            "input": self.input_label,
            "iterations": self.solver["iterations"], "status": self.solver["status"],
            "solver": {k: v for k, v in self.solver.items() if k not in ("build_s", "solve_s", "first_stage_s")},
        }

    # -- files --------------------------------------------------------------------------------------------------
    def fitted_yaml(self) -> str:
        """The problem file with the estimates in place, its ``fit:`` section dropped, a comment block of intervals."""
        s, data = self.summary(), copy.deepcopy(self.problem.data)  # the estimates in place, no fit: section
        data["name"] = f"{self.given.name}_fitted"
        lines = [f"# {self.given.name}, fitted by softstart fit on {', '.join(r.name for r in self.records)}",
                 "# estimate, 95 % interval (Gauss-Newton covariance, normal approximation) and standard error:"]
        for k, label in enumerate(self.labels()):
            e = self.entry(k)
            ci = (f"[{e['ci95_low']:.6g}, {e['ci95_high']:.6g}], s.e. {e['standard_error']:.4g}"
                  if e["identifiable"] else "not identifiable")
            lines.append(f"#   {label} = {e['estimate']:.6g} {e['unit']}  {ci}")
        if any(u.record not in (None,) for u in self.unknowns):
            lines.append("# per-record values: the first record's is in the file")
        for w in s["warnings"]:
            lines.append(f"# WARNING: {w}")
        return "\n".join(lines) + "\n" + yaml.safe_dump(data, sort_keys=False, allow_unicode=False, width=100)

    def markdown(self) -> str:
        s = self.summary()
        lines = [f"# Fit of {self.given.name} on {len(self.records)} measured start(s)", "",
                 f"Input: {s['input']}; weighted least squares by multiple shooting, Ipopt "
                 f"({self.solver['hessian']} Hessian): {s['status']}, {s['iterations']} iterations. Intervals: "
                 "estimate +- 1.96 standard errors of the Gauss-Newton covariance"
                 + (", scaled by the residual variance of the channels whose noise was estimated." if any(
                     e for _, e in self.sigma.values()) and self.solver["input"] != "estimated" else "."), "",
                 "| parameter | unit | guess | estimate | standard error | 95 % interval | |",
                 "|---|---|---|---|---|---|---|"]
        for k, label in enumerate(self.labels()):
            e = self.entry(k)
            if e["identifiable"]:
                lines.append(f"| {label} | {e['unit']} | {e['guess']:.6g} | {e['estimate']:.6g} | "
                             f"{e['standard_error']:.4g} | [{e['ci95_low']:.6g}, {e['ci95_high']:.6g}] | |")
            else:
                lines.append(f"| {label} | {e['unit']} | {e['guess']:.6g} | {e['estimate']:.6g} | - | - | "
                             "not identifiable |")
        lines += ["", "## Noise and residuals", "", "Noise sd: given, or estimated "
                  + ("as the scatter (the input is estimated, and absorbs part of the residuals)"
                     if self.solver["input"] == "estimated" else "from the residuals")
                  + "; scatter: the samples' own noise from their second differences, with no model.", "",
                  "| channel | noise sd | | scatter | " + " | ".join(f"RMS {r.name}" for r in self.records) + " |",
                  "|---|---|---|---|" + "---|" * len(self.records)]
        for c, (sd, est) in self.sigma.items():
            how = ("given" if not est else "estimated") if c in self.channels else (
                "input: " + ("from its scatter" if est else "given"))
            lines.append(f"| {c} | {sd:.4g} | {how} | {self.spread[c]:.4g} | " + " | ".join(
                "-" if c not in self.residual_rms[r.name] else f"{self.residual_rms[r.name][c]:.4g}"
                for r in self.records) + " |")
        first = self.solver.get("first_stage")
        if first:
            lines += ["", f"First stage: {first['input']} (in {first['tracking_time_s']:g} s), from the guesses: "
                      + ("its estimate was the fit's first start" if first["converged"] else
                         "it did not converge, and the fit started from the guesses") + " (fit.json, solver.first_stage)."]
        starts = self.solver.get("starts", [])
        if len(starts) > 1:
            best = next(x for x in starts if x["chosen"])
            lines += ["", f"The first solve left a channel unexplained (cost {starts[0]['cost']:.6g}), so the fit was "
                      f"solved again from {len(starts) - 1} starts over the bounds; it went on from the lowest cost, "
                      f"{best['cost']:.6g} (fit.json, solver.starts)."]
        if "switching" in self.solver:
            lines += ["", "## Mode switches of the fitted model", "", "| record | time [s] | from | to |",
                      "|---|---|---|---|"]
            lines += [f"| {name} | {e['time_s']:.6g} | {e['from']} | {e['to']} |"
                      for name, events in self.solver["switching"].items() for e in events]
            if self.solver.get("mode_boundary"):
                lines += ["", "The estimates went round between two mode sequences (solver.mode_boundary): the fit "
                          "kept the better one, and the switches above are the fitted model's own at its estimate."]
        lines += ["", f"Reduced chi-square: {self.reduced_chi2:.4f}.", "", "## Correlations", "",
                  "| | " + " | ".join(self.labels()) + " |", "|---|" + "---|" * len(self.labels())]
        for label, row in zip(self.labels(), s["correlation"]["matrix"]):
            lines.append(f"| {label} | " + " | ".join("-" if v is None else f"{v:+.3f}" for v in row) + " |")
        if s["warnings"]:
            lines += ["", "## Warnings", ""] + [f"- {w}" for w in s["warnings"]]
        return "\n".join(lines) + "\n"

    def figures(self) -> dict:
        """fit_RECORD.png: measured against fitted for every channel, with the residuals below each."""
        figs = {}
        for r, model in zip(self.records, self.fitted):
            chans = [c for c in self.channels if c in r.channels]
            fig = figure(figsize=(8, 2.6 * len(chans)), layout="tight")
            axes = fig.subplots(2 * len(chans), 1, sharex=True,
                                gridspec_kw={"height_ratios": [3, 1] * len(chans)})
            t = r.t - r.t[0]
            for k, c in enumerate(chans):
                ax, axr = axes[2 * k], axes[2 * k + 1]
                meas = r.channels[c]
                ax.plot(t, meas, ".", ms=1.5, color="0.55", label="measured")
                ax.plot(t, model[c], color="C3", lw=1.0, label="fitted model")
                ax.set_ylabel(c), ax.grid(alpha=0.3), ax.legend(loc="best", fontsize=7)
                axr.plot(t, meas - model[c], ".", ms=1.0, color="C0")
                axr.axhline(0.0, color="k", lw=0.6)
                axr.set_ylabel("measured - fitted"), axr.grid(alpha=0.3)
            axes[0].set_title(f"{r.name}: measured and fitted")
            axes[-1].set_xlabel("time from the record's first sample t [s]")
            figs[f"fit_{r.name}.png"] = fig
        return figs

    def plot(self, ax=None) -> list:
        return list(self.figures().values())

    def file_summary(self) -> dict:
        return dict(header(self.given, with_modes=False), fit=self.summary())

    def write_files(self, tmp: Path, summary: dict) -> None:
        """``fitted.yaml``, ``fit.md`` and the figures (``fit.json`` is the summary)."""
        (tmp / "fitted.yaml").write_text(self.fitted_yaml(), encoding="utf-8")
        (tmp / "fit.md").write_text(self.markdown(), encoding="utf-8")
        summary["fit"]["figures"] = save(self.figures(), tmp)


def _set(data: dict, key: str, value: float) -> None:
    """Put a key path's value into a problem document, the rope's geometry removed where its stiffness replaces
    it (a boom given by its geometry is refused before the fit, ``Calibration``)."""
    section, name = key.split(".")
    body = data.setdefault(section, {})
    if key == "rope.c_N_per_m":
        for k in ("E_k_Pa", "d_m", "L_k_m"):
            body.pop(k, None)
    body[name] = value


class Calibration:
    """A fit prepared: the records read and checked, the unknowns laid out, the least-squares NLP built
    (``ls``), the first noise levels and what the records can identify; ``solve()`` gives the ``FitResult``."""

    def __init__(self, problem, records=None, hessian: str | None = None, compiled: bool = True,
                 track_s: float | None = None):
        t0 = time.perf_counter()
        s = problem.calibration
        if s is None:
            raise ProblemError(problem.source, "fit", "a fit: section (records, input, parameters) to calibrate on")
        self.problem, self.settings, self.hessian, self.compiled = problem, s, hessian or s.hessian, compiled
        recs = [r if isinstance(r, Record) else read_record(r, s.columns, s.trim) for r in (records or s.records)]
        if len(recs) != len(s.records) and s.per_record:
            raise ProblemError(problem.source, "fit.per_record", f"values for each of the {len(recs)} records")
        self.records, self.channels = recs, _check_channels(problem, recs)
        self.layout = layout = _Layout(problem, recs)
        for b in layout.bases:
            if any(u.key in ("boom.m_n_kg", "boom.c_n_N_per_m") for u in layout.unknowns) and "m_n_kg" not in (
                    b.data.get("boom") or {}):
                raise ProblemError(problem.source, "boom", "boom.m_n_kg and boom.c_n_N_per_m (not the geometry) to "
                                   "fit the boom's reduced mass or stiffness")
        drive = _drive(problem, s)
        self.track_s = track_s
        if track_s:
            drive = replace(drive, track_s=track_s)
        self.input, self.input_sigma, self.input_spread = self._measured_input(recs)
        free = self.input_sigma is not None
        # RK4 steps short against the fastest mode of every record's guess
        fastest = max(fastest_mode(b.params, closed_loop=drive.law is not None) for b in layout.bases)
        self.h = min(STEP_MAX_S, STEP_RESOLUTION / fastest)
        median = float(np.median(np.concatenate([np.diff(r.t) for r in recs])))
        # an estimated input has a variable at every sample and none between: the RK4 steps between two
        # samples are the block's (``substeps``), not points of the grid
        gap = max(float(np.max(np.diff(r.t))) for r in recs)
        substeps = max(1, math.ceil(gap / self.h * (1 - 1e-9))) if free else 1
        self.K = max(1, int(round(BLOCK_S / (median if free else min(median, self.h)))))
        if problem.params.hybrid:  # a shooting interval holds one switch at most: every sample its own interval
            self.K = 1
        self.series, self.where = _series(layout, drive, self.channels, self.h, self.K, samples_only=free)
        # the model options: the modes switch where the fit's own intervals say (``hybrid_modes``), exactly
        self.hybrid = problem.params.hybrid
        self.boundary = False  # a hybrid fit's estimate lies between two mode sequences (``_solve``)
        block = block_function(drive, self.channels, self.K, substeps, self.hybrid)
        n = len(layout.unknowns)
        self.theta0 = np.ones(n)
        self.maps = maps = layout.maps()
        self.slack = self.hybrid and (problem.params.slack > 0 or any(u.attr == "slack" for u in layout.unknowns))
        x_scale = np.full(6, 1e-12)  # node scaling from the guess's simulated states
        if self.hybrid:
            self.step, self.guards = block_function(drive, (), 1, substeps, True), guard_function(block)
            p0 = layout.bases[0].params
            self.guard_scales = np.array([p0.S_st] * 5 + [p0.steady["log_speed_m_s"]] * 2)
            self._slack_from_take_up()
            self.sequences = self._modes(self.theta0, None)
            for seq in self.sequences:
                x_scale = np.maximum(x_scale, np.abs(seq.nodes).max(axis=1))
        else:
            for m, srs in zip(maps, self.series):
                P = ca.DM(m.vector(ca.DM(self.theta0)))
                xs, _ = block.mapaccum(srs.nb)(initial_state(P), srs.t, srs.dte, srs.a, srs.u,
                                               ca.repmat(P, 1, srs.nb))
                x_scale = np.maximum(x_scale, np.abs(np.asarray(xs)).max(axis=1))
        self.ls = LeastSquares(self.series, maps, n, block, self.channels,
                               np.maximum(x_scale, 1e-6 * x_scale.max()), self.hessian, compiled,
                               self.input_sigma, self.slack, self.sequences if self.hybrid else None)
        self.lo = np.array([u.lo / u.scale for u in layout.unknowns])
        self.hi = np.array([u.hi / u.scale for u in layout.unknowns])
        self.spread = np.array([scatter(recs, c) for c in self.channels])
        self.sigma = np.array([s.noise.get(c, sd) for c, sd in zip(self.channels, self.spread)])  # first weights
        # a parameter no measured channel depends on: its Jacobian column is zero at the guess, exactly (the
        # derivative of an output it does not enter is a sum of exact zeros), whatever CasADi's sparsity says;
        # it stays at its guess
        _, J0 = self.ls.residuals(self.theta0, 1.0 / self.sigma)
        # the static resistance acts through the breakaway's time alone, which single shooting holds fixed
        breaks = self.hybrid and any(e.before[1] == "stuck" and e.after[1] != "stuck" for q in self.sequences
                                     for e in q.events)
        self.identifiable = tuple(bool(d and np.any(J0[:, k] != 0.0)) or (breaks and u.attr == "f_static")
                                  for k, (d, u) in enumerate(zip(self.ls.depends, layout.unknowns)))
        for k, ok in enumerate(self.identifiable):
            if not ok:
                self.lo[k] = self.hi[k] = 1.0
        self.build_seconds = time.perf_counter() - t0

    def _measured_input(self, recs) -> tuple:
        """(the measured input's channel or None, its noise level where it is estimated as a signal or None, the
        scatter of its samples): estimated where fit.noise gives its noise or its samples scatter by more than
        EXACT_INPUT of its largest value."""
        kind, what = self.settings.input
        if kind != "channel":
            return None, None, None
        spread = scatter(recs, what)
        big = max(float(np.nanmax(np.abs(r.channels[what]))) for r in recs)
        given = self.settings.noise.get(what)
        if self.track_s or (given is None and not spread > EXACT_INPUT * big):  # a first stage's input: exact
            return what, None, spread
        return what, float(spread if given is None else given), spread

    def _slack_from_take_up(self) -> None:
        """A hybrid fit's first slack from the records: the drum's free travel (its angle times r, the rope slack)
        up to the take-up each record shows (``take_up_time``), the median over the records it belongs to. A guess
        of the slack a few times off puts the take-up tens of samples from the record's, and a solve moves a switch
        by one sample interval at most."""
        layout = self.layout
        for k, u in enumerate(layout.unknowns):
            if u.attr != "slack":
                continue
            travel = []
            for i, (rec, m, srs) in enumerate(zip(self.records, self.maps, self.series)):
                t_up = take_up_time(rec)
                if u.record in (None, i) and t_up is not None:
                    travel.append(self._free_travel(ca.DM(m.vector(ca.DM(self.theta0))), srs, t_up))
            if travel:
                self.theta0[k] = min(max(float(np.median(travel)), u.lo), u.hi) / u.scale

    def _free_travel(self, P, srs, t_end) -> float:
        """The rope the drum reels in [m] from rest to t_end [s] with the rope slack and the log stuck."""
        K, nb = srs.t.shape
        t, dt, flags = srs.t.ravel(order="F"), srs.dt.ravel(order="F"), FLAGS[("slack", "stuck")]
        x = np.zeros(6)  # the drum angle from 0: its travel
        for j in range(K * nb):
            if dt[j] <= 0 or t[j] >= t_end:
                break
            share = (t_end - t[j]) / dt[j]  # xe: the state at the share (below 1) of the interval
            out = self.step(x, t[j], *srs.around(j, srs.ap), srs.u[:, j], P,
                            np.concatenate([flags, flags, np.zeros(1 + len(GUARDS))]), min(share, 1.0))
            x = np.asarray(out[0] if share >= 1 else out[3]).ravel()
        return float(P[VECTOR.index("r")]) * x[0]

    def _modes(self, theta, inputs) -> list:
        """Every record's ``ModeSequence`` under the scaled parameters theta and the input samples ``inputs``
        (every record's in a row; None: the measured ones)."""
        out, at = [], 0
        for m, srs in zip(self.maps, self.series):
            P = ca.DM(m.vector(ca.DM(theta)))
            A = srs.ap if inputs is None else np.asarray(inputs)[at:at + srs.ap.size]
            at += srs.ap.size
            out.append(hybrid_modes(self.step, self.guards, P, initial_state(P, self.slack), srs, A,
                                    self.problem.params.rope_model == "unilateral", self.guard_scales))
        return out

    def _solve(self, theta, weights, warm):
        """The least squares from theta (scaled) and ``warm`` (the other variables, or None); a hybrid fit's
        solved again under the modes of its estimate until they are those it was solved with."""
        ls = self.ls
        if not self.hybrid:
            return ls.solve(theta, self.lo, self.hi, weights, warm)
        if warm is None:  # a new start: its own modes
            self._set_modes(self._modes(theta, None))
        est, other = ls.solve(theta, self.lo, self.hi, weights, warm)
        iterations, seconds, solved = est.iterations, est.seconds, {}
        for _ in range(MODE_ROUNDS):
            seqs = self._modes(est.theta, est.inputs)
            taus = np.split(ls.tau, np.cumsum([max(len(q.events), 1) for q in self.sequences])[:-1])
            if all(new.same_kinds(old) and new.holds(tau[:len(new.events)])
                   for new, old, tau in zip(seqs, self.sequences, taus)):
                est.iterations, est.seconds = iterations, seconds
                return est, other
            solved[_signature(self.sequences)] = (est.cost, est, other, self.sequences, ls.tau.copy())
            if _signature(seqs) in solved:
                # the estimates go round between mode sequences: the least squares lies on their boundary (a
                # switch pair that appears or vanishes there, a rope that just goes slack); the lower of them
                cost, est, other, seqs, tau = min(solved.values(), key=lambda v: v[0])
                self._set_modes(seqs)
                ls.tau = tau
                est.iterations, est.seconds = iterations, seconds
                self.boundary = True
                return est, other
            self._set_modes(seqs)
            nodes = np.hstack([q.nodes for q in seqs]) / ls.x_scale[:, None]
            inputs = (est.inputs - ls.a_measured) / ls.input_scale if est.inputs is not None else np.zeros(0)
            est, other = ls.solve(est.theta, self.lo, self.hi, weights,
                                  np.concatenate([nodes.T.ravel(), inputs, ls.tau]))
            iterations, seconds = iterations + est.iterations, seconds + est.seconds
        raise NumericalFailure(f"{self.problem.source}: the fit's mode switches (the rope's take-up, the log's "
                               f"breakaway) did not settle in {MODE_ROUNDS} solves; give guesses closer to the "
                               "crane (initial.slack_m, log.f_static) or bounds that hold the truth")

    def _switching(self) -> dict:
        """Per record, the fitted model's mode switches: time [s from the record's first sample], modes before
        and after (rope/log)."""
        return {r.name: [{"time_s": te, "from": "/".join(a), "to": "/".join(b)} for te, a, b in q.switching()]
                for r, q in zip(self.records, self._modes(self._theta, self._inputs))}

    def _kept(self):
        """A hybrid fit's modes and switching times as solved last (None for the paper's model)."""
        return (self.sequences, self.ls.tau.copy()) if self.hybrid else None

    def _restore(self, kept) -> None:
        if kept is not None:
            self._set_modes(kept[0])
            self.ls.tau = kept[1]

    def _set_modes(self, seqs) -> None:
        self.sequences = seqs
        self.ls.set_modes(seqs)

    def _weights(self, sigma) -> np.ndarray:
        """1/sigma of the channels, then the estimated input's."""
        return 1.0 / np.concatenate([sigma] + ([[self.input_sigma]] if self.input_sigma is not None else []))

    def _input_cost(self, est) -> float:
        """The estimated input's weighted sum of squared residuals (0 for an exact input)."""
        if est.inputs is None:
            return 0.0
        e = (est.inputs - self.ls.a_measured) / self.input_sigma
        return float(e @ e)

    def first_stage(self) -> tuple[np.ndarray | None, dict, float] | None:
        """A hybrid fit on a measured input, with the drum speed measured in every record: the fit with that input
        taken as exact and the drum tracking the measured drum speed (``TRACK_S``), from the guesses. (Its
        estimate, scaled, or None where it did not converge; its entry of fit.json; its seconds); None where it
        does not apply."""
        if self.track_s or not (self.hybrid and self.input and all(r.has("drum_speed_rad_s") for r in self.records)):
            return None
        t0 = time.perf_counter()
        entry = {"input": f"the measured {self.input} taken as exact, the drum tracking the measured drum speed",
                 "tracking_time_s": TRACK_S, "from": self._from(self.theta0)}
        c = Calibration(self.problem, self.records, self.hessian, self.compiled, track_s=TRACK_S)
        try:
            est, _ = c._solve(c.theta0, c._weights(c.sigma), None)
        except NumericalFailure as e:
            entry.update(converged=False, iterations=0, reached=None, failed=str(e))
            return None, entry, time.perf_counter() - t0
        entry.update(converged=est.converged, iterations=int(est.iterations), reached=c._from(est.theta))
        return est.theta if est.converged else None, entry, time.perf_counter() - t0

    def solve(self) -> FitResult:
        """Solve (a hybrid fit on a measured input from its ``first_stage``), re-estimate the noise levels the file
        does not give and solve again while they move by more than ``SIGMA_RTOL``; then the covariance, residuals
        and fitted problem."""
        first = self.first_stage()
        ls, channels, series, layout = self.ls, self.channels, self.series, self.layout
        estimated = np.array([c not in self.settings.noise for c in channels])
        counts = np.array([sum(float(srs.mask[j].sum()) for srs in series) for j in range(len(channels))])
        free = int(sum(self.identifiable))
        total_iter, seconds, nodes, theta, sigma = 0, 0.0, None, self.theta0, self.sigma
        if first is not None and first[0] is not None:
            theta = first[0]
        stages = progress(range(MAX_SOLVES + 1), desc="fit", unit="solve")
        starts = []
        for stage in range(MAX_SOLVES if estimated.any() else 1):
            weights = sigma
            est, nodes = self._solve(theta, self._weights(weights), nodes)
            stages.update()
            total_iter += est.iterations
            seconds += est.seconds
            if stage == 0:
                starts.append(self._start(theta, est, weights))
                if self._unexplained(est, counts):
                    kept = self._kept()
                    for theta_s in self._starts():
                        try:
                            est_s, nodes_s = self._solve(theta_s, self._weights(weights), None)
                        except NumericalFailure as e:  # a hybrid start whose modes chatter: not a start
                            starts.append({"from": self._from(theta_s), "cost": None, "converged": False,
                                           "iterations": 0, "failed": str(e)})
                            continue
                        total_iter += est_s.iterations
                        seconds += est_s.seconds
                        starts.append(self._start(theta_s, est_s, weights))
                        if est_s.success and starts[-1]["cost"] < min(x["cost"] for x in starts[:-1]
                                                                      if x["cost"] is not None):
                            est, nodes, kept = est_s, nodes_s, self._kept()
                    self._restore(kept)
                best = min(range(len(starts)), key=lambda k: starts[k]["cost"] if starts[k]["converged"] else math.inf)
                for k, x in enumerate(starts):
                    x["chosen"] = k == best
            # the weighted residuals and Jacobian at the estimate (and its estimated input)
            r, J = ls.residuals(est.theta, 1.0 / weights, est.inputs)
            if self.hybrid:  # the switching times move with the parameters: the step of the whole KKT system
                cov_w, dz = ls.covariance(est.theta, nodes, self._weights(weights),
                                          [not k for k in self.identifiable], step=True)
                step = _step_in_standard_errors(dz, np.sqrt(np.abs(np.diag(cov_w))), est.theta,
                                                self.identifiable, self.lo, self.hi)
            else:
                step = _gauss_newton_step(r, J, est.theta, self.identifiable, self.lo, self.hi)
            if not est.converged and not step < STATIONARY:
                raise NumericalFailure(f"{self.problem.source}: the fit failed: Ipopt stopped with {est.status} "
                                       f"after {est.iterations} iterations; give guesses (the problem file's values) "
                                       "closer to the crane, bounds that hold the truth, or fit.hessian: exact")
            theta = est.theta
            # with an estimated input, the channels' levels stay their samples' scatter: the input absorbs part
            # of the residuals (the drum speed's were 7 % below its noise on tests/test_fit_measured_input.py's
            # records), which would narrow the intervals
            if not estimated.any() or est.inputs is not None:
                break
            raw, _ = ls.residuals(theta, np.ones(len(channels)), est.inputs)
            dof = np.maximum(counts - free * counts / counts.sum(), 1.0)
            new = np.where(estimated, np.sqrt(np.maximum(_by_channel(raw, series, len(channels)) / dof, 1e-300)),
                           sigma)
            moved = float(np.max(np.abs(new / sigma - 1.0)))
            sigma = new
            if moved < SIGMA_RTOL:
                break
        # the Gauss-Newton covariance, as a sandwich A^-1 B A^-1: A of the weights the fit used, B of the noise
        # levels (given, or the residuals'), so that it holds when the last solve's weights are a little off
        n = theta.size
        self._theta, self._inputs = theta, est.inputs
        ids = np.flatnonzero(self.identifiable)
        cov_z = np.full((n, n), np.nan)
        on_f0 = bool(self.hybrid and ls.on_order(theta, nodes, self._weights(sigma)).size)
        if est.inputs is not None or self.hybrid:
            # an estimated input or switching times: eliminated with the nodes, at the noise levels found
            cov_z = ls.covariance(theta, nodes, self._weights(sigma), [not k for k in self.identifiable])
        else:
            Jf = J[:, ids]
            A_inv = np.linalg.pinv(Jf.T @ Jf)
            Jb = Jf * np.tile(sigma / weights, r.size // len(channels))[:, None]
            cov_z[np.ix_(ids, ids)] = A_inv @ (Jb.T @ Jb) @ A_inv
        covariance = cov_z * np.outer(layout.scale, layout.scale)  # NaN rows and columns stay where they are
        estimate = theta * layout.scale
        rw = r * np.tile(weights / sigma, r.size // len(channels))
        red = float(rw @ rw) / max(float(counts.sum()) - free, 1.0)
        fitted, rms, samples = [], {}, {}
        inputs = ls.split(est.inputs) if est.inputs is not None else [None] * len(self.records)
        for rec, idx, y, a in zip(self.records, self.where, ls.outputs(theta, est.inputs), inputs):
            y = np.asarray(y)[:, idx]
            model = {c: y[j] for j, c in enumerate(channels)}
            fitted.append(model)
            rms[rec.name], samples[rec.name] = {}, {}
            for c in channels:
                if c in rec.channels:
                    ok = np.isfinite(rec.channels[c])
                    rms[rec.name][c] = float(np.sqrt(np.mean((rec.channels[c][ok] - model[c][ok]) ** 2)))
                    samples[rec.name][c] = int(ok.sum())
            if a is not None:  # the estimated input against its samples
                ok = np.isfinite(rec.channels[self.input])
                rms[rec.name][self.input] = float(np.sqrt(np.mean((rec.channels[self.input][ok]
                                                                   - a[:idx.size][ok]) ** 2)))
                samples[rec.name][self.input] = int(ok.sum())
        noise = {c: (float(sd), bool(e)) for c, sd, e in zip(channels, sigma, estimated)}
        spread = {c: float(v) for c, v in zip(channels, self.spread)}
        if est.inputs is not None:
            noise[self.input] = (self.input_sigma, self.input not in self.settings.noise)
            spread[self.input] = self.input_spread
        stages.close()
        return FitResult(_fitted(self.problem, layout, estimate), self.problem, tuple(self.records),
                         tuple(layout.unknowns), estimate, covariance, self.identifiable,
                         noise, spread, rms, samples, tuple(fitted), channels,
                         {"status": est.status, "iterations": total_iter, "hessian": self.hessian,
                          # a measured input estimated as a signal or taken as exact; else "law" or "profile"
                          "input": ("estimated" if est.inputs is not None else "exact") if self.input
                          else self.settings.input[0],
                          "gauss_newton_step_in_standard_errors": step, "stationary": bool(step < STATIONARY),
                          "solve_s": seconds, "build_s": self.build_seconds,
                          **({"switching": self._switching(), "mode_boundary": self.boundary,
                              "f_static_on_f0": on_f0} if self.hybrid else {}),
                          "shooting_intervals": int(sum(ls.n_nodes)), "samples_per_interval": self.K,
                          "rk4_step_max_s": self.h, "starts": starts,
                          **({"first_stage": first[1], "first_stage_s": first[2]} if first else {})}, red)

    def _start(self, theta0, est, weights) -> dict:
        """One start of the fit, for ``fit.json``: its first values (SI), the cost it reached (the weighted sum
        of squared residuals), whether Ipopt converged."""
        r, _ = self.ls.residuals(est.theta, 1.0 / weights, est.inputs)
        return {"from": self._from(theta0),
                "cost": float(r @ r) + self._input_cost(est),
                "converged": est.converged,
                "iterations": int(est.iterations)}

    def _from(self, theta0) -> dict:
        """A start's first values by key (SI)."""
        return {u.key: float(v * u.scale) for u, v in zip(self.layout.unknowns, theta0)}

    def _unexplained(self, est, counts) -> bool:
        """Whether a channel's residual RMS at the estimate ``est`` exceeds LACK_OF_FIT times its samples' noise
        (``counts``: each channel's samples)."""
        raw, _ = self.ls.residuals(est.theta, np.ones(len(self.channels)), est.inputs)
        rms = np.sqrt(_by_channel(raw, self.series, len(self.channels)) / np.maximum(counts, 1.0))
        return bool(np.any(rms > LACK_OF_FIT * self.spread))

    def _starts(self) -> list:
        """``STARTS`` first values (scaled) over the bounds: a seeded Latin hypercube, in the logarithm of each
        bound pair of one sign, linear otherwise; a parameter the records cannot identify stays at its guess."""
        rng = np.random.default_rng(STARTS_SEED)
        n = self.lo.size
        u = (np.argsort(rng.random((n, STARTS)), axis=1) + rng.random((n, STARTS))) / STARTS
        out = np.ones((STARTS, n))
        for k in range(n):
            lo, hi = self.lo[k], self.hi[k]
            if lo == hi:
                continue
            out[:, k] = (lo * (hi / lo) ** u[k] if lo > 0 else lo + (hi - lo) * u[k])
        # a static resistance below the kinetic one makes a log stop and break away again at once: f_static is
        # drawn at least as large as f0 (problem files must have it so)
        units = self.layout.unknowns
        for k, u_s in enumerate(units):
            for j, u_k in enumerate(units):
                if u_s.attr == "f_static" and u_k.attr == "f0" and u_s.record == u_k.record:
                    out[:, k] = np.minimum(np.maximum(out[:, k] * u_s.scale, out[:, j] * u_k.scale),
                                           u_s.hi) / u_s.scale
        return list(out)


def fit(problem, records=None, hessian: str | None = None, compiled: bool = True) -> FitResult:
    """Calibrate ``problem`` on the records of its ``fit:`` section (or ``records``: paths or ``Record``s);
    ``hessian``: "gauss-newton" or "exact" (default: the section's); ``compiled``: the intervals' derivatives
    compiled to C now where the disk cache lacks them (the default: a fit's structure is solved again by every
    fit of the same records' shape); otherwise from the cache, or built in the background for the next process
    (``ocp.compiled``)."""
    return Calibration(problem, records, hessian, compiled).solve()


def _signature(seqs) -> tuple:
    """Every record's switches (sample interval, modes before and after): what a hybrid solve assumed."""
    return tuple(tuple((e.k, e.before, e.after) for e in q.events) for q in seqs)


def _gauss_newton_step(r, J, theta, identifiable, lo, hi) -> float:
    """The largest Gauss-Newton step of the single-shooting least squares at ``theta`` (its weighted residuals
    ``r`` and their Jacobian ``J`` there), in standard errors of those weights: a check of the solution that does
    not rely on Ipopt's own test. Components that would leave an active bound do not count."""
    ids = np.flatnonzero(identifiable)
    if not ids.size:
        return 0.0
    Jf = J[:, ids]
    A_inv = np.linalg.pinv(Jf.T @ Jf)
    step, se = np.zeros(theta.size), np.ones(theta.size)
    step[ids] = -A_inv @ (Jf.T @ r)
    se[ids] = np.sqrt(np.maximum(np.diag(A_inv), 1e-300))
    return _step_in_standard_errors(step, se, theta, identifiable, lo, hi)


def _step_in_standard_errors(step, se, theta, identifiable, lo, hi) -> float:
    """The largest component of a step (scaled) in standard errors ``se``, over the identifiable parameters;
    components that would leave an active bound do not count."""
    ids = np.flatnonzero(identifiable)
    if not ids.size:
        return 0.0
    step, se, z = step[ids], np.maximum(se[ids], 1e-300), theta[ids]
    span = np.maximum(hi[ids] - lo[ids], 1e-300)
    blocked = ((z - lo[ids] <= 1e-9 * span) & (step < 0)) | ((hi[ids] - z <= 1e-9 * span) & (step > 0))
    return float(np.max(np.where(blocked, 0.0, np.abs(step) / se)))


def _by_channel(r: np.ndarray, series: list, n_ch: int) -> np.ndarray:
    """Sum of squares of the residuals per channel (residuals laid out as the records' n_ch x samples blocks)."""
    out, pos = np.zeros(n_ch), 0
    for srs in series:
        size = srs.y.size
        block = r[pos:pos + size].reshape(-1, n_ch).T
        out += (block ** 2).sum(axis=1)
        pos += size
    return out


def _fitted(problem, layout: _Layout, estimate) -> object:
    """The fitted problem: the problem document with the estimates in place (a per-record one: the first
    record's), its ``fit:`` section dropped, validated as a file."""
    data = copy.deepcopy(problem.data)
    data.pop("fit", None)
    for u, v in zip(layout.unknowns, estimate):
        if u.key != "initial.S_k0_N" and u.record in (None, 0):
            _set(data, u.key, float(v))
    return Problem.from_dict(data, problem.source)


#: noise of the synthetic records [each channel's unit]: a load cell and pin of about 1.5 % of the steady
#: load, a drum encoder's speed estimate, a pressure transducer's torque
SYNTHETIC_NOISE = {"drive_torque_Nm": 10.0, "drum_speed_rad_s": 0.02, "rope_tension_N": 150.0,
                   "boom_force_N": 150.0}


def synthetic_record(problem, t_end: float = 3.0, rate_Hz: float = 1000.0, noise: dict | None = None,
                     seed: int = 0, law=None) -> str:
    """CSV text of a start of ``problem`` (the abrupt start, or the ``DriveLaw`` ``law``) sampled at ``rate_Hz``
    over [0, t_end] [s] (CVODES, tight tolerances), with independent Gaussian noise of standard deviation
    ``noise[channel]`` on each channel."""
    noise = SYNTHETIC_NOISE if noise is None else noise
    tr = simulate(problem.params, "abrupt" if law is None else law,
                  SimulationSettings(t_end=t_end, dt_out=1.0 / rate_Hz, rtol=1e-10, atol=1e-12))
    rng = np.random.default_rng(seed)
    cols = {"t_s": tr.t}
    for c, sd in noise.items():
        clean = tr["log_travel_m"] if c == "log_position_m" else tr[c]
        cols[c] = clean + rng.normal(0.0, sd, tr.t.size)
    return csv_text(cols)


VERBS["fit"] = fit  # Problem.fit
