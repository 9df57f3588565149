"""The command line: committed results regenerate, bad input gets one line and no output."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from softstart.cli import main

ROOT = Path(__file__).resolve().parents[1]


def _close(a, b, path="summary"):
    """Recursive comparison: same keys, numbers to 1e-9 relative."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), path
        for k in a:
            _close(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _close(x, y, f"{path}[{i}]")
    elif isinstance(a, float) and isinstance(b, (int, float)):
        assert math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12), f"{path}: {a} != {b}"
    else:
        assert a == b, f"{path}: {a!r} != {b!r}"


def test_simulate_regenerates_committed_summary(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)  # the summary records the problem path as given
    out = tmp_path / "paper"
    assert main(["simulate", "problems/paper.yaml", "--out", str(out)]) == 0
    new = json.loads((out / "summary.json").read_text())
    committed = json.loads((ROOT / "results" / "paper" / "summary.json").read_text())
    _close(new["problem"], committed["problem"])
    _close(new["baseline"], committed["baseline"])
    assert (out / "table1.md").read_text() == (ROOT / "results" / "paper" / "table1.md").read_text()
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["summary.json", "timeseries.csv", "table1.md", "report.html"] + new["baseline"]["figures"])


def test_summary_contract(tmp_path):
    out = tmp_path / "r"
    assert main(["simulate", str(ROOT / "problems" / "paper.yaml"), "--out", str(out)]) == 0
    b = json.loads((out / "summary.json").read_text())["baseline"]
    names = {"drive_torque_Nm", "rope_tension_N", "boom_force_N", "drum_speed_rad_s", "log_speed_m_s",
             "boom_deflection_m", "boom_speed_m_s", "rope_stretch_m"}
    assert set(b["peak"]) == names and set(b["steady"]) == names
    assert set(b["overload"]) == names - {"boom_speed_m_s"}
    assert set(b["settle_time_s"]) == names - {"boom_speed_m_s"}
    header = (out / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "t_s" and names <= set(header)


def test_console_script_runs(tmp_path):
    r = subprocess.run([sys.executable, "-m", "softstart.cli", "simulate", str(tmp_path / "missing.yaml")],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "missing.yaml" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize("edit, key", [
    (("m_kg: 1280", "m_kg: -1280"), "log.m_kg"),
    (("eta: 0.875", "eta: 1.5"), "drive.eta"),
    (("omega_n_rad_s: 238.64", "omega_n_rad_s: 300"), "drive.omega_n_rad_s"),
    (("M_p_Nm: 83.34", "M_p_Nm: 20"), "drive.M_p_Nm"),
    (("c_N_per_m: 4.082e+5", "c_N_pr_m: 4.082e+5"), "rope.c_N_pr_m"),
    (("r_m: 0.1", "r_m: .nan"), "drive.r_m"),
])
def test_bad_problem_one_line_nothing_written(paper_copy, tmp_path, capsys, edit, key):
    text = paper_copy.read_text()
    assert edit[0] in text
    paper_copy.write_text(text.replace(edit[0], edit[1]))
    out = tmp_path / "out"
    assert main(["simulate", str(paper_copy), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(paper_copy) in err and key in err
    assert not out.exists() and list(tmp_path.iterdir()) == [paper_copy]


def test_a_side_part_that_fails_is_a_row_and_a_warning_not_a_failure(tmp_path, monkeypatch, capsys):
    """In ``run`` only the baseline and the optimal start are essential: a law of the comparison (and the
    amplifier settings, which play the same law) that fails becomes a row or block with its error, a one-line
    warning each on stderr, and exit 0 with every other file written."""
    import softstart.comparison as compare_mod
    from softstart.simulation import IntegrationFailed
    real = compare_mod.play

    def failing(problem, law, T):
        if law.name == "amplifier":
            raise IntegrationFailed("CVODES gave up after t = 0.1 s (injected by the test)")
        return real(problem, law, T)
    monkeypatch.setattr(compare_mod, "play", failing)
    problem = tmp_path / "p.yaml"
    text = (ROOT / "problems" / "paper.yaml").read_text().replace("  N: 100 ", "  N: 40 ").replace(
        "  t_end_s: 12.0 ", "  t_end_s: 4.0 ")  # the wiring, cheaper
    assert "  N: 40 " in text and "  t_end_s: 4.0 " in text
    problem.write_text(text + "laws:\n  linear:\n  amplifier:\n")
    out = tmp_path / "out"
    assert main(["run", str(problem), "--out", str(out)]) == 0
    err = [line for line in capsys.readouterr().err.splitlines() if line]
    assert err and all(line.startswith("softstart: WARNING: ") for line in err)
    assert any("comparison row law amplifier" in line and "injected" in line for line in err)
    assert any("the amplifier settings" in line for line in err)
    assert not any("drive cannot" in line for line in err)  # a law's failure never blames the drive
    rows = (out / "comparison.csv").read_text().splitlines()
    amp = next(r for r in rows if r.startswith("amplifier,"))
    assert "injected" in amp and amp.split(",")[2] == ""
    assert next(r for r in rows if r.startswith("linear,")).endswith(",")  # no error in a good row
    s = json.loads((out / "summary.json").read_text())
    assert "injected" in s["exports"]["amplifier"]["error"] and "injected" in s["comparison"]["laws"]["amplifier"]["error"]
    for f in ("profile.csv", "profile_table_11.csv", "profile_table_32.csv", "profile_table.st", "comparison.md"):
        assert (out / f).exists(), f
    assert "## Parts that failed" in (out / "comparison.md").read_text()


def test_progress_shows_on_a_terminal_only(tmp_path):
    """``console.progress`` (pareto, compare, map; sweep has its own bar) draws on a terminal's stderr and writes
    nothing to a pipe."""
    import os
    import pty
    import subprocess
    import sys
    code = ("import sys, time\nfrom softstart.console import progress, quiet_numerics\nwith quiet_numerics():\n"
            "    for _ in progress(range(3), 'pareto', 'start'):\n        time.sleep(0.05)\n")
    piped = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert piped.returncode == 0 and piped.stderr == "" and piped.stdout == ""
    leader, follower = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-c", code], stdin=follower, stdout=follower, stderr=follower)
    os.close(follower)
    seen = b""
    while True:
        try:
            chunk = os.read(leader, 4096)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        seen += chunk
    assert proc.wait(timeout=60) == 0
    os.close(leader)
    assert b"pareto" in seen and b"/3 [" in seen  # the bar, cleared at the end (leave=False)


@pytest.mark.parametrize("command", [[], ["simulate"], ["run"], ["pareto"], ["compare"], ["modes"], ["robust"],
                                     ["map"], ["fit"], ["report"], ["sweep"]])
def test_help_prints_every_command(command, capsys):
    """``softstart [COMMAND] --help`` prints its usage and exits 0 (a '%' in a help text once made it a traceback)."""
    with pytest.raises(SystemExit) as e:
        main(command + ["--help"])
    assert e.value.code == 0
    text = capsys.readouterr().out
    assert text.startswith("usage: softstart")
    if not command:
        for name in ("simulate", "run", "pareto", "compare", "modes", "robust", "map", "fit", "report", "sweep"):
            assert name in text


def test_a_reader_that_leaves_is_not_an_error(tmp_path):
    """``softstart simulate ... | head -1``: stdout's pipe closes before the command prints; the results are
    written, the command exits 0 and says nothing of a failure to write them."""
    out = tmp_path / "r"
    p = subprocess.Popen([sys.executable, "-m", "softstart.cli", "simulate", str(ROOT / "problems" / "paper.yaml"),
                          "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    p.stdout.close()  # the reader leaves at once: every write to stdout meets a broken pipe
    err = p.stderr.read()
    assert p.wait() == 0, err
    assert "error" not in err and "Traceback" not in err, err
    assert (out / "summary.json").is_file() and (out / "report.html").is_file()


def _session_processes(sid: int) -> list:
    """The processes of session ``sid`` (from /proc), but zombies."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()
        if int(fields[3]) == sid and fields[0] != "Z":  # state, ppid, pgrp, session
            out.append(int(d.name))
    return out


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads sessions from /proc")
def test_no_process_outlives_its_command(tmp_path):
    """An optimal start with an empty compile cache (its misses queued, no builder started), then ``softstart
    compile`` (gcc in the foreground, on a queue of one small function): when each returns, nothing of its
    session runs."""
    import casadi as ca

    from softstart.ocp import compiled
    env = dict(os.environ, SOFTSTART_CACHE=str(tmp_path / "cache"))
    for args in (["simulate", "problems/paper.yaml", "--law", "optimal", "--out", str(tmp_path / "s")],
                 ["compile"]):
        if args == ["compile"]:  # the queue the start left, but one small job: gcc's seconds are not the point
            for job in compiled.queued(tmp_path / "cache"):
                job.unlink()
            x = ca.SX.sym("x")
            os.environ["SOFTSTART_CACHE"], old = str(tmp_path / "cache"), os.environ.get("SOFTSTART_CACHE")
            try:
                compiled.compiled_all([ca.Function("softstart_test_session", [x], [x * x])], now=False)
            finally:
                os.environ.pop("SOFTSTART_CACHE") if old is None else os.environ.update(SOFTSTART_CACHE=old)
            assert len(compiled.queued(tmp_path / "cache")) == 1
        proc = subprocess.Popen([sys.executable, "-m", "softstart.cli", *args], cwd=ROOT, env=env,
                                start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        out, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
        assert _session_processes(proc.pid) == [], (args, _session_processes(proc.pid))
        if args == ["compile"]:
            assert "compiled 1 block(s)" in out.decode() and not compiled.queued(tmp_path / "cache")
        else:
            assert compiled.queued(tmp_path / "cache")  # the start ran in the VM and queued its blocks
