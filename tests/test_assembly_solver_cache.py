"""The compiled-solver cache: compiled once, same answers, clean fallback without a compiler."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from synform.agents.control.mpc import MpcController, MpcParams
from synform.assembly import solver_cache
from synform.assembly.solver_cache import mpc_solver


def _compiled(p: MpcParams) -> MpcController:
    return MpcController(p, compiled=mpc_solver(p, codegen=True))


ARGS = ((1.0, 0.5, 0.2), (0.5, 0.0), (1.0, 0.1), 1.0, 0.5)
# What the cache does is independent of the problem's size: the tests that compile a
# problem of their own use a short horizon without object slots (seconds to compile).
SMALL = MpcParams(horizon=3, avoid_slots=0)


def test_compiled_solver_is_cached_and_agrees_with_the_interpreted_one() -> None:
    compiled = _compiled(MpcParams())
    assert compiled.backend.startswith("sqp compiled")
    lib = compiled.backend.split("(")[1].rstrip(")")
    assert lib.endswith(".so") and solver_cache.cache_dir().as_posix() in lib
    interpreted = MpcController(MpcParams())
    a, b = compiled.solve(*ARGS), interpreted.solve(*ARGS)
    np.testing.assert_allclose(a.commands, b.commands, atol=1e-9)
    # The same judgement (the residuals are computed in C by the compiled twin).
    assert (a.outcome, a.iterations) == (b.outcome, b.iterations) == ("converged", 3)


def test_a_different_problem_gets_a_different_binary() -> None:
    a = _compiled(SMALL).backend
    b = _compiled(dataclasses.replace(SMALL, horizon=4)).backend
    assert a != b


def test_without_a_compiler_the_interpreted_solver_is_used(monkeypatch, tmp_path) -> None:
    monkeypatch.setattr(solver_cache, "CC", "no-such-compiler-synform")
    monkeypatch.setenv("SYNFORM_CACHE_DIR", str(tmp_path))
    mpc_solver.cache_clear()
    try:
        ctrl = _compiled(dataclasses.replace(SMALL, max_iter=24))
        assert "interpreted" in ctrl.backend and "no C compiler" in ctrl.backend
        assert ctrl.solve(*ARGS).ok
        assert not list(tmp_path.iterdir())
    finally:
        mpc_solver.cache_clear()


def test_a_cached_library_loads_without_a_compiler(monkeypatch, tmp_path) -> None:
    """An image ships its solvers prebuilt and no compiler: the cache must still serve."""
    monkeypatch.setenv("SYNFORM_CACHE_DIR", str(tmp_path))
    p = dataclasses.replace(SMALL, max_iter=23)
    mpc_solver.cache_clear()
    try:
        built = _compiled(p).backend
        assert "compiled" in built and not solver_cache.fell_back(built)
        libs = sorted(tmp_path.iterdir())
        mpc_solver.cache_clear()
        monkeypatch.setattr(solver_cache.shutil, "which", lambda _: None)  # no compiler
        ctrl = _compiled(p)
        assert ctrl.backend == built and sorted(tmp_path.iterdir()) == libs
        assert ctrl.solve(*ARGS).ok
        mpc_solver.cache_clear()
        fresh = _compiled(dataclasses.replace(p, max_iter=22)).backend  # not in the cache
        assert solver_cache.fell_back(fresh) and "no C compiler" in fresh
    finally:
        mpc_solver.cache_clear()


def test_build_solver_fails_loudly_when_it_cannot_compile(tmp_path: Path) -> None:
    env = {**os.environ, "SYNFORM_CACHE_DIR": str(tmp_path), "CC": "no-such-compiler-synform"}
    res = subprocess.run(
        [sys.executable, "-m", "synform", "build-solver", "--all"],
        capture_output=True, text=True, timeout=300, env=env, cwd=tmp_path,
    )  # fmt: skip
    assert res.returncode == 1, res.stdout + res.stderr
    assert res.stderr.startswith("synform: error: no compiled solver for ")
    assert "default" in res.stderr and "no C compiler" in res.stdout


@pytest.mark.parametrize("solver", ["sqp", "ipopt"])
def test_solve_time_only_when_a_timer_is_injected(solver: str) -> None:
    assert MpcController(MpcParams(solver=solver)).solve(*ARGS).solve_ms is None
    assert mpc_solver(MpcParams(solver=solver), codegen=False) is None
    ticks = iter(range(100))
    timed = MpcController(MpcParams(solver=solver), timer=lambda: float(next(ticks)))
    assert timed.solve(*ARGS).solve_ms == pytest.approx(1000.0)
