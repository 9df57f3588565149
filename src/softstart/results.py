"""Results folders: the header every summary file opens with, and one way to write a folder atomically, its
report page (``htmlreport``) included.

``Results.write(folder)`` evaluates the summary first (CasADi would catch a
Ctrl-C inside its own calls while the folder is being written), then writes
the result's files and the summary file into a folder that appears all at
once (``atomic.atomic_dir``).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from . import htmlreport
from ._version import __version__
from .atomic import atomic_dir
from .modes import modes
from .plots import deferred
from .reports import problem_block, to_json

#: subfolders of a results folder that other commands write, kept when run or simulate rewrite it
KEEP = ("pareto", "compare", "robust", "map", "fit", "tune")


def header(problem, with_modes: bool = True) -> dict:
    """``softstart_version``, ``problem`` and (``with_modes``) ``modes``: the opening keys of a summary file."""
    out = {"softstart_version": __version__, "problem": problem_block(problem)}
    if with_modes:
        out["modes"] = modes(problem.params)
    return out


def write_json(path: Path, obj) -> None:
    path.write_text(to_json(obj), encoding="utf-8")


class Results:
    """Base of a result that writes a folder. A subclass gives ``problem``, ``file_summary()`` (the whole summary
    file, opening with ``header``) and ``write_files(tmp, summary)``, which writes its other files and may add
    to ``summary`` (the figure names)."""

    keep: tuple = ()              # subfolders of the target kept on rewrite
    summary_file = "summary.json"

    def write(self, folder) -> Path:
        """Atomically: the result's files, its summary file and ``report.html`` (built from those files)."""
        summary = self.file_summary()  # every CasADi evaluation first: it would catch a Ctrl-C while writing
        with atomic_dir(Path(folder), keep=self.keep) as tmp:
            with deferred(htmlreport.template):  # the figures drawn at the end in worker processes; the page's
                # template compiled here meanwhile
                self.write_files(tmp, summary)
            write_json(tmp / self.summary_file, summary)
            htmlreport.write(tmp)
        return Path(folder)

    def report(self) -> str:
        """The text of the ``report.html`` that ``write`` puts in the folder (written to a temporary folder)."""
        with tempfile.TemporaryDirectory() as tmp:
            return (self.write(Path(tmp) / "result") / htmlreport.REPORT).read_text(encoding="utf-8")
