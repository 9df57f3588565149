"""Feedback starts: a controller is a CasADi Function ``step(x_c, y) -> (u, x_c_next)`` run once a cycle.

``sensors``: the ``controller:`` section; ``tension_limit``: the PI tension cap a PLC programmer would write.
"""

from .sensors import SENSORS, ControllerSettings, Sensor, parse_controller
from .tension_limit import TensionLimit

FEEDBACK = {TensionLimit.name: TensionLimit}

__all__ = ["FEEDBACK", "SENSORS", "ControllerSettings", "Sensor", "TensionLimit", "parse_controller"]
