"""Ctrl-C belongs to the user (issue 19): SIGINT or SIGTERM at any moment of a command stops it within
``GRACE_S``, with exit 130 or 143. The target folder stays byte for byte as it was, nothing partial is left beside
it, and its lock is free. An interrupt is never a solver failure, in the CLI or the API."""

import fcntl
import hashlib
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

import pytest

from softstart import Problem, interrupts, parallel
from softstart.ocp import robust as ocp_robust
from softstart.starts import robust_start
from softstart.studies.fit import Calibration

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems"
SEED = ROOT / "results" / "paper"  # any earlier results: the interrupted command must leave them as they are
GRACE_S = 2.0  # from the signal to the exit (the acceptance)
JOB_ENV = dict(os.environ, SOFTSTART_WORKERS="2")  # the jobs run with worker processes: the workers stop too


def tree(folder: Path) -> dict:
    """{relative path: sha256} of every file under ``folder``."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


class Job:
    """``softstart ARGS --out X`` over a copy of ``seed`` (X's files before: ``before``)."""

    def __init__(self, tmp: Path, args: list, seed: Path = SEED):
        self.out = tmp / "X"
        shutil.copytree(seed, self.out)
        self.before = tree(self.out)
        self.args = args
        self.proc = subprocess.Popen([sys.executable, "-m", "softstart.cli", *args, "--out", str(self.out)],
                                     cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     env=JOB_ENV)
        self.started = time.monotonic()
        self.watcher = threading.Thread(target=self._watch)
        self.watcher.start()

    def _watch(self):
        _, self.err = self.proc.communicate()
        self.ended = time.monotonic()

    def signal_at(self, at_s: float, sig=signal.SIGINT) -> bool:
        """Send ``sig`` ``at_s`` after the start, unless the job ended first (then False)."""
        self.watcher.join(max(0.0, self.started + at_s - time.monotonic()))
        if not self.watcher.is_alive():
            return False
        self.proc.send_signal(sig)
        self.sent = time.monotonic()
        return True

    def check_stopped(self, sig=signal.SIGINT, grace: float | None = GRACE_S) -> None:
        """Every check of a stop; the time to stop (``waited``) within ``grace`` s unless that is None."""
        self.watcher.join(60)
        if self.watcher.is_alive():
            self.proc.kill()
            pytest.fail(f"{self.args}: still running 60 s after {sig.name}")
        err = self.err
        waited = self.waited = self.ended - self.sent
        at = self.sent - self.started
        assert self.proc.returncode == 128 + sig, f"{self.args} at {at:.1f} s: exit {self.proc.returncode}: {err}"
        assert grace is None or waited <= grace, f"{self.args} at {at:.1f} s: {waited:.2f} s to stop"
        assert "Traceback" not in err and f"interrupted ({sig.name})" in err, err
        assert tree(self.out) == self.before, f"{self.args} at {at:.1f} s: the folder changed"
        beside = [p.name for p in self.out.parent.iterdir() if p.name not in ("X", ".X.lock")]
        assert beside == [], f"{self.args} at {at:.1f} s: left {beside}"
        lock = self.out.parent / ".X.lock"
        if lock.exists():
            with open(lock) as fh:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)  # raises if the lock is still held


