"""The independent parts of a job in forked worker processes: the comparison's searches for the time to cap and
the amplifier card's search, beside the main process's breakpoint tables (``Jobs``); a results folder's figures
(``each``).

Processes, not threads: CasADi releases the GIL inside its calls, also while it builds expressions, and its
expression graphs are not thread-safe. A forked worker starts with a copy of everything built so far (models,
integrators, transcriptions) and shares nothing afterwards. A task and its result travel by pickle, so tasks are
module-level functions of plain data (a ``Problem``, names, numbers) that return plain data.

``SOFTSTART_WORKERS`` sets the number of workers (default: the cores this process may use, at most
``MAX_WORKERS``); 0 or 1 runs every task in the calling process, when its result is asked for, as does a
daemonic process (a Dask worker), which may not fork, and a block inside ``alone()`` (a sweep's chunk: the
sweep distributes its own work). The results are the same either way: each task computes
what it would compute alone. Workers ignore SIGINT (the main process stops them) and die on SIGTERM; the main
process terminates them when the job ends, normally or not.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import pickle
import signal
import time

from . import interrupts

MAX_WORKERS = 4
_ALONE = [False]  # inside ``alone()``


def workers() -> int:
    """Worker processes a job may use (1: none, every task in the calling process)."""
    if _ALONE[0] or mp.current_process().daemon or "fork" not in mp.get_all_start_methods():
        return 1  # a daemonic process (a pool's or Dask's worker) may not fork, whatever the environment says
    given = os.environ.get("SOFTSTART_WORKERS", "").strip()
    if given:
        try:
            return max(1, int(given))
        except ValueError:
            return 1
    return max(1, min(MAX_WORKERS, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
                      else os.cpu_count() or 1))


@contextlib.contextmanager
def alone():
    """Every task of the block in the calling process: for work that is itself distributed (a sweep's chunk)."""
    outer, _ALONE[0] = _ALONE[0], True
    try:
        yield
    finally:
        _ALONE[0] = outer


def _child() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _call(fn, args):
    """(True, fn(*args)), or (False, what it raised), in a form that pickles."""
    try:
        return True, fn(*args)
    except Exception as e:  # noqa: BLE001 -- carried to the caller, who raises it
        try:
            pickle.loads(pickle.dumps(e))
        except Exception:  # noqa: BLE001 -- an exception that does not survive pickling: its words do
            e = RuntimeError(f"{type(e).__name__}: {e}")
        return False, e


class _There:
    """A task in a worker."""

    def __init__(self, handle):
        self.handle = handle

    def get(self):
        while not self.handle.ready():  # the signal handler runs between waits, whichever thread took the signal
            self.handle.wait(interrupts.POLL_S)
        ok, value = self.handle.get()
        if not ok:
            raise value
        return value


class _Here:
    """A task run in the calling process when its result is first asked for. Its arguments and result are
    pickled all the same, so that a task that could not travel to a worker fails with one worker too."""

    def __init__(self, fn, args):
        pickle.dumps(args)
        self.fn, self.args, self.done = fn, args, False

    def get(self):
        if not self.done:
            self.value, self.done = self.fn(*self.args), True
            pickle.dumps(self.value)
        return self.value


class Jobs:
    """``with Jobs() as jobs: r = jobs.submit(fn, *args); ... r.get()``: ``fn(*args)`` in a worker."""

    def __init__(self, n: int | None = None):
        self.n = workers() if n is None else n
        self._pool = None

    def __enter__(self) -> "Jobs":
        if self.n > 1:
            began = time.monotonic()
            with interrupts.holding():  # an interrupt while the workers are forked: after, so that they are stopped
                self._pool = mp.get_context("fork").Pool(self.n, initializer=_child)
            try:
                interrupts.since(began)
            except interrupts.Interrupted:
                self.__exit__()
                raise
        return self

    def submit(self, fn, *args):
        """A handle whose ``get()`` returns ``fn(*args)`` or raises what it raised."""
        return _Here(fn, args) if self._pool is None else _There(self._pool.apply_async(_call, (fn, args)))

    def __exit__(self, *exc) -> None:
        if self._pool is not None:
            with interrupts.holding():  # the workers stop, whatever comes meanwhile
                self._pool.terminate()
                self._pool.join()
            self._pool = None


_FORKED: list = []


def _forked(i: int):
    return _FORKED[i]()


def each(thunks: list, meanwhile=None) -> list:
    """``[thunk() for thunk in thunks]``, in workers forked here: a thunk need not pickle (the workers inherit it),
    its result must. ``meanwhile()``: called here while the workers work (before the thunks without workers)."""
    global _FORKED
    n = min(workers(), len(thunks))
    if n <= 1:
        if meanwhile is not None:
            meanwhile()
        return [thunk() for thunk in thunks]
    _FORKED = list(thunks)
    try:
        with Jobs(n) as jobs:  # forked now: the workers inherit the thunks
            handles = [jobs.submit(_forked, i) for i in range(len(thunks))]
            if meanwhile is not None:
                meanwhile()
            return [h.get() for h in handles]
    finally:
        _FORKED = []
