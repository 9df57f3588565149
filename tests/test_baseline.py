"""The abrupt-start baseline against the model notes' independent figures."""

import math

import numpy as np
import pytest

from softstart.drives import AbruptStart
from softstart.simulation import SimulationSettings, simulate

# Independent figures from shared/model-notes.md (not softstart's output): abrupt
# start, S_k0 = S_st, 12 s, adaptive integrator, rtol 1e-9.
NOTES_PEAKS = {"drive_torque_Nm": 4.22e3, "rope_tension_N": 21.6e3, "boom_force_N": 26.3e3,
               "drum_speed_rad_s": 6.76}
NOTES_STEADY = {"drum_speed_rad_s": 6.23, "log_speed_m_s": 0.619, "rope_tension_N": 9.09e3,
                "boom_force_N": 8.78e3, "drive_torque_Nm": 0.909e3}
PAPER_LOG_SPEED_PEAK = 1.20  # the paper's Table 1


@pytest.mark.parametrize("name", sorted(NOTES_PEAKS))
def test_peaks_match_independent_figures(paper_baseline, name):
    assert paper_baseline.peak(name)[1] == pytest.approx(NOTES_PEAKS[name], rel=0.03)


def test_log_speed_peak_near_paper(paper_baseline):
    assert paper_baseline.peak("log_speed_m_s")[1] == pytest.approx(PAPER_LOG_SPEED_PEAK, rel=0.10)


@pytest.mark.parametrize("name", sorted(NOTES_STEADY))
def test_exact_steady_state_matches_notes(paper, name):
    # the notes give three figures; the analytic values must round to them
    assert paper.params.steady[name] == pytest.approx(NOTES_STEADY[name], rel=2e-3)


def test_steady_state_is_a_root_of_the_characteristic(paper):
    p = paper.params
    ss = p.steady
    assert p.motor_drum_torque(ss["drum_speed_rad_s"]) == pytest.approx(p.r * p.S_st, rel=1e-12)
    # on the falling branch: stable
    h = 1e-6
    slope = (p.motor_drum_torque(ss["drum_speed_rad_s"] + h) - p.motor_drum_torque(ss["drum_speed_rad_s"] - h))
    assert slope < 0


@pytest.mark.parametrize("name", ["drive_torque_Nm", "rope_tension_N", "drum_speed_rad_s", "log_speed_m_s",
                                  "rope_stretch_m"])
def test_simulation_settles_on_the_exact_steady_state(paper_baseline, name):
    assert paper_baseline[name][-1] == pytest.approx(paper_baseline.steady[name], rel=1e-3)


def test_boom_settles_on_the_exact_steady_state(paper):
    # the boom is lightly damped (b_n = 260 N*s/m): run longer and average out the ringing
    s = SimulationSettings(t_end=40.0, dt_out=1e-3)
    tr = simulate(paper.params, AbruptStart(), s)
    tail = tr.t > 30.0
    assert np.mean(tr["boom_force_N"][tail]) == pytest.approx(tr.steady["boom_force_N"], rel=1e-3)
    assert np.mean(tr["boom_deflection_m"][tail]) == pytest.approx(tr.steady["boom_deflection_m"], rel=1e-3)


def test_peak_drive_torque_is_the_characteristic_maximum(paper, paper_baseline):
    # the drum speed sweeps through the characteristic's maximum in the first milliseconds;
    # refining between output samples must find it
    assert paper_baseline.peak("drive_torque_Nm")[1] == pytest.approx(paper.params.motor_peak[1], rel=1e-6)


def test_energy_balance(paper):
    tr = simulate(paper.params, AbruptStart(), paper.simulation, energy=True)
    e = tr.energy_balance()
    motor = e["motor_work_J"]
    chain = (e["delta_chain_kinetic_J"] + e["delta_chain_potential_J"] + e["rope_dissipation_J"]
             + e["resistance_work_J"])
    assert abs(motor - chain) < 1e-6 * motor
    # the boom takes work from the rope force only; its own balance closes too
    boom = e["delta_boom_kinetic_J"] + e["delta_boom_potential_J"] + e["boom_dissipation_J"]
    assert abs(e["boom_input_work_J"] - boom) < 1e-6 * motor
    assert motor > 0 and e["resistance_work_J"] > 0.5 * motor


def test_overloads_are_peak_over_exact_steady(paper_baseline):
    s = paper_baseline.summary()
    for name, ol in s["overload"].items():
        assert ol == pytest.approx(s["peak"][name] / s["steady"][name], rel=1e-12)
    assert 4.4 < s["overload"]["drive_torque_Nm"] < 4.8
    assert 2.3 < s["overload"]["rope_tension_N"] < 2.5
    assert 2.9 < s["overload"]["boom_force_N"] < 3.1


def test_settle_time_is_last_exit_from_band(paper_baseline):
    tr = paper_baseline
    ts = tr.settle_time("rope_tension_N")
    ss = tr.steady["rope_tension_N"]
    after = tr.t >= ts
    assert np.all(np.abs(tr["rope_tension_N"][after] - ss) <= 0.02 * ss)
    just_before = np.flatnonzero(tr.t < ts)[-1]
    assert abs(tr["rope_tension_N"][just_before] - ss) > 0.02 * ss


def test_log_never_slides_back_with_holding_tension(paper_baseline):
    assert paper_baseline.summary()["min_log_speed_after_start_m_s"] >= 0.0
    assert math.isclose(paper_baseline["log_speed_m_s"][0], 0.0)
