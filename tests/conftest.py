import os
import shutil
import time
from pathlib import Path

import pytest

from softstart.problem import load

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "problems" / "paper.yaml"

# The suite runs its files side by side on every core (pytest-xdist): a job inside it runs in one process, unless
# a test asks for worker processes (tests/test_parallel.py, the interrupts' jobs). The committed results were made
# with workers, so every regeneration test also checks that one process gives the same bytes.
os.environ.setdefault("SOFTSTART_WORKERS", "1")


def _descendants(proc):
    import psutil
    try:
        return proc.children(recursive=True)
    except psutil.Error:
        return []


def _interpreters(proc) -> bool:
    """multiprocessing's resource tracker and fork server: helpers of the interpreter, not of a command; they
    exit with it (``test_cli.test_no_process_outlives_its_command`` checks the command's session)."""
    import psutil
    try:
        cmd = " ".join(proc.cmdline())
    except psutil.Error:
        return False
    return "multiprocessing.resource_tracker" in cmd or "multiprocessing.forkserver" in cmd


def _alive(proc) -> bool:
    import psutil
    try:
        return proc.status() != psutil.STATUS_ZOMBIE
    except psutil.Error:
        return False


@pytest.fixture(autouse=True)
def no_process_left_behind():
    """After every test, no process that it started is left running (its commands' worker processes, gcc):
    the test process's children, waited for up to 5 s, since a stopped pool's workers take a moment to exit."""
    import psutil
    me = psutil.Process()
    before = me.children()  # a module's browser, say, which starts its helpers as it goes

    def started_here():
        kept = {d.pid for c in before for d in _descendants(c)} | {c.pid for c in before}
        return [c for c in me.children(recursive=True) if c.pid not in kept and _alive(c) and not _interpreters(c)]

    yield
    end = time.monotonic() + 5.0
    while True:
        left = started_here()
        if not left or time.monotonic() > end:
            break
        time.sleep(0.05)
    assert not left, "processes left behind: " + ", ".join(f"{c.pid} {' '.join(c.cmdline()[:4])}" for c in left)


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


# Fuzzing draws the same examples on every run, so a run's outcome never depends on luck;
# fresh random examples locally with: pytest --hypothesis-profile=explore
from hypothesis import settings  # noqa: E402

settings.register_profile("repeatable", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False, database=None)
settings.load_profile("repeatable")

# The files that take longest go first: ``--dist loadfile`` hands files to the workers in the queue's order, so a
# long file handed out last leaves one core idle at the end. xdist orders its queue by the number of tests in a
# file unless told not to (``--no-loadscope-reorder``, in pyproject.toml's addopts): the campaign's 8 tests, a
# minute of work, came near the end, after files of many quick tests. The order is the files' test time in a
# ``--durations=0`` run (heaviest first); it changes which worker runs a file and when, never what a test does.
FIRST = ("test_slack_campaign", "test_optimisation", "test_feedback", "test_laws", "test_cli", "test_interrupts",
         "test_pareto", "test_cranes", "test_feedback_slack", "test_robust", "test_hybrid", "test_fit", "test_replay",
         "test_fit_hybrid", "test_logger_records", "test_every_model", "test_bad_input", "test_fit_inputs",
         "test_report", "test_drive_model", "test_api")


def pytest_collection_modifyitems(items):
    def rank(item):
        stem = item.path.stem
        return FIRST.index(stem) if stem in FIRST else len(FIRST)
    items.sort(key=rank)  # a stable sort: each file's tests keep their order
