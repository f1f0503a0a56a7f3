"""Run-time faults on the real emulator process: `synform fault set` changes the traffic a
test client sees from the next message on, `clear` restores it, a refused command changes
nothing, and the stats the emulator publishes count what happened.

Nothing here waits for a fixed time: the tests wait for the emulator to answer, for the
client's subscriptions to deliver, and for message counts (each wait has a deadline far
above what it takes, WAIT_S, and returns as soon as its condition holds)."""

from __future__ import annotations

import contextlib
import json
import subprocess
import threading
import time
from pathlib import Path

import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from runtime_procs import WAIT_S, synform, wait_for_emulator, wait_until
from scenario_text import star_robots

from synform import assembly, wire
from synform.assembly.fault_control import FaultControl
from synform.runtime.transport import Bus, free_endpoint
from synform.scenario.loading import load_scenario, resolve_scenario, scenario_from_dict

LONG_RUN_S = 11  # about how long this module runs: the longest start first (conftest)

PERIOD_S = 0.1
SEND_EVERY_S = 0.01
PHASE_MSGS = 40  # messages sent before, during and after a fault
SCENARIO = f"""
name = "faults"
period_s = {PERIOD_S}
[network]
dmin_s = 0.0
dmax_s = 0.2
delay = {{ dist = "constant", delay_s = 0.02 }}
""" + star_robots("f1", "f2")


class Traffic:
    """A client that sends numbered messages on tx/leader and records what comes back."""

    def __init__(self, bus: Bus) -> None:
        self.sent: list[float] = []  # send time of message k
        self.got: dict[str, list[int]] = {"f1": [], "f2": []}
        self.events: list[dict] = []
        self.stats: list[dict] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        for rcv in self.got:
            bus.subscribe(wire.key_rx("demo", rcv, "leader"), self._on_rx(rcv))
        bus.subscribe(wire.key_emulator_events("demo"), self._on_event)
        bus.subscribe(wire.key_emulator_stats("demo"), self._on_stats)
        self._pub = bus.publisher(wire.key_tx("demo", "leader"))
        self._thread = threading.Thread(target=self._send, daemon=True)

    def _on_rx(self, rcv: str):
        def on(key: str, payload: bytes) -> None:
            with self._lock:
                self.got[rcv].append(int(payload))

        return on

    def _on_event(self, key: str, payload: bytes) -> None:
        self.events.append(wire.decode_fault_event(payload))

    def _on_stats(self, key: str, payload: bytes) -> None:
        self.stats.append(wire.decode_emulator_stats(payload))

    def _send(self) -> None:
        k = 0
        while not self._stop.wait(SEND_EVERY_S):
            self.sent.append(time.monotonic())
            self._pub.put(str(k).encode())
            k += 1

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()

    def sent_between(self, t0: float, t1: float) -> set[int]:
        return {k for k, t in enumerate(self.sent) if t0 <= t < t1}

    def wait_sent(self, n: int) -> None:
        """Until ``n`` more messages have been sent."""
        target = len(self.sent) + n
        wait_until(lambda: len(self.sent) >= target)

    def received(self, rcv: str) -> set[int]:
        with self._lock:
            return set(self.got[rcv])


def fault(ep: str, *args: str, timeout_s: float = WAIT_S) -> subprocess.CompletedProcess:
    return subprocess.run(
        synform("fault", "--connect", ep, "--timeout", str(timeout_s), *args),
        capture_output=True,
        text=True,
        timeout=2 * WAIT_S,
    )


@pytest.fixture
def emulator(procs, tmp_path: Path):
    path = tmp_path / "faults.toml"
    path.write_text(SCENARIO)
    ep = free_endpoint()
    em = procs.start(synform("emulator", "--scenario", str(path), "--listen", ep))
    with Bus.client([ep], timeout_s=WAIT_S) as bus:  # up once it answers its stats key
        wait_for_emulator(bus)
    yield ep
    if em.poll() is None:
        em.terminate()
        em.communicate(timeout=10)


