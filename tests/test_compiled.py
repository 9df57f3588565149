"""Compiled blocks (``ocp/compiled.py``): the virtual machine's numbers bit for bit, built now or in the
queued for ``softstart compile``, and the virtual machine wherever compiling cannot be done."""

import os
import shutil
import time
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest
from cranes import problem_file

from softstart.ocp import cache as B
from softstart.ocp import compiled as C
from softstart.ocp.transcription import clear_cache
from softstart.problem import load
from softstart.starts import optimise, solve_verified

needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler: the virtual machine only")


def _tiny(name):
    x = ca.SX.sym("x", 2)
    return ca.Function(name, [x], [ca.vertcat(x[0] ** 2, ca.sin(x[1]))])


def _vm_and_compiled(problem, table: bool, monkeypatch) -> list:
    """[(VM solutions), (compiled solutions)]: the optimal start (and its 8-point table), each from a fresh
    transcription, with SOFTSTART_JIT=0 and with the blocks compiled now (or loaded from the cache)."""
    runs = []
    for jit in ("0", "1"):
        monkeypatch.setenv("SOFTSTART_JIT", jit)
        clear_cache()
        opt = optimise(problem, compiled=True)
        runs.append([opt.solution])
        if table:
            st = replace(problem.start, objective="minmax", T=opt.T)
            runs[-1].append(solve_verified(problem.params, st, knots=8, warm=opt.solution, compiled=True)[0])
    clear_cache()
    return runs


def _same_bits(runs) -> None:
    for vm, c in zip(*runs):
        assert vm.iterations == c.iterations
        assert np.array_equal(vm.X, c.X) and np.array_equal(vm.rate, c.rate) and vm.T == c.T


@needs_gcc
@pytest.mark.parametrize("crane", [None, 2])
def test_compiled_blocks_compute_the_virtual_machines_bits(crane, paper, tmp_path, monkeypatch):
    """Which of the two runs changes no number: a result is the same bytes whether or not the cache held the
    compiled blocks (the optimal start on the paper's problem and a drawn crane, whose blocks are the same code).
    With a filled cache, the tests that regenerate committed results check the same for every start and table."""
    _same_bits(_vm_and_compiled(paper if crane is None else load(problem_file(crane, tmp_path)), False, monkeypatch))


@pytest.mark.slow
@needs_gcc
def test_a_compiled_table_computes_the_virtual_machines_bits(paper, monkeypatch):
    """The same for the paper's 8-point table, whose window after T takes 4 s more to compile."""
    _same_bits(_vm_and_compiled(paper, True, monkeypatch))


@needs_gcc
def test_a_miss_runs_in_the_virtual_machine_and_is_queued_for_softstart_compile(tmp_path, monkeypatch):
    """No process is started: the miss waits in the queue until ``softstart compile`` builds it."""
    cache = tmp_path / "cache"
    monkeypatch.setenv("SOFTSTART_CACHE", str(cache))
    f, g = _tiny("softstart_test_bg_a"), _tiny("softstart_test_bg_b")
    first = C.compiled_all([f, g], now=False)
    assert first[0] is f and first[1] is g
    assert len(C.queued(cache)) == 2 and not list(cache.glob("*.so"))
    s = C.build_queue()
    assert s["built"] == 2 and s["failed"] == 0 and not C.queued(cache)
    assert sorted(p.name.split("_")[3] for p in cache.glob("*.so")) == ["a", "b"]
    again = C.compiled_all([f, g], now=False)  # the next process: from the cache
    assert again[0] is not f and again[1] is not g
    x = [1.5, 0.3]
    assert np.array_equal(np.array(again[0](x)), np.array(f(x)))


def test_blocks_outside_the_cache_are_neither_hashed_nor_queued(tmp_path, monkeypatch):
    """``structured_nlp(compile_blocks=None)`` (the robust multi-phase NLP's blocks, its own alone) runs them in
    the virtual machine without touching the cache: nothing queued, and the NLP computes what it computes
    through the cache."""
    from softstart.ocp.blocks import Block, structured_nlp
    cache = tmp_path / "cache"
    monkeypatch.setenv("SOFTSTART_CACHE", str(cache))
    v, p = ca.SX.sym("v", 2), ca.SX.sym("p", 1)
    phi = ca.Function("softstart_test_own", [v, p], [ca.vertcat(v[0] * v[1], ca.sin(v[0]) + p)])
    blocks = [Block(phi, np.array([[0, 1], [1, 2]]))]
    f = ca.Function("f", [ca.SX.sym("w", 3), ca.SX.sym("p", 1)], [0])
    w = [0.3, -1.2, 2.0]
    outs = []
    for mode in (None, False):
        _, d = structured_nlp(3, ca.MX.sym("p", 1), blocks, f, compile_blocks=mode)
        outs.append([np.array(x) for x in d["jac_g"](w, 0.5)] + [np.array(d["hess_lag"](w, 0.5, 1.0, [1, 2, 3, 4]))])
        if mode is None:
            assert not cache.exists()
    if C.enabled():  # with a compiler, the cached way queued phi, its Jacobian and its Hessian
        assert len(C.queued(cache)) == 3
    assert all(np.array_equal(a, b) for a, b in zip(*outs))


