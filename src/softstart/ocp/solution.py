"""A solved start: nodes, torque profile, solver record, sampling between nodes, verification.

A solution carries everything it needs (parameters, settings, structure,
values): it never reads state that its problem object may change later.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import model
from ..drives import TorqueProfile
from ..model import LOADS
from ..parameters import Parameters
from ..settings import StartSettings
from ..simulation import SimulationSettings, Trajectory, simulate, verify_settings
from .transcription import Structure, applied_torque, cached_transcription


class Solution:
    """What every solved start has: node times ``t`` [s], the torque at them [N*m], the profile as a drive law,
    the optimiser's own overloads and a re-simulation. A subclass holds ``p``, ``settings``, ``X`` (nodes x 7,
    the torque in column 6), ``T``, ``t`` and ``_planned``, says how many nodes the profile has
    (``n_profile_nodes``: a breakpoint table's window after T is not in it) and samples its own trajectory
    (``sample() -> (t [s], {load: values})``)."""

    @property
    def torque(self) -> np.ndarray:
        """Drum torque command of the profile at its nodes [N*m]."""
        return self.X[:self.n_profile_nodes, 6]

    def profile(self) -> TorqueProfile:
        """The torque profile as a drive law (linear between nodes; after T the command rises at the rate limit
        until the characteristic takes over)."""
        return TorqueProfile(self.t, self.torque, rate_after_Nm_s=self.settings.torque_rate_max)

    def planned_overload(self) -> dict[str, float]:
        """Overload factors of the optimiser's own trajectory at its RK4 steps (computed once)."""
        if not self._planned:
            _, y = self.sample()
            ss = self.p.steady
            self._planned.update({n: float(np.max(y[n]) / ss[n]) for n in LOADS})
        return dict(self._planned)

    def verify(self, settings: SimulationSettings | None = None) -> Trajectory:
        """Re-simulate the profile over [0, T + settle window] (with exact switching where the model needs it)."""
        return simulate(self.p, self.profile(), settings or verify_settings(self.settings, self.T))


class SharedCommand:
    """What a robust solution has: one command for every scenario of ``starts`` (nominal first), as an increment
    over each scenario's holding torque r*S_k0 (zero from a slack rope)."""

    @property
    def t(self) -> np.ndarray:
        """Profile node times [s]."""
        return self.starts[0].t

    @property
    def increment(self) -> np.ndarray:
        """Command over the holding torque at the profile's nodes [N*m], common to every scenario."""
        s = self.starts[0]
        return s.torque - s.p.r * s.p.S_initial

    def profile(self) -> TorqueProfile:
        """The shared profile as a drive law: the increment over any system's holding torque."""
        return TorqueProfile(self.t, self.increment, increment=True,
                             rate_after_Nm_s=self.starts[0].settings.torque_rate_max)

    def verify(self) -> list[Trajectory]:
        """Every scenario re-simulated over [0, T + settle window] (with exact switching where its model needs
        it)."""
        law, st = self.profile(), self.starts[0].settings
        return [simulate(s.p, law, verify_settings(st, self.T)) for s in self.starts]


@dataclass(frozen=True)
class OptimalStart(Solution):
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
    def n_profile_nodes(self) -> int:
        return self.N + 1

    @property
    def t(self) -> np.ndarray:
        """Shooting-node times of the profile, 0 to T [s]."""
        return np.linspace(0.0, self.T, self.N + 1)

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



def select_knots(torque: np.ndarray, K: int, forced=()) -> tuple[int, ...]:
    """K node indices whose piecewise-linear interpolation follows ``torque`` best.

    Greedy, as Douglas-Peucker: start with both ends (and the ``forced`` nodes), add
    the node farthest from the current interpolation until K are chosen.
    """
    idx = np.arange(torque.size)
    chosen = sorted({0, torque.size - 1} | {int(k) for k in forced})
    while len(chosen) < min(K, torque.size):
        dev = np.abs(torque - np.interp(idx, chosen, torque[chosen]))
        dev[chosen] = -1.0
        chosen = sorted(chosen + [int(np.argmax(dev))])
    return tuple(chosen)
