"""Measured starts: CSV records of a real start, for ``softstart fit``.

A record is a CSV file with a header row: ``t_s`` [s], then any of the
channels in ``CHANNELS``, each in SI units and named as softstart's outputs
are. Samples may come at any rate, uniform or not. An empty cell or ``nan``
is a missing sample; anything else that is wrong is a ``ProblemError``
naming the file, the line and the column.

A logger's own file reads through ``columns`` (``fit.columns``): each channel
(and ``t_s``) named by its column and unit, converted to SI (``UNITS``); the
logger's other columns are not read. ``trim`` (``fit.trim``) finds the start
in a record that idles before it: the first sample where a channel rises
above its idle level (``start_of``) becomes t = 0.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import ProblemError, read_text

#: channel -> what it measures; every name carries its SI unit
CHANNELS = {
    "drive_torque_Nm": "drive torque at the drum M (from the motor pressure and displacement)",
    "motor_pressure_Pa": "motor pressure difference (torque = pressure*displacement/(2*pi) at the motor shaft)",
    "drum_speed_rad_s": "drum speed beta_dot (drum encoder)",
    "rope_tension_N": "rope tension S (load cell in the rope)",
    "boom_force_N": "boom elastic force c_n*u (load pin in the boom)",
    "log_speed_m_s": "log speed x_dot",
    "log_position_m": "log travel x from its position at rest",
}
TIME = "t_s"
MAX_SAMPLES = 2_000_000  # samples of one record
#: the units a logger's column may be in, per quantity, with their factor to SI
UNITS = {"s": {"s": 1.0, "ms": 1e-3},
         "N*m": {"N*m": 1.0, "Nm": 1.0, "kN*m": 1e3, "kNm": 1e3},
         "Pa": {"Pa": 1.0, "kPa": 1e3, "bar": 1e5, "MPa": 1e6},
         "rad/s": {"rad/s": 1.0, "rpm": 2.0 * math.pi / 60.0},
         "N": {"N": 1.0, "kN": 1e3},
         "m/s": {"m/s": 1.0, "mm/s": 1e-3},
         "m": {"m": 1.0, "mm": 1e-3}}
QUANTITY = {TIME: "s", "drive_torque_Nm": "N*m", "motor_pressure_Pa": "Pa", "drum_speed_rad_s": "rad/s",
            "rope_tension_N": "N", "boom_force_N": "N", "log_speed_m_s": "m/s", "log_position_m": "m"}
#: the start's search: the idle level is the median of the first IDLE_SAMPLES samples (at least), its noise
#: 1.4826 times their median absolute deviation; the start is the first sample above the idle level by
#: RISE_SIGMAS noise levels and RISE_SHARE of the channel's whole rise
IDLE_SAMPLES, IDLE_SHARE, RISE_SIGMAS, RISE_SHARE = 5, 0.02, 5.0, 0.05
#: the channels whose rise marks the start, the fit's input first where it is a channel
START_CHANNELS = ("drive_torque_Nm", "motor_pressure_Pa", "drum_speed_rad_s")


@dataclass(frozen=True)
class Record:
    """One measured start: sample times [s] and the measured channels (NaN: a missing sample)."""

    path: str
    t: np.ndarray
    channels: dict  # channel name -> np.ndarray, same length as t

    @property
    def name(self) -> str:
        """The file's stem: what figures and tables call the record."""
        return Path(self.path).stem

    def has(self, channel: str) -> bool:
        """Whether the channel is in the file with at least one sample."""
        return channel in self.channels and bool(np.isfinite(self.channels[channel]).any())


def cell(path, line: int, column: str, text: str) -> float:
    s = text.strip()
    if s == "" or s.lower() == "nan":
        return math.nan
    try:
        v = float(s)
    except ValueError:
        raise ProblemError(path, f"line {line}, column {column}", "a number in SI units, or an empty cell for a "
                           "missing sample", s) from None
    if math.isinf(v):
        raise ProblemError(path, f"line {line}, column {column}", "a finite number", s)
    return v


