"""The generated credentials and ACL on a real Zenoh router (loopback, 127.0.0.1 only):
a robot holding its own credentials cannot impersonate its leader, inject a delayed
message or forge a pose, while every flow the runtime needs still works."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import zenoh
from zenoh_sessions import Session, client_config, router_config

from synform import wire
from synform.runtime.transport import free_endpoint
from synform.scenario.loading import load_scenario
from synform.scenario.schema import Scenario
from synform.security.acl import ROUTER
from synform.security.credentials import SecurityError, secure_overlays
from synform.security.diagnostics import diagnose_connect
from synform.security.forgery_probe import forged_keys_for, probe_forgery

pytestmark = [pytest.mark.timeout(60), pytest.mark.realtime]
LIGHT = True  # a router and a process or two, no fleet: no lane (conftest)


@dataclass
class Fleet:
    scn: Scenario
    endpoint: str
    overlays: dict[str, dict[str, Any]]
    router: Session  # the emulator's session: local to the router, outside the ACL
    sessions: list[Session] = field(default_factory=list)

    def client(self, process: str | None, overlay: dict[str, Any] | None = None) -> Session:
        if overlay is None and process is not None:
            overlay = self.overlays[process]
        s = Session(client_config(self.endpoint, overlay))
        self.sessions.append(s)
        return s


def _open(scn: Scenario, overlays: dict[str, dict[str, Any]] | None) -> Iterator[Fleet]:
    endpoint = free_endpoint()
    router = Session(router_config(endpoint, overlays[ROUTER] if overlays else None))
    fleet = Fleet(scn, endpoint, overlays or {}, router)
    try:
        yield fleet
    finally:
        for s in reversed(fleet.sessions):
            s.close()
        router.close()


@pytest.fixture
def scn(configs: Path) -> Scenario:
    return load_scenario(configs / "default.toml")


@pytest.fixture
def secure(scn: Scenario, tmp_path: Path) -> Iterator[Fleet]:
    yield from _open(scn, secure_overlays(scn, tmp_path / "secrets"))


@pytest.fixture
def open_router(scn: Scenario) -> Iterator[Fleet]:
    yield from _open(scn, None)


def everything(fleet: Fleet) -> str:
    return f"{wire.key_prefix(fleet.scn.fleet)}/**"


def _collect(session: Session, key: str) -> list[tuple[str, bytes]]:
    got: list[tuple[str, bytes]] = []
    session.subscribe(key, lambda k, p: got.append((k, p)))
    return got


def test_the_probe_sees_forged_puts_on_a_router_without_acl(open_router: Fleet) -> None:
    fleet = open_router
    f1 = fleet.client(None)
    forged = forged_keys_for(fleet.scn, "f1")
    own = wire.key_tx(fleet.scn.fleet, "f1")
    assert probe_forgery(f1, fleet.router, everything(fleet), own, forged) == forged


def test_f1_cannot_impersonate_its_leader_nor_inject_on_a_link(secure: Fleet) -> None:
    fleet, fl = secure, secure.scn.fleet
    f1 = fleet.client("agent/f1")
    forged = forged_keys_for(fleet.scn, "f1")
    assert wire.key_tx(fl, "leader") in forged and wire.key_rx(fl, "f2", "leader") in forged
    own = wire.key_tx(fl, "f1")
    # What passes the router's ingress (the emulator relays whatever reaches tx/**) ...
    assert probe_forgery(f1, fleet.router, everything(fleet), own, forged) == []
    # ... and what an allowed reader of everything receives.
    assert probe_forgery(f1, fleet.client("monitor"), everything(fleet), own, forged) == []


def test_f2_receives_the_emulators_relay_but_not_f1s_forgery(secure: Fleet) -> None:
    fleet, fl = secure, secure.scn.fleet
    link = wire.key_rx(fl, "f2", "leader")
    f2_got = _collect(fleet.client("agent/f2"), f"{wire.key_prefix(fl)}/rx/f2/*")
    f1 = fleet.client("agent/f1")
    f1_spies = _collect(f1, f"{wire.key_prefix(fl)}/rx/f2/*")  # eavesdropping is refused too
    own_arrived = threading.Event()
    fleet.router.subscribe(wire.key_tx(fl, "f1"), lambda k, p: own_arrived.set())
    forged, own = f1.publisher(link), f1.publisher(wire.key_tx(fl, "f1"))
    relay = fleet.router.publisher(link)
    deadline = 50
    while not f2_got and deadline:  # until f2's subscription has reached the router
        forged.put(b"forged")
        own.put(b"own")
        assert own_arrived.wait(2.0), "f1's own tx never reached the router"
        relay.put(b"relayed")
        threading.Event().wait(0.02)
        deadline -= 1
    assert f2_got and {p for _, p in f2_got} == {b"relayed"}
    # f1 sees its own put (delivered inside its session) but never the emulator's relay.
    assert {p for _, p in f1_spies} <= {b"forged"}


def test_a_wrong_password_cannot_connect_and_we_say_why(secure: Fleet) -> None:
    fleet = secure
    bad = {"transport": {"auth": {"usrpwd": {"user": "agent/f1", "password": "guess"}}}}
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        fleet.client(None, bad)
    diag = diagnose_connect(fleet.endpoint, "agent/f1")
    assert diag.kind == "refused"
    assert "refused the session of user 'agent/f1'" in diag.message
    with pytest.raises(zenoh.ZError):
        fleet.client(None)  # no credentials at all
    assert "requires credentials" in diagnose_connect(fleet.endpoint, None).message


def test_a_credentialed_client_is_refused_by_a_router_without_auth(
    open_router: Fleet, secure: Fleet
) -> None:
    with pytest.raises(zenoh.ZError):
        open_router.client(None, secure.overlays["agent/f1"])


def test_no_router_is_reported_as_such() -> None:
    endpoint = free_endpoint()  # bound and released: nothing listens there
    diag = diagnose_connect(endpoint, "agent/f1")
    assert diag.kind == "unreachable" and "no Zenoh router is listening" in diag.message


def test_every_flow_of_the_runtime_works_under_the_acl(secure: Fleet) -> None:
    """The runtime's own patterns: declared publishers and queriers, a queryable world,
    the emulator's scenario queryable, liveliness tokens watched with history."""
    fleet, fl = secure, secure.scn.fleet
    p = wire.key_prefix(fl)
    fleet.router.keep(
        fleet.router.z.declare_queryable(
            f"{p}/scenario", lambda q: q.reply(f"{p}/scenario", b"scenario")
        )
    )
    world = fleet.client("world")
    world.keep(
        world.z.declare_queryable(f"{p}/world/pose/*", lambda q: q.reply(str(q.key_expr), b"pose"))
    )
    cmds = _collect(world, f"{p}/world/cmd/*")
    alive: list[str] = []
    world.keep(
        world.z.liveliness().declare_subscriber(
            f"{p}/alive/agent/*", lambda s: alive.append(str(s.key_expr)), history=True
        )
    )
    f1 = fleet.client("agent/f1")
    f1.keep(f1.z.liveliness().declare_token(f"{p}/alive/agent/f1"))
    f1.keep(f1.z.liveliness().declare_token(f"{p}/alive/agent/leader"))  # refused
    scenario = [r.ok.payload.to_bytes() for r in f1.z.get(f"{p}/scenario", timeout=2.0) if r.ok]
    assert scenario == [b"scenario"]
    pose = f1.keep(f1.z.declare_querier(wire.key_pose(fl, "f1"), timeout=2.0))
    for _ in range(50):  # the querier learns of the world's queryable asynchronously
        replies = [r.ok.payload.to_bytes() for r in pose.get() if r.ok is not None]
        if replies:
            break
    assert replies == [b"pose"]
    stolen = f1.z.get(wire.key_pose(fl, "leader"), timeout=0.5)
    assert [r for r in stolen if r.ok is not None] == []
    cmd = f1.publisher(wire.key_cmd(fl, "f1"))
    for _ in range(100):
        cmd.put(b"cmd")
        if cmds:
            break
        threading.Event().wait(0.02)
    assert cmds and cmds[0][0] == wire.key_cmd(fl, "f1")
    assert alive == [f"{p}/alive/agent/f1"]


