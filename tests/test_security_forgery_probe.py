"""The forgery probe's judgement, on an in-process stand-in for the router: what it denies
is not reported, what it lets through is, and its lawful relay of the prober's own ``tx``
onto a follower's ``rx`` key is not mistaken for a forgery."""

from __future__ import annotations

from collections.abc import Callable

from synform.security.forgery_probe import probe_forgery

OWN_TX, RELAYED = "synform/demo/tx/f1", "synform/demo/rx/f3/f1"
FORGED = ["synform/demo/tx/f2", RELAYED, "synform/demo/world/cmd/f2"]


class Router:
    """Delivers the puts it allows to every subscriber under its prefix, and relays
    ``OWN_TX`` to ``RELAYED`` as the emulator relays a leader's message to its follower."""

    def __init__(self, allowed: set[str]) -> None:
        self.allowed = allowed
        self.subscribers: list[tuple[str, Callable[[str, bytes], None]]] = []

    def put(self, key: str, payload: bytes) -> None:
        if key in self.allowed:
            self._deliver(key, payload)
        if key == OWN_TX:
            self._deliver(RELAYED, payload)

    def _deliver(self, key: str, payload: bytes) -> None:
        for prefix, callback in self.subscribers:
            if key.startswith(prefix):
                callback(key, payload)

    def subscribe(self, key: str, callback: Callable[[str, bytes], None]) -> None:
        self.subscribers.append((key.removesuffix("**"), callback))


def _probe(router: Router) -> list[str]:
    return probe_forgery(router, router, "synform/demo/**", OWN_TX, FORGED, timeout_s=2.0)


def test_a_relayed_copy_of_the_probers_own_put_is_not_a_forgery() -> None:
    assert _probe(Router({OWN_TX})) == []


def test_forged_puts_that_get_through_are_reported() -> None:
    leaky = Router({OWN_TX, "synform/demo/tx/f2", RELAYED})
    assert sorted(_probe(leaky)) == sorted(["synform/demo/tx/f2", RELAYED])