def test_set_changes_traffic_at_once_clear_restores_it_and_stats_count(emulator) -> None:
    ep = emulator
    with Bus.client([ep], timeout_s=WAIT_S) as bus:
        traffic = Traffic(bus)
        traffic.start()
        # From the first message both receivers got on, every subscription delivers.
        wait_until(lambda: traffic.received("f1") and traffic.received("f2"), "delivery")
        first = max(min(traffic.received("f1")), min(traffic.received("f2")))
        traffic.wait_sent(PHASE_MSGS)
        t_cli = time.monotonic()
        res = fault(ep, "set", "leader->f1", "loss=1", "duplicate=0.5")
        t_set = time.monotonic()
        assert res.returncode == 0, res.stderr
        assert "set leader->f1 (leader->f1): loss=bernoulli:1 duplicate=0.5" in res.stdout
        traffic.wait_sent(PHASE_MSGS)
        t_clear_cli = time.monotonic()
        res = fault(ep, "clear", "leader->f1")
        t_clear = time.monotonic()
        assert res.returncode == 0, res.stderr
        traffic.wait_sent(PHASE_MSGS)
        traffic.stop()
        last_k = len(traffic.sent) - 1
        wait_until(lambda: last_k in traffic.received("f2"), "last delivery")
        shown = fault(ep, "--json", "show")

        def settled(stats: dict) -> bool:
            """Every message counted, and every copy the model delivered on leader->f1
            relayed (f1's last copies may still wait out their delay after f2's arrived)."""
            f1 = stats["links"]["leader->f1"]
            return (
                stats["links"]["leader->f2"]["sent"] == len(traffic.sent)
                and stats["relay"]["leader->f1"]["relayed"] == f1["delivered"]
            )

        wait_until(
            lambda: traffic.stats and settled(traffic.stats[-1]),
            "stats of every message and every copy relayed",
        )
    sent = set(range(len(traffic.sent)))
    during = traffic.sent_between(t_set + PERIOD_S, t_clear_cli)
    after = traffic.sent_between(t_clear + PERIOD_S, float("inf"))
    before = traffic.sent_between(0.0, t_cli) - set(range(first))  # before the command
    got_f1, got_f2 = traffic.received("f1"), traffic.received("f2")
    assert len(during) > 20 and len(after) > 20 and len(before) > 20
    assert not during & got_f1  # loss=1 from (at most one period after) the command on
    assert after <= got_f1 and before <= got_f1  # restored by clear, untouched before
    assert len(traffic.got["f1"]) == len(got_f1)  # and the duplication with it
    assert set(range(first, len(sent))) <= got_f2 <= sent  # the other link never changed
    assert len(traffic.got["f2"]) == len(got_f2)  # no duplicates there

    assert [e["event"] for e in traffic.events] == ["fault_set", "fault_clear"]
    assert traffic.events[0]["links"] == ["leader->f1"]
    assert traffic.events[0]["command"] == "set 'leader->f1' loss=1 duplicate=0.5"  # shlex.join

    last = traffic.stats[-1]
    f1, f2 = last["links"]["leader->f1"], last["links"]["leader->f2"]
    assert f1["sent"] == f2["sent"] == len(sent)
    assert f2["delivered"] == len(sent) and f2["dropped"] == 0
    assert f1["dropped_loss"] == len(sent) - len(got_f1) > 0
    assert f1["delivered"] == len(traffic.got["f1"])  # duplication is off again: no copies
    assert f1["sent"] == f1["delivered"] - f1["duplicated"] + f1["dropped"]
    assert last["relay"]["leader->f1"]["relayed"] == f1["delivered"]
    assert last["fault_commands"] == {"applied": 2, "refused": 0}
    assert shown.returncode == 0, shown.stderr
    assert '"overrides": {}' in shown.stdout and '"sent":' in shown.stdout


