"""The runtime's payloads (docs/protocol.md): round trips, and hostile input is refused."""

from __future__ import annotations

import contextlib
import math

import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from synform import wire
from synform.messages import CommandMsg, PoseMsg, Sensed, Telemetry
from synform.scenario.loading import load_scenario, resolve_scenario, scenario_from_dict

TEL = Telemetry(
    robot="f1",
    epoch=7,
    step=12,
    pid=4242,
    t_local_s=3.25,
    action="control",
    status="fresh",
    error=(0.1, -0.2, 0.05),
    command=(1.2, -0.3),
    seq_used=2,
    ahead_steps=10.0,
    idx=3,
    syn_point=True,
    solve_ms=0.31,
    jitter_ms=0.004,
    pose_rtt_ms=0.5,
    tick_ms=1.4,
    deadline_misses=0,
    skipped_ticks=0,
    counters={"received": 11, "syn_points": 1},
    cpu_s=1.5,
    rss_mb=78.0,
)


def _pack(obj: object) -> bytes:
    return msgpack.packb(obj, use_bin_type=True)


def test_every_payload_round_trips() -> None:
    cmd = CommandMsg("leader", 1, 5, 1.5, 0.1)
    assert wire.decode_cmd(wire.encode_cmd(cmd)) == cmd
    pose = PoseMsg("f2", 1.0, -2.0, 0.5, 12.3)
    assert wire.decode_pose(wire.encode_pose(pose)) == pose
    scan = PoseMsg("f2", 1.0, -2.0, 0.5, 12.3, (Sensed(3.0, 1.0, 0.5), Sensed(0, 1, 0.2, 1, -1)))
    assert wire.decode_pose(wire.encode_pose(scan)) == scan
    asking = CommandMsg("leader", 1, 5, 1.5, 0.1, next_in_s=0.098)
    assert wire.decode_cmd(wire.encode_cmd(asking)) == asking
    ahead = PoseMsg("f2", 1.0, -2.0, 0.5, 12.3, step=6)
    assert wire.decode_pose(wire.encode_pose(ahead)) == ahead
    both = PoseMsg("f2", 1.0, -2.0, 0.5, 12.3, (Sensed(3.0, 1.0, 0.5),), step=6)
    assert wire.decode_pose(wire.encode_pose(both)) == both
    moving = PoseMsg("f2", 1.0, -2.0, 0.5, 12.3, step=6, velocity=(0.8, -0.25))
    assert wire.decode_pose(wire.encode_pose(moving)) == moving
    assert wire.decode_telemetry(wire.encode_telemetry(TEL)) == TEL


def _fields(t: Telemetry) -> dict:
    return {f: getattr(t, f) for f in t.__slots__}


def test_telemetry_without_leader_state_round_trips() -> None:
    bare = Telemetry(
        **{
            **_fields(TEL),
            "action": "no_pose",
            "status": "",
            "error": None,
            "seq_used": None,
            "ahead_steps": None,
            "idx": None,
            "solve_ms": None,
            "pose_rtt_ms": None,
        }
    )
    assert wire.decode_telemetry(wire.encode_telemetry(bare)) == bare


def test_scenario_travels_whole() -> None:
    scn = load_scenario(resolve_scenario("paper_4_3"))
    raw, pid = wire.decode_scenario(wire.encode_scenario(scn.model_dump(mode="json"), 99))
    assert pid == 99
    assert scenario_from_dict(raw) == scn


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"robot": "a", "epoch": 0, "step": 1, "vel": math.nan, "omega": 0.0}, "vel"),
        ({"robot": "a", "epoch": 0, "step": 1, "vel": 1e9, "omega": 0.0}, "vel"),
        ({"robot": "a", "epoch": 0, "step": -1, "vel": 0.0, "omega": 0.0}, "step"),
        ({"robot": "a", "epoch": 0, "step": True, "vel": 0.0, "omega": 0.0}, "step"),
        ({"robot": "", "epoch": 0, "step": 1, "vel": 0.0, "omega": 0.0}, "robot"),
        ({"robot": "a", "epoch": 0, "step": 1, "vel": "1", "omega": 0.0}, "vel"),
        (
            {"robot": "a", "epoch": 0, "step": 1, "vel": 0.0, "omega": 0.0, "next_in": -0.1},
            "next_in",
        ),
        (
            {"robot": "a", "epoch": 0, "step": 1, "vel": 0.0, "omega": 0.0, "next_in": math.inf},
            "next_in",
        ),
    ],
)
def test_bad_commands_are_refused_naming_the_field(body: dict, field: str) -> None:
    with pytest.raises(wire.WireError, match=f"^{field}:"):
        wire.decode_cmd(_pack({"v": 1, "kind": "cmd", **body}))


