"""``synform monitor``: watch the fleet at ENDPOINT live in Rerun, and/or record it."""

from __future__ import annotations

import subprocess
import threading
from pathlib import Path
from typing import Any

import click

from synform import wire
from synform.cli.common import err_console, fail, file_option
from synform.cli.runtime_common import client_options, runtime_errors, setup_logging
from synform.observe.recording import FormationLogger, close_recording, open_recording
from synform.observe.viewer import (
    ViewerError,
    grpc_url,
    has_display,
    serve_web,
    spawn_native,
    web_url,
)
from synform.runtime.connect import join_fleet, process_overlay
from synform.runtime.monitor_process import Monitor
from synform.runtime.realtime import die_with_parent, parent_death_signal, stop_on_signals
from synform.runtime.transport import free_ports

VIEWER_STOP_S = 5.0


def _port(value: int | None) -> int:
    return value if value else free_ports(1)[0]


@click.command("monitor")
@client_options
@file_option(
    "--save",
    "save_path",
    "Keep a complete recording in this .rrd file (closed cleanly on SIGINT/SIGTERM).",
)
@click.option("--web", is_flag=True, help="Serve the web viewer on 127.0.0.1 and print its URL.")
@click.option("--spawn", is_flag=True, help="Open the native viewer (needs a display).")
@click.option(
    "--web-port",
    type=click.IntRange(0, 65535),
    default=0,
    help="HTTP port of the web viewer (default: a free one).",
)
@click.option(
    "--grpc-port",
    type=click.IntRange(0, 65535),
    default=0,
    help="Port the viewer takes the data on (default: a free one).",
)
@runtime_errors
def monitor(
    endpoint: str,
    fleet: str,
    connect_timeout_s: float,
    secrets_dir: Path | None,
    save_path: Path | None,
    web: bool,
    spawn: bool,
    web_port: int,
    grpc_port: int,
) -> None:
    """Subscribe to the fleet's poses, telemetry, link traffic and emulator statistics and
    log them to Rerun: a native viewer (--spawn), the web viewer (--web) and/or a file
    (--save). Without any of them: the native viewer where a display exists, else --web."""
    die_with_parent()
    setup_logging("monitor")
    if web and spawn:
        fail("--web and --spawn: choose one viewer")
    if not (web or spawn or save_path):
        spawn, web = has_display(), not has_display()
    if spawn and not has_display():
        fail("--spawn: no display here (DISPLAY and WAYLAND_DISPLAY are unset); use --web")
    overlay = process_overlay(secrets_dir, "monitor")
    stop = stop_on_signals()
    viewer: subprocess.Popen | None = None
    # The viewer starts before the Zenoh session opens (never fork a process with one).
    try:
        if web:
            grpc_port = _port(grpc_port)
            web_port = _port(web_port)
            viewer = serve_web(grpc_port, web_port, on_start=parent_death_signal)
        elif spawn:
            grpc_port = _port(grpc_port)
            spawn_native(grpc_port)  # the user's window: it stays open after the monitor
    except ViewerError as exc:
        fail(str(exc), 1)
    try:
        _watch(endpoint, fleet, connect_timeout_s, save_path, web or spawn, grpc_port, stop,
               web_url(web_port, grpc_port) if web else None, overlay)  # fmt: skip
    finally:
        if viewer is not None:
            viewer.terminate()
            try:
                viewer.wait(VIEWER_STOP_S)
            except subprocess.TimeoutExpired:
                viewer.kill()
                viewer.wait()


def _watch(
    endpoint: str,
    fleet: str,
    connect_timeout_s: float,
    save_path: Path | None,
    live: bool,
    grpc_port: int,
    stop: threading.Event,
    url: str | None,
    overlay: dict[str, Any] | None,
) -> None:
    joined = join_fleet(endpoint, fleet, connect_timeout_s, stop, overlay)
    if joined is None:
        return  # stopped before the fleet was reached
    bus, scn, _ = joined
    stream = open_recording(
        scn, save_path=save_path, grpc_url=grpc_url(grpc_port) if live else None, network=True
    )
    with bus:
        mon = Monitor(bus, scn, FormationLogger(scn, stream))
        bus.token(wire.key_alive(scn.fleet, "monitor"))
        if url is not None:
            click.echo(f"web viewer: {url}")
        where = f" -> {save_path}" if save_path else ""
        err_console.print(f"synform monitor: watching {scn.name}{where}", highlight=False)
        mon.run(stop)
    mon.finish()  # the subscriptions are gone: log what is still queued, then close
    problem = close_recording(stream)
    if problem is not None:
        err_console.print(f"synform monitor: viewer lost: {problem}", highlight=False)
    err_console.print(f"synform monitor: {mon.summary()}", highlight=False, soft_wrap=True)
