"""Parameters: Rayleigh reduction, rope stiffness, problem-file forms, initial tension."""

import math

import numpy as np
import pytest
from conftest import PAPER

from softstart.parameters import boom_from_geometry, rope_stiffness
from softstart.problem import parse, read
from softstart.simulation import SimulationSettings, simulate


def test_pulley_at_midspan_gives_the_midspan_generalised_values():
    # eqs. (4) and (7): m* = m_c/2, c* = pi^4*EI/(2*L^3) at the middle of the boom
    L, m_c, EI = 6.0, 480.0, 3.1e7
    m_n, c_n = boom_from_geometry(L, L / 2, m_c, EI)
    assert m_n == pytest.approx(m_c / 2)
    assert c_n == pytest.approx(math.pi ** 4 * EI / (2 * L ** 3))


def test_reduction_is_energy_consistent():
    # the same ratio sin^2(pi a/L) divides mass and stiffness: the boom's natural
    # frequency does not depend on where it is reduced to
    L, m_c, EI = 6.0, 480.0, 3.1e7
    w = [math.sqrt(c / m) for m, c in (boom_from_geometry(L, a, m_c, EI) for a in (0.8, 1.7, 3.0, 4.4))]
    assert np.ptp(w) < 1e-9 * w[0]


def test_rope_stiffness_formula():
    assert rope_stiffness(1.3e11, 0.012, 36.0) == pytest.approx(1.3e11 * math.pi * 0.012 ** 2 / (4 * 36.0))


def _paper():
    return read(PAPER)


def test_geometry_forms_give_the_same_parameters():
    data = _paper()
    base = parse(data, "paper.yaml").params
    L, a = 6.0, 1.9
    s2 = math.sin(math.pi * a / L) ** 2
    data["boom"] = {"theta_rad": base.theta, "b_n_N_s_per_m": base.b_n, "L_m": L, "a_m": a,
                    "m_c_kg": base.m_n * 2 * s2, "EI_N_m2": base.c_n * 2 * L ** 3 * s2 / math.pi ** 4}
    E, d = 1.3e11, 0.012
    data["rope"] = {"alpha_rad": base.alpha, "b_N_s_per_m": base.b, "E_k_Pa": E, "d_m": d,
                    "L_k_m": E * math.pi * d * d / (4 * base.c)}
    geo = parse(data, "geometry.yaml").params
    for name in ("m_n", "c_n", "c"):
        assert getattr(geo, name) == pytest.approx(getattr(base, name), rel=1e-12)


def test_numbers_in_exponent_form_are_numbers():
    assert _paper()["rope"]["c_N_per_m"] == 4.082e5


def test_initial_tension_defaults_to_holding_and_can_be_set():
    data = _paper()
    p = parse(data, "paper.yaml").params
    assert p.S_k0 is None and p.S_initial == p.S_st
    data["initial"] = {"S_k0_N": 5000.0}
    assert parse(data, "set.yaml").params.S_initial == 5000.0


def test_without_initial_tension_the_log_slides_back():
    # shared/model-notes.md: with S_k0 = 0 the log first slides backwards
    data = _paper()
    data["initial"] = {"S_k0_N": 0}
    p = parse(data, "zero.yaml").params
    tr = simulate(p, "abrupt", SimulationSettings(t_end=1.0))
    assert tr.summary()["min_log_speed_after_start_m_s"] < 0


def test_drive_laws_by_name(paper):
    with pytest.raises(ValueError, match="known: abrupt, ramp, profile"):
        simulate(paper.params, "shaper")
    p, s = paper.params, SimulationSettings(t_end=2.0)
    ramp = simulate(p, "ramp", s, T_s=1.0, start_Nm=p.r * p.S_st, end_Nm=p.motor_drum_torque(0.0))
    abrupt = simulate(p, "abrupt", s)
    # a ramped torque limit starts more gently than the abrupt start
    assert ramp.overload("rope_tension_N") < abrupt.overload("rope_tension_N")
    assert ramp["drive_torque_Nm"][0] == pytest.approx(p.r * p.S_st)


def test_every_committed_yaml_file_reads_the_same_with_pyyaml():
    """PyYAML (YAML 1.1) reads a number such as 4.082e5 as a string; the files write 4.082e+5, which every YAML
    reader takes as a number, so ``Problem.from_dict(yaml.safe_load(...))`` equals ``Problem.from_yaml``."""
    from pathlib import Path

    import yaml

    from softstart import Problem
    root = Path(__file__).resolve().parents[1]
    files = sorted((root / "problems").glob("*.yaml"))
    assert files
    for f in files:
        d = yaml.safe_load(f.read_text(encoding="utf-8"))
        assert Problem.from_dict(d).params == Problem.from_yaml(f).params, f.name
    for f in sorted((root / "sweeps").glob("*.yaml")) + files:
        def walk(v):
            if isinstance(v, dict):
                for x in v.values():
                    walk(x)
            elif isinstance(v, list):
                for x in v:
                    walk(x)
            else:
                assert not (isinstance(v, str) and v.replace(".", "", 1).replace("e", "", 1).isdigit()), (f.name, v)
        walk(yaml.safe_load(f.read_text(encoding="utf-8")))
