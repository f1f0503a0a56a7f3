"""A follower written from docs/protocol.md alone: ``python -m conformance.agent
--connect ENDPOINT --robot ID``. Delay mode ``none`` on an exact clock; its controller is a
handling-point feedback linearisation with the slot's velocity fed forward (not the
paper's MPC: the protocol does not prescribe a controller). Runs until SIGTERM/SIGINT."""

from __future__ import annotations

import argparse
import math
import os
import resource
import signal
import struct
import threading
import time

from conformance.wire_min import (
    error_eq10,
    key,
    pack,
    session,
    state_crc,
    traj_rows,
    unpack,
)

GAIN = 1.0  # [1/s]: the error decays as exp(-GAIN·t)
POSE_TIMEOUT_S = 0.02


class Follower:
    def __init__(self, endpoint: str, robot: str) -> None:
        self.s = session(endpoint)
        self.robot = robot
        replies = []
        while not replies:  # the emulator serves the validated scenario
            replies = [r.ok for r in self.s.get("synform/*/scenario", timeout=2.0) if r.ok]
        scn = unpack(replies[0].payload.to_bytes(), "scenario")["scenario"]
        self.fleet, self.period = scn["fleet"], scn["period_s"]
        me = scn["robots"][robot]
        assert me["leader"] and me["delay_mode"] == "none", "this stand-in implements 'none'"
        assert me["clock"] == {"offset_s": 0.0, "drift_ppm": 0.0, "events": []}
        self.leader = me["leader"]
        self.rho, self.phi = me["rho_m"], math.radians(me["phi_deg"])
        ctl = scn["controller"]
        self.d, self.v_max, self.w_max = ctl["d_m"], ctl["v_max_mps"], ctl["w_max_radps"]
        self.epoch = time.time_ns() // 1000
        self.newest: dict | None = None
        self.lock = threading.Lock()
        self.t0: float | None = None
        self.started = threading.Event()
        self.s.declare_subscriber(key(self.fleet, "rx", robot, self.leader), self._on_rx)
        self.first = self.s.declare_subscriber(key(self.fleet, "world/pose", robot), self._on_pose)
        self.token = self.s.liveliness().declare_token(key(self.fleet, "alive/agent", robot))
        self.cmd = self.s.declare_publisher(key(self.fleet, "world/cmd", robot))
        self.tx = self.s.declare_publisher(key(self.fleet, "tx", robot))
        self.tel = self.s.declare_publisher(key(self.fleet, "telemetry", robot))

    def _on_pose(self, sample) -> None:
        """T = 0 is the arrival of the first pose the world publishes."""
        now = time.monotonic()
        if self.t0 is None and unpack(sample.payload.to_bytes(), "pose") is not None:
            self.t0 = now
            self.started.set()

    def _on_rx(self, sample) -> None:
        m = unpack(sample.payload.to_bytes(), "state")
        if m is None or m.get("robot") != self.leader:
            return
        traj = m.get("traj")
        if not isinstance(traj, bytes) or len(traj) != m["rows"] * 40:
            return
        crc = state_crc(m["robot"], m["epoch"], m["seq"], m["stime"], m["period"], m["rows"], traj)
        if crc != m["crc"]:
            return
        with self.lock:
            old = self.newest
            if old is None or m["epoch"] != old["epoch"] or m["seq"] > old["seq"]:
                self.newest = {**m, "rows_": traj_rows(traj, m["rows"])}

    def _leader_now(self, local_s: float) -> tuple[tuple[float, ...], int, float] | None:
        """Delay mode ``none``: the newest message, evaluated round((now − stime)/δ) rows on
        (held past its last row with the last row's command)."""
        with self.lock:
            m = self.newest
        if m is None:
            return None
        ahead = max(0, round((local_s - m["stime"]) / m["period"]))
        rows = m["rows_"]
        x, y, th, v, w = rows[min(ahead, len(rows) - 1)]
        extra = (ahead - (len(rows) - 1)) * m["period"] if ahead >= len(rows) else 0.0
        if extra:
            if abs(w) < 1e-9:
                x, y = x + v * extra * math.cos(th), y + v * extra * math.sin(th)
            else:
                x += v / w * (math.sin(th + w * extra) - math.sin(th))
                y -= v / w * (math.cos(th + w * extra) - math.cos(th))
                th += w * extra
        return (x, y, th, v, w), m["seq"], float(ahead)

    def _control(self, pose, leader) -> tuple[tuple[float, float], tuple[float, float, float]]:
        e = error_eq10(pose, leader[:3], self.rho, self.phi, self.d)
        _, _, thj, vj, wj = leader
        # Velocity of the slot's handling point (d/dt of eq. 10's target), world frame.
        qx = vj * math.cos(thj) + wj * (
            self.rho * math.sin(self.phi + thj) - self.d * math.sin(thj)
        )
        qy = vj * math.sin(thj) + wj * (
            -self.rho * math.cos(self.phi + thj) + self.d * math.cos(thj)
        )
        c, s = math.cos(pose[2]), math.sin(pose[2])
        v = c * qx + s * qy + GAIN * e[0]
        w = (-s * qx + c * qy + GAIN * e[1]) / self.d
        clip = lambda val, lim: max(-lim, min(lim, val))  # noqa: E731
        return (clip(v, self.v_max), clip(w, self.w_max)), e

    def run(self, stop: threading.Event) -> None:
        while not self.started.wait(0.05):
            if stop.is_set():
                return
        self.first.undeclare()
        k = 0
        while not stop.is_set():
            due = self.t0 + k * self.period
            time.sleep(max(0.0, due - time.monotonic()))
            woke = time.monotonic()
            local_s = k * self.period  # an exact clock: its wall time is its true time
            q0 = time.monotonic()
            replies = [r.ok for r in self.s.get(key(self.fleet, "world/pose", self.robot),
                                                 timeout=POSE_TIMEOUT_S) if r.ok]  # fmt: skip
            rtt_ms = 1e3 * (time.monotonic() - q0)
            pose_msg = unpack(replies[0].payload.to_bytes(), "pose") if replies else None
            est = self._leader_now(local_s)
            tel = {"action": "no_pose", "status": "waiting" if est is None else "fresh",
                   "vel": 0.0, "omega": 0.0, "e_x": None, "e_y": None, "e_theta": None,
                   "seq_used": None if est is None else est[1],
                   "ahead_steps": None if est is None else est[2]}  # fmt: skip
            if pose_msg is not None:
                pose = (pose_msg["x"], pose_msg["y"], pose_msg["theta"])
                if est is None:
                    (v, w), tel["action"] = (0.0, 0.0), "brake"
                else:
                    (v, w), e = self._control(pose, est[0])
                    tel |= {"action": "control", "e_x": e[0], "e_y": e[1], "e_theta": e[2]}
                tel |= {"vel": v, "omega": w}
                self.cmd.put(pack("cmd", robot=self.robot, epoch=self.epoch, step=k, vel=v,
                                  omega=w))  # fmt: skip
                row = struct.pack("<5d", *pose, v, w)  # one row: its state now
                self.tx.put(pack("state", robot=self.robot, epoch=self.epoch, seq=k,
                                 stime=local_s, period=self.period, rows=1, traj=row,
                                 crc=state_crc(self.robot, self.epoch, k, local_s,
                                               self.period, 1, row)))  # fmt: skip
            ru = resource.getrusage(resource.RUSAGE_SELF)
            self.tel.put(pack(
                "telemetry", robot=self.robot, epoch=self.epoch, step=k, pid=os.getpid(),
                t_local=local_s, idx=None, syn_point=False, solve_ms=None,
                jitter_ms=1e3 * (woke - due), pose_rtt_ms=rtt_ms if replies else None,
                tick_ms=1e3 * (time.monotonic() - woke), deadline_misses=0, skipped_ticks=0,
                counters={}, cpu_s=ru.ru_utime + ru.ru_stime, rss_mb=ru.ru_maxrss / 1024, **tel,
            ))  # fmt: skip
            k += 1

    def close(self) -> None:
        self.token.undeclare()
        self.s.close()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", required=True)
    ap.add_argument("--robot", required=True)
    args = ap.parse_args()
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    f = Follower(args.connect, args.robot)
    print(f"{args.robot}: joined fleet {f.fleet}", flush=True)
    try:
        f.run(stop)
    finally:
        f.close()


if __name__ == "__main__":
    main()
