"""Small SX functions compiled to C and kept on disk, keyed by the functions themselves.

The blocks of a transcription (one shooting interval, its Jacobian and its Lagrangian Hessian) are evaluated
thousands of times per solve; compiled, they run two to three times faster than CasADi's virtual machine. The
function is hashed, its C code generated and compiled with ``gcc -O1 -ffp-contract=off`` (or ``-O0``) into
``$SOFTSTART_CACHE`` (default ``~/.cache/softstart``) and loaded with ``casadi.external``. No fused multiply-add
and no reordering, so a compiled block computes the virtual machine's numbers bit for bit
(``tests/test_compiled.py``): which of the two runs changes no result, only the time.

Two ways to get there (``compiled_all``):

- ``now=True`` builds a missing library in the calling process (1 to 5 s the first time): for studies that
  solve one structure many times (the Pareto front, the robust start, the fit);
- ``now=False`` loads what the cache holds and otherwise runs the virtual machine at once, while one
  background builder (``_builder.py``: a detached process at the lowest priority, one per cache at a time)
  compiles the missing functions for the next process: for single starts and tables, which solve once.

Without a C compiler, without a writable cache, or with ``SOFTSTART_JIT=0``, the functions run in the virtual
machine. The cache keeps within ``$SOFTSTART_CACHE_MB`` (default 256 MB, its queue included): after a build
or a queuing, the libraries loaded least recently and the oldest jobs go first (``_builder.prune``); the
builder takes the newest job first.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import casadi as ca

from ._builder import cap_bytes, compile_library, prune

FLAGS = ("-ffp-contract=off", "-fPIC", "-shared")
BUILDER = Path(__file__).with_name("_builder.py")
LOCK = "builder.lock"  # in the cache: a background builder runs (its pid inside); removed when it ends
STALE_S = 600.0  # a lock its builder has not touched for this long is left over from a builder that died


def cache_dir() -> Path:
    return Path(os.environ.get("SOFTSTART_CACHE") or Path.home() / ".cache" / "softstart")


def enabled() -> bool:
    return os.environ.get("SOFTSTART_JIT", "1") != "0" and shutil.which("gcc") is not None


def _library(f: ca.Function, flags: tuple) -> Path:
    """The library ``f`` compiles to in the cache: named by a hash of the function as CasADi serialises it (its
    algorithm, a third of the time of generating its code), the compiler's flags and CasADi's version, which
    together fix the generated code."""
    key = hashlib.sha256(f.serialize().encode() + " ".join(flags).encode() + ca.__version__.encode()).hexdigest()
    return cache_dir() / f"{f.name()}_{key[:24]}.so"


def _code(f: ca.Function) -> bytes:
    """The C code of ``f``."""
    cg = ca.CodeGenerator(f"{f.name()}.c", {"with_header": False})
    cg.add(f)
    return cg.dump().encode()


def compiled_all(fs: list, level: str = "-O1", now: bool = True) -> list:
    """Each of ``fs`` compiled and loaded from the cache, or itself where that cannot be done. A function the
    cache lacks is built here if ``now``; otherwise it stays in the virtual machine and is queued for the
    background builder. ``level``: gcc's optimisation, -O1, or -O0 for large functions used in few solves (the
    fit's intervals compile several times faster at -O0 and run somewhat slower); no fused multiply-add either
    way, so the level changes no result."""
    if not enabled():
        return list(fs)
    flags = (level,) + FLAGS
    out, queued, built = [], [], False
    for f in fs:
        lib = _library(f, flags)
        try:
            if lib.exists():
                with contextlib.suppress(OSError):  # a cache that is read-only here still serves
                    os.utime(lib)  # used now: the last to go when the cache is pruned
            else:
                if not now:
                    queued.append((_code(f), lib))
                    out.append(f)
                    continue
                lib.parent.mkdir(parents=True, exist_ok=True)
                if compile_library(_code(f).decode(), flags, lib) != 0:
                    raise subprocess.SubprocessError(f"gcc failed on {f.name()}")
                built = True
            out.append(ca.external(f.name(), str(lib)))
        except (OSError, subprocess.SubprocessError, RuntimeError):
            out.append(f)  # no writable cache, no working compiler, a library that does not load: the VM
    if built:
        with contextlib.suppress(OSError):
            prune(cache_dir(), cap_bytes())  # what this call loaded is the newest: it goes last
    if queued:
        _queue(queued, flags)
    return out


def _queue(jobs: list, flags: tuple) -> None:
    """Leave each (code, library) in the cache's queue, and start the background builder unless one runs. A
    library that failed to build once (``.failed`` beside it) is not queued again."""
    queue = cache_dir() / "queue"
    try:
        queue.mkdir(parents=True, exist_ok=True)
        waiting = False
        for code, lib in jobs:
            job = queue / f"{lib.stem}.json"
            if lib.with_suffix(".failed").exists():
                continue
            waiting = True
            if job.exists():
                continue
            part = queue / f".{lib.stem}.{os.getpid()}"
            part.write_text(json.dumps({"lib": str(lib), "flags": list(flags), "code": code.decode()}),
                            encoding="utf-8")
            os.replace(part, job)
        if waiting:
            prune(cache_dir(), cap_bytes())  # a builder that was stopped leaves its queue: it counts too
            _start_builder(cache_dir())
    except OSError:
        pass  # a cache that cannot be written: the virtual machine, as without a compiler


def _start_builder(cache: Path) -> None:
    """Start ``_builder.py`` on ``cache`` if no builder holds its lock (a stale lock is taken over)."""
    lock = cache / LOCK
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            break
        except FileExistsError:
            try:
                if time.time() - lock.stat().st_mtime < STALE_S:
                    return  # a builder runs: it takes the new jobs too
                lock.unlink()
            except FileNotFoundError:
                pass
    else:
        return
    try:
        proc = subprocess.Popen([sys.executable, "-I", str(BUILDER), str(cache)], stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, process_group=0,
                                close_fds=True)
        os.write(fd, str(proc.pid).encode())
    except OSError:
        os.close(fd)
        lock.unlink(missing_ok=True)
        raise
    os.close(fd)


def builder_running(cache: Path | None = None) -> int | None:
    """The pid of the background builder working on ``cache`` (default: this process's), or None."""
    lock = (cache or cache_dir()) / LOCK
    try:
        text = lock.read_text().strip()
        return int(text) if text else -1  # -1: its launcher has not written the pid yet
    except (FileNotFoundError, ValueError):
        return None


def wait_for_builder(cache: Path | None = None, timeout: float = 120.0) -> bool:
    """Wait until no background builder works on ``cache``; False if one still does after ``timeout`` s."""
    end = time.monotonic() + timeout
    while builder_running(cache) is not None:
        if time.monotonic() > end:
            return False
        time.sleep(0.05)
    return True
