"""A logger's own records (issue 32): its column names and units (fit.columns), and idle time before the
start (fit.trim: auto). A record rewritten as a logger writes it, with idle seconds before the start, reads as
the clean record and fits to the same numbers."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

import softstart
from softstart.errors import ProblemError
from softstart.records import read_record, start_of

ROOT = Path(__file__).resolve().parents[1]
CLEAN = ROOT / "problems" / "measured" / "paper_1280kg.csv"
#: the logger's columns: channel -> (header, unit, factor from SI to the unit)
LOGGER = {"t_s": ("Zeit", "ms", 1e3), "drive_torque_Nm": ("Moment", "kN*m", 1e-3),
          "drum_speed_rad_s": ("Trommel", "rpm", 60 / (2 * math.pi)), "rope_tension_N": ("Kraftmessdose", "kN", 1e-3),
          "boom_force_N": ("Ausleger", "kN", 1e-3)}
IDLE_S, T0_MS = 1.5, 12000.0


def logger_file(folder: Path, clean: Path = CLEAN, seed: int = 0, name: str = "logger.csv") -> Path:
    """``clean`` as a logger writes it: its own headers and units, a text column it keeps for itself, its clock
    starting at 12 s, and 1.5 s of idle (the holding loads, with the record's noise) before the start."""
    with open(clean, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    t = np.array([float(r["t_s"]) for r in rows])
    dt = float(np.median(np.diff(t)))
    rng = np.random.default_rng(seed)
    p = softstart.Problem.from_yaml(ROOT / "problems" / "paper_fit.yaml").params
    idle = {"drive_torque_Nm": p.r * p.S_initial, "drum_speed_rad_s": 0.0, "rope_tension_N": p.S_initial,
            "boom_force_N": p.S_initial * math.cos(p.theta)}
    noise = {"drive_torque_Nm": 30.0, "drum_speed_rad_s": 0.03, "rope_tension_N": 100.0, "boom_force_N": 100.0}
    n_idle = int(round(IDLE_S / dt))
    out = folder / name
    with open(out, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["Status"] + [LOGGER[c][0] for c in LOGGER])
        for k in range(n_idle):
            w.writerow(["idle", f"{T0_MS + (k - n_idle) * dt * 1e3:.10g}"]
                       + [f"{(idle[c] + noise[c] * rng.standard_normal()) * LOGGER[c][2]:.10g}" for c in idle])
        for r in rows:
            w.writerow(["run", f"{T0_MS + float(r['t_s']) * 1e3:.10g}"]
                       + [f"{float(r[c]) * LOGGER[c][2]:.10g}" for c in idle])
    return out


def columns() -> dict:
    return {c: {"column": h, "unit": u} for c, (h, u, _) in LOGGER.items()}


def logger_problem(folder: Path, **fit) -> Path:
    """problems/paper_fit.yaml fitting the logger's file of each record, with fit.columns and fit.trim."""
    d = yaml.safe_load((ROOT / "problems" / "paper_fit.yaml").read_text(encoding="utf-8"))
    recs = []
    for k, rec in enumerate(d["fit"]["records"]):
        path = logger_file(folder, ROOT / "problems" / rec, seed=k, name=f"logger_{Path(rec).stem}.csv")
        recs.append(path.name)
    d["fit"].update({"records": recs, "columns": columns(), "trim": "auto", **fit})
    path = folder / "paper_fit.yaml"
    path.write_text(yaml.safe_dump(d, sort_keys=False), encoding="utf-8")
    return path


def test_a_loggers_file_with_idle_time_reads_as_the_clean_record(tmp_path):
    problem = softstart.Problem.from_yaml(logger_problem(tmp_path))
    s = problem.calibration
    for path, rec in zip(s.records, softstart.Problem.from_yaml(ROOT / "problems" / "paper_fit.yaml")
                         .calibration.records):
        mine, clean = read_record(path, s.columns, s.trim), read_record(rec)
        assert mine.t.shape == clean.t.shape
        assert np.allclose(mine.t, clean.t, rtol=0, atol=1e-12)
        assert set(mine.channels) == set(clean.channels)
        for c, v in clean.channels.items():
            assert np.allclose(mine.channels[c], v, rtol=1e-9, atol=1e-9), c


def test_trim_keeps_the_stated_time_after_the_start(tmp_path):
    problem = softstart.Problem.from_yaml(logger_problem(tmp_path, trim={"start": "auto", "keep_s": 1.25}))
    s = problem.calibration
    rec = read_record(s.records[0], s.columns, s.trim)
    assert rec.t[0] == 0.0 and 1.25 - 1e-3 < rec.t[-1] <= 1.25 + 1e-9


def test_the_start_is_the_first_sample_of_the_rise():
    t = np.arange(400) * 1e-3
    rng = np.random.default_rng(3)
    y = 900 + 5 * rng.standard_normal(400)
    y[250:] += np.linspace(0, 2000, 150)  # a ramp from sample 250: 13.4 N*m a sample
    k = start_of(t, y)
    assert 250 < k <= 250 + 10  # five noise levels of 5 N*m and 5 % of the rise: within a few samples
    assert start_of(t, np.full(400, 3.0)) is None


@pytest.mark.parametrize("unit, factor", [("rpm", 2 * math.pi / 60), ("rad/s", 1.0)])
def test_units_convert_to_si(tmp_path, unit, factor):
    path = tmp_path / "r.csv"
    path.write_text("time,n,F\n0,0,9\n1,60,9.5\n", encoding="utf-8")
    rec = read_record(path, {"t_s": ("time", 1e-3), "drum_speed_rad_s": ("n", factor),
                             "rope_tension_N": ("F", 1e3)})
    assert rec.t[1] == pytest.approx(1e-3) and rec.channels["drum_speed_rad_s"][1] == pytest.approx(60 * factor)
    assert rec.channels["rope_tension_N"][1] == pytest.approx(9500.0)


def test_a_column_the_mapping_names_must_be_in_the_file(tmp_path):
    path = tmp_path / "r.csv"
    path.write_text("time,F\n0,9\n1,9.5\n", encoding="utf-8")
    with pytest.raises(ProblemError, match=r"the column 'n' that fit.columns.drum_speed_rad_s names"):
        read_record(path, {"t_s": ("time", 1e-3), "drum_speed_rad_s": ("n", 1.0)})


def test_a_loggers_file_fits_to_the_numbers_of_the_clean_one(tmp_path, capfd):
    """The committed example's fit on the logger's files, through the API (``softstart.fit``): the committed
    estimates; the result's figures and files, and its fitted problem with the estimates in place."""
    result = softstart.fit(softstart.Problem.from_yaml(logger_problem(tmp_path)))
    assert capfd.readouterr().err == ""  # stderr is not a terminal here: no progress bar
    mine = result.summary()["parameters"]
    clean = json.loads((ROOT / "results" / "paper_fit" / "fit" / "fit.json").read_text("utf-8"))["fit"]
    for key, e in clean["parameters"].items():
        assert mine[key]["estimate"] == pytest.approx(e["estimate"], rel=1e-6), key
    assert isinstance(result, softstart.FitResult) and result.problem.calibration is None
    est = dict(zip(result.labels(), result.estimate))
    assert result.problem.params.c == est["rope.c_N_per_m"] and result.problem.params.f0 == est["log.f0"]
    figs = result.plot()
    assert len(figs) == 2 and all(f.axes for f in figs)
    assert sorted(result.summary()["correlation"]["parameters"]) == sorted(clean["parameters"])
    out = result.write(tmp_path / "out")
    assert sorted(f.name for f in out.iterdir()) == sorted(
        ["fit.json", "fit.md", "fitted.yaml", "report.html"] + [f"fit_{r.name}.png" for r in result.records])
