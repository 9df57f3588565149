"""The regeneration tests' check: a results folder against the committed one under the reproducibility
contract (``softstart.reproducibility``), which holds on any machine; bytes only where a test says so."""

from pathlib import Path

from softstart.reproducibility import compare_bytes, compare_folders


def assert_reproduces(new: Path, committed: Path, skip=()) -> None:
    """Every file of ``committed`` (but ``skip`` and hidden ones) is in ``new`` and says the same, and ``new``
    has no other file; a breach names the file, the row or key and the column."""
    findings = [f for f in compare_folders(committed, new) if f.name.split("/")[0] not in skip]
    bad = [f.line() for f in findings if not f.ok]
    assert not bad, "\n".join(bad)
    assert findings, f"nothing to compare in {committed}"


def assert_file_reproduces(new: Path, committed: Path) -> None:
    f = compare_bytes(committed.name, committed.read_bytes(), new.read_bytes())
    assert f.ok, f.line()
