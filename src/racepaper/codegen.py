"""CasADi functions compiled to C once and cached on disk.

The model's hot functions (the simulator's 100-sub-step period and its linearizations, see
:class:`racepaper.dynamics.VehicleModel`) are CasADi SX functions; CasADi's virtual machine
evaluates them instruction by instruction.  :func:`compiled` generates their C code, compiles
it with the system's C compiler into a shared library and loads it back with
``casadi.external``: the same operations in the same order (no ``-ffast-math``, no FMA
contraction), so the same numbers, bit for bit (tested), in a quarter of the time.

The library is cached under :func:`cache_dir`, named by a hash of the generated source, the
compiler command and its version: it is compiled once per model, track and machine, and every
later process (campaign workers, CI) loads it.  Concurrent processes wait for each other
(a lock per library) and never load a half-written file (compiled to a temporary name, then
renamed).  Without a C compiler, or with ``RACEPAPER_CODEGEN=0``, the function is returned as
it is (evaluated by CasADi, same numbers, slower).

:class:`BufferedFunction` calls such a function on numpy arrays through CasADi's
``FunctionBuffer`` (inputs and outputs bound once to preallocated arrays): the same evaluation
without the per-call conversion to and from ``DM`` (about 25 us per argument, measured: a third
of the simulator's step and 0.12 ms of a 12-point linearization).
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import shutil
import subprocess
import tempfile
from functools import lru_cache
from pathlib import Path

import casadi as ca
import numpy as np

__all__ = ["compiled", "BufferedFunction", "cache_dir", "enabled", "CODEGEN_ENV", "CACHE_ENV",
           "CFLAGS"]

#: ``RACEPAPER_CODEGEN=0`` switches compilation off (the functions run on CasADi's VM).
CODEGEN_ENV = "RACEPAPER_CODEGEN"
#: Folder of the compiled libraries (default: ``build/codegen`` of the repository, else
#: ``~/.cache/racepaper/codegen``).
CACHE_ENV = "RACEPAPER_CODEGEN_DIR"
#: Compiler flags.  The functions keep their 100 sub-steps as a loop (``fold``), so the
#: code is small: -O3 compiles the track linearization in 0.3 s and runs 12 points in
#: 0.44 ms (the same function unrolled, 79,000 instructions, took 8 s at -Og for 0.69 ms and
#: 28 s at -O1).  No -ffast-math, no FMA contraction: results stay bit-identical to the VM's.
#: -fno-math-errno: ``sqrt`` the (correctly rounded) instruction, no errno: the same values.
#: -funroll-loops: the same arithmetic, unrolled; the track linearization 6-9 % faster (paired
#: runs of both libraries in one process, alternating calls: 0.91-0.94 against 0.98-1.00
#: for two builds of the same flags; bit-identical outputs).  -march=native changed bits
#: and was slower; -O2 slower; -fno-semantic-interposition gained nothing.
#: -fvisibility=hidden with GCC_HASCLASSVISIBILITY: only CasADi's API (CASADI_SYMBOL_EXPORT)
#: is exported, so the generated helpers (``casadi_copy``, ``casadi_sq``) are called directly
#: or inlined instead of through the PLT: the track linearization 5-6 % faster when the
#: machine runs slow (paired, as above: 0.946 and 0.941), nothing measurable when it runs
#: fast (1.00-1.02); bit-identical outputs.
CFLAGS: tuple[str, ...] = ("-O3", "-fPIC", "-shared", "-fno-fast-math", "-ffp-contract=off",
                           "-fno-math-errno", "-funroll-loops", "-fvisibility=hidden",
                           "-DGCC_HASCLASSVISIBILITY")


def cache_dir() -> Path:
    """Where compiled libraries live (see :data:`CACHE_ENV`)."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env)
    repo = Path(__file__).resolve().parents[2]
    if (repo / "pyproject.toml").is_file():
        return repo / "build" / "codegen"
    return Path.home() / ".cache" / "racepaper" / "codegen"


@lru_cache(maxsize=1)
def _compiler() -> tuple[str, str] | None:
    """``(path, version line)`` of the C compiler, or None."""
    cc = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if not cc:
        return None
    try:
        out = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None
    if out.returncode != 0:
        return None
    return cc, (out.stdout.splitlines() or [""])[0]


def enabled() -> bool:
    """Whether :func:`compiled` compiles (a C compiler is there and it is not switched off)."""
    return os.environ.get(CODEGEN_ENV, "1") != "0" and _compiler() is not None


