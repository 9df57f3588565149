"""softstart fit driven by measured inputs (torque, motor pressure, a profile CSV), and what the records cannot
identify; on records of the independent model (``tests/replay.py``), as in ``test_fit.py``."""

import math
import shutil

import numpy as np
import pytest
import yaml
from conftest import PAPER, ROOT
from replay import crane, measured_start, read_csv, table_command, write_csv
from test_fit import TRUTH, fit_problem

from softstart.problem import load


def test_boom_unidentifiable_from_drum_speed_and_torque(tmp_path):
    """Only the drum encoder and the torque: the boom does not act back on the rope, so no record depends on
    its stiffness or damping, and the fit says so, with the instrument that would."""
    p = fit_problem(tmp_path, 3, channels={"drive_torque_Nm": 10.0, "drum_speed_rad_s": 0.02}, t_end=1.0)
    r = p.fit()
    s = r.summary()
    for k in ("boom.c_n_N_per_m", "boom.b_n_N_s_per_m"):
        assert s["parameters"][k]["identifiable"] is False and s["parameters"][k]["standard_error"] is None
        assert s["parameters"][k]["estimate"] == s["parameters"][k]["guess"]
        assert any(w.startswith(f"{k} is not identifiable") and "load pin in the boom" in w for w in s["warnings"])
    assert s["parameters"]["rope.c_N_per_m"]["identifiable"] is True

@pytest.mark.slow  # suite budget (5.5 s): the measured pressure's test keeps a measured input in the default suite
def test_measured_torque_drives_a_smooth_start(tmp_path):
    """A valve ramp over 1 s, its measured torque the input (a first-order hold of 1 kHz samples follows a
    smooth start). An exact torque: the input is taken as exact and the intervals hold the truth. A torque with
    0.08 % noise of its own: the input is estimated as a signal, no channel is left unexplained, and the
    intervals hold the truth."""
    k = crane(PAPER)
    hold, top = k["r"] * k["S_k0"], 0.9 * k["Mp"] * k["iw"] * k["eta"]
    cmd, _ = table_command([0.0, 1.0], [hold, top], None)
    ramp = lambda t: cmd(t) if t <= 1.0 else top  # noqa: E731
    keys = ("rope.c_N_per_m", "rope.b_N_s_per_m", "log.f0")
    for torque_noise, treated in ((0.0, "exact"), (2.0, "estimated")):
        noise = {"drive_torque_Nm": torque_noise, "drum_speed_rad_s": 0.02, "rope_tension_N": 150.0}
        (tmp_path / str(torque_noise)).mkdir()
        p = fit_problem(tmp_path / str(torque_noise), 11, channels=noise, fit_input="drive_torque_Nm", command=ramp,
                        keys=keys, t_end=2.0)
        s = p.fit().summary()
        assert s["solver"]["input"] == treated
        assert not s["warnings"], s["warnings"]
        for key in keys:
            e = s["parameters"][key]
            assert abs(e["estimate"] - TRUTH[key]) < 3 * e["standard_error"], (key, e)


def test_motor_pressure_drives_the_model(tmp_path):
    """The measured motor pressure as the input (the problem's displacement turns it into torque), on a smooth
    ramp with a drum encoder and a rope load cell: the rope recovered. (With the load cell alone, from this guess,
    the fit stops in a local minimum and says so by its lack-of-fit warning.)"""
    disp = 2.0e-5  # [m^3/rev]
    k = crane(PAPER)
    hold, top = k["r"] * k["S_k0"], 0.9 * k["Mp"] * k["iw"] * k["eta"]
    cmd, _ = table_command([0.0, 1.0], [hold, top], None)
    ramp = lambda t: cmd(t) if t <= 1.0 else top  # noqa: E731
    cols = measured_start(k, 2.0, 1000.0, {"drive_torque_Nm": 0.0, "drum_speed_rad_s": 0.02, "rope_tension_N": 150.0},
                          4, ramp)
    cols["motor_pressure_Pa"] = 2 * math.pi * cols.pop("drive_torque_Nm") / (k["iw"] * k["eta"] * disp)
    write_csv(tmp_path / "ramp.csv", cols)
    d = yaml.safe_load(PAPER.read_text())
    d["drive"]["motor_displacement_m3_rev"] = disp
    d["rope"]["c_N_per_m"] = 8.0e5
    d["fit"] = {"records": ["ramp.csv"], "input": "motor_pressure_Pa",
                "parameters": {"rope.c_N_per_m": {"lo": 1e5, "hi": 2e6}}}
    (tmp_path / "fit.yaml").write_text(yaml.safe_dump(d), encoding="utf-8")
    e = load(tmp_path / "fit.yaml").fit().summary()["parameters"]["rope.c_N_per_m"]
    assert abs(e["estimate"] - TRUTH["rope.c_N_per_m"]) < 4 * e["standard_error"], e

