"""``synform up``'s orchestration: the whole distributed system on this machine, one OS
process each.

emulator (the router; with ``emulators`` > 1 a mesh of that many shards, each robot's agent
connected to its own shard) + world + one agent per robot, started as separate interpreters,
watched through their liveliness tokens, shown live from their telemetry, and stopped
cleanly at the end of the run, on Ctrl-C or SIGTERM, or when any of them dies (reported by
name). The world writes the same metrics JSON and run folder as ``synform sim``.

With ``secure`` every process logs in with its own credentials and the router enforces
the least-privilege ACL (``synform.security``): fresh ones are written to a private
temporary folder (0700) and deleted when the run ends, or ``secrets_dir`` uses a folder
from ``synform deploy secrets`` (kept).
"""

from __future__ import annotations

import json
import shutil
import signal
import tempfile
import time
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.live import Live

from synform import assembly, wire
from synform.assembly.shards import robot_shards
from synform.observe.checkpoint_file import CheckpointFiles
from synform.observe.live_status import LiveStatus, runtime_table
from synform.observe.run_folder import CHECKPOINT, write_json
from synform.observe.summary import summary_table
from synform.observe.viewer import has_display, web_url
from synform.runtime.chaos_injector import ChaosRunner
from synform.runtime.connect import login_refused
from synform.runtime.supervisor import EXIT_INVALID, EXIT_RUNTIME, Child, Supervisor, is_emulator
from synform.runtime.transport import Bus, TransportError, free_ports
from synform.scenario.chaos_plan import ChaosPlan
from synform.scenario.schema import Scenario
from synform.security.credentials import SecurityError, load_overlays, write_secrets
from synform.sim_world.validity import verdict_line

EXIT_SIGNAL = {signal.SIGINT: 130, signal.SIGTERM: 143}
LOG_EVERY_S = 10.0  # status line period without a terminal


class _Stop:
    """Which stop signal arrived, if any (handlers only record; the loop decides)."""

    def __init__(self) -> None:
        self.signum: int | None = None
        for s in EXIT_SIGNAL:
            signal.signal(s, self._handler)

    def _handler(self, signum: int, frame: object) -> None:
        self.signum = signum

    def __bool__(self) -> bool:
        return self.signum is not None


def _died(child: Child) -> str:
    tail = child.log_tail()
    where = f"\n{tail}\n(log: {child.log_path})" if tail else f" (log: {child.log_path})"
    return f"{child.name} (pid {child.pid}) {child.describe_exit()}{where}"


@dataclass
class FleetRun:
    """One ``synform up`` run: what to start and how to watch it."""

    scenario_path: Path  # the emulator's scenario file
    scenario: Scenario  # ``scenario_path`` with ``overrides``, validated
    endpoint: str  # the router's listen endpoint (shard 1's in a mesh)
    overrides: list[str] = field(default_factory=list)
    json_path: Path | None = None
    out_dir: Path | None = None
    start_timeout_s: float = 90.0
    quiet: bool = False
    monitor: bool = False
    record_path: Path | None = None
    secure: bool = False
    secrets_dir: Path | None = None
    plan: ChaosPlan | None = None
    emulators: int = 1  # emulator shards in the router mesh
    require_valid: bool = False  # an invalid run exits EXIT_INVALID (docs/validity.md)


class FleetConfigError(ValueError):
    """A run that cannot start (its credentials folder, say); one line."""