@needs_gcc
def test_a_failed_build_is_not_queued_again(tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    monkeypatch.setenv("SOFTSTART_CACHE", str(cache))
    monkeypatch.setattr(C, "FLAGS", C.FLAGS + ("-fsoftstart-no-such-flag",))  # gcc refuses it
    f = _tiny("softstart_test_fails")
    assert C.compiled_all([f], now=False)[0] is f
    assert C.build_queue()["failed"] == 1
    assert len(list(cache.glob("softstart_test_fails_*.failed"))) == 1 and not list(cache.glob("*.so"))
    assert C.compiled_all([f], now=False)[0] is f
    assert not C.queued(cache)  # not queued again


def test_a_large_function_compiles_at_O0():
    assert C.level_for("x" * (C.LARGE_CODE_BYTES + 1), "-O1") == "-O0"
    assert C.level_for("x" * 10, "-O1") == "-O1"


@needs_gcc
def test_compiled_now_builds_a_library_in_the_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SOFTSTART_CACHE", str(tmp_path / "cache"))
    f = _tiny("softstart_test_sq")
    g = C.compiled_all([f])[0]
    assert g is not f and len(list((tmp_path / "cache").glob("softstart_test_sq_*.so"))) == 1
    assert np.array_equal(np.array(g([1.5, 0.3])), np.array(f([1.5, 0.3])))


def test_the_virtual_machine_without_a_cache_or_with_jit_off(tmp_path, monkeypatch):
    f = _tiny("softstart_test_off")
    monkeypatch.setenv("SOFTSTART_CACHE", "/proc/softstart-no-such-cache")
    assert C.compiled_all([f], now=False)[0] is f and C.compiled_all([f])[0] is f  # no writable cache
    monkeypatch.setenv("SOFTSTART_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("SOFTSTART_JIT", "0")
    assert C.compiled_all([f], now=False)[0] is f and C.compiled_all([f])[0] is f
    assert not (tmp_path / "cache").exists()


def test_the_cache_keeps_within_its_size_least_recently_used_first(tmp_path, monkeypatch):
    """``prune`` removes the libraries loaded longest ago and the oldest queued jobs until the rest fit;
    ``SOFTSTART_CACHE_MB`` sets the size, and a value that is not a positive number gives the default."""
    cache = tmp_path / "cache"
    cache.mkdir()
    for age, name in enumerate(["newest", "middle", "oldest"]):
        lib = cache / f"{name}.so"
        lib.write_bytes(b"x" * 1000)
        t = time.time() - 100 * age
        os.utime(lib, (t, t))
    (cache / "keep.failed").write_text("gcc exited with 1\n")
    (cache / "queue").mkdir()
    job = cache / "queue" / "queued.json"
    job.write_bytes(b"{}" * 250)  # 500 bytes, queued between the oldest and the middle library
    t = time.time() - 150
    os.utime(job, (t, t))
    assert B.prune(cache, 3500) == []
    assert B.prune(cache, 3000) == ["oldest.so"]
    assert B.prune(cache, 2400) == ["queue/queued.json"]
    assert B.prune(cache, 0) == ["middle.so", "newest.so"]
    assert sorted(p.name for p in cache.iterdir()) == ["keep.failed", "queue"]
    monkeypatch.setenv("SOFTSTART_CACHE_MB", "0.5")
    assert B.cap_bytes() == 500_000
    monkeypatch.setenv("SOFTSTART_CACHE_MB", "inf")
    assert B.cap_bytes() == 2 ** 62
    for bad in ("-1", "0", "nan", "lots", ""):
        monkeypatch.setenv("SOFTSTART_CACHE_MB", bad)
        assert B.cap_bytes() == int(B.CAP_MB * 1e6)


@needs_gcc
def test_a_library_loaded_is_touched_and_a_build_prunes_the_cache(tmp_path, monkeypatch):
    """Loading a library makes it the newest; a build beyond ``SOFTSTART_CACHE_MB`` removes the library loaded
    longest ago and keeps what the call loaded."""
    cache = tmp_path / "cache"
    monkeypatch.setenv("SOFTSTART_CACHE", str(cache))
    f, g = _tiny("softstart_test_lru_f"), _tiny("softstart_test_lru_g")
    C.compiled_all([f, g])
    lf, lg = (next(cache.glob(f"softstart_test_lru_{n}_*.so")) for n in "fg")
    old = time.time() - 1000
    for lib in (lf, lg):
        os.utime(lib, (old, old))
    C.compiled_all([f])  # from the cache: f is now the newer
    assert lf.stat().st_mtime > lg.stat().st_mtime
    size = lf.stat().st_size
    monkeypatch.setenv("SOFTSTART_CACHE_MB", str(2.5 * size / 1e6))  # room for two of the three
    h = _tiny("softstart_test_lru_h")
    assert C.compiled_all([h])[0] is not h
    assert sorted(p.name.split("_")[3] for p in cache.glob("*.so")) == ["f", "h"]


def test_the_queue_is_built_newest_first(tmp_path):
    queue = tmp_path / "queue"
    queue.mkdir()
    for age, name in enumerate(["c", "a", "b"]):
        job = queue / f"{name}.json"
        job.write_text("{}")
        t = time.time() - 100 * age
        os.utime(job, (t, t))
    assert [p.name for p in B.newest_first(queue)] == ["c.json", "a.json", "b.json"]
