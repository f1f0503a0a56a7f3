"""Multi-host with two emulator routers: five network namespaces on one bridged LAN (a
namespace this test creates and deletes) -- two router hosts, each running one shard of
the mesh, and three hosts for the world and the agents, the robots dealt round-robin over
them. Each agent connects to its own shard's router (``synform.assembly.shards``), the
world to shard 1's; in the secured variant each host holds only its own processes'
credentials files, as a real host would. The formation settles like on one router."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import uuid
from pathlib import Path

import pytest
from runtime_procs import synform
from test_runtime_multihost import _can_use_namespaces, _ip, _own_secrets

from synform.assembly.shards import robot_shards
from synform.scenario.loading import load_scenario, resolve_scenario
from synform.security.acl import ROUTER, agent_process
from synform.security.credentials import write_secrets

pytestmark = pytest.mark.realtime
LONG_RUN_S = 35  # about how long this module runs: the longest start first (conftest)

PORT = 7447
SCENARIO, DURATION_S = "paper_4_1_line", 14.0  # settles at 8.5 s in the sim shell
HOSTS = ["r1", "r2", "h1", "h2", "h3"]


class Lan:
    """One namespace per host, each with a veth into a bridge in a namespace of its own."""

    def __init__(self) -> None:
        tag = uuid.uuid4().hex[:6]
        self.switch = f"sf{tag}-lan"
        self.ns = {h: f"sf{tag}-{h}" for h in HOSTS}
        self.addr = {h: f"10.232.0.{k + 1}" for k, h in enumerate(HOSTS)}
        self._tag = tag
        self.created: list[str] = []

    def create(self) -> None:
        _ip("netns", "add", self.switch)
        self.created.append(self.switch)
        _ip("-n", self.switch, "link", "add", "br0", "type", "bridge")
        _ip("-n", self.switch, "link", "set", "br0", "up")
        for k, (host, ns) in enumerate(self.ns.items()):
            port, nic = f"sf{self._tag}s{k}", f"sf{self._tag}n{k}"
            _ip("netns", "add", ns)
            self.created.append(ns)
            _ip("link", "add", port, "type", "veth", "peer", "name", nic)
            _ip("link", "set", port, "netns", self.switch)
            _ip("link", "set", nic, "netns", ns)
            _ip("-n", self.switch, "link", "set", port, "master", "br0")
            _ip("-n", self.switch, "link", "set", port, "up")
            _ip("-n", ns, "addr", "add", f"{self.addr[host]}/24", "dev", nic)
            _ip("-n", ns, "link", "set", nic, "up")
            _ip("-n", ns, "link", "set", "lo", "up")

    def delete(self) -> None:
        for ns in reversed(self.created):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=10)

    def router(self, host: str) -> str:
        return f"tcp/{self.addr[host]}:{PORT}"


@pytest.fixture
def lan(procs):
    reason = _can_use_namespaces()
    assert reason is None, f"multi-host tests need network namespaces: {reason}"
    net = Lan()
    try:
        net.create()
        yield net
    finally:
        procs.cleanup()  # no process may outlive its namespace
        net.delete()


@pytest.mark.parametrize("secure", [False, True], ids=["open", "secure"])
def test_two_shards_on_two_hosts_serve_agents_on_three(
    procs, lan: Lan, secure: bool, tmp_path: Path
) -> None:
    scn = load_scenario(resolve_scenario(SCENARIO))
    if secure:
        write_secrets(scn, tmp_path / "secrets")

    def on(host: str, process: str, *args: str) -> subprocess.Popen:
        ns = lan.ns[host]
        if secure:
            own = _own_secrets(tmp_path / "secrets", process, tmp_path / "hosts" / ns)
            args = (*args, "--secrets", str(own))
        return procs.start(["ip", "netns", "exec", ns, *synform(*args)])

    routers = {1: "r1", 2: "r2"}
    shards = [
        on(host, ROUTER, "emulator", "--scenario", SCENARIO, "--set", f"duration_s={DURATION_S}",
           "--listen", lan.router(host), "--shard", f"{i}/2",
           *(("--peer", lan.router(routers[1])) if i == 2 else ()))
        for i, host in routers.items()
    ]  # fmt: skip
    metrics = tmp_path / "m.json"
    world = on("h1", "world", "world", "--connect", lan.router("r1"), "--json", str(metrics))
    shard_of = robot_shards(scn, 2)
    assert set(shard_of.values()) == {1, 2}  # links cross the mesh
    agents = [
        on(f"h{1 + k % 3}", agent_process(rid), "agent", "--robot", rid,
           "--connect", lan.router(routers[shard_of[rid]]))
        for k, rid in enumerate(scn.robots)
    ]  # fmt: skip
    _, err = world.communicate(timeout=DURATION_S + 90)
    assert world.returncode == 0, err
    m = json.loads(metrics.read_text())
    assert m["all_settled"], m["robots"]
    assert sorted(m["links"]) == sorted(f"{s}->{r}" for s, r in scn.links)
    assert all(st["delivered"] > 0 for st in m["links"].values()), m["links"]
    assert sorted(m["runtime"]["emulator"]["shards"]) == ["1/2", "2/2"]
    running = [*shards, *agents]
    hosts_used = {os.readlink(f"/proc/{p.pid}/ns/net") for p in running}
    assert len(hosts_used) == 5  # two router hosts, the agents over three
    for stage in (agents, shards):  # up's teardown order: the routers last
        for p in stage:
            p.send_signal(signal.SIGTERM)
        for p in stage:
            assert p.wait(timeout=15) == 0
    assert procs.leftovers() == []
    if secure:
        for p in shards:
            assert "credentials and ACL from" in p.stderr.read()
