"""Problem files: YAML in, a validated ``Problem`` out.

Every key carries its SI unit in its name (``m_kg``, ``c_N_per_m``...). Any
fault is raised as ``ProblemError`` whose one-line message names the file, the
key path and what was expected.
"""

from __future__ import annotations

import copy
import difflib
import math
import re
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import yaml

from .calibration import parse_fit
from .control.sensors import NMPC_TIGHT, parse_controller
from .drives import LAWS, check_options
from .errors import REQUIRED, ProblemError, read_text
from .model import LOADS
from .modes import fastest_mode, modes
from .parameters import Parameters, boom_from_geometry, rope_stiffness
from .scenarios import parse_scenarios
from .settings import MAX_START_S, ParetoSettings, StartSettings
from .simulation import SimulationSettings


class _DuplicateKey(yaml.MarkedYAMLError):
    pass


class _Loader(yaml.SafeLoader):
    """Safe YAML loader that reads ``4.082e5`` and ``1e6`` as numbers (as YAML 1.2 does)
    and refuses a key given twice in one mapping (plain YAML keeps the last silently)."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            try:
                dup = key in seen
            except TypeError:  # an unhashable key: let the base class say so
                break
            if dup:
                raise _DuplicateKey(problem=f"key '{key}' given twice", problem_mark=key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^[-+]?(?:[0-9][0-9_]*\.[0-9_]*|\.[0-9_]+|[0-9][0-9_]*)[eE][-+]?[0-9]+$""", re.X),
    list("-+0123456789."))


@dataclass(frozen=True)
class Check:
    """A value rule: ``ok(value)`` and the words for what is expected."""

    ok: object
    words: str


def _interval(lo, hi, lo_open=True, hi_open=True, unit=""):
    left, right = ("(" if lo_open else "["), (")" if hi_open else "]")
    return Check(lambda v: (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi),
                 f"a number in {left}{lo:g}, {hi:g}{right}{unit}")


POS = Check(lambda v: v > 0, "a positive number")
NONNEG = Check(lambda v: v >= 0, "a number >= 0")
ANY = Check(lambda v: True, "a finite number")
HALF_PI = math.pi / 2
TERRAIN = _interval(-HALF_PI, HALF_PI, unit=" rad")
ANGLE = _interval(0.0, HALF_PI, lo_open=False, unit=" rad")
UNIT_OPEN = _interval(0.0, 1.0, hi_open=False)
CAP = Check(lambda v: v >= 1, "an overload factor >= 1")


@dataclass(frozen=True)
class Field:
    kind: str = "number"          # number | int | str | choice | tension | loads
    check: Check = ANY
    default: object = REQUIRED
    choices: tuple = ()


