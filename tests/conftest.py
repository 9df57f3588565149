import os
import shutil
import signal
from pathlib import Path

import pytest

from softstart.problem import load

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "problems" / "paper.yaml"

# The suite runs its files side by side on every core (pytest-xdist): a job inside it runs in one process, unless
# a test asks for worker processes (tests/test_parallel.py, the interrupts' jobs). The committed results were made
# with workers, so every regeneration test also checks that one process gives the same bytes.
os.environ.setdefault("SOFTSTART_WORKERS", "1")


@pytest.fixture(scope="session")
def paper():
    return load(PAPER)


@pytest.fixture(scope="session")
def paper_baseline(paper):
    return paper.simulate("abrupt").trajectory


@pytest.fixture
def paper_copy(tmp_path):
    """A writable copy of the paper problem's text."""
    dst = tmp_path / "paper.yaml"
    shutil.copy(PAPER, dst)
    return dst


def pytest_sessionfinish(session, exitstatus):
    """The suite leaves no process behind: the background builder of compiled blocks that its solves started
    (``softstart.ocp.compiled``) is stopped; its queue stays in the cache for the next process."""
    if hasattr(session.config, "workerinput"):
        return  # an xdist worker: the controller stops it, once
    from softstart.ocp.compiled import builder_running
    pid = builder_running()
    if pid is not None and pid > 0:
        try:
            if "_builder.py" in Path(f"/proc/{pid}/cmdline").read_text(errors="replace"):
                os.killpg(pid, signal.SIGTERM)
        except OSError:
            pass  # it ended meanwhile


# Fuzzing draws the same examples on every run, so a run's outcome never depends on luck;
# fresh random examples locally with: pytest --hypothesis-profile=explore
from hypothesis import settings  # noqa: E402

settings.register_profile("repeatable", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False, database=None)
settings.load_profile("repeatable")
