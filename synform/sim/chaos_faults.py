"""The chaos plan's faults in virtual time (``synform sim --chaos``), as the distributed shell
meets them (docs/reliability.md, "Chaos in virtual time"): kills and restarts of agents, the
world and the emulator, clock faults, pose outages and garbage floods.

:class:`ChaosFaults` is the fault half of the simulator's run state (``simulator._Sim``):
it acts on that state (robots, queue, links, events) through the run's own methods
(``_start``, ``_transmit``, ``_note``, ``_connected``); nothing here runs without it.
"""

from __future__ import annotations

import random
from collections.abc import Callable

from synform import assembly, wire
from synform.scenario.chaos_plan import ClockFault, FloodFault, KillFault, PoseFault
from synform.scenario.schema import Scenario
from synform.sim.events import FAULT
from synform.wire.fields import WireError
from synform.wire.garbage import garbage


def flood_routes(scn: Scenario) -> dict[str, tuple[str, str]]:
    """Flood key -> (who decodes it, robot or drop reason): ``tx`` (relayed to the
    sender's followers), ``rx`` / ``pose`` / ``clock`` (that agent), ``world``, or
    ``none`` (a pose publication key: no running process decodes a put there)."""
    fleet, out = scn.fleet, {}
    for rid in scn.robots:
        out[wire.key_tx(fleet, rid)] = ("tx", rid)
        out[wire.key_cmd(fleet, rid)] = ("world", "cmd_malformed")
        out[wire.key_pose(fleet, rid)] = ("none", rid)
        out[wire.key_pose_next(fleet, rid)] = ("pose", rid)
        out[wire.key_telemetry(fleet, rid)] = ("world", "telemetry_malformed")
        out[wire.key_clock_control(fleet, rid)] = ("clock", rid)
    for s, r in scn.links:
        out[wire.key_rx(fleet, r, s)] = ("rx", r)
    out[wire.key_chaos(fleet)] = ("world", "chaos_event_malformed")
    out[wire.key_emulator_stats(fleet)] = ("world", "emulator_stats_malformed")
    return out


def restart_epoch(t_s: float) -> int:
    """A restarted agent's epoch: its start in µs of true time (the process shell uses µs
    of wall time), so epochs grow across restarts."""
    return round(t_s * 1e6)


class ChaosFaults:
    """Fault injection for the simulator's run state (module docstring)."""

    def _chaos(self, t: float, i: int, kind: str, target: str, phase: str) -> None:
        assert self.chaos is not None and self.plan is not None
        self.chaos.append({"index": i, "fault": kind, "target": target, "t_s": t,
                           "phase": phase, "hold_s": self.plan.hold_s})  # fmt: skip
        self._note(t, f"chaos_{phase}", fault=kind, target=target, index=i)

    def _inject(self, t: float, i: int, f: KillFault | ClockFault | FloodFault | PoseFault) -> None:
        self._chaos(t, i, f.kind, f.target, "start")
        if isinstance(f, ClockFault):
            rb = self.robots[f.target]
            reached = rb.alive and self.emulator_up
            if reached and not rb.loop.offer_clock_fault(f.step_s, f.drift_ppm):
                rb.drop("clock_fault_full")
            self._chaos(t, i, f.kind, f.target, "end")
        elif isinstance(f, FloodFault):
            self._flood(t, i, f, 0, random.Random(self.plan.seed * 1_000_003 + i))  # type: ignore[union-attr]
        elif isinstance(f, PoseFault):
            targets = list(self.robots) if f.target == "*" else [f.target]
            self._pose_fault(targets, +1)
            self.queue.push(f.end_s, FAULT, (self._pose_end, i, f))
        else:
            self._kill(t, f.target)
            self.queue.push(f.end_s, FAULT, (self._restart, i, f))

    def _pose_fault(self, targets: list[str], change: int) -> None:
        for rid in targets:
            self.no_pose[rid] += change

    def _pose_end(self, t: float, i: int, f: PoseFault) -> None:
        self._pose_fault(list(self.robots) if f.target == "*" else [f.target], -1)
        self._chaos(t, i, f.kind, f.target, "end")

    def _kill(self, t: float, target: str) -> None:
        if target in self.down:
            self.down[target] += 1
        if target == "emulator":
            self.emulator_gen += 1
            for rid in self.robots:
                self._note(t, "robot_lost", robot=rid)
        elif target != "world":
            self.robots[target].alive = False
            if target in self.waiting:
                self.waiting.remove(target)
            self._note(t, "robot_lost", robot=target)

    def _restart(self, t: float, i: int, f: KillFault) -> None:
        target = f.target
        if target in self.down:
            self.down[target] -= 1
        if target == "world":
            pass
        elif target == "emulator":
            self.links = assembly.build_links(self.scn, self.seed)  # a new router: from the seed
            for rid in self.robots:
                self._note(t, "robot_alive", robot=rid)
        elif self._connected():
            self._start(target, t, epoch=restart_epoch(t))
            self._note(t, "robot_alive", robot=target)
        else:
            self.waiting.append(target)  # it waits for the world's first pose
        if self._connected():
            for rid in self.waiting:
                self._start(rid, t, epoch=restart_epoch(t))
                self._note(t, "robot_alive", robot=rid)
            self.waiting.clear()
        self._chaos(t, i, f.kind, target, "end")

    def _flood(self, t: float, i: int, f: FloodFault, n: int, rng: random.Random) -> None:
        """Payload ``n`` of a flood (round-robin over every key, as ``up --chaos``); the next
        one is queued ``1/rate_hz`` later while the flood lasts."""
        keys = list(self.flood_keys)
        key = keys[n % len(keys)]
        decode = self.flood_keys[key]
        rid = wire.key_last(key)
        template = self.valid.get(rid, self.valid[self.scn.order()[0]])[decode]
        payload = garbage(rng, decode, template)
        if self.emulator_up:
            self._garbage(t, key, decode, payload)
        nxt = f.at_s + (n + 1) / f.rate_hz
        if nxt < f.end_s:
            self.queue.push(nxt, FAULT, (self._flood, i, f, n + 1, rng))
        else:
            self._chaos(t, i, f.kind, f.target, "end")

    def _garbage(
        self, t: float, key: str, decode: Callable[[bytes], object], payload: bytes
    ) -> None:
        """One flood payload at its receiver's real decoder (a counted drop)."""
        who, name = self.flood_routes[key]
        if who == "tx":  # the emulator relays without decoding: the followers decode it
            self._transmit(t, name, payload)
            return
        if who == "none" or (who == "world" and not self.world_up):
            return
        if who != "world" and not self.robots[name].alive:
            return
        try:
            decode(payload)
        except WireError:
            if who == "world":
                self.world_drops[name] = self.world_drops.get(name, 0) + 1
            else:
                reason = {"rx": "decode_errors", "pose": "pose_malformed",
                          "clock": "clock_fault_malformed"}[who]  # fmt: skip
                self.robots[name].drop(reason)
            return
        self.garbage_accepted += 1
