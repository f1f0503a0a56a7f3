"""The emulator router as a real process: relays every link byte for byte, never decodes,
subscribes only the senders of its links, serves the scenario, and stops cleanly."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
from runtime_procs import synform, wait_until

from synform import wire
from synform.messages import StateMsg
from synform.runtime.connect import fetch_scenario
from synform.runtime.transport import Bus, free_endpoint
from synform.scenario.loading import load_scenario

LIGHT = True  # a router and a process or two, no fleet: no lane (conftest)

SCENARIO = """
name = "relay"
[network]
dmin_s = 0.0
dmax_s = 0.05
delay = { dist = "constant", delay_s = 0.05 }
[robots.leader]
reference = { v_mps = 1.0, w_radps = 0.0 }
[robots.f1]
pose = { x_m = -1.0 }
leader = "leader"
rho_m = 1.0
phi_deg = 0.0
[robots.f2]
pose = { x_m = -2.0 }
leader = "f1"
rho_m = 1.0
phi_deg = 0.0
"""


def _collect(bus: Bus, key: str) -> tuple[list[tuple[str, bytes]], threading.Condition]:
    got: list[tuple[str, bytes]] = []
    cond = threading.Condition()

    def on(k: str, p: bytes) -> None:
        with cond:
            got.append((k, p))
            cond.notify_all()

    bus.subscribe(key, on)
    return got, cond


def test_emulator_relays_links_byte_for_byte(procs, tmp_path: Path) -> None:
    path = tmp_path / "relay.toml"
    path.write_text(SCENARIO)
    ep = free_endpoint()
    em = procs.start(synform("emulator", "--scenario", str(path), "--listen", ep))
    with Bus.client([ep], timeout_s=20.0) as bus:
        scn, pid = fetch_scenario(bus, "demo", timeout_s=20.0)
        assert scn == load_scenario(path) and pid == em.pid
        got, cond = _collect(bus, "synform/demo/rx/**")
        tx_leader = bus.publisher(wire.key_tx("demo", "leader"))
        tx_f1 = bus.publisher(wire.key_tx("demo", "f1"))
        tx_f2 = bus.publisher(wire.key_tx("demo", "f2"))  # a leaf: no link carries it
        tx_ghost = bus.publisher(wire.key_tx("demo", "ghost"))
        time.sleep(0.3)  # let the subscriptions reach the router
        wait_until(lambda: tx_leader.has_subscribers() and tx_f1.has_subscribers(), "tx subs")
        # Declared by the router in the same round: nobody subscribes a leaf's or a stranger's.
        assert not tx_f2.has_subscribers() and not tx_ghost.has_subscribers()
        tx_f2.put(b"from a leaf")
        state = wire.encode_state(StateMsg("leader", 1, 0, 0.0, 0.1, np.zeros((3, 5))))
        garbage = [os.urandom(n) for n in (1, 17, 300)] + [b"\xc1" * 10, state]
        for p in garbage:
            tx_leader.put(p)
        tx_f1.put(b"from f1")
        tx_ghost.put(b"nobody's link")
        with cond:
            assert cond.wait_for(lambda: len(got) >= len(garbage) + 1, timeout=10.0)
        time.sleep(0.2)  # anything more would be a wrong relay
    by_key: dict[str, list[bytes]] = {}
    for k, p in got:
        by_key.setdefault(k, []).append(p)
    assert by_key == {
        "synform/demo/rx/f1/leader": garbage,  # same bytes, same order (constant delay)
        "synform/demo/rx/f2/f1": [b"from f1"],
    }
    em.send_signal(signal.SIGTERM)
    _, err = em.communicate(timeout=10)
    assert em.returncode == 0, err
    assert "'leader->f1': {'sent': 5" in err and "'delivered': 5" in err
    assert "Traceback" not in err


def test_emulator_refuses_a_bad_scenario_in_one_line(procs, tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(SCENARIO.replace("delay_s = 0.05", "delay_s = -1"))
    em = procs.start(synform("emulator", "--scenario", str(path), "--listen", free_endpoint()))
    _, err = em.communicate(timeout=30)
    assert em.returncode == 2
    assert "network.delay" in err and len(err.strip().splitlines()) == 1
