"""Shared fixtures, the ``realtime`` marker on every test that starts processes, and the
lanes that keep parallel real-time tests from starving each other."""

from __future__ import annotations

import compileall
import fcntl
import os
import time
from pathlib import Path

import pytest
from hypothesis import settings
from pki import make_pki
from runtime_procs import Procs

from synform.runtime.transport import PORT_RANGE_ENV

# Property tests draw the same examples on every run (seeded by each test's source), so the
# suite cannot fail one run in five on a rare draw; `--hypothesis-profile explore` draws new
# ones each run, to search for counterexamples (pin what it finds with ``@example``).
settings.register_profile("suite", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False)
settings.load_profile("suite")

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"
# Real-time modules that may run at once (pytest-xdist, one module per worker at a time:
# ``--dist loadscope``; lanes are taken in ``pytest_runtest_protocol`` below). Their fleets
# mostly sleep (the whole suite's processes average about 1.2 of the 2 cores), but each
# needs a core the moment its period starts: three beside one CPU-bound worker (four
# were faster, and the emulator's delivery test then lost 5 of 1000 messages once:
# docs/reliability.md, "Tests that cannot flake").
REALTIME_LANES = 3
_REALTIME_MODULES: set[str] = set()
# Real-time modules that take no lane: one router and a command-line call or two, mostly
# asleep, no bound on a time (each says ``LIGHT = True``).
_LIGHT_MODULES: set[str] = set()
# Each parallel worker picks the ports of its routers in a range of its own, below the
# kernel's ephemeral range (32768-60999 by default): a port one worker found free and has
# not bound yet is never another worker's choice.
if (_WORKER := os.environ.get("PYTEST_XDIST_WORKER", "")).startswith("gw"):
    _first = 10_000 + 2_000 * int(_WORKER[2:])
    os.environ.setdefault(PORT_RANGE_ENV, f"{_first}-{_first + 1_999}")


# Workers for ``-n auto`` (pyproject's addopts): the real-time fleets mostly sleep, so the
# whole suite runs four workers on two cores; the deterministic part alone is CPU-bound,
# and a worker per core there saves the other workers' collection (each imports the suite).
SUITE_WORKERS = 4


def pytest_xdist_auto_num_workers(config: pytest.Config) -> int:
    if "not realtime" in (config.option.markexpr or ""):
        return os.cpu_count() or 1
    return SUITE_WORKERS


# The package's folders (pyproject's package-dir): compiled once per session, below.
PACKAGE_DIRS = ("synform", "agents", "network_emulator", "sim_world", "configs")


def pytest_configure(config: pytest.Config) -> None:
    """Compile the package to bytecode once, before any worker starts: the suite starts
    hundreds of processes, and where ``PYTHONDONTWRITEBYTECODE`` is set none of them
    writes what it compiled, so each would compile again (0.3 s of CPU for an agent:
    measured, 0.48 s with bytecode against 0.78 s without)."""
    if not hasattr(config, "workerinput"):  # the controller (or a run without xdist)
        for folder in PACKAGE_DIRS:
            compileall.compile_dir(REPO / folder, quiet=1)


@pytest.fixture
def configs() -> Path:
    return CONFIGS


@pytest.fixture
def procs():
    """Processes a test starts, stopped at its end (on a failure, first: their unread
    output goes into the report, see ``pytest_runtest_makereport``)."""
    p = Procs()
    yield p
    p.cleanup()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo):
    report = (yield).get_result()
    procs = getattr(item, "funcargs", {}).get("procs")
    failed = report.when == "call" and report.failed and isinstance(procs, Procs)
    if failed and (logs := procs.cleanup()):
        report.sections.append(("processes' output", logs))


