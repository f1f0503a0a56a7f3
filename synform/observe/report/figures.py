"""The report's figures, after the paper's Figs. 9-18; one function per figure.

Figures are plain ``matplotlib.figure.Figure`` objects (no pyplot: no window, no global
state). Every run gets the same files with the same look (style.py), so runs can be
compared side by side; a figure whose data a run lacks says so in its panel instead of
going missing.
"""

from __future__ import annotations

import textwrap
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import matplotlib as mpl
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.markers import MarkerStyle
from matplotlib.patches import Circle, Patch
from matplotlib.transforms import Affine2D

from synform.observe.report.geometry import reference_path, root_robot
from synform.observe.report.run_data import RunData
from synform.observe.report.style import (
    ERROR_COLORS_HEX,
    ERROR_COMPONENTS,
    ERROR_LABELS,
    SYNC_STATE_HEX,
    robot_colors_hex,
)
from synform.observe.summary import invalid_banner
from synform.sim_world.formation import desired_pose

WIDTH_IN = 7.2  # one figure width for every plot (≈ a journal's two-column width)
DPI = 150
RC = {
    "font.size": 9,
    "axes.titlesize": 10,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.6,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "lines.linewidth": 1.3,
    "legend.frameon": True,  # a light box keeps legends readable over data
    "legend.framealpha": 0.85,
    "legend.edgecolor": "none",
    "savefig.facecolor": "white",
}
SYN_MARKER = dict(marker="D", s=22, edgecolors="black", linewidths=0.5, zorder=5)


@dataclass(frozen=True)
class FigureSpec:
    name: str  # file stem
    title: str  # heading in index.html
    source: str  # what it mirrors, completing "Like ..."
    draw: Callable[[RunData], Figure]  # its docstring is the caption


def _figure(rows: int, height_in: float, **kw: object) -> tuple[Figure, list[Axes]]:
    fig = Figure(figsize=(WIDTH_IN, height_in), layout="constrained")
    axes = fig.subplots(rows, 1, squeeze=False, **kw)[:, 0]  # type: ignore[arg-type]
    return fig, list(axes)


def _suptitle(fig: Figure, run: RunData, what: str) -> None:
    """The page's title; a run that judged itself invalid says so under it, in red."""
    m = run.metrics
    text = f"{what} — {run.scenario.name} ({m.get('shell', '?')}, seed {m.get('seed', '?')})"
    banner = invalid_banner(m)
    color = "black" if banner is None else "#b00000"
    text = text if banner is None else f"{text}\n{textwrap.fill(banner, 95)}"
    fig.suptitle(text, fontsize=9 if banner else 10, fontweight="bold", color=color)


def _no_data(ax: Axes, text: str) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="0.45")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.grid(False)


def _time_axis(ax: Axes, run: RunData, label: bool = True) -> None:
    ax.set_xlim(0.0, float(run.world_t_s[-1]))
    if label:
        ax.set_xlabel("t [s]")


def _role(run: RunData, rid: str) -> str:
    r = run.scenario.robots[rid]
    if r.leader is None:
        return f"{rid} (root, {r.controller})"
    return f"{rid} ← {r.leader} ({r.controller}, {r.delay_mode})"


def _syn_times(run: RunData, rid: str) -> np.ndarray:
    return np.array(
        [
            ev["t_s"]
            for ev in run.events
            if ev.get("event") == "syn_point" and ev.get("robot") == rid
        ]
    )


def _syn_ticks(ax: Axes, run: RunData, rid: str) -> None:
    """Syn points of ``rid`` as dotted verticals."""
    for t in _syn_times(run, rid):
        ax.axvline(t, color="0.4", ls=":", lw=0.9, zorder=0)


def _heading_marker(theta: float, shape: str = ">") -> MarkerStyle:
    return MarkerStyle(shape, transform=Affine2D().rotate(theta))


# -- Figs. 9, 14, 18a -----------------------------------------------------------------------