def read_record(path, columns: dict | None = None, trim: dict | None = None) -> Record:
    """Read and check a measured start (``ProblemError`` on any fault). ``columns``: {channel: (the logger's
    column, factor to SI)}, its other columns unread; ``trim``: {"channels": the channels whose rise marks the
    start, in order of preference, "keep_s": how long after the start to keep [s] (inf: to the end)}."""
    path = Path(path)
    text = read_text(path, "an existing record (CSV)")
    rows = list(csv.reader(text.splitlines()))
    if not rows or not any(c.strip() for c in rows[0]):
        raise ProblemError(path, "line 1", f"a header row naming {TIME} and the measured channels; the file is empty")
    header = [c.strip() for c in rows[0]]
    factors = None
    if columns is not None:
        rows, header, factors = _logger_columns(path, rows, header, columns)
    for k, name in enumerate(header):
        if name != TIME and name not in CHANNELS:
            raise ProblemError(path, f"line 1, column {k + 1}", f"{TIME} or a channel among {', '.join(CHANNELS)}",
                               name)
        if header.index(name) != k:
            raise ProblemError(path, f"line 1, column {k + 1}", "each column once", name)
    if TIME not in header:
        raise ProblemError(path, "line 1", f"a column {TIME} (the sample times [s])")
    if len(header) < 2:
        raise ProblemError(path, "line 1", f"at least one channel beside {TIME}, among {', '.join(CHANNELS)}")
    data = [(i + 2, r) for i, r in enumerate(rows[1:]) if any(c.strip() for c in r)]
    if len(data) < 2:
        raise ProblemError(path, "(data)", "at least two samples below the header; the record is empty")
    if len(data) > MAX_SAMPLES:
        raise ProblemError(path, "(data)", f"at most {MAX_SAMPLES:.0e} samples", len(data))
    values = np.empty((len(data), len(header)))
    for i, (line, r) in enumerate(data):
        if len(r) != len(header):
            raise ProblemError(path, f"line {line}", f"{len(header)} cells, one per column of the header", len(r))
        for k, name in enumerate(header):
            values[i, k] = cell(path, line, name, r[k])
    t = values[:, header.index(TIME)]
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise ProblemError(path, f"line {data[bad[0]][0]}, column {TIME}", "a sample time in every row")
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        line = data[back[0] + 1][0]
        raise ProblemError(path, f"line {line}, column {TIME}", f"a time after the previous row's "
                           f"{t[back[0]]:.10g} s (times must increase)", float(t[back[0] + 1]))
    channels = {name: values[:, k] for k, name in enumerate(header) if name != TIME}
    for name, v in channels.items():
        if not np.isfinite(v).any():
            raise ProblemError(path, f"column {name}", "at least one sample (the column is empty)")
    if factors is not None:
        t = t * factors[TIME]
        channels = {name: v * factors[name] for name, v in channels.items()}
    if trim is not None:
        t, channels = _trimmed(path, t, channels, trim)
    return Record(str(path), t, channels)


def _logger_columns(path, rows, header, columns: dict):
    """(rows, header, {channel: factor}) of a logger's file: the columns that ``columns`` names, renamed to their
    channels, in the order of the file."""
    where = {}
    for channel, (name, _) in columns.items():
        if name not in header:
            raise ProblemError(path, "line 1", f"the column {name!r} that fit.columns.{channel} names; the file has "
                               + ", ".join(repr(h) for h in header))
        if header.count(name) > 1:
            raise ProblemError(path, "line 1", f"the column {name!r} once (fit.columns.{channel} names it)")
        where[header.index(name)] = channel
    keep = sorted(where)
    rows = [rows[0]] + [[r[k] if k < len(r) else "" for k in keep] if any(c.strip() for c in r) else r
                        for r in rows[1:]]
    return rows, [where[k] for k in keep], {channel: f for channel, (_, f) in columns.items()}


def start_of(t: np.ndarray, y: np.ndarray) -> int | None:
    """Index of the first sample where ``y`` rises above its idle level (see ``IDLE_SAMPLES``); None if it
    never does."""
    ok = np.isfinite(y)
    t, y, index = t[ok], y[ok], np.flatnonzero(ok)
    n = max(IDLE_SAMPLES, int(IDLE_SHARE * y.size))
    if y.size <= n:
        return None
    idle = float(np.median(y[:n]))
    sigma = 1.4826 * float(np.median(np.abs(y[:n] - idle)))
    rise = float(np.max(y)) - idle
    if rise <= 0:
        return None
    above = np.flatnonzero(y > idle + max(RISE_SIGMAS * sigma, RISE_SHARE * rise))
    return int(index[above[0]]) if above.size else None


def _trimmed(path, t, channels: dict, trim: dict):
    """The record from its start (t = 0 there) to ``keep_s`` after it."""
    channel = next((c for c in trim["channels"] if c in channels and np.isfinite(channels[c]).any()), None)
    if channel is None:
        raise ProblemError(path, "(columns)", "a channel whose rise marks the start for fit.trim: "
                           + ", ".join(trim["channels"]))
    k = start_of(t, channels[channel])
    if k is None:
        raise ProblemError(path, f"column {channel}", "a rise above its idle level for fit.trim: auto to find the "
                           "start by (the channel stays at its first samples' level)")
    t = t - t[k]
    keep = (t >= 0) & (t <= trim["keep_s"] * (1 + 1e-12))
    if np.count_nonzero(keep) < 2:
        raise ProblemError(path, "fit.trim.keep_s", "a time long enough to keep at least two samples after the start",
                           trim["keep_s"])
    return t[keep], {name: v[keep] for name, v in channels.items()}
