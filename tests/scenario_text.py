"""TOML for the small formations tests run: a straight leader and followers one metre behind
(each starting half a metre beside the previous one, so no footprints overlap)."""

from __future__ import annotations


def star_robots(*followers: str, phi_deg: float = 0.0) -> str:
    """``[robots.*]`` tables: a leader driving straight at 1 m/s and ``followers`` on it."""
    out = ["[robots.leader]", "reference = { v_mps = 1.0, w_radps = 0.0 }"]
    for i, f in enumerate(followers):
        out += [f"[robots.{f}]", 'leader = "leader"', "rho_m = 1.0", f"phi_deg = {phi_deg}"]
        out += [f"pose = {{ x_m = -1.0, y_m = {0.5 * i}, theta_deg = 0.0 }}"]
    return "\n".join(out) + "\n"
