"""Key expressions, all under ``synform/<fleet>/`` (``docs/protocol.md``)."""

from __future__ import annotations

DEFAULT_FLEET = "demo"


def key_prefix(fleet: str = DEFAULT_FLEET) -> str:
    return f"synform/{fleet}"


def key_tx(fleet: str, robot: str) -> str:
    return f"{key_prefix(fleet)}/tx/{robot}"


def key_rx(fleet: str, receiver: str, sender: str) -> str:
    return f"{key_prefix(fleet)}/rx/{receiver}/{sender}"


def key_cmd(fleet: str, robot: str) -> str:
    return f"{key_prefix(fleet)}/world/cmd/{robot}"


def key_pose(fleet: str, robot: str) -> str:
    return f"{key_prefix(fleet)}/world/pose/{robot}"


def key_pose_next(fleet: str, robot: str) -> str:
    """A robot's pose at its next sampling instant, published by the world when the
    robot's command arrives (``CommandMsg.next_in_s``)."""
    return f"{key_prefix(fleet)}/world/pose_next/{robot}"


def key_telemetry(fleet: str, robot: str) -> str:
    return f"{key_prefix(fleet)}/telemetry/{robot}"


def key_scenario(fleet: str) -> str:
    return f"{key_prefix(fleet)}/scenario"


def key_emulator_stats(fleet: str) -> str:
    return f"{key_prefix(fleet)}/emulator/stats"


def key_emulator_faults(fleet: str) -> str:
    return f"{key_prefix(fleet)}/emulator/faults"


def key_emulator_events(fleet: str) -> str:
    return f"{key_prefix(fleet)}/emulator/events"


def key_clock_control(fleet: str, robot: str) -> str:
    """Live clock faults for one agent (``clock_fault``): ``up --chaos`` puts, the agent reads."""
    return f"{key_prefix(fleet)}/control/clock/{robot}"


def key_chaos(fleet: str) -> str:
    """Each injected fault (``chaos_event``): ``up --chaos`` puts, the world records it."""
    return f"{key_prefix(fleet)}/chaos/events"


def emulator_name(index: int = 1, count: int = 1) -> str:
    """The process name of emulator shard ``index`` of ``count``: ``emulator`` alone,
    ``emulator-<index>`` in a mesh (its liveliness token, its log under ``up``)."""
    return "emulator" if count == 1 else f"emulator-{index}"


def shard_text(index: int, count: int) -> str:
    """``I/N``: the ``shard`` field of an emulator's stats."""
    return f"{index}/{count}"


def key_alive(fleet: str, name: str) -> str:
    """Liveliness token of one process: ``emulator`` (``emulator-<i>`` for shard i of a
    mesh), ``world``, ``up`` or ``agent/<robot>``."""
    return f"{key_prefix(fleet)}/alive/{name}"


def key_last(key: str) -> str:
    """The last chunk of a key expression (the robot of ``.../tx/<robot>``)."""
    return key.rsplit("/", 1)[-1]