@pytest.mark.parametrize(
    ("sensed", "field"),
    [
        ([[0.0, 0.0, -0.1, 0.0, 0.0]], "sensed.0.radius"),
        ([[0.0, math.nan, 0.1, 0.0, 0.0]], "sensed.0.y"),
        ([[0.0, 0.0, 0.1, 0.0]], "sensed.0"),
        ([[0.0, 0.0, 0.1, 0.0, 0.0]] * 65, "sensed"),
        ("scan", "sensed"),
    ],
)
def test_bad_sensor_rows_are_refused_naming_the_field(sensed: object, field: str) -> None:
    body = {"robot": "a", "x": 0.0, "y": 0.0, "theta": 0.0, "t": 0.0, "sensed": sensed}
    with pytest.raises(wire.WireError, match=f"^{field}[.:]"):
        wire.decode_pose(_pack({"v": 1, "kind": "pose", **body}))


POSE = {"robot": "a", "x": 0.0, "y": 0.0, "theta": 0.0, "t": 0.0}


def test_a_pose_without_velocity_decodes_as_before() -> None:
    """Payloads of worlds that send no velocity (older ones, the periodic publications)."""
    assert wire.decode_pose(_pack({"v": 1, "kind": "pose", **POSE})).velocity is None
    nils = {**POSE, "vel": None, "omega": None}
    assert wire.decode_pose(_pack({"v": 1, "kind": "pose", **nils})).velocity is None
    # The world's pose publications send none: only replies and poses delivered ahead.
    obj = msgpack.unpackb(wire.encode_pose(PoseMsg("a", 0.0, 0.0, 0.0, 0.0)))
    assert "vel" not in obj and "omega" not in obj


@pytest.mark.parametrize(
    ("velocity", "field"),
    [
        ({"vel": math.nan, "omega": 0.0}, "vel"),
        ({"vel": 0.0, "omega": math.inf}, "omega"),
        ({"vel": 1e9, "omega": 0.0}, "vel"),
        ({"vel": 0.0, "omega": -1001.0}, "omega"),
        ({"vel": "1", "omega": 0.0}, "vel"),
        ({"vel": True, "omega": 0.0}, "vel"),
        ({"vel": 1.0}, "vel"),  # half a pair
        ({"vel": None, "omega": 0.5}, "vel"),
    ],
)
def test_bad_velocities_are_refused_naming_the_field(velocity: dict, field: str) -> None:
    with pytest.raises(wire.WireError, match=f"^{field}:"):
        wire.decode_pose(_pack({"v": 1, "kind": "pose", **POSE, **velocity}))


def test_wrong_kind_or_version_is_refused() -> None:
    good = wire.encode_pose(PoseMsg("a", 0.0, 0.0, 0.0, 0.0))
    with pytest.raises(wire.WireError, match=r"^kind:"):
        wire.decode_cmd(good)
    obj = msgpack.unpackb(good)
    obj["v"] = 2
    with pytest.raises(wire.WireError, match=r"^v:"):
        wire.decode_pose(_pack(obj))


def test_half_an_error_is_refused() -> None:
    obj = msgpack.unpackb(wire.encode_telemetry(TEL))
    obj["e_y"] = None
    with pytest.raises(wire.WireError, match=r"^e_x:"):
        wire.decode_telemetry(_pack(obj))


DECODERS = (
    wire.decode_cmd,
    wire.decode_pose,
    wire.decode_telemetry,
    wire.decode_scenario,
    wire.decode_emulator_stats,
    wire.decode_state,
)
_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**63), 2**64 - 1) | st.floats() | st.text(max_size=8)
    | st.binary(max_size=16),
    lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=8), c, max_size=4),
    max_leaves=12,
)  # fmt: skip


@settings(max_examples=200, deadline=None)
@given(kind=st.sampled_from(["cmd", "pose", "telemetry", "scenario", "emulator_stats", "state"]),
       body=st.dictionaries(st.text(max_size=12), _values, max_size=8))  # fmt: skip
def test_any_map_decodes_or_raises_wire_error(kind: str, body: dict) -> None:
    payload = _pack({**body, "v": 1, "kind": kind})
    for decode in DECODERS:
        with contextlib.suppress(wire.WireError):
            decode(payload)


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=256))
def test_any_bytes_decode_or_raise_wire_error(payload: bytes) -> None:
    for decode in DECODERS:
        with contextlib.suppress(wire.WireError):
            decode(payload)
