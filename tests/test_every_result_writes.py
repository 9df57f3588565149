"""Every result type writes through the API on every committed problem file where it applies, and each page
it writes opens in Chromium without an error (the CLI's writes are the regeneration tests'). All of it is slow
(``-m slow``): every study runs through the API in the default suite elsewhere, and ``test_every_model`` writes
the slack start's optimum (whose page once failed to render)."""

from pathlib import Path

import pytest
from conftest import ROOT
from test_report import _open, browser  # noqa: F401  (the module's Chromium)

import softstart
from softstart.comparison import compare
from softstart.htmlreport import REPORT
from softstart.studies.maps import Axis, robustness_map
from softstart.studies.sweep import load_sweep, run_sweep

PROBLEMS = sorted((ROOT / "problems").glob("*.yaml"))


def _opens(browser, folder: Path) -> None:  # noqa: F811
    assert (folder / REPORT).exists(), sorted(p.name for p in folder.iterdir())
    page, errors = _open(browser, folder)
    sizes = page.evaluate("Array.from(document.images).map(i => [i.complete, i.naturalWidth])")
    text = page.inner_text("body")
    page.close()
    assert not errors, errors
    assert all(ok and w > 0 for ok, w in sizes), sizes
    assert "undefined" not in text.lower()


@pytest.mark.slow
@pytest.mark.parametrize("path", PROBLEMS, ids=[p.stem for p in PROBLEMS])
def test_simulate_and_optimise_write_on_every_problem(path, tmp_path, browser):  # noqa: F811
    p = softstart.Problem.from_yaml(path)
    for name, result in (("simulate", p.simulate()), ("optimise", p.optimise())):
        _opens(browser, Path(result.write(tmp_path / name)))


@pytest.mark.slow
@pytest.mark.parametrize("stem", ["paper", "slack_start"])
def test_pareto_and_compare_write_on_both_models(stem, tmp_path, browser):  # noqa: F811
    p = softstart.Problem.from_yaml(ROOT / "problems" / f"{stem}.yaml")
    T = p.start.T
    _opens(browser, Path(softstart.pareto(p, T_grid=[T, T + 0.5]).write(tmp_path / "pareto")))
    _opens(browser, Path(compare(p).write(tmp_path / "compare")))


@pytest.mark.slow  # slack_robust's robust start takes minutes (issue 30)
@pytest.mark.parametrize("stem", ["paper_robust", "slack_robust"])
def test_robust_and_map_write(stem, tmp_path, browser):  # noqa: F811
    p = softstart.Problem.from_yaml(ROOT / "problems" / f"{stem}.yaml")
    _opens(browser, Path(softstart.robust(p).write(tmp_path / "robust")))
    m = robustness_map(p, Axis("log.m_kg", (600.0, 2000.0)), Axis("log.f0", (0.5, 0.9)), ["optimal"])
    _opens(browser, Path(m.write(tmp_path / "map")))


@pytest.mark.slow
def test_fit_writes(tmp_path, browser):  # noqa: F811
    p = softstart.Problem.from_yaml(ROOT / "problems" / "paper_fit.yaml")
    _opens(browser, Path(p.fit().write(tmp_path / "fit")))


@pytest.mark.slow
def test_a_sweep_on_the_slack_model_writes(tmp_path, browser):  # noqa: F811
    f = tmp_path / "s.yaml"
    f.write_text(f"problem: {ROOT / 'problems' / 'slack_start.yaml'}\nlaw: linear\ngrid:\n  log.m_kg: [900, 1500]\n",
                 encoding="utf-8")
    sweep = load_sweep(f)
    out = tmp_path / "sweep"
    result = run_sweep(sweep, out, workers=1, progress=False)
    _opens(browser, Path(result.write(out)))
