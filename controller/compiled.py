"""Compile CasADi Functions to C once and call them on preallocated numpy buffers.

The generated C source is hashed; the shared library is built once per distinct
source (and compiler flags, and casadi installation) into a cache folder and
loaded afterwards. The build is written to a temporary name and renamed, so
parallel workers never load a half-written library.

Functions that contain an HPIPM `conic` are compiled against the headers and
libraries inside the casadi wheel, and the generated source is patched (CasADi
3.8.2):
- it fills HPIPM's d_ocp_qp_ipm_arg on the stack but never sets dual_gap_max,
  lam0_min, t0_min, t0_init, update_fact_exit (stack garbage; with dual_gap_max
  ~0 every solve runs to iter_max): the mode's defaults are set first;
- its status and iteration count are not outputs: they are copied into two
  exported variables after each solve (the generated code is not reentrant
  anyway: one controller per library instance).
A failed solve makes the generated function return non-zero.

Calls go through ctypes with the argument pointers prepared once, so a call
costs about a microsecond of Python instead of CasADi's per-call conversions.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import re
import shutil
import subprocess
import tempfile
import threading
import warnings
from pathlib import Path

import casadi as ca
import numpy as np

from controller.errors import ConfigError

CFLAGS = ["-O2", "-fPIC", "-shared"]
CASADI_DIR = Path(ca.__file__).parent
HPIPM_MODES = {"speed_abs": 0, "speed": 1, "balance": 2, "robust": 3}  # enum hpipm_mode
QP_STATS = ("drift_qp_status", "drift_qp_iterations")
_warned = False
# The generated code keeps static data: one call at a time per loaded library (ctypes
# releases the GIL, and threaded sweep workers could share a library).
_locks: dict[str, threading.Lock] = {}


class CompilerUnavailable(ConfigError):
    """No C compiler (or the build failed): callers fall back to interpreted CasADi."""


def cache_dir() -> Path:
    root = os.environ.get("DRIFT_TESTBED_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "drift-testbed")
    path = Path(root)
    path.mkdir(parents=True, exist_ok=True)
    return path


def find_compiler() -> str | None:
    return shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")


def warn_interpreted(reason: str) -> None:
    """The one warning of a process that runs interpreted instead of compiled code."""
    global _warned
    if not _warned:
        _warned = True
        warnings.warn(f"{reason}: the NMPC runs interpreted CasADi (several times slower); "
                      "install a C compiler (cc/gcc, or set CC) for the compiled RTI",
                      RuntimeWarning, stacklevel=3)


def _patch_hpipm(code: str, mode: int) -> str:
    """The two fixes of the module docstring, applied to every generated HPIPM call."""
    first_option = re.compile(r"^(\s*)(p\.hpipm_options\.mu0 = )", re.M)
    code, n_opt = first_option.subn(
        rf"\1d_ocp_qp_ipm_arg_set_default({mode}, &p.hpipm_options);\n\1\2", code)
    get_iter = "d_ocp_qp_ipm_get_iter(&workspace, &d->iter_count);"
    n_iter = code.count(get_iter)
    code = code.replace(get_iter, get_iter + " drift_qp_status = d->return_status;"
                        " drift_qp_iterations = d->iter_count;")
    include = "#include <hpipm_d_ocp_qp_ipm.h>"
    code = code.replace(include, include + "\nint drift_qp_status = -1;"
                        "\nint drift_qp_iterations = -1;", 1)
    if n_opt < 1 or n_iter != 1 or "drift_qp_status = -1" not in code:
        raise CompilerUnavailable("the generated HPIPM code has changed (casadi "
                                  f"{ca.__version__}): cannot apply the option fix")
    return code


def build_library(functions: list[ca.Function], name: str, hpipm_mode: str = "robust",
                  extra_source: str = "", extra_flags: list[str] | None = None) -> Path:
    """A shared library exporting `functions` (cached; see module docstring), plus
    `extra_source`: C appended to the generated code (which it may call)."""
    compiler = find_compiler()
    if compiler is None:
        raise CompilerUnavailable("no C compiler found (set CC)")
    with tempfile.TemporaryDirectory(prefix="drift-testbed-codegen-") as tmp:
        src = Path(tmp) / f"{name}.c"
        cg = ca.CodeGenerator(src.name, {"with_header": False})
        for f in functions:
            cg.add(f)
        cg.generate(tmp + os.sep)
        code = src.read_text() + extra_source
        flags, libs = [*CFLAGS, *(extra_flags or [])], ["-lm"]
        wheel = []  # solver libraries of the casadi wheel the generated code calls
        if "d_ocp_qp_ipm" in code:
            code = _patch_hpipm(code, HPIPM_MODES[hpipm_mode])
            wheel += ["-lhpipm", "-lblasfeo"]
        if "#include <daqp/api.h>" in code:
            wheel += ["-ldaqp"]
        if wheel:
            inc, lib = CASADI_DIR / "include", CASADI_DIR
            flags += [f"-I{inc}", f"-L{lib}", f"-Wl,-rpath,{lib}"]
            libs = [*wheel, *libs]  # after the source: --as-needed drops them before it
        src.write_text(code)
        key = hashlib.sha256(" ".join([code, *flags, *libs, compiler]).encode()).hexdigest()[:16]
        path = cache_dir() / f"{name}_{key}.so"
        if not path.exists():
            partial = path.with_suffix(f".{os.getpid()}.tmp")
            proc = subprocess.run([compiler, *flags, str(src), "-o", str(partial), *libs],
                                  capture_output=True, text=True)
            if proc.returncode != 0:
                partial.unlink(missing_ok=True)
                raise CompilerUnavailable(f"compiling {name} failed: {proc.stderr.strip()[:300]}")
            os.replace(partial, path)
    return path


class CompiledFunction:
    """One generated function called on fixed numpy buffers (its inputs' and outputs'
    nonzeros; dense matrices column-major). Not reentrant."""

    def __init__(self, lib: ctypes.CDLL, function: ca.Function, lock: threading.Lock,
                 qp_stats: list | None, int_size: int,
                 buffers: list[np.ndarray] | None = None):
        """buffers: the caller's arrays for the inputs then the outputs (C-contiguous
        float64, each of the argument's nnz), bound instead of new ones."""
        name = function.name()
        self._lock = lock
        self._qp_stats = qp_stats
        self.qp_status = self.qp_iterations = -1  # of the last HPIPM solve in this library
        int_type = {4: np.int32, 8: np.int64}[int_size]
        n_in = function.n_in()
        sizes = [function.nnz_in(i) for i in range(n_in)] + [
            function.nnz_out(i) for i in range(function.n_out())]
        if buffers is None:
            buffers = [np.zeros(n) for n in sizes]
        elif len(buffers) != len(sizes) or any(
                b.dtype != np.float64 or not b.flags.c_contiguous or b.size != n
                for b, n in zip(buffers, sizes, strict=False)):
            raise ValueError(f"{name}: buffers must be {len(sizes)} C-contiguous float64 "
                             f"arrays of sizes {sizes}")
        self.inputs = {function.name_in(i): buffers[i] for i in range(n_in)}
        self.outputs = {function.name_out(i): buffers[n_in + i]
                        for i in range(function.n_out())}
        sizes = [ctypes.c_longlong() if int_size == 8 else ctypes.c_int() for _ in range(4)]
        work = getattr(lib, f"{name}_work")
        if work(*(ctypes.byref(s) for s in sizes)) != 0:
            raise ConfigError(f"{name}: work size query failed")
        n_arg, n_res, n_iw, n_w = (s.value for s in sizes)
        ins = [b.ctypes.data for b in self.inputs.values()]
        outs = [b.ctypes.data for b in self.outputs.values()]
        self._arg = (ctypes.c_void_p * n_arg)(*(ins + [None] * (n_arg - len(ins))))
        self._res = (ctypes.c_void_p * n_res)(*(outs + [None] * (n_res - len(outs))))
        self._iw = np.zeros(max(n_iw, 1), dtype=int_type)
        self._w = np.zeros(max(n_w, 1))
        checkout = getattr(lib, f"{name}_checkout", None)
        mem = checkout() if checkout is not None else 0
        self._fn = getattr(lib, name)
        self._fn.restype = ctypes.c_int
        self._fn.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_int]
        self._call_args = (ctypes.addressof(self._arg), ctypes.addressof(self._res),
                           self._iw.ctypes.data, self._w.ctypes.data, mem)
        self._lib = lib  # keeps the library loaded as long as the buffers point into it

    def __call__(self) -> int:
        """Evaluate on the current input buffers; 0 on success."""
        with self._lock:
            rc = self._fn(*self._call_args)
            if self._qp_stats:
                self.qp_status, self.qp_iterations = (v.value for v in self._qp_stats)
        return rc