def compiled(fn: ca.Function) -> ca.Function:
    """``fn`` compiled to C and loaded from the disk cache (compiled first if missing).

    Parameters
    ----------
    fn : casadi.Function
        An SX function (or any function CasADi can generate code for).

    Returns
    -------
    casadi.Function
        The external function, with ``fn``'s name, inputs and outputs; ``fn`` itself when
        compilation is off or unavailable (see :func:`enabled`).

    Raises
    ------
    RuntimeError
        If the compiler fails on the generated code (its message included).
    """
    if not enabled():
        return fn
    cc, version = _compiler()
    gen = ca.CodeGenerator(f"{fn.name()}.c", {"with_header": False})
    gen.add(fn)
    source = gen.dump()
    key = hashlib.sha256("\n".join([source, cc, version, *CFLAGS]).encode()).hexdigest()[:20]
    folder = cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    lib = folder / f"{fn.name()}_{key}.so"
    if not lib.is_file():
        with open(folder / f".{lib.name}.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)      # another process may be compiling it
            try:
                if not lib.is_file():
                    _compile(cc, source, lib)
            finally:
                fcntl.flock(lock, fcntl.LOCK_UN)
    return ca.external(fn.name(), str(lib))


def _compile(cc: str, source: str, lib: Path) -> None:
    with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
        c_file = Path(tmp) / (lib.stem + ".c")
        c_file.write_text(source)
        out = Path(tmp) / lib.name
        res = subprocess.run([cc, *CFLAGS, str(c_file), "-o", str(out), "-lm"],
                             capture_output=True, text=True)
        if res.returncode != 0:
            raise RuntimeError(f"compiling {lib.stem} failed ({cc}):\n{res.stderr[-2000:]}")
        os.replace(out, lib)


class BufferedFunction:
    """A CasADi function evaluated on preallocated numpy buffers (``Function.buffer``).

    Calling it with numpy inputs returns its outputs as new dense numpy arrays of the
    outputs' shapes, the same numbers as ``fn(*args)`` bit for bit (tested).  Not reentrant:
    one instance per caller (the buffers are shared between calls).

    Parameters
    ----------
    fn : casadi.Function
        Dense inputs; outputs of any sparsity (scattered into dense arrays).
    """

    def __init__(self, fn: ca.Function):
        self.function = fn
        self._buf, self._eval = fn.buffer()
        self._in = []
        for i in range(fn.n_in()):
            if not fn.sparsity_in(i).is_dense():
                raise ValueError(f"BufferedFunction: input {i} of {fn.name()} is not dense")
            a = np.zeros(fn.nnz_in(i))
            self._buf.set_arg(i, memoryview(a))
            self._in.append((a, fn.size_in(i)))
        self._out = []
        for i in range(fn.n_out()):
            sp = fn.sparsity_out(i)
            a = np.zeros(fn.nnz_out(i))
            self._buf.set_res(i, memoryview(a))
            rows, cols = sp.get_triplet()
            flat = None if sp.is_dense() else (np.asarray(rows, int)
                                               + np.asarray(cols, int) * sp.size1())
            self._out.append((a, fn.size_out(i), flat))

    @property
    def inputs(self) -> list[np.ndarray]:
        """The flat (column-major) input buffers: written in place by a caller that then calls
        :meth:`evaluate` (instead of passing arrays to the call)."""
        return [buf for buf, _ in self._in]

    @property
    def outputs(self) -> list[np.ndarray]:
        """The flat output buffers (the nonzeros, column-major), overwritten by every
        evaluation: read them (or copy) before the next."""
        return [buf for buf, _, _ in self._out]

    def evaluate(self) -> None:
        """Evaluate on the input buffers as they are (:attr:`inputs`) into :attr:`outputs`."""
        self._eval()
        if self._buf.ret() != 0:
            raise RuntimeError(f"{self.function.name()} failed (return code {self._buf.ret()})")

    def __call__(self, *args) -> list[np.ndarray]:
        if len(args) != len(self._in):
            raise ValueError(f"{self.function.name()} takes {len(self._in)} inputs, "
                             f"got {len(args)}")
        for (buf, shape), a in zip(self._in, args):
            a = np.asarray(a, dtype=float)
            if a.shape == shape:
                buf[:] = a.ravel(order="F")
            elif a.ndim == 1 and a.size == buf.size and 1 in shape:
                buf[:] = a                      # a vector for a row or column input
            else:
                raise ValueError(f"{self.function.name()}: input of shape {a.shape}, "
                                 f"expected {shape}")
        self._eval()
        if self._buf.ret() != 0:
            raise RuntimeError(f"{self.function.name()} failed (return code {self._buf.ret()})")
        outs = []
        for buf, shape, flat in self._out:
            if flat is None:
                dense = buf.copy()
            else:
                dense = np.zeros(shape[0] * shape[1])
                dense[flat] = buf
            outs.append(dense.reshape(shape, order="F"))
        return outs
