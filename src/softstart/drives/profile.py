"""A piecewise-linear torque profile, then the motor's own characteristic.

Used for optimal profiles and for breakpoint tables exported to PLC ramp
blocks. The profile is what the drive is asked for; the hydraulic motor can
never give more than its characteristic at the current speed, so the torque
applied is ``min(profile(t), M(beta_dot))``.

``increment=True`` plays the profile as an increment over the holding torque
r*S_k0 of whatever system it drives: the convention of the robust start, and
of every profile evaluated off its nominal problem (maps, sweeps).

``rate_after_Nm_s`` is the valve's rate limit: after the profile's last point
the command goes on rising at that rate, and the motor gives
min(command, M(beta_dot)), so the characteristic takes over where the command
meets it, without a jump. Without it (None) the characteristic replaces the
profile at its end, jump or not.
"""

from __future__ import annotations

import numpy as np

from .base import CASADI, DriveLaw


class TorqueProfile(DriveLaw):
    """Torque [N*m] between (times_s, torques_Nm): linear, plus ``curvature_Nm_s2[k]*(t - t_k)*(t - t_k+1)``
    on segment k (a quadratic through the same points; none by default); the characteristic after."""

    name = "profile"
    n_u = 6  # [use characteristic (0/1), torque at segment start, rate, start time, curvature, end time]

    def __init__(self, times_s, torques_Nm, curvature_Nm_s2=None, increment: bool = False,
                 rate_after_Nm_s: float | None = None):
        self.increment = bool(increment)
        self.rate_after = None if rate_after_Nm_s is None else float(rate_after_Nm_s)
        self.times = np.asarray(times_s, dtype=float)
        self.torques = np.asarray(torques_Nm, dtype=float)
        self.curvature = (np.zeros(max(self.times.size - 1, 0)) if curvature_Nm_s2 is None
                          else np.asarray(curvature_Nm_s2, dtype=float))
        if self.times.ndim != 1 or self.times.shape != self.torques.shape or self.times.size < 2:
            raise ValueError("a torque profile needs matching 1-D times and torques, at least two")
        if np.any(np.diff(self.times) <= 0):
            raise ValueError("profile times must increase strictly")

    @property
    def T(self) -> float:
        """End of the profile [s]; the motor characteristic takes over after it."""
        return float(self.times[-1] - self.times[0])

    def torque(self, p, t, q, u, ops=CASADI):
        ramp = u[1] + u[2] * (t - u[3]) + u[4] * (t - u[3]) * (t - u[5])
        if self.increment:
            ramp = ramp + p.r * p.S_initial
        char = p.motor_drum_torque(q[3])
        return ops.if_else(u[0] > 0.5, char, ops.fmin(ramp, char))

    def segments(self):
        rates = np.diff(self.torques) / np.diff(self.times)
        segs = [(float(t0), [0.0, float(M0), float(k), float(t0), float(c), float(t1)])
                for t0, t1, M0, k, c in zip(self.times[:-1], self.times[1:], self.torques[:-1], rates,
                                            self.curvature)]
        T = float(self.times[-1])
        if self.rate_after is None:
            segs.append((T, [1.0, 0.0, 0.0, T, 0.0, 0.0]))
        else:  # the command rises on at the rate limit; min(command, characteristic) hands over
            segs.append((T, [0.0, float(self.torques[-1]), self.rate_after, T, 0.0, T]))
        return segs

    def command(self, p, t) -> np.ndarray:
        """The command [N*m] at times ``t`` [s] on system ``p`` (before the motor caps it at its characteristic);
        after the last point the rate-limited rise, or NaN where the characteristic replaces the profile."""
        t = np.asarray(t, dtype=float)
        segs = self.segments()
        starts = np.array([s for s, _ in segs])
        k = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(segs) - 1)
        u = np.array([u for _, u in segs])[k].T
        M = u[1] + u[2] * (t - u[3]) + u[4] * (t - u[3]) * (t - u[5])
        if self.increment:
            M = M + p.r * p.S_initial
        return np.where(u[0] > 0.5, np.nan, M)

    def discontinuities(self):
        # at the handover the characteristic replaces the profile, which need not match it (without a rate
        # limit), or the command's slope changes: CVODES restarts there either way
        return [float(self.times[-1])]

    def cache_key(self) -> tuple:
        return super().cache_key() + (self.increment,)

    def increment_of(self, p) -> "TorqueProfile":
        """The same torques as an increment over ``p``'s holding torque r*S_k0 [N*m]."""
        if self.increment:
            return self
        return TorqueProfile(self.times, self.torques - p.r * p.S_initial, self.curvature, increment=True,
                             rate_after_Nm_s=self.rate_after)

    def describe(self) -> str:
        after = ("then motor characteristic" if self.rate_after is None else
                 f"then the command rising at {self.rate_after:g} N*m/s until it meets the motor characteristic")
        if self.increment:
            return (f"torque increment over the holding torque r*S_k0, {self.times.size} points over {self.T:g} s, "
                    + after)
        return f"torque profile of {self.times.size} points over {self.T:g} s, " + after
