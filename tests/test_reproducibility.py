"""The reproducibility contract (``softstart.reproducibility``): the same bytes on one machine, the committed
figures within stated tolerances on any machine, and a real change told from noise."""

import json
import os
import re
import shutil
import subprocess
import sys

import pytest
from conftest import ROOT
from reproduce import assert_reproduces

from softstart.cli import main
from softstart.reproducibility import compare_bytes, compare_folders, kind_of

PAPER = ROOT / "results" / "paper"
_NUM = re.compile(r"(?<![\w.])(\d+\.\d{6,})")


def _nudge(text: str, rel: float) -> str:
    """Every number of 7 or more digits moved by ``rel`` (relative): another machine's last digits."""
    return _NUM.sub(lambda m: repr(float(m.group(1)) * (1 + rel)), text)


def test_last_digits_that_differ_keep_the_contract(tmp_path):
    """The committed run of the paper with every long number moved by 1e-9 (the size of the difference that
    numpy's AVX-512 kernels make) is within the contract; the figures by their size, not their bytes."""
    other = tmp_path / "paper"
    shutil.copytree(PAPER, other)
    moved = 0
    for f in other.rglob("*"):
        if f.name in ("summary.json", "comparison.csv", "profile.csv", "profile_table_32.csv"):
            new = _nudge(f.read_text(), 1e-9)
            moved += new != f.read_text()
            f.write_text(new)
    assert moved == 4
    assert_reproduces(other, PAPER)
    assert any(not f.identical for f in compare_folders(PAPER, other))


def test_an_overload_moved_by_1e_4_breaks_the_contract_and_is_named(tmp_path):
    rows = (PAPER / "comparison.csv").read_text().splitlines()
    header = rows[0].split(",")
    col = header.index("rope_overload")
    k = next(i for i, r in enumerate(rows) if r.startswith("optimal,"))
    cells = rows[k].split(",")
    cells[col] = repr(float(cells[col]) * (1 + 1e-4))
    rows[k] = ",".join(cells)
    f = compare_bytes("comparison.csv", (PAPER / "comparison.csv").read_bytes(), ("\n".join(rows) + "\n").encode())
    assert not f.ok and len(f.errors) == 1
    assert f"row {k + 1}, column rope_overload" in f.errors[0] and "comparison.csv" in f.line()
    # and in JSON, by its key path
    s = json.loads((PAPER / "summary.json").read_text())
    s["optimal"]["overload"]["rope_tension_N"] *= 1 + 1e-4
    f = compare_bytes("summary.json", (PAPER / "summary.json").read_bytes(), json.dumps(s).encode())
    assert not f.ok and "optimal.overload.rope_tension_N" in f.errors[0]


def test_words_and_structure_must_match_exactly():
    a = b"law,rope_overload\noptimal,1.0989\n"
    assert not compare_bytes("x.csv", a, b"law,rope_overload\nramp,1.0989\n").ok
    assert not compare_bytes("x.csv", a, b"law,boom_overload\noptimal,1.0989\n").ok
    assert not compare_bytes("x.md", b"| rope | 1.0989 |", b"| boom | 1.0989 |").ok
    assert compare_bytes("x.md", b"| rope | 1.0989 |", b"| rope | 1.0990 |").ok  # one unit of the last digit
    assert not compare_bytes("x.md", b"| rope | 1.0989 |", b"| rope | 1.0991 |").ok


def test_kinds_of_numbers():
    assert kind_of("optimal.overload.rope_tension_N") == kind_of("rope_overload") == "overload"
    assert kind_of("baseline.peak.rope_tension_N") == kind_of("min_rope_tension_N") == "peak"
    assert kind_of("optimal.peak_time_s.boom_force_N") == kind_of("breakaway_s") == "time"
    assert kind_of("rope_gap_percent") == "percent" and kind_of("iterations") == "iterations"
    assert kind_of("drum_speed_rad_s") == "other"


@pytest.mark.slow  # the suite's budget; the regeneration tests give the same bytes on the machine that made them
def test_a_command_run_twice_writes_the_same_bytes(tmp_path, monkeypatch):
    """On one machine, the same input gives the same bytes: the optimal start as a law (an Ipopt solve, its
    verification, figures and report) run twice."""
    monkeypatch.chdir(ROOT)
    for k in (1, 2):
        assert main(["simulate", "problems/paper.yaml", "--law", "optimal", "--out", str(tmp_path / str(k))]) == 0
    names = sorted(p.name for p in (tmp_path / "1").iterdir())
    assert names == sorted(p.name for p in (tmp_path / "2").iterdir()) and any(n.endswith(".png") for n in names)
    for n in names:
        assert (tmp_path / "1" / n).read_bytes() == (tmp_path / "2" / n).read_bytes(), n


