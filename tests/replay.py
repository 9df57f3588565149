"""Replays a controller's file through a model that shares no code with softstart.

Everything here is written again from ``shared/model-notes.md`` and the README's rules for playing a file:
the problem is read from its YAML file with PyYAML (so a number the file holds must be a number to any YAML
reader), the equations are typed anew, and scipy's ``solve_ivp`` integrates them. Nothing is imported from
softstart.

Rules of play (README, "What a controller plays"):

- the drum gets min(command, M(beta_dot)); M is eq. (14) for beta_dot >= 0 and M(0) below zero speed;
- a table's command is linear between its points; after its last point it rises at
  ``start.torque_rate_max_Nm_s`` (the .st file's ``_RATE_AFTER``) for ever, so the characteristic takes over;
- an increment column is played over each log's own holding torque r*S_k0;
- an amplifier card plays share(t) * M(beta_dot), the share ramped from its level to 1 over the ramp time.

The model options of a unilateral rope with slack and a log held by static friction switch modes at events.
"""

from __future__ import annotations

import csv
import math
import re
from pathlib import Path

import numpy as np
import yaml
from scipy.integrate import solve_ivp


def crane(path: Path, overrides: dict | None = None) -> dict:
    """The physical parameters of a problem file, read with PyYAML, with ``{"log.m_kg": ...}`` overrides."""
    d = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    for key, v in (overrides or {}).items():
        sec, name = key.split(".")
        d[sec][name] = v
    log, site, rope, boom, drive = d["log"], d["site"], d["rope"], d["boom"], d["drive"]
    for sec in (log, site, rope, boom, drive):
        for k, v in sec.items():
            assert not isinstance(v, str) or k == "model", f"{path}: {k} = {v!r} is not a number to PyYAML"
    c = rope.get("c_N_per_m")
    if c is None:
        c = rope["E_k_Pa"] * math.pi * rope["d_m"] ** 2 / (4 * rope["L_k_m"])
    if "m_n_kg" in boom:
        m_n, c_n = boom["m_n_kg"], boom["c_n_N_per_m"]
    else:
        s2 = math.sin(math.pi * boom["a_m"] / boom["L_m"]) ** 2
        m_n, c_n = boom["m_c_kg"] / (2 * s2), math.pi ** 4 * boom["EI_N_m2"] / (2 * boom["L_m"] ** 3 * s2)
    init = d.get("initial") or {}
    k = dict(m=log["m_kg"], f0=log["f0"], f_st=log.get("f_static"), g=site["g_m_s2"], lam=site["lambda_rad"],
             alpha=rope["alpha_rad"], c=c, b=rope["b_N_s_per_m"], unilateral=rope.get("model") == "unilateral",
             theta=boom["theta_rad"], m_n=m_n, c_n=c_n, b_n=boom["b_n_N_s_per_m"], J=drive["J_kg_m2"],
             r=drive["r_m"], iw=drive["i_w"], eta=drive["eta"], w0=drive["omega_0_rad_s"], wn=drive["omega_n_rad_s"],
             Mn=drive["M_n_Nm"], Mp=drive["M_p_Nm"], slack=init.get("slack_m", 0.0) or 0.0,
             S0=init.get("S_k0_N", "holding"), start=d["start"], t_end=d["simulation"]["t_end_s"],
             controller=d.get("controller"))

    def resistance(f):
        return f * k["m"] * k["g"] * (math.cos(k["lam"]) - (f * math.cos(k["lam"]) + math.sin(k["lam"]))
                                      / (f * math.sin(k["lam"]) + math.cos(k["lam"])) * math.sin(k["alpha"]))
    k["F0"] = resistance(k["f0"])
    k["F_st"] = resistance(k["f_st"] if k["f_st"] is not None else k["f0"])
    k["grav"] = k["m"] * k["g"] * math.sin(k["lam"])
    k["S_st"] = math.cos(k["alpha"]) * (k["F0"] + k["grav"])
    k["S_k0"] = 0.0 if k["slack"] > 0 else (k["S_st"] if k["S0"] == "holding" else float(k["S0"]))
    k["K"] = (k["Mn"] - k["Mp"] * (1 - k["wn"] / k["w0"])) / (k["wn"] * (k["w0"] - k["wn"]))
    return k


def characteristic(k: dict, bd: float) -> float:
    """Motor torque at the drum [N*m]: eq. (14) forward, M(0) when driven backwards."""
    w = k["iw"] * max(bd, 0.0)
    return (k["Mp"] + (k["K"] * k["w0"] - k["Mp"] / k["w0"]) * w - k["K"] * w * w) * k["iw"] * k["eta"]