SCHEMA: dict[str, dict[str, Field] | Field] = {
    "name": Field("str", default=None),
    "laws": Field("laws", default=None),
    "scenarios": Field("scenarios", default=None),
    "fit": Field("fit", default=None),
    "controller": Field("controller", default=None),
    "description": Field("str", default=""),
    "log": {"m_kg": Field(check=POS), "f0": Field(check=NONNEG), "f_static": Field(check=NONNEG, default=None)},
    "site": {"g_m_s2": Field(check=POS, default=9.81), "lambda_rad": Field(check=TERRAIN)},
    "rope": {"model": Field("choice", default="linear", choices=("linear", "unilateral")),
             "alpha_rad": Field(check=ANGLE), "b_N_s_per_m": Field(check=NONNEG),
             "c_N_per_m": Field(check=POS, default=None), "E_k_Pa": Field(check=POS, default=None),
             "d_m": Field(check=POS, default=None), "L_k_m": Field(check=POS, default=None)},
    "boom": {"theta_rad": Field(check=ANGLE), "b_n_N_s_per_m": Field(check=NONNEG),
             "m_n_kg": Field(check=POS, default=None), "c_n_N_per_m": Field(check=POS, default=None),
             "L_m": Field(check=POS, default=None), "a_m": Field(check=POS, default=None),
             "m_c_kg": Field(check=POS, default=None), "EI_N_m2": Field(check=POS, default=None)},
    "drive": {"J_kg_m2": Field(check=POS), "r_m": Field(check=POS), "i_w": Field(check=POS),
              "eta": Field(check=UNIT_OPEN), "omega_0_rad_s": Field(check=POS),
              "omega_n_rad_s": Field(check=POS), "M_n_Nm": Field(check=POS), "M_p_Nm": Field(check=POS),
              "motor_displacement_m3_rev": Field(check=POS, default=None)},
    "initial": {"S_k0_N": Field("tension", check=NONNEG, default=None),  # None: holding
                "slack_m": Field(check=NONNEG, default=0.0)},
    "simulation": {"t_end_s": Field(check=POS, default=12.0), "dt_out_s": Field(check=POS, default=1e-3),
                   "rtol": Field(check=_interval(0.0, 1e-3, hi_open=False), default=1e-9),
                   "atol": Field(check=POS, default=1e-10)},
    "start": {"objective": Field("choice", default="minmax", choices=("minmax", "shortest")),
              "T_s": Field(check=POS, default=1.0),
              "N": Field("int", check=Check(lambda v: 10 <= v <= 2000, "an integer in [10, 2000]"), default=100),
              "M": Field("int", check=Check(lambda v: 1 <= v <= 50, "an integer in [1, 50]"), default=4),
              "weights": Field("loads", check=NONNEG,
                               default={"rope_tension_N": 1.0, "boom_force_N": 1.0, "drive_torque_Nm": 0.0}),
              "caps": Field("loads", check=CAP, default={}),
              "torque_min_Nm": Field(default=0.0),
              "torque_rate_max_Nm_s": Field(check=POS, default=2.0e3),
              "settle_window_s": Field(check=POS, default=3.0),
              "export_period_s": Field(check=POS, default=0.01),
              "breakpoints": Field("int", check=Check(lambda v: v >= 2, "an integer >= 2"), default=8)},
    "pareto": {"T_min_s": Field(check=POS, default=0.5), "T_max_s": Field(check=POS, default=3.0),
               "points": Field("int", check=Check(lambda v: 2 <= v <= 1000, "an integer in [2, 1000]"),
                               default=40)},
}
RK4_STEP_RESOLUTION = 1.0  # largest RK4 step times the fastest mode's |eigenvalue|
MAX_SAMPLES = 2_000_000   # output samples of one time series
SAFE_NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]{0,99}")
SECTIONS_OPTIONAL = {"name", "description", "site", "initial", "simulation", "start", "pareto", "laws", "scenarios",
                     "fit", "controller"}
ROPE_GEOMETRY = ("E_k_Pa", "d_m", "L_k_m")
BOOM_REDUCED = ("m_n_kg", "c_n_N_per_m")
BOOM_GEOMETRY = ("L_m", "a_m", "m_c_kg", "EI_N_m2")


#: the verbs a ``Problem`` forwards to (``simulate``, ``optimise``, ``fit``): the layers above register them as
#: they load (``starts.py`` and ``studies/fit.py``, last lines; ``_verb`` loads them on first use), so this module
#: imports nothing above itself at its top
VERBS: dict = {}


