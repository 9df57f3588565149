"""Feedback starts: a controller is a CasADi Function ``step(x_c, y) -> (u, x_c_next)`` run once a cycle.

``sensors``: the ``controller:`` section; ``tension_limit``: the PI tension cap a PLC programmer would write;
``nmpc``: a receding-horizon start with an EKF of the log's mass.
"""

from .sensors import SENSORS, ControllerSettings, Sensor, parse_controller
from .nmpc import Nmpc
from .tension_limit import TensionLimit

FEEDBACK = {TensionLimit.name: TensionLimit, Nmpc.name: Nmpc}

__all__ = ["FEEDBACK", "SENSORS", "ControllerSettings", "Nmpc", "Sensor", "TensionLimit", "parse_controller"]
