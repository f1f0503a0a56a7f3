"""Multi-host: emulator, world and every agent in network namespaces of their own, joined to
the emulator's namespace by veth pairs (one private /30 each, inside namespaces this test
creates and deletes). Each process is given only the emulator's address on its link; in the
secured variant also only its own credentials file, as a real host would be."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import uuid
from dataclasses import dataclass
from pathlib import Path

import pytest
from runtime_procs import run_verdict, synform

from synform.scenario.loading import load_scenario, resolve_scenario
from synform.security.acl import ROUTER, agent_process
from synform.security.credentials import DICTIONARY_FILE, process_file, write_secrets

LONG_RUN_S = 50  # about how long this module runs: the longest start first (conftest)

PORT = 7447


@dataclass(frozen=True)
class Case:
    scenario: str
    duration_s: float
    secure: bool


CASES = [
    # This seed settles at 14.8 s in the sim shell (f3, the last). 40 s leaves room for a
    # start under load: at 30 s, a run whose emulator delivered late for 14 s (its verdict
    # said so) ended with f3 2 mm above the threshold.
    Case("default", 40.0, secure=False),
    Case("paper_4_1_line", 14.0, secure=True),  # 8.5 s; three robots keep the variant short
]


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True, timeout=10)


class Hosts:
    """A hub namespace (the emulator) and one namespace per other process."""

    def __init__(self, names: list[str]) -> None:
        tag = uuid.uuid4().hex[:6]
        self.hub = f"sf{tag}-hub"
        self.ns = {n: f"sf{tag}-{k}" for k, n in enumerate(names)}
        self.addr = {n: (f"10.231.{k}.1", f"10.231.{k}.2") for k, n in enumerate(names)}
        self._tag = tag
        self.created: list[str] = []

    def create(self) -> None:
        _ip("netns", "add", self.hub)
        self.created.append(self.hub)
        _ip("-n", self.hub, "link", "set", "lo", "up")
        for k, (name, ns) in enumerate(self.ns.items()):
            hub_if, host_if = f"sf{self._tag}h{k}", f"sf{self._tag}p{k}"
            hub_ip, host_ip = self.addr[name]
            _ip("netns", "add", ns)
            self.created.append(ns)
            _ip("link", "add", hub_if, "type", "veth", "peer", "name", host_if)
            _ip("link", "set", hub_if, "netns", self.hub)
            _ip("link", "set", host_if, "netns", ns)
            _ip("-n", self.hub, "addr", "add", f"{hub_ip}/30", "dev", hub_if)
            _ip("-n", self.hub, "link", "set", hub_if, "up")
            _ip("-n", ns, "addr", "add", f"{host_ip}/30", "dev", host_if)
            _ip("-n", ns, "link", "set", host_if, "up")
            _ip("-n", ns, "link", "set", "lo", "up")

    def delete(self) -> None:
        for ns in reversed(self.created):  # deleting a namespace removes its veth ends
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=10)

    def router(self, name: str) -> str:
        return f"tcp/{self.addr[name][0]}:{PORT}"


def _can_use_namespaces() -> str | None:
    if os.geteuid() != 0:
        return "network namespaces need root (CI runs as root)"
    if shutil.which("ip") is None:
        return "the `ip` tool (iproute2) is not installed"
    probe = f"sfprobe-{uuid.uuid4().hex[:6]}"
    r = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    if r.returncode != 0:
        return f"cannot create a network namespace here: {r.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", probe], capture_output=True)
    return None


@pytest.fixture(params=CASES, ids=lambda c: "secure" if c.secure else "open")
def case(request) -> Case:
    return request.param


def _own_secrets(scn_dir: Path, process: str, host_dir: Path) -> Path:
    """A folder holding only ``process``'s files (the router's: also its dictionary)."""
    names = [process_file(Path(), process)]
    if process == ROUTER:
        names.append(Path(DICTIONARY_FILE))
    for name in names:
        (host_dir / name).parent.mkdir(mode=0o700, parents=True, exist_ok=True)
        shutil.copy2(scn_dir / name, host_dir / name)
    return host_dir


@pytest.fixture
def hosts(procs, case: Case):
    reason = _can_use_namespaces()
    assert reason is None, f"multi-host tests need network namespaces: {reason}"
    scn = load_scenario(resolve_scenario(case.scenario))
    h = Hosts(["world", *scn.robots])
    try:
        h.create()
        yield h
    finally:
        procs.cleanup()  # no process may outlive its namespace
        h.delete()


def test_formation_settles_across_namespaces(
    procs,
    hosts: Hosts,
    case: Case,
    tmp_path: Path,
) -> None:
    scn = load_scenario(resolve_scenario(case.scenario))
    if case.secure:
        write_secrets(scn, tmp_path / "secrets")

    def in_ns(name: str | None, process: str, *args: str) -> subprocess.Popen:
        ns = hosts.hub if name is None else hosts.ns[name]
        if case.secure:
            own = _own_secrets(tmp_path / "secrets", process, tmp_path / "hosts" / ns)
            args = (*args, "--secrets", str(own))
        return procs.start(["ip", "netns", "exec", ns, *synform(*args)])

    listen = [a for n in hosts.ns for a in ("--listen", hosts.router(n))]
    emulator = in_ns(None, ROUTER, "emulator", "--scenario", case.scenario,
                     "--set", f"duration_s={case.duration_s}", *listen)  # fmt: skip
    metrics = tmp_path / "m.json"
    world = in_ns("world", "world", "world", "--connect", hosts.router("world"),
                  "--json", str(metrics))  # fmt: skip
    agents = [
        in_ns(rid, agent_process(rid), "agent", "--robot", rid, "--connect", hosts.router(rid))
        for rid in scn.robots
    ]
    _, err = world.communicate(timeout=case.duration_s + 90)
    assert world.returncode == 0, err
    m = json.loads(metrics.read_text())
    assert m["shell"] == "up" and m["all_settled"], (run_verdict(m), m["robots"])
    synced = [r for r, robot in scn.robots.items() if robot.leader and robot.delay_mode != "none"]
    assert all(m["robots"][r]["sync_time_s"] is not None for r in synced), m["robots"]
    running = [*agents, emulator]
    net_ns = {os.readlink(f"/proc/{p.pid}/ns/net") for p in running}
    assert len(net_ns) == len(running)  # each in a network namespace of its own ...
    assert os.readlink("/proc/self/ns/net") not in net_ns  # ... none of them the test's
    for stage in (agents, [emulator]):  # up's teardown order: the router last
        for p in stage:
            p.send_signal(signal.SIGTERM)
        for p in stage:
            assert p.wait(timeout=15) == 0  # stopped by SIGTERM, cleanly: no SIGKILL needed
    assert procs.leftovers() == []
    if case.secure:  # so the world and every agent logged in, each as itself
        assert "credentials and ACL from" in emulator.stderr.read()