class CompiledLibrary:
    """The functions of one build_library call, loaded with ctypes."""

    def __init__(self, functions: list[ca.Function], name: str, hpipm_mode: str = "robust",
                 extra_source: str = "", extra_flags: list[str] | None = None):
        self.path = build_library(functions, name, hpipm_mode, extra_source, extra_flags)
        try:
            self._lib = ctypes.CDLL(str(self.path))
        except OSError as exc:  # e.g. the casadi wheel moved after the library was built
            raise CompilerUnavailable(f"loading {self.path} failed: {exc}") from None
        lock = _locks.setdefault(str(self.path), threading.Lock())
        try:
            stats = [ctypes.c_int.in_dll(self._lib, s) for s in QP_STATS]
        except ValueError:  # no HPIPM in this library
            stats = None
        int_size = getattr(self._lib, f"{name}_casadi_int_size")()  # named after the file
        self._make = lambda f, buffers=None: CompiledFunction(self._lib, f, lock, stats,
                                                              int_size, buffers)
        self._by_name = {f.name(): f for f in functions}
        self.functions = {f.name(): self._make(f) for f in functions}

    def bind(self, name: str, buffers: list[np.ndarray]) -> CompiledFunction:
        """Another instance of function `name` on the caller's arrays (inputs then outputs,
        see CompiledFunction): its own work arrays, so several users of one library (the
        plants of a sweep process) keep their own state."""
        return self._make(self._by_name[name], buffers)


