"""softstart fit: calibration on measured starts, checked on records of a model that shares no code with it.

The synthetic records come from ``tests/replay.py`` (the equations typed anew, scipy's LSODA), with known
parameters and Gaussian noise; the fit must recover the parameters within its own 95 % intervals as often as
such intervals promise, converge from guesses off by a factor of 3, and say what the records cannot identify.
"""

import copy
import json
import math

import numpy as np
import pytest
from reproduce import assert_reproduces
import yaml
from conftest import PAPER, ROOT
from cranes import draw
from replay import crane, measured_start, write_csv

from softstart.cli import main
from softstart.problem import Problem, load
from softstart.studies.fit import SYNTHETIC_NOISE

TRUTH = {"rope.c_N_per_m": 4.082e5, "rope.b_N_s_per_m": 510.0, "boom.c_n_N_per_m": 1.349e6,
         "boom.b_n_N_s_per_m": 260.0, "log.f0": 0.70}
BOUNDS = {"rope.c_N_per_m": (1.0e5, 2.0e6), "rope.b_N_s_per_m": (10.0, 5000.0),
          "boom.c_n_N_per_m": (2.0e5, 5.0e6), "boom.b_n_N_s_per_m": (10.0, 5000.0), "log.f0": (0.2, 1.2)}
#: guesses a factor of 3 off, in both directions (f0 within its bounds)
OFF_BY_3 = {"rope.c_N_per_m": 3.0, "rope.b_N_s_per_m": 1 / 3, "boom.c_n_N_per_m": 1 / 3,
            "boom.b_n_N_s_per_m": 3.0, "log.f0": 1.6}
MASSES = (1280.0, 600.0)


def _set(d, key, value):
    sec, name = key.split(".")
    d[sec][name] = value


def fit_problem(tmp_path, seed, channels=SYNTHETIC_NOISE, guess=OFF_BY_3, truth=None, t_end=2.0, fit_input="abrupt",
                command=None, keys=tuple(TRUTH), base=None, bounds=None):
    """A problem with a fit section over two records (1280 and 600 kg) of the independent model, noise seeded."""
    base = copy.deepcopy(base or yaml.safe_load(PAPER.read_text()))
    truth = truth or {k: v for k, v in TRUTH.items()}
    paths = []
    for i, m in enumerate(MASSES):
        true = copy.deepcopy(base)
        for key, v in truth.items():
            _set(true, key, v)
        true["log"]["m_kg"] = m
        f = tmp_path / "true.yaml"
        f.write_text(yaml.safe_dump(true), encoding="utf-8")
        cols = measured_start(crane(f), t_end, 1000.0, channels, 1000 * seed + i, command)
        paths.append(write_csv(tmp_path / f"start_{int(m)}kg.csv", cols).name)
    d = copy.deepcopy(base)
    for key in keys:
        _set(d, key, truth[key] * guess.get(key, 1.0))
    d["fit"] = {"records": paths, "input": fit_input, "per_record": {"log.m_kg": list(MASSES)},
                "parameters": {k: {"lo": (bounds or BOUNDS)[k][0], "hi": (bounds or BOUNDS)[k][1]} for k in keys}}
    f = tmp_path / "fit.yaml"
    f.write_text(yaml.safe_dump(d), encoding="utf-8")
    return load(f)


def standardised(tmp_path, seeds, make=lambda path, seed: fit_problem(path, seed, t_end=1.0), check=None) -> dict:
    """{key: [(estimate - truth)/standard error of each fit]} over noise seeds, each fit of ``make(folder,
    seed)``'s problem; ``check(summary)`` asserts what every fit must say."""
    z = {k: [] for k in TRUTH}
    for seed in seeds:
        (tmp_path / str(seed)).mkdir()
        s = make(tmp_path / str(seed), seed).fit().summary()
        if check is not None:
            check(s)
        for k, e in s["parameters"].items():
            z[k].append((e["estimate"] - TRUTH[k]) / e["standard_error"])
    return z


@pytest.mark.slow  # suite budget (7 s): tests/test_fit_measured_input.py keeps a coverage test in the default suite
def test_intervals_cover_the_truth(tmp_path):
    """Five noise seeds (0-4). Five fits cannot show 85 % per parameter (it would take all five, which true 95 %
    intervals of five parameters often miss by chance alone): the 25 intervals pooled hold the
    truth at least 85 % of the time, each parameter's at least 4 times in 5, and the standardised errors have
    a mean square of 1 within the chi-square distribution's 99.8 % range for 25 values (0.36 to 2.1), so that
    intervals too wide fail as well as too narrow."""
    z = standardised(tmp_path, range(5))
    hits = {k: sum(abs(v) <= 1.959964 for v in zs) for k, zs in z.items()}
    assert sum(hits.values()) >= math.ceil(0.85 * 25) and min(hits.values()) >= 4, z
    assert 0.36 <= np.mean([v * v for zs in z.values() for v in zs]) <= 2.1, z


@pytest.mark.slow
def test_intervals_cover_the_truth_over_twenty_seeds(tmp_path):
    """Twenty noise seeds (0-19): each parameter's 95 % interval holds the truth in at least 85 % of the fits."""
    z = standardised(tmp_path, range(20))
    assert all(sum(abs(v) <= 1.959964 for v in zs) >= 17 for zs in z.values()), z


