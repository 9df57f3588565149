"""Feedback laws as laws of the registry: ``tension-limit`` (``control.tension_limit``) and ``nmpc``
(``control.nmpc``), sampled.

A feedback law has no torque expression of its own: on each system it drives, the simulator runs its closed
loop (``simulation.closed_loop``: the ``controller:`` section's cycle, delay, sensors and noise; the default
section, noise-free, 5 ms, one cycle of delay, where the file has none), and the trajectory is that of the
command it held over each cycle (a ``HeldCommand``). So ``compare``, ``map``, ``sweep`` and ``simulate --law``
take it as any other law; it has no start time (T is ignored).
"""

from __future__ import annotations

from ..control import ControllerSettings, Nmpc, TensionLimit
from ..control.sensors import NMPC_TIGHT
from ..errors import ProblemError
from .base import DriveLaw, Option, register


class FeedbackLaw(DriveLaw):
    """A sampled controller ``law`` (a ``TensionLimit``) with its sensors, cycle and delay ``settings``."""

    name = "feedback"
    sampled = True

    def __init__(self, law, settings: ControllerSettings):
        self.law, self.settings = law, settings

    def torque(self, p, t, q, u, ops=None):
        raise NotImplementedError("a feedback law is simulated in its closed loop (simulation.closed_loop)")

    def describe(self) -> str:
        c = self.settings
        g = ", ".join(f"{k} = {v:.4g}" for k, v in self.law.gains.items())
        return f"{self.law.name} feedback ({g}; phi = {self.law.phi:.4g}; cycle {c.cycle * 1e3:g} ms, delay {c.delay})"


def _gain(key: str, otherwise):
    def default(problem, T):
        c = getattr(problem, "controller", None)
        given = c.gains if c is not None and c.gains is not None else {}
        return given.get(key, otherwise(problem))
    return default


def _tension_limit(problem, T, kp_Nm_per_N, ki_Nm_per_N_s, rise_Nm_s, phi_set):
    settings = getattr(problem, "controller", None) or ControllerSettings()
    law = TensionLimit.of(problem, settings, kp_Nm_per_N, ki_Nm_per_N_s, min(rise_Nm_s, problem.start.torque_rate_max),
                          None if phi_set == 0 else phi_set)
    return FeedbackLaw(law, settings)


register("tension-limit", _tension_limit,
         {"kp_Nm_per_N": Option(lambda v: v >= 0, "a gain >= 0 [N*m/N]", _gain("kp_Nm_per_N", lambda p: 0.0)),
          "ki_Nm_per_N_s": Option(lambda v: v >= 0, "a gain >= 0 [N*m/(N*s)]", _gain("ki_Nm_per_N_s", lambda p: 0.0)),
          "rise_Nm_s": Option(lambda v: v > 0, "a ramp rate > 0 [N*m/s] (capped at the rate limit)",
                              _gain("rise_Nm_s", lambda p: p.start.torque_rate_max)),
          "phi_set": Option(lambda v: v == 0 or v > 1, "a tension setpoint > 1 over holding (0: the cap phi)",
                            _gain("phi_set", lambda p: 0.0))},
         "a PI cap on the load cell's tension over a ramp, in the closed loop (controller: section; gains, ramp "
         "rate and setpoint default to controller.gains, else 0, the rate limit and the cap)", feedback=True)


def _nmpc(problem, T):
    if problem.params.hybrid:
        raise ProblemError(problem.source, "laws.nmpc", f"laws that run on the model options: {NMPC_TIGHT}", "nmpc")
    settings = getattr(problem, "controller", None) or ControllerSettings()
    return FeedbackLaw(Nmpc.of(problem, settings), settings)


register("nmpc", _nmpc, {}, "a receding-horizon start on the model (fatrop, warm-started every cycle) with an EKF of "
         "the log's state and mass, in the closed loop (controller: section)", feedback=True)
