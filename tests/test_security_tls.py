"""The TLS and mutual-TLS configuration docs/deployment.md gives, on a real router over
loopback: certificates made with openssl here, credentials and ACL layered on top."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh
from zenoh_sessions import Session, client_config, router_config

from synform import wire
from synform.runtime.transport import free_endpoint
from synform.scenario.loading import load_scenario
from synform.security.acl import ROUTER
from synform.security.credentials import (
    SecurityError,
    merge_config,
    secure_overlays,
    tls_client_overlay,
    tls_router_overlay,
)
from synform.security.diagnostics import diagnose_connect
from synform.security.forgery_probe import probe_forgery

pytestmark = [pytest.mark.timeout(60), pytest.mark.realtime]
LIGHT = True  # a router and a process or two, no fleet: no lane (conftest)


@contextlib.contextmanager
def _router(pki: Path, mtls: bool, extra: dict | None = None) -> Iterator[tuple[str, Session]]:
    endpoint = free_endpoint().replace("tcp/", "tls/")
    tls = tls_router_overlay(
        pki / "router.crt", pki / "router.key", pki / "ca.crt" if mtls else None
    )
    router = Session(router_config(endpoint, merge_config(tls, extra or {})))
    try:
        yield endpoint, router
    finally:
        router.close()


def _client(endpoint: str, overlay: dict) -> Session:
    return Session(client_config(endpoint, overlay))


def test_tls_needs_the_ca_and_mtls_a_client_certificate(pki: Path) -> None:
    with _router(pki, mtls=False) as (endpoint, _):
        _client(endpoint, tls_client_overlay(pki / "ca.crt")).close()
        with pytest.raises(zenoh.ZError):
            _client(endpoint, {})  # no CA to verify the router's certificate by
        assert diagnose_connect(endpoint, None).kind == "refused"
    with _router(pki, mtls=True) as (endpoint, _):
        with pytest.raises(zenoh.ZError):
            _client(endpoint, tls_client_overlay(pki / "ca.crt"))
        cert = tls_client_overlay(pki / "ca.crt", pki / "agent-f1.crt", pki / "agent-f1.key")
        _client(endpoint, cert).close()


def test_credentials_and_acl_hold_over_mtls(pki: Path, configs: Path, tmp_path: Path) -> None:
    scn = load_scenario(configs / "default.toml")
    overlays = secure_overlays(scn, tmp_path / "secrets")
    cert = tls_client_overlay(pki / "ca.crt", pki / "agent-f1.crt", pki / "agent-f1.key")
    with _router(pki, mtls=True, extra=overlays[ROUTER]) as (endpoint, router):
        f1 = _client(endpoint, merge_config(cert, overlays["agent/f1"]))
        try:
            own, forged = wire.key_tx(scn.fleet, "f1"), [wire.key_tx(scn.fleet, "leader")]
            everything = f"{wire.key_prefix(scn.fleet)}/**"
            assert probe_forgery(f1, router, everything, own, forged) == []
        finally:
            f1.close()


def test_a_client_certificate_needs_its_key(pki: Path) -> None:
    with pytest.raises(SecurityError, match="needs its key"):
        tls_client_overlay(pki / "ca.crt", pki / "agent-f1.crt")