def steady(k: dict) -> dict:
    """Exact steady rope tension, boom force and drive torque."""
    S = k["S_st"]
    return {"rope_tension_N": S, "boom_force_N": S * math.cos(k["theta"]), "drive_torque_Nm": k["r"] * S}


def table_command(t_pts, M_pts, rate_after: float | None):
    """Command [N*m] of a table: linear between its points, then rising at ``rate_after`` [N*m/s] (None: the
    characteristic replaces the table at its end, jump or not)."""
    t_pts, M_pts = np.asarray(t_pts, float), np.asarray(M_pts, float)

    def cmd(t):
        if t > t_pts[-1] and rate_after is None:
            return math.inf
        if t >= t_pts[-1]:
            return M_pts[-1] + (rate_after or 0.0) * (t - t_pts[-1])
        return float(np.interp(t, t_pts, M_pts))
    return cmd, list(t_pts)


def amplifier_torque(level: float, ramp_s: float):
    """An amplifier card's share of the characteristic at time t."""
    return lambda t: level + (1.0 - level) * min(t / ramp_s, 1.0)


def _rope(k: dict, y, taut: bool):
    """(tension, boom load) of the rope in state y: zero while slack."""
    ca, ct = math.cos(k["alpha"]), math.cos(k["theta"])
    d, dd = y[0] * k["r"] - y[2] / ca, y[3] * k["r"] - y[5] / ca
    return (k["c"] * d + k["b"] * dd, k["c"] * d * ct) if taut else (0.0, 0.0)


def _at_rest(k: dict) -> tuple:
    """(state, rope taut, log mode: 0 stuck, 1 moving) at t = 0."""
    ca, ct = math.cos(k["alpha"]), math.cos(k["theta"])
    if k["slack"] > 0:
        y = np.array([-k["slack"] / k["r"], 0, 0, 0, 0, 0], float)
    else:
        y = np.array([k["S_k0"] / (k["c"] * k["r"]), k["S_k0"] * ct / k["c_n"], 0, 0, 0, 0], float)
    taut = y[0] * k["r"] - y[2] / ca > 0 or not k["unilateral"]
    sticky = k["f_st"] is not None
    log = 0 if sticky and abs(_rope(k, y, taut)[0] / ca - k["grav"]) <= k["F_st"] * (1 + 1e-9) else 1
    return y, taut, log


def _advance(k: dict, y, taut: bool, log: int, t: float, t_stop: float, torque, peak: dict, dt: float,
             rtol: float = 1e-9, atol: float = 1e-11, max_step: float = 2e-3, samples=None) -> tuple:
    """Carry the state y (rope taut, log mode) from t to t_stop under the drum torque torque(t, beta_dot), restarting
    at every mode switch; the peaks of the loads, sampled every dt, go into ``peak``. ``samples``: (times, list):
    the states at those times in (t, t_stop] go into the list as (times, states, taut). Returns (y, taut, log)."""
    ca = math.cos(k["alpha"])
    sticky = k["f_st"] is not None

    def f(t, y, taut, log):
        S, boom = _rope(k, y, taut)
        x_dd = 0.0 if log == 0 else (S / ca - k["grav"] - log * k["F0"]) / k["m"]
        return [y[3], y[4], 0.0 if log == 0 else y[5], (torque(t, y[3]) - S * k["r"]) / k["J"],
                (boom - k["c_n"] * y[1] - k["b_n"] * y[4]) / k["m_n"], x_dd]

    while t < t_stop - 1e-12:
        events = []
        if k["unilateral"]:
            if taut:
                e = lambda t, y: _rope(k, y, True)[0]  # noqa: E731 -- the tension falls to zero
                e.direction = -1
            else:
                e = lambda t, y: min(k["c"] * (y[0] * k["r"] - y[2] / ca), _rope(k, y, True)[0])  # noqa: E731
                e.direction = 1
            events.append(("rope", e))
        if sticky:
            if log == 0:
                e = lambda t, y: _rope(k, y, taut)[0] / ca - k["grav"] - k["F_st"]  # noqa: E731 -- breakaway
                e.direction = 1
            else:
                e = lambda t, y: y[5]  # noqa: E731 -- the log stops
                e.direction = -1
            events.append(("log", e))
        for _, e in events:
            e.terminal = True
        sol = solve_ivp(lambda t, y: f(t, y, taut, log), (t, t_stop), y, method="LSODA", rtol=rtol, atol=atol,
                        max_step=max_step, events=[e for _, e in events] or None, dense_output=True)
        assert sol.status >= 0, sol.message
        t1 = float(sol.t[-1])
        tt = np.linspace(t, t1, max(3, int(math.ceil((t1 - t) / dt)) + 1))
        Y = sol.sol(tt)
        S = np.array([_rope(k, Y[:, i], taut)[0] for i in range(tt.size)])
        M = np.array([torque(tt[i], Y[3, i]) for i in range(tt.size)])
        peak["rope_tension_N"] = max(peak["rope_tension_N"], float(S.max()))
        peak["boom_force_N"] = max(peak["boom_force_N"], float((k["c_n"] * Y[1]).max()))
        peak["drive_torque_Nm"] = max(peak["drive_torque_Nm"], float(M.max()))
        if samples is not None:
            ts = samples[0][(samples[0] > t) & (samples[0] <= t1)]
            if ts.size:
                samples[1].append((ts, sol.sol(ts), taut))
        t, y = t1, sol.y[:, -1].copy()
        if sol.status == 1:
            which = next(name for (name, _), te in zip(events, sol.t_events) if te.size)
            if which == "rope":
                taut = not taut
            elif log == 0:
                log = 1
            else:
                y[5], log = 0.0, 0
    return y, taut, log


