"""Rerun logging of the project's own records; the only module that imports ``rerun``.

:class:`FormationLogger` turns one record at a time into Rerun entities, so the sim shell
(after a run, :func:`record_run`) and a live monitor (per telemetry or pose message) log the
same entities the same way. Entity paths (``docs/monitoring.md``):

map/reference                 the root's reference path (arc of (v_r, ω_r), Alg. 1), static
map/robots/<rid>              Arrows2D: true pose, heading as the arrow
map/trails/<rid>              LineStrips2D: the last ``trail_s`` seconds of true positions
map/slots/<fid>               Arrows2D ghost: the eq. 5 desired pose from the leader's true pose
map/links/<fid>               LineStrips2D: leader -> follower
map/syn_points/<fid>          Points2D: where the follower was at each syn point
series/formation_error_m/<fid>  Scalars (docs/metrics.md, from true poses)
series/tracking/<fid>         Scalars [e_x, e_y, e_theta] (eq. 10 as the robot computed it)
series/v_mps/<rid>, series/w_radps/<rid>, series/solve_ms/<rid>
series/sync/phase_error_s/<fid>  true time now - true time the used leader state was for
series/sync/offset_steps/<fid>  seq_used + ahead_steps - step: the leader step the estimate
                              is for, relative to the follower's own step (jumps at syn points)
series/syn_points/<fid>       SeriesPoints markers on the formation-error plot
sync/state/<fid>              StateChange: leader-estimate status (fresh, predicted, ...)
series/network/delay_ms/<s>/<r>   per-message link delay as a live monitor measured it
series/network/<counter>/<s>/<r>  the emulator's cumulative per-link counters (lost, ...)
series/network/lateness_ms    the emulator's delivery error, p50 and p99
log                           TextLog: syn points, sync-state and action changes, other events

Timelines: ``true_time`` (world / virtual time) on everything, and ``local/<rid>`` (the
robot's own skewed clock) on that robot's per-tick entities.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

from synform.messages import ROBOT_ID
from synform.observe.report.geometry import reference_path
from synform.observe.report.style import (
    ERROR_COLORS_HEX,
    ERROR_COMPONENTS,
    SYNC_STATE_HEX,
    hex_to_rgb,
    robot_colors_hex,
)
from synform.scenario.schema import Scenario
from synform.sim_world.footprints import Obstacle, contacts_at
from synform.sim_world.formation import desired_pose
from synform.sim_world.records import TickRecord, WorldSamples

APP_ID = "synform"


TRUE_TIME = "true_time"


ARROW_M = 1.0  # drawn length of a robot's heading arrow
# Thicknesses in UI points (negative radii in Rerun), so lines stay visible at any zoom.
ARROW_UI, BODY_UI, TRAIL_UI, LINK_UI, REFERENCE_UI, SYN_UI = -2.0, -5.0, -1.5, -1.0, -1.0, -4.0


GHOST_ALPHA = 90  # of 255: desired slots are drawn faint


LINK_RGBA = (170, 170, 170, 140)


REFERENCE_RGBA = (200, 200, 200, 110)
OBSTACLE_RGBA = (90, 90, 90, 230)
FOOTPRINT_ALPHA = 70
COLLISION_RGBA = (230, 20, 20, 255)
COLLISION_UI = -7.0


SYN_POINTS_MAX = 200  # map markers kept per follower


PLOTTED_LINK_COUNTERS = ("sent", "dropped", "delivered", "duplicated", "corrupted")


Pose = tuple[float, float, float]


def local_timeline(rid: str) -> str:
    """Name of the timeline that carries ``rid``'s own clock."""
    return f"local/{rid}"


def _finite(*values: float | None) -> bool:
    return all(v is not None and math.isfinite(v) for v in values)


