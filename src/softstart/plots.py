"""Figures in the manner of the paper's Figs. 5-12, and before/after overlays.

Figures are built as ``matplotlib.figure.Figure`` objects, without pyplot, so
that importing softstart sets no backend; ``save`` writes one without a time
stamp. The figures of ``run`` lay themselves out when drawn (the "tight" layout
engine), so that inside ``deferred()`` (a results folder being written) all
the drawing happens at the end, in worker processes (``parallel.each``).
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import interrupts, parallel

if TYPE_CHECKING:
    from matplotlib.figure import Figure

# output name -> (paper figure, title, axis label, display scale)
TIME_HISTORIES = {
    "drum_speed_rad_s": (5, "Drive drum speed", "drum speed [rad/s]", 1.0),
    "boom_speed_m_s": (6, "Boom (equivalent mass) speed", "boom speed [m/s]", 1.0),
    "log_speed_m_s": (7, "Log speed", "log speed [m/s]", 1.0),
    "drive_torque_Nm": (10, "Drive torque at the drum", "drive torque [kN*m]", 1e-3),
    "rope_tension_N": (11, "Rope tension", "rope tension [kN]", 1e-3),
    "boom_force_N": (12, "Boom elastic force c_n*u", "boom force [kN]", 1e-3),
}
PHASE_PORTRAITS = {
    8: ("boom_deflection_m", "boom_speed_m_s", "Phase portrait of the boom",
        "boom deflection u [m]", "boom speed [m/s]"),
    9: ("rope_stretch_m", "rope_stretch_rate_m_s", "Phase portrait of the log on the rope",
        "rope stretch [m]", "rope stretch rate [m/s]"),
}
DPI = 110


def _mark_steady(ax, value, scale):
    ax.axhline(value * scale, color="k", ls="--", lw=0.9, label=f"exact steady {value * scale:.4g}")


def figure(**kwargs) -> "Figure":
    """``matplotlib.figure.Figure(**kwargs)``: matplotlib is imported on the first figure, not with softstart
    (a third of a second that a job spends where it would wait, ``preload``)."""
    from matplotlib.figure import Figure
    interrupts.check()  # an interrupt in matplotlib's import can be swallowed there; and a figure is a checkpoint
    return Figure(**kwargs)


def preload() -> None:
    """Import matplotlib's figures now: for a job to call while its worker processes compute."""
    import matplotlib.figure  # noqa: F401
    interrupts.check()


def new_figure(figsize, layout: str | None = None):
    """A Figure with one axis; ``layout="tight"``: laid out when drawn."""
    fig = figure(figsize=figsize, layout=layout)
    return fig, fig.add_subplot()


def _finish(fig, ax, fname: str, figures: dict, fontsize: int = 8) -> None:
    """Grid, legend, layout; record the figure under its file name."""
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=fontsize)
    figures[fname] = fig


_PENDING: list | None = None  # (Figure, path) that ``save`` recorded inside ``deferred()``


def _write(fig: Figure, path: Path) -> None:
    fig.savefig(path, dpi=DPI, metadata={"Software": None})


def save(figures: dict, out: Path) -> list[str]:
    """Write {file name: Figure} as PNGs without a time stamp (inside ``deferred()``: when it ends); return the
    file names."""
    for fname, fig in figures.items():
        if _PENDING is None:
            _write(fig, out / fname)
        else:
            _PENDING.append((fig, out / fname))
    return list(figures)


@contextmanager
def deferred(meanwhile=None):
    """Inside it ``save`` only records its figures; when it ends they are drawn and written, in worker processes,
    while this process calls ``meanwhile()``."""
    global _PENDING
    outer, _PENDING = _PENDING, []
    try:
        yield
        pending = _PENDING
    finally:
        _PENDING = outer
    parallel.each([lambda fig=fig, path=path: _write(fig, path) for fig, path in pending], meanwhile)


