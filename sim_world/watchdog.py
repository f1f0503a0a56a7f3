"""The world's watchdog (pure): whom it brakes, and which agents fell silent.

Decided once a period of true time (:meth:`Watchdog.period`): a robot whose agent's
liveliness token is gone brakes within its bounds (its own actuator watchdog,
``GroundTruth.brake``), while a live agent's command is held however long it stays; a live
agent that sent no command for ``SILENT_PERIODS`` periods (since T = 0, its return or its
last command) starts a silent spell, counted and noted once per spell. A world that was
down brakes every robot from the last instant it knew of (:meth:`Watchdog.resume`): no
command reached any actuator meanwhile. The shell only reports token changes and commands.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from synform.sim_world.ground_truth import GroundTruth

SILENT_PERIODS = 5  # a live agent without a command for this long is silent (warned, counted)


@dataclass
class Watchdog:
    robots: tuple[str, ...]
    period_s: float
    alive: set[str] = field(default_factory=set)  # robots whose agent's token is there
    last_cmd_s: dict[str, float] = field(default_factory=dict)  # true time of the last command
    silent: set[str] = field(default_factory=set)  # robots in a silent spell now
    silent_spells: dict[str, int] = field(default_factory=dict)
    early_commands: dict[str, int] = field(default_factory=dict)  # commands before T = 0

    def __post_init__(self) -> None:
        for counts in (self.silent_spells, self.early_commands):
            for rid in self.robots:
                counts.setdefault(rid, 0)

    @property
    def all_alive(self) -> bool:
        return len(self.alive) == len(self.robots)

    def liveness(self, rid: str, alive: bool, t_s: float | None) -> str | None:
        """A token change of ``rid``'s agent; the run's event for it (None before T = 0,
        ``t_s`` None, or if nothing changed)."""
        if rid not in self.robots or (rid in self.alive) == alive:
            return None
        (self.alive.add if alive else self.alive.discard)(rid)
        if t_s is None:
            return None
        if alive:  # a restarted agent's silence counts from its return
            self.last_cmd_s[rid] = t_s
        return "robot_alive" if alive else "robot_lost"

    def command(self, rid: str, t_s: float) -> None:
        """An accepted command of ``rid`` at ``t_s``."""
        self.last_cmd_s[rid] = t_s

    def early(self, rid: str) -> None:
        """A command before T = 0 (an unknown id grows nothing)."""
        if rid in self.early_commands:
            self.early_commands[rid] += 1

    def period(self, gt: GroundTruth, t_s: float) -> list[str]:
        """This period's decisions at ``t_s``: brake the lost robots, start silent spells
        (noted in ``gt``). Returns the robots whose silent spell starts now."""
        for rid in gt.brake(t_s, [r for r in self.robots if r not in self.alive]):
            gt.note(t_s, "watchdog_stop", robot=rid)
        limit = SILENT_PERIODS * self.period_s
        started = []
        for rid in self.robots:
            quiet = rid in self.alive and t_s - self.last_cmd_s.get(rid, 0.0) > limit
            if quiet and rid not in self.silent:
                self.silent.add(rid)
                self.silent_spells[rid] += 1
                gt.note(t_s, "agent_silent", robot=rid)
                started.append(rid)
            elif not quiet:
                self.silent.discard(rid)
        return started

    def resume(self, gt: GroundTruth, t_s: float) -> None:
        """The world is back at ``t_s`` after an outage from ``gt.now_s`` (its last known
        instant): every robot braked once a period meanwhile, since no command reached
        its actuators; silences count from the return."""
        from_s = gt.now_s
        k = 1
        while from_s + k * self.period_s <= t_s + 1e-9:
            at = from_s + k * self.period_s
            for rid in gt.brake(at, self.robots):
                gt.note(at, "watchdog_stop", robot=rid)
            k += 1
        gt.advance(t_s)
        gt.note(t_s, "world_resumed", from_s=from_s)
        self.last_cmd_s = dict.fromkeys(self.robots, t_s)

    def lost_while_down(self, gt: GroundTruth, seen: set[str], t_s: float) -> list[str]:
        """After :meth:`resume`: the agents alive at the checkpoint whose tokens have not
        shown up since (``seen``, by ``t_s``) were lost while the world was down."""
        gone = sorted(self.alive - seen)
        for rid in gone:
            self.liveness(rid, False, t_s)
            gt.note(t_s, "robot_lost", robot=rid)
        return gone

    # -- checkpoints (sim_world.checkpoint) -----------------------------------------------

    def state(self) -> dict[str, Any]:
        return {
            "alive": sorted(self.alive),
            "last_cmd_s": dict(self.last_cmd_s),
            "silent": sorted(self.silent),
            "silent_spells": dict(self.silent_spells),
            "early_commands": dict(self.early_commands),
        }

    @classmethod
    def from_state(cls, robots: tuple[str, ...], period_s: float, s: dict[str, Any]) -> Watchdog:
        return cls(
            robots,
            period_s,
            alive=set(s["alive"]),
            last_cmd_s={str(r): float(t) for r, t in s["last_cmd_s"].items()},
            silent=set(s["silent"]),
            silent_spells={str(r): int(n) for r, n in s["silent_spells"].items()},
            early_commands={str(r): int(n) for r, n in s["early_commands"].items()},
        )
