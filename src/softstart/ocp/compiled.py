"""Small SX functions compiled to C and kept on disk, keyed by the functions themselves.

The blocks of a transcription (one shooting interval, its Jacobian and its Lagrangian Hessian) are evaluated
thousands of times per solve; compiled, they run two to three times faster than CasADi's virtual machine. The
function is hashed, its C code generated and compiled with ``gcc -O1 -ffp-contract=off`` (``-O0`` for a
function whose code is large, where gcc's optimiser takes minutes) into ``$SOFTSTART_CACHE`` (default
``~/.cache/softstart``) and loaded with ``casadi.external``. No fused multiply-add and no reordering, so a
compiled block computes the virtual machine's numbers bit for bit (``tests/test_compiled.py``): which of the
two runs changes no result, only the time.

Two ways to get there (``compiled_all``):

- ``now=True`` builds a missing library in the calling process (1 to 5 s the first time): for studies that
  solve one structure many times (the Pareto front, the robust start, the fit), where it pays for itself;
- ``now=False`` loads what the cache holds and otherwise runs the virtual machine, and leaves the function in
  the cache's queue: for single starts and tables, which solve once. ``softstart compile`` builds the queue
  (``build_queue``) when the user asks; no command leaves a compiler running behind it.

Without a C compiler, without a writable cache, or with ``SOFTSTART_JIT=0``, the functions run in the virtual
machine. The cache keeps within ``$SOFTSTART_CACHE_MB`` (default 256 MB, its queue included): after a build
or a queuing, the libraries loaded least recently and the oldest jobs go first (``cache.prune``).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import subprocess
import time
from pathlib import Path

import casadi as ca

from .. import interrupts
from .cache import cap_bytes, compile_library, newest_first, prune, read_job, write_job

FLAGS = ("-ffp-contract=off", "-fPIC", "-shared")
#: C code longer than this compiles at -O0: gcc -O1 spends minutes and GBs in register allocation on the
#: multi-phase start's largest Hessian blocks, for a speed-up that a single start never earns back
LARGE_CODE_BYTES = 1_500_000


def cache_dir() -> Path:
    return Path(os.environ.get("SOFTSTART_CACHE") or Path.home() / ".cache" / "softstart")


def enabled() -> bool:
    return os.environ.get("SOFTSTART_JIT", "1") != "0" and shutil.which("gcc") is not None


def _library(f: ca.Function, text: str) -> Path:
    """The library ``f`` compiles to in the cache: named by a hash of the function as CasADi serialises it
    (``text``), the flags that fix its numbers and CasADi's version. The optimisation level is not in the key:
    without fused multiply-add it changes no number."""
    key = hashlib.sha256(text.encode() + " ".join(FLAGS).encode() + ca.__version__.encode()).hexdigest()
    return cache_dir() / f"{f.name()}_{key[:24]}.so"


def _code(f: ca.Function) -> str:
    """The C code of ``f``."""
    cg = ca.CodeGenerator(f"{f.name()}.c", {"with_header": False})
    cg.add(f)
    return cg.dump()


def level_for(code: str, level: str) -> str:
    """gcc's optimisation for ``code``: ``level``, or -O0 for code of more than ``LARGE_CODE_BYTES``."""
    return "-O0" if len(code) > LARGE_CODE_BYTES else level


def _build(f: ca.Function, level: str, lib: Path) -> None:
    code = _code(f)
    if compile_library(code, (level_for(code, level),) + FLAGS, lib) != 0:
        lib.with_suffix(".failed").write_text("gcc failed\n", encoding="utf-8")
        raise subprocess.SubprocessError(f"gcc failed on {f.name()}")


def compiled_all(fs: list, level: str = "-O1", now: bool = True) -> list:
    """Each of ``fs`` compiled and loaded from the cache, or itself where that cannot be done. A function the
    cache lacks is built here if ``now``; otherwise it stays in the virtual machine and is queued for
    ``softstart compile``. ``level``: gcc's optimisation, -O1, or -O0 for large functions used in few solves
    (the fit's intervals compile several times faster at -O0 and run somewhat slower); no fused multiply-add
    either way, so the level changes no result."""
    if not enabled():
        return list(fs)
    out, queued, built = [], [], False
    for f in fs:
        text = f.serialize()
        lib = _library(f, text)
        try:
            if lib.exists():
                with contextlib.suppress(OSError):  # a cache that is read-only here still serves
                    os.utime(lib)  # used now: the last to go when the cache is pruned
            elif lib.with_suffix(".failed").exists():
                out.append(f)
                continue
            elif not now:
                queued.append((lib, level, text))
                out.append(f)
                continue
            else:
                lib.parent.mkdir(parents=True, exist_ok=True)
                _build(f, level, lib)
                built = True
            out.append(ca.external(f.name(), str(lib)))
        except (OSError, subprocess.SubprocessError, RuntimeError):
            out.append(f)  # no writable cache, no working compiler, a library that does not load: the VM
    if queued:
        with contextlib.suppress(OSError):  # a cache that cannot be written: the VM, as without a compiler
            queue = cache_dir() / "queue"
            queue.mkdir(parents=True, exist_ok=True)
            for lib, lvl, text in queued:
                write_job(queue, lib, lvl, text)
    if built or queued:
        with contextlib.suppress(OSError):
            prune(cache_dir(), cap_bytes())  # what this call loaded is the newest: it goes last
    return out


def queued(cache: Path | None = None) -> list:
    """The jobs waiting in the cache's queue, newest first."""
    return newest_first((cache or cache_dir()) / "queue")


def build_queue(progress=None) -> dict:
    """Build every queued function into its library, newest first, in this process (gcc as a child that an
    interrupt kills); ``progress(done, total)`` after each. ``{"built", "failed", "seconds"}``."""
    jobs = queued()
    t0, built, failed = time.perf_counter(), 0, 0
    for k, path in enumerate(jobs):
        interrupts.check()
        try:
            job = read_job(path)
            lib = Path(job["lib"])
            if not lib.exists():
                f = ca.Function.deserialize(job["function"])
                try:
                    _build(f, job.get("level", "-O1"), lib)
                    built += 1
                except subprocess.SubprocessError:
                    failed += 1
        except (OSError, ValueError, KeyError, RuntimeError):
            failed += 1  # a job pruned meanwhile, or a broken one
        path.unlink(missing_ok=True)
        if progress is not None:
            progress(k + 1, len(jobs))
    with contextlib.suppress(OSError):
        prune(cache_dir(), cap_bytes())
    return {"built": built, "failed": failed, "seconds": time.perf_counter() - t0}
