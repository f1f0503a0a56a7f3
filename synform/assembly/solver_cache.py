"""Compiled-solver cache: CasADi-generated C, compiled once, reused by every process.

Compilation runs here, in the shells' assembly step, before any controller is built: the
core only receives the compiled function (``MpcController(compiled=...)``).

The key is a hash of the generated C source, the CasADi version and the compiler, so a
different problem structure, option or CasADi release gets its own binary. Builds go to a
temporary file and are renamed into place, so concurrent processes never load half a
library. A cached library loads without a compiler; a missing one without a C compiler
means the interpreted solver (and the reason is kept).

The library is called through ``ctypes`` into buffers of its own, not through CasADi's
``external`` Function: CasADi's call converts each argument to and from its matrix type, which
cost about a third of the whole call (docs/architecture.md, "The compiled solver").
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

import casadi as ca
import numpy as np

from synform.agents.control.mpc import (
    NLP_OUT,
    Arrays4,
    MpcParams,
    NlpSolve,
    casadi_nlp,
    judged_solver,
)

CC = os.environ.get("CC", "gcc")
CFLAGS = ("-O2", "-fPIC", "-shared")


def cache_dir() -> Path:
    """``$SYNFORM_CACHE_DIR``, else ``$XDG_CACHE_HOME/synform``, else ``~/.cache/synform``."""
    env = os.environ.get("SYNFORM_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "synform" / "solvers"


def _source(fn: ca.Function, workdir: Path) -> Path:
    name = f"{fn.name()}_gen.c"
    cg = ca.CodeGenerator(name, {"with_header": False})
    cg.add(fn)
    cg.generate(f"{workdir}{os.sep}")  # the prefix is the folder: no chdir in a threaded process
    return workdir / name


FALLBACK = "interpreted ("  # how compiled() says it could not compile, with the reason


def fell_back(how: str) -> bool:
    """Whether ``how`` (from :func:`compiled`, maybe prefixed) is a fallback to the
    interpreted solver where a compiled one was asked for."""
    return FALLBACK in how


class CompiledNlp:
    """The C function CasADi generated for an NLP solver, in a shared library; calling it
    makes an :data:`NlpSolve` with a workspace of its own (one per controller)."""

    def __init__(self, lib: Path, fn: ca.Function) -> None:
        self._dll = ctypes.CDLL(str(lib))
        name = fn.name()
        self._call = getattr(self._dll, name)
        self._call.restype = ctypes.c_int
        self._call.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_int]
        sizes = [ctypes.c_longlong() for _ in range(4)]
        getattr(self._dll, f"{name}_work")(*map(ctypes.byref, sizes))
        self._sizes = [s.value for s in sizes]  # pointers in, pointers out, ints, doubles
        dense = all(fn.sparsity_in(i).is_dense() for i in range(fn.n_in())) and all(
            fn.sparsity_out(i).is_dense() for i in range(fn.n_out())
        )
        if not dense:
            raise ValueError(f"{name}: sparse arguments are not supported")
        self._numel_in = [fn.numel_in(i) for i in range(fn.n_in())]
        self._numel_out = [fn.numel_out(i) for i in range(fn.n_out())]
        self._kept = [fn.index_out(k) for k in NLP_OUT]

    def __call__(self) -> NlpSolve:
        return _Workspace(self._call, self._sizes, self._numel_in, self._numel_out, self._kept)


class _Workspace:
    """One caller's buffers: the arguments, results and work arrays of the C function, which
    reads and writes them through pointers set once."""

    __slots__ = ("_arg", "_call", "_ins", "_iw", "_kept", "_outs", "_res", "_w", "_work")

    def __init__(
        self,
        call: Callable,
        sizes: list[int],
        numel_in: list[int],
        numel_out: list[int],
        kept: list[int],
    ) -> None:
        n_arg, n_res, n_iw, n_w = sizes
        self._call = call
        self._ins = [np.zeros(n) for n in numel_in]
        self._outs = [np.zeros(n) for n in numel_out]
        self._kept = [self._outs[i] for i in kept]
        ptr = ctypes.c_void_p
        self._arg = (ptr * n_arg)(*(a.ctypes.data for a in self._ins))
        self._res = (ptr * n_res)(*(o.ctypes.data for o in self._outs))
        self._iw, self._w = np.zeros(n_iw, dtype=np.int64), np.zeros(n_w)
        self._work = (self._iw.ctypes.data, self._w.ctypes.data)  # the arrays stay alive

    def __call__(self, inputs: Sequence[np.ndarray]) -> Arrays4:
        for buf, a in zip(self._ins, inputs, strict=True):
            buf[:] = a
        if self._call(self._arg, self._res, *self._work, 0) != 0:
            self._kept[0][:] = np.nan  # a failed evaluation: the controller starts over
        return tuple(k.copy() for k in self._kept)  # type: ignore[return-value]


def compiled(fn: ca.Function) -> tuple[Callable[[], NlpSolve], str]:
    """``(factory, how)``: the cached compiled twin of ``fn``, or ``fn`` interpreted with the
    reason.

    A library already in the cache is loaded without a compiler (an image can ship its
    solvers prebuilt and no compiler); only a missing one needs ``CC``."""
    root = cache_dir()
    with tempfile.TemporaryDirectory() as tmp:
        src = _source(fn, Path(tmp))
        key = hashlib.sha256(
            src.read_bytes() + ca.__version__.encode() + CC.encode() + " ".join(CFLAGS).encode()
        ).hexdigest()[:20]
        lib = root / f"{fn.name()}_{key}.so"
        if not lib.exists():
            if shutil.which(CC) is None:
                return casadi_nlp(fn), f"{FALLBACK}no C compiler {CC!r})"
            root.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=root) as build:  # same filesystem: atomic
                tmp_lib = Path(build) / lib.name
                res = subprocess.run(
                    [CC, *CFLAGS, str(src), "-o", str(tmp_lib), "-lm"],
                    capture_output=True,
                    text=True,
                    check=False,
                )
                if res.returncode != 0:
                    return casadi_nlp(fn), f"{FALLBACK}{CC} failed: {res.stderr.strip()[:200]})"
                os.replace(tmp_lib, lib)
    return CompiledNlp(lib, fn), f"compiled ({lib})"


@functools.lru_cache(maxsize=8)
def mpc_solver(params: MpcParams, codegen: bool) -> tuple[Callable[[], NlpSolve], str] | None:
    """What ``MpcController(params, compiled=...)`` takes: the compiled SQP solver from the
    cache (compiled now if it is not there yet), or None to run it interpreted."""
    if not codegen or params.solver != "sqp":
        return None
    solver, how = compiled(judged_solver(params))
    return solver, f"{params.solver} {how}"
