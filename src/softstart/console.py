"""Console output of the numerics: CasADi's and CVODES's own chatter kept out of ours."""

from __future__ import annotations

import contextlib
import io


@contextlib.contextmanager
def quiet_numerics():
    """Keep CasADi's and CVODES's own console chatter out of the output; a failure
    is reported in one line of ours instead."""
    sink = io.StringIO()
    with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
        yield sink
