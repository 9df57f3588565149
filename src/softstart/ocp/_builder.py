"""The background builder of ``compiled.py``: ``python -I _builder.py CACHE``.

Compiles every job in ``CACHE/queue`` (a JSON file: the C code, the library to write, gcc's flags) into its
library, atomically, in the scheduler's idle class, until the queue is empty; then keeps the cache within its
size (``prune``) and removes ``CACHE/builder.lock``, which ``compiled._start_builder`` created for it. A job
that does not compile leaves ``<library>.failed``, so that it is not queued again. Standard library only: it
runs apart from softstart and its imports (``compiled.py`` compiles a library now through the same
``compile_library`` and prunes through the same ``prune``).
"""

import json
import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

CAP_MB = 256.0  #: the compile cache (libraries and queue) takes at most this many MB (1e6 bytes), or SOFTSTART_CACHE_MB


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


def prune(cache: Path, cap: int) -> list:
    """Remove the least recently used libraries of ``cache`` and the oldest jobs of its queue (oldest
    modification time first: ``compiled.py`` touches a library each time it loads one, a job is as old as its
    queuing) until together they take at most ``cap`` bytes; the paths removed, relative to ``cache``. A process
    that loaded a removed library keeps it; the next one compiles it again."""
    entries = _entries(list(cache.glob("*.so")) + list((cache / "queue").glob("*.json")))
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
    """The queue's jobs, the latest queued first: the structures the last processes solved are the likeliest
    to be solved again (a builder that was stopped leaves older jobs behind)."""
    return [path for _, path, _ in sorted(_entries(queue.glob("*.json")), key=lambda e: (-e[0], e[1]))]


def _stop(signum, frame):
    raise SystemExit(1)


def compile_library(code: str, flags, lib: Path) -> int:
    """gcc ``code`` with ``flags`` into ``lib``, atomically (built in a temporary folder beside it, then renamed:
    a concurrent reader never sees half a library); gcc's exit code."""
    with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
        c_file, part = Path(tmp) / "code.c", Path(tmp) / "lib.so"
        c_file.write_text(code, encoding="utf-8")
        gcc = subprocess.Popen(["gcc", *flags, str(c_file), "-o", str(part)], stdin=subprocess.DEVNULL,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, process_group=0)
        try:
            while True:  # polled: a signal handler runs between the waits, whichever thread took the signal
                try:
                    code = gcc.wait(0.05)  # interrupts.POLL_S (this file imports nothing of softstart)
                    break
                except subprocess.TimeoutExpired:
                    pass
        except BaseException:  # an interrupt, or the builder's SIGTERM: gcc and its cc1 stop too
            try:
                os.killpg(gcc.pid, signal.SIGKILL)
            except OSError:
                pass
            gcc.wait()
            raise
        if code == 0:
            os.replace(part, lib)
        return code


def build(job: dict) -> None:
    lib = Path(job["lib"])
    if lib.exists():
        return
    code = compile_library(job["code"], job["flags"], lib)
    if code != 0:
        lib.with_suffix(".failed").write_text(f"gcc exited with {code}\n", encoding="utf-8")


def main(cache: Path) -> None:
    signal.signal(signal.SIGTERM, _stop)
    # the idle class: it runs where the cores would idle. It stays in its launcher's session (its own process
    # group, away from the terminal's Ctrl-C): a new session is a new autogroup of the scheduler, which would
    # share the cores equally with the job that started it, whatever its priority
    os.nice(19)
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError):
        pass
    lock, queue = cache / "builder.lock", cache / "queue"
    try:
        while True:
            jobs = newest_first(queue)
            if not jobs:
                prune(cache, cap_bytes())
                return
            path = jobs[0]  # one at a time: a job queued meanwhile goes next
            os.utime(lock)  # alive: not stale
            try:
                build(json.loads(path.read_text(encoding="utf-8")))
            except (OSError, ValueError, KeyError):
                pass  # a job pruned meanwhile, or a broken one
            path.unlink(missing_ok=True)
    finally:
        lock.unlink(missing_ok=True)


if __name__ == "__main__":
    main(Path(sys.argv[1]))
