"""Atomic outputs: an interrupted or killed run leaves the previous results untouched."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import softstart.cli as cli
import softstart.starts as run_study
from softstart.atomic import remove_stale

PAPER = Path(__file__).resolve().parents[1] / "problems" / "paper.yaml"


@pytest.fixture
def previous(tmp_path):
    target = tmp_path / "results" / "paper"
    target.mkdir(parents=True)
    (target / "summary.json").write_text('{"previous": true}\n')
    return target


def leftovers(target: Path):
    return sorted(p.name for p in target.parent.iterdir() if p.name != target.name and not p.name.endswith(".lock"))


def test_interrupt_while_writing_in_process(previous, monkeypatch, capsys):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(run_study, "table1", interrupted)  # half of the files are written by then
    assert cli.main(["simulate", str(PAPER), "--out", str(previous)]) == 130
    assert "previous results left untouched" in capsys.readouterr().err
    assert [p.name for p in previous.iterdir()] == ["summary.json"]
    assert (previous / "summary.json").read_text() == '{"previous": true}\n'
    assert leftovers(previous) == []


def _start(target: Path, problem: Path = PAPER):
    return subprocess.Popen([sys.executable, "-m", "softstart.cli", "simulate", str(problem), "--out", str(target)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.fixture
def slow_writer(tmp_path):
    """The paper's problem with a 0.1 ms output period: writing takes long enough to be interrupted."""
    path = tmp_path / "slow.yaml"
    path.write_text(PAPER.read_text().replace("dt_out_s: 0.001 ", "dt_out_s: 0.0001"))
    return path


def _wait_for_partial(proc, target: Path, timeout=60.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if any(p.name.startswith(f".{target.name}.partial-") for p in target.parent.iterdir()):
            return True
        if proc.poll() is not None:
            return False
        time.sleep(0.005)
    return False


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_during_a_real_run(previous, sig, slow_writer):
    proc = _start(previous, slow_writer)
    assert _wait_for_partial(proc, previous), "the run never started writing"
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + sig, err  # 130 for SIGINT, 143 for SIGTERM
    assert "Traceback" not in err
    assert (previous / "summary.json").read_text() == '{"previous": true}\n'
    assert [p.name for p in previous.iterdir()] == ["summary.json"]
    assert leftovers(previous) == []


def test_killed_run_leaves_previous_and_next_run_cleans_up(previous):
    proc = _start(previous)
    assert _wait_for_partial(proc, previous)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    assert (previous / "summary.json").read_text() == '{"previous": true}\n'
    stale = leftovers(previous)
    assert len(stale) == 1 and stale[0].startswith(".paper.partial-")
    assert cli.main(["simulate", str(PAPER), "--out", str(previous)]) == 0
    assert leftovers(previous) == []
    assert "baseline" in (previous / "summary.json").read_text()


def test_partial_folder_of_a_live_run_is_kept(previous):
    live = previous.parent / f".paper.partial-{os.getpid()}"
    live.mkdir()
    remove_stale(previous)
    assert live.exists()


@pytest.mark.slow  # suite budget (4.4 s): the killed and live runs above keep the atomic write in the default suite
def test_concurrent_writers_serialise(tmp_path):
    """Several runs into one folder at once: all exit 0 and the folder is one complete result."""
    target = tmp_path / "results" / "paper"
    procs = [_start(target) for _ in range(4)]
    for proc in procs:
        _, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
    names = sorted(p.name for p in target.iterdir())
    summary = json.loads((target / "summary.json").read_text())
    assert sorted(["summary.json", "timeseries.csv", "table1.md", "report.html"] + summary["baseline"]["figures"]) == names
    assert leftovers(target) == []
