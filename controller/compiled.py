"""Compile CasADi Functions to C once and reuse the shared library across runs.

CasADi's own JIT compiles on every construction (about 3 s for the RTI
preparation at N = 80), which dominates short runs, sweeps and tests. Here the
generated C source is hashed; the library is built once per distinct source
into a cache folder and loaded with casadi.external afterwards. The build is
written to a temporary name and renamed, so parallel workers never load a
half-written library.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

from controller.errors import ConfigError

CFLAGS = ["-O2", "-fPIC", "-shared"]


def cache_dir() -> Path:
    root = os.environ.get("DRIFT_TESTBED_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "drift-testbed")
    path = Path(root)
    path.mkdir(parents=True, exist_ok=True)
    return path


def compiled(function: ca.Function) -> ca.Function:
    """An equivalent Function backed by a cached shared library."""
    compiler = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if compiler is None:
        raise ConfigError("no C compiler found (set CC, or use nmpc.jit = false)")
    name = function.name()
    with tempfile.TemporaryDirectory(prefix="drift-testbed-codegen-") as tmp:
        src = Path(tmp) / f"{name}.c"
        cg = ca.CodeGenerator(src.name, {"with_header": False})
        cg.add(function)
        cg.generate(tmp + os.sep)
        code = src.read_bytes()
        key = hashlib.sha256(code + " ".join(CFLAGS).encode()).hexdigest()[:16]
        lib = cache_dir() / f"{name}_{key}.so"
        if not lib.exists():
            partial = lib.with_suffix(f".{os.getpid()}.tmp")
            proc = subprocess.run([compiler, *CFLAGS, str(src), "-o", str(partial), "-lm"],
                                  capture_output=True, text=True)
            if proc.returncode != 0:
                partial.unlink(missing_ok=True)
                raise ConfigError(f"compiling {name} failed: {proc.stderr.strip()[:300]}")
            os.replace(partial, lib)
    return ca.external(name, str(lib))
