"""The ``fit:`` section: which measured starts calibrate which parameters of the model.

::

    fit:
      records: [measured/start_1280kg.csv, measured/start_600kg.csv]   # beside the problem file
      input: drive_torque_Nm        # the measured torque drives the model; or motor_pressure_Pa, a law, a profile CSV
      per_record: {log.m_kg: [1280, 600]}   # known values that differ per record (optional)
      parameters:                   # key paths to estimate, with bounds; the problem file's values are the guesses
        rope.c_N_per_m: {lo: 1.0e+5, hi: 2.0e+6}
        log.f0: {lo: 0.2, hi: 1.2, per_record: true}   # one value per record (the soil of that day)
      noise: {rope_tension_N: 150}  # standard deviations per channel [its unit]; estimated when absent
      initial_tension: problem      # problem: S_k0 as the problem gives it; estimated: one per record
      hessian: gauss-newton         # or exact
      columns:                      # a logger's own columns and units (optional): channel -> {column, unit}
        t_s: {column: "Time", unit: ms}
        rope_tension_N: {column: "LoadCell", unit: kN}
      trim: auto                    # the start found in each record (optional); or {start: auto, keep_s: 4.0}

Records are read when the fit runs (``records.read_record``); this module
checks the section's structure as the problem loads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from .drives import LAWS
from .errors import ProblemError
from .parameters import SYMBOLS, VECTOR
from .records import CHANNELS, QUANTITY, START_CHANNELS, TIME, UNITS

INPUT_CHANNELS = ("drive_torque_Nm", "motor_pressure_Pa")
#: problem-file key path -> Parameters attribute, for the parameters a fit may estimate or set per record
FITTABLE = {path: attr for attr, (_, path, _, _) in SYMBOLS.items() if attr in VECTOR and attr != "S_k0"}
#: the model options a fit estimates too (the slack start and breakaway): key -> ``Parameters`` attribute
FITTABLE.update({"initial.slack_m": "slack", "log.f_static": "f_static"})
KEYS = ("records", "input", "per_record", "parameters", "noise", "initial_tension", "hessian", "columns", "trim")
MAX_RECORDS = 50


@dataclass(frozen=True)
class Estimated:
    """A parameter to estimate: its key path, ``Parameters`` attribute, bounds and whether each record has its own."""

    key: str
    attr: str
    lo: float
    hi: float
    per_record: bool = False


@dataclass(frozen=True)
class FitSettings:
    """The validated ``fit:`` section (record paths resolved against the problem file's folder)."""

    records: tuple          # paths
    input: tuple            # ("channel", name) | ("law", name) | ("profile", path)
    per_record: dict        # key path -> tuple of values, one per record
    parameters: tuple       # Estimated
    noise: dict             # channel -> standard deviation [its unit]
    initial_tension: str = "problem"
    hessian: str = "gauss-newton"
    columns: dict | None = None  # channel -> (the logger's column, factor to SI); None: softstart's own columns
    trim: dict | None = None     # {"channels": start channels, most preferred first, "keep_s": [s]}; None: as recorded


def _number(file, key, v, words="a finite number"):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ProblemError(file, key, words, v)
    return float(v)


def _fittable(file, where, key):
    if key not in FITTABLE:
        raise ProblemError(file, f"{where}.{key}", "a physical key path of the model's parameters, one of "
                           + ", ".join(FITTABLE), key)
    return str(key)


def _folder(file) -> Path:
    f = Path(str(file))
    return f.parent if f.suffix else Path(".")


def parse_fit(file, raw, problem, schema) -> FitSettings | None:
    """The validated ``fit:`` section ``raw`` of ``problem`` (None when absent); ``schema``: the problem file's,
    whose value rules the bounds obey."""
    if raw is None:
        return None
    if not isinstance(raw, dict) or not raw:
        raise ProblemError(file, "fit", "a mapping with records, input and parameters", raw)
    for k in raw:
        if k not in KEYS:
            raise ProblemError(file, f"fit.{k}", f"one of the keys {', '.join(KEYS)}", k)
    for k in ("records", "input", "parameters"):
        if k not in raw:
            raise ProblemError(file, f"fit.{k}", "this key")
    recs = raw["records"]
    if isinstance(recs, str):
        recs = [recs]
    if not isinstance(recs, list) or not recs or not all(isinstance(r, str) and r.strip() for r in recs):
        raise ProblemError(file, "fit.records", "a list of CSV files of measured starts, beside the problem file",
                           raw["records"])
    if len(recs) > MAX_RECORDS:
        raise ProblemError(file, "fit.records", f"at most {MAX_RECORDS} records", len(recs))
    if len(set(recs)) != len(recs):
        raise ProblemError(file, "fit.records", "each record once", recs)
    if len({Path(r).stem for r in recs}) != len(recs):
        raise ProblemError(file, "fit.records", "records with distinct file names (the figures are named after them)",
                           recs)
    folder = _folder(file)
    records = tuple(str(folder / r) for r in recs)
    given = raw["input"]
    if not isinstance(given, str):
        raise ProblemError(file, "fit.input", f"a measured channel ({', '.join(INPUT_CHANNELS)}), a law name or a "
                           "profile CSV", given)
    if given in INPUT_CHANNELS:
        inp = ("channel", given)
        if given == "motor_pressure_Pa" and problem.params.motor_displacement_m3_rev is None:
            raise ProblemError(file, "drive.motor_displacement_m3_rev", "the motor displacement, to turn "
                               "fit.input motor_pressure_Pa into a torque")
    elif given in LAWS:
        if LAWS[given].optimised:
            raise ProblemError(file, "fit.input", "a law that plays a fixed command: "
                               + ", ".join(n for n, law in LAWS.items() if not law.optimised)
                               + " (an optimised law depends on the parameters being fitted: give its profile CSV)",
                               given)
        inp = ("law", given)
    elif given.endswith(".csv"):
        inp = ("profile", str(folder / given))
    else:
        raise ProblemError(file, "fit.input", f"a measured channel ({', '.join(INPUT_CHANNELS)}), a law among "
                           f"{', '.join(LAWS)}, or a profile CSV (t_s, drum_torque_Nm)", given)
    per = raw.get("per_record") or {}
    if not isinstance(per, dict):
        raise ProblemError(file, "fit.per_record", "a mapping of key paths to lists, one value per record", per)
    per_record = {}
    for key, vs in per.items():
        key = _fittable(file, "fit.per_record", key)
        if not isinstance(vs, list) or len(vs) != len(records):
            raise ProblemError(file, f"fit.per_record.{key}", f"a list of {len(records)} values, one per record", vs)
        vals = tuple(_number(file, f"fit.per_record.{key}[{i}]", v) for i, v in enumerate(vs))
        for i, v in enumerate(vals):
            try:
                problem.with_overrides({key: v, "fit": None})
            except ProblemError as e:
                raise ProblemError(file, f"fit.per_record.{key}[{i}]", e.expected, v) from None
        per_record[key] = vals
    pars = raw["parameters"]
    if not isinstance(pars, dict) or not pars:
        raise ProblemError(file, "fit.parameters", "a mapping of key paths to bounds {lo: ..., hi: ...}", pars)
    estimated = []
    for key, spec in pars.items():
        key = _fittable(file, "fit.parameters", key)
        where = f"fit.parameters.{key}"
        if key in per_record:
            raise ProblemError(file, where, "a parameter either known per record (fit.per_record) or estimated, "
                               "not both", key)
        if not isinstance(spec, dict):
            raise ProblemError(file, where, "a mapping {lo: ..., hi: ...} of the bounds [the key's unit]", spec)
        for k in spec:
            if k not in ("lo", "hi", "per_record"):
                raise ProblemError(file, f"{where}.{k}", "one of the keys lo, hi, per_record", k)
        for k in ("lo", "hi"):
            if k not in spec:
                raise ProblemError(file, f"{where}.{k}", "this bound [the key's unit]")
        lo, hi = _number(file, f"{where}.lo", spec["lo"]), _number(file, f"{where}.hi", spec["hi"])
        if not lo < hi:
            raise ProblemError(file, f"{where}.hi", f"an upper bound above lo = {lo:g}", hi)
        section, name = key.split(".")
        rule = schema[section][name].check
        for k, v in (("lo", lo), ("hi", hi)):
            if not rule.ok(v):
                raise ProblemError(file, f"{where}.{k}", f"{rule.words} (a bound of {key})", v)
        own = spec.get("per_record", False)
        if not isinstance(own, bool):
            raise ProblemError(file, f"{where}.per_record", "true or false", own)
        attr = FITTABLE[key]
        guess = getattr(problem.params, attr)
        if guess is None:
            raise ProblemError(file, key, f"a starting guess in the problem file to estimate {key} (a log held by "
                               "static friction)")
        if key == "initial.slack_m" and not lo > 0:
            raise ProblemError(file, f"{where}.lo", "a positive lower bound: a fit of initial.slack_m models a rope "
                               "with slack (no slack: leave it out)", lo)
        if not lo <= guess <= hi:
            raise ProblemError(file, key, f"a starting guess inside the bounds [{lo:g}, {hi:g}] of {where}", guess)
        estimated.append(Estimated(key, attr, lo, hi, own))
    noise = raw.get("noise") or {}
    if not isinstance(noise, dict):
        raise ProblemError(file, "fit.noise", "a mapping of channels to standard deviations [their units]", noise)
    sigmas = {}
    for ch, v in noise.items():
        if ch not in CHANNELS:
            raise ProblemError(file, f"fit.noise.{ch}", f"a channel among {', '.join(CHANNELS)}", ch)
        s = _number(file, f"fit.noise.{ch}", v, "a positive standard deviation [the channel's unit]")
        if s <= 0:
            raise ProblemError(file, f"fit.noise.{ch}", "a positive standard deviation [the channel's unit]", v)
        sigmas[ch] = s
    init = raw.get("initial_tension", "problem")
    if init not in ("problem", "estimated"):
        raise ProblemError(file, "fit.initial_tension", "problem (S_k0 as the problem gives it, under the fitted "
                           "values) or estimated (one per record)", init)
    hess = raw.get("hessian", "gauss-newton")
    if hess not in ("gauss-newton", "exact"):
        raise ProblemError(file, "fit.hessian", "gauss-newton or exact", hess)
    return FitSettings(records, inp, per_record, tuple(estimated), sigmas, init, hess,
                       _columns(file, raw.get("columns")), _trim(file, raw.get("trim"), inp))


def _columns(file, raw) -> dict | None:
    """``fit.columns``: {channel: (column, factor to SI)}, with t_s among them."""
    if raw is None:
        return None
    if not isinstance(raw, dict) or not raw:
        raise ProblemError(file, "fit.columns", "a mapping of channels (and t_s) to {column, unit}", raw)
    out = {}
    for channel, spec in raw.items():
        key = f"fit.columns.{channel}"
        if channel not in QUANTITY:
            raise ProblemError(file, key, f"{TIME} or a channel among {', '.join(CHANNELS)}", channel)
        if not isinstance(spec, dict) or set(spec) != {"column", "unit"}:
            raise ProblemError(file, key, "a mapping with column (the logger's header) and unit", spec)
        if not isinstance(spec["column"], str) or not spec["column"].strip():
            raise ProblemError(file, f"{key}.column", "the logger's column header, a string", spec["column"])
        units = UNITS[QUANTITY[channel]]
        if spec["unit"] not in units:
            raise ProblemError(file, f"{key}.unit", f"a unit of {QUANTITY[channel]}: {', '.join(units)}", spec["unit"])
        out[str(channel)] = (spec["column"].strip(), units[spec["unit"]])
    if TIME not in out:
        raise ProblemError(file, f"fit.columns.{TIME}", "the column of the sample times and its unit (s or ms)")
    names = [c for c, _ in out.values()]
    dup = next((c for c in names if names.count(c) > 1), None)
    if dup is not None:
        raise ProblemError(file, "fit.columns", "each logger column for one channel only", dup)
    return out


def _trim(file, raw, inp) -> dict | None:
    """``fit.trim``: auto, or {start: auto, keep_s}; the start channels with the fit's input first."""
    if raw is None:
        return None
    keep = math.inf
    if isinstance(raw, dict):
        if set(raw) - {"start", "keep_s"} or raw.get("start") != "auto":
            raise ProblemError(file, "fit.trim", "auto, or a mapping {start: auto, keep_s: the seconds to keep after "
                               "the start}", raw)
        if "keep_s" in raw:
            keep = _number(file, "fit.trim.keep_s", raw["keep_s"], "a positive time [s]")
            if keep <= 0:
                raise ProblemError(file, "fit.trim.keep_s", "a positive time [s]", raw["keep_s"])
    elif raw != "auto":
        raise ProblemError(file, "fit.trim", "auto, or a mapping {start: auto, keep_s: the seconds to keep after the "
                           "start}", raw)
    first = (inp[1],) if inp[0] == "channel" else ()
    return {"channels": first + tuple(c for c in START_CHANNELS if c not in first), "keep_s": keep}
