"""Simulation of a start-up law: the paper's tight model (``tight``), exact switching for the model options
(``switching``), and one law on many parameter sets at once (``batch``).

``simulate`` picks the simulator the model needs; ``overloads`` plays one law on many parameter sets.
"""

from __future__ import annotations

import numpy as np

from ..drives import DRIVES, DriveLaw
from ..model import LOADS, REPORTED
from ..parallel import Jobs, workers
from ..parameters import Parameters
from .batch import Batch
from .closed_loop import ClosedLoopSimulator
from .switching import HybridSimulator, HybridTrajectory
from .tight import (
    SETTLE_BAND,
    IntegrationFailed,
    SimulationSettings,
    Simulator,
    Trajectory,
    clear_cache,
)

__all__ = ["Batch", "HybridSimulator", "HybridTrajectory", "IntegrationFailed", "LOADS", "REPORTED", "SETTLE_BAND",
           "SimulationSettings", "Simulator", "Trajectory", "clear_cache", "overloads", "simulate", "simulator", "verify_settings"]


def simulator(p: Parameters, drive: DriveLaw, settings: SimulationSettings | None = None) -> Simulator:
    """The simulator the model needs: exact switching for a slack rope, a unilateral rope or a sticking log."""
    settings = settings or SimulationSettings()
    if drive.sampled:  # a feedback law: its closed loop on this system
        return ClosedLoopSimulator(p, drive, settings)
    cls = HybridSimulator if p.hybrid else Simulator
    return cls(p, drive, settings)


def simulate(p: Parameters, drive: DriveLaw | str = "abrupt", settings: SimulationSettings | None = None,
             energy: bool = False, **law_options) -> Trajectory:
    """Simulate a start-up law on the system ``p`` from the initial state of eq. (21).

    ``drive``: a ``DriveLaw``, or a name in ``drives.DRIVES`` built with ``law_options``
    (``simulate(p, "profile", times_s=..., torques_Nm=...)``).
    """
    if isinstance(drive, str):
        if drive not in DRIVES:
            raise ValueError(f"unknown drive law {drive!r}; known: {', '.join(DRIVES)}")
        drive = DRIVES[drive](**law_options)
    return simulator(p, drive, settings).run(energy=energy)


def verify_settings(settings, T: float) -> SimulationSettings:
    """A verification of a start of the optimiser's ``settings`` (``StartSettings``) handing over at T [s]: over
    [0, T + settle window], output at least every RK4 step (1 ms at most), tight tolerances."""
    dt = min(1e-3, T / settings.N / settings.M)
    t_end = T + settings.settle_window
    return SimulationSettings(t_end=round(t_end / dt) * dt, dt_out=dt, rtol=1e-9, atol=1e-10)


def overloads(law: DriveLaw, settings: SimulationSettings, ps: list, threads: int = 2) -> tuple[dict, list]:
    """({load: overload of each point}, [error or None of each point]) of ``law`` on the systems ``ps``.

    Points of the paper's model go in mapped batches (``Batch``: one CVODES call per chunk and segment); points
    with model options one at a time through the switching simulator, since each switches at its own instants;
    a sampled feedback law's points one at a time too, since each gets its own closed loop's command
    (a failed point's overloads are NaN, its error a line). The points are split among worker processes
    (``parallel.Jobs``); each point's figures do not depend on the split.
    """
    n = len(ps)
    out = {name: np.full(n, np.nan) for name in LOADS}
    errors: list = [None] * n
    tight = [i for i, p in enumerate(ps) if not p.hybrid and not law.sampled]
    hybrid = [i for i, p in enumerate(ps) if p.hybrid or law.sampled]
    w = workers()
    parts = [(fn, part) for fn, idx in ((_tight, tight), (_hybrid, hybrid))
             for part in np.array_split(np.array(idx, dtype=int), w) if part.size]
    with Jobs(min(w, len(parts))) as jobs:  # the points split among workers: each point's figures are its own
        handles = [(part, jobs.submit(fn, law, settings, [ps[i] for i in part], threads)) for fn, part in parts]
        for part, h in handles:
            values, errs = h.get()
            for k, i in enumerate(part):
                errors[i] = errs[k]
                for name in LOADS:
                    out[name][i] = values[name][k]
    return out, errors


def _tight(law: DriveLaw, settings: SimulationSettings, ps: list, threads: int) -> tuple[dict, list]:
    return Batch(law, settings, threads).overloads(ps)


def _hybrid(law: DriveLaw, settings: SimulationSettings, ps: list, threads: int) -> tuple[dict, list]:
    """Each point alone: a model option's switches, or a feedback law's own closed loop."""
    out, errors = {name: np.full(len(ps), np.nan) for name in LOADS}, [None] * len(ps)
    for k, p in enumerate(ps):
        try:
            tr = simulator(p, law, settings).run()
        except IntegrationFailed as e:
            errors[k] = str(e)
            continue
        for name in LOADS:
            out[name][k] = tr.overload(name)
    return out, errors
