"""The agent process's shell logic without a router: a stand-in bus records what it puts,
and the test hands it the world's poses (docs/protocol.md, "pose")."""

from __future__ import annotations

import time
from typing import Any

import pytest

from synform import assembly, wire
from synform.messages import PoseMsg
from synform.runtime.agent_process import AgentProcess
from synform.scenario.loading import load_scenario, resolve_scenario

TRIO = load_scenario(resolve_scenario("chaos_trio"))  # a 0.5 m/s leader, a·δ = 0.5 m/s


class _Endpoint:
    """A publisher, querier, subscription or inbox that records puts and yields nothing."""

    def __init__(self) -> None:
        self.sent: list[bytes] = []

    def put(self, payload: bytes) -> None:
        self.sent.append(payload)

    def get(self, parameters: str = "") -> list[tuple[str, bytes]]:
        return []

    def drain(self) -> list[tuple[str, bytes]]:
        return []

    def undeclare(self) -> None:
        pass


class FakeBus:
    def __init__(self) -> None:
        self.endpoints: dict[str, _Endpoint] = {}

    def _at(self, key: str, *_: Any, **__: Any) -> _Endpoint:
        return self.endpoints.setdefault(key, _Endpoint())

    querier = publisher = subscribe = inbox = _at

    def token(self, key: str) -> None:
        pass


def _agent(rid: str) -> tuple[AgentProcess, FakeBus]:
    bus = FakeBus()
    proc = AgentProcess(bus, TRIO, rid, assembly.robot_clock(TRIO, rid))  # type: ignore[arg-type]
    return proc, bus


@pytest.mark.parametrize(("velocity", "v_lo", "v_hi"), [((1.5, 0.0), 1.0, 2.0), (None, 0.0, 0.5)])
def test_the_first_instant_controls_from_the_velocity_the_pose_carries(
    velocity: tuple[float, float] | None, v_lo: float, v_hi: float
) -> None:
    """A restarted leader whose robot still rolls at 1.5 m/s: with the pose's velocity its
    first command stays within a·δ = 0.5 m/s of it; a pose without one (an older world)
    leaves it starting from rest."""
    proc, bus = _agent("leader")
    proc._t0 = time.monotonic()
    proc._ahead = (0, PoseMsg("leader", 3.0, 0.0, 0.0, 30.0, step=0, velocity=velocity))
    proc._tick(0, 0.0, 0.0, 0.1)
    (payload,) = bus.endpoints[wire.key_cmd(TRIO.fleet, "leader")].sent
    v = wire.decode_cmd(payload).v_mps
    assert v_lo - 1e-9 <= v <= v_hi + 1e-9