def run_fleet(run: FleetRun, console: Console, err_console: Console) -> int:
    """Start, watch and stop every process of ``run``; the exit code (0: the world finished).

    Raises :class:`FleetConfigError` before starting anything if the run cannot start.
    """
    scn = run.scenario
    # Compile the MPC into the shared cache now, once: N agents starting on an empty
    # cache would otherwise each run the C compiler (seconds each) at the same time.
    assembly.prebuild_solver(scn)
    stop = _Stop()
    tmp = Path(tempfile.mkdtemp(prefix="synform-up-"))  # kept if the run fails: its logs
    secrets_dir = run.secrets_dir
    fresh = run.secure and secrets_dir is None  # credentials of this run only: deleted at its end
    if fresh:
        secrets_dir = tmp / "secrets"  # mkdtemp made tmp 0700; the folder is 0700 too
    overlay = None
    if secrets_dir is not None:
        try:
            if fresh:
                write_secrets(scn, secrets_dir)
            overlay = load_overlays(scn, secrets_dir)["up"]
        except SecurityError as exc:
            shutil.rmtree(tmp, ignore_errors=True)
            raise FleetConfigError(f"--secrets: {exc}") from None
    out_dir, record_path, endpoint = run.out_dir, run.record_path, run.endpoint
    logins = ["--secrets", str(secrets_dir)] if secrets_dir is not None else []
    logs_dir = (out_dir / "logs") if out_dir is not None else tmp / "logs"
    metrics_path = run.json_path or tmp / "metrics.json"
    sup = Supervisor(logs_dir)
    # A child keeps trying to join as long as this run waits for it: starting hundreds of
    # processes at once takes longer than a lone process's default.
    joining = ["--fleet", scn.fleet, "--connect-timeout", f"{run.start_timeout_s:g}"]
    set_args = [a for s in run.overrides for a in ("--set", s)]
    code = EXIT_RUNTIME
    try:
        # Every child is spawned before this process opens a Zenoh session.
        shard_eps = shard_endpoints(endpoint, run.emulators)
        for i, ep in enumerate(shard_eps, start=1):
            mesh = [] if run.emulators == 1 else ["--shard", f"{i}/{run.emulators}"]
            mesh += [a for peer in shard_eps[: i - 1] for a in ("--peer", peer)]  # dial down
            em_args = ["emulator", "--scenario", str(run.scenario_path), *set_args]
            sup.spawn(
                wire.emulator_name(i, run.emulators), [*em_args, "--listen", ep, *mesh, *logins]
            )
        robot_ep = {rid: shard_eps[i - 1] for rid, i in robot_shards(scn, run.emulators).items()}
        if run.monitor and record_path is None and out_dir is not None:
            record_path = out_dir / "run.rrd"
        watched = run.monitor or record_path is not None
        world_args = ["world", "--connect", endpoint, *joining, *logins]
        world_args += ["--json", str(metrics_path)]
        # A restarted world resumes from its checkpoint; this run's first one starts anew.
        checkpoint = (out_dir or tmp) / CHECKPOINT
        if checkpoint.exists():
            err_console.print(f"synform up: a new run: removed {checkpoint}", highlight=False)
        CheckpointFiles(checkpoint).remove()
        world_args += ["--out", str(out_dir)] if out_dir else ["--checkpoint", str(checkpoint)]
        sup.spawn("world", world_args + (["--await", "monitor"] if watched else []))
        for rid in scn.order():
            agent_args = ["agent", "--robot", rid, "--connect", robot_ep[rid], *joining, *logins]
            sup.spawn(rid, agent_args)
        viewer_url = None
        if watched:
            monitor_args, viewer_url = _monitor_args(run.monitor, record_path)
            monitor_cmd = ["monitor", "--connect", endpoint, *joining, *logins, *monitor_args]
            sup.spawn("monitor", monitor_cmd)
        code = _supervise(
            sup, scn, endpoint, stop, run.start_timeout_s, run.quiet, overlay, console, err_console,
            viewer_url, run.plan, run.emulators,
        )  # fmt: skip
        if code == 0 and (dead := sup.unexpected_exit()) is not None:
            code = _error(err_console, _died(dead))  # lost before it was asked to stop
    finally:
        t0 = time.monotonic()
        sup.stop_all()
        stop_s = time.monotonic() - t0
        if fresh:
            shutil.rmtree(tmp / "secrets", ignore_errors=True)
    teardown = sup.teardown(
        lambda name: "agent" if name in scn.robots else "emulator" if is_emulator(name) else name
    )
    err_console.print(f"synform up: {_teardown_line(teardown, stop_s)}", highlight=False)
    # Every child stopped by us must have stopped cleanly (SIGTERM before its handler was
    # installed counts as clean); the first failure was reported already. Once the world
    # has finished and written its metrics, an unclean stop is a warning: the run's data
    # is complete.
    first = sup.first_failure
    for c in sup.children.values():
        if c is not first and c.returncode not in (0, -signal.SIGTERM) and not c.chaos_killed:
            if code == 0:
                err_console.print(f"[yellow]synform up: warning:[/] {_unclean(c)}", highlight=False)
            else:
                err_console.print(f"[yellow]synform up:[/] {_died(c)}", highlight=False)
    if code == 0:
        metrics = {**json.loads(metrics_path.read_text()), "teardown": teardown}
        for path in (metrics_path, *([out_dir / "metrics.json"] if out_dir else [])):
            write_json(path, metrics)
        console.print(summary_table(metrics))
        console.print(runtime_table(metrics))
        validity = metrics.get("validity")
        if validity is not None:
            console.print(verdict_line(validity, len(metrics["robots"])), highlight=False)
            if run.require_valid and not validity["valid"]:
                code = EXIT_INVALID
        if out_dir is not None:
            console.print(f"run folder: {out_dir}")
        if record_path is not None:
            console.print(f"recording: {record_path}")
    if code in (0, EXIT_INVALID) or out_dir is not None:
        shutil.rmtree(tmp, ignore_errors=True)
    return code