def blueprint(scn: Scenario, network: bool = False) -> rrb.Blueprint:
    """The viewer layout: map and event log on the left, time series in tabs on the right.

    ``network`` adds a tab for what only a live monitor sees: link delays and the
    emulator's counters.
    """
    followers = [f for _, f in scn.links]
    tracking = [
        rrb.TimeSeriesView(origin=f"series/tracking/{f}", name=f"tracking error {f}")
        for f in followers
    ]
    formation = rrb.Vertical(
        rrb.TimeSeriesView(
            name="formation error [m]",
            contents=["series/formation_error_m/**", "series/syn_points/**"],
            plot_legend=rrb.PlotLegend(corner="RightTop"),
        ),
        rrb.TimeSeriesView(
            origin="series/v_mps", name="v [m/s]", plot_legend=rrb.PlotLegend(corner="RightBottom")
        ),
        rrb.TimeSeriesView(
            origin="series/w_radps",
            name="ω [rad/s]",
            plot_legend=rrb.PlotLegend(corner="RightBottom"),
        ),
        name="formation",
    )
    sync = rrb.Vertical(
        rrb.StateTimelineView(origin="sync/state", name="leader estimate"),
        rrb.TimeSeriesView(origin="series/sync/phase_error_s", name="phase error [s]"),
        rrb.TimeSeriesView(origin="series/sync/offset_steps", name="estimate offset [steps]"),
        row_shares=[2, 2, 2],
        name="sync",
    )
    tabs: list[rrb.Container | rrb.View] = [formation]
    if tracking:
        tabs.append(rrb.Grid(*tracking, name="tracking errors"))
    tabs += [sync, rrb.TimeSeriesView(origin="series/solve_ms", name="MPC solve [ms]")]
    if network:
        tabs.append(
            rrb.Vertical(
                rrb.TimeSeriesView(origin="series/network/delay_ms", name="link delay [ms]"),
                rrb.TimeSeriesView(origin="series/network/lost", name="lost (cumulative)"),
                rrb.TimeSeriesView(
                    origin="series/network/lateness_ms", name="emulator delivery error [ms]"
                ),
                name="network",
            )
        )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial2DView(origin="/", contents="/map/**", name="map (true poses)"),
                rrb.TextLogView(origin="log", name="events"),
                row_shares=[3, 1],
            ),
            rrb.Tabs(*tabs, name="series"),
            column_shares=[1, 1],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=TRUE_TIME),
    )


