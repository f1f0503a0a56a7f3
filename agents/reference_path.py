"""The root robot's reference path (beyond the paper): where Alg. 1's virtual leader sits.

Alg. 1 puts the root's virtual leader at the root's own pose, moving with ``(v_r, ω_r)``:
the root then only tracks velocities, and after a detour (around an obstacle) it carries
on from wherever the detour left it. Here the virtual leader sits on the path the root
would drive from its first pose under ``(v_r, ω_r)`` (a line, or a circle of radius
``v_r/ω_r``), at the point nearest the root, heading along it: the root's position error
to its path is tracked, so it returns to the path after a detour, and on the path the
error is zero as before. The along-path position is the root's own progress (path
following, not a timed trajectory), so a root held up by an obstacle does not then race to
catch up with a clock.
"""

from __future__ import annotations

import math

_LINE = 1e-9  # |ω_r| below this (or a radius beyond 1/_LINE m): a straight path


def path_pose(
    origin: tuple[float, float, float],
    reference: tuple[float, float],
    position: tuple[float, float],
) -> tuple[float, float, float]:
    """The pose on the path from ``origin`` under ``reference = (v_r, ω_r)`` nearest to
    ``position``, heading along the path (its heading at the origin rotated by the angle
    travelled). A path that is a point (``v_r = 0``) has the origin's heading."""
    x0, y0, th0 = origin
    v, w = reference
    px, py = position
    if abs(w) < _LINE or abs(v) > abs(w) / _LINE:
        c, s = math.cos(th0), math.sin(th0)
        along = (px - x0) * c + (py - y0) * s
        return x0 + along * c, y0 + along * s, th0
    radius = v / w  # signed: the centre is on the left for v/ω > 0
    cx, cy = x0 - radius * math.sin(th0), y0 + radius * math.cos(th0)
    if radius == 0.0 or (px == cx and py == cy):
        return x0, y0, th0
    turned = math.atan2(py - cy, px - cx) - math.atan2(y0 - cy, x0 - cx)
    c, s = math.cos(turned), math.sin(turned)
    return (
        cx + c * (x0 - cx) - s * (y0 - cy),
        cy + s * (x0 - cx) + c * (y0 - cy),
        th0 + turned,
    )
