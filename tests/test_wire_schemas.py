"""The shipped JSON Schemas and the decoders agree: every encoder's output validates, a
payload a schema rejects is one its decoder rejects, and (for payloads without cross-field
rules) a payload the strict schema accepts is one the decoder accepts."""

from __future__ import annotations

import json
import math
import random
import subprocess
import sys
from collections.abc import Callable
from typing import Any

import msgpack
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from jsonschema import Draft202012Validator
from wire_schemas import payload_obj, validator

from synform import assembly, wire
from synform.assembly.fault_control import FaultControl
from synform.messages import PoseMsg, Sensed
from synform.scenario.fields import ScenarioError
from synform.scenario.loading import load_scenario, resolve_scenario, scenario_from_dict
from synform.scenario.schema import Scenario
from synform.wire.garbage import templates
from synform.wire.schemas import load_schema, schema_names

SCN = load_scenario(resolve_scenario("paper_4_2"))


def _fault_replies() -> list[bytes]:
    ctl = FaultControl(assembly.build_links(SCN, 0), SCN)
    lines = ["set * loss=0.1 delay=uniform:0:0.05", "show", "clear", "set nobody loss=0.1", "bogus"]
    return [wire.encode_fault_reply(ctl.execute(line, 1.0)) for line in lines]


def _emulator_stats() -> bytes:
    links = FaultControl(assembly.build_links(SCN, 0), SCN).stats()
    return wire.encode_emulator_stats({
        "pid": 1, "cpu_s": 0.5, "rss_mb": 30.0, "t_s": 2.0, "links": links,
        "relay": {n: {"relayed": 1, "refused": 0} for n in links}, "unknown_sender": 0,
        "pending": 0, "lateness_ms": {"n": 0, "p50": None, "p99": None, "max": None},
        "fault_commands": {"applied": 0, "refused": 0},
    })  # fmt: skip


def _scenario_payload() -> bytes:
    return wire.encode_scenario(SCN.model_dump(mode="json"), 7)


def _decode_scenario(payload: bytes) -> Scenario:
    raw, _ = wire.decode_scenario(payload)
    try:
        return scenario_from_dict(raw)
    except ScenarioError as exc:
        raise wire.WireError(str(exc)) from None


FAULT_EVENT = {"t_s": 1.0, "event": "fault_set", "command": "set * loss=1", "message": "ok",
               "links": ["leader->f1"]}  # fmt: skip
# (schema, decoder, valid payloads)
CASES: list[tuple[str, Callable[[bytes], object], list[bytes]]] = [
    *[
        (name, decode, [payload])
        for name, (decode, payload) in zip(
            ("state", "cmd", "pose", "telemetry", "clock_fault", "chaos_event", "emulator_stats"),
            templates("f1").items(),
            strict=True,
        )
    ],
    ("emulator_stats", wire.decode_emulator_stats, [_emulator_stats()]),
    (
        "pose",
        wire.decode_pose,
        [
            wire.encode_pose(PoseMsg("f1", 1.0, 2.0, 0.5, 3.0, (Sensed(4.0, 5.0, 0.3, 0.1, 0.0),))),
            wire.encode_pose(PoseMsg("f1", 1.0, 2.0, 0.5, 3.0, step=4, velocity=(0.7, -0.2))),
        ],
    ),
    ("scenario", _decode_scenario, [_scenario_payload()]),
    ("fault_command", wire.decode_fault_command, [wire.encode_fault_command("show f1")]),
    ("fault_reply", wire.decode_fault_reply, _fault_replies()),
    (
        "fault_event",
        wire.decode_fault_event,
        [wire.encode_fault_event(FAULT_EVENT)],
    ),
]
# Payloads whose every rule JSON Schema can state (no CRC, no byte length tied to a field).
# The scenario's body is validated by the scenario model, which also coerces (a TOML-like
# lax reading); its schema is the model's own, so only the envelope is mutated here.
DEPTH = {"scenario": 1}
EXACT = {"cmd", "pose", "clock_fault", "chaos_event", "fault_command", "fault_event"}


def test_every_schema_is_valid_and_every_payload_has_one() -> None:
    for name in schema_names():
        Draft202012Validator.check_schema(load_schema(name))
    assert {c[0] for c in CASES} | {"link_stats", "scenario_body"} == set(schema_names())


@pytest.mark.parametrize(("name", "payloads"), [(c[0], c[2]) for c in CASES])
def test_every_encoder_output_validates(name: str, payloads: list[bytes]) -> None:
    for payload in payloads:
        validator(name, strict=True).validate(payload_obj(payload))


