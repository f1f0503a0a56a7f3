"""Hostile input never escapes a decoder as anything but its one error type, and what a
decoder accepts is finite. Generated inputs per run: 1.5k random payloads, 1k with one
hostile field, 1k flipped/cut, 35k flood payloads (250 seeds x 140), 1.5k fault commands,
500 scenarios, 400 chaos plans -- 41k here, and 400 message streams in test_agents_fuzz.py;
new examples every run."""

from __future__ import annotations

import contextlib
import math
import random

import msgpack
import numpy as np
import pytest
from fuzz_settings import fast
from hypothesis import given
from hypothesis import strategies as st

from synform import wire
from synform.scenario.chaos_plan import ChaosError, plan_from_dict
from synform.scenario.fault_commands import FaultCommandError, parse_fault_command
from synform.scenario.fields import ScenarioError
from synform.scenario.loading import load_scenario, resolve_scenario, scenario_from_dict
from synform.wire.garbage import garbage, templates

TEMPLATES = templates("f1")
DECODERS = list(TEMPLATES)

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**63), 2**64 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=80),
    st.binary(max_size=120),
)
values = st.recursive(
    scalars,
    lambda kids: (
        st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=8), kids, max_size=4)
    ),
    max_leaves=12,
)


def _finite(obj: object) -> bool:
    if isinstance(obj, float):
        return math.isfinite(obj)
    if isinstance(obj, np.ndarray):
        return bool(np.all(np.isfinite(obj)))
    if isinstance(obj, (tuple, list)):
        return all(_finite(v) for v in obj)
    if isinstance(obj, dict):
        return all(_finite(v) for v in obj.values())
    if hasattr(obj, "__slots__"):
        return all(_finite(getattr(obj, s)) for s in obj.__slots__)
    return True


def _check(decode, payload: bytes) -> None:
    try:
        out = decode(payload)
    except wire.WireError:
        return
    assert _finite(out), (decode.__name__, out)


@fast(1_500)
@given(st.sampled_from(DECODERS), st.binary(max_size=300))
def test_random_bytes_are_refused_or_finite(decode, payload: bytes) -> None:
    _check(decode, payload)


@fast(1_000)
@given(st.sampled_from(DECODERS), st.data())
def test_a_valid_payload_with_one_hostile_field_is_refused_or_finite(decode, data) -> None:
    obj = msgpack.unpackb(TEMPLATES[decode], raw=False)
    key = data.draw(st.sampled_from(sorted(obj)) | st.text(max_size=6))
    obj[key] = data.draw(scalars | st.lists(scalars, max_size=3))
    _check(decode, msgpack.packb(obj, use_bin_type=True))


@fast(1_000)
@given(st.sampled_from(DECODERS), st.data())
def test_flipped_truncated_and_extended_payloads_are_refused_or_finite(decode, data) -> None:
    raw = bytearray(TEMPLATES[decode])
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(raw) - 1))
        raw[i] ^= data.draw(st.integers(1, 255))
    cut = data.draw(st.integers(0, len(raw)))
    _check(decode, bytes(raw[:cut]) + data.draw(st.binary(max_size=16)))


@fast(250)
@given(st.integers(0, 2**32 - 1))
def test_flood_garbage_is_always_refused(seed: int) -> None:
    """Each example: 20 payloads of ``up --chaos`` flood garbage per decoder (35k in all)."""
    rng = random.Random(seed)
    for decode, valid in TEMPLATES.items():
        for _ in range(20):
            payload = garbage(rng, decode, valid)
            with pytest.raises(wire.WireError):
                decode(payload)


@fast(1_500)
@given(st.text(max_size=120) | st.sampled_from(["set * loss=", "set 'leader->f1' delay=uniform:"]))
def test_fault_commands_refuse_with_their_error_only(text: str) -> None:
    with contextlib.suppress(FaultCommandError):
        parse_fault_command(text)


_BASE = load_scenario(resolve_scenario("default")).model_dump(mode="json")


@fast(500)
@given(st.data())
def test_a_served_scenario_with_one_hostile_field_is_refused_in_one_line(data) -> None:
    raw = {**_BASE, "robots": {k: dict(v) for k, v in _BASE["robots"].items()}}
    where = data.draw(st.sampled_from(["top", "robot", "network", "controller"]))
    node = {
        "top": raw,
        "robot": raw["robots"][data.draw(st.sampled_from(sorted(raw["robots"])))],
        "network": raw.setdefault("network", {}),
        "controller": raw.setdefault("controller", {}),
    }[where]
    node = node if isinstance(node, dict) else raw
    key = data.draw(st.sampled_from(sorted(node)) if node else st.just("x"))
    node[key] = data.draw(values)
    try:
        scenario_from_dict(raw)
    except ScenarioError as exc:
        assert "\n" not in str(exc)


@fast(400)
@given(st.dictionaries(st.sampled_from(["seed", "hold_s", "fault", "x"]), values, max_size=3))
def test_chaos_plans_refuse_in_one_line(raw: dict) -> None:
    try:
        plan_from_dict(raw)
    except ChaosError as exc:
        assert "\n" not in str(exc)
