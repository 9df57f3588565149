import shutil
from pathlib import Path

import pytest

from softstart.cli import baseline
from softstart.problem import load

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "problems" / "paper.yaml"


@pytest.fixture(scope="session")
def paper():
    return load(PAPER)


@pytest.fixture(scope="session")
def paper_baseline(paper):
    return baseline(paper)


@pytest.fixture
def paper_copy(tmp_path):
    """A writable copy of the paper problem's text."""
    dst = tmp_path / "paper.yaml"
    shutil.copy(PAPER, dst)
    return dst
