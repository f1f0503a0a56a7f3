"""Shared pieces of the scenario schema: the strict base model, number types, and
:class:`ScenarioError` with one-line messages naming the field.
"""

from __future__ import annotations

import re
from typing import Annotated

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
)


class ScenarioError(ValueError):
    """A scenario that cannot run; the message is one line naming the field."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


Finite = Annotated[float, Field(allow_inf_nan=False)]


NonNeg = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]


Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]


def format_error(exc: ValidationError) -> str:
    """The first validation error as one line, ``dotted.field: message``."""
    err = exc.errors()[0]
    loc_raw = [str(p) if str(p).isprintable() else repr(str(p)) for p in err["loc"]]
    # Drop pydantic's union-member tags ("uniform_steps", "bernoulli", ...) from the path.
    parts = [
        p
        for i, p in enumerate(loc_raw)
        if not p.startswith("function-") and not (i and loc_raw[i - 1] in _TAGGED_FIELDS)
    ]
    msg = err["msg"].removeprefix("Value error, ")
    named = re.match(r"^([a-z_][a-z0-9_]*): (.*)$", msg)
    if named and parts:  # "file: no such file" raised for network.delay -> network.delay.file
        parts.append(named[1])
        msg = named[2]
    loc = ".".join(parts)
    return f"{loc}: {msg}" if loc else msg


_TAGGED_FIELDS = ("delay", "loss", "extra")  # discriminated unions: the next loc is a tag
