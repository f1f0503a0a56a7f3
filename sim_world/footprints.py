"""Robots and obstacles as discs: clearances, contacts and the footprint metrics (pure).

A robot's footprint is a disc of its radius around its position; a static obstacle is a
disc too. Two footprints are in contact while they overlap (surface distance < 0); a contact
is counted once, when it begins, however long it lasts.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class Obstacle:
    """A static disc obstacle of the world."""

    x_m: float
    y_m: float
    radius_m: float


def surface_distance_m(
    a_xy: tuple[float, float], a_radius: float, b_xy: tuple[float, float], b_radius: float
) -> float:
    """Distance between the surfaces of two discs (negative while they overlap)."""
    return math.hypot(a_xy[0] - b_xy[0], a_xy[1] - b_xy[1]) - a_radius - b_radius


def obstacle_name(i: int) -> str:
    """How contact events name obstacle ``i`` (its index in the scenario's list)."""
    return f"obstacles.{i}"


@dataclass
class FootprintReport:
    """Per robot: nearest other robot (centre to centre) and nearest obstacle (surface to
    surface, None without obstacles) over the run; every contact that began."""

    min_separation_m: dict[str, float | None]
    min_obstacle_clearance_m: dict[str, float | None]
    collision_events: list[dict]


def footprint_report(
    t_s: Sequence[float],
    positions: Mapping[str, np.ndarray],
    radii: Mapping[str, float],
    obstacles: Sequence[Obstacle],
) -> FootprintReport:
    """Clearances and contacts of ``positions`` (per robot, an (n, 2) array sampled at
    ``t_s``); a contact is an event at the first sample of an overlap."""
    ids = list(positions)
    n = len(t_s)
    sep: dict[str, list[float]] = {rid: [] for rid in ids}
    clear: dict[str, list[float]] = {rid: [] for rid in ids}
    events: list[dict] = []
    xy = {rid: np.asarray(positions[rid], dtype=float).reshape(n, 2) for rid in ids}

    def contacts(who: str, whom: str, gap: np.ndarray, kind: str) -> None:
        touching = np.concatenate(([False], gap < 0.0, [False]))
        edges = np.diff(touching.astype(np.int8))
        for k0, k1 in zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0], strict=True):
            events.append(
                {
                    "t_s": float(t_s[k0]),
                    "who": who,
                    "whom": whom,
                    "kind": kind,
                    "overlap_m": float(-gap[k0:k1].min()),
                }
            )

    if n:
        for i, a in enumerate(ids):
            for b in ids[i + 1 :]:
                centre = np.hypot(*(xy[a] - xy[b]).T)
                sep[a].append(float(centre.min()))
                sep[b].append(float(centre.min()))
                contacts(a, b, centre - radii[a] - radii[b], "robot")
            for j, ob in enumerate(obstacles):
                gap = np.hypot(xy[a][:, 0] - ob.x_m, xy[a][:, 1] - ob.y_m) - radii[a] - ob.radius_m
                clear[a].append(float(gap.min()))
                contacts(a, obstacle_name(j), gap, "obstacle")
    events.sort(key=lambda e: (e["t_s"], e["who"], e["whom"]))
    return FootprintReport(
        {rid: min(v) if v else None for rid, v in sep.items()},
        {rid: min(v) if v else None for rid, v in clear.items()},
        events,
    )


def contacts_at(
    positions: Mapping[str, tuple[float, float]],
    radii: Mapping[str, float],
    obstacles: Sequence[Obstacle],
) -> set[tuple[str, str]]:
    """Every ``(who, whom)`` whose footprints overlap at one instant (``whom`` a robot id
    after ``who`` in ``positions``' order, or ``obstacles.<i>``)."""
    ids = list(positions)
    out = set()
    for i, a in enumerate(ids):
        for b in ids[i + 1 :]:
            if surface_distance_m(positions[a], radii[a], positions[b], radii[b]) < 0.0:
                out.add((a, b))
        for j, ob in enumerate(obstacles):
            if surface_distance_m(positions[a], radii[a], (ob.x_m, ob.y_m), ob.radius_m) < 0.0:
                out.add((a, obstacle_name(j)))
    return out
