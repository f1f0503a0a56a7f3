"""Per-process Zenoh credentials and the router's access control, generated from a scenario.

Every process that connects to the emulator router logs in with its own user and password
(Zenoh ``transport.auth.usrpwd``), and the router enforces a default-deny ACL
(``access_control``) in which each user may do only what its role needs, on key
expressions under ``synform/<fleet>/`` (``docs/deployment.md``):

- ``agent/<r>`` puts only on ``tx/<r>``, ``world/cmd/<r>``, ``telemetry/<r>``; receives only
  ``rx/<r>/**``, ``world/pose/<r>`` (subscribed or queried) and ``world/pose_next/<r>``;
  asks for the ``scenario``; declares its own liveliness token ``alive/agent/<r>``.
- ``world`` alone puts and serves ``world/pose/*`` and puts ``world/pose_next/*``; reads
  commands, telemetry, the emulator's statistics (also by query) and fault events; watches
  the agents' tokens.
- ``monitor`` (and ``up``, the supervisor) only read, and declare their own tokens
  ``alive/monitor`` and ``alive/up``.
- ``emulator`` is the router: its own session is local to the router and not subject to
  the ACL, so nobody else needs (or gets) a right to put on ``rx/**``. In a mesh of
  emulator shards each one also logs in to the others as ``emulator``: a peer router may
  send and receive everything under the fleet prefix, since what it relays is what its own
  ACL let its own clients do (each client is checked once, by the router it connects to).
  Zenoh's login is one-way (the shard that dials presents its user; the one it dials does
  not), so the dialling shard knows its peer by the peer's Zenoh id instead: each shard
  runs with an id derived from the router's password (``credentials.mesh_zid``), and the
  ``emulator-mesh`` subject lists them. A client that claims a shard's id while that
  shard is down would match it too: the mesh trusts its shards' ids as it trusts their
  endpoints.

Facts the rules rest on (measured with zenoh 1.10; ``tests/test_security_zenoh.py``):
a rule matches a message when the rule's key expression *includes* the message's key
(for a declaration: the declared key expression); a declared publisher or querier
sends only while it knows of a matching subscriber or queryable (``matching_status``),
which it learns from their declarations, so every client may receive declarations
(``egress declare_subscriber/declare_queryable``) under the fleet prefix. They carry
key expressions only, never data. Zenoh drops a denied put silently and
reports a refused login only as "Unable to connect": :func:`diagnose_connect` and
:func:`probe_forgery` make both visible.

``secure_overlays`` is the one call the process launcher needs: fresh credentials written
to a directory (files 0600) and, for every process, the dictionary to merge into its Zenoh
configuration (:func:`merge_config`). Everything except the passwords is a pure function
of the scenario.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from synform import wire
from synform.scenario.schema import Scenario

ROUTER = "emulator"  # the process whose session is the router


# What each verb of a grant lets a client do, as (flow, message kinds). Ingress is what the
# client sends to the router, egress what the router sends to the client.
VERBS: dict[str, tuple[tuple[str, tuple[str, ...]], ...]] = {
    "publish": (("ingress", ("put",)),),
    "subscribe": (("ingress", ("declare_subscriber",)), ("egress", ("put",))),
    "serve": (("ingress", ("declare_queryable", "reply")), ("egress", ("query",))),
    "ask": (("ingress", ("query",)), ("egress", ("reply",))),
    "token": (("ingress", ("liveliness_token",)),),
    "watch": (
        ("ingress", ("declare_liveliness_subscriber", "liveliness_query")),
        ("egress", ("liveliness_token",)),
    ),
    # Others' declarations (key expressions only): declared publishers and queriers send
    # nothing until they know a subscriber or queryable matches.
    "discover": (("egress", ("declare_subscriber", "declare_queryable")),),
}


@dataclass(frozen=True)
class Grant:
    """What one process may do (a verb of :data:`VERBS`) on some key expressions."""

    verb: str
    keys: tuple[str, ...]

    def __post_init__(self) -> None:
        assert self.verb in VERBS, self.verb
        assert self.keys, "a grant needs at least one key expression"


def agent_process(robot: str) -> str:
    return f"agent/{robot}"


def client_processes(scn: Scenario) -> list[str]:
    """Every process that logs in to the router (its user name is the process name)."""
    return ["world", "monitor", "up", *(agent_process(rid) for rid in scn.robots)]


def grants(scn: Scenario) -> dict[str, tuple[Grant, ...]]:
    """Least privilege for every client process of ``scn`` (the module docstring's table)."""
    fleet = scn.fleet
    p = wire.key_prefix(fleet)
    everything = f"{p}/**"
    scenario = f"{p}/scenario"
    readonly = (
        Grant("subscribe", (everything,)),
        Grant("ask", (scenario,)),
        Grant("watch", (f"{p}/alive/**",)),
        Grant("discover", (everything,)),
    )
    out: dict[str, tuple[Grant, ...]] = {
        "world": (
            Grant("publish", (f"{p}/world/pose/*", f"{p}/world/pose_next/*")),
            Grant("serve", (f"{p}/world/pose/*",)),
            Grant(
                "subscribe",
                (
                    f"{p}/world/cmd/*",
                    f"{p}/telemetry/*",
                    f"{p}/emulator/stats",
                    f"{p}/emulator/events",
                    wire.key_chaos(fleet),
                ),
            ),
            Grant("ask", (scenario, f"{p}/emulator/stats")),
            Grant("token", (f"{p}/alive/world",)),
            Grant("watch", (f"{p}/alive/agent/*", f"{p}/alive/monitor")),
            Grant("discover", (everything,)),
        ),
        "monitor": (*readonly, Grant("token", (f"{p}/alive/monitor",))),
        # `up --chaos` injects live clock faults and tells the world what it injected.
        "up": (
            *readonly,
            Grant("token", (f"{p}/alive/up",)),
            Grant("publish", (f"{p}/control/clock/*", wire.key_chaos(fleet))),
        ),
    }
    for rid in scn.robots:
        pose = wire.key_pose(fleet, rid)
        out[agent_process(rid)] = (
            Grant(
                "publish",
                (wire.key_tx(fleet, rid), wire.key_cmd(fleet, rid), wire.key_telemetry(fleet, rid)),
            ),
            Grant(
                "subscribe",
                (
                    f"{p}/rx/{rid}/**",
                    pose,
                    wire.key_pose_next(fleet, rid),
                    wire.key_clock_control(fleet, rid),
                ),
            ),
            Grant("ask", (scenario, pose)),
            Grant("token", (f"{p}/alive/{agent_process(rid)}",)),
            Grant("discover", (everything,)),
        )
    assert list(out) == client_processes(scn)
    return out


def peer_rule(scn: Scenario) -> dict[str, Any]:
    """What another emulator shard (user ``emulator``) may do: every message, both ways,
    under the fleet prefix."""
    kinds = sorted({m for flows in VERBS.values() for _, msgs in flows for m in msgs})
    return {
        "id": f"{ROUTER}:peer",
        "permission": "allow",
        "flows": ["ingress", "egress"],
        "messages": kinds,
        "key_exprs": [f"{wire.key_prefix(scn.fleet)}/**"],
    }


MESH = "emulator-mesh"  # the ACL subject of the shards a shard dials, by Zenoh id


def access_control(scn: Scenario, mesh_zids: Sequence[str] = ()) -> dict[str, Any]:
    """The router's ``access_control`` section (Zenoh 1.x): default deny, one subject and
    one policy per process, one allow rule per (process, verb, flow), and the peer rule
    for the other shards of a mesh (by user, and by ``mesh_zids``)."""
    rules: list[dict[str, Any]] = [peer_rule(scn)]
    peers = [ROUTER, *([MESH] if mesh_zids else [])]
    policies: list[dict[str, Any]] = [{"id": ROUTER, "subjects": peers, "rules": [rules[0]["id"]]}]
    for process, process_grants in grants(scn).items():
        ids = []
        for g in process_grants:
            for flow, messages in VERBS[g.verb]:
                rule_id = f"{process}:{g.verb}:{flow}"
                ids.append(rule_id)
                rules.append(
                    {
                        "id": rule_id,
                        "permission": "allow",
                        "flows": [flow],
                        "messages": list(messages),
                        "key_exprs": list(g.keys),
                    }
                )
        policies.append({"id": process, "subjects": [process], "rules": ids})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": [{"id": p, "usernames": [p]} for p in (ROUTER, *client_processes(scn))]
        + ([{"id": MESH, "zids": list(mesh_zids)}] if mesh_zids else []),
        "policies": policies,
    }
