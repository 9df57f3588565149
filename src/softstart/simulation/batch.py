"""One drive law on many parameter sets at once: CVODES mapped over the parameter vectors, in threads.

The integrator of ``simulation.tight.Simulator`` already takes the physical
parameters as its input, so one integrator per law serves every point. Here
it is wrapped with the loads on the output grid and mapped over the points
(``Function.map(n, "thread", threads)``): one CasADi call per segment between
the law's torque jumps, no Python loop over points. Peaks are the sampled
maxima sharpened by the parabola through the top three samples (the output
grid is that of a verification, at most 1 ms). A chunk in which CVODES fails
is evaluated point by point, so that a failing point is reported alone.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from .. import interrupts, model
from ..drives import DriveLaw
from ..model import LOADS
from ..parameters import Parameters, SymbolicParameters
from .tight import SimulationSettings, Simulator, cached, vertex

CHUNK = 100  # points per mapped call


class Batch:
    """``law`` on many systems with the same output grid; ``overloads(ps)`` is the whole use."""

    def __init__(self, law: DriveLaw, settings: SimulationSettings, threads: int = 2):
        self.law, self.settings, self.threads = law, settings, threads
        self._sim = None

    def _segments(self, p: Parameters):
        """[(grid, Function (x0, P, U_in, U_out) -> (x_end, loads 3 x m), U_in, U_out, cache key)]: the
        law's parameters are inputs, so one Function serves every law of the same structure and grid."""
        sim = Simulator(p, self.law, self.settings)
        tg = sim.grid()
        U_left = sim.u_on(tg)
        cuts = [0] + [int(np.argmin(np.abs(tg - tj))) for tj in self.law.discontinuities()
                      if tg[0] < tj < tg[-1]] + [tg.size - 1]
        t, q, u, P = sim._sym
        ps = SymbolicParameters(P)
        M = self.law.torque(ps, t, q, u)
        loads = model.outputs(ps, q, M)
        out_fun = ca.Function("loads", [q, t, u, P], [ca.vertcat(*(loads[n] for n in LOADS))])
        dae = {"x": q, "t": t, "u": u, "p": P, "ode": sim._ode}
        segs = []
        for a, b in zip(cuts[:-1], cuts[1:]):
            g = tg[a:b + 1]
            key = ("batch", sim._key, g.tobytes())

            def build(g=g):
                F = ca.integrator("batch_sim", "cvodes", dae, float(g[0]), g, sim._opts())
                x0, Ps = ca.MX.sym("x0", 6), ca.MX.sym("P", P.numel())
                Ui, Uo = ca.MX.sym("Ui", self.law.n_u, g.size), ca.MX.sym("Uo", self.law.n_u, g.size)
                X = F(x0=x0, p=Ps, u=Ui)["xf"]
                Y = out_fun.map(g.size)(X, ca.DM(g[None, :]), Uo, ca.repmat(Ps, 1, g.size))
                return ca.Function("segment", [x0, Ps, Ui, Uo], [X[:, -1], Y])
            Ui = np.zeros((self.law.n_u, g.size))
            Ui[:, 1:] = U_left[:, a:b]  # CasADi applies column k on (t_k-1, t_k]
            segs.append((g, cached(key, build), Ui, U_left[:, a:b + 1], key))
        return segs

    def overloads(self, ps: list[Parameters]) -> tuple[dict, list]:
        """({load: overload of each point}, [error or None of each point]); a failed point's overloads are NaN."""
        n = len(ps)
        out = {name: np.full(n, np.nan) for name in LOADS}
        errors: list = [None] * n
        if not n:
            return out, errors
        segs = self._segments(ps[0])
        for i0 in range(0, n, CHUNK):
            idx = list(range(i0, min(n, i0 + CHUNK)))
            interrupts.check()
            began = time.monotonic()
            try:
                peaks = self._run(segs, [ps[i] for i in idx])
            except RuntimeError:
                peaks = []
                for i in idx:
                    try:
                        peaks.append(self._run(segs, [ps[i]])[0])
                    except RuntimeError as e:
                        interrupts.since(began)  # CasADi took the user's interrupt for an integrator error
                        errors[i] = "CVODES failed: " + " ".join(str(e).split())[:120]
                        peaks.append(None)
            interrupts.since(began)  # nor is a point the interrupt left unfinished a failed point
            for i, pk in zip(idx, peaks):
                if pk is None or not all(np.isfinite(v) for v in pk.values()):
                    errors[i] = errors[i] or "the simulation diverged"
                    continue
                ss = ps[i].steady
                for name in LOADS:
                    out[name][i] = pk[name] / ss[name]
        return out, errors

    def _run(self, segs, ps) -> list[dict]:
        """Sampled peaks {load: value} of each of ``ps`` (one mapped call per segment)."""
        m = len(ps)
        x = np.array([p.initial_state() for p in ps]).T
        P = np.array([p.vector() for p in ps]).T
        best = [dict.fromkeys(LOADS, -np.inf) for _ in ps]
        for g, seg, Ui, Uo, key in segs:
            F = seg if m == 1 else cached(("batch_map", key, m, self.threads),
                                            lambda seg=seg: seg.map(m, "thread", self.threads))
            xe, Y = F(x, P, Ui, Uo)
            x, Y = np.array(xe), np.array(Y)
            for k in range(m):
                Yk = Y[:, k * g.size:(k + 1) * g.size]
                for j, name in enumerate(LOADS):
                    y = Yk[j]
                    if not np.all(np.isfinite(y)):
                        raise RuntimeError("non-finite states")
                    best[k][name] = max(best[k][name], vertex(g, y)[1])
        return best