def test_a_profile_csv_drives_the_model(tmp_path):
    """The committed optimal profile (results/paper/profile.csv) as the input: the command a PLC played, then the
    valve's rate limit until the characteristic takes over, as the README's rules of play say."""
    k = crane(PAPER)
    prof = read_csv(ROOT / "results" / "paper" / "profile.csv")
    cmd, _ = table_command(prof["t_s"], prof["drum_torque_Nm"], k["start"]["torque_rate_max_Nm_s"])
    cols = measured_start(k, 2.0, 1000.0, {"drum_speed_rad_s": 0.02, "rope_tension_N": 150.0}, 6, cmd)
    write_csv(tmp_path / "start.csv", cols)
    shutil.copy(ROOT / "results" / "paper" / "profile.csv", tmp_path / "profile.csv")
    d = yaml.safe_load(PAPER.read_text())
    d["rope"]["b_N_s_per_m"] = 1000.0
    d["fit"] = {"records": ["start.csv"], "input": "profile.csv",
                "parameters": {"rope.b_N_s_per_m": {"lo": 10, "hi": 5000}}}
    (tmp_path / "fit.yaml").write_text(yaml.safe_dump(d), encoding="utf-8")
    r = load(tmp_path / "fit.yaml").fit()
    e = r.summary()["parameters"]["rope.b_N_s_per_m"]
    assert r.input_label == f"the profile {tmp_path / 'profile.csv'}"
    assert abs(e["estimate"] - TRUTH["rope.b_N_s_per_m"]) < 4 * e["standard_error"], e


LOAD_CELL_DISPLACEMENT = 2.0e-5  # [m^3/rev] of the load-cell fits' motor


def _load_cell_record(path):
    """A 2-s record of the independent model at 1 kHz: the valve ramped over 1 s, the motor pressure (exact)
    and the rope load cell (150 N of noise), for the load-cell fits."""
    k = crane(PAPER)
    hold, top = k["r"] * k["S_k0"], 0.9 * k["Mp"] * k["iw"] * k["eta"]
    cmd, _ = table_command([0.0, 1.0], [hold, top], None)
    ramp = lambda t: cmd(t) if t <= 1.0 else top  # noqa: E731
    cols = measured_start(k, 2.0, 1000.0, {"drive_torque_Nm": 0.0, "rope_tension_N": 150.0}, 4, ramp)
    cols["motor_pressure_Pa"] = (2 * math.pi * cols.pop("drive_torque_Nm")
                                 / (k["iw"] * k["eta"] * LOAD_CELL_DISPLACEMENT))
    write_csv(path, cols)