def paper_figures(tr, caption: str = "abrupt start") -> dict:
    """{file name: Figure} of fig05...fig12 for one trajectory."""
    names = {}
    for name, (num, title, ylabel, scale) in TIME_HISTORIES.items():
        fig, ax = new_figure((7, 3.6), "tight")
        t, y = tr.series(name)
        ax.plot(t, y * scale, lw=0.9, label=caption)
        ss = tr.steady[name]
        _mark_steady(ax, ss, scale)
        tp, vp = tr.peak(name)
        ax.plot([tp], [vp * scale], "o", color="C3", ms=5, label=f"peak {vp * scale:.4g} at {tp:.3f} s")
        ax.set(xlabel="time [s]", ylabel=ylabel, title=f"{title} (cf. paper Fig. {num})")
        _finish(fig, ax, f"fig{num:02d}_{name}.png", names)
    for num, (xn, yn, title, xl, yl) in PHASE_PORTRAITS.items():
        fig, ax = new_figure((5.2, 4.4), "tight")
        ax.plot(tr[xn], tr[yn], lw=0.6)
        ax.plot([tr.steady[xn]], [tr.steady[yn]], "k+", ms=12, mew=2, label="exact steady state")
        ax.plot([tr[xn][0]], [tr[yn][0]], "o", color="C2", ms=5, label="t = 0")
        ax.set(xlabel=xl, ylabel=yl, title=f"{title} (cf. paper Fig. {num})")
        _finish(fig, ax, f"fig{num:02d}_phase_{xn}.png", names)
    return names

OVERLAYS = ("drive_torque_Nm", "rope_tension_N", "boom_force_N", "log_speed_m_s")
#: loads whose overload the hoisting classes' dynamic factor phi_2 bounds (the hoist load on rope and boom)
HOISTED = ("rope_tension_N", "boom_force_N")


def data_limits(groups, names=OVERLAYS, t_max: float | None = None) -> dict:
    """{name: (lo, hi)}: y-limits [display units] holding every trajectory of ``groups`` (iterables of
    trajectories) up to ``t_max`` [s], so that figures comparing starts share their axes."""
    out = {}
    for name in names:
        scale = TIME_HISTORIES[name][3]
        lo, hi = math.inf, -math.inf
        for trs in groups:
            for tr in trs:
                if tr is None:
                    continue
                keep = tr.t <= (t_max if t_max is not None else tr.t[-1])
                lo, hi = min(lo, float(tr[name][keep].min())), max(hi, float(tr[name][keep].max()))
        pad = 0.05 * (hi - lo if hi > lo else abs(hi) or 1.0)
        out[name] = ((lo - pad) * scale, (hi + pad) * scale)
    return out


def mark_limits(ax, name: str, steady: float, scale: float, phi: dict | None = None, caps: dict | None = None,
                ylim=None) -> None:
    """The exact steady value, the caps [x steady] and, for rope and boom, the hoisting classes' phi_2 [x steady],
    each labelled; the y-limits widened to show the lowest class and every cap."""
    _mark_steady(ax, steady, scale)
    top = ylim[1] if ylim else ax.get_ylim()[1]
    if caps and name in caps:
        ax.axhline(caps[name] * steady * scale, color="C3", ls="--", lw=1.0, label=f"cap {caps[name]:g} x steady")
        top = max(top, caps[name] * steady * scale * 1.03)
    if phi and name in HOISTED:  # labelled at the right end, where every start has settled below them
        for hc, v in phi.items():
            ax.axhline(v * steady * scale, color="0.45", ls=":", lw=0.7)
            ax.annotate(f"{hc} phi_2 {v:.3f}", (1.0, v * steady * scale), xycoords=("axes fraction", "data"),
                        xytext=(-3, 1), textcoords="offset points", va="bottom", ha="right", fontsize=6,
                        color="0.3")
        top = max(top, min(phi.values()) * steady * scale * 1.03)
    if ylim:
        ax.set_ylim(ylim[0], top)


def time_limits(t_max: float) -> tuple:
    """x-limits [s] of a time history: a margin before t = 0, so that a peak in the first milliseconds (the
    abrupt start's torque) is drawn clear of the axis line instead of behind it."""
    return (-0.015 * t_max, t_max)


