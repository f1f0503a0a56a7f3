"""Mutual TLS through the secrets folder: TLS sections added by hand to the generated files
(docs/deployment.md) are loaded by `synform emulator --secrets` and by clients; a client
whose password is right but who holds no certificate is refused, and our CLI says why.
Real processes, loopback only; certificates made with openssl (tests/test_security_tls.py)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from runtime_procs import Lines, synform
from zenoh_sessions import Session, client_config

from synform import wire
from synform.runtime.transport import free_endpoint
from synform.scenario.loading import load_scenario, resolve_scenario
from synform.security.acl import ROUTER
from synform.security.credentials import SecurityError, load_overlay, process_file, write_secrets

pytestmark = [pytest.mark.timeout(60), pytest.mark.realtime]
LIGHT = True  # a router and a process or two, no fleet: no lane (conftest)

SCENARIO = "paper_4_1_line"


def _add_tls(secrets_dir: Path, process: str, tls: dict[str, object]) -> None:
    path = process_file(secrets_dir, process)
    cfg = json.loads(path.read_text())
    cfg["transport"]["link"] = {"tls": tls}
    path.write_text(json.dumps(cfg))


@pytest.fixture
def secrets_dir(pki: Path, tmp_path: Path) -> Path:
    d = tmp_path / "secrets"
    write_secrets(load_scenario(resolve_scenario(SCENARIO)), d)
    for name in ("ca.crt", "router.crt", "router.key", "agent-f1.crt", "agent-f1.key"):
        shutil.copy2(pki / name, d / name)
    _add_tls(d, ROUTER, {"listen_certificate": "router.crt", "listen_private_key": "router.key",
                         "root_ca_certificate": "ca.crt", "enable_mtls": True})  # fmt: skip
    _add_tls(d, "agent/f1", {"root_ca_certificate": "ca.crt", "enable_mtls": True,
                             "connect_certificate": "agent-f1.crt",
                             "connect_private_key": "agent-f1.key"})  # fmt: skip
    _add_tls(d, "agent/f2", {"root_ca_certificate": "ca.crt"})  # no certificate of its own
    return d


def test_mutual_tls_from_the_secrets_folder(procs, secrets_dir: Path) -> None:
    endpoint = free_endpoint().replace("tcp/", "tls/")
    emulator = procs.start(synform("emulator", "--scenario", SCENARIO, "--listen", endpoint,
                                   "--secrets", str(secrets_dir)))  # fmt: skip
    Lines(emulator.stderr).wait_for("credentials and ACL from", 30)
    f1 = Session(client_config(endpoint, load_overlay(secrets_dir, "agent/f1")))
    try:
        key = wire.key_scenario(load_scenario(resolve_scenario(SCENARIO)).fleet)
        assert [r for r in f1.z.get(key, timeout=5.0) if r.ok is not None]
    finally:
        f1.close()
    args = ("--connect", endpoint, "--connect-timeout", "600", "--secrets", str(secrets_dir))
    f2 = procs.start(synform("agent", "--robot", "f2", *args))
    _, err = f2.communicate(timeout=30)
    assert f2.returncode == 1, err
    assert "refused the session of user 'agent/f2'" in err and "TLS certificate" in err


def test_a_tls_section_is_checked_like_the_rest(secrets_dir: Path) -> None:
    _add_tls(secrets_dir, "world", {"root_ca_certificate": "ca.crt", "verify_name": False})
    with pytest.raises(SecurityError, match=r"link\.tls: unknown key 'verify_name'"):
        load_overlay(secrets_dir, "world")
    _add_tls(secrets_dir, "monitor", {"root_ca_certificate": "nowhere.crt"})
    with pytest.raises(SecurityError, match=r"root_ca_certificate: .*nowhere\.crt: no such file"):
        load_overlay(secrets_dir, "monitor")
    tls = load_overlay(secrets_dir, "agent/f1")["transport"]["link"]["tls"]
    assert tls["connect_certificate"] == str((secrets_dir / "agent-f1.crt").resolve())
