"""Two emulator routers in a mesh (``synform emulator --shard I/N --peer EP``): a link whose
sender is connected to one shard and whose receiver to the other is delayed exactly once, by
the receiver's shard, with the link's seeded delay draws; every copy arrives once and
byte-identical wherever it is subscribed; stats and faults answer from every shard.

It waits for conditions (both shards answering, every copy the model says must arrive),
never for a time."""

from __future__ import annotations

import json
import os
import re
import threading
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from link_helpers import due_times
from runtime_procs import put_paced, synform
from scipy import stats as sps

from synform import assembly, wire
from synform.assembly.shards import ShardError, owned_links, parse_shard, robot_shards
from synform.runtime.transport import Bus, free_endpoint, free_endpoints
from synform.scenario.loading import load_scenario
from synform.security.credentials import load_overlay, write_secrets

N = 300
WAIT_S = 60.0
SEND_EVERY_S = 0.002
MIN_S, MAX_S = 0.02, 0.1
SCENARIO = f"""
name = "mesh"
seed = 7
[network]
dmin_s = 0.0
dmax_s = {MAX_S}
delay = {{ dist = "uniform", min_s = {MIN_S}, max_s = {MAX_S} }}
[robots.leader]
reference = {{ v_mps = 1.0, w_radps = 0.0 }}
[robots.f1]
pose = {{ x_m = -1.0 }}
leader = "leader"
rho_m = 1.0
phi_deg = 0.0
[robots.f2]
pose = {{ x_m = -2.0 }}
leader = "f1"
rho_m = 1.0
phi_deg = 0.0
[robots.f3]
pose = {{ x_m = -3.0 }}
leader = "f2"
rho_m = 1.0
phi_deg = 0.0
"""


def _shards(procs, path: Path, secrets: Path | None = None) -> list[str]:
    eps = free_endpoints(2)
    login = [] if secrets is None else ["--secrets", str(secrets)]
    for i, ep in enumerate(eps):
        peers = ["--peer", eps[0]] if i else []  # shard 2 dials shard 1 (docs/network.md)
        args = ["--scenario", str(path), "--listen", ep, "--shard", f"{i + 1}/2", *peers]
        procs.start(synform("emulator", *args, *login))
    return eps


def _wait_for_shards(bus: Bus, n: int) -> list[dict]:
    """Until ``n`` shards answer a stats query (also a barrier for this session's
    declarations, as in ``runtime_procs.wait_for_emulator``); their stats."""
    deadline = time.monotonic() + WAIT_S
    while True:
        replies = bus.get(wire.key_emulator_stats("demo"), 1.0)
        if len(replies) >= n:
            return sorted((wire.decode_emulator_stats(p) for _, p in replies), key=str)
        assert time.monotonic() < deadline, f"{len(replies)} of {n} shards answered"


def test_assignment_is_by_receiver_in_depth_first_blocks(tmp_path: Path) -> None:
    path = tmp_path / "mesh.toml"
    path.write_text(SCENARIO)
    scn = load_scenario(path)
    assert robot_shards(scn, 2) == {"leader": 1, "f1": 1, "f2": 2, "f3": 2}
    assert owned_links(scn, 1, 2) == [("leader", "f1")]
    assert owned_links(scn, 2, 2) == [("f1", "f2"), ("f2", "f3")]
    every = [link for i in (1, 2, 3) for link in owned_links(scn, i, 3)]
    assert sorted(every) == sorted(scn.links)  # each link owned exactly once


def test_a_link_across_the_mesh_is_delayed_once(procs, tmp_path: Path) -> None:
    """f1 publishes at shard 1; f1->f2 is owned by shard 2 (f2's shard). Subscribers of
    ``rx/f2/f1`` at both shards (the receiver's, and a monitor's at the sender's) get each
    payload exactly once, byte-identical, never before the delay the seeded model draws
    for it. The draws are the link's distribution: by the Dvoretzky-Kiefer-Wolfowitz
    inequality, P(sup |F_N - F| > eps) <= 2 exp(-2 N eps^2), which is 1e-4 for
    eps = sqrt(ln(2e4) / (2 N)) = 0.128 at N = 300 (the seed is fixed, so the check is
    deterministic). A second shard relaying the link would show as a second copy."""
    path = tmp_path / "mesh.toml"
    path.write_text(SCENARIO)
    scn = load_scenario(path)
    rng = np.random.default_rng(3)
    payloads = [k.to_bytes(4, "little") + os.urandom(int(rng.integers(1, 200))) for k in range(N)]
    eps = _shards(procs, path)
    got: dict[str, list[tuple[float, str, bytes]]] = {"at1": [], "at2": []}
    lock = threading.Lock()

    def on(where: str):
        def cb(key: str, payload: bytes) -> None:
            now = time.monotonic()
            with lock:
                got[where].append((now, key, payload))

        return cb

    sent_at: list[float] = []
    with Bus.client([eps[0]], WAIT_S) as at1, Bus.client([eps[1]], WAIT_S) as at2:
        at1.subscribe("synform/demo/rx/**", on("at1"))
        at2.subscribe("synform/demo/rx/**", on("at2"))
        pub = at1.publisher(wire.key_tx("demo", "f1"))
        _wait_for_shards(at2, 2)
        before = _wait_for_shards(at1, 2)
        assert [s["shard"] for s in before] == ["1/2", "2/2"]
        assert [sorted(s["links"]) for s in before] == [["leader->f1"], ["f1->f2", "f2->f3"]]
        sent_at += put_paced(pub, payloads, SEND_EVERY_S)
        deadline = time.monotonic() + WAIT_S
        while any(len(g) < N for g in got.values()) and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(2 * MAX_S)  # a second copy would come within the delay bound
        after = {s["shard"]: s for s in _wait_for_shards(at1, 2)}
    for where, copies in got.items():
        assert {k for _, k, _ in copies} == {"synform/demo/rx/f2/f1"}, where
        assert Counter(p for _, _, p in copies) == Counter(payloads), where  # once, same bytes
    link = assembly.build_links(scn, scn.seed)[("f1", "f2")]
    due = due_times(link, sent_at, payloads)
    drawn = [due[p] - s for s, p in zip(sent_at, payloads, strict=True)]
    dist = sps.uniform(loc=MIN_S, scale=MAX_S - MIN_S)
    assert sps.kstest(drawn, dist.cdf).statistic < np.sqrt(np.log(2e4) / (2 * N))
    for where, copies in got.items():
        assert [p for t, _, p in copies if t < due[p] - 1e-3] == [], where
    assert after["2/2"]["links"]["f1->f2"]["delivered"] == N
    assert after["2/2"]["relay"]["f1->f2"] == {"relayed": N, "refused": 0}
    merged = wire.merge_emulator_stats(after)
    assert sorted(merged["links"]) == ["f1->f2", "f2->f3", "leader->f1"]
    assert sorted(merged["shards"]) == ["1/2", "2/2"]