def outside_legend(ax, fontsize: int = 7) -> None:
    """The legend beside the axes: it never covers the data."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=fontsize, borderaxespad=0.0)


def overlay_figures(trajectories: dict, T: float, lower_bound: dict, gap: dict,
                    window: float | None = None, phi: dict | None = None, caps: dict | None = None,
                    ylim: dict | None = None) -> dict:
    """{file name: Figure} of before/after: each trajectory (label -> Trajectory) on one axis per quantity, with
    the steady value, the caps and (rope, boom) the hoisting classes' phi_2 labelled; ``ylim`` {name: limits}
    shared with the other figures that compare these starts."""
    names = {}
    first = next(iter(trajectories.values()))
    t_max = window or first.t[-1]
    for name in OVERLAYS:
        num, title, ylabel, scale = TIME_HISTORIES[name]
        fig, ax = new_figure((9.0, 3.8), "tight")
        for i, (label, tr) in enumerate(trajectories.items()):
            t, y = tr.series(name, t_max)
            ol = tr.overload(name)
            ax.plot(t, y * scale, lw=1.0 if i else 0.8, color=f"C{i}", label=f"{label}: overload {ol:.3f}")
        ss = first.steady[name]
        if name in lower_bound:
            ax.axhline(lower_bound[name] * ss * scale, color="k", ls=":", lw=1.2,
                       label=f"lower bound for T = {T:.3g} s: {lower_bound[name]:.4f} (gap {gap[name]:+.2f}%)")
        ax.axvline(T, color="0.5", lw=0.8, ls="-.", label=f"T = {T:.3g} s")
        mark_limits(ax, name, ss, scale, phi, caps, (ylim or {}).get(name))
        ax.set(xlabel="time [s]", ylabel=ylabel, title=f"{title}: before and after", xlim=time_limits(t_max))
        ax.grid(alpha=0.3)
        outside_legend(ax)
        names[f"compare_{name}.png"] = fig
    return names


def _scaled(series, factor):
    t, y = series
    return t, y * factor


def playback_figure(played, optimal, phi: dict, label: str) -> dict:
    """{"export_playback.png": Figure}: a controller table as played back beside the optimal start. Top: the
    table's command (its points marked) and the torque the drum received [kN*m]; bottom: rope tension over its
    exact steady value for both, with the hoisting classes' phi_2 (``phi``: class -> factor) labelled."""
    fig = figure(figsize=(7.5, 6.0), layout="tight")
    top, bottom = fig.subplots(2, 1, sharex=True)
    law, tr, o = played.law, played.trajectory, optimal.trajectory
    t = tr.t
    command = law.command(tr.p, t)
    top.plot(t, command * 1e-3, color="C1", lw=1.0, label=f"{label}: command")
    top.plot(law.times, law.torques * 1e-3, "o", color="C1", ms=3, label=f"{label}: its points")
    top.plot(*_scaled(tr.series("drive_torque_Nm"), 1e-3), color="C0", lw=0.9, label=f"{label}: torque at the drum")
    top.plot(*_scaled(o.series("drive_torque_Nm"), 1e-3), color="0.4", lw=0.8, ls="--", label="optimal start: torque")
    shown = max(float(np.max(law.torques)), float(np.max(tr["drive_torque_Nm"])), float(np.max(o["drive_torque_Nm"])))
    top.set(ylabel="drum torque [kN*m]", title=f"{label} as played back (the command rises on off the axis)",
            ylim=(0.0, 1.25 * shown * 1e-3))
    ss = tr.steady["rope_tension_N"]
    bottom.plot(*_scaled(tr.series("rope_tension_N"), 1 / ss), color="C0", lw=0.9,
                label=f"{label}: rope, overload {tr.overload('rope_tension_N'):.4f}")
    bottom.plot(*_scaled(o.series("rope_tension_N"), 1 / ss), color="0.4", lw=0.8, ls="--",
                label=f"optimal start: rope, overload {o.overload('rope_tension_N'):.4f}")
    for i, (hc, v) in enumerate(phi.items()):
        bottom.axhline(v, color="C3", lw=0.6, ls=":", alpha=0.4 + 0.15 * i)
        bottom.text(t[-1], v, f"{hc} phi_2 = {v:.3f} ", va="bottom", ha="right", fontsize=7, color="C3")
    bottom.set(xlabel="time [s]", ylabel="rope tension / exact steady [-]", xlim=time_limits(t[-1]),
               ylim=(0.9, max(max(phi.values()) + 0.05, tr.overload("rope_tension_N") + 0.05)))
    for ax, where in ((top, "lower right"), (bottom, "upper left")):  # where the data leave room
        ax.grid(alpha=0.3)
        ax.legend(loc=where, fontsize=7)
    return {"export_playback.png": fig}
