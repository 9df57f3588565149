"""Results folders that appear all at once or not at all, one writer at a time.

Results are written into ``.NAME.partial-PID/`` beside the target and swapped
into place at the end. The swap holds an exclusive lock on ``.NAME.lock``
beside the target, so concurrent writers into one folder serialise: each
sees a complete folder, and the last one to finish wins. A partial folder
left by a killed run is removed by the next run into the same place.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
from pathlib import Path

from . import interrupts


class OutputError(OSError):
    """The results folder cannot be used (``--out`` names a file, say)."""


@contextlib.contextmanager
def _locked(target: Path):
    lock = target.parent / f".{target.name}.lock"
    with open(lock, "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


@contextlib.contextmanager
def atomic_dir(target: Path, keep: tuple = ()):
    """Yield a fresh folder beside ``target``; move it into place only on success.

    ``keep``: subfolders of the previous ``target`` written by other commands
    (``pareto/``), carried over into the new one at the swap.
    """
    target = Path(target)
    if target.exists() and not target.is_dir():
        raise OutputError(f"{target}: --out: expected a folder, found a file")
    target.parent.mkdir(parents=True, exist_ok=True)
    with _locked(target):
        remove_stale(target)
    tmp = target.parent / f".{target.name}.partial-{os.getpid()}"
    try:  # made inside the try: an interrupt right after the folder appears still removes it
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        yield tmp
    except BaseException:
        with interrupts.deferred():  # a second Ctrl-C does not leave half a folder behind
            shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = target.parent / f".{target.name}.old-{os.getpid()}"
    interrupts.check()  # an interrupt the job received (a library may have swallowed it) stops it here
    with interrupts.deferred(), _locked(target):  # an interrupt lands before the swap or after it, not inside
        for name in keep:
            if (target / name).is_dir() and not (tmp / name).exists():
                (target / name).rename(tmp / name)
        if target.exists():
            target.rename(old)
        tmp.rename(target)
        shutil.rmtree(old, ignore_errors=True)


def remove_stale(target: Path) -> None:
    """Remove partial folders that killed runs (SIGKILL, power loss) left beside ``target``."""
    for d in target.parent.glob(f".{target.name}.*-*"):
        kind, _, pid = d.name.rpartition("-")
        if not (kind.endswith(".partial") or kind.endswith(".old")) or not pid.isdigit():
            continue
        try:
            os.kill(int(pid), 0)
            continue  # its run is still going
        except ProcessLookupError:
            shutil.rmtree(d, ignore_errors=True)
        except PermissionError:
            continue