@dataclass(frozen=True)
class Problem:
    """A validated problem: parameters and settings, frozen; studies start from here.

    ``data`` is the decoded problem document, kept so that ``with_overrides``
    validates a changed problem exactly as a file.
    """

    name: str
    source: str
    description: str
    params: Parameters
    simulation: SimulationSettings
    start: StartSettings
    pareto: ParetoSettings = field(default_factory=ParetoSettings)
    laws: dict = field(default_factory=dict)  # law name -> options, the set that compare and run show
    scenarios: tuple = ()  # scenarios.Scenario, nominal first (the robust start, maps)
    calibration: object = None  # calibration.FitSettings of the fit: section (softstart fit)
    controller: object = None  # control.ControllerSettings of the controller: section (softstart tune)
    data: dict = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def from_yaml(cls, path) -> "Problem":
        """Read and validate a YAML problem file (``ProblemError`` on any fault)."""
        return load(path)

    @classmethod
    def from_dict(cls, data: dict, source: str = "<dict>") -> "Problem":
        """Validate a problem given as nested dicts, keyed as a problem file."""
        return parse(copy.deepcopy(data), source)

    def with_overrides(self, overrides: dict) -> "Problem":
        """A new problem with problem-file key paths set, e.g. ``{"log.m_kg": 900}``; validated like a file."""
        data = copy.deepcopy(self.data)
        for path, value in overrides.items():
            keys = str(path).split(".")
            if len(keys) == 1 and keys[0] in SCHEMA and not isinstance(SCHEMA[keys[0]], dict):
                data[keys[0]] = value
                continue
            if len(keys) != 2 or keys[0] not in SCHEMA or not isinstance(SCHEMA[keys[0]], dict):
                raise ProblemError(self.source, str(path), "a key path SECTION.KEY of the problem file, with "
                                   f"SECTION one of {', '.join(k for k in SCHEMA if isinstance(SCHEMA[k], dict))}")
            section = data.get(keys[0])
            data[keys[0]] = section = dict(section) if isinstance(section, dict) else {}
            section[keys[1]] = value
        return parse(data, self.source)

    def simulate(self, law: str = "abrupt", T: float | None = None, **options):
        """Simulate a start-up law of the registry for a start of T [s] (default ``start.T_s``): a
        ``SimulationResult``. Options as in the ``laws:`` section; the abrupt start over the problem's
        window, any other law over its end plus ``start.settle_window_s``."""
        return _verb("simulate")(self, law, T, **options)

    def fit(self, records=None, hessian: str | None = None):
        """Calibrate the model on the measured starts of the ``fit:`` section (or ``records``: CSV paths or
        ``records.Record``): a ``FitResult`` whose ``.problem`` is the fitted problem."""
        return _verb("fit")(self, records, hessian)

    def modes(self) -> dict:
        """Natural frequencies [rad/s, Hz], damping ratios and mode shapes about the steady state."""
        return modes(self.params)

    def optimise(self, T: float | None = None):
        """The verified optimal start (at ``T`` [s], else ``start.T_s``): a ``VerifiedStart``, or with a slack or
        unilateral rope or static friction the multi-phase ``VerifiedPhasedStart``."""
        return _verb("optimise")(self, T)


#: the module that registers each verb as it loads
VERB_MODULES = {"simulate": "starts", "optimise": "starts", "fit": "studies.fit"}


def _verb(name: str):
    """The registered verb ``name``, its module (a layer above) loaded first if it is not yet."""
    if name not in VERBS:
        import importlib
        importlib.import_module(f".{VERB_MODULES[name]}", __package__)  # registers the verb as it loads
    return VERBS[name]


def _fail_unknown(file, path, key, allowed):
    near = difflib.get_close_matches(str(key), [str(a) for a in allowed], n=1, cutoff=0.6)
    hint = f" (did you mean '{near[0]}'?)" if near else ""
    raise ProblemError(file, f"{path}{key}", f"one of the known keys {sorted(allowed)}{hint}", key)


def _value(file, key, spec: Field, v):
    if spec.kind == "str":
        if not isinstance(v, str):
            raise ProblemError(file, key, "a string", v)
        return v
    if spec.kind == "choice":
        if v not in spec.choices:
            raise ProblemError(file, key, f"one of {', '.join(spec.choices)}", v)
        return v
    if spec.kind == "tension" and v == "holding":
        return None
    if spec.kind == "loads":
        if not isinstance(v, dict):
            raise ProblemError(file, key, f"a mapping with keys among {', '.join(LOADS)}", v)
        out = {}
        for k, x in v.items():
            if k not in LOADS:
                _fail_unknown(file, key + ".", k, LOADS)
            if x is None:
                continue
            out[k] = _number(file, f"{key}.{k}", spec.check, x)
        return out
    if spec.kind == "int":
        if isinstance(v, bool) or not isinstance(v, int):
            raise ProblemError(file, key, spec.check.words, v)
        if not spec.check.ok(v):
            raise ProblemError(file, key, spec.check.words, v)
        return v
    expected = spec.check.words + (" or 'holding'" if spec.kind == "tension" else "")
    return _number(file, key, spec.check, v, expected)


def _number(file, key, check: Check, v, expected=None):
    expected = expected or check.words
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ProblemError(file, key, expected + (" (units belong in the key name)" if isinstance(v, str) else ""), v)
    try:
        v = float(v)
    except OverflowError:
        v = math.inf
    if not math.isfinite(v):
        raise ProblemError(file, key, "a finite number", v)
    if not check.ok(v):
        raise ProblemError(file, key, expected, v)
    return v


