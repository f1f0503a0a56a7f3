"""Operations payloads: clock faults, chaos events, the served scenario, emulator statistics,
and fault commands, replies and events.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

from synform.network_emulator.link_stats import LINK_COUNTERS, MAX_BINS
from synform.wire.fields import (
    MAX_LINKS,
    MAX_STATS_BYTES,
    WireError,
    _field_choice,
    _pack,
    _unpack,
    field_bool,
    field_float,
    field_int,
    field_link_name,
    field_opt_float,
    field_str,
    field_text,
)

MAX_CLOCK_STEP_S = 1e6
_SHARD = re.compile(r"^[1-9][0-9]{0,5}/[1-9][0-9]{0,5}$")


def encode_clock_fault(robot: str, step_s: float, drift_ppm: float | None) -> bytes:
    return _pack("clock_fault", {"robot": robot, "step_s": step_s, "drift_ppm": drift_ppm})


def decode_clock_fault(payload: bytes) -> tuple[str, float, float | None]:
    """(robot, wall-clock step [s], new drift [ppm] or None to keep it)."""
    obj = _unpack(payload, "clock_fault")
    return (
        field_str(obj, "robot"),
        field_float(obj, "step_s", -MAX_CLOCK_STEP_S, MAX_CLOCK_STEP_S),
        field_opt_float(obj, "drift_ppm", -1e5, 1e5),
    )


CHAOS_KINDS = ("kill", "clock", "flood")


def encode_chaos_event(
    index: int, kind: str, target: str, t_s: float, phase: str, hold_s: float
) -> bytes:
    return _pack(
        "chaos_event",
        {"index": index, "fault": kind, "target": target, "t": t_s, "phase": phase,
         "hold": hold_s},
    )  # fmt: skip


def decode_chaos_event(payload: bytes) -> dict[str, Any]:
    """``index`` in the plan, ``fault`` kind, ``target``, ``t`` (true time as the injector
    saw it), ``phase`` (``start``: injected; ``end``: restarted / flood over) and ``hold_s``
    (the plan's recovery hold window)."""
    obj = _unpack(payload, "chaos_event")
    return {
        "index": field_int(obj, "index", 0, 1_000_000),
        "fault": _field_choice(obj, "fault", CHAOS_KINDS),
        "target": field_str(obj, "target"),
        "t_s": field_float(obj, "t", 0.0, 1e9),
        "phase": _field_choice(obj, "phase", ("start", "end")),
        "hold_s": field_float(obj, "hold", 1e-3, 600.0),
    }


def encode_scenario(scenario: dict[str, Any], pid: int) -> bytes:
    """``scenario`` is the validated scenario as JSON-compatible data, every default filled."""
    return _pack("scenario", {"scenario": scenario, "pid": pid})


def decode_scenario(payload: bytes) -> tuple[dict[str, Any], int]:
    """The raw scenario (validate it with ``synform.scenario.loading.scenario_from_dict``)
    and the pid of the emulator that served it."""
    obj = _unpack(payload, "scenario")
    raw = obj.get("scenario")
    if not isinstance(raw, dict):
        raise WireError("scenario: expected a map")
    return raw, field_int(obj, "pid", 0, 2**32)


def _nested(name: str, decode: Any, *args: Any) -> Any:
    """``decode(*args)`` with ``name.`` in front of any error's field path."""
    try:
        return decode(*args)
    except WireError as exc:
        raise WireError(f"{name}.{exc}") from None


def _map(obj: dict[str, Any], name: str, max_len: int = MAX_LINKS) -> dict[str, Any]:
    val = obj.get(name)
    if not isinstance(val, dict) or len(val) > max_len:
        raise WireError(f"{name}: expected a map of at most {max_len} entries")
    return val


def _link_stats(st: dict[str, Any]) -> dict[str, Any]:
    """One link's counters and delay histogram (``LinkStats.as_dict``)."""
    if not isinstance(st, dict):
        raise WireError("expected a map of link stats")
    delay = _map(st, "delay_s", 3)
    hist = _map(st, "delay_hist", 3)
    bins = hist.get("bins")
    if not isinstance(bins, list) or len(bins) > MAX_BINS:
        raise WireError(f"delay_hist.bins: expected at most {MAX_BINS} [lower_s, count] pairs")
    pairs = []
    for b in bins:
        if not isinstance(b, list) or len(b) != 2:
            raise WireError("delay_hist.bins: expected [lower_s, count] pairs")
        pair = {"s": b[0], "n": b[1]}
        pairs.append([field_float(pair, "s", 0.0, 1e9), field_int(pair, "n")])
    return {
        **{c: field_int(st, c) for c in LINK_COUNTERS},
        "delay_s": {q: field_opt_float(delay, q, 0.0, 1e9) for q in ("min", "mean", "max")},
        "delay_hist": {
            "bin_s": field_float(hist, "bin_s", 1e-9, 1e6),
            "bins": pairs,
            "overflow": field_int(hist, "overflow"),
        },
    }


def _counts(obj: Any, names: tuple[str, ...]) -> dict[str, int]:
    if not isinstance(obj, dict):
        raise WireError("expected a map of counters")
    return {k: field_int(obj, k) for k in names}


def _links(obj: dict[str, Any], name: str, decode: Any) -> dict[str, Any]:
    val = _map(obj, name)
    return {field_link_name(k): _nested(f"{name}.{k}", decode, v) for k, v in val.items()}


def encode_emulator_stats(stats: dict[str, Any]) -> bytes:
    return _pack("emulator_stats", stats)


def _lateness(late: dict[str, Any]) -> dict[str, Any]:
    over = {"over": field_int(late, "over")} if "over" in late else {}
    return {
        "n": field_int(late, "n"),
        **{q: field_opt_float(late, q, -1e6, 1e6) for q in ("p50", "p99", "max")},
        **over,
    }


def decode_emulator_stats(payload: bytes) -> dict[str, Any]:
    """Validated: ``pid``, ``cpu_s``, ``rss_mb``, ``t_s`` (the emulator's run time),
    ``links`` ({"a->b": link stats of ``docs/network.md``}), ``relay`` ({"a->b":
    {"relayed", "refused"}}), ``unknown_sender``, ``pending``, ``lateness_ms``
    ({"n", "p50", "p99", "max"}), ``lateness_window_ms`` (the same since the previous
    periodic stats; None when absent), ``fault_commands`` ({"applied", "refused"}) and
    ``shard`` (``I/N``; ``1/1`` when absent)."""
    obj = _unpack(payload, "emulator_stats", MAX_STATS_BYTES)
    shard = field_text(obj, "shard", 16) if "shard" in obj else "1/1"
    if not _SHARD.match(shard):
        raise WireError(f"shard: expected I/N, got {shard!r}")
    return {
        "pid": field_int(obj, "pid", 0, 2**32),
        "cpu_s": field_float(obj, "cpu_s", 0.0, 1e9),
        "rss_mb": field_float(obj, "rss_mb", 0.0, 1e9),
        "t_s": field_float(obj, "t_s", -1e9, 1e9),
        "links": _links(obj, "links", _link_stats),
        "relay": _links(obj, "relay", lambda c: _counts(c, ("relayed", "refused"))),
        "unknown_sender": field_int(obj, "unknown_sender"),
        "pending": field_int(obj, "pending"),
        "lateness_ms": _lateness(_map(obj, "lateness_ms", 8)),
        "lateness_window_ms": (
            _lateness(_map(obj, "lateness_window_ms", 8)) if "lateness_window_ms" in obj else None
        ),
        "fault_commands": _nested(
            "fault_commands", _counts, _map(obj, "fault_commands", 2), ("applied", "refused")
        ),
        "shard": shard,
    }


def merge_emulator_stats(by_shard: Mapping[str, dict[str, Any]]) -> dict[str, Any]:
    """The stats of a mesh's shards (decoded, by ``shard``) as one emulator's: links and
    relay counters joined (each link is owned by one shard), CPU, memory and counters
    summed, the delivery error the worst shard's (percentiles do not add up), fault
    commands counted once (every shard applies each one). ``shards`` keeps each one's
    pid, CPU, memory and delivery error."""
    parts = [by_shard[k] for k in sorted(by_shard)]
    late = [p["lateness_ms"] for p in parts]
    windows = [p["lateness_window_ms"] for p in parts if p.get("lateness_window_ms")]

    def worst(q: str, of: list[dict] = late) -> float | None:
        vals = [x[q] for x in of if x[q] is not None]
        return max(vals) if vals else None

    return {
        "pid": parts[0]["pid"],
        "cpu_s": sum(p["cpu_s"] for p in parts),
        "rss_mb": sum(p["rss_mb"] for p in parts),
        "t_s": max(p["t_s"] for p in parts),
        "links": {k: v for p in parts for k, v in p["links"].items()},
        "relay": {k: v for p in parts for k, v in p["relay"].items()},
        "unknown_sender": sum(p["unknown_sender"] for p in parts),
        "pending": sum(p["pending"] for p in parts),
        "lateness_ms": {
            "n": sum(x["n"] for x in late),
            **{q: worst(q) for q in ("p50", "p99", "max")},
        },
        "lateness_window_ms": (
            {
                "n": sum(x["n"] for x in windows),
                **{q: worst(q, windows) for q in ("p50", "p99", "max")},
                **(
                    {"over": sum(x["over"] for x in windows)}
                    if all("over" in x for x in windows)
                    else {}
                ),
            }
            if windows
            else None
        ),
        "fault_commands": {
            k: max(p["fault_commands"][k] for p in parts) for k in ("applied", "refused")
        },
        "shard": parts[0]["shard"] if len(parts) == 1 else f"{len(parts)} shards",
        "shards": {
            p["shard"]: {k: p[k] for k in ("pid", "cpu_s", "rss_mb", "lateness_ms")} for p in parts
        },
    }


def encode_fault_command(text: str) -> bytes:
    """One command line of ``docs/network.md`` ("Run-time faults")."""
    return _pack("fault_command", {"text": text})


def decode_fault_command(payload: bytes) -> str:
    return field_text(_unpack(payload, "fault_command"), "text")


def encode_fault_reply(reply: dict[str, Any]) -> bytes:
    """``FaultControl.execute``'s reply, as is."""
    return _pack("fault_reply", reply)


def _setting(obj: dict[str, Any]) -> dict[str, Any]:
    """A link configuration in the command syntax (field -> text; ``from_s``/``t_s``)."""
    if not isinstance(obj, dict) or len(obj) > 64:
        raise WireError("expected a map of field -> value")
    return {
        field_str({"k": k}, "k"): (
            field_float(obj, k, -1e12, 1e12) if k in ("from_s", "t_s") else field_text(obj, k)
        )
        for k in obj
    }


def _shown_link(obj: dict[str, Any]) -> dict[str, Any]:
    if not isinstance(obj, dict):
        raise WireError("expected a map")
    sched = obj.get("schedule")
    if not isinstance(sched, list) or len(sched) > 10_000:
        raise WireError("schedule: expected a list of settings")
    out = {
        "overrides": _nested("overrides", _setting, obj.get("overrides")),
        "schedule": [_nested(f"schedule.{i}", _setting, s) for i, s in enumerate(sched)],
        "stats": _nested("stats", _link_stats, obj.get("stats")),
    }
    if obj.get("now") is not None:
        out["now"] = _nested("now", _setting, obj["now"])
    return out


def decode_fault_reply(payload: bytes) -> dict[str, Any]:
    """Validated: ``ok``, ``command``, ``message`` always; ``error`` when refused; for
    ``set``/``clear`` the ``links`` changed (and ``set``: field -> value); for ``show``
    ``bound_s`` and ``links`` (name -> overrides, schedule, now, stats)."""
    obj = _unpack(payload, "fault_reply", MAX_STATS_BYTES)
    out: dict[str, Any] = {
        "ok": field_bool(obj, "ok"),
        "command": field_text(obj, "command"),
        "message": field_text(obj, "message"),
    }
    if not out["ok"]:
        out["error"] = field_text(obj, "error")
        return out
    if out["command"] == "show":
        bound = obj.get("bound_s")
        if not isinstance(bound, list) or len(bound) != 2:
            raise WireError("bound_s: expected [dmin_s, dmax_s]")
        out["bound_s"] = [field_float({"b": b}, "b", 0.0, 1e9) for b in bound]
        out["links"] = _links(obj, "links", _shown_link)
        return out
    names = obj.get("links")
    if not isinstance(names, list) or len(names) > MAX_LINKS:
        raise WireError("links: expected a list of link names")
    out["links"] = [field_link_name(n) for n in names]
    if out["command"] == "set":
        out["set"] = _nested("set", _setting, obj.get("set"))
    return out


def encode_fault_event(event: dict[str, Any]) -> bytes:
    """A run-time fault change the emulator applied: ``t_s`` (its run time), ``event``
    (``fault_set`` / ``fault_clear``), ``command`` (the line), ``message``, ``links``."""
    return _pack("fault_event", event)


def decode_fault_event(payload: bytes) -> dict[str, Any]:
    obj = _unpack(payload, "fault_event")
    event = obj.get("event")
    if event not in ("fault_set", "fault_clear"):
        raise WireError("event: expected 'fault_set' or 'fault_clear'")
    names = obj.get("links")
    if not isinstance(names, list) or len(names) > MAX_LINKS:
        raise WireError("links: expected a list of link names")
    return {
        "event": event,
        "emulator_t_s": field_float(obj, "t_s", -1e9, 1e9),
        "command": field_text(obj, "command"),
        "message": field_text(obj, "message"),
        "links": [field_link_name(n) for n in names],
    }
