"""A forgery probe: tries to publish as another robot with one robot's credentials and
reports what arrived, to show the access control holds (``synform deploy``, tests).
"""

from __future__ import annotations

import secrets
import threading
import time
from collections.abc import Callable, Sequence
from typing import Protocol

from synform import wire
from synform.scenario.schema import Scenario
from synform.security.credentials import SecurityError


class PubSub(Protocol):
    """What :func:`probe_forgery` needs of a session."""

    def put(self, key: str, payload: bytes) -> None: ...

    def subscribe(self, key: str, callback: Callable[[str, bytes], None]) -> None: ...


def probe_forgery(
    sender: PubSub,
    observer: PubSub,
    observe_key: str,
    control_key: str,
    forged_keys: Sequence[str],
    timeout_s: float = 3.0,
) -> list[str]:
    """The keys of ``forged_keys`` on which a put by ``sender`` reached ``observer``;
    empty means the router dropped every one.

    Absence of delivery only proves a denial once a put the sender *may* make
    (``control_key``) has arrived after the forged ones on the same path: the control is
    repeated until it arrives (else :class:`SecurityError`: the probe cannot judge), then
    one more round is conclusive. ``sender`` should be a fresh session (one that declared
    a publisher on a key filters its plain puts there too). The observer subscribes once,
    to ``observe_key``, which must include every forged key and the control: one
    subscription delivers in order, while separate subscriptions each have their own
    callback thread. ``observer`` must be allowed to receive all of them (the monitor,
    or the router's own session): a subscription the ACL refuses is dropped as silently
    as a put. The puts are plain session puts, as an attacker would send them."""
    # Forged and control puts carry different tags: the router may lawfully relay a
    # control put (a robot's own ``tx``, delayed onto its followers' ``rx`` keys, which are
    # among the forged keys), and that copy is not a forgery.
    tag = b"synform-probe:" + secrets.token_hex(8).encode()
    forged_tag, control_tag = tag + b":forged:", tag + b":control:"
    forged = set(forged_keys)
    seen: set[str] = set()
    control_rounds: set[int] = set()  # which rounds' control puts have arrived
    changed = threading.Condition()

    def on_sample(key: str, payload: bytes) -> None:
        if key == control_key and payload.startswith(control_tag):
            with changed:
                control_rounds.add(int(payload.removeprefix(control_tag)))
                changed.notify_all()
        elif key in forged and payload.startswith(forged_tag):
            with changed:
                seen.add(key)

    def put_round(n: int) -> bool:
        """Put on every forged key, then on the control, tagged with round ``n``; True
        once that control put came."""
        for key in forged_keys:
            sender.put(key, forged_tag + str(n).encode())
        sender.put(control_key, control_tag + str(n).encode())
        with changed:
            return changed.wait_for(lambda: n in control_rounds, timeout=0.05)

    observer.subscribe(observe_key, on_sample)
    deadline = time.monotonic() + timeout_s
    n = 0
    # Until a control put arrives, the observer's subscriptions may not all be in place
    # at the router; the round after that is conclusive: its control put followed its
    # forged puts through the router, in order, on the sender's one link.
    while not put_round(n):
        n += 1
        if time.monotonic() > deadline:
            raise SecurityError(
                f"probe: the allowed put on {control_key} never arrived within "
                f"{timeout_s:g} s, so a missing forged put proves nothing"
            )
    while not put_round(n + 1):
        n += 1
        if time.monotonic() > deadline:
            raise SecurityError(f"probe: the control put on {control_key} stopped arriving")
    with changed:
        return [k for k in forged_keys if k in seen]


def forged_keys_for(scn: Scenario, robot: str) -> list[str]:
    """Keys a compromised ``robot`` must not be able to put on: every other robot's
    ``tx``, ``world/cmd`` and ``telemetry``, every ``rx`` link, every pose (published or
    delivered ahead)."""
    fleet = scn.fleet
    out: list[str] = []
    for rid in scn.robots:
        if rid != robot:
            out += [wire.key_tx(fleet, rid), wire.key_cmd(fleet, rid)]
            out.append(wire.key_telemetry(fleet, rid))
        out += [wire.key_pose(fleet, rid), wire.key_pose_next(fleet, rid)]
    out += [wire.key_rx(fleet, r, s) for s, r in scn.links]
    return out
