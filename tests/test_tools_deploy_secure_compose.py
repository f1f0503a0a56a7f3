"""The secured compose variant: every service mounts only its own credentials and passes
``--secrets``, and what it mounts is exactly what the process loads; the checked-in
deploy/compose.secure.yaml is what `synform deploy compose ... --secrets` writes.
No Docker engine runs here: these tests check files, never containers."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml

from synform.cli.deploy_cmd import compose_text
from synform.scenario.loading import load_scenario
from synform.scenario.schema import Scenario
from synform.security.acl import ROUTER, agent_process
from synform.security.credentials import (
    check_router_overlay,
    load_overlay,
    overlay_user,
    write_secrets,
)
from synform.tools.deploy_compose import SECRETS_MOUNT, ScenarioSource, compose

REPO = Path(__file__).resolve().parents[1]
CHECKED_IN = REPO / "deploy" / "compose.secure.yaml"


def _process(service: str) -> str:
    return (
        agent_process(service.removeprefix("agent-")) if service.startswith("agent-") else service
    )


@pytest.fixture
def scn(configs: Path) -> Scenario:
    return load_scenario(configs / "default.toml")


def test_the_checked_in_secure_compose_file_is_the_generated_one(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.chdir(REPO)
    expected = compose_text("configs/default.toml", (), REPO / "deploy", Path("deploy/secrets"))
    assert CHECKED_IN.read_text() == expected, (
        "deploy/compose.secure.yaml is stale: run `synform deploy compose configs/default.toml "
        "--secrets deploy/secrets --out deploy/compose.secure.yaml`"
    )


def test_each_container_sees_only_its_own_credentials_and_can_log_in(
    scn: Scenario, tmp_path: Path
) -> None:
    """Lay out every container's secrets folder from its volumes, as Docker would bind
    them, and load the process's credentials from there."""
    compose_dir = tmp_path / "deploy"
    write_secrets(scn, compose_dir / "secrets")
    doc = yaml.safe_load(CHECKED_IN.read_text())
    assert doc["x-synform"]["secrets"] == "secrets"
    for service, svc in doc["services"].items():
        cmd = svc["command"]
        assert cmd[cmd.index("--secrets") + 1] == SECRETS_MOUNT, service
        container = tmp_path / "containers" / service
        for volume in svc.get("volumes", []):
            src, dst, *mode = volume.split(":")
            if not dst.startswith(SECRETS_MOUNT + "/"):
                continue
            assert src.startswith("./") and mode == ["ro"], volume  # a bind, read-only
            target = container / dst.removeprefix(SECRETS_MOUNT + "/")
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(compose_dir / src, target)
        process = _process(service)
        seen = sorted(str(p.relative_to(container)) for p in container.rglob("*") if p.is_file())
        own = [f"{process}.json", *(["usrpwd.txt"] if process == ROUTER else [])]
        assert seen == sorted(own), service
        overlay = load_overlay(container, process)
        if process == ROUTER:
            check_router_overlay(scn, overlay, container)
        else:
            assert overlay_user(overlay) == process


def test_without_secrets_nothing_is_mounted_or_passed(scn: Scenario) -> None:
    source = ScenarioSource("default", "0" * 64, bundled="default")
    for svc in compose(scn, source, None)["services"].values():
        assert "--secrets" not in svc["command"]
        assert not any(SECRETS_MOUNT in v for v in svc.get("volumes", []))
