"""JSON Schema validators for the shipped payload schemas (synform/wire/schemas/).

``lenient``: any draft 2020-12 validator plus the ``x-msgpack-type`` keyword, as an outside
implementation would use it. ``strict``: the same schemas with the two rules JSON Schema's
types cannot state and ``docs/protocol.md`` adds: an integer is a msgpack int (not 1.0),
a number is finite.
"""

from __future__ import annotations

import math
from typing import Any

import msgpack
from jsonschema import Draft202012Validator, ValidationError, validators
from referencing import Registry, Resource

from synform.wire.schemas import BASE_URI, load_schema, schema_names


def _msgpack_type(validator: Any, kind: str, instance: Any, schema: dict) -> Any:
    if kind == "bin" and not isinstance(instance, bytes):
        yield ValidationError(f"{instance!r} is not a msgpack bin")


def _is_int(_checker: Any, v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_finite(_checker: Any, v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


_Lenient = validators.extend(Draft202012Validator, {"x-msgpack-type": _msgpack_type})
_Strict = validators.extend(
    _Lenient,
    type_checker=Draft202012Validator.TYPE_CHECKER.redefine_many(
        {"integer": _is_int, "number": _is_finite}
    ),
)
REGISTRY = Registry().with_resources(
    (BASE_URI + f"{n}.json", Resource.from_contents(load_schema(n))) for n in schema_names()
)


def validator(name: str, strict: bool = False) -> Any:
    cls = _Strict if strict else _Lenient
    return cls(load_schema(name), registry=REGISTRY)


def payload_obj(payload: bytes) -> Any:
    return msgpack.unpackb(payload, raw=False, strict_map_key=False)
