"""The fit: five parameters on two 3-s records at 1 kHz with three channels each (drum speed, rope tension,
boom force; the abrupt start's law drives the model), from guesses a factor of 3 off (problems/paper_fit.yaml).

Timed in one process against a scipy ``least_squares`` fit of the same problem by single shooting: the same
residuals and Jacobian (the fit's own single-shooting CasADi function, ``LeastSquares.residuals``), from the
same guesses, within the same bounds, so that the ratio is the transcription's and the solver's. Also: the
exact Hessian against the Gauss-Newton one, and what the compile cache adds on a machine's first fit (the same
fit with an empty cache, in a subprocess).  Usage: python benchmarks/bench_fit.py
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml
from scipy.optimize import least_squares

from softstart.drives import make_law
from softstart.problem import load
import softstart.studies.fit as fit_study
from softstart.studies.fit import Calibration, synthetic_record

ROOT = Path(__file__).resolve().parents[1]
NOISE = {"drum_speed_rad_s": 0.02, "rope_tension_N": 150.0, "boom_force_N": 150.0}


def problem(folder: Path):
    truth = load(ROOT / "problems" / "paper.yaml")
    for m in (1280, 600):
        text = synthetic_record(truth.with_overrides({"log.m_kg": m}), 3.0, 1000.0, NOISE, seed=m)
        (folder / f"paper_{m}kg.csv").write_text(text, encoding="utf-8")
    d = yaml.safe_load((ROOT / "problems" / "paper_fit.yaml").read_text(encoding="utf-8"))
    d["fit"]["records"] = ["paper_1280kg.csv", "paper_600kg.csv"]
    f = folder / "fit.yaml"
    f.write_text(yaml.safe_dump(d), encoding="utf-8")
    return load(f)


def timed_fit(p, hessian="gauss-newton"):
    t0 = time.perf_counter()
    cal = Calibration(p, hessian=hessian)
    result = cal.solve()
    return result, time.perf_counter() - t0, cal


def scipy_fit(cal: Calibration):
    """scipy's trust-region reflective least squares on the single-shooting residuals, weights as the fit's
    first solve."""
    w = 1.0 / cal.sigma
    free = np.array(cal.identifiable)
    t0 = time.perf_counter()
    sol = least_squares(lambda z: cal.ls.residuals(z, w)[0], cal.theta0, jac=lambda z: cal.ls.residuals(z, w)[1],
                        bounds=(cal.lo[free], cal.hi[free]), method="trf", x_scale="jac", max_nfev=200)
    return sol, time.perf_counter() - t0


def input_studies(folder: Path) -> None:
    """What a measured torque as the input costs: the abrupt start's first sample, and the noise of the torque
    of a smooth start run through the model."""
    truth = load(ROOT / "problems" / "paper.yaml")
    clean = {"drive_torque_Nm": 0.0, "drum_speed_rad_s": 0.0}
    (folder / "a").mkdir()
    (folder / "a" / "r.csv").write_text(synthetic_record(truth, 0.05, 1000.0, clean), encoding="utf-8")
    d = yaml.safe_load((ROOT / "problems" / "paper.yaml").read_text(encoding="utf-8"))
    d["fit"] = {"records": ["r.csv"], "input": "drive_torque_Nm", "parameters": {"rope.c_N_per_m": {"lo": 1e5,
                                                                                                   "hi": 2e6}}}
    (folder / "a" / "p.yaml").write_text(yaml.safe_dump(d), encoding="utf-8")
    cal = Calibration(load(folder / "a" / "p.yaml"))
    model = np.asarray(cal.ls.outputs(cal.theta0)[0])[0, cal.where[0]]  # at the truth: the guesses are it
    rec = cal.records[0]
    M = rec.channels["drive_torque_Nm"]
    print(f"abrupt start, measured torque as the input: the torque rises by {100 * (M[1] / M[0] - 1):.0f} % in the "
          f"first 1-ms sample; the fit's cubic hold between samples leaves the drum {rec.channels['drum_speed_rad_s'][3] - model[3]:.3f} "
          "rad/s slow after 3 ms at the true parameters (no noise)")
    law = make_law(truth, "linear", 1.0)
    steady = truth.params.r * truth.params.S_st
    for sd, as_exact in ((0.0, False), (2.0, False), (0.005 * steady, False), (0.005 * steady, True)):
        f = folder / f"ramp{sd:g}{'x' if as_exact else ''}"
        f.mkdir()
        noise = {"drive_torque_Nm": sd, "drum_speed_rad_s": 0.02, "rope_tension_N": 150.0}
        (f / "r.csv").write_text(synthetic_record(truth, 2.5, 1000.0, noise, seed=11, law=law), encoding="utf-8")
        d["fit"] = {"records": ["r.csv"], "input": "drive_torque_Nm",
                    "parameters": {"rope.c_N_per_m": {"lo": 1e5, "hi": 2e6}, "log.f0": {"lo": 0.2, "hi": 1.2}}}
        (f / "p.yaml").write_text(yaml.safe_dump(d), encoding="utf-8")
        threshold = fit_study.EXACT_INPUT
        fit_study.EXACT_INPUT = math.inf if as_exact else threshold  # the peer: the same input taken as exact
        t0 = time.perf_counter()
        try:
            r = Calibration(load(f / "p.yaml")).solve()
        finally:
            fit_study.EXACT_INPUT = threshold
        seconds = time.perf_counter() - t0
        e = dict(zip(r.labels(), zip(r.estimate, r.standard_error)))["log.f0"]
        print(f"valve ramp over 1 s, measured torque as the input with noise {sd:g} N*m "
              f"({100 * sd / steady:.1f} % of the steady torque), {r.solver['input']}"
              + (" (forced, for comparison)" if as_exact else "") + f": log.f0 "
              f"{(e[0] - truth.params.f0) / e[1]:+.1f} standard errors from the truth; lack-of-fit warnings: "
              f"{sum(w.count('the residuals') for w in r.warnings())}; {seconds:.2f} s")


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        p = problem(Path(tmp))
        timed_fit(p)  # the first fit on a machine compiles the intervals' derivatives; the figures exclude it
        timed_fit(p, "exact")
        res, seconds, cal = timed_fit(p)
        exact, seconds_exact, _ = timed_fit(p, "exact")
        sol, seconds_scipy = scipy_fit(cal)
        env = dict(os.environ, SOFTSTART_CACHE=str(Path(tmp) / "empty-cache"))
        code = ("import time,sys; from softstart.problem import load; from softstart.studies.fit import fit; "
                "t=time.perf_counter(); fit(load(sys.argv[1])); print(time.perf_counter()-t)")
        cold = float(subprocess.run([sys.executable, "-c", code, str(Path(tmp) / "fit.yaml")], env=env,
                                    capture_output=True, text=True, check=True).stdout.split()[-1])
        z_scipy = sol.x * cal.layout.scale
        gap = np.max(np.abs(z_scipy - res.estimate) / res.standard_error)
        print(f"softstart fit (multiple shooting, Gauss-Newton): {seconds:.2f} s end to end "
              f"({res.solver['build_s']:.2f} s preparing, {res.solver['solve_s']:.2f} s Ipopt, "
              f"{res.solver['iterations']} iterations, {res.solver['shooting_intervals']} intervals); target 3 s: "
              f"{'met' if seconds <= 3.0 else 'MISSED'}")
        print(f"exact Hessian: {seconds_exact:.2f} s, {exact.solver['iterations']} iterations "
              f"({seconds_exact / seconds:.2f}x the Gauss-Newton fit); estimates apart by at most "
              f"{np.max(np.abs(exact.estimate - res.estimate) / res.standard_error):.2g} standard errors")
        print(f"scipy least_squares (single shooting, trf): {seconds_scipy:.2f} s, {sol.nfev} evaluations, "
              f"status {sol.status} ({sol.message}); {seconds_scipy / seconds:.2f}x the softstart fit; its "
              f"estimates {gap:.3g} standard errors from softstart's"
              + (" (the same optimum)" if gap < 0.1 else " (another point: single shooting from these guesses "
                 "stops elsewhere)"))
        print(f"first fit on a machine, in a fresh interpreter (empty compile cache: the intervals' derivatives "
              f"compiled first): {cold:.2f} s, against {seconds:.2f} s above")
        input_studies(Path(tmp))
    return 0


if __name__ == "__main__":
    sys.exit(main())
