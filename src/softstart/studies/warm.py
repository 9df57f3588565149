"""``softstart compile``: warm the compile cache on purpose.

A single start runs its blocks in CasADi's virtual machine when the cache lacks them, and queues them
(``ocp.compiled``). This study runs the problem's ``run`` (its results discarded) so that its blocks are
queued, then builds the whole queue in the foreground, with a progress bar on a terminal. Later commands
load the compiled blocks: the same numbers, in less time.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from ..console import progress
from ..ocp import compiled


def warm_cache(problem_path: str | None = None) -> dict:
    """Run ``problem_path`` (if given) into a temporary folder, then compile every queued block.
    ``{"built", "failed", "seconds", "cache", "cache_MB"}``."""
    if problem_path is not None:
        from ..console import quiet_numerics
        from ..problem import load
        problem = load(problem_path)
        with tempfile.TemporaryDirectory() as tmp, quiet_numerics():
            if problem.params.hybrid:
                from .run import run_slack
                run_slack(problem).write(Path(tmp) / "r")
            else:
                from .run import run
                run(problem).write(Path(tmp) / "r")
    jobs = compiled.queued()
    bar = progress(None, desc="compile", unit="block", total=len(jobs))
    try:
        s = compiled.build_queue(lambda done, total: bar.update(1))
    finally:
        bar.close()
    cache = compiled.cache_dir()
    size = sum(p.stat().st_size for p in cache.glob("*")) if cache.exists() else 0
    return dict(s, cache=str(cache), cache_MB=size / 1e6)
