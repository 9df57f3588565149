"""Bad input: a corpus of broken problem files, fuzzing of the loader, solver failures."""

import json
import math
import sys
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from softstart.cli import main
from softstart.ocp import transcription
from softstart.problem import ProblemError, load, parse, read

HERE = Path(__file__).resolve().parent
CORPUS = sorted((HERE / "bad_problems").glob("*.yaml"))
PAPER = HERE.parent / "problems" / "paper.yaml"


def expected_key(path: Path) -> str:
    for line in path.read_bytes().decode("utf-8", "replace").splitlines():
        if line.startswith("# expect-key:"):
            return line.split(":", 1)[1].strip()
    raise AssertionError(f"{path} has no expect-key header")


def assert_rejected(capsys, tmp_path, path, code, command="run"):
    out = tmp_path / "results" / "x"
    assert main([command, str(path)] + ([] if command == "compile" else ["--out", str(out)])) == code
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert not (tmp_path / "results").exists() or not any((tmp_path / "results").iterdir())
    return lines[0]


def test_corpus_is_large_and_distinct():
    assert len(CORPUS) >= 25
    texts = [p.read_bytes() for p in CORPUS]
    assert len(set(texts)) == len(texts)


@pytest.mark.parametrize("path", CORPUS, ids=[p.stem for p in CORPUS])
def test_corpus_file_rejected_with_one_line(path, tmp_path, capsys):
    # sweep_*.yaml are sweep files (softstart sweep), robust_*.yaml fail in softstart robust, fit_*.yaml in softstart
    # fit (a fault in a record names the record, in bad_problems/records/), compile_*.yaml in softstart compile;
    # the rest problem files (softstart run)
    command = next((c for c in ("sweep", "robust", "fit", "compile", "tune") if path.stem.startswith(c + "_")), "run")
    line = assert_rejected(capsys, tmp_path, path, 2, command=command)
    assert line.startswith(f"softstart: error: {path}: ") or (
        command == "fit" and line.startswith(f"softstart: error: {path.parent / 'records'}/"))
    assert expected_key(path) in line
    assert "expected" in line and "Traceback" not in line


@pytest.mark.parametrize("path", CORPUS[:5], ids=[p.stem for p in CORPUS[:5]])
def test_simulate_rejects_the_same(path, tmp_path, capsys):
    assert expected_key(path) in assert_rejected(capsys, tmp_path, path, 2, command="simulate")


def test_did_you_mean():
    with pytest.raises(ProblemError, match="did you mean 'c_N_per_m'"):
        load(HERE / "bad_problems" / "unknown_key.yaml")


def test_yaml_error_names_the_line():
    with pytest.raises(ProblemError, match=r"line \d+, column \d+"):
        load(HERE / "bad_problems" / "yaml_syntax.yaml")


# --- fuzzing -----------------------------------------------------------------
PAPER_DATA = read(PAPER)
LEAVES = [(sec, key) for sec, body in PAPER_DATA.items() if isinstance(body, dict) for key in body]
JUNK = st.one_of(st.none(), st.booleans(), st.integers(-10 ** 6, 10 ** 6),
                 st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
                 st.lists(st.integers(), max_size=3),
                 st.dictionaries(st.text(max_size=6), st.integers(), max_size=2))


def _check_outcome(data, file="fuzz.yaml"):
    try:
        prob = parse(data, file)
    except ProblemError as e:
        msg = str(e)
        assert msg.startswith(f"{file}: ") and "\n" not in msg and "expected" in msg
        return None
    for v in prob.params.as_dict().values():
        assert v is None or isinstance(v, str) or math.isfinite(v)  # rope.model is a word
    return prob


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.sampled_from(LEAVES), st.one_of(JUNK, st.just("<delete>"))), min_size=1, max_size=3),
       st.one_of(st.none(), st.text(min_size=1, max_size=8)))