def test_a_refused_command_changes_nothing_and_says_why(emulator) -> None:
    ep = emulator
    bad = [
        (["set", "leader->f1", "loss=1.5"], "loss"),
        (["set", "leader->f1", "delay=0.5"], "bound"),  # beyond dmax_s = 0.2
        (["set", "leader->f9", "loss=0.1"], "matches no link"),
        (["set", "leader->f1", "loss=0.1", "colour=red"], "no such field"),
    ]
    for args, why in bad:
        res = fault(ep, *args)
        assert res.returncode == 2, (args, res.stdout, res.stderr)
        assert why in res.stderr and len(res.stderr.strip().splitlines()) == 1
        assert "Traceback" not in res.stderr
    res = fault(ep, "--json", "show", "leader->f1")
    assert res.returncode == 0, res.stderr
    assert '"overrides": {}' in res.stdout and '"loss": "off"' in res.stdout
    res = fault(ep, "show")  # the tables
    assert res.returncode == 0 and "link settings" in res.stdout and "link stats" in res.stdout
    with Bus.client([ep], timeout_s=WAIT_S) as bus:
        (_, payload), *_ = bus.get(wire.key_emulator_stats("demo"), timeout_s=WAIT_S)
        assert wire.decode_emulator_stats(payload)["fault_commands"] == {
            "applied": 0,
            "refused": len(bad),
        }
        # A payload that is not a command at all: refused, answered, counted.
        (_, reply), *_ = bus.get(wire.key_emulator_faults("demo"), WAIT_S, payload=b"\x00junk")
        assert not wire.decode_fault_reply(reply)["ok"]


def test_no_emulator_is_exit_1_naming_the_endpoint() -> None:
    ep = free_endpoint()
    res = fault(ep, "show", timeout_s=0.5)
    assert res.returncode == 1 and ep in res.stderr and "Traceback" not in res.stderr


def test_a_scenario_with_fault_layers_means_the_same_after_serving() -> None:
    """Other processes get the scenario as JSON: an unset layer field stays unset (keep),
    it does not become an explicit None (off)."""
    scn = load_scenario(
        resolve_scenario("paper_4_3"),
        [
            'network.links=[{match="leader->f1", loss={model="bernoulli", p=0.1}}]',
            'network.faults=[{match="leader->*", at_s=2, for_s=1, partition=true}]',
        ],
    )
    again = scenario_from_dict(json.loads(json.dumps(scn.model_dump(mode="json"))))
    assert again == scn
    assert again.link_schedule("leader", "f1") == scn.link_schedule("leader", "f1")


_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**63), 2**64 - 1) | st.floats()
    | st.text(max_size=8),
    lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=8), c, max_size=4),
    max_leaves=12,
)  # fmt: skip
FAULT_DECODERS = (wire.decode_fault_command, wire.decode_fault_reply, wire.decode_fault_event)


@settings(max_examples=200, deadline=None)
@given(kind=st.sampled_from(["fault_command", "fault_reply", "fault_event", "emulator_stats"]),
       body=st.dictionaries(st.text(max_size=12), _values, max_size=8))  # fmt: skip
def test_any_fault_payload_decodes_or_raises_wire_error(kind: str, body: dict) -> None:
    payload = msgpack.packb({**body, "v": 1, "kind": kind})
    for decode in (*FAULT_DECODERS, wire.decode_emulator_stats):
        with contextlib.suppress(wire.WireError):
            decode(payload)


def test_replies_and_stats_survive_the_wire() -> None:
    scn = load_scenario(resolve_scenario("paper_4_3"))
    links = assembly.build_links(scn, 1)
    fc = FaultControl(links, scn)
    for k in range(50):
        links[("leader", "f1")].transmit(0.1 * k, b"x" * 40)
    for cmd in ("set leader->* loss=0.2 duplicate=0.1", "show", "clear f1->f3", "set x y", "show"):
        reply = fc.execute(cmd, now_s=3.0)
        assert wire.decode_fault_reply(wire.encode_fault_reply(reply)) == reply
    stats = fc.stats()
    assert stats["leader->f1"]["sent"] == 50
    got = wire.decode_emulator_stats(
        wire.encode_emulator_stats(
            {
                "pid": 1,
                "cpu_s": 0.5,
                "rss_mb": 50.0,
                "t_s": 3.0,
                "links": stats,
                "relay": {n: {"relayed": 0, "refused": 0} for n in stats},
                "unknown_sender": 0,
                "pending": 0,
                "lateness_ms": {"n": 0, "p50": None, "p99": None, "max": None},
                "fault_commands": {"applied": 2, "refused": 1},
            }
        )
    )
    assert got["links"] == stats