def play(k: dict, t_end: float, command=None, share=None, breaks=(), dt=2e-4) -> dict:
    """Overload factors {load: peak/steady} of a start over [0, t_end]: the drum gets min(command(t), M) (or
    share(t) * M); integration restarts at ``breaks`` (kinks of the command) and at every mode switch."""
    def torque(t, bd):
        M = characteristic(k, bd)
        return share(t) * M if share is not None else min(command(t), M)

    y, taut, log = _at_rest(k)
    peak = {"rope_tension_N": -np.inf, "boom_force_N": -np.inf, "drive_torque_Nm": -np.inf}
    stops = sorted(set(b for b in breaks if 0 < b < t_end)) + [t_end]
    t = 0.0
    for t_stop in stops:
        y, taut, log = _advance(k, y, taut, log, t, t_stop, torque, peak, dt)
        t = t_stop
    ss = steady(k)
    return {n: peak[n] / ss[n] for n in peak}


def read_csv(path: Path) -> dict:
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    return {c: np.array([float(r[c]) if r[c] != "" else np.nan for r in rows]) for c in rows[0]} if rows else {}


def read_structured_text(path: Path) -> tuple:
    """(times [s], drum torques [N*m], rate after [N*m/s]) of a profile_table.st."""
    text = Path(path).read_text(encoding="utf-8")
    arr = re.search(r"_TORQUE : ARRAY\[0\.\.\d+\] OF POINT := \[(.*?)\];", text).group(1)
    pts = [(int(x), int(y)) for x, y in re.findall(r"\(X := (-?\d+), Y := (-?\d+)\)", arr)]
    rate = int(re.search(r"_RATE_AFTER : INT := (-?\d+);", text).group(1))
    return [x / 1e3 for x, _ in pts], [float(y) for _, y in pts], float(rate)


def measured_start(k: dict, t_end: float, rate_Hz: float, noise: dict, seed: int, command=None) -> dict:
    """A synthetic measured start of the paper's (linear-rope) model ``k``: columns ``t_s`` and the channels of
    ``noise`` {channel: standard deviation}, each with independent Gaussian noise. The drum gets M(beta_dot)
    (an abrupt start), or min(command(t), M) with a command. LSODA, rtol 1e-10."""
    ca, ct = math.cos(k["alpha"]), math.cos(k["theta"])

    def torque(t, bd):
        M = characteristic(k, bd)
        return M if command is None else min(command(t), M)

    def f(t, y):
        S = k["c"] * (y[0] * k["r"] - y[2] / ca) + k["b"] * (y[3] * k["r"] - y[5] / ca)
        return [y[3], y[4], y[5], (torque(t, y[3]) - S * k["r"]) / k["J"],
                (k["c"] * (y[0] * k["r"] - y[2] / ca) * ct - k["c_n"] * y[1] - k["b_n"] * y[4]) / k["m_n"],
                (S / ca - k["grav"] - k["F0"]) / k["m"]]

    y0 = [k["S_k0"] / (k["c"] * k["r"]), k["S_k0"] * ct / k["c_n"], 0, 0, 0, 0]
    t = np.arange(int(round(t_end * rate_Hz)) + 1) / rate_Hz
    sol = solve_ivp(f, (0.0, t[-1]), y0, method="LSODA", t_eval=t, rtol=1e-10, atol=1e-12, max_step=1e-3)
    assert sol.status == 0, sol.message
    Y = sol.y
    clean = {"drum_speed_rad_s": Y[3], "log_speed_m_s": Y[5], "log_position_m": Y[2],
             "boom_force_N": k["c_n"] * Y[1],
             "rope_tension_N": k["c"] * (Y[0] * k["r"] - Y[2] / ca) + k["b"] * (Y[3] * k["r"] - Y[5] / ca),
             "drive_torque_Nm": np.array([torque(ti, bd) for ti, bd in zip(t, Y[3])])}
    rng = np.random.default_rng(seed)
    return {"t_s": t, **{c: clean[c] + rng.normal(0.0, sd, t.size) for c, sd in noise.items()}}


