"""Interrupts belong to the user: SIGINT (Ctrl-C) and SIGTERM stop a job at once, and are never a solver's outcome.

The handler raises ``Interrupted`` (a ``KeyboardInterrupt``) and records when
the signal came. Two things can hide it:

- CasADi catches an interrupt that lands inside Ipopt, MUMPS or an integrator
  and reports it as a solver status (``NonIpopt_Exception_Thrown``) or a
  ``RuntimeError``. So every place that turns such an outcome into a failure
  first calls ``since(t0)`` with the time its CasADi call began.
- A library's bare ``except:`` (CasADi's ``SX.__hash__``, run a million times
  while a transcription is built) swallows it. So during a job (``job``: the
  command line's) ``check()`` at every solver call, every simulation, every
  block of an NLP and before a results folder's swap raises any interrupt the
  job received.

And two things delay it. Python runs its handler in the main thread only,
between bytecodes:

- so it waits for a long C++ call to return (building an Ipopt solver over a
  large graph, the fit's single-shooting Jacobian: 0.15 s alone, 2 s on a
  loaded machine). ``interruptible`` runs such a call in a helper thread
  while the main thread waits for it, where the handler runs at once. CasADi
  releases Python's lock inside its calls and is built with thread-safe
  symbolics;
- and the kernel may give the signal to another thread (a worker pool's,
  tqdm's monitor), which leaves a main thread blocked in a wait asleep. So
  the main thread waits for workers with a timeout (``parallel``, the sweep).

Importing softstart puts the handler on SIGINT if Python's own is there;
``job`` also puts it on SIGTERM. ``deferred`` holds an interrupt over a
results folder's swap, so that it lands before or after the swap, never
inside.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
import time

SIGINT, SIGTERM = signal.SIGINT, signal.SIGTERM
SIGNALS = (SIGINT, SIGTERM)
#: how long a wait of the main thread may block before its signal handler gets to run [s]: the waits for
#: workers and helper threads take this timeout (the kernel may hand a signal to any thread)
POLL_S = 0.05
_last: list = [None]   # (time.monotonic(), signal number) of the latest signal
_job: list = [None]    # time.monotonic() when the command line's job began (None outside one)
_held: list = [False]  # inside ``deferred``: record the signal, raise it at the block's end


class Interrupted(KeyboardInterrupt):
    """The user's interrupt (``signum``: SIGINT or SIGTERM)."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    @property
    def exit_code(self) -> int:
        """128 + the signal number, as a shell reports a job the signal ended: 130 for SIGINT, 143 for SIGTERM."""
        return 128 + self.signum


def _handler(signum, frame):
    _last[0] = (time.monotonic(), signum)
    if not _held[0]:
        raise Interrupted(signum)


def since(t0: float) -> None:
    """Raise the interrupt that came since ``t0`` (``time.monotonic()``), if one did."""
    last = _last[0]
    if last is not None and last[0] >= t0:
        raise Interrupted(last[1])


def of(error: BaseException, t0: float) -> Interrupted | None:
    """The interrupt behind ``error``: itself, or one that came since ``t0`` and that a C extension turned into
    another error as it unwound (numpy: ``SystemError: ... returned a result with an exception set``)."""
    if isinstance(error, Interrupted):
        return error
    if isinstance(error, KeyboardInterrupt):
        return Interrupted(SIGINT)
    try:
        since(t0)
    except Interrupted as stop:
        return stop
    return None


def interruptible(fn, *args, **kwargs):
    """``fn(*args, **kwargs)``, run in a helper thread while this one waits, so that an interrupt stops the wait at
    once (the helper, a daemon, finishes the call and its result is dropped). Outside the main thread ``fn`` runs
    here."""
    if threading.current_thread() is not threading.main_thread():
        return fn(*args, **kwargs)
    box: dict = {}

    def call():
        try:
            box["value"] = fn(*args, **kwargs)
        except BaseException as error:  # handed to the waiting thread as it is
            box["error"] = error

    helper = threading.Thread(target=call, name="softstart-interruptible", daemon=True)
    helper.start()
    while helper.is_alive():
        helper.join(POLL_S)  # the signal handler runs here
    if "error" in box:
        raise box["error"]
    return box["value"]


def check() -> None:
    """Inside a job, raise any interrupt it received (a library may have swallowed it)."""
    if _job[0] is not None:
        since(_job[0])


def install() -> None:
    """Put the handler on SIGINT where Python's own handler is (in the main thread only)."""
    if threading.current_thread() is threading.main_thread() and \
            signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, _handler)


@contextlib.contextmanager
def job():
    """A command line's job: SIGINT and SIGTERM raise ``Interrupted``, and ``check()`` watches for them. Yields
    the job's start (``time.monotonic()``)."""
    previous = [signal.signal(s, _handler) for s in SIGNALS]
    hook, sys.unraisablehook = sys.unraisablehook, _unraisable(sys.unraisablehook)
    _job[0] = time.monotonic()
    try:
        yield _job[0]
    finally:
        _job[0] = None
        sys.unraisablehook = hook
        for s, h in zip(SIGNALS, previous):
            signal.signal(s, h)


def _unraisable(hook):
    """``hook`` but quiet on an interrupt raised where Python cannot raise (a weakref callback of an import's
    module lock printed "Exception ignored in ..." and a traceback): the handler recorded it, and the next
    ``check()`` or ``since`` raises it."""
    def quiet(unraisable):
        if not isinstance(unraisable.exc_value, Interrupted):
            hook(unraisable)
    return quiet


@contextlib.contextmanager
def holding():
    """Hold an interrupt over the block (the handler only records it): the next ``check()`` or ``since`` raises it."""
    held, _held[0] = _held[0], True
    try:
        yield
    finally:
        _held[0] = held


@contextlib.contextmanager
def deferred():
    """Hold an interrupt over the block (the handler only records it); raise it at the block's end."""
    held, _held[0] = _held[0], True
    began = time.monotonic()
    try:
        yield
    finally:
        _held[0] = held
    if not held:
        since(began)
