"""Which emulator shard owns which robots and links (``synform emulator --shard I/N``).

A link is owned by its receiver's shard: that shard alone runs the link's model and
publishes ``rx/<receiver>/<sender>``, so each link is delayed exactly once wherever its
sender and receiver are connected, and a robot connected to its own shard gets every
delivery from its local router. Robots are dealt to shards in contiguous blocks of the
formation tree's depth-first order (a robot, then each follower's subtree in turn), so a
subtree tends to share a shard and most links never cross the mesh. The assignment is a
pure function of the scenario and ``N``: every shard and ``synform up`` compute the same.
"""

from __future__ import annotations

from synform.scenario.schema import Scenario


class ShardError(ValueError):
    """A shard given as anything but ``I/N`` with ``1 <= I <= N`` (one line)."""


def parse_shard(text: str) -> tuple[int, int]:
    """``"I/N"`` -> ``(I, N)``; :class:`ShardError` naming the value otherwise."""
    index, sep, count = text.partition("/")
    if not (sep and index.strip().isdigit() and count.strip().isdigit()):
        raise ShardError(f"--shard {text!r}: expected I/N, e.g. 1/2")
    i, n = int(index), int(count)
    if not 1 <= i <= n:
        raise ShardError(f"--shard {text!r}: expected 1 <= I <= N")
    return i, n


def depth_first(scn: Scenario) -> list[str]:
    """Robot ids, each followed by its followers' subtrees (roots in scenario order)."""
    followers: dict[str | None, list[str]] = {}
    for rid, robot in scn.robots.items():
        followers.setdefault(robot.leader, []).append(rid)
    out: list[str] = []
    stack = list(reversed(followers.get(None, [])))
    while stack:
        rid = stack.pop()
        out.append(rid)
        stack.extend(reversed(followers.get(rid, [])))
    return out


def robot_shards(scn: Scenario, count: int) -> dict[str, int]:
    """Robot id -> the shard (1..``count``) it connects to and whose links into it it owns."""
    order = depth_first(scn)
    return {rid: 1 + k * count // len(order) for k, rid in enumerate(order)}


def owned_links(scn: Scenario, index: int, count: int) -> list[tuple[str, str]]:
    """The (sender, receiver) links shard ``index`` of ``count`` delays."""
    shard_of = robot_shards(scn, count)
    return [(s, r) for s, r in scn.links if shard_of[r] == index]
