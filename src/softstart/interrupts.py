"""Interrupts belong to the user: SIGINT (Ctrl-C) and SIGTERM stop a job at once, and are never a solver's outcome.

CasADi catches an interrupt that lands inside Ipopt, MUMPS or an integrator
and reports it as a solver status (``NonIpopt_Exception_Thrown``) or a
``RuntimeError``. So the handler records when each signal came, and every
place that turns such an outcome into a failure first calls ``since(t0)``
with the time its CasADi call began: an interrupt that came during the call
is raised instead of the failure.

Importing softstart puts the handler on SIGINT if Python's own is there
(it raises ``KeyboardInterrupt`` as Python's does, as ``Interrupted``); the
command line also puts it on SIGTERM (``terminating``). ``deferred`` holds
both signals over a results folder's swap, so that a signal lands before or
after it, never inside.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time

SIGINT, SIGTERM = signal.SIGINT, signal.SIGTERM
SIGNALS = (SIGINT, SIGTERM)
_last: list = [None]  # (time.monotonic(), signal number) of the latest signal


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
    raise Interrupted(signum)


def since(t0: float) -> None:
    """Raise the interrupt that came since ``t0`` (``time.monotonic()``), if one did."""
    last = _last[0]
    if last is not None and last[0] >= t0:
        raise Interrupted(last[1])


def install() -> None:
    """Put the handler on SIGINT where Python's own handler is (in the main thread only)."""
    if threading.current_thread() is threading.main_thread() and \
            signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, _handler)


@contextlib.contextmanager
def terminating():
    """SIGTERM (a batch scheduler's stop) and SIGINT both raise ``Interrupted`` in the block."""
    previous = [signal.signal(s, _handler) for s in SIGNALS]
    try:
        yield
    finally:
        for s, h in zip(SIGNALS, previous):
            signal.signal(s, h)


@contextlib.contextmanager
def deferred():
    """Hold SIGINT and SIGTERM over the block; one that came meanwhile is delivered after it."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
