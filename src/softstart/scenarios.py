"""The ``scenarios:`` section: the logs and sites one profile must serve, nominal first.

Two forms, as do-mpc's multi-stage robust MPC takes its uncertain values::

    scenarios:
      values:                      # every combination, the first key varying slowest
        log.m_kg: [1280, 600, 2000]  # the first value of each key is the problem's own
        log.f0: [0.7, 0.5, 0.9]
      weights: [...]               # optional, one per scenario, default 1

    scenarios:
      cases:                       # an explicit list; keys a case leaves out keep the nominal value
        - {log.m_kg: 1280, log.f0: 0.7}   # the first case is the nominal problem
        - {log.m_kg: 2000}

Keys are problem-file key paths of the physical sections (``PHYSICAL``). Each
scenario is validated as a problem file of its own; a fault is a
``ProblemError`` naming the scenario's key.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from .errors import ProblemError
from .parameters import SYMBOLS

PHYSICAL = ("log", "site", "rope", "boom", "drive", "initial")  # sections a scenario may vary
MAX_SCENARIOS = 100
GRID = 7  # values per varied key of the dense grid over the scenarios' box (robust, tune)


@dataclass(frozen=True)
class Scenario:
    """One scenario: its key values (problem-file key paths), weight and validated problem."""

    values: tuple          # ((key path, value), ...)
    weight: float
    problem: object

    @property
    def params(self):
        return self.problem.params

    @property
    def label(self) -> str:
        """``key = value, ...``: the scenario as messages and legends name it."""
        return ", ".join(f"{k} = {v:g}" for k, v in self.values)


def _number(file, key, v, words="a finite number"):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ProblemError(file, key, words, v)
    return float(v)


def _key_path(file, where, key, schema):
    keys = str(key).split(".")
    if (len(keys) != 2 or keys[0] not in PHYSICAL or not isinstance(schema.get(keys[0]), dict)
            or keys[1] not in schema[keys[0]]):
        raise ProblemError(file, f"{where}.{key}", "a key path SECTION.KEY of the problem file with SECTION one of "
                           f"{', '.join(PHYSICAL)}", key)
    return str(key)


def parse_scenarios(file, raw, nominal, schema) -> tuple:
    """The validated scenarios of the ``scenarios:`` section ``raw`` for the problem ``nominal``."""
    if raw is None:
        return ()
    if not isinstance(raw, dict) or not raw:
        raise ProblemError(file, "scenarios", "a mapping with 'values' (every combination) or 'cases' (a list), "
                           "and optionally 'weights'", raw)
    for k in raw:
        if k not in ("values", "cases", "weights"):
            raise ProblemError(file, f"scenarios.{k}", "one of the keys values, cases, weights", k)
    if ("values" in raw) == ("cases" in raw):
        raise ProblemError(file, "scenarios", "either 'values' (every combination) or 'cases' (a list), one of them")
    if "values" in raw:
        values = raw["values"]
        if not isinstance(values, dict) or not values:
            raise ProblemError(file, "scenarios.values", "a mapping of key paths to lists of values, nominal first",
                               values)
        lists = {}
        for key, vs in values.items():
            path = _key_path(file, "scenarios.values", key, schema)
            if not isinstance(vs, list) or not vs:
                raise ProblemError(file, f"scenarios.values.{key}", "a list of values, the problem's own first", vs)
            lists[path] = [_number(file, f"scenarios.values.{key}[{i}]", v) for i, v in enumerate(vs)]
        count = math.prod(len(v) for v in lists.values())
        where = "scenarios.values"
        if count > MAX_SCENARIOS:
            raise ProblemError(file, where, f"at most {MAX_SCENARIOS} combinations", count)
        cases = [dict(zip(lists, combo)) for combo in itertools.product(*lists.values())]
        labels = [None] * len(cases)
    else:
        given = raw["cases"]
        where = "scenarios.cases"
        if not isinstance(given, list) or not given:
            raise ProblemError(file, where, "a list of mappings of key paths to values, the nominal case first", given)
        if len(given) > MAX_SCENARIOS:
            raise ProblemError(file, where, f"at most {MAX_SCENARIOS} cases", len(given))
        cases, labels = [], []
        for i, case in enumerate(given):
            if not isinstance(case, dict):
                raise ProblemError(file, f"{where}[{i}]", "a mapping of key paths to values", case)
            cases.append({_key_path(file, f"{where}[{i}]", k, schema): _number(file, f"{where}[{i}].{k}", v)
                          for k, v in case.items()})
            labels.append(f"{where}[{i}]")
    keys = list(dict.fromkeys(k for case in cases for k in case))
    weights = raw.get("weights")
    if weights is None:
        weights = [1.0] * len(cases)
    elif not isinstance(weights, list) or len(weights) != len(cases):
        raise ProblemError(file, "scenarios.weights", f"a list of {len(cases)} positive weights, one per scenario",
                           weights)
    else:
        weights = [_number(file, f"scenarios.weights[{i}]", w, "a positive number") for i, w in enumerate(weights)]
        bad = [i for i, w in enumerate(weights) if w <= 0]
        if bad:
            raise ProblemError(file, f"scenarios.weights[{bad[0]}]", "a positive number", weights[bad[0]])
    base = nominal.with_overrides({"scenarios": None})
    out = []
    for i, (case, label, w) in enumerate(zip(cases, labels, weights)):
        try:
            prob = base.with_overrides(case)
        except ProblemError as e:
            raise ProblemError(file, f"{label or where}: {e.key}", e.expected + f" (scenario {i})", e.value) from None
        if i == 0 and prob.params != nominal.params:
            differ = [k for k in case if base.with_overrides({k: case[k]}).params != nominal.params]
            raise ProblemError(file, f"{label or where}.{differ[0] if differ else keys[0]}",
                               "the problem's own value first (the first scenario is the nominal problem)",
                               case.get(differ[0]) if differ else None)
        full = {k: case.get(k, nominal_value(base, k)) for k in keys}
        out.append(Scenario(values=tuple(full.items()), weight=w, problem=prob))
    return tuple(out)


def nominal_value(problem, key):
    """The nominal problem's value of a key path, as the parameters hold it."""
    for attr, (_, path, _, _) in SYMBOLS.items():
        if path == key:
            v = getattr(problem.params, attr)
            return problem.params.S_initial if attr == "S_k0" else v
    section, name = key.split(".")
    return problem.data.get(section, {}).get(name)


def box_grid(problem) -> tuple[tuple, list]:
    """(shape, [{key path: value}]) of the grid over the scenarios' box: ``GRID`` values per key that varies."""
    scs = problem.scenarios
    keys = [k for k, _ in scs[0].values]
    axes = []
    for j, key in enumerate(keys):
        vals = [sc.values[j][1] for sc in scs]
        lo, hi = min(vals), max(vals)
        axes.append(list(np.linspace(lo, hi, GRID)) if hi > lo else [lo])
    return tuple(len(a) for a in axes), [dict(zip(keys, map(float, combo))) for combo in itertools.product(*axes)]
