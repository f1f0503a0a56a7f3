"""`synform deploy check-acl` against a real secured router on loopback: f1's credentials
put as every other robot, on every link and pose, and none of it reaches the monitor."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from runtime_procs import synform

from synform.runtime.transport import free_endpoint
from synform.scenario.loading import load_scenario, resolve_scenario
from synform.security.forgery_probe import forged_keys_for

pytestmark = pytest.mark.timeout(120)
LIGHT = True  # a router and a process or two, no fleet: no lane (conftest)


def test_check_acl_finds_that_f1_cannot_publish_as_another_robot(procs, tmp_path: Path) -> None:
    secrets = tmp_path / "secrets"
    subprocess.run(synform("deploy", "secrets", "default", "--out", str(secrets)),
                   check=True, capture_output=True, timeout=60)  # fmt: skip
    ep = free_endpoint()
    procs.start(synform("emulator", "--scenario", "default", "--listen", ep,
                        "--secrets", str(secrets)))  # fmt: skip
    check = ["deploy", "check-acl", "--connect", ep, "--secrets", str(secrets)]
    res = subprocess.run(synform(*check, "--robot", "f1"), capture_output=True, text=True,
                         timeout=90)  # fmt: skip
    assert res.returncode == 0, res.stderr
    forged = len(forged_keys_for(load_scenario(resolve_scenario("default")), "f1"))
    assert forged == 26  # 4 other robots x 3 keys, 5 poses, 5 delivered poses, 4 links
    assert f"agent/f1's credentials: none of {forged} forged puts" in res.stdout
    ghost = subprocess.run(synform(*check, "--robot", "ghost"), capture_output=True, text=True,
                           timeout=90)  # fmt: skip
    assert ghost.returncode == 2 and ghost.stderr.startswith("synform: error: --robot ghost")
