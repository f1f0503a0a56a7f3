"""Compiled-solver cache: CasADi-generated C, compiled once, reused by every process.

Compilation runs here, in the shells' assembly step, before any controller is built: the
core only receives the compiled function (``MpcController(compiled=...)``).

The key is a hash of the generated C source, the CasADi version and the compiler, so a
different problem structure, option or CasADi release gets its own binary. Builds go to a
temporary file and are renamed into place, so concurrent processes never load half a
library. Without a C compiler the interpreted solver is used (and the reason is kept).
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


def compiled(fn: ca.Function) -> tuple[ca.Function, str]:
    """``(function, how)``: the cached compiled twin of ``fn`` or ``fn`` itself with a reason."""
    if shutil.which(CC) is None:
        return fn, f"interpreted (no C compiler {CC!r})"
    root = cache_dir()
    root.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=root) as tmp:
        src = _source(fn, Path(tmp))
        text = src.read_bytes()
        key = hashlib.sha256(
            text + ca.__version__.encode() + CC.encode() + " ".join(CFLAGS).encode()
        ).hexdigest()[:20]
        lib = root / f"{fn.name()}_{key}.so"
        if not lib.exists():
            tmp_lib = Path(tmp) / lib.name
            res = subprocess.run(
                [CC, *CFLAGS, str(src), "-o", str(tmp_lib), "-lm"],
                capture_output=True,
                text=True,
                check=False,
            )
            if res.returncode != 0:
                return fn, f"interpreted ({CC} failed: {res.stderr.strip()[:200]})"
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