class BufferedFunction:
    """A CasADi Function evaluated by CasADi's virtual machine on preallocated buffers
    (Function.buffer): `inputs` and `outputs` are numpy arrays of each argument's nonzeros
    (dense: column-major), filled and read by the caller; a call costs ~1 us plus the
    function's own arithmetic instead of the ~20-70 us of calling the Function on Python
    numbers (its argument conversions). Same arithmetic, same result. `inputs` /
    `outputs` may be the caller's own float64 arrays (views into a larger one too): the
    function then reads and writes them in place. `evaluate` is the bare call, for loops
    where the method call's own cost shows; it is valid while this object lives (the
    CasADi buffer it calls is held here)."""

    def __init__(self, function: ca.Function, inputs: list[np.ndarray] | None = None,
                 outputs: list[np.ndarray] | None = None):
        self.function = function
        self.inputs = inputs if inputs is not None else [
            np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        self.outputs = outputs if outputs is not None else [
            np.zeros(function.nnz_out(i)) for i in range(function.n_out())]
        self._buf, self._eval = function.buffer()
        self.evaluate = self._eval
        for i, b in enumerate(self.inputs):
            self._buf.set_arg(i, memoryview(b))
        for i, b in enumerate(self.outputs):
            self._buf.set_res(i, memoryview(b))

    def __call__(self) -> None:
        self._eval()


class ScalarFunction(BufferedFunction):
    """A CasADi Function of scalars to one scalar on buffers (BufferedFunction): ~1 us a
    call instead of the ~50 us of calling the Function on Python floats."""

    def __init__(self, function: ca.Function):
        if function.n_out() != 1 or function.nnz_out(0) != 1 or any(
                function.nnz_in(i) != 1 for i in range(function.n_in())):
            raise ValueError(f"{function.name()}: scalar inputs and one scalar output expected")
        super().__init__(function)
        self._in = np.zeros(function.n_in())
        for i in range(function.n_in()):  # one array for all the scalars: one assignment
            self._buf.set_arg(i, memoryview(self._in[i:i + 1]))
        self._out = self.outputs[0]

    def __call__(self, *values: float) -> float:
        self._in[:] = values
        self._eval()
        return float(self._out[0])


def buffered_call(function: ca.Function, compiled: bool, interpreted: ca.Function | None = None):
    """(call, inputs, outputs) of `function` on buffers (lists of numpy arrays, as
    BufferedFunction's): its generated C in a library named for it (cached) when
    `compiled` and a compiler is there, else CasADi's virtual machine on `interpreted`
    (default: `function`; the same arguments). The generated C performs the machine's
    operations in its order: the same bits (the callers' tests check theirs:
    tests/test_fast_paths_loop.py, tests/test_fast_paths_archive.py)."""
    if compiled:
        try:
            f = CompiledLibrary([function], function.name()).functions[function.name()]
            return f, list(f.inputs.values()), list(f.outputs.values())
        except CompilerUnavailable:
            pass  # the virtual machine: the same numbers, slower
    f = BufferedFunction(function if interpreted is None else interpreted)
    return f, f.inputs, f.outputs
