"""An independent integration of the same equations, written here from the notes with scipy."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp


def notes_rhs(prm):
    """Equations of shared/model-notes.md, typed independently of softstart.model."""
    m, m_n, J, c, c_n = prm["m"], prm["m_n"], prm["J"], prm["c"], prm["c_n"]
    b, b_n, r, al, th, lam, g, f0 = (prm[k] for k in ("b", "b_n", "r", "alpha", "theta", "lam", "g", "f0"))
    iw, eta, w0, wn, Mn, Mp = (prm[k] for k in ("i_w", "eta", "omega_0", "omega_n", "M_n", "M_p"))
    K = (Mn - Mp * (1 - wn / w0)) / (wn * (w0 - wn))
    F0 = f0 * m * g * (math.cos(lam) - (f0 * math.cos(lam) + math.sin(lam))
                       / (f0 * math.sin(lam) + math.cos(lam)) * math.sin(al))

    def torque(bd):
        w = iw * bd
        return (Mp + (K * w0 - Mp / w0) * w - K * w ** 2) * iw * eta

    def f(t, y):
        beta, u, x, bd, ud, xd = y
        d = beta * r - x / math.cos(al)
        dd = bd * r - xd / math.cos(al)
        S = c * d + b * dd
        return [bd, ud, xd, (torque(bd) - S * r) / J,
                (c * d * math.cos(th) - c_n * u - b_n * ud) / m_n,
                (S / math.cos(al) - m * g * math.sin(lam) - F0) / m]

    def outs(y):
        beta, u, x, bd, ud, xd = y
        d = beta * r - x / math.cos(al)
        dd = bd * r - xd / math.cos(al)
        return {"drive_torque_Nm": torque(bd), "rope_tension_N": c * d + b * dd, "boom_force_N": c_n * u,
                "drum_speed_rad_s": bd, "log_speed_m_s": xd}

    S0 = math.cos(al) * (F0 + m * g * math.sin(lam))
    y0 = [S0 / (c * r), S0 * math.cos(th) / c_n, 0, 0, 0, 0]
    return f, outs, y0


@pytest.mark.parametrize("method", ["LSODA", "DOP853"])
def test_independent_integration_agrees_on_peaks(paper, paper_baseline, method):
    prm = paper.params.as_dict()
    f, outs, y0 = notes_rhs(prm)
    t = np.linspace(0.0, 12.0, 240001)  # 50 us grid: fine enough to catch the peaks
    sol = solve_ivp(f, (0.0, 12.0), y0, method=method, t_eval=t, rtol=1e-10, atol=1e-12)
    assert sol.success
    o = outs(sol.y)
    for name, y in o.items():
        assert paper_baseline.peak(name)[1] == pytest.approx(np.max(y), rel=2e-4), name
        assert paper_baseline[name][-1] == pytest.approx(y[-1], rel=1e-5, abs=1e-6), name