def trajectories(run: RunData) -> Figure:
    """True paths, formation snapshots, reference path and final desired slots."""
    scn, colors = run.scenario, robot_colors_hex(run.scenario.robots)
    fig = Figure(figsize=(WIDTH_IN, WIDTH_IN * 0.9), layout="constrained")
    ax = fig.subplots()
    t = run.world_t_s
    ref = np.array(reference_path(scn, float(t[-1])))
    ax.plot(ref[:, 0], ref[:, 1], ls="--", lw=1.0, color="0.6", zorder=1)
    n_snap = 6
    snaps = np.unique(np.linspace(0, t.size - 1, n_snap).round().astype(int))
    for k in snaps:
        for leader, f in scn.links:
            a, b = run.poses[leader][k], run.poses[f][k]
            ax.plot([a[0], b[0]], [a[1], b[1]], color="0.55", lw=0.7, zorder=2)
        ax.annotate(
            f"{t[k]:.0f} s",
            run.poses[root_robot(scn)][k][:2],
            xytext=(0, 10),
            textcoords="offset points",
            ha="center",
            fontsize=7,
            color="0.3",
            bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.8),
            zorder=6,
        )
    for ob in scn.obstacles:
        ax.add_patch(Circle((ob.x_m, ob.y_m), ob.radius_m, fc="0.35", ec="black", lw=0.6, zorder=2))
    for rid, p in run.poses.items():
        c = colors[rid]
        ax.plot(p[:, 0], p[:, 1], color=c, lw=1.4, zorder=3)
        for k in snaps:  # the footprint, a disc of the robot's radius
            disc = Circle(p[k, :2], scn.robots[rid].radius_m, fc=c, ec=c, alpha=0.25, lw=0.6)
            ax.add_patch(disc)
        for k in snaps[1:]:  # the start has its own marker
            ax.scatter(
                p[k, 0], p[k, 1], marker=_heading_marker(p[k, 2]), s=70, color=c, zorder=4,
                edgecolors="black", linewidths=0.4,
            )  # fmt: skip
        ax.scatter(p[0, 0], p[0, 1], marker="o", s=36, facecolors="white", edgecolors=c, zorder=4)
    for leader, f in scn.links:
        fr = scn.robots[f]
        xd, yd, thd = desired_pose(*run.poses[leader][-1], fr.rho_m or 0.0, fr.phi_rad)
        ax.scatter(
            xd, yd, marker=_heading_marker(thd), s=90, facecolors="none",
            edgecolors=colors[f], linewidths=1.0, zorder=4,
        )  # fmt: skip
    hits = _collision_points(run)
    if hits.size:
        ax.scatter(hits[:, 0], hits[:, 1], marker="X", s=80, color="red", edgecolors="black",
                   linewidths=0.5, zorder=7)  # fmt: skip
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    handles = [Line2D([], [], color=colors[r], lw=1.6, label=_role(run, r)) for r in scn.robots]
    if scn.obstacles:
        handles.append(Patch(fc="0.35", ec="black", label="obstacle"))
    handles.append(Patch(fc="0.3", alpha=0.25, label="footprints (snapshots)"))
    if hits.size:
        handles.append(
            Line2D([], [], ls="", marker="X", color="red", mec="black", label="collision")
        )
    handles += [
        Line2D([], [], ls="--", color="0.6", label="reference path (v_r, ω_r)"),
        Line2D([], [], color="0.55", lw=0.7, label="leader–follower links (snapshots)"),
        Line2D([], [], ls="", marker="o", mfc="white", mec="0.3", label="start"),
        Line2D([], [], ls="", marker=">", mfc="none", mec="0.3", label="desired slot at the end"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncols=3, fontsize=7)
    _suptitle(fig, run, "Trajectories")
    return fig


def _collision_points(run: RunData) -> np.ndarray:
    """Where each of the metrics' collision events began: the robot's position then."""
    out = []
    t = run.world_t_s
    events = run.metrics.get("collision_events")
    for ev in events if isinstance(events, list) else []:
        if not isinstance(ev, dict) or not isinstance(ev.get("t_s"), int | float):
            continue  # an older or hand-edited metrics file: nothing to mark
        rid = ev.get("who")
        if rid in run.poses and t.size:
            k = int(np.clip(np.searchsorted(t, ev["t_s"]), 0, t.size - 1))
            out.append(run.poses[rid][k][:2])
    return np.asarray(out, dtype=float).reshape(-1, 2)


# -- Figs. 10, 12, 15 ------------------------------------------------------------------------


def tracking_errors(run: RunData) -> Figure:
    """e_x, e_y, e_θ (eq. 10, as each follower computed it), one panel per follower."""
    fol = run.followers
    fig, axes = _figure(max(1, len(fol)), 1.9 * max(1, len(fol)) + 0.5, sharex=True)
    if not fol:
        _no_data(axes[0], "no followers in this run")
    for i, (ax, f) in enumerate(zip(axes, fol, strict=False)):
        s = run.ticks[f]
        for comp, label, color in zip(
            ERROR_COMPONENTS, ERROR_LABELS, ERROR_COLORS_HEX, strict=True
        ):
            ax.plot(s.t_s, s.num[comp], color=color, label=label)
        ax.axhline(0.0, color="0.3", lw=0.6)
        _syn_ticks(ax, run, f)
        ax.set_title(f"({chr(97 + i)}) {_role(run, f)}", loc="left")
        ax.set_ylabel("error")
        _time_axis(ax, run, label=ax is axes[-1])
    if fol:
        handles = [
            Line2D([], [], color=c, label=lab)
            for lab, c in zip(ERROR_LABELS, ERROR_COLORS_HEX, strict=True)
        ]
        handles.append(Line2D([], [], color="0.4", ls=":", lw=0.9, label="syn point"))
        axes[0].legend(handles=handles, loc="upper right", ncols=4)
    _suptitle(fig, run, "Tracking errors (eq. 10)")
    return fig


# -- Fig. 18b-d ---------------------------------------------------------------------------------


def tracking_by_component(run: RunData) -> Figure:
    """One panel per error component, every follower in it."""
    colors = robot_colors_hex(run.scenario.robots)
    fig, axes = _figure(3, 6.2, sharex=True)
    for ax, comp, label, letter in zip(axes, ERROR_COMPONENTS, ERROR_LABELS, "bcd", strict=True):
        for f in run.followers:
            s = run.ticks[f]
            ax.plot(s.t_s, s.num[comp], color=colors[f], label=f)
        ax.axhline(0.0, color="0.3", lw=0.6)
        ax.set_ylabel(label)
        ax.set_title(f"({letter}) {label.split(' [')[0]}", loc="left")
        _time_axis(ax, run, label=ax is axes[-1])
    if run.followers:
        axes[0].legend(loc="upper right", ncols=min(5, len(run.followers)))
    else:
        _no_data(axes[0], "no followers in this run")
    _suptitle(fig, run, "Tracking errors by component")
    return fig


# -- Figs. 11, 13, 16, 18e-f -------------------------------------------------------------------


def velocities(run: RunData) -> Figure:
    """Commanded v and ω of every robot, with the root's reference."""
    scn, colors = run.scenario, robot_colors_hex(run.scenario.robots)
    ref = scn.robots[root_robot(scn)].reference
    fig, axes = _figure(2, 5.0, sharex=True)
    for ax, col, label, r in zip(
        axes, ("v_cmd", "w_cmd"), ("v [m/s]", "ω [rad/s]"), (ref.v_mps, ref.w_radps), strict=True
    ):  # type: ignore[union-attr]
        for rid, s in run.ticks.items():
            ax.step(s.t_s, s.num[col], where="post", color=colors[rid], label=rid)
        ax.axhline(r, ls="--", color="0.45", lw=0.9, label="reference")
        ax.set_ylabel(label)
        _time_axis(ax, run, label=ax is axes[-1])
    axes[0].set_title("(a) linear velocity", loc="left")
    axes[1].set_title("(b) angular velocity", loc="left")
    axes[0].legend(loc="lower right", ncols=min(6, len(scn.robots) + 1))
    _suptitle(fig, run, "Velocities")
    return fig


# -- formation error (docs/metrics.md)-------------------------------------------------------------


def formation_error(run: RunData) -> Figure:
    """Ground-truth distance to the eq. 5 slot: linear and log scale, settle times, syn points."""
    colors = robot_colors_hex(run.scenario.robots)
    thr = float(run.metrics.get("settle_threshold_m", run.scenario.settle_threshold_m))
    fig, axes = _figure(2, 5.4, sharex=True)
    t = run.world_t_s
    if not run.followers:
        _no_data(axes[0], "no followers in this run")
    for ax, log in zip(axes, (False, True), strict=True):
        for f in run.followers:
            err = run.formation_error_m[f]
            ax.plot(t, err, color=colors[f], label=f)
            syn = _syn_times(run, f)
            if syn.size:
                ax.scatter(syn, np.interp(syn, t, err), color=colors[f], **SYN_MARKER)
            settle = run.metrics["robots"][f].get("settle_time_s")
            if settle is not None:
                ax.axvline(settle, color=colors[f], ls=":", lw=1.0)
        ax.axhline(thr, color="0.3", ls="--", lw=0.9)
        if log:
            ax.set_yscale("log")
        ax.set_ylabel("formation error [m]")
        _time_axis(ax, run, label=log)
    axes[0].set_title("(a) linear scale", loc="left")
    axes[1].set_title("(b) log scale", loc="left")
    handles = [Line2D([], [], color=colors[f], label=f) for f in run.followers]
    handles += [
        Line2D([], [], color="0.3", ls="--", lw=0.9, label=f"settle threshold {thr:g} m"),
        Line2D([], [], color="0.3", ls=":", label="settle time"),
        Line2D([], [], ls="", marker="D", mfc="0.7", mec="black", mew=0.5, label="syn point"),
    ]
    axes[0].legend(handles=handles, loc="upper right", ncols=2)
    _suptitle(fig, run, "Formation error")
    return fig


# -- sync events / phase error (Alg. 2, 3) -----------------------------------------------------


def sync(run: RunData) -> Figure:
    """Leader-estimate status per follower with its syn points, the estimate's phase error
    against ground truth, and its offset in steps (the leader step it is for minus the
    follower's own step), which jumps when a syn point re-aligns the buffer."""
    colors = robot_colors_hex(run.scenario.robots)
    fol = run.followers
    fig = Figure(figsize=(WIDTH_IN, 7.4), layout="constrained")
    top, bottom, third = fig.subplots(3, 1, sharex=True, height_ratios=[1, 1.5, 1.1])
    if not fol:
        for ax in (top, bottom, third):
            _no_data(ax, "no followers in this run")
        _suptitle(fig, run, "Synchronisation")
        return fig
    period = run.scenario.period_s
    for row, f in enumerate(fol):
        s = run.ticks[f]
        t, status = s.t_s, s.status
        start = 0
        for k in range(1, len(status) + 1):
            if k == len(status) or status[k] != status[start]:
                end_t = t[k] if k < len(status) else t[-1] + period
                top.broken_barh(
                    [(t[start], end_t - t[start])],
                    (row - 0.35, 0.7),
                    facecolors=SYNC_STATE_HEX.get(status[start], "#000000"),
                )
                start = k
        syn = _syn_times(run, f)
        if syn.size:
            top.scatter(syn, np.full(syn.size, row), color="white", **SYN_MARKER)
    top.set_yticks(range(len(fol)), fol)
    top.set_ylim(len(fol) - 0.5, -0.5)
    top.grid(axis="y", visible=False)
    top.set_title("(a) leader estimate status, ◆ syn point", loc="left")
    seen = sorted({st for f in fol for st in run.ticks[f].status if st})
    top.legend(
        handles=[Patch(color=SYNC_STATE_HEX.get(st, "#000000"), label=st) for st in seen],
        loc="lower right",
        ncols=len(seen) or 1,
        bbox_to_anchor=(1.0, 1.0),
    )
    any_phase = False
    lo, hi = -0.5 * period, 2.0 * period
    for f in fol:
        s = run.ticks[f]
        ph = s.num["phase_error_s"]
        if np.any(np.isfinite(ph)):
            any_phase = True
            bottom.plot(s.t_s, ph, color=colors[f], label=f, lw=1.0)
            lo, hi = min(lo, 1.3 * float(np.nanmin(ph))), max(hi, 1.3 * float(np.nanmax(ph)))
        sync_t = run.metrics["robots"][f].get("sync_time_s")
        if sync_t is not None:
            bottom.axvline(sync_t, color=colors[f], ls=":", lw=1.0)
    bottom.axhspan(-period, period, color="#2ca02c", alpha=0.08, lw=0)
    bottom.axhline(0.0, color="0.3", lw=0.6)
    bottom.set_yscale("symlog", linthresh=period, linscale=1.5)
    bottom.set_ylim(lo, hi)
    bottom.set_ylabel("phase error [s]")
    bottom.set_title(f"(b) phase error (green: ±δ = {period:g} s; dotted: sync time)", loc="left")
    if any_phase:
        bottom.legend(loc="upper right", ncols=min(5, len(fol)))
    else:
        bottom.text(
            0.5, 0.5, "no leader estimate carried a seq in this run", ha="center",
            transform=bottom.transAxes, color="0.45",
        )  # fmt: skip
    _time_axis(bottom, run, label=False)
    for f in fol:
        s = run.ticks[f]
        offset = s.num["seq_used"] + s.num["ahead_steps"] - s.num["step"]
        third.step(s.t_s, offset, where="post", color=colors[f], label=f, lw=1.0)
    third.set_ylabel("offset [steps]")
    third.set_title("(c) leader step the estimate is for − own step", loc="left")
    _time_axis(third, run)
    _suptitle(fig, run, "Synchronisation")
    return fig


# -- solver ----------------------------------------------------------------------------------------


def solver(run: RunData) -> Figure:
    """Per-tick MPC solve time of every robot that ran the MPC."""
    colors = robot_colors_hex(run.scenario.robots)
    fig, axes = _figure(1, 3.6)
    ax = axes[0]
    drawn = False
    for rid, s in run.ticks.items():
        ms = s.num["solve_ms"]
        ok = np.isfinite(ms)
        if not np.any(ok):
            continue
        drawn = True
        p50, p99 = np.percentile(ms[ok], [50, 99])
        ax.plot(
            s.t_s[ok],
            ms[ok],
            color=colors[rid],
            lw=0.8,
            label=f"{rid} p50 {p50:.2f} / p99 {p99:.2f}",
        )
    if drawn:
        ax.set_yscale("log")
        ax.set_ylabel("solve time [ms]")
        fig.legend(loc="outside lower center", ncols=min(3, len(run.ticks)))
        _time_axis(ax, run)
    else:
        _no_data(ax, "no robot ran the MPC in this run")
    _suptitle(fig, run, "MPC solve time")
    return fig


FIGURES: tuple[FigureSpec, ...] = (
    FigureSpec("trajectories", "Trajectories", "the paper's Figs. 9, 14 and 18a", trajectories),
    FigureSpec(
        "tracking_errors", "Tracking errors per follower", "the paper's Figs. 10, 12 and 15",
        tracking_errors,
    ),
    FigureSpec(
        "tracking_by_component", "Tracking errors by component", "the paper's Fig. 18b-d",
        tracking_by_component,
    ),
    FigureSpec(
        "velocities", "Linear and angular velocities", "the paper's Figs. 11, 13, 16 and 18e-f",
        velocities,
    ),
    FigureSpec(
        "formation_error", "Formation error", "the settle-time metric of docs/metrics.md",
        formation_error,
    ),
    FigureSpec("sync", "Synchronisation", "Alg. 2 and 3 (§3.3, §3.4) at work", sync),
    FigureSpec("solver", "MPC solve time", "the cost of the Fig. 5 controller", solver),
)  # fmt: skip


def render(spec: FigureSpec, run: RunData, out_dir: Path) -> Path:
    """Draw one figure to ``out_dir/<name>.png``."""
    with mpl.rc_context(RC):
        fig = spec.draw(run)
        path = out_dir / f"{spec.name}.png"
        fig.savefig(path, dpi=DPI)
    return path
