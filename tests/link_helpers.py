"""Scenarios and traffic for the link-model tests (tests/test_link_*.py)."""

from __future__ import annotations

from typing import Any

from synform.assembly.links import build_links
from synform.network_emulator.link_models import Link
from synform.scenario.loading import scenario_from_dict
from synform.scenario.schema import Scenario

PERIOD_S = 0.1


def scenario(network: dict[str, Any], followers: tuple[str, ...] = ("f1", "f2")) -> Scenario:
    """A leader and its followers (all on leader->fX links) with ``network`` as given."""
    robots: dict[str, Any] = {"leader": {"reference": {"v_mps": 1.0, "w_radps": 0.0}}}
    for i, f in enumerate(followers):
        robots[f] = {"leader": "leader", "rho_m": 1.0, "phi_deg": 30.0, "delay_mode": "naive"}
        robots[f]["pose"] = {"x_m": -1.0, "y_m": 0.5 * i}  # footprints apart
    return scenario_from_dict({"period_s": PERIOD_S, "network": network, "robots": robots})


def links(network: dict[str, Any], seed: int = 0) -> dict[str, Link]:
    return {link.name: link for link in build_links(scenario(network), seed).values()}


def link(network: dict[str, Any], seed: int = 0, name: str = "leader->f1") -> Link:
    return links(network, seed)[name]


def send(lk: Link, n: int, interval_s: float = PERIOD_S, payload: bytes = b"state") -> list:
    """``n`` messages every ``interval_s`` from t = 0: [(sent_s, [(deliver_s, payload), ...])]."""
    return [(k * interval_s, lk.transmit(k * interval_s, payload)) for k in range(n)]


def delays_s(traffic: list) -> list[float]:
    return [t - sent for sent, copies in traffic for t, _ in copies]


def due_times(lk: Link, sent_at: list[float], payloads: list[bytes]) -> dict[bytes, float]:
    """Each payload's due delivery time under the seeded model ``lk`` for the send times
    ``sent_at`` (monotonic s, as a real emulator got them), on the same clock."""
    t0 = sent_at[0]
    return {
        p: at + t0
        for s, p in zip(sent_at, payloads, strict=True)
        for at, _ in lk.transmit(s - t0, p)
    }
