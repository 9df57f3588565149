"""The Python API: the README's example, overrides, immutability, results' helpers, no backend at import."""

import json
import re
import subprocess
import sys
from dataclasses import FrozenInstanceError

import pytest
from conftest import PAPER, ROOT

import softstart
from softstart.problem import ProblemError
from softstart.reports import to_json


def readme_example() -> str:
    text = (ROOT / "README.md").read_text()
    m = re.search(r"## Python API.*?```python\n(.*?)```", text, re.S)
    assert m, "README has no Python API example"
    return m.group(1)


def test_readme_example_runs(tmp_path, monkeypatch):
    (tmp_path / "problems").symlink_to(ROOT / "problems")
    monkeypatch.chdir(tmp_path)
    exec(compile(readme_example(), "README.md", "exec"), {})
    s = json.loads((tmp_path / "results" / "heavy_log" / "summary.json").read_text())
    assert s["optimal"]["start_time_s"] == 1.5
    assert s["problem"]["parameters"]["log.m_kg"] == 2000
    assert (tmp_path / "results" / "heavy_log" / "profile.csv").exists()


def test_import_sets_no_backend():
    code = ("import matplotlib, softstart, softstart.cli, softstart.plots, softstart.studies.pareto; "
            "import sys; print('matplotlib.pyplot' in sys.modules, matplotlib.rcParams._get_backend_or_none())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "None"]


def test_overrides_validate_like_a_file(paper):
    light = paper.with_overrides({"log.m_kg": 900, "start.T_s": 2.0})
    assert light.params.m == 900 and light.start.T == 2.0
    assert paper.params.m == 1280 and paper.start.T == 1.0  # the original is untouched
    with pytest.raises(ProblemError, match=r"paper.yaml: log.m_kg: expected a positive number"):
        paper.with_overrides({"log.m_kg": -1})
    with pytest.raises(ProblemError, match="did you mean 'm_kg'"):
        paper.with_overrides({"log.mass_kg": 900})
    with pytest.raises(ProblemError, match="SECTION.KEY"):
        paper.with_overrides({"m_kg": 900})


def test_from_dict_equals_from_yaml(paper):
    import yaml
    again = softstart.Problem.from_dict(yaml.safe_load(PAPER.read_text()), source=str(PAPER))  # as any reader
    assert again.params == paper.params and again.start == paper.start


def test_problem_is_frozen(paper):
    with pytest.raises(FrozenInstanceError):
        paper.name = "other"


def test_solution_does_not_depend_on_later_state(paper):
    a = paper.optimise(T=1.2)
    overload = a.summary()["overload"]["rope_tension_N"]
    paper.with_overrides({"log.m_kg": 2000}).optimise(T=1.2)  # reuses the same transcription
    assert a.summary()["overload"]["rope_tension_N"] == overload
    t, y = a.solution.sample("integrator", refine=2)
    assert t[-1] == pytest.approx(1.2)


def test_results_plot_and_write(paper, tmp_path):
    sim = paper.simulate("abrupt")
    figs = sim.plot()
    assert len(figs) == 8 and all(type(f).__name__ == "Figure" for f in figs)
    sim.write(tmp_path / "sim")
    written = json.loads((tmp_path / "sim" / "summary.json").read_text())["baseline"]
    figures = written.pop("figures")
    assert written == json.loads(to_json(sim.summary()))
    assert sorted(figures) == sorted(p.name for p in (tmp_path / "sim").glob("*.png"))
