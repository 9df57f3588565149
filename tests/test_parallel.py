"""Worker processes (issue 16): a job's independent parts in forked workers give what they give in one process, and
a worker's failure reaches the caller as what it was."""

import os

import numpy as np
import pytest

from softstart import parallel
from softstart.comparison import compare
from softstart.simulation import IntegrationFailed


class Unpicklable(Exception):
    def __init__(self, a, b):  # pickle rebuilds an exception from its args: this one cannot be
        super().__init__(f"{a} and {b}")


def fails(kind):
    if kind == "integration":
        raise IntegrationFailed("CVODES gave up after t = 1 s")
    raise Unpicklable("one", "two")


def square(x):
    return x * x


@pytest.fixture
def workers(monkeypatch):
    def use(n):
        monkeypatch.setenv("SOFTSTART_WORKERS", str(n))
    return use


def test_workers_from_the_environment(workers):
    workers(3)
    assert parallel.workers() == 3
    workers("several")
    assert parallel.workers() == 1  # not a number: every task in the calling process
    workers(0)
    assert parallel.workers() == 1


@pytest.mark.parametrize("n", [1, 2])
def test_tasks_give_their_results_and_their_failures(workers, n):
    workers(n)
    with parallel.Jobs() as jobs:
        ok = [jobs.submit(square, k) for k in range(5)]
        bad = jobs.submit(fails, "integration")
        odd = jobs.submit(fails, "unpicklable")
        assert [h.get() for h in ok] == [0, 1, 4, 9, 16]
        with pytest.raises(IntegrationFailed, match="CVODES gave up after t = 1 s"):
            bad.get()
        # from a worker: as itself where the exception pickles after all (tblib, imported with Dask, teaches
        # pickle to rebuild exceptions), else as a RuntimeError with its words
        with pytest.raises(Unpicklable if n == 1 else (Unpicklable, RuntimeError), match="one and two"):
            odd.get()
    assert parallel.each([lambda k=k: square(k) for k in range(4)]) == [0, 1, 4, 9]


@pytest.mark.parametrize("n", [1, 2])
def test_a_task_that_cannot_travel_fails_with_one_worker_too(paper, workers, n):
    """A task's arguments travel to a worker by pickle: with one worker they are pickled all the same, so the
    suite (one worker under xdist) meets what a user's two workers would. A verified start's trajectory holds
    CasADi functions and does not pickle."""
    workers(n)
    start = paper.optimise()
    with parallel.Jobs() as jobs:
        with pytest.raises(Exception, match="pickle"):
            jobs.submit(square, start.trajectory).get()
        assert jobs.submit(square, 3).get() == 9


def test_each_runs_what_does_not_pickle_in_workers(workers):
    workers(2)
    parent = os.getpid()
    local = {"offset": 10}  # a closure over local state: it does not pickle, the forked worker inherits it
    pids = parallel.each([lambda k=k: (os.getpid(), local["offset"] + k) for k in range(3)])
    assert [v for _, v in pids] == [10, 11, 12]
    assert all(pid != parent for pid, _ in pids)


def test_comparison_is_the_same_in_workers_and_in_one_process(paper, workers):
    """Every law's row and time to cap, whether the searches run in worker processes or here."""
    small = paper.with_overrides({"laws": {"linear": None, "zv": None, "exponential": None}})
    rows = {}
    for n in (1, 2):
        workers(n)
        rows[n] = compare(small).rows()
    for a, b in zip(rows[1], rows[2]):
        assert a.keys() == b.keys()
        for k in a:
            if isinstance(a[k], float):
                assert a[k] == b[k] or (np.isnan(a[k]) and np.isnan(b[k])), (a["law"], k)
            else:
                assert a[k] == b[k], (a["law"], k)
    assert rows[2][0]["time_to_cap_s"] is not None and rows[2][2]["time_to_cap_s"] is None
