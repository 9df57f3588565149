"""Small SX functions compiled to C once and kept on disk, keyed by their generated code.

The blocks of a transcription (one shooting interval, its Jacobian and its
Lagrangian Hessian) are evaluated thousands of times per solve; compiled, they
run about three times faster than CasADi's virtual machine. The C code is
generated, hashed, compiled with ``gcc -O1 -ffp-contract=off`` (or ``-O0``; no fused
multiply-add, so results do not depend on the processor) into
``$SOFTSTART_CACHE`` (default ``~/.cache/softstart``) and loaded with
``casadi.external``. A second process with the same structure loads the
library in milliseconds. Without a C compiler, or with ``SOFTSTART_JIT=0``,
the functions run in the virtual machine: the same results to rounding.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

FLAGS = ("-ffp-contract=off", "-fPIC", "-shared")
#: gcc's optimisation level: -O1 by default; -O0 for large functions used in few solves (the fit's intervals
#: compile several times faster at -O0 and run somewhat slower); no fused multiply-add either way, so the
#: level changes no result


def cache_dir() -> Path:
    return Path(os.environ.get("SOFTSTART_CACHE") or Path.home() / ".cache" / "softstart")


def enabled() -> bool:
    return os.environ.get("SOFTSTART_JIT", "1") != "0" and shutil.which("gcc") is not None


def compiled(f: ca.Function, level: str = "-O1") -> ca.Function:
    """``f`` compiled at optimisation ``level`` and loaded from the disk cache (built on first use); ``f`` itself
    if disabled."""
    if not enabled():
        return f
    cg = ca.CodeGenerator(f"{f.name()}.c", {"with_header": False})
    cg.add(f)
    code = cg.dump().encode()
    flags = (level,) + FLAGS
    key = hashlib.sha256(code + " ".join(flags).encode() + ca.__version__.encode()).hexdigest()[:24]
    lib = cache_dir() / f"{f.name()}_{key}.so"
    try:
        if not lib.exists():
            _build(code, lib, f.name(), flags)
    except (OSError, subprocess.SubprocessError):
        return f  # no writable cache or no working compiler: the virtual machine, same results to rounding
    return ca.external(f.name(), str(lib))


def _build(code: bytes, lib: Path, name: str, flags: tuple) -> None:
    """Compile ``code`` into ``lib``, atomically: concurrent builders of one structure never see half a file."""
    lib.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        c_file, part = Path(tmp) / f"{name}.c", Path(tmp) / "lib.so"
        c_file.write_bytes(code)
        subprocess.run(["gcc", *flags, str(c_file), "-o", str(part)], capture_output=True, check=True)
        tmp_lib = lib.parent / f".{lib.name}.{os.getpid()}"
        shutil.copyfile(part, tmp_lib)
        os.replace(tmp_lib, lib)