def test_the_scenario_body_schema_is_the_models() -> None:
    """The shipped file is generated from the scenario model; regenerate it with
    ``synform protocol schema scenario_body --from-model >
    synform/wire/schemas/scenario_body.json``."""
    out = subprocess.run(
        [sys.executable, "-m", "synform.cli.main", "protocol", "schema", "scenario_body",
         "--from-model"], capture_output=True, text=True, check=True,
    )  # fmt: skip
    assert json.loads(out.stdout) == load_schema("scenario_body")


HOSTILE = st.one_of(
    st.none(), st.booleans(), st.integers(-(2**63), 2**64 - 1), st.floats(allow_nan=True),
    st.sampled_from([math.nan, math.inf, 1.0, 0.5, -1, 2**63, 2**32, 1e13, "", "x" * 100]),
    st.text(max_size=70), st.binary(max_size=50), st.lists(st.integers(-5, 5), max_size=3),
    st.dictionaries(st.text(max_size=3), st.integers(-5, 5), max_size=3),
)  # fmt: skip


def _paths(obj: Any, prefix: tuple = (), depth: int = 8) -> list[tuple]:
    """Every path into maps and lists of ``obj`` (the mutation targets)."""
    out: list[tuple] = []
    if depth == 0:
        return out
    items = (
        obj.items() if isinstance(obj, dict) else enumerate(obj) if isinstance(obj, list) else []
    )
    for k, v in items:
        out.append((*prefix, k))
        if len(out) < 400:
            out += _paths(v, (*prefix, k), depth - 1)
    return out


def _mutate(obj: Any, path: tuple, how: str, value: Any) -> Any:
    obj = msgpack.unpackb(msgpack.packb(obj, use_bin_type=True), raw=False, strict_map_key=False)
    parent = obj
    for k in path[:-1]:
        parent = parent[k]
    if how == "delete" and isinstance(parent, dict):
        del parent[path[-1]]
    elif how == "add" and isinstance(parent, dict):
        parent[f"zz{len(parent)}"] = value
    else:
        parent[path[-1]] = value
    return obj


def _check(name: str, decode: Callable[[bytes], object], obj: Any) -> None:
    payload = msgpack.packb(obj, use_bin_type=True)
    try:
        decode(payload)
        accepted = True
    except wire.WireError:
        accepted = False
    if accepted:  # what a decoder accepts, the schema accepts
        validator(name).validate(obj)
    elif name in EXACT:  # and for exact payloads, what it refuses the strict schema refuses
        assert not validator(name, strict=True).is_valid(obj), f"{name}: decoder refused {obj!r}"


FAST = settings(
    max_examples=150, deadline=None, database=None, suppress_health_check=list(HealthCheck)
)


@pytest.mark.parametrize(("name", "decode", "payloads"), CASES)
@FAST
@given(data=st.data())
def test_decoders_refuse_what_schemas_refuse(name, decode, payloads, data) -> None:
    obj = payload_obj(data.draw(st.sampled_from(payloads)))
    path = data.draw(st.sampled_from(_paths(obj, depth=DEPTH.get(name, 8))))
    how = data.draw(st.sampled_from(["set", "delete", "add"]))
    _check(name, decode, _mutate(obj, path, how, data.draw(HOSTILE)))


def test_schema_command_lists_and_prints() -> None:
    run = [sys.executable, "-m", "synform.cli.main", "protocol", "schema"]
    names = subprocess.run(run, capture_output=True, text=True, check=True).stdout.split()
    assert names == schema_names()
    cmd = json.loads(subprocess.run([*run, "cmd"], capture_output=True, text=True).stdout)
    assert cmd["required"] == ["v", "kind", "robot", "epoch", "step", "vel", "omega"]
    bad = subprocess.run([*run, "nope"], capture_output=True, text=True)
    assert bad.returncode == 2 and "schema 'nope'" in bad.stderr


def test_a_random_walk_of_garbage_never_passes_both_ways() -> None:
    """Deterministic breadth on top of hypothesis: 100 seeded mutations per payload."""
    rng = random.Random(18)
    for name, decode, payloads in CASES:
        for payload in payloads:
            obj = payload_obj(payload)
            paths = _paths(obj, depth=DEPTH.get(name, 8))
            for _ in range(100):
                how = rng.choice(["set", "delete"])
                value = rng.choice([None, True, -1, 1.5, math.nan, "", "y" * 80, [], {}, 2**63])
                _check(name, decode, _mutate(obj, rng.choice(paths), how, value))