def test_every_command_stops_at_once(tmp_path):
    """run (early, and late: in the laws' searches or the writing), compare, pareto, robust and fit on SIGINT, and
    run on SIGTERM; the jobs run side by side, each over its own copy of earlier results."""
    cases = [(["run", str(PROBLEMS / "paper.yaml")], 1.5, signal.SIGINT),
             (["run", str(PROBLEMS / "paper.yaml")], 5.0, signal.SIGINT),  # it ends after 7.7 s alongside these
             (["compare", str(PROBLEMS / "paper.yaml")], 4.0, signal.SIGINT),
             (["pareto", str(PROBLEMS / "paper.yaml")], 3.0, signal.SIGINT),
             (["robust", str(PROBLEMS / "paper_robust.yaml")], 4.0, signal.SIGINT),
             (["fit", str(PROBLEMS / "paper_fit.yaml")], 2.0, signal.SIGINT),
             (["run", str(PROBLEMS / "paper.yaml")], 3.0, signal.SIGTERM)]
    jobs = []
    for i, (args, at, sig) in enumerate(cases):
        (tmp_path / str(i)).mkdir()
        jobs.append((Job(tmp_path / str(i), args), at, sig))
    for job, at, sig in sorted(jobs, key=lambda j: j[1]):
        assert job.signal_at(at, sig), f"{job.args} ended before {at} s: choose an earlier moment"
    starved = []
    for job, at, sig in jobs:
        job.check_stopped(sig, grace=None)
        if job.waited > GRACE_S:
            starved.append((job, at, sig))
    # Seven jobs and their workers share the suite's cores with the other tests: one can get a seventh of a core
    # or less, and then a C call of 0.3 s alone outlasts the grace. Such a job runs once more, alone, signalled
    # at a third of its moment (about as far into its work: beside the others a job runs at a third of its
    # speed or less), and must stop within the grace there. Every moment of every command alone: the slow test.
    for k, (job, at, sig) in enumerate(starved):
        (tmp_path / f"alone{k}").mkdir()
        again = Job(tmp_path / f"alone{k}", job.args)
        assert again.signal_at(at / 3, sig), f"{job.args} ended before {at / 3:.2f} s alone"
        again.check_stopped(sig)
        warnings.warn(f"{job.args[0]} at {at} s: {job.waited:.2f} s to stop beside the other jobs; at {at / 3:.2f} s "
                      f"alone, {again.waited:.2f} s")


SHARES = (0.02, 0.05, 0.1, 0.17, 0.25, 0.34, 0.44, 0.55, 0.67, 0.8)  # moments, as shares of the job's length


@pytest.mark.slow
@pytest.mark.parametrize("args, sig, shares", [
    (["run", "paper.yaml"], signal.SIGINT, SHARES),
    (["compare", "paper.yaml"], signal.SIGINT, SHARES),
    (["pareto", "paper.yaml"], signal.SIGINT, SHARES),
    (["robust", "paper_robust.yaml"], signal.SIGINT, SHARES),
    (["fit", "paper_fit.yaml"], signal.SIGINT, SHARES),
    (["run", "paper.yaml"], signal.SIGTERM, SHARES[::3])],
    ids=["run", "compare", "pareto", "robust", "fit", "run-SIGTERM"])
def test_stops_at_every_moment(tmp_path, args, sig, shares):
    """A full job gives the earlier results and the job's length; then the signal at moments spread over it."""
    args = [args[0], str(PROBLEMS / args[1])]
    lengths = []
    for seed in ("seed", "again"):  # the shorter of two full jobs: a job's length varies with the machine's load
        t0 = time.monotonic()
        full = subprocess.run([sys.executable, "-m", "softstart.cli", *args, "--out", str(tmp_path / seed)],
                              cwd=ROOT, capture_output=True, text=True, env=JOB_ENV)
        lengths.append(time.monotonic() - t0)
        assert full.returncode == 0, full.stderr
    length = min(lengths)
    for k, share in enumerate(shares):
        (tmp_path / str(k)).mkdir()
        job = Job(tmp_path / str(k), args, tmp_path / "seed")
        assert job.signal_at(share * length, sig), f"{args} ended before {share * length:.1f} s"
        job.check_stopped(sig)


@pytest.fixture
def python_handles_sigint():
    """The process as an interactive Python starts it: Python's own SIGINT handler, which ``import softstart``
    replaces with its own (``interrupts.install``). A shell's background job starts with SIGINT ignored (as
    ``pytest ... &`` did here: these tests then saw no interrupt at all), and the API leaves that alone."""
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    interrupts.install()
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, before)


@pytest.mark.usefixtures("python_handles_sigint")
def test_api_interrupt_is_keyboardinterrupt(monkeypatch):
    """Ctrl-C inside Ipopt (the robust start's solve) raises KeyboardInterrupt, not a NumericalFailure; CasADi
    alone reports it as the status NonIpopt_Exception_Thrown."""
    real = ocp_robust.ipopt

    def interrupted_inside(solver, **args):
        timer = threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT))
        timer.start()
        try:
            return real(solver, **args)
        finally:
            timer.cancel()

    monkeypatch.setattr(ocp_robust, "ipopt", interrupted_inside)
    with pytest.raises(KeyboardInterrupt) as caught:
        robust_start(Problem.from_yaml(PROBLEMS / "paper_robust.yaml"))
    assert isinstance(caught.value, interrupts.Interrupted) and caught.value.exit_code == 130


