"""Run-time fault commands, pure: what the emulator's ``emulator/faults`` queryable serves.

One command per line, shell-style quoting (``docs/network.md``, "Run-time faults")::

    set PATTERN FIELD=VALUE [FIELD=VALUE ...]   e.g. set 'leader->f1' loss=0.3 delay=uniform:0:0.5
    clear [PATTERN]                             back to the scenario's configuration
    show [PATTERN]                              configuration and counters per link

FIELDs are the scenario's link fields (``synform.scenario.network.LINK_FIELDS``). A VALUE is TOML
(``0.3``, ``true``, ``{dist="normal", mean_s=0.2, std_s=0.05, max_s=1}``) or the compact
form ``NAME:ARG:ARG...`` with the arguments in the order of the scenario's keys
(``uniform:0:0.5``, ``gilbert_elliott:0.05:0.5:1:0``, rate ``20:1:0``); ``off`` switches a
field off. Values are validated by the scenario's own schema and bound rule; a command
that fails any check is refused with a one-line reason and changes nothing.
"""

from __future__ import annotations

import shlex
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, get_args

from pydantic import BaseModel, ValidationError

from synform.scenario.fields import format_error
from synform.scenario.network import (
    LINK_FIELDS,
    DelayCfg,
    EmpiricalDelayCfg,
    GilbertElliottLossCfg,
    LinkFieldsCfg,
    LinkSetup,
    LossCfg,
    NetworkCfg,
    RateCfg,
    ViolationCfg,
    pattern_problem,
)
from synform.scenario.overrides import toml_value

MAX_COMMAND_CHARS = 4096


class FaultCommandError(ValueError):
    """A refused command; the message is one line saying why."""


@dataclass(frozen=True)
class SetFaults:
    pattern: str
    changes: Mapping[str, Any]  # link field -> validated value (None: switched off)


@dataclass(frozen=True)
class ClearFaults:
    pattern: str


@dataclass(frozen=True)
class ShowFaults:
    pattern: str


FaultCommand = SetFaults | ClearFaults | ShowFaults


def _members(union: Any, tag: str) -> dict[str, type[BaseModel]]:
    """Tag value -> model of a discriminated union (``DelayCfg`` by ``dist``, ...)."""
    return {get_args(m.model_fields[tag].annotation)[0]: m for m in get_args(get_args(union)[0])}


_DELAYS = _members(DelayCfg, "dist")


_LOSSES = _members(LossCfg, "model")


def parse_fault_command(text: str) -> FaultCommand:
    """The typed command for one line, or :class:`FaultCommandError`."""
    if len(text) > MAX_COMMAND_CHARS:
        raise FaultCommandError(f"command longer than {MAX_COMMAND_CHARS} characters")
    try:
        words = shlex.split(text)
    except ValueError as exc:
        raise FaultCommandError(f"cannot split the command ({exc})") from None
    if not words:
        raise FaultCommandError("empty command (set, clear, show)")
    verb, args = words[0], words[1:]
    if verb in ("clear", "show"):
        if len(args) > 1:
            raise FaultCommandError(f"{verb} takes at most one PATTERN, got {len(args)} words")
        pattern = _pattern(args[0] if args else "*")
        return ClearFaults(pattern) if verb == "clear" else ShowFaults(pattern)
    if verb != "set":
        raise FaultCommandError(f"unknown command {verb!r} (set, clear, show)")
    if len(args) < 2:
        raise FaultCommandError("set needs a PATTERN and at least one FIELD=VALUE")
    pattern, raw = _pattern(args[0]), {}
    for item in args[1:]:
        name, sep, value = item.partition("=")
        if not sep:
            raise FaultCommandError(f"{item!r}: expected FIELD=VALUE")
        if name not in LINK_FIELDS:
            raise FaultCommandError(f"{name!r}: no such field ({', '.join(LINK_FIELDS)})")
        if name in raw:
            raise FaultCommandError(f"{name}: given twice")
        raw[name] = _value(name, value)
    try:
        layer = LinkFieldsCfg.model_validate(raw, context={"no_files": True})
    except ValidationError as exc:
        raise FaultCommandError(format_error(exc)) from None
    return SetFaults(pattern, layer.changes())


def _pattern(pattern: str) -> str:
    problem = pattern_problem(pattern)
    if problem:
        raise FaultCommandError(problem)
    return pattern