@pytest.mark.slow  # suite budget: 8 s on an empty cache; test_fit_starts_lie_within_the_bounds stays
@pytest.mark.parametrize("guess", [3.0, 2.0, 1 / 3])
def test_a_load_cell_alone_finds_the_minimum_of_the_truth_from_a_guess_off(tmp_path, guess):
    """The rope load cell alone, the measured pressure driving the model, the stiffness guessed 2 or 3 times
    too stiff or 3 times too soft: the first solve may stop in a local minimum, which leaves the load cell
    unexplained; the starts over the bounds then reach the minimum a fit started at the truth reaches, and
    fit.json lists every start with its cost."""
    disp = LOAD_CELL_DISPLACEMENT
    _load_cell_record(tmp_path / "ramp.csv")
    estimates = {}
    for name, factor in (("truth", 1.0), ("off", guess)):
        d = yaml.safe_load(PAPER.read_text())
        d["drive"]["motor_displacement_m3_rev"] = disp
        d["rope"]["c_N_per_m"] = TRUTH["rope.c_N_per_m"] * factor
        d["fit"] = {"records": ["ramp.csv"], "input": "motor_pressure_Pa",
                    "parameters": {"rope.c_N_per_m": {"lo": 1e5, "hi": 2e6}}}
        (tmp_path / f"{name}.yaml").write_text(yaml.safe_dump(d), encoding="utf-8")
        r = load(tmp_path / f"{name}.yaml").fit()
        estimates[name] = r
    truth, off = estimates["truth"], estimates["off"]
    assert off.estimate[0] == pytest.approx(truth.estimate[0], abs=1e-3 * truth.standard_error[0])
    starts = off.solver["starts"]
    assert len(starts) > 1 or guess < 1  # from too stiff a guess the first solve stopped short
    assert sum(x["chosen"] for x in starts) == 1 and all(x["cost"] > 0 for x in starts)
    chosen = next(x for x in starts if x["chosen"])
    assert chosen["cost"] == min(x["cost"] for x in starts if x["converged"])


#: the load-cell fit of three parameters; each guessed off in turn (f0 by 1.6 up: 3 times 0.7 lies past its bounds)
LOAD_CELL_BOUNDS = {"rope.c_N_per_m": (1e5, 2e6), "rope.b_N_s_per_m": (10.0, 5000.0), "log.f0": (0.2, 1.2)}


@pytest.mark.slow  # suite budget: seven fits, 8 s
def test_a_load_cell_alone_reaches_the_truths_minimum_with_any_one_parameter_off(tmp_path):
    """The rope load cell alone, the measured pressure driving the model, the stiffness, the damping and f0
    estimated together, each one guessed 3 times off (f0: 1.6 times, and 3 times too low) while the others
    start at the truth: every fit ends at the minimum the fit started at the truth ends at."""
    disp = LOAD_CELL_DISPLACEMENT
    _load_cell_record(tmp_path / "ramp.csv")

    def fitted(name, key=None, factor=1.0):
        d = yaml.safe_load(PAPER.read_text())
        d["drive"]["motor_displacement_m3_rev"] = disp
        if key:
            sec, attr = key.split(".")
            d[sec][attr] = TRUTH[key] * factor
        d["fit"] = {"records": ["ramp.csv"], "input": "motor_pressure_Pa",
                    "parameters": {p: {"lo": lo, "hi": hi} for p, (lo, hi) in LOAD_CELL_BOUNDS.items()}}
        (tmp_path / f"{name}.yaml").write_text(yaml.safe_dump(d), encoding="utf-8")
        return load(tmp_path / f"{name}.yaml").fit()

    truth = fitted("truth")
    assert not truth.warnings(), truth.warnings()
    for key in LOAD_CELL_BOUNDS:
        for factor in (1.6 if key == "log.f0" else 3.0, 1 / 3):
            off = fitted(f"{key}_{factor:.3f}", key, factor)
            assert np.all(np.abs(off.estimate - truth.estimate) < 1e-3 * truth.standard_error), (key, factor)


def test_fit_starts_lie_within_the_bounds_and_repeat():
    """The multistart's points: a Latin hypercube within each parameter's bounds (one per stratum of the
    logarithm), the same on every run; a parameter the records cannot identify stays at its guess."""
    from types import SimpleNamespace

    from softstart.studies.fit import STARTS, Calibration

    class Fake:
        _starts = Calibration._starts
        layout = SimpleNamespace(unknowns=())  # no f0 and f_static pair to order
    fake = Fake()
    fake.lo, fake.hi = np.array([0.25, 0.5, 1.0]), np.array([4.0, 2.0, 1.0])
    a, b = np.array(fake._starts()), np.array(fake._starts())
    assert a.shape == (STARTS, 3) and np.array_equal(a, b)
    assert np.all(a[:, :2] >= fake.lo[:2]) and np.all(a[:, :2] <= fake.hi[:2]) and np.all(a[:, 2] == 1.0)
    for k in range(2):
        strata = np.floor(STARTS * np.log(a[:, k] / fake.lo[k]) / np.log(fake.hi[k] / fake.lo[k]))
        assert sorted(strata) == list(range(STARTS))
