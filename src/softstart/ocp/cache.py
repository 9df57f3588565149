"""The compile cache on disk: its libraries, its queue of functions to compile, its size limit, and gcc.

A library is built atomically (in a temporary folder beside it, then renamed), so a concurrent reader never
sees half of one. The queue holds functions that a command ran in CasADi's virtual machine because the cache
lacked them (``compiled.compiled_all(now=False)``); ``softstart compile`` builds them in the foreground
(``build_queue``). No process is left behind: gcc runs as a child of the command and is killed with its
process group when the command is interrupted.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import tempfile
from pathlib import Path

CAP_MB = 256.0  #: the compile cache (libraries and queue) takes at most this many MB (1e6 bytes), or SOFTSTART_CACHE_MB
POLL_S = 0.05  #: interrupts.POLL_S: gcc's wait is polled, so that a signal handler runs between the waits


def cap_bytes() -> int:
    """The cache's size limit in bytes: ``$SOFTSTART_CACHE_MB`` (a number of MB, 1e6 bytes; ``inf``: no limit),
    else ``CAP_MB``; a value that is not a positive number gives ``CAP_MB``, as a bad ``SOFTSTART_WORKERS`` gives
    one worker."""
    try:
        mb = float(os.environ.get("SOFTSTART_CACHE_MB", "") or CAP_MB)
    except ValueError:
        mb = CAP_MB
    if not mb > 0:  # also NaN
        mb = CAP_MB
    return int(min(mb * 1e6, 2.0 ** 62))


def _entries(paths) -> list:
    """(modification time, path, size) of each of ``paths`` that still exists."""
    out = []
    for path in paths:
        try:
            st = path.stat()
        except FileNotFoundError:
            continue
        out.append((st.st_mtime, path, st.st_size))
    return out


def _held(cache: Path) -> list:
    """(modification time, path, size) of what counts toward the cache's size: its libraries and queued jobs."""
    return _entries(list(cache.glob("*.so")) + list((cache / "queue").glob("*.json")))


def size_bytes(cache: Path) -> int:
    """What the cache holds toward ``cap_bytes()``: its libraries and queue [bytes]."""
    return sum(size for _, _, size in _held(cache))


def prune(cache: Path, cap: int) -> list:
    """Remove the least recently used libraries of ``cache`` and the oldest jobs of its queue (oldest
    modification time first: ``compiled.py`` touches a library each time it loads one, a job is as old as its
    queuing) until together they take at most ``cap`` bytes; the paths removed, relative to ``cache``. A process
    that loaded a removed library keeps it; the next one compiles it again."""
    entries = _held(cache)
    total = sum(size for _, _, size in entries)
    removed = []
    for _, path, size in sorted(entries):
        if total <= cap:
            break
        path.unlink(missing_ok=True)
        total -= size
        removed.append(str(path.relative_to(cache)))
    return removed


def newest_first(queue: Path) -> list:
    """The queue's jobs, the latest queued first: the structures the last commands solved are the likeliest
    to be solved again."""
    return [path for _, path, _ in sorted(_entries(queue.glob("*.json")), key=lambda e: (-e[0], e[1]))]


def compile_library(code: str, flags, lib: Path) -> int:
    """gcc ``code`` with ``flags`` into ``lib``, atomically; gcc's exit code. An interrupt kills gcc and its
    cc1 (their own process group) before it is passed on."""
    with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
        c_file, part = Path(tmp) / "code.c", Path(tmp) / "lib.so"
        c_file.write_text(code, encoding="utf-8")
        gcc = subprocess.Popen(["gcc", *flags, str(c_file), "-o", str(part)], stdin=subprocess.DEVNULL,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, process_group=0)
        try:
            while True:
                try:
                    rc = gcc.wait(POLL_S)
                    break
                except subprocess.TimeoutExpired:
                    pass
        except BaseException:
            try:
                os.killpg(gcc.pid, signal.SIGKILL)
            except OSError:
                pass
            gcc.wait()
            raise
        if rc == 0:
            os.replace(part, lib)
        return rc


def write_job(queue: Path, lib: Path, level: str, function: str) -> None:
    """Queue one function (CasADi's serialised text) for ``lib``, atomically; a job already queued stays."""
    job = queue / f"{lib.stem}.json"
    if job.exists():
        return
    part = queue / f".{lib.stem}.{os.getpid()}"
    part.write_text(json.dumps({"lib": str(lib), "level": level, "function": function}), encoding="utf-8")
    os.replace(part, job)


def read_job(path: Path) -> dict:
    return json.loads(path.read_text(encoding="utf-8"))
