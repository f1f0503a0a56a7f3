"""``synform bench emulator``: how precisely and how fast the emulator delivers.

Two measurements per rate:

* ``scheduler``: :class:`network_emulator.scheduler.DeliveryScheduler` alone in this
  process, fed at the rate with a constant delay; its delivery error (actual minus
  intended time, taken just before ``deliver``) -- the floor of what the router can do.
* ``router``: a real ``synform emulator`` process on loopback with one link
  ``leader -> f1`` of constant delay. This process publishes ``tx/leader`` at the rate
  (each payload carries its send time) and subscribes ``rx/f1/leader``. Reported:
  ``delivery_error_ms`` -- the emulator's own (its publish time minus the message's
  arrival at the router plus the delay, from ``emulator/stats``); ``end_to_end_error_ms``
  -- arrival here minus (send time + delay), which adds both loopback hops; and the
  rates sent and received.

The end-to-end error is also split by send time: the first second (routes being set up:
where most of it was seen) and after it. Beside each router run, ``relay``: the same
sender and receiver through a bare Zenoh relay (``synform.tools.bench.bare_relay``, a
router-mode session republishing each sample from its callback, no synform code, no
delay): the floor of two hops of Zenoh's Python path on this machine.

With ``shards`` = S > 1 the router is a mesh of S ``synform emulator --shard i/S``
processes and the formation a star of S followers, follower ``f<i>`` on shard i (each
link owned by its own shard). ``tx/leader`` is published at shard 1 at rate / S, so the
mesh delivers ``rate`` messages per second in total, each shard rate / S; each ``rx``
is subscribed by its own session at its follower's shard, as an agent would be (shard
i > 1 gets the ``tx`` over one router-to-router hop). ``delivery_error_ms`` is then the
worst shard's, and ``shards`` lists each one's.

Both processes read the same ``CLOCK_MONOTONIC``. The machine is shared: numbers vary.
"""

from __future__ import annotations

import os
import struct
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import IO

from synform import wire
from synform.runtime.connect import fetch_scenario
from synform.runtime.delivery_scheduler import DeliveryScheduler
from synform.runtime.realtime import sleep_until, tune_process
from synform.runtime.transport import Bus, free_endpoints
from synform.tools.bench import bare_relay
from synform.tools.bench.stats import summary_ms

PAYLOAD_BYTES = 200  # about a state message with a short trajectory
SEND_TICK_S = 0.001  # the sender wakes every ms and sends what is due
_HEAD = struct.Struct("<Qd")  # seq, send time (monotonic s)

SCENARIO = """
name = "bench_emulator"
[network]
dmin_s = {delay_s!r}
dmax_s = {delay_s!r}
delay = {{ dist = "constant", delay_s = {delay_s!r} }}
[robots.leader]
reference = {{ v_mps = 1.0, w_radps = 0.0 }}
"""
FOLLOWER = """[robots.f{i}]
pose = {{ x_m = -1.0, y_m = {y_m!r} }}
leader = "leader"
rho_m = 1.0
phi_deg = 0.0
"""


def scenario_text(delay_s: float, followers: int) -> str:
    """A star of ``followers`` on a leader, every link of constant delay ``delay_s``."""
    star = (FOLLOWER.format(i=i, y_m=float(i - 1)) for i in range(1, followers + 1))
    return SCENARIO.format(delay_s=delay_s) + "".join(star)


def _paced(rate_hz: float, duration_s: float, send: Callable[[int, float], None]) -> float:
    """Call ``send(k, ideal send time)`` for k = 0, 1, ... at ``rate_hz`` for
    ``duration_s``; returns the wall time it took."""
    start = time.monotonic()
    total = round(rate_hz * duration_s)
    k = 0
    while k < total:
        now = time.monotonic()
        due = min(total, int((now - start) * rate_hz) + 1)
        while k < due:
            send(k, start + k / rate_hz)
            k += 1
        sleep_until(now + SEND_TICK_S)
    return time.monotonic() - start