def test_without_discover_declared_publishers_and_queriers_see_no_match(
    scn: Scenario, tmp_path: Path
) -> None:
    """Why every client may receive others' declarations: a declared publisher or querier
    sends only while it knows of a match. Take that right from f1 (not f2): f2's find the
    world's subscriber and queryable, f1's never do."""
    overlays = secure_overlays(scn, tmp_path / "secrets")
    acl = overlays[ROUTER]["access_control"]
    cut = "agent/f1:discover:egress"
    acl["rules"] = [r for r in acl["rules"] if r["id"] != cut]
    for policy in acl["policies"]:
        policy["rules"] = [r for r in policy["rules"] if r != cut]
    fl, p = scn.fleet, wire.key_prefix(scn.fleet)
    for fleet in _open(scn, overlays):
        world = fleet.client("world")
        world.keep(world.z.declare_queryable(f"{p}/world/pose/*", lambda q: None))
        world.subscribe(f"{p}/world/cmd/*", lambda k, payload: None)
        declared = {}
        for rid in ("f1", "f2"):
            agent = fleet.client(f"agent/{rid}")
            declared[rid] = (
                agent.publisher(wire.key_cmd(fl, rid)),
                agent.keep(agent.z.declare_querier(wire.key_pose(fl, rid))),
            )
        for _ in range(100):
            if all(d.matching_status.matching for d in declared["f2"]):
                break
            threading.Event().wait(0.02)
        assert all(d.matching_status.matching for d in declared["f2"])
        assert not any(d.matching_status.matching for d in declared["f1"])


def test_the_probe_cannot_judge_without_a_delivered_control(secure: Fleet) -> None:
    f1 = secure.client("agent/f1")
    forged = [wire.key_tx(secure.scn.fleet, "leader")]
    with pytest.raises(SecurityError, match="never arrived"):
        probe_forgery(f1, secure.router, everything(secure), forged[0], forged, timeout_s=0.3)
