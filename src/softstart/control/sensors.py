"""The ``controller:`` section: the drive's cycle, its measurement delay and its sensors.

::

    controller:
      cycle_s: 5.0e-3          # the application cycle [s] (default 5 ms)
      delay_cycles: 1          # how many cycles old a measurement is when its command goes out (default 1)
      seed: 1                  # the seed of the sensors' noise
      sensors:                 # in the order of the measurement vector y
        rope_tension_N: {noise_std: 50.0, quantum: 10.0}
        drum_speed_rad_s: {noise_std: 0.01, quantum: 0.001}
        motor_pressure_Pa: {noise_std: 1.0e+5, quantum: 1.0e+4}   # needs drive.motor_displacement_m3_rev
      law: tension-limit       # the feedback law tuned and exported
      phi: 1.15                # its tension cap over the holding tension (or hoisting_class: HC1 to HC4)
      gains: {kp_Nm_per_N: 0.02, ki_Nm_per_N_s: 1.0, rise_Nm_s: 500.0, phi_set: 1.1}  # optional: fixed
                               # gains, ramp rate and setpoint (softstart tune picks them)

The measurement of sensor j at cycle k is round((y_j + noise_std_j * e_kj) / quantum_j) * quantum_j, where
e = numpy.random.default_rng(seed).standard_normal((cycles + 1, sensors)) (a quantum of 0: no rounding). The
command computed from the measurement of cycle k is held over cycle k + delay_cycles; the system is at rest
before the start, so the first cycles use the measurement at t = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ProblemError
from ..settings import HOISTING_CLASSES as HOISTING, phi_2

SENSORS = ("rope_tension_N", "drum_speed_rad_s", "motor_pressure_Pa")
KEYS = ("cycle_s", "delay_cycles", "seed", "sensors", "law", "phi", "hoisting_class", "gains")
LAWS = ("tension-limit", "nmpc")
GAIN_KEYS = ("kp_Nm_per_N", "ki_Nm_per_N_s")       # required in controller.gains
GAIN_OPTIONAL = ("rise_Nm_s", "phi_set")          # default: the rate limit, the cap phi
MAX_CYCLE_S, MAX_DELAY = 0.1, 20
NMPC_TIGHT = "the nmpc law predicts with the paper's model, not a slack or unilateral rope or static friction"


@dataclass(frozen=True)
class Sensor:
    """One sensor: the signal it reads, its noise standard deviation and its quantisation step (SI)."""

    name: str
    noise_std: float
    quantum: float


@dataclass(frozen=True)
class ControllerSettings:
    """The validated ``controller:`` section."""

    cycle: float = 5e-3           # [s]
    delay: int = 1                # [cycles]
    seed: int = 0
    sensors: tuple = (Sensor("rope_tension_N", 0.0, 0.0), Sensor("drum_speed_rad_s", 0.0, 0.0))
    law: str = "tension-limit"
    phi: float | None = None      # None: from the hoisting class
    hoisting_class: str = "HC1"
    gains: dict | None = None     # None: tuned

    @property
    def order(self) -> tuple:
        """The sensors' names, in the order of the measurement vector."""
        return tuple(s.name for s in self.sensors)

    def cap(self, v_h: float) -> float:
        """phi: the file's, or the hoisting class's phi_2 at the hoisting speed v_h [m/s]."""
        if self.phi is not None:
            return self.phi
        return phi_2(v_h)[self.hoisting_class]

    def noise(self, cycles: int) -> np.ndarray:
        """The standard normal draws e[k, j] of cycles + 1 measurements (see the module's docstring)."""
        return np.random.default_rng(self.seed).standard_normal((cycles + 1, len(self.sensors)))

    def measure(self, y: np.ndarray, e: np.ndarray) -> np.ndarray:
        """What the sensors read of the true signals ``y`` (sensor order) with the draws ``e``."""
        out = np.array(y, float) + np.array([s.noise_std for s in self.sensors]) * e
        for j, s in enumerate(self.sensors):
            if s.quantum > 0:
                out[j] = np.round(out[j] / s.quantum) * s.quantum
        return out


def _number(file, key, v, ok, words):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not ok(v):
        raise ProblemError(file, key, words, v)
    return float(v)


def _int(file, key, v, ok, words):
    if isinstance(v, bool) or not isinstance(v, int) or not ok(v):
        raise ProblemError(file, key, words, v)
    return v