def test_a_secured_mesh_relays_across_shards_and_drops_forgeries(procs, tmp_path: Path) -> None:
    """With ``--secrets`` the shards log in to each other (user ``emulator``, the ACL's peer
    rule) and each enforces the ACL on its own clients: f1's messages at shard 1 reach f2
    at shard 2 through shard 2's link; f2 forging f1's ``tx`` at shard 2, and f1 putting
    on ``rx/f2/f1`` at shard 1 (skipping the delay), deliver nothing. The forgeries are
    put first; after the last genuine copy, twice the delay bound is left for a wrong one."""
    path = tmp_path / "mesh.toml"
    path.write_text(SCENARIO)
    scn = load_scenario(path)
    secrets = tmp_path / "secrets"
    write_secrets(scn, secrets)
    eps = _shards(procs, path, secrets)
    got: list[tuple[str, bytes]] = []
    lock = threading.Lock()

    def on(key: str, payload: bytes) -> None:
        with lock:
            got.append((key, payload))

    f1_login, f2_login = (load_overlay(secrets, f"agent/{r}") for r in ("f1", "f2"))
    with (
        Bus.client([eps[0]], WAIT_S, overlay=f1_login) as f1,
        Bus.client([eps[1]], WAIT_S, overlay=f2_login) as f2,
    ):
        f2.subscribe("synform/demo/rx/f2/**", on)
        tx_f1, forged_rx = (
            f1.publisher(wire.key_tx("demo", "f1")),
            f1.publisher(wire.key_rx("demo", "f2", "f1")),
        )
        forged_tx = f2.publisher(wire.key_tx("demo", "f1"))
        deadline = time.monotonic() + WAIT_S
        while not got:  # the shards are up, meshed and hold f2's subscription
            assert time.monotonic() < deadline, "nothing crossed the secured mesh"
            tx_f1.put(b"probe")
            time.sleep(0.05)
        forged_tx.put(b"forged tx")
        forged_rx.put(b"forged rx")
        for k in range(20):
            tx_f1.put(b"genuine %d" % k)
        while len([p for _, p in got if p.startswith(b"genuine")]) < 20:
            assert time.monotonic() < deadline, got
            time.sleep(0.05)
        time.sleep(2 * MAX_S)
    assert {k for k, _ in got} == {"synform/demo/rx/f2/f1"}
    genuine = Counter(p for _, p in got if p.startswith(b"genuine"))
    assert genuine == Counter(b"genuine %d" % k for k in range(20))  # once each
    assert [p for _, p in got if p.startswith(b"forged")] == []


def test_a_fault_command_reaches_every_shard(procs, tmp_path: Path) -> None:
    path = tmp_path / "mesh.toml"
    path.write_text(SCENARIO)
    eps = _shards(procs, path)
    with Bus.client([eps[0]], WAIT_S) as bus:
        _wait_for_shards(bus, 2)
    fault = procs.start(synform("fault", "--connect", eps[1], "--json", "set", "*", "loss=1"))
    out, err = fault.communicate(timeout=WAIT_S)
    assert fault.returncode == 0, err
    show = procs.start(synform("fault", "--connect", eps[0], "--json", "show"))
    out, err = show.communicate(timeout=WAIT_S)
    assert show.returncode == 0, err
    shown = json.loads(out)
    assert sorted(shown["links"]) == ["f1->f2", "f2->f3", "leader->f1"]  # from both shards
    assert all("loss" in d["overrides"] for d in shown["links"].values())


@pytest.mark.parametrize("shard", ["0/2", "3/2", "2", "a/b", "1/0", "-1/2", "1/2/3"])
def test_parse_shard_names_the_bad_value(shard: str) -> None:
    with pytest.raises(ShardError, match=f"--shard '{re.escape(shard)}': expected"):
        parse_shard(shard)
    assert parse_shard("2/3") == (2, 3)


def test_a_bad_shard_is_refused_in_one_line(procs) -> None:
    em = procs.start(synform("emulator", "--shard", "3/2", "--listen", free_endpoint()))
    _, err = em.communicate(timeout=WAIT_S)
    assert em.returncode == 2, err
    assert "--shard '3/2': expected 1 <= I <= N" in err and len(err.strip().splitlines()) == 1