@pytest.mark.slow  # suite budget (5.5 s): the hybrid fit from guesses 3 times off (test_fit_hybrid.py) and the load
# cell alone from a guess off (test_fit_inputs.py) keep a far start in the default suite
def test_guesses_off_by_three_reach_the_optimum_of_the_truth(tmp_path):
    far = fit_problem(tmp_path, 7, t_end=1.5).fit()
    near = fit_problem(tmp_path, 7, guess={}, t_end=1.5).fit()  # started at the truth
    assert far.solver["stationary"] and near.solver["stationary"]
    assert np.all(np.abs(far.estimate - near.estimate) < 1e-2 * near.standard_error)
    # and the Ipopt solution is a stationary point of the single-shooting least squares
    assert far.solver["gauss_newton_step_in_standard_errors"] < 1e-2


@pytest.mark.parametrize("i", [0])
def test_fit_on_a_drawn_crane(i, tmp_path):
    """A crane drawn at random: its rope, boom and soil recovered from guesses a factor of 2 off."""
    d = draw(i)
    truth = {k: d[k.split(".")[0]][k.split(".")[1]] for k in TRUTH}
    wide = {k: (v / 4, v * 4) for k, v in truth.items()}
    wide["log.f0"] = (truth["log.f0"] / 3, truth["log.f0"] * 1.5)  # a log the motor can still start
    guess = {"rope.c_N_per_m": 2.0, "rope.b_N_s_per_m": 0.5, "boom.c_n_N_per_m": 0.5, "boom.b_n_N_s_per_m": 2.0,
             "log.f0": 1.3}
    p = fit_problem(tmp_path, 5, guess=guess, truth=truth, base=d, bounds=wide, t_end=1.0)
    s = p.fit().summary()["parameters"]
    for key in TRUTH:
        assert abs(s[key]["estimate"] - truth[key]) < 4 * s[key]["standard_error"], (key, s[key])


def test_committed_fit_holds_the_truth():
    """results/paper_fit/fit/: every interval holds problems/paper.yaml's value, the records' truth."""
    s = json.loads((ROOT / "results" / "paper_fit" / "fit" / "fit.json").read_text())["fit"]
    for k, v in TRUTH.items():
        e = s["parameters"][k]
        assert e["ci95_low"] <= v <= e["ci95_high"], (k, e)
        assert set(e) >= {"estimate", "standard_error", "ci95_low", "ci95_high", "guess"}
    assert s["status"] == "Solve_Succeeded" and not s["warnings"]
    # the residuals are the records' noise: the fitted model leaves nothing else
    for rec in s["residuals"].values():
        for c, block in rec.items():
            assert block["rms"] < 1.1 * s["noise"][c]["standard_deviation"]


def test_fit_command_regenerates_committed_example(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    out = tmp_path / "fit"
    assert main(["fit", "problems/paper_fit.yaml", "--out", str(out)]) == 0
    committed = ROOT / "results" / "paper_fit" / "fit"
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in committed.iterdir())
    assert_reproduces(out, committed)
    # fitted.yaml is a problem file for any YAML reader, without its fit section, the estimates in place
    fitted = yaml.safe_load((out / "fitted.yaml").read_text())
    assert "fit" not in fitted
    p = Problem.from_dict(fitted)
    est = json.loads((out / "fit.json").read_text())["fit"]["parameters"]
    assert p.params.c == pytest.approx(est["rope.c_N_per_m"]["estimate"], rel=1e-11)  # fit.json: 12 digits
    assert p.params.f0 == pytest.approx(est["log.f0"]["estimate"], rel=1e-11)


def test_fit_without_a_fit_section_is_a_one_line_error(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["fit", str(PAPER), "--out", str(out)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "fit: expected a fit: section" in err[0] and not out.exists()



def test_soil_per_record_and_initial_tension_estimated(tmp_path):
    """Two logs on two soils: log.f0 estimated per record (per_record: true), the initial tension estimated per
    record; each record's own f0 recovered within its interval's reach."""
    base = yaml.safe_load(PAPER.read_text())
    soils = (0.7, 0.5)
    paths = []
    for m, f0 in zip(MASSES, soils):
        true = copy.deepcopy(base)
        true["log"].update(m_kg=m, f0=f0)
        f = tmp_path / "true.yaml"
        f.write_text(yaml.safe_dump(true), encoding="utf-8")
        cols = measured_start(crane(f), 1.0, 1000.0, SYNTHETIC_NOISE, int(m))
        paths.append(write_csv(tmp_path / f"start_{int(m)}kg.csv", cols).name)
    d = copy.deepcopy(base)
    d["log"]["f0"] = 0.9
    d["fit"] = {"records": paths, "input": "abrupt", "per_record": {"log.m_kg": list(MASSES)},
                "initial_tension": "estimated",
                "parameters": {"rope.c_N_per_m": {"lo": 1e5, "hi": 2e6},
                               "log.f0": {"lo": 0.2, "hi": 1.2, "per_record": True}}}
    (tmp_path / "fit.yaml").write_text(yaml.safe_dump(d), encoding="utf-8")
    r = load(tmp_path / "fit.yaml").fit()
    s = r.summary()["parameters"]
    assert set(s["log.f0"]["records"]) == {"start_1280kg", "start_600kg"}
    for name, f0 in zip(("start_1280kg", "start_600kg"), soils):
        e = s["log.f0"]["records"][name]
        assert abs(e["estimate"] - f0) < 4 * e["standard_error"], (name, e)
    tension = s["initial.S_k0_N"]["records"]
    for name, m, f0 in zip(("start_1280kg", "start_600kg"), MASSES, soils):
        k = crane(PAPER, {"log.m_kg": m, "log.f0": f0})
        assert abs(tension[name]["estimate"] - k["S_st"]) < 4 * tension[name]["standard_error"]
    assert "per-record values: the first record's is in the file" in r.fitted_yaml()
