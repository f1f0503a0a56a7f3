"""The scenario as a whole (:class:`Scenario`): robots, controller, network and the rules that
tie them together (a tree formation, delay bounds the horizon can reach).
"""

from __future__ import annotations

import math
from typing import Annotated

from pydantic import (
    Field,
    PrivateAttr,
    ValidationInfo,
    field_validator,
    model_validator,
)

from synform.agents.delay import DELAY_MODES
from synform.messages import ID_PATTERN, ROBOT_ID
from synform.scenario import plugins
from synform.scenario.fields import Positive, _Strict
from synform.scenario.network import DelayCfg, LinkSetup, NetworkCfg, bound_problem, pattern_matches
from synform.scenario.robots import ControllerCfg, ObstacleCfg, RobotCfg, SyncCfg
from synform.scenario.world import MODELS, WorldCfg, world_problem

BUILTIN_CONTROLLERS = ("mpc", "io_linearization")


class Scenario(_Strict):
    name: str = "scenario"
    description: str = ""
    fleet: Annotated[str, Field(pattern=f"^{ID_PATTERN}$")] = "demo"
    seed: Annotated[int, Field(ge=0, le=2**32 - 1)] = 0
    duration_s: Annotated[float, Field(gt=0.0, le=86_400.0)] = 60.0
    period_s: Annotated[float, Field(ge=1e-3, le=10.0)] = 0.1  # δ
    settle_threshold_m: Positive = 0.1
    steady_window_s: Positive = 10.0
    controller: ControllerCfg = ControllerCfg()
    network: NetworkCfg = NetworkCfg()
    sync: SyncCfg = SyncCfg()
    obstacles: tuple[ObstacleCfg, ...] = ()
    world: WorldCfg | None = None  # every robot's world models (docs/scenario.md, "World")
    robots: dict[str, RobotCfg]
    # Folders (relative to the scenario's file) put ahead on sys.path for its plugins.
    plugin_paths: tuple[str, ...] = ()
    _plugins: dict[str, plugins.Plugin] = PrivateAttr(default_factory=dict)

    @field_validator("plugin_paths")
    @classmethod
    def _absolute(cls, v: tuple[str, ...], info: ValidationInfo) -> tuple[str, ...]:
        return plugins.absolute_paths(v, (info.context or {}).get("base_dir"))

    @property
    def plugins(self) -> dict[str, plugins.Plugin]:
        """The resolved plugins by the field that names them (``robots.f1.controller``)."""
        return self._plugins

    # -- derived --------------------------------------------------------------------------

    @property
    def dmin_steps(self) -> int:
        return math.floor(self.network.dmin_s / self.period_s + 1e-9)

    @property
    def dmax_steps(self) -> int:
        return math.ceil(self.network.dmax_s / self.period_s - 1e-9)

    @property
    def links(self) -> list[tuple[str, str]]:
        """Directed links (leader, follower) of the formation tree, in robot order."""
        return [(r.leader, rid) for rid, r in self.robots.items() if r.leader is not None]

    def link_setup(self, sender: str, receiver: str) -> LinkSetup:
        """The link's configuration outside fault windows: defaults, then ``links``."""
        setup = LinkSetup.defaults(self.network)
        for i, entry in enumerate(self.network.links):
            if pattern_matches(entry.match, sender, receiver):
                setup = setup.layered(entry.changes(), f"network.links.{i}")
        return setup

    def link_schedule(self, sender: str, receiver: str) -> tuple[tuple[float, LinkSetup], ...]:
        """``(start_s, setup)`` segments covering [0, inf): the faults active from each
        start on, applied in file order over :meth:`link_setup`."""
        base = self.link_setup(sender, receiver)
        faults = [
            (i, f)
            for i, f in enumerate(self.network.faults)
            if pattern_matches(f.match, sender, receiver)
        ]
        edges = {0.0}
        for _, f in faults:
            edges.add(f.at_s)
            if f.for_s is not None:
                edges.add(f.at_s + f.for_s)
        out = []
        for start in sorted(edges):
            setup = base
            for i, f in faults:
                if f.at_s <= start and (f.for_s is None or start < f.at_s + f.for_s):
                    setup = setup.layered(f.changes(), f"network.faults.{i}")
            out.append((start, setup))
        return tuple(out)

    def link_delay(self, sender: str, receiver: str) -> DelayCfg:
        return self.link_setup(sender, receiver).delay

    def order(self) -> list[str]:
        """Robot ids with every leader before its followers."""
        depth = {rid: len(self.chain(rid)) for rid in self.robots}
        return sorted(self.robots, key=lambda rid: depth[rid])

    def chain(self, rid: str) -> list[str]:
        """Leaders above ``rid`` up to the root (validated acyclic)."""
        out, cur = [], self.robots[rid].leader
        while cur is not None:
            out.append(cur)
            cur = self.robots[cur].leader
        return out

    @model_validator(mode="after")
    def _check(self) -> Scenario:
        if not self.robots:
            raise ValueError("robots: at least one robot is needed")
        self._resolve_plugins()
        for rid, r in self.robots.items():
            where = f"robots.{rid}"
            if not ROBOT_ID.match(rid):
                raise ValueError(f"{where}: id must match {ROBOT_ID.pattern}")
            if r.leader is None:
                if r.reference is None:
                    raise ValueError(f"{where}.reference: the root robot needs v_mps, w_radps")
                if r.controller == "io_linearization":  # eq. 31 divides by ρ_d·cos φ_d = 0
                    raise ValueError(
                        f"{where}.controller: io_linearization (eq. 31) is for followers; "
                        "the root needs mpc"
                    )
                continue
            if r.leader not in self.robots:
                raise ValueError(f"{where}.leader: no robot {r.leader!r}")
            if r.rho_m is None or r.phi_deg is None:
                raise ValueError(f"{where}: a follower needs rho_m and phi_deg")
            if r.reference is not None:
                raise ValueError(f"{where}.reference: only the root has a reference")
            if r.controller == "io_linearization" and abs(math.cos(r.phi_rad)) < 1e-3:
                raise ValueError(f"{where}.phi_deg: eq. 31 divides by cos(phi); |phi| < 90")
        for rid in self.robots:
            seen, cur = {rid}, self.robots[rid].leader
            while cur is not None:
                if cur in seen:
                    raise ValueError(f"robots.{rid}.leader: the formation has a cycle")
                seen.add(cur)
                cur = self.robots[cur].leader
        net = self.network
        if net.dmin_s > net.dmax_s:
            raise ValueError(f"network.dmin_s {net.dmin_s} > network.dmax_s {net.dmax_s}")
        for kind, entries in (("links", net.links), ("faults", net.faults)):
            for i, entry in enumerate(entries):
                if not any(pattern_matches(entry.match, s, r) for s, r in self.links):
                    raise ValueError(f"network.{kind}.{i}.match: {entry.match!r} matches no link")
        for s, r in self.links:
            for _, setup in self.link_schedule(s, r):
                problem = bound_problem(setup, net, self.period_s, f"{s}->{r}")
                if problem:
                    raise ValueError(problem)
        reach = self.controller.horizon + self.controller.extrapolation_steps
        buffered = [
            rid
            for rid, r in self.robots.items()
            if r.leader is not None and r.delay_mode in ("buffer", "syn_point", "envelope")
        ]
        if buffered and reach < self.dmax_steps:
            raise ValueError(
                f"controller.horizon: {self.controller.horizon} periods (+ "
                f"{self.controller.extrapolation_steps} extrapolated) cannot reach "
                f"network.dmax_s ({self.dmax_steps} periods) for {buffered[0]}; raise the "
                f"horizon or controller.extrapolation_steps"
            )
        self._check_footprints()
        horizon_s = self.controller.horizon * self.period_s
        problem = world_problem(self.world, {r: c.world for r, c in self.robots.items()}, horizon_s)
        if problem:
            raise ValueError(problem)
        return self

    def _resolve_plugins(self) -> None:
        """Every robot's controller and delay mode, and every world model, that is not a
        built-in, resolved once."""
        plugins.add_paths(self.plugin_paths)
        for rid, r in self.robots.items():
            for name, builtin, kind, key in (
                (r.controller, BUILTIN_CONTROLLERS, plugins.CONTROLLERS, "controller"),
                (r.delay_mode, DELAY_MODES, plugins.ESTIMATORS, "delay"),
            ):
                field = f"robots.{rid}.{'delay_mode' if key == 'delay' else key}"
                params = r.controller_params if key == "controller" else r.delay_params
                if name in builtin:
                    if params:
                        raise ValueError(
                            f"robots.{rid}.{key}_params: the built-in {name} takes no params "
                            "(it is configured by the scenario's tables)"
                        )
                    continue
                if key == "delay" and r.leader is None:
                    continue  # the root estimates no leader
                self._plugins[field] = plugins.resolve(name, kind, field, builtin)
        tables = {"world": self.world} | {
            f"robots.{r}.world": c.world for r, c in self.robots.items()
        }
        top = self.world.model if self.world is not None else None
        for where, cfg in tables.items():
            if cfg is None:
                continue
            model = top if cfg.model is None else cfg.model  # a robot's params: the top's model
            if model is None or model in MODELS:
                if cfg.model_params:
                    raise ValueError(
                        f"{where}.model_params: the built-in unicycle takes no params "
                        "(it is configured by the world's tables)"
                    )
                continue
            if cfg.model is None:
                continue  # the top level's model, resolved there
            field = f"{where}.model"
            self._plugins[field] = plugins.resolve(cfg.model, plugins.WORLD_MODELS, field, MODELS)

    def world_model_field(self, rid: str) -> str | None:
        """The field that names robot ``rid``'s world model, if one does."""
        own = self.robots[rid].world
        if own is not None and own.model is not None:
            return f"robots.{rid}.world.model"
        return "world.model" if self.world is not None and self.world.model else None

    def robot_world(self, rid: str) -> WorldCfg | None:
        """Robot ``rid``'s world models: its own table over the scenario's."""
        own = self.robots[rid].world
        return own.over(self.world) if own is not None else self.world

    def _check_footprints(self) -> None:
        """No robot starts overlapping another robot or an obstacle."""
        ids = list(self.robots)
        for i, a in enumerate(ids):
            ra = self.robots[a]
            at = (ra.pose.x_m, ra.pose.y_m)
            for b in ids[i + 1 :]:
                rb = self.robots[b]
                if math.dist(at, (rb.pose.x_m, rb.pose.y_m)) < ra.radius_m + rb.radius_m:
                    raise ValueError(
                        f"robots.{b}.pose: its footprint overlaps robots.{a}'s at the start"
                    )
            for j, ob in enumerate(self.obstacles):
                if math.dist(at, (ob.x_m, ob.y_m)) < ra.radius_m + ob.radius_m:
                    raise ValueError(f"robots.{a}.pose: the robot starts inside obstacles.{j}")