class FormationLogger:
    """Logs ticks, world samples and events of one formation to a Rerun stream.

    Call :meth:`tick`, :meth:`world` and :meth:`event` in any interleaving, each with its own
    time; the logger keeps only what it must (trails, last sync state, last formation
    error). Records with non-finite numbers or unknown robots are dropped and counted in
    ``dropped``.
    """

    def __init__(
        self,
        scn: Scenario,
        stream: rr.RecordingStream,
        trail_s: float = 30.0,
        reference_s: float | None = None,
    ) -> None:
        self.scn = scn
        self.stream = stream
        self.dropped = 0
        self._colors = {rid: hex_to_rgb(c) for rid, c in robot_colors_hex(scn.robots).items()}
        self._trails: dict[str, deque[tuple[float, float]]] = {
            rid: deque(maxlen=max(2, round(trail_s / scn.period_s))) for rid in scn.robots
        }
        self._status: dict[str, str] = {}
        self._action: dict[str, str] = {}
        self._pose: dict[str, Pose] = {}
        self._formation_error: dict[str, float] = {}
        self._syn_xy: dict[str, list[tuple[float, float]]] = {}
        self._links = set(scn.links)
        self._styled: set[str] = set()
        self._radii = {rid: r.radius_m for rid, r in scn.robots.items()}
        self._obstacles = tuple(Obstacle(o.x_m, o.y_m, o.radius_m) for o in scn.obstacles)
        self._contacts: set[tuple[str, str]] = set()
        self._collision_xy: list[tuple[float, float]] = []
        self._log_static(reference_s if reference_s is not None else scn.duration_s)

    # -- static styling -------------------------------------------------------------------

    def _log_static(self, reference_s: float) -> None:
        s = self.stream
        # Rerun's 2D views draw y downwards; mirroring the map's frame puts y up, as on paper,
        # while every entity keeps its true coordinates.
        s.log("map", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
        ref = reference_path(self.scn, reference_s)
        s.log(
            "map/reference",
            rr.LineStrips2D(
                [[p[0], p[1]] for p in ref], colors=[REFERENCE_RGBA], radii=[REFERENCE_UI]
            ),
            static=True,
        )
        if self._obstacles:  # discs in map units (positive radii)
            s.log(
                "map/obstacles",
                rr.Points2D(
                    [[o.x_m, o.y_m] for o in self._obstacles],
                    radii=[o.radius_m for o in self._obstacles],
                    colors=[OBSTACLE_RGBA],
                    draw_order=5.0,
                ),
                static=True,
            )
        for rid in self.scn.robots:
            c = self._colors[rid]
            s.log(f"series/v_mps/{rid}", rr.SeriesLines(colors=[c], names=[rid]), static=True)
            s.log(f"series/w_radps/{rid}", rr.SeriesLines(colors=[c], names=[rid]), static=True)
            s.log(f"series/solve_ms/{rid}", rr.SeriesLines(colors=[c], names=[rid]), static=True)
        err_colors = [hex_to_rgb(h) for h in ERROR_COLORS_HEX]
        for _, f in self.scn.links:
            c = self._colors[f]
            s.log(
                f"series/formation_error_m/{f}",
                rr.SeriesLines(colors=[c], names=[f]),
                static=True,
            )
            s.log(
                f"series/tracking/{f}",
                rr.SeriesLines(colors=err_colors, names=list(ERROR_COMPONENTS)),
                static=True,
            )
            s.log(
                f"series/sync/offset_steps/{f}", rr.SeriesLines(colors=[c], names=[f]), static=True
            )
            s.log(
                f"series/sync/phase_error_s/{f}",
                rr.SeriesLines(colors=[c], names=[f]),
                static=True,
            )
            s.log(
                f"series/syn_points/{f}",
                rr.SeriesPoints(
                    colors=[c], markers=["diamond"], marker_sizes=[6.0], names=[f"{f} syn point"]
                ),
                static=True,
            )
            s.log(
                f"sync/state/{f}",
                rr.StateConfiguration(
                    values=list(SYNC_STATE_HEX),
                    labels=list(SYNC_STATE_HEX),
                    colors=[hex_to_rgb(h) for h in SYNC_STATE_HEX.values()],
                ),
                static=True,
            )

    def _at(self, t_true_s: float, rid: str | None = None, t_local_s: float | None = None) -> None:
        self.stream.reset_time()
        self.stream.set_time(TRUE_TIME, duration=t_true_s)
        if rid is not None and t_local_s is not None:
            self.stream.set_time(local_timeline(rid), duration=t_local_s)

    # -- records --------------------------------------------------------------------------

    def tick(self, rec: TickRecord) -> None:
        """One sampling instant of one robot (both timelines)."""
        if rec.robot not in self.scn.robots or not _finite(
            rec.t_true_s, rec.t_local_s, rec.v_cmd, rec.w_cmd
        ):
            self.dropped += 1
            return
        s, rid = self.stream, rec.robot
        self._at(rec.t_true_s, rid, rec.t_local_s)
        s.log(f"series/v_mps/{rid}", rr.Scalars(rec.v_cmd))
        s.log(f"series/w_radps/{rid}", rr.Scalars(rec.w_cmd))
        if _finite(rec.solve_ms):
            s.log(f"series/solve_ms/{rid}", rr.Scalars(rec.solve_ms))  # type: ignore[arg-type]
        is_follower = self.scn.robots[rid].leader is not None
        if is_follower and _finite(rec.e_x, rec.e_y, rec.e_theta):
            s.log(f"series/tracking/{rid}", rr.Scalars([rec.e_x, rec.e_y, rec.e_theta]))
        if is_follower and rec.seq_used is not None and _finite(rec.ahead_steps):
            offset = rec.seq_used + rec.ahead_steps - rec.step  # type: ignore[operator]
            s.log(f"series/sync/offset_steps/{rid}", rr.Scalars(offset))
        if is_follower and _finite(rec.phase_error_s):
            s.log(f"series/sync/phase_error_s/{rid}", rr.Scalars(rec.phase_error_s))  # type: ignore[arg-type]
        if is_follower and rec.status and rec.status != self._status.get(rid):
            before = self._status.get(rid, "start")
            self._status[rid] = rec.status
            s.log(f"sync/state/{rid}", rr.StateChange(state=[rec.status]))
            s.log("log", rr.TextLog(f"{rid}: leader estimate {before} -> {rec.status}"))
        if rec.action != self._action.get(rid):
            before = self._action.get(rid, "start")
            self._action[rid] = rec.action
            level = "WARN" if rec.action == "brake" and before != "start" else "INFO"
            s.log("log", rr.TextLog(f"{rid}: action {before} -> {rec.action}", level=level))

    def world(self, t_s: float, poses: Mapping[str, Pose]) -> None:
        """Ground truth at true time ``t_s``: map entities and formation errors."""
        good = {rid: p for rid, p in poses.items() if rid in self.scn.robots and _finite(t_s, *p)}
        self.dropped += len(poses) - len(good)
        if not good:
            return
        s = self.stream
        self._at(t_s)
        self._pose.update(good)
        for rid, (x, y, th) in good.items():
            c = self._colors[rid]
            s.log(
                f"map/robots/{rid}",
                rr.Arrows2D(
                    origins=[[x, y]],
                    vectors=[[ARROW_M * math.cos(th), ARROW_M * math.sin(th)]],
                    colors=[c],
                    radii=[ARROW_UI],
                    draw_order=30.0,
                ),
                rr.Points2D([[x, y]], colors=[c], radii=[BODY_UI], labels=[rid], draw_order=31.0),
            )
            s.log(
                f"map/footprints/{rid}",
                rr.Points2D(
                    [[x, y]], radii=[self._radii[rid]], colors=[(*c, FOOTPRINT_ALPHA)],
                    draw_order=29.0,
                ),
            )  # fmt: skip
            trail = self._trails[rid]
            trail.append((x, y))
            if len(trail) > 1:
                s.log(
                    f"map/trails/{rid}",
                    rr.LineStrips2D([list(trail)], colors=[c], radii=[TRAIL_UI], draw_order=10.0),
                )
        self._log_contacts()
        for leader, f in self.scn.links:
            if leader not in good or f not in good:
                continue
            fr = self.scn.robots[f]
            xd, yd, thd = desired_pose(*good[leader], fr.rho_m or 0.0, fr.phi_rad)
            xf, yf, _ = good[f]
            err = math.hypot(xf - xd, yf - yd)  # docs/metrics.md (sim_world.formation)
            self._formation_error[f] = err
            ghost = (*self._colors[f], GHOST_ALPHA)
            s.log(
                f"map/slots/{f}",
                rr.Arrows2D(
                    origins=[[xd, yd]],
                    vectors=[[ARROW_M * math.cos(thd), ARROW_M * math.sin(thd)]],
                    colors=[ghost],
                    radii=[ARROW_UI],
                    draw_order=20.0,
                ),
                rr.Points2D([[xd, yd]], colors=[ghost], radii=[BODY_UI], draw_order=21.0),
            )
            xl, yl, _ = good[leader]
            s.log(
                f"map/links/{f}",
                rr.LineStrips2D([[[xl, yl], [xf, yf]]], colors=[LINK_RGBA], radii=[LINK_UI]),
            )
            s.log(f"series/formation_error_m/{f}", rr.Scalars(err))

    def _log_contacts(self) -> None:
        """Mark every contact (overlapping footprints, docs/metrics.md) where it begins."""
        now = contacts_at(
            {rid: p[:2] for rid, p in self._pose.items()}, self._radii, self._obstacles
        )
        for who, whom in sorted(now - self._contacts):
            self._collision_xy.append(self._pose[who][:2])
            del self._collision_xy[:-SYN_POINTS_MAX]
            self.stream.log("log", rr.TextLog(f"{who}: collision with {whom}", level="WARN"))
            self.stream.log(
                "map/collisions",
                rr.Points2D(
                    self._collision_xy, colors=[COLLISION_RGBA], radii=[COLLISION_UI],
                    draw_order=45.0,
                ),
            )  # fmt: skip
        self._contacts = now

    def event(self, ev: Mapping) -> None:
        """One event dict (``events.jsonl`` line: ``t_s``, ``event``, often ``robot``)."""
        t = ev.get("t_s")
        if not isinstance(t, int | float) or not math.isfinite(t):
            self.dropped += 1
            return
        s = self.stream
        self._at(float(t))
        rid = ev.get("robot")
        kind = str(ev.get("event", "event"))
        detail = ", ".join(f"{k}={v}" for k, v in ev.items() if k not in ("t_s", "robot", "event"))
        who = f"{rid}: " if rid else ""
        s.log("log", rr.TextLog(f"{who}{kind}" + (f" ({detail})" if detail else "")))
        if kind != "syn_point" or rid not in self.scn.robots:
            return
        if rid in self._formation_error:
            s.log(f"series/syn_points/{rid}", rr.Scalars(self._formation_error[rid]))
        if rid in self._pose:
            marks = self._syn_xy.setdefault(rid, [])
            marks.append(self._pose[rid][:2])
            del marks[:-SYN_POINTS_MAX]
            s.log(
                f"map/syn_points/{rid}",
                rr.Points2D(marks, colors=[self._colors[rid]], radii=[SYN_UI], draw_order=40.0),
            )

    # -- what only a live monitor sees -----------------------------------------------------

    def link_delay(self, t_s: float, sender: str, receiver: str, delay_s: float) -> None:
        """One message's delay on link ``sender -> receiver`` (arrival at the receiver's
        key minus the sender's put, as the monitor saw both)."""
        if (sender, receiver) not in self._links or not _finite(t_s, delay_s):
            self.dropped += 1
            return
        self._at(t_s)
        path = f"series/network/delay_ms/{sender}/{receiver}"
        self._style(path, [f"{sender}->{receiver}"], [self._colors[receiver]])
        self.stream.log(path, rr.Scalars(delay_s * 1e3))

    def _style(self, path: str, names: list[str], colors: list) -> None:
        """Series names and colours, logged once per entity (live entities appear late)."""
        if path not in self._styled:
            self._styled.add(path)
            self.stream.log(path, rr.SeriesLines(colors=colors, names=names), static=True)

    def link_stats(self, t_s: float, stats: Mapping) -> None:
        """The emulator's statistics (``emulator/stats``, decoded): cumulative per-link
        counters and the delivery error."""
        if not _finite(t_s):
            self.dropped += 1
            return
        s = self.stream
        self._at(t_s)
        for link, counters in stats.get("links", {}).items():
            for kind in PLOTTED_LINK_COUNTERS:
                path = _link_path(kind, link)
                if path is not None and kind in counters:
                    receiver = link.partition("->")[2]
                    self._style(path, [link], [self._colors.get(receiver, LINK_RGBA)])
                    s.log(path, rr.Scalars(counters[kind]))
        late = stats.get("lateness_ms", {})
        if _finite(late.get("p50"), late.get("p99")):
            path = "series/network/lateness_ms"
            self._style(path, ["p50", "p99"], [(90, 90, 90), (220, 80, 60)])
            s.log(path, rr.Scalars([late["p50"], late["p99"]]))


def _link_path(kind: str, link: str) -> str | None:
    """``series/network/<kind>/<sender>/<receiver>`` of an emulator link name ``s->r``."""
    sender, sep, receiver = link.partition("->")
    if not (sep and ROBOT_ID.match(sender) and ROBOT_ID.match(receiver)):
        return None
    return f"series/network/{kind}/{sender}/{receiver}"


def open_recording(
    scn: Scenario,
    save_path: Path | None = None,
    grpc_url: str | None = None,
    recording_id: str | None = None,
    log_time: bool = True,
    network: bool = False,
) -> rr.RecordingStream:
    """A stream to a file and/or a viewer, with the blueprint already sent.

    ``log_time=False`` leaves out Rerun's wall-clock timeline (meaningless in virtual time);
    ``network`` adds the live monitor's network tab to the blueprint.
    """
    stream = rr.RecordingStream(APP_ID, recording_id=recording_id)
    rr.set_log_time_enabled(log_time, recording=stream)
    sinks: list[rr.FileSink | rr.GrpcSink] = []
    if save_path is not None:
        save_path.parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(str(save_path)))
    if grpc_url is not None:
        sinks.append(rr.GrpcSink(grpc_url))
    stream.set_sinks(*sinks, default_blueprint=blueprint(scn, network))
    stream.send_recording_name(scn.name)
    return stream