def _laws(file, data, feedback: bool) -> dict:
    """The ``laws:`` section: law names, each with its options (or nothing); if absent, every law, the feedback
    laws only with a ``controller:`` section (``feedback``: they read its sensors)."""
    if data is None:
        return {name: {} for name, law in LAWS.items() if feedback or not law.feedback}
    if not isinstance(data, (dict, list)) or not data:
        raise ProblemError(file, "laws", "a mapping of law names to their options, or a list of law names", data)
    items = data.items() if isinstance(data, dict) else ((name, None) for name in data)
    out = {}
    for name, options in items:
        out[str(name)] = check_options(str(name), options, file)
    return out


def _section(file, name, spec: dict, data) -> dict:
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ProblemError(file, name, "a mapping of keys to values", data)
    for k in data:
        if k not in spec:
            _fail_unknown(file, name + ".", k, spec)
    out = {}
    for k, f in spec.items():
        if k not in data or data[k] is None and f.default is not REQUIRED:
            if f.default is REQUIRED:
                raise ProblemError(file, f"{name}.{k}", f"this key ({f.check.words})")
            out[k] = f.default
        else:
            out[k] = _value(file, f"{name}.{k}", f, data[k])
    return out


def _either(file, section, values, alone, group):
    """Exactly one of ``alone`` (keys given together) or ``group`` must be given."""
    have_a = [k for k in alone if values[k] is not None]
    have_g = [k for k in group if values[k] is not None]
    if have_a and have_g:
        raise ProblemError(file, f"{section}.{have_g[0]}",
                           f"either {' and '.join(alone)} or {', '.join(group)}, not both")
    if have_g:
        missing = [k for k in group if values[k] is None]
        if missing:
            raise ProblemError(file, f"{section}.{missing[0]}",
                               f"this key, with {', '.join(k for k in group if k != missing[0])}")
        return "geometry"
    missing = [k for k in alone if values[k] is None]
    if missing:
        raise ProblemError(file, f"{section}.{missing[0]}",
                           f"this key (a positive number), or the geometry {', '.join(group)}")
    return "reduced"