def shard_endpoints(endpoint: str, count: int) -> list[str]:
    """``endpoint`` for shard 1 and a free port on the same host for each other shard
    (never ``endpoint``'s own: its router may not have bound it yet)."""
    proto, _, rest = endpoint.partition("/")
    host, _, own = rest.rpartition(":")
    others = free_ports(count - 1, host.strip("[]"), avoid={int(own)})
    return [endpoint, *(f"{proto}/{host}:{port}" for port in others)]


def _unclean(child: Child) -> str:
    how = (
        f"needed SIGKILL: still running {child.stop_s:.2f} s after SIGTERM "
        f"(grace {child.grace_s:.2f} s)"
        if child.sigkilled
        else f"{child.describe_exit()} {child.stop_s:.2f} s after SIGTERM"
    )
    return (
        f"{child.name} (pid {child.pid}) {how}; the run had finished, its metrics are "
        f"complete (log: {child.log_path})"
    )


def _teardown_line(teardown: dict[str, Any], took_s: float) -> str:
    """How long stopping took, per role (SIGTERM to exit) and SIGKILLed children."""
    parts = []
    for role, r in teardown["roles"].items():
        many = f" x{r['n']} p50 {r['p50_s']:.2f} s max" if r["n"] > 1 else ""
        killed = f" (SIGKILL: {', '.join(r['sigkilled'])})" if r["sigkilled"] else ""
        parts.append(f"{role}{many} {r['max_s']:.2f} s{killed}")
    return f"stopped in {took_s:.2f} s: {', '.join(parts)}"


def _error(err_console: Console, message: str) -> int:
    err_console.print(f"[bold red]synform up:[/] {message}", highlight=False)
    return EXIT_RUNTIME


def _monitor_args(live: bool, record_path: Path | None) -> tuple[list[str], str | None]:
    """The monitor's viewer and file options, and the web viewer's URL if it serves one."""
    args = ["--save", str(record_path)] if record_path is not None else []
    if not live:
        return args, None
    if has_display():
        return [*args, "--spawn"], None
    grpc_port, web_port = free_ports(2)
    args += ["--web", "--grpc-port", str(grpc_port), "--web-port", str(web_port)]
    return args, web_url(web_port, grpc_port)