def record_run(
    path: Path,
    scn: Scenario,
    ticks: Mapping[str, Sequence[TickRecord]],
    samples: WorldSamples,
    events: Iterable[Mapping],
    progress: Callable[[float], None] | None = None,
) -> int:
    """Write a finished run as a ``.rrd`` file, in true-time order; returns records dropped.

    ``progress`` gets the true time reached.
    """
    stream = open_recording(scn, save_path=path, log_time=False)
    log = FormationLogger(scn, stream, reference_s=samples.t_s[-1] if samples.t_s else None)
    # (t, order, kind, payload): world samples before ticks before events at equal times, so
    # an event's marker sits on the formation error just computed.
    items: list[tuple[float, int, int, object]] = []
    for k, t in enumerate(samples.t_s):
        items.append((t, 0, k, k))
    n = 0
    for rows in ticks.values():
        for rec in rows:
            items.append((rec.t_true_s, 1, n, rec))
            n += 1
    for i, ev in enumerate(events):
        t = ev.get("t_s")
        items.append((t if isinstance(t, int | float) else math.inf, 2, i, ev))
    items.sort(key=lambda it: (it[0], it[1], it[2]))
    robots = list(samples.poses)
    last_report = -math.inf
    for t, order, _, payload in items:
        if order == 0:
            k = payload  # type: ignore[assignment]
            log.world(t, {rid: samples.poses[rid][k] for rid in robots})  # type: ignore[index]
        elif order == 1:
            log.tick(payload)  # type: ignore[arg-type]
        else:
            log.event(payload)  # type: ignore[arg-type]
        if progress is not None and math.isfinite(t) and t - last_report >= 1.0:
            progress(t)
            last_report = t
    stream.flush()
    stream.disconnect()
    return log.dropped


def close_recording(stream: rr.RecordingStream) -> str | None:
    """Flush and close ``stream``; a viewer gone meanwhile is reported (the file sink still
    gets everything), never raised."""
    problem = None
    try:
        stream.flush()
    except RuntimeError as exc:  # a gRPC sink whose viewer went away
        problem = str(exc).splitlines()[0]
    stream.disconnect()
    return problem
