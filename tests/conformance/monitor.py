"""A read-only monitor written from docs/protocol.md alone: it groups the world's pose
publications into rounds (every pose of one round carries the same ``t``, the publication
time) and computes each follower's eq. 5 formation error per round."""

from __future__ import annotations

import math
import threading

from conformance.wire_min import key, session, slot, unpack


class Monitor:
    def __init__(self, endpoint: str, scenario: dict) -> None:
        self.scn = scenario
        self.robots = scenario["robots"]
        self.rounds: dict[float, dict[str, tuple[float, float, float]]] = {}
        self._lock = threading.Lock()
        self.s = session(endpoint)
        self.s.declare_subscriber(key(scenario["fleet"], "world/pose/*"), self._on_pose)

    def _on_pose(self, sample) -> None:
        p = unpack(sample.payload.to_bytes(), "pose")
        if p is None or p["robot"] not in self.robots:
            return
        with self._lock:
            self.rounds.setdefault(p["t"], {})[p["robot"]] = (p["x"], p["y"], p["theta"])

    def errors(self) -> dict[float, dict[str, float]]:
        """t -> follower -> formation error [m], for every complete round."""
        out = {}
        with self._lock:
            rounds = dict(self.rounds)
        for t, poses in sorted(rounds.items()):
            if len(poses) != len(self.robots):
                continue
            out[t] = {}
            for rid, r in self.robots.items():
                if r["leader"] is None:
                    continue
                sx, sy = slot(poses[r["leader"]], r["rho_m"], math.radians(r["phi_deg"]))
                out[t][rid] = math.hypot(poses[rid][0] - sx, poses[rid][1] - sy)
        return out

    def close(self) -> None:
        self.s.close()
