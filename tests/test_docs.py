"""The documentation site builds with warnings as errors (MkDocs ``--strict``), its problem-file reference
holds every key of the schema, and the README stays a short page for users."""

import os
import subprocess
import sys

import pytest
from conftest import ROOT

from softstart.problem import SCHEMA


def test_the_site_builds_strict_with_every_schema_key(tmp_path):
    pytest.importorskip("mkdocs") if not os.environ.get("CI") else None
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-d", str(tmp_path / "site")],
                       cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    page = (tmp_path / "site" / "problem-file" / "index.html").read_text(encoding="utf-8")
    for section, spec in SCHEMA.items():
        for key in (spec if isinstance(spec, dict) else {"": None}):
            path = f"{section}.{key}" if key else section
            assert f"<code>{path}</code>" in page, path
    assert "softstart.reproducibility" in (tmp_path / "site" / "api" / "index.html").read_text(encoding="utf-8")


def test_readme_is_short_and_the_changelog_has_this_version():
    from softstart import __version__
    assert len((ROOT / "README.md").read_text(encoding="utf-8").splitlines()) <= 300
    log = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    assert f"## [{__version__}]" in log and "Changes in issue" not in log


def test_the_readmes_problem_file_is_a_valid_problem():
    import re

    import yaml

    from softstart.problem import Problem
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = re.search(r"```yaml\n(.*?)```", text, re.S).group(1)
    p = Problem.from_dict(yaml.safe_load(block), "README.md")
    assert p.name == "paper" and p.start.caps["rope_tension_N"] == 1.15


def test_the_version_is_one_everywhere():
    """``softstart --version``, the changelog's newest entry and every committed result's version line agree."""
    import json
    import re

    from softstart import __version__
    out = subprocess.run([sys.executable, "-m", "softstart.cli", "--version"], capture_output=True, text=True).stdout
    assert out.strip() == f"softstart {__version__}"
    newest = re.search(r"^## \[(\d+\.\d+\.\d+)\]", (ROOT / "CHANGELOG.md").read_text(encoding="utf-8"), re.M)
    assert newest and newest.group(1) == __version__
    summaries = [p for p in (ROOT / "results").rglob("*.json")]
    assert summaries
    for p in summaries:
        assert json.loads(p.read_text(encoding="utf-8"))["softstart_version"] == __version__, p
    for p in (ROOT / "results").rglob("report.html"):
        assert f"softstart {__version__}" in p.read_text(encoding="utf-8"), p


def test_the_readmes_feedback_table_is_the_committed_result():
    from readme_tables import feedback_table
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    for line in feedback_table():
        assert line in text, line
    from readme_tables import shortest_robust_sentence
    assert shortest_robust_sentence() in text