@pytest.mark.slow
def test_another_cpu_regenerates_within_the_contract(tmp_path):
    """The committed run of the paper regenerated with numpy's AVX-512 kernels off and OpenBLAS on its Haswell
    kernels (what a machine without AVX-512 runs): where that moves the last digits, within the contract."""
    env = dict(os.environ, NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL AVX512_SPR", OPENBLAS_CORETYPE="Haswell")
    out = tmp_path / "paper"
    r = subprocess.run([sys.executable, "-m", "softstart.cli", "run", "problems/paper.yaml", "--out", str(out)],
                       cwd=ROOT, env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert_reproduces(out, PAPER, skip=("pareto",))


def test_ipopts_linear_algebra_runs_one_thread_whatever_the_environment_asks():
    """softstart pins the OpenBLAS that CasADi bundles to one thread before any solver loads it, whatever the
    user's environment sets: with the machine's core count, a slack start's path, and its profile, moved."""
    code = "import os, softstart; print(os.environ['OPENBLAS_NUM_THREADS'], os.environ['OMP_NUM_THREADS'])"
    for asked in ({}, {"OPENBLAS_NUM_THREADS": "4"}, {"OMP_NUM_THREADS": "4"}):
        env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}
        r = subprocess.run([sys.executable, "-c", code], env=dict(env, **asked), capture_output=True, text=True)
        assert r.returncode == 0 and r.stdout.split() == ["1", "1"], (asked, r.stdout, r.stderr)


@pytest.mark.slow
def test_a_slack_start_is_the_same_on_one_core_and_on_two(tmp_path):
    """Drawn slack crane 21 (its start took 152 Ipopt iterations with OpenBLAS on the 2 cores, 169 on 1, and
    its drive overload moved from 1.1774 to 1.1642) gives the same bytes with OMP_NUM_THREADS at 1 and at 2."""
    from cranes import problem_file
    path = problem_file(21, tmp_path, slack="start", laws=["abrupt"])
    outs = []
    for n in ("1", "2"):
        env = dict(os.environ, OMP_NUM_THREADS=n, SOFTSTART_WORKERS="1")
        env.pop("OPENBLAS_NUM_THREADS", None)
        out = tmp_path / f"threads_{n}"
        r = subprocess.run([sys.executable, "-m", "softstart.cli", "run", str(path), "--out", str(out)],
                           env=env, capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        outs.append((out / "profile.csv").read_bytes())
    assert outs[0] == outs[1]


@pytest.mark.parametrize("column, old, new, ok", [
    ("rope_overload", 1.2, 1.2 * (1 + 9e-7), True), ("rope_overload", 1.2, 1.2 * (1 + 2e-6), False),
    ("peak_time_s", 0.608, 0.6097, True), ("peak_time_s", 0.608, 0.614, False),     # absolute 5 ms
    ("rope_gap_percent", 1.1157, 1.1165, True), ("rope_gap_percent", 1.1157, 1.118, False),
    ("iterations", 26, 40, True),                                                  # not compared
])
def test_each_kind_has_its_tolerance(column, old, new, ok):
    text = f"{column},drum_speed_rad_s\n{old!r},1.0\n"
    assert compare_bytes("x.csv", text.encode(), f"{column},drum_speed_rad_s\n{new!r},1.0\n".encode()).ok is ok


def test_a_value_near_zero_is_held_to_its_columns_scale():
    """A column's near-zero entry may move by 1e-5 of the column's largest magnitude, whatever its own size."""
    old = b"boom_speed_m_s\n0.3\n1e-12\n"
    assert compare_bytes("x.csv", old, b"boom_speed_m_s\n0.3\n2e-6\n").ok  # 2e-6 < 1e-5 * 0.3
    assert not compare_bytes("x.csv", old, b"boom_speed_m_s\n0.3\n4e-6\n").ok
    assert compare_bytes("m.json", b'{"shape": {"drum_m": 1.0, "boom_m": -2e-15}}',
                         b'{"shape": {"drum_m": 1.0, "boom_m": 5e-16}}').ok


def test_figures_and_pages_compare_by_structure():
    png = (PAPER / "fig10_drive_torque_Nm.png").read_bytes()
    other = (PAPER / "fig11_rope_tension_N.png").read_bytes()
    assert compare_bytes("a.png", png, other).ok  # same size: their numbers are checked in the CSV files
    assert not compare_bytes("a.png", png, (PAPER / "fig08_phase_boom_deflection_m.png").read_bytes()).ok
    page = (PAPER / "report.html").read_text()
    assert compare_bytes("report.html", page.encode(), page.replace("1.0989", "1.0990").encode()).ok
    assert not compare_bytes("report.html", page.encode(), page.replace("rope overload", "rope load").encode()).ok


def test_the_comparison_command_refuses_what_is_not_a_folder(tmp_path, capsys):
    from softstart.reproducibility import main as compare_main
    assert compare_main([str(PAPER), str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "missing: expected a results folder" in err[0]
    assert compare_main([str(PAPER), str(PAPER)]) == 0


def test_the_readme_states_the_contracts_own_tolerances():
    """The README's and the documentation's figures of the contract are the module's constants."""
    from softstart import reproducibility as R

    def g(v):  # as the pages write it: 1e-6, 5e-3
        mantissa, exponent = f"{v:.0e}".split("e")
        return f"{mantissa}e{int(exponent)}"
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    page = (ROOT / "docs" / "reproducibility.md").read_text(encoding="utf-8")
    for v in (R.REL_OVERLOAD, R.REL_OVERLOAD_OF["map"], R.REL_OVERLOAD_OF["pareto"], R.REL_PEAK, R.ABS_PERCENT):
        assert g(v) in text and g(v) in page, v
    assert f"{R.ABS_TIME_S * 1e3:g} ms" in text and g(R.ABS_PERCENT_OF["pareto"]) in page