def parse(data, file="<problem>") -> Problem:
    """Validate a decoded YAML document and build the ``Problem``."""
    if data is None:
        raise ProblemError(file, "(top level)", "a mapping of sections; the file is empty")
    if not isinstance(data, dict):
        raise ProblemError(file, "(top level)", "a mapping of sections", data)
    for k in data:
        if k not in SCHEMA:
            _fail_unknown(file, "", k, SCHEMA)
    for k in SCHEMA:
        if k not in SECTIONS_OPTIONAL and k not in data:
            raise ProblemError(file, k, f"this section, with keys {', '.join(SCHEMA[k])}")
    top = {k: _value(file, k, SCHEMA[k], data[k]) if data.get(k) is not None else SCHEMA[k].default
           for k in ("name", "description")}
    laws = _laws(file, data.get("laws"), data.get("controller") is not None)
    sec = {k: _section(file, k, SCHEMA[k], data.get(k)) for k in SCHEMA if isinstance(SCHEMA[k], dict)}

    rope, boom, drive = sec["rope"], sec["boom"], sec["drive"]
    if _either(file, "rope", rope, ("c_N_per_m",), ROPE_GEOMETRY) == "geometry":
        c = rope_stiffness(rope["E_k_Pa"], rope["d_m"], rope["L_k_m"])
    else:
        c = rope["c_N_per_m"]
    if _either(file, "boom", boom, BOOM_REDUCED, BOOM_GEOMETRY) == "geometry":
        if not boom["a_m"] < boom["L_m"]:
            raise ProblemError(file, "boom.a_m", f"a pulley position inside the boom, below L_m = {boom['L_m']:g} m",
                               boom["a_m"])
        m_n, c_n = boom_from_geometry(boom["L_m"], boom["a_m"], boom["m_c_kg"], boom["EI_N_m2"])
    else:
        m_n, c_n = boom["m_n_kg"], boom["c_n_N_per_m"]
    if not drive["omega_n_rad_s"] < drive["omega_0_rad_s"]:
        raise ProblemError(file, "drive.omega_n_rad_s",
                           f"a nominal speed below omega_0_rad_s = {drive['omega_0_rad_s']:g} rad/s",
                           drive["omega_n_rad_s"])
    p = Parameters(
        m=sec["log"]["m_kg"], f0=sec["log"]["f0"], g=sec["site"]["g_m_s2"], lam=sec["site"]["lambda_rad"],
        alpha=rope["alpha_rad"], c=c, b=rope["b_N_s_per_m"], theta=boom["theta_rad"], m_n=m_n, c_n=c_n,
        b_n=boom["b_n_N_s_per_m"], J=drive["J_kg_m2"], r=drive["r_m"], i_w=drive["i_w"], eta=drive["eta"],
        omega_0=drive["omega_0_rad_s"], omega_n=drive["omega_n_rad_s"], M_n=drive["M_n_Nm"],
        M_p=drive["M_p_Nm"], S_k0=0.0 if sec["initial"]["slack_m"] > 0 else sec["initial"]["S_k0_N"],
        rope_model=rope["model"], f_static=sec["log"]["f_static"], slack=sec["initial"]["slack_m"],
        motor_displacement_m3_rev=drive["motor_displacement_m3_rev"])
    if p.f_static is not None and p.f_static < p.f0:
        raise ProblemError(file, "log.f_static", f"a static resistance coefficient at least f0 = {p.f0:g}", p.f_static)
    if p.slack > 0:
        if p.rope_model != "unilateral":
            raise ProblemError(file, "initial.slack_m", "no slack with rope.model linear (a linear rope cannot be "
                               "slack): set rope.model: unilateral", p.slack)
        if sec["initial"]["S_k0_N"] not in (None, 0.0):
            raise ProblemError(file, "initial.S_k0_N", "no initial tension with initial.slack_m (a slack rope "
                               "holds nothing): leave it out or 0", sec["initial"]["S_k0_N"])
    if p.F_res <= 0:
        raise ProblemError(file, "site.lambda_rad", "a slope and resistance that hold the log back "
                           f"(F0 + m*g*sin(lambda) = {p.F_res:.4g} N is not positive)", sec["site"]["lambda_rad"])
    hold = p.r * p.S_st
    start_torque = p.motor_drum_torque(0.0)
    if p.K <= 0:
        raise ProblemError(file, "drive.M_n_Nm", "a nominal torque above M_p*(1 - omega_n/omega_0) = "
                           f"{p.M_p * (1 - p.omega_n / p.omega_0):.4g} N*m, so that the characteristic is a "
                           "downward parabola (K > 0)", p.M_n)
    if not start_torque > hold:
        raise ProblemError(file, "drive.M_p_Nm", f"a starting torque that can hold the log: M_p*i_w*eta = "
                           f"{start_torque:.4g} N*m at the drum, must exceed r*S_st = {hold:.4g} N*m", p.M_p)
    sim = sec["simulation"]
    if sim["dt_out_s"] > sim["t_end_s"] / 10:
        raise ProblemError(file, "simulation.dt_out_s",
                           f"an output period at most t_end_s/10 = {sim['t_end_s'] / 10:g} s", sim["dt_out_s"])
    if sim["t_end_s"] / sim["dt_out_s"] > MAX_SAMPLES:
        raise ProblemError(file, "simulation.dt_out_s", f"at most {MAX_SAMPLES:.0e} output samples: "
                           f"a period of at least t_end_s/{MAX_SAMPLES:.0e} = {sim['t_end_s'] / MAX_SAMPLES:.3g} s",
                           sim["dt_out_s"])
    st = sec["start"]
    if st["torque_min_Nm"] > p.r * p.S_initial:
        raise ProblemError(file, "start.torque_min_Nm", f"a minimum torque at most the initial holding torque "
                           f"r*S_k0 = {p.r * p.S_initial:.4g} N*m", st["torque_min_Nm"])
    if st["objective"] == "shortest" and not st["caps"]:
        raise ProblemError(file, "start.caps", "at least one overload cap for the shortest-start objective")
    if not any(v > 0 for v in st["weights"].values()):
        raise ProblemError(file, "start.weights", "at least one positive weight", st["weights"])
    if st["export_period_s"] > st["T_s"]:
        raise ProblemError(file, "start.export_period_s", f"a period at most T_s = {st['T_s']:g} s",
                           st["export_period_s"])
    if st["T_s"] / st["export_period_s"] > MAX_SAMPLES:
        raise ProblemError(file, "start.export_period_s", f"at most {MAX_SAMPLES:.0e} samples over T_s",
                           st["export_period_s"])
    if st["breakpoints"] > st["N"] + 1:
        raise ProblemError(file, "start.breakpoints", f"at most N + 1 = {st['N'] + 1} points", st["breakpoints"])
    if st["T_s"] > MAX_START_S:
        raise ProblemError(file, "start.T_s", f"a start of at most {MAX_START_S:g} s", st["T_s"])
    par = sec["pareto"]
    if not par["T_min_s"] < par["T_max_s"]:
        raise ProblemError(file, "pareto.T_max_s", f"a start time above T_min_s = {par['T_min_s']:g} s",
                           par["T_max_s"])
    if par["T_max_s"] > MAX_START_S:
        raise ProblemError(file, "pareto.T_max_s", f"a start of at most {MAX_START_S:g} s", par["T_max_s"])
    if (st["T_s"] + st["settle_window_s"]) / min(1e-3, st["T_s"] / (st["N"] * st["M"])) > MAX_SAMPLES:
        raise ProblemError(file, "start.settle_window_s", "a verification window (T_s + settle_window_s) of at "
                           f"most {MAX_SAMPLES:.0e} samples of min(1 ms, T_s/(N*M))", st["settle_window_s"])
    try:
        h_max = RK4_STEP_RESOLUTION / fastest_mode(p, closed_loop=False)
    except (ValueError, ZeroDivisionError, np.linalg.LinAlgError) as e:
        raise ProblemError(file, "(parameters)",
                           f"a system with a steady state under the motor characteristic ({e})") from None
    if not math.isfinite(h_max):
        raise ProblemError(file, "(parameters)", "parameters of sizes that give finite dynamics")
    T_longest = max(st["T_s"], par["T_max_s"]) if "pareto" in data else st["T_s"]
    if T_longest / (st["N"] * st["M"]) > h_max:
        need = math.ceil(T_longest / (st["N"] * h_max))
        which = "T_s" if T_longest == st["T_s"] else "pareto.T_max_s"
        raise ProblemError(file, "start.M", f"at least {need} RK4 steps per interval (or more intervals N): the "
                           f"step {which}/(N*M) must not exceed {h_max:.3g} s, {RK4_STEP_RESOLUTION:g}/omega of the "
                           "fastest mode", st["M"])
    start = StartSettings(objective=st["objective"], T=st["T_s"], N=st["N"], M=st["M"],
                          weights={k: st["weights"].get(k, 0.0) for k in LOADS}, caps=dict(st["caps"]),
                          torque_min=st["torque_min_Nm"], torque_rate_max=st["torque_rate_max_Nm_s"],
                          settle_window=st["settle_window_s"], export_period=st["export_period_s"],
                          breakpoints=st["breakpoints"])
    name = top["name"] or Path(str(file)).stem
    if not SAFE_NAME.fullmatch(name):
        raise ProblemError(file, "name", "a plain name for the results folder (letters, digits, '.', '_', '-', "
                           "not starting with '.')", name)
    problem = Problem(name=name, source=str(file), description=top["description"], params=p,
                      simulation=SimulationSettings(t_end=sim["t_end_s"], dt_out=sim["dt_out_s"],
                                                    rtol=sim["rtol"], atol=sim["atol"]),
                      start=start, laws=laws, pareto=ParetoSettings(T_min=par["T_min_s"], T_max=par["T_max_s"],
                                                                    points=par["points"]),
                      data=data)
    if data.get("fit") is not None:
        problem = replace(problem, calibration=parse_fit(file, data["fit"], problem, SCHEMA))
    if data.get("controller") is not None:
        problem = replace(problem, controller=parse_controller(file, data["controller"], problem))
        if p.hybrid and "nmpc" in laws:  # the NMPC predicts with the paper's model
            if data.get("laws") is not None:
                raise ProblemError(file, "laws.nmpc", f"laws that run on the model options: {NMPC_TIGHT}", "nmpc")
            problem = replace(problem, laws={k: v for k, v in laws.items() if k != "nmpc"})
    if data.get("scenarios") is None:
        return problem
    return replace(problem, scenarios=parse_scenarios(file, data["scenarios"], problem, SCHEMA))


def load(path) -> Problem:
    """Read and validate a YAML problem file."""
    return parse(read(path), Path(path))


def read(path):
    """The decoded YAML document of a problem file (not yet validated)."""
    path = Path(path)
    text = read_text(path, "an existing problem file")
    try:
        data = yaml.load(text, Loader=_Loader)  # noqa: S506 (a SafeLoader)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "(syntax)"
        what = getattr(e, "problem", None) or "valid YAML"
        raise ProblemError(path, where, f"valid YAML ({what})") from None
    return data