def scheduler_run(rate_hz: float, duration_s: float, delay_s: float) -> dict:
    sched = DeliveryScheduler(lambda target, payload: None)
    cpu0_s = time.process_time()
    sched.start()
    try:
        wall_s = _paced(
            rate_hz, duration_s, lambda k, ideal: sched.schedule(ideal + delay_s, None, b"")
        )
        time.sleep(delay_s + 0.1)
    finally:
        sched.stop()
    return {
        "rate_hz": rate_hz,
        "scheduled_per_s": round(rate_hz * duration_s) / wall_s,
        "delivered": sched.delivered,
        "delivery_error_ms": sched.lateness.summary_ms(),
        "cpu_per_s": (time.process_time() - cpu0_s) / wall_s,  # this process, sender included
    }


def _start_shards(path: Path, shards: int, log: IO[str]) -> tuple[list[str], list]:
    """The emulator (or a mesh of ``shards``) on loopback: endpoints and processes."""
    eps = free_endpoints(shards)
    procs = []
    for i, ep in enumerate(eps, start=1):
        cmd = [sys.executable, "-m", "synform", "emulator", "--scenario", str(path), "--listen", ep]
        if shards > 1:
            cmd += ["--shard", f"{i}/{shards}", *(a for e in eps[: i - 1] for a in ("--peer", e))]
        procs.append(subprocess.Popen(cmd, stdout=log, stderr=log))
    return eps, procs


class Arrivals:
    """What a receiving client got, stamped on arrival (Zenoh's callback thread)."""

    def __init__(self) -> None:
        self._got: list[tuple[float, bytes]] = []
        self._lock = threading.Lock()

    def on_rx(self, key: str, payload: bytes) -> None:
        now = time.monotonic()
        with self._lock:
            self._got.append((now, payload))

    def sorted(self) -> list[tuple[float, bytes]]:
        """Every arrival so far, oldest first."""
        with self._lock:
            return sorted(self._got)


def router_run(rate_hz: float, duration_s: float, delay_s: float, shards: int = 1) -> dict:
    arrivals = Arrivals()
    pad = os.urandom(PAYLOAD_BYTES - _HEAD.size)
    fleet = wire.DEFAULT_FLEET
    with tempfile.TemporaryDirectory(prefix="synform-bench-") as tmp:
        path = Path(tmp) / "bench.toml"
        path.write_text(scenario_text(delay_s, shards))
        with (Path(tmp) / "emulator.log").open("w") as log:
            eps, procs = _start_shards(path, shards, log)
            buses: list[Bus] = []
            try:
                for i, ep in enumerate(eps, start=1):  # f<i>'s session at its shard
                    bus = Bus.client([ep], timeout_s=30.0)
                    buses.append(bus)
                    fetch_scenario(bus, fleet, timeout_s=30.0)  # it is up
                    bus.subscribe(wire.key_rx(fleet, f"f{i}", "leader"), arrivals.on_rx)
                pub = buses[0].publisher(wire.key_tx(fleet, "leader"))
                deadline = time.monotonic() + 30.0
                while len(buses[0].get(wire.key_emulator_stats(fleet), 1.0)) < shards:
                    if time.monotonic() > deadline:
                        raise RuntimeError(f"the {shards} emulator shards did not all answer")
                time.sleep(0.3)  # the subscriptions reach the routers

                def send(k: int, ideal: float) -> None:
                    pub.put(_HEAD.pack(k, time.monotonic()) + pad)

                wall_s = _paced(rate_hz / shards, duration_s, send)
                time.sleep(delay_s + 0.5)
                replies = buses[0].get(wire.key_emulator_stats(fleet), 5.0)
                parts = [wire.decode_emulator_stats(payload) for _, payload in replies]
                stats = wire.merge_emulator_stats({p["shard"]: p for p in parts}) if parts else None
            finally:
                for bus in buses:
                    bus.close()
                for proc in procs:
                    proc.terminate()
                for proc in procs:
                    proc.wait(timeout=10)
    rows = arrivals.sorted()
    sent = round(rate_hz / shards * duration_s) * shards  # deliveries due
    out = {
        "rate_hz": rate_hz,
        "shards": shards,
        "sent": sent,
        **_received(rows, sent, wall_s, delay_s),
        "delivery_error_ms": stats["lateness_ms"] if stats else None,
    }
    if stats is not None:
        out["emulator_cpu_s"] = stats["cpu_s"]  # start-up (≈1 s per shard) included
        out["refused"] = sum(r["refused"] for r in stats["relay"].values())
        if shards > 1:
            out["per_shard"] = stats["shards"]
    return out


