"""Start-up laws for the winch drive.

``DRIVES``: the torque-law classes by name (building blocks for ``simulate``);
``LAWS``: the start-up laws a user names, each made by ``make_law(problem,
name, T, options)`` (see ``base.py`` for the contract). Every module of this
package is imported, so a new law is one new file.
"""

from __future__ import annotations

import importlib
import pkgutil

from .abrupt import AbruptStart
from .base import LAWS, DriveLaw, check_options, law_options, make_law
from .profile import TorqueProfile
from .ramps import LinearRamp

for _m in pkgutil.iter_modules(__path__):
    importlib.import_module(f"{__name__}.{_m.name}")

DRIVES: dict[str, type[DriveLaw]] = {law.name: law for law in (AbruptStart, LinearRamp, TorqueProfile)}

__all__ = ["DRIVES", "LAWS", "DriveLaw", "AbruptStart", "LinearRamp", "TorqueProfile", "check_options", "law_options", "make_law"]
