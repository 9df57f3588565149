"""A solved start: nodes, torque profile, solver record, sampling between nodes, verification.

A solution carries everything it needs (parameters, settings, structure,
values): it never reads state that its problem object may change later.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import model
from ..drives import TorqueProfile
from ..parameters import Parameters
from ..settings import StartSettings
from ..simulation import LOADS, SimulationSettings, Simulator, Trajectory
from .transcription import Structure, applied_torque, cached_transcription


@dataclass(frozen=True)
class OptimalStart:
    """Solution of one start NLP. Times [s], torques [N*m], rates [N*m/s], SI states."""

    p: Parameters
    settings: StartSettings
    structure: Structure
    P: np.ndarray = field(repr=False)   # NLP parameters, with the start time solved for at I_T
    T: float
    X: np.ndarray = field(repr=False)   # n_nodes x 7 node states
    rate: np.ndarray = field(repr=False)  # torque rate per interval (0 after the handover)
    objective: float
    status: str
    iterations: int
    solve_seconds: float
    build_seconds: float
    w: np.ndarray = field(repr=False)   # primal and dual values, for warm starts
    lam_x: np.ndarray = field(repr=False)
    lam_g: np.ndarray = field(repr=False)
    _planned: dict = field(default_factory=dict, repr=False, compare=False)  # planned_overload, once

    @property
    def N(self) -> int:
        return self.structure.N

    @property
    def knots(self) -> tuple | None:
        return self.structure.knots

    @property
    def t(self) -> np.ndarray:
        """Shooting-node times of the profile, 0 to T [s]."""
        return np.linspace(0.0, self.T, self.N + 1)

    @property
    def torque(self) -> np.ndarray:
        """Drum torque of the profile at its nodes [N*m]."""
        return self.X[:self.N + 1, 6]

    def profile(self) -> TorqueProfile:
        """The torque profile as a drive law (linear between nodes; after T the command rises at the rate limit
        until the characteristic takes over)."""
        return TorqueProfile(self.t, self.torque, rate_after_Nm_s=self.settings.torque_rate_max)

    def sample(self, grid: str = "integrator", refine: int = 1) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The optimiser's own trajectory between the nodes: (t [s], outputs).

        ``grid='control'``: at the nodes; ``'integrator'``: at every RK4 step,
        ``refine`` times finer (re-integrated with RK4 from each node).
        """
        s, n_int = self.structure, self.X.shape[0] - 1
        dt = self.T / s.N
        t_nodes = dt * np.arange(n_int + 1)
        if grid == "control":
            t, X = t_nodes, self.X
            flag = (np.arange(n_int + 1) > s.N).astype(float)
        elif grid == "integrator":
            F = cached_transcription(s).sampler(refine)
            steps = np.array(F(self.X.T, self.rate[None, :], self.P)).T
            per = s.M * refine
            t = np.concatenate([[0.0], (t_nodes[:-1, None] + dt / per * np.arange(1, per + 1)[None, :]).ravel()])
            X = np.vstack([self.X[:1], steps])
            flag = np.concatenate([[0.0], np.repeat((np.arange(n_int) >= s.N).astype(float), per)])
        else:
            raise ValueError("grid must be 'control' or 'integrator'")
        p = self.p
        M_eff = applied_torque(X[:, 6], p.motor_drum_torque(X[:, 3]), flag, s.saturating, s.ramp_after,
                           np.minimum)
        y = model.outputs(p, X[:, :6].T, M_eff)
        return t, {k: np.asarray(v, dtype=float) * np.ones_like(t) for k, v in y.items()}

    def planned_overload(self) -> dict[str, float]:
        """Overload factors of the optimiser's own trajectory at its RK4 steps."""
        if not self._planned:
            _, y = self.sample("integrator")
            ss = self.p.steady
            self._planned.update({n: float(np.max(y[n]) / ss[n]) for n in LOADS})
        return dict(self._planned)

    def verify(self, settings: SimulationSettings | None = None) -> Trajectory:
        """Re-simulate the profile with CVODES over [0, T + settle window]."""
        s = settings or verify_settings(self.settings, self.T)
        return Simulator(self.p, self.profile(), s).run()


def verify_settings(settings: StartSettings, T: float) -> SimulationSettings:
    """CVODES over [0, T + settle window], output at least every RK4 step (1 ms at most)."""
    dt = min(1e-3, T / settings.N / settings.M)
    t_end = T + settings.settle_window
    return SimulationSettings(t_end=round(t_end / dt) * dt, dt_out=dt, rtol=1e-9, atol=1e-10)