def parse_controller(file, raw, problem) -> ControllerSettings | None:
    """The validated ``controller:`` section ``raw`` of ``problem`` (None when absent)."""
    if raw is None:
        return None
    if not isinstance(raw, dict):
        raise ProblemError(file, "controller", "a mapping with cycle_s, delay_cycles, seed, sensors, law, phi", raw)
    for k in raw:
        if k not in KEYS:
            raise ProblemError(file, f"controller.{k}", f"one of the keys {', '.join(KEYS)}", k)
    d = ControllerSettings()
    cycle = _number(file, "controller.cycle_s", raw.get("cycle_s", d.cycle), lambda v: 0 < v <= MAX_CYCLE_S,
                    f"a cycle time in (0, {MAX_CYCLE_S:g}] s")
    delay = _int(file, "controller.delay_cycles", raw.get("delay_cycles", d.delay), lambda v: 0 <= v <= MAX_DELAY,
                 f"an integer number of cycles in [0, {MAX_DELAY}]")
    seed = _int(file, "controller.seed", raw.get("seed", d.seed), lambda v: v >= 0, "an integer >= 0")
    law = raw.get("law", d.law)
    if law not in LAWS:
        raise ProblemError(file, "controller.law", f"one of the feedback laws {', '.join(LAWS)}", law)
    sensors = d.sensors
    if "sensors" in raw:
        given = raw["sensors"]
        if not isinstance(given, dict) or not given:
            raise ProblemError(file, "controller.sensors", f"a mapping of sensors among {', '.join(SENSORS)} to "
                               "{noise_std, quantum}", given)
        sensors = []
        for name, spec in given.items():
            key = f"controller.sensors.{name}"
            if name not in SENSORS:
                raise ProblemError(file, key, f"a sensor among {', '.join(SENSORS)}", name)
            spec = {} if spec is None else spec
            if not isinstance(spec, dict) or set(spec) - {"noise_std", "quantum"}:
                raise ProblemError(file, key, "a mapping with noise_std and quantum (in the sensor's unit)", spec)
            sensors.append(Sensor(name, _number(file, f"{key}.noise_std", spec.get("noise_std", 0.0),
                                                lambda v: v >= 0, "a noise standard deviation >= 0"),
                                  _number(file, f"{key}.quantum", spec.get("quantum", 0.0), lambda v: v >= 0,
                                          "a quantisation step >= 0 (0: none)")))
        sensors = tuple(sensors)
        if "motor_pressure_Pa" in given and problem.params.motor_displacement_m3_rev is None:
            raise ProblemError(file, "drive.motor_displacement_m3_rev", "the motor displacement, to turn the drum "
                               "torque into the motor_pressure_Pa sensor's reading")
    names = [s.name for s in sensors]
    for need in ("rope_tension_N", "drum_speed_rad_s"):
        if need not in names:
            raise ProblemError(file, "controller.sensors", f"the sensor {need}, which the {law} law reads", names)
    phi = raw.get("phi")
    if phi is not None:
        phi = _number(file, "controller.phi", phi, lambda v: 1 < v <= 5, "a tension cap factor in (1, 5]")
    hc = raw.get("hoisting_class", d.hoisting_class)
    if hc not in HOISTING:
        raise ProblemError(file, "controller.hoisting_class", f"one of {', '.join(HOISTING)}", hc)
    if phi is not None and "hoisting_class" in raw:
        raise ProblemError(file, "controller.phi", "either phi or hoisting_class, not both", phi)
    gains = raw.get("gains")
    if gains is not None:
        if (not isinstance(gains, dict) or not set(GAIN_KEYS) <= set(gains)
                or not set(gains) <= set(GAIN_KEYS + GAIN_OPTIONAL)):
            raise ProblemError(file, "controller.gains", f"a mapping with {' and '.join(GAIN_KEYS)} (and optionally "
                               f"{' and '.join(GAIN_OPTIONAL)})", gains)
        rate = problem.start.torque_rate_max
        cap = (phi if phi is not None else phi_2(problem.params.steady["log_speed_m_s"])[hc])
        rules = {"rise_Nm_s": (lambda v: 0 < v <= rate, f"a ramp rate in (0, {rate:g}] N*m/s (the rate limit)"),
                 "phi_set": (lambda v: 1 < v <= cap, f"a setpoint in (1, {cap:.4g}] (the cap phi)")}
        gains = {k: _number(file, f"controller.gains.{k}", v, *rules.get(k, (lambda v: v >= 0, "a gain >= 0")))
                 for k, v in gains.items()}
    p = problem.params
    breakaway = p.S_breakaway / p.steady["rope_tension_N"]
    cap = phi if phi is not None else phi_2(p.steady["log_speed_m_s"])[hc]
    if p.hybrid and cap <= breakaway:
        raise ProblemError(file, "controller.phi" if phi is not None else "controller.hoisting_class",
                           f"a tension cap above the breakaway tension, {breakaway:.4f} of steady (the cap keeps the "
                           "log held)", phi if phi is not None else f"{hc}: phi = {cap:.4f}")
    if problem.params.hybrid and law == "nmpc":
        raise ProblemError(file, "controller.law", f"tension-limit: {NMPC_TIGHT}", law)
    return ControllerSettings(cycle=cycle, delay=delay, seed=seed, sensors=sensors, law=law, phi=phi,
                              hoisting_class=hc, gains=gains)