def _supervise(
    sup: Supervisor,
    scn: Scenario,
    endpoint: str,
    stop: _Stop,
    start_timeout_s: float,
    quiet: bool,
    overlay: dict[str, Any] | None,
    console: Console,
    err_console: Console,
    viewer_url: str | None = None,
    plan: ChaosPlan | None = None,
    emulators: int = 1,
) -> int:
    """Watch the run to its end (logged in with ``overlay``'s credentials); the exit code."""
    failed = sup.unexpected_exit
    try:
        bus = Bus.client(
            [endpoint], start_timeout_s, give_up=lambda: bool(stop or failed()),
            overlay=overlay, refused=login_refused(overlay),
        )  # fmt: skip
    except TransportError as exc:
        if stop:
            return EXIT_SIGNAL[stop.signum]
        dead = failed()
        return _error(err_console, _died(dead) if dead else str(exc))
    status = LiveStatus(scn.order(), scn.period_s)
    with bus:
        bus.watch_alive(wire.key_alive(scn.fleet, "**"), status.on_alive)
        if not quiet:  # decoding every robot's telemetry costs CPU only the display needs
            bus.subscribe(wire.key_telemetry(scn.fleet, "*"), status.on_telemetry)
            bus.subscribe(wire.key_emulator_stats(scn.fleet), status.on_emulator_stats)
        bus.token(wire.key_alive(scn.fleet, "up"))
        shards = (wire.emulator_name(i, emulators) for i in range(1, emulators + 1))
        want = {*shards, "world", *(f"agent/{r}" for r in scn.robots)}
        if "monitor" in sup.children:
            want.add("monitor")
        deadline = time.monotonic() + start_timeout_s
        while not want <= status.alive:
            if stop:
                return EXIT_SIGNAL[stop.signum]
            if (dead := failed()) is not None:
                return _error(err_console, _died(dead))
            if time.monotonic() > deadline:
                missing = ", ".join(sorted(want - status.alive))
                return _error(err_console, f"not up within {start_timeout_s:g} s: {missing}")
            time.sleep(0.05)
        pids = ", ".join(f"{n} {p}" for n, p in sup.pids().items())
        err_console.print(f"synform up: {scn.name}: all processes up ({pids})", highlight=False)
        if viewer_url is not None:
            line = f"synform up: web viewer: {viewer_url}"
            err_console.print(line, highlight=False, soft_wrap=True)
        runner = None if plan is None else ChaosRunner(plan, scn, sup, bus, status.is_alive)
        try:
            if runner is not None:
                runner.start()
            return _watch(sup, scn, stop, quiet, status, console, err_console)
        finally:
            if runner is not None:
                runner.stop()


def _watch(
    sup: Supervisor,
    scn: Scenario,
    stop: _Stop,
    quiet: bool,
    status: LiveStatus,
    console: Console,
    err_console: Console,
) -> int:
    """From every process up to the end of the run; the exit code."""
    failed = sup.unexpected_exit
    started = time.monotonic()
    next_line_s = LOG_EVERY_S
    live = (
        Live(console=console, refresh_per_second=4, transient=True)
        if console.is_terminal and not quiet
        else nullcontext()
    )
    with live:
        while True:
            if stop:
                return EXIT_SIGNAL[stop.signum]
            world = sup.children["world"]
            if world.returncode == 0:
                world.stopping = True  # the run's end: an expected exit
                return 0
            if (dead := failed()) is not None:
                return _error(err_console, f"{_died(dead)}\nstopping every other process")
            sup.service()
            elapsed = time.monotonic() - started
            if isinstance(live, Live):
                live.update(status.table(f"{scn.name}: {elapsed:.0f} / {scn.duration_s:g} s"))
            elif not quiet and elapsed >= next_line_s:
                err_console.print(f"synform up: {elapsed:.0f} s: {status.line()}", highlight=False)
                next_line_s += LOG_EVERY_S
            time.sleep(0.1)
