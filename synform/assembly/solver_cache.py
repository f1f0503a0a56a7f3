"""Compiled-solver cache: CasADi-generated C, compiled once, reused by every process.

Compilation runs here, in the shells' assembly step, before any controller is built: the
core only receives the compiled function (``MpcController(compiled=...)``).

The key is a hash of the generated C source, the CasADi version and the compiler, so a
different problem structure, option or CasADi release gets its own binary. Builds go to a
temporary file and are renamed into place, so concurrent processes never load half a
library. A cached library loads without a compiler; a missing one without a C compiler
means the interpreted solver (and the reason is kept).
"""

from __future__ import annotations

import functools
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

from synform.agents.control.mpc import MpcParams, nlp_solver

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


def compiled(fn: ca.Function) -> tuple[ca.Function, str]:
    """``(function, how)``: the cached compiled twin of ``fn`` or ``fn`` itself with a reason.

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
                return fn, f"{FALLBACK}no C compiler {CC!r})"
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
                    return fn, f"{FALLBACK}{CC} failed: {res.stderr.strip()[:200]})"
                os.replace(tmp_lib, lib)
    return ca.external(fn.name(), str(lib)), f"compiled ({lib})"


@functools.lru_cache(maxsize=8)
def mpc_solver(params: MpcParams, codegen: bool) -> tuple[ca.Function, str] | None:
    """What ``MpcController(params, compiled=...)`` takes: the compiled SQP solver from the
    cache (compiled now if it is not there yet), or None to run it interpreted."""
    if not codegen or params.solver != "sqp":
        return None
    solver, how = compiled(nlp_solver(params))
    return solver, f"{params.solver} {how}"
