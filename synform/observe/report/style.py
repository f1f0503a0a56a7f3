"""One look for every run: robot colours and series names shared by report figures and Rerun.

Pure (no matplotlib, no rerun), so both back ends import it.
"""

from __future__ import annotations

from collections.abc import Iterable

# Tableau 10: distinguishable on white paper and on the viewer's dark background.
PALETTE_HEX = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#7f7f7f",
    "#bcbd22",
    "#17becf",
)
ERROR_COMPONENTS = ("e_x", "e_y", "e_theta")  # eq. 10
ERROR_LABELS = ("$e_x$ [m]", "$e_y$ [m]", r"$e_\theta$ [rad]")
ERROR_COLORS_HEX = ("#1f77b4", "#d62728", "#2ca02c")  # e_x, e_y, e_θ in every figure
# Leader-estimate status (agents.delay.source.Status) -> colour, in the viewer and the report.
SYNC_STATE_HEX = {
    "fresh": "#2ca02c",
    "predicted": "#ffbb3c",
    "waiting": "#9a9a9a",
    "stale": "#d62728",
    "hold": "#9467bd",
    "stopping": "#ff7f0e",
}


def robot_colors_hex(robots: Iterable[str]) -> dict[str, str]:
    """Colour of each robot by its position in the scenario (the same robot, the same colour)."""
    return {rid: PALETTE_HEX[i % len(PALETTE_HEX)] for i, rid in enumerate(robots)}


def hex_to_rgb(color: str) -> tuple[int, int, int]:
    c = color.lstrip("#")
    return int(c[0:2], 16), int(c[2:4], 16), int(c[4:6], 16)
