"""Scenario -> the formation's links: one :class:`Link` per leader -> follower edge, with its
schedule of configurations.
"""

from __future__ import annotations

from synform.network_emulator.link_models import Link
from synform.scenario.schema import Scenario


def build_links(scn: Scenario, seed: int) -> dict[tuple[str, str], Link]:
    """One seeded link per (leader, follower) pair of the formation tree, with its
    scenario schedule (``network`` defaults, ``links`` overrides, ``faults`` windows)."""
    return {
        (s, r): Link(
            s,
            r,
            scn.link_schedule(s, r),
            period_s=scn.period_s,
            dmax_s=scn.network.dmax_s,
            seed=seed,
        )
        for s, r in scn.links
    }