@pytest.fixture(scope="session")
def pki(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Certificates for TLS tests (openssl is a test requirement, never a skip)."""
    return make_pki(tmp_path_factory.mktemp("pki"))


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """A test that starts processes (through ``procs``) runs in real time: mark it, so
    ``pytest -m "not realtime"`` is the deterministic suite. Modules that open Zenoh
    sessions or start processes without the fixture say ``pytestmark`` themselves.

    Then the modules are put in the order the workers take them (``--no-loadscope-reorder``):
    first as many of the modules that say how long they run (``LONG_RUN_S``) as there are
    lanes, the longest first, so that none of them starts late and ends the suite alone;
    then the deterministic modules, on the worker left over; then the real-time modules
    that take no lane (``LIGHT``), which that worker runs beside the fleets; then the other
    real-time modules, the long ones first; last the modules that take more than one lane
    (``LANES``): they wait for the others' lanes, and at the end nothing else is left to
    wait."""
    modules: dict[str, list[pytest.Item]] = {}
    for item in items:
        if "procs" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.realtime)
        if item.get_closest_marker("realtime") is not None:
            _REALTIME_MODULES.add(item.module.__name__)
            if getattr(item.module, "LIGHT", False):
                _LIGHT_MODULES.add(item.module.__name__)
        modules.setdefault(item.module.__name__, []).append(item)

    realtime = sorted(
        (m for m in modules if m in _REALTIME_MODULES),
        key=lambda m: -getattr(modules[m][0].module, "LONG_RUN_S", 0),
    )  # stable: collection order among the others
    wide = [m for m in realtime if _lanes_of(modules[m][0]) > 1]
    light = [m for m in realtime if m in _LIGHT_MODULES]
    shared = [m for m in realtime if m not in wide and m not in light]
    deterministic = [m for m in modules if m not in _REALTIME_MODULES]
    order = shared[:REALTIME_LANES] + deterministic + light + shared[REALTIME_LANES:] + wide
    items[:] = [item for m in order for item in modules[m]]


class _Lanes:
    """Under pytest-xdist, a module with real-time tests first takes a lane (a file lock
    shared by the session's workers) and keeps it to its last test's teardown, module-scoped
    fleets included; a module that says ``LANES = n`` (a fleet that fills much of the
    machine) takes n lanes once n are free, never ahead of a module waiting for one. Takers wait in
    turn at a gate (another lock), so that a freed lane goes to the worker that waits, not
    to the one that just freed it and would take it again at once. Taken before a test's
    timeout starts: waiting is not the test's time."""

    def __init__(self) -> None:
        self.held: list = []

    def take(self, folder: Path, lanes: int) -> None:
        with (folder / "lane-gate").open("a") as gate:
            while True:
                fcntl.flock(gate, fcntl.LOCK_EX)
                try:
                    taken = self._free(folder, lanes) if lanes > 1 else self._one(folder)
                finally:
                    fcntl.flock(gate, fcntl.LOCK_UN)
                if taken:
                    return
                time.sleep(0.1)  # a lane is busy: a module waiting for one goes first

    def _one(self, folder: Path) -> bool:
        """The first lane that frees (the gate held meanwhile: the next taker waits)."""
        while True:
            for lane in range(REALTIME_LANES):
                if self._try(folder, lane):
                    return True
            time.sleep(0.1)  # every lane taken: wait for a module to end

    def _free(self, folder: Path, lanes: int) -> bool:
        """``lanes`` lanes if that many are free now, else none."""
        for lane in range(REALTIME_LANES):
            if self._try(folder, lane) and len(self.held) == lanes:
                return True
        self.release()
        return False

    def _try(self, folder: Path, lane: int) -> bool:
        f = (folder / f"lane-{lane}").open("a")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.close()
            return False
        self.held.append(f)
        return True

    def release(self) -> None:
        for f in self.held:
            fcntl.flock(f, fcntl.LOCK_UN)
            f.close()
        self.held = []


_LANES = _Lanes()


def _lanes_of(item: pytest.Item) -> int:
    return min(getattr(item.module, "LANES", 1), REALTIME_LANES)


@pytest.hookimpl(hookwrapper=True, tryfirst=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None):
    module = item.module.__name__
    laned = (
        "PYTEST_XDIST_WORKER" in os.environ
        and module in _REALTIME_MODULES
        and module not in _LIGHT_MODULES
    )
    if laned and not _LANES.held:
        # The workers' base folders share the session's parent folder (pytest's tmp plugin).
        folder = item.config._tmp_path_factory.getbasetemp().parent
        _LANES.take(folder, _lanes_of(item))
    yield
    if _LANES.held and (nextitem is None or nextitem.module.__name__ != module):
        _LANES.release()