def test_fuzz_structured_problem(edits, extra_key):
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in PAPER_DATA.items()}
    for (sec, key), value in edits:
        if value == "<delete>":
            data[sec].pop(key, None)
        else:
            data[sec][key] = value
    if extra_key is not None:
        data["drive"][extra_key] = 1.0
    _check_outcome(data)


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=200))
def test_fuzz_raw_text(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("fuzz") / "p.yaml"
    path.write_text(text, encoding="utf-8")
    try:
        load(path)
    except ProblemError as e:
        assert str(e).startswith(f"{path}: ") and "\n" not in str(e)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.sampled_from(LEAVES), JUNK)
def test_fuzz_cli_writes_nothing(tmp_path, capsys, leaf, value):
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in PAPER_DATA.items()}
    data[leaf[0]][leaf[1]] = value
    if _check_outcome(data) is not None:
        return  # still a valid problem: nothing to reject
    path = tmp_path / "fuzz.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    out = tmp_path / "res" / "fuzz"
    assert main(["simulate", str(path), "--out", str(out)]) == 2
    assert len(capsys.readouterr().err.splitlines()) == 1
    assert not out.exists() and not (tmp_path / "res").exists()


# --- solver failures --------------------------------------------------------------
def test_ipopt_failure_is_reported_with_status(paper_copy, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(transcription.IPOPT_OPTIONS, "ipopt.max_iter", 3)
    transcription.clear_cache()  # solvers are built with the options of their time
    try:
        line = assert_rejected(capsys, tmp_path, paper_copy, 4)
    finally:
        monkeypatch.undo()
        transcription.clear_cache()
    assert "Maximum_Iterations_Exceeded" in line and "try" in line


def test_caps_too_tight_are_infeasible(paper_copy, tmp_path, capsys):
    text = paper_copy.read_text().replace("  torque_min_Nm: 0.0", "  caps:\n    rope_tension_N: 1.001\n"
                                          "  torque_min_Nm: 0.0")
    paper_copy.write_text(text)
    line = assert_rejected(capsys, tmp_path, paper_copy, 3)
    assert "infeasible" in line


def test_output_target_that_is_a_file(tmp_path, capsys):
    target = tmp_path / "taken"
    target.write_text("not a folder")
    assert main(["simulate", str(PAPER), "--out", str(target)]) == 2
    assert "expected a folder" in capsys.readouterr().err
    assert target.read_text() == "not a folder"


def test_no_traceback_on_missing_file(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope.yaml")]) == 2
    assert "nope.yaml: (file): expected an existing problem file" in capsys.readouterr().err
    assert sys.exc_info() == (None, None, None)


def test_a_drum_driven_backwards_is_reported_not_a_failure(paper_copy, tmp_path, capsys):
    # a valid problem whose weak drive lets the rope pull the drum backwards: with eq. (14) continued below zero
    # the states diverged (0.3 exited 4); the motor now holds its stall torque M(0) there
    text = paper_copy.read_text()
    for a, b in (("f0: 0.70", "f0: 0.0224"), ("alpha_rad: 0.109", "alpha_rad: 0.0172"), ("eta: 0.875", "eta: 0.05")):
        assert a in text
        text = text.replace(a, b)
    paper_copy.write_text(text)
    out = tmp_path / "results" / "x"
    assert main(["simulate", str(paper_copy), "--out", str(out)]) == 0
    b = json.loads((out / "summary.json").read_text())["baseline"]
    assert b["min_drum_speed_rad_s"] < 0 and b["drum_backwards_s"] > 0
    assert abs(b["final"]["drum_speed_rad_s"] / b["steady"]["drum_speed_rad_s"] - 1) < 0.02  # it starts all the same


def test_compile_of_a_bad_file_queues_and_builds_nothing(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("SOFTSTART_CACHE", str(tmp_path / "cache"))
    line = assert_rejected(capsys, tmp_path, HERE / "bad_problems" / "compile_zero_mass.yaml", 2, command="compile")
    assert "log.m_kg" in line and not (tmp_path / "cache").exists()