def _received(rows: list[tuple[float, bytes]], sent: int, wall_s: float, delay_s: float) -> dict:
    """What a client received: counts, rates and its end-to-end error (arrival minus send
    time minus the delay), overall and for messages sent in the first second and after."""
    span_s = rows[-1][0] - rows[0][0] if len(rows) > 1 else 0.0
    sends = [_HEAD.unpack_from(p)[1] for _, p in rows]
    errors_ms = [(t - s - delay_s) * 1e3 for (t, _), s in zip(rows, sends, strict=True)]
    first = min(sends, default=0.0) + 1.0
    parts = {
        "first_second": [e for e, s in zip(errors_ms, sends, strict=True) if s < first],
        "after_first_second": [e for e, s in zip(errors_ms, sends, strict=True) if s >= first],
    }
    return {
        "received": len(rows),
        "sent_per_s": sent / wall_s,
        "received_per_s": (len(rows) - 1) / span_s if span_s > 0 else None,
        "end_to_end_error_ms": summary_ms(errors_ms) if errors_ms else None,
        **{f"end_to_end_error_ms_{k}": summary_ms(v) if v else None for k, v in parts.items()},
    }


def relay_run(rate_hz: float, duration_s: float) -> dict:
    """The same sender and receiver through a bare Zenoh relay (no delay): the floor."""
    arrivals = Arrivals()
    pad = os.urandom(PAYLOAD_BYTES - _HEAD.size)
    fleet = wire.DEFAULT_FLEET
    (ep,) = free_endpoints(1)
    key_in, key_out = wire.key_tx(fleet, "leader"), wire.key_rx(fleet, "f1", "leader")
    cmd = [sys.executable, "-m", "synform.tools.bench.bare_relay", ep, key_in, key_out]
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        if proc.stdout.readline().strip() != bare_relay.READY:
            raise RuntimeError("the bare relay did not start")
        with Bus.client([ep], timeout_s=30.0) as bus:
            bus.subscribe(key_out, arrivals.on_rx)
            pub = bus.publisher(key_in)
            time.sleep(0.3)  # the subscription reaches the relay, as in router_run
            wall_s = _paced(
                rate_hz, duration_s, lambda k, ideal: pub.put(_HEAD.pack(k, time.monotonic()) + pad)
            )
            time.sleep(0.5)
    finally:
        if proc.stdin is not None:
            proc.stdin.close()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    rows = arrivals.sorted()
    sent = round(rate_hz * duration_s)
    return {"rate_hz": rate_hz, "sent": sent, **_received(rows, sent, wall_s, 0.0)}


def run(
    rates_hz: Sequence[float],
    duration_s: float,
    delay_s: float,
    progress: Callable[[str], None] = lambda _: None,
    shards: int = 1,
) -> dict:
    tune_process()  # the scheduler thread inherits the emulator's timer slack
    result: dict = {
        "delay_s": delay_s,
        "duration_s": duration_s,
        "payload_bytes": PAYLOAD_BYTES,
        "shards": shards,
        "cpus": os.cpu_count(),
        "load_avg_1min_before": os.getloadavg()[0],
        "scheduler": [],
        "router": [],
        "relay": [],
    }
    for rate in rates_hz:
        progress(f"scheduler at {rate:g} msg/s")
        result["scheduler"].append(scheduler_run(rate, duration_s, delay_s))
        progress(f"router at {rate:g} msg/s" + (f" over {shards} shards" if shards > 1 else ""))
        result["router"].append(router_run(rate, duration_s, delay_s, shards))
        progress(f"bare relay at {rate:g} msg/s")
        result["relay"].append(relay_run(rate, duration_s))
    result["load_avg_1min_after"] = os.getloadavg()[0]
    return result
