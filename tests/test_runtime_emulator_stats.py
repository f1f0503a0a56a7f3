"""Statistics of the real emulator process, seeded: delays are the configured
distribution's draws (Kolmogorov–Smirnov), and loss, duplication and corruption are exactly the
pure link model's decisions for the same seed -- same copies, same bit flips, every other
payload byte-identical -- with rates matching their probabilities, and no copy delivered
before its drawn delay.

It waits for conditions (the emulator's answer, which also proves the router holds the
test's subscriptions; then every copy the model says must arrive), never for a time."""

from __future__ import annotations

import os
import threading
import time
from collections import Counter
from pathlib import Path

import numpy as np
from link_helpers import due_times
from runtime_procs import put_paced, synform, wait_for_emulator
from scenario_text import star_robots
from scipy import stats as sps

from synform import assembly, wire
from synform.runtime.transport import Bus, free_endpoint
from synform.scenario.loading import load_scenario

N = 1000
WAIT_S = 60.0
SEND_EVERY_S = 0.002
MAX_DELAY_S = 0.5
SCENARIO = f"""
name = "stats"
seed = 11
[network]
dmin_s = 0.0
dmax_s = {MAX_DELAY_S}
delay = {{ dist = "uniform", min_s = 0.0, max_s = {MAX_DELAY_S} }}
[[network.links]]
match = "leader->f2"
delay = {{ dist = "constant", delay_s = 0.01 }}
loss = {{ model = "bernoulli", p = 0.3 }}
duplicate = 0.1
corrupt = 0.1
""" + star_robots("f1", "f2")


def test_delays_losses_copies_and_bit_flips_are_the_models(procs, tmp_path: Path) -> None:
    path = tmp_path / "stats.toml"
    path.write_text(SCENARIO)
    scn = load_scenario(path)
    rng = np.random.default_rng(5)
    payloads = [k.to_bytes(4, "little") + os.urandom(int(rng.integers(1, 300))) for k in range(N)]
    ep = free_endpoint()
    procs.start(synform("emulator", "--scenario", str(path), "--listen", ep))
    sent_at: list[float] = []
    got: dict[str, list[tuple[float, bytes]]] = {"f1": [], "f2": []}
    lock = threading.Lock()

    def on(rcv: str):
        def cb(key: str, payload: bytes) -> None:
            now = time.monotonic()
            with lock:
                got[rcv].append((now, payload))

        return cb

    # The pure model, same seed, same message order: what the emulator must do.
    links = assembly.build_links(scn, scn.seed)
    want = {
        rcv: Counter(d for p in payloads for _, d in links[("leader", rcv)].transmit(0.0, p))
        for rcv in got
    }
    with Bus.client([ep], timeout_s=WAIT_S) as bus:
        wire_stats = []
        for rcv in got:
            bus.subscribe(wire.key_rx("demo", rcv, "leader"), on(rcv))
        pub = bus.publisher(wire.key_tx("demo", "leader"))
        wait_for_emulator(bus, timeout_s=WAIT_S)
        sent_at += put_paced(pub, payloads, SEND_EVERY_S)
        deadline = time.monotonic() + WAIT_S
        while any(len(got[r]) < want[r].total() for r in got) and time.monotonic() < deadline:
            time.sleep(0.05)
        for _, payload in bus.get(wire.key_emulator_stats("demo"), timeout_s=WAIT_S):
            wire_stats.append(wire.decode_emulator_stats(payload))

    assert Counter(p for _, p in got["f1"]) == want["f1"] == Counter(payloads)  # byte-identical
    assert Counter(p for _, p in got["f2"]) == want["f2"]
    lossy = links[("leader", "f2")].stats
    shown, model = wire_stats[0]["links"]["leader->f2"], lossy.as_dict()
    assert {c: shown[c] for c in wire.LINK_COUNTERS} == {c: model[c] for c in wire.LINK_COUNTERS}
    assert (
        shown["delay_hist"]["bins"] == model["delay_hist"]["bins"] == [[0.01, model["delivered"]]]
    )
    # Rates of the model's decisions (binomial, 4 sigma): loss 0.3, then per survivor
    # duplication 0.1, then per copy corruption 0.1.
    survivors = N - lossy.dropped_loss
    for k, n, p in (
        (lossy.dropped_loss, N, 0.3),
        (lossy.duplicated, survivors, 0.1),
        (lossy.corrupted, lossy.delivered, 0.1),
    ):
        assert abs(k - n * p) <= 4 * np.sqrt(n * p * (1 - p)), (k, n, p)
    flipped = [p for p in want["f2"] if p not in set(payloads)]
    assert len(flipped) == lossy.corrupted > 0

    # Delays of leader->f1: the seeded model's draws are uniform on [0, 0.5] s, and the
    # emulator delivered each copy no earlier than the model does for the same send times
    # (it got each message after we sent it). How much later transport and scheduling make
    # it depends on the machine's load: `synform bench emulator` measures that, not a test.
    f1 = assembly.build_links(scn, scn.seed)[("leader", "f1")]
    due = due_times(f1, sent_at, payloads)
    drawn = [due[p] - s for s, p in zip(sent_at, payloads, strict=True)]
    assert sps.kstest(drawn, sps.uniform(loc=0.0, scale=MAX_DELAY_S).cdf).pvalue > 1e-3
    assert [p for t, p in got["f1"] if t < due[p] - 1e-3] == []