class _InterruptedInside:
    """A CasADi solver that sends this process SIGINT ``after`` s into each call, while Ipopt runs."""

    def __init__(self, solver, after: float):
        self.solver, self.after = solver, after

    def __call__(self, **args):
        timer = threading.Timer(self.after, os.kill, (os.getpid(), signal.SIGINT))
        timer.start()
        try:
            return self.solver(**args)
        finally:
            timer.cancel()

    def stats(self):
        return self.solver.stats()


@pytest.mark.usefixtures("python_handles_sigint")
def test_api_interrupt_inside_the_fit_is_keyboardinterrupt():
    """Ctrl-C inside the fit's Ipopt raises KeyboardInterrupt: the fit does not take the solve's status
    (NonIpopt_Exception_Thrown) for an outcome and go on to its next solve."""
    cal = Calibration(Problem.from_yaml(PROBLEMS / "paper_fit.yaml"), None, None, True)
    cal.ls.solver = _InterruptedInside(cal.ls.solver, 0.2)
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt) as caught:
        cal.solve()
    assert isinstance(caught.value, interrupts.Interrupted) and caught.value.exit_code == 130
    assert time.monotonic() - t0 < 0.2 + GRACE_S


def _c_call(rounds: int):
    """C that releases Python's lock and never lets its signal handler run, ``rounds`` rounds long."""
    return hashlib.pbkdf2_hmac("sha256", b"softstart", b"salt", rounds)


def test_interruptible_stops_the_wait_for_a_long_c_call():
    """A C call (as CasADi's building of a solver) delays Python's signal handler to its end; run through
    ``interrupts.interruptible`` its wait stops at once. Values and errors pass through as they are."""
    assert interrupts.interruptible(lambda a, b=0: a + b, 1, b=2) == 3
    with pytest.raises(ZeroDivisionError):
        interrupts.interruptible(lambda: 1 / 0)
    t0 = time.perf_counter()
    _c_call(100_000)
    rounds = int(100_000 * 0.8 / (time.perf_counter() - t0))  # about 0.8 s on this machine
    took = {}
    with interrupts.job():
        for how, call in (("direct", lambda: _c_call(rounds)),
                          ("interruptible", lambda: interrupts.interruptible(_c_call, rounds))):
            timer = threading.Timer(0.1, os.kill, (os.getpid(), signal.SIGINT))
            t0 = time.monotonic()
            timer.start()
            with pytest.raises(interrupts.Interrupted):
                call()
                time.sleep(5)  # the direct call: the handler runs here, once the call has returned
            took[how] = time.monotonic() - t0
            timer.join()
    assert took["interruptible"] < 0.1 + 0.25 < took["direct"], took


def test_a_signal_that_another_thread_receives_stops_the_wait_for_a_worker():
    """The kernel gives a process's signal to any of its threads (a pool's, tqdm's monitor); the main thread,
    waiting for a worker's result, still stops at once (it waits with a timeout, so its handler runs)."""
    with interrupts.job(), parallel.Jobs(2) as jobs:
        handle = jobs.submit(time.sleep, 3.0)
        other = threading.Thread(target=time.sleep, args=(1.0,))
        other.start()
        timer = threading.Timer(0.2, signal.pthread_kill, (other.ident, signal.SIGINT))
        t0 = time.monotonic()
        timer.start()
        with pytest.raises(interrupts.Interrupted):
            handle.get()
        took = time.monotonic() - t0
        timer.join()
        other.join()
    assert took < 0.2 + 0.3, took


def test_a_swallowed_interrupt_surfaces_at_the_next_figure():
    """An interrupt that a library swallowed (here: one the handler only recorded) is raised at the next
    checkpoint: drawing a figure is one (the fit's residuals and outputs, the modes' Jacobian, every solve,
    simulation and NLP block are others)."""
    from softstart import plots
    with interrupts.job():
        with interrupts.holding():
            os.kill(os.getpid(), signal.SIGINT)  # recorded, not raised
            time.sleep(0.05)
        with pytest.raises(interrupts.Interrupted):
            plots.figure()
