"""Measured starts: CSV records of a real start, for ``softstart fit``.

A record is a CSV file with a header row: ``t_s`` [s], then any of the
channels in ``CHANNELS``, each in SI units and named as softstart's outputs
are. Samples may come at any rate, uniform or not. An empty cell or ``nan``
is a missing sample; anything else that is wrong is a ``ProblemError``
naming the file, the line and the column.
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


def read_record(path) -> Record:
    """Read and check a measured start (``ProblemError`` on any fault)."""
    path = Path(path)
    text = read_text(path, "an existing record (CSV)")
    rows = list(csv.reader(text.splitlines()))
    if not rows or not any(c.strip() for c in rows[0]):
        raise ProblemError(path, "line 1", f"a header row naming {TIME} and the measured channels; the file is empty")
    header = [c.strip() for c in rows[0]]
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
    return Record(str(path), t, channels)
