"""Console output: CasADi's and CVODES's own chatter kept out of ours, and progress bars for a terminal."""

from __future__ import annotations

import contextlib
import io
import sys

from tqdm import tqdm


@contextlib.contextmanager
def quiet_numerics():
    """Keep CasADi's and CVODES's own console chatter out of the output; a failure
    is reported in one line of ours instead."""
    sink = io.StringIO()
    with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
        yield sink


def progress(iterable, desc: str, unit: str, total: int | None = None):
    """``iterable`` with a tqdm bar on the terminal's own stderr (past ``quiet_numerics``); no bar at all when
    stderr is not a terminal (a pipe, a file, CI)."""
    return tqdm(iterable, desc=desc, unit=unit, total=total, file=sys.__stderr__, disable=None, leave=False)
