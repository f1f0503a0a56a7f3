"""Shared fixtures, the ``realtime`` marker on every test that starts processes, and the
lanes that keep parallel real-time tests from starving each other."""

from __future__ import annotations

import fcntl
import os
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from pki import make_pki
from runtime_procs import Procs

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"
# Real-time modules that may run at once (pytest-xdist, one module per worker at a time:
# ``--dist loadscope``). Their fleets mostly sleep, but each needs a core the moment its
# period starts; two beside one CPU-bound worker keep the 2-core machine's load near 3.
REALTIME_LANES = 2
_REALTIME_MODULES: set[str] = set()


@pytest.fixture
def configs() -> Path:
    return CONFIGS


@pytest.fixture
def procs():
    """Processes a test starts, stopped (and their logs shown on failure) at its end."""
    p = Procs()
    yield p
    p.cleanup()


@pytest.fixture(scope="session")
def pki(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Certificates for TLS tests (openssl is a test requirement, never a skip)."""
    return make_pki(tmp_path_factory.mktemp("pki"))


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """A test that starts processes (through ``procs``) runs in real time: mark it, so
    ``pytest -m "not realtime"`` is the deterministic suite. Modules that open Zenoh
    sessions or start processes without the fixture say ``pytestmark`` themselves."""
    for item in items:
        if "procs" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.realtime)
        if item.get_closest_marker("realtime") is not None:
            _REALTIME_MODULES.add(item.module.__name__)


@pytest.fixture(scope="module", autouse=True)
def realtime_lane(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[None]:
    """Under pytest-xdist, a module with real-time tests first takes one of
    ``REALTIME_LANES`` lanes (a file lock shared by the session's workers) and keeps it to
    its end, module-scoped fleets included; deterministic modules run beside them freely."""
    if "PYTEST_XDIST_WORKER" not in os.environ or request.module.__name__ not in _REALTIME_MODULES:
        yield
        return
    folder = tmp_path_factory.getbasetemp().parent  # the session's, shared by its workers
    while True:
        for lane in range(REALTIME_LANES):
            f = (folder / f"lane-{lane}").open("a")
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                f.close()
                continue
            try:
                yield
            finally:
                fcntl.flock(f, fcntl.LOCK_UN)
                f.close()
            return
        time.sleep(0.1)  # every lane taken: wait for a module to end
