"""Shared fixtures, and the ``realtime`` marker on every test that starts processes."""

from __future__ import annotations

from pathlib import Path

import pytest
from pki import make_pki
from runtime_procs import Procs

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"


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