def measured_hybrid_start(k: dict, t_end: float, rate_Hz: float, noise: dict, seed: int, command=None) -> dict:
    """``measured_start`` on the model options (a slack unilateral rope, a log held by static friction): LSODA
    restarted at every mode switch (``_advance``), rtol 1e-10; the rope's tension zero while it is slack."""
    def torque(t, bd):
        M = characteristic(k, bd)
        return M if command is None else min(command(t), M)

    y, taut, log = _at_rest(k)
    t = np.arange(int(round(t_end * rate_Hz)) + 1) / rate_Hz
    peak = {"rope_tension_N": -np.inf, "boom_force_N": -np.inf, "drive_torque_Nm": -np.inf}
    pieces = [(t[:1], y[:, None], taut)]
    _advance(k, y, taut, log, 0.0, float(t[-1]), torque, peak, 1e-3, rtol=1e-10, atol=1e-12, max_step=1e-3,
             samples=(t, pieces))
    ts = np.concatenate([p[0] for p in pieces])
    Y = np.hstack([p[1] for p in pieces])
    taut = np.concatenate([np.full(p[0].size, p[2]) for p in pieces])
    assert np.array_equal(ts, t)
    S = np.array([_rope(k, Y[:, i], bool(taut[i]))[0] for i in range(t.size)])
    clean = {"drum_speed_rad_s": Y[3], "log_speed_m_s": Y[5], "log_position_m": Y[2], "boom_force_N": k["c_n"] * Y[1],
             "rope_tension_N": S, "drive_torque_Nm": np.array([torque(ti, bd) for ti, bd in zip(t, Y[3])])}
    rng = np.random.default_rng(seed)
    return {"t_s": t, **{c: clean[c] + rng.normal(0.0, sd, t.size) for c, sd in noise.items()}}


def write_csv(path: Path, cols: dict) -> Path:
    """Columns as a CSV file, 12 significant digits."""
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(cols)
        for row in zip(*cols.values()):
            w.writerow([f"{v:.12g}" for v in row])
    return Path(path)


def play_loop(k: dict, controller: dict, step, cycles: int) -> dict:
    """Overload factors of a closed loop: ``step(x_c, y) -> (u, x_c_next)`` (the loaded controller.casadi) once a
    cycle of ``controller.json``'s ``cycle_s``, held over the cycle, fed the measurement of ``delay_cycles``
    cycles ago (the first cycles: the one at t = 0), on the crane's model (a slack or unilateral rope and a sticking
    log switch as in ``play``). The measurement follows the README's rule, typed anew: round((y + noise_std * e) /
    quantum) * quantum, e = numpy.random.default_rng(seed).standard_normal((cycles + 1, sensors)), with
    ``sensors`` and ``seed`` from the problem file's controller: section. Returns {load: peak/steady} and the
    commands."""
    sec = k["controller"]
    sensors = list(sec["sensors"].items())
    assert [n for n, _ in sensors] == controller["y"], (sensors, controller["y"])
    e = np.random.default_rng(sec.get("seed", 0)).standard_normal((cycles + 1, len(sensors)))
    dt, delay = controller["cycle_s"], controller["delay_cycles"]
    y, taut, log = _at_rest(k)
    x_c = np.array(controller["x_c0"], float)
    peak = {"rope_tension_N": _rope(k, y, taut)[0], "boom_force_N": k["c_n"] * y[1], "drive_torque_Nm": k["r"] * k["S_k0"]}
    measured, commands = [], []
    for i in range(cycles):
        true = {"rope_tension_N": _rope(k, y, taut)[0], "drum_speed_rad_s": y[3]}
        row = []
        for j, (name, s) in enumerate(sensors):
            v = true[name] + (s or {}).get("noise_std", 0.0) * e[i, j]
            q = (s or {}).get("quantum", 0.0)
            row.append(round(v / q) * q if q > 0 else v)
        measured.append(row)
        u, x_next = step(x_c, measured[max(i - delay, 0)])
        u, x_c = float(u), np.array(x_next, float).ravel()
        commands.append(u)
        y, taut, log = _advance(k, y, taut, log, i * dt, (i + 1) * dt, lambda t, bd: min(u, characteristic(k, bd)),
                                peak, dt / 25, rtol=1e-10, atol=1e-12, max_step=dt / 5)
    ss = steady(k)
    return {"overload": {n: peak[n] / ss[n] for n in peak}, "commands": np.array(commands)}