def _value(name: str, text: str) -> Any:
    """The raw (not yet validated) value of ``name=text``."""
    if text.lower() in ("off", "none"):
        return None
    if text.lower() == "on":
        return True
    value = toml_value(text)  # TOML dates and times are not values here: compact text
    if isinstance(value, (bool, dict, list)):
        return value
    if text.lstrip().startswith(("{", "[")):
        raise FaultCommandError(f"{name}: {text!r} is not valid TOML (quote it: '{name}={{...}}')")
    if isinstance(value, (int, float)):
        if name == "violation":
            raise FaultCommandError("violation: give P:EXTRA_S or P:DIST:ARGS (e.g. 0.05:0.5)")
        return _BARE_NUMBER.get(name, lambda x: x)(value)
    head, *rest = text.split(":")
    if name == "delay":
        return _compact_delay(head, rest)
    if name == "loss":
        return _positional(_LOSSES, "model", head, rest)
    if name == "rate":
        return dict(zip(RateCfg.model_fields, map(toml_value, [head, *rest]), strict=False))
    if name == "violation" and rest:
        extra = toml_value(rest[0])
        if len(rest) == 1 and isinstance(extra, (int, float)):
            return {"p": toml_value(head), "extra": _BARE_NUMBER["delay"](extra)}
        return {"p": toml_value(head), "extra": _compact_delay(rest[0], rest[1:])}
    return text  # the schema says what is wrong with it


_BARE_NUMBER = {  # what a lone number means for these fields
    "delay": lambda x: {"dist": "constant", "delay_s": x},
    "loss": lambda x: {"model": "bernoulli", "p": x},
    "rate": lambda x: {"msgs_per_s": x},
}


def _compact_delay(head: str, rest: list[str]) -> dict[str, Any]:
    if head == "empirical":
        return {"dist": head, "samples_s": [toml_value(a) for a in rest]}
    return _positional(_DELAYS, "dist", head, rest)


def _positional(
    models: Mapping[str, type[BaseModel]], tag: str, head: str, rest: list[str]
) -> dict[str, Any]:
    model = models.get(head)
    if model is None:
        raise FaultCommandError(f"{head!r}: unknown {tag} ({', '.join(models)})")
    names = [n for n in model.model_fields if n != tag]
    if len(rest) > len(names):
        raise FaultCommandError(f"{head}: at most {len(names)} values ({':'.join(names)})")
    return {tag: head, **dict(zip(names, map(toml_value, rest), strict=False))}


def compact(name: str, value: Any) -> str:
    """``value`` of link field ``name`` in the command syntax (``uniform:0:0.5``, ``off``)."""
    if value is None or value is False:
        return "off"
    if value is True:
        return "on"
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, EmpiricalDelayCfg):
        s = value.samples_s
        return f"empirical[{len(s)} samples, {min(s):g}..{max(s):g} s]"
    if isinstance(value, GilbertElliottLossCfg):
        parts = [value.p, value.r_prob, value.loss_bad, value.loss_good]
        return ":".join(["gilbert_elliott", *(f"{v:g}" for v in parts)])
    if isinstance(value, ViolationCfg):
        return f"{value.p:g}:{compact('delay', value.extra)}"
    if isinstance(value, BaseModel):
        items = [getattr(value, n) for n in type(value).model_fields]
        while items and items[-1] is None:
            items.pop()
        return ":".join(f"{v:g}" if isinstance(v, float) else str(v) for v in items)
    return str(value)


def compact_changes(changes: Mapping[str, Any]) -> str:
    return " ".join(f"{n}={compact(n, v)}" for n, v in changes.items())


def setup_dict(setup: LinkSetup) -> dict[str, str]:
    return {n: compact(n, getattr(setup, n)) for n in LINK_FIELDS}


def fault_window_events(network: NetworkCfg, duration_s: float) -> list[dict]:
    """``fault_start`` / ``fault_end`` events of the scenario's fault windows in a run."""
    out = []
    for i, f in enumerate(network.faults):
        desc = {"fault": i, "match": f.match, "set": compact_changes(f.changes())}
        if f.at_s <= duration_s:
            out.append({"t_s": f.at_s, "event": "fault_start", **desc})
        if f.for_s is not None and f.at_s + f.for_s <= duration_s:
            out.append({"t_s": f.at_s + f.for_s, "event": "fault_end", **desc})
    return out
