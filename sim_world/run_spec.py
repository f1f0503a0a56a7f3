"""What the world and the metrics know of a run, as plain values (built by the assembly)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from synform.sim_world.footprints import Obstacle
from synform.sim_world.world import World
from synform.sim_world.world_models import RobotWorld


@dataclass(frozen=True)
class RobotSpec:
    """One robot as the world sees it: where it starts, whom it follows and where (eq. 5)."""

    pose: tuple[float, float, float]  # initial (x [m], y [m], θ [rad])
    leader: str | None = None  # None: the root
    rho_m: float = 0.0  # ρ_d
    phi_rad: float = 0.0  # φ_d
    controller: str = "mpc"
    delay_mode: str = "none"
    radius_m: float = 0.2  # the robot's footprint, a disc
    sensing_range_m: float = 4.0  # its range sensor sees objects whose surface is nearer
    senses: bool = True  # its controller avoids what it senses: the world reads its sensor
    limits: tuple[float, float] | None = None  # saturating motors: (|v| max, |ω| max); None: ideal
    world: RobotWorld | None = None  # its world models (sim_world.world_models); None: ideal

    def actuate(self, command: tuple[float, float]) -> tuple[float, float]:
        """The velocity its motors produce for ``command``: clipped at ``limits``, if any."""
        if self.limits is None:
            return command
        (v, w), (v_max, w_max) = command, self.limits
        return max(-v_max, min(v_max, v)), max(-w_max, min(w_max, w))


@dataclass(frozen=True)
class RunSpec:
    """A run: its robots (every leader before its followers), timing, the settle rule and the
    actuator bounds the world's watchdog brakes within."""

    name: str
    period_s: float  # δ
    duration_s: float
    robots: Mapping[str, RobotSpec]
    settle_threshold_m: float = 0.1
    steady_window_s: float = 10.0
    a_v_max_mps2: float = 5.0
    a_w_max_radps2: float = 5.0
    fault_windows: tuple[Mapping[str, object], ...] = ()  # the scenario's link fault windows
    obstacles: tuple[Obstacle, ...] = ()  # static discs of the world
    seed: int = 0  # the world models' streams (sim_world.streams)
    _order: tuple[str, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_order", tuple(self.robots))

    def order(self) -> list[str]:
        """Robot ids, leaders before their followers."""
        return list(self._order)

    def new_world(self) -> World:
        """The world at the run's start: every robot at its initial pose, with its models."""
        poses = {rid: r.pose for rid, r in self.robots.items()}
        return World(poses, worlds=self.worlds(), seed=self.seed)

    def worlds(self) -> dict[str, RobotWorld | None]:
        """Each robot's world models (None: ideal)."""
        return {rid: r.world for rid, r in self.robots.items()}

    @property
    def links(self) -> list[tuple[str, str]]:
        """Directed links (leader, follower) of the formation tree, in robot order."""
        return [(r.leader, rid) for rid, r in self.robots.items() if r.leader is not None]
