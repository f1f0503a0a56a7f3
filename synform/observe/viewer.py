"""The Rerun viewer as a child process: a native window or a web viewer on loopback, started
and stopped by ``synform monitor`` and ``synform up --monitor``.
"""

from __future__ import annotations

import os
import socket
import subprocess
import time
import urllib.parse
from collections.abc import Callable
from pathlib import Path


def viewer_bin() -> Path:
    """The viewer binary (not its Python wrapper). Imported here, not at the top: ``up``
    uses this module's helpers without the ``monitor`` extra installed."""
    import rerun_cli

    return Path(rerun_cli.__file__).parent / "rerun"


VIEWER_READY_S = 15.0


LOOPBACK = "127.0.0.1"


def grpc_url(port: int) -> str:
    return f"rerun+http://{LOOPBACK}:{port}/proxy"


def web_url(web_port: int, grpc_port: int) -> str:
    return f"http://{LOOPBACK}:{web_port}/?url=" + urllib.parse.quote(grpc_url(grpc_port), safe="")


def _wait_listening(proc: subprocess.Popen, port: int) -> None:
    deadline = time.monotonic() + VIEWER_READY_S
    while True:
        with socket.socket() as sock:
            if sock.connect_ex((LOOPBACK, port)) == 0:
                return
        if proc.poll() is not None:
            raise ViewerError(f"the Rerun viewer exited with code {proc.returncode}")
        if time.monotonic() > deadline:
            proc.kill()
            proc.wait()
            raise ViewerError(f"the Rerun viewer did not listen on port {port} within "
                              f"{VIEWER_READY_S:g} s")  # fmt: skip
        time.sleep(0.05)


class ViewerError(RuntimeError):
    """A viewer that could not be started (one line)."""


def serve_web(
    grpc_port: int,
    web_port: int,
    log_path: Path | None = None,
    on_start: Callable[[], None] | None = None,
) -> subprocess.Popen:
    """Start Rerun's web-viewer server on loopback only (``--bind``: ``rr.serve_grpc`` would
    listen on every interface); returns once its gRPC port accepts connections.

    It runs in a session of its own (a stop signal to the caller's group must not take it
    away before the caller's last flush); ``on_start`` runs in the child before the viewer
    (the caller's way to tie it to its own life, e.g. a parent-death signal).
    """
    args = [str(viewer_bin()), "--serve-web", "--bind", LOOPBACK, "--port", str(grpc_port),
            "--web-viewer-port", str(web_port), "--server-memory-limit", "25%"]  # fmt: skip
    return _start(args, grpc_port, log_path, detach=True, on_start=on_start)


def spawn_native(grpc_port: int, log_path: Path | None = None) -> subprocess.Popen:
    """Open the native viewer listening on loopback; it is the user's window, so it is
    detached (own session) and outlives the caller."""
    args = [str(viewer_bin()), "--bind", LOOPBACK, "--port", str(grpc_port),
            "--expect-data-soon", "--memory-limit", "25%"]  # fmt: skip
    return _start(args, grpc_port, log_path, detach=True)


def _start(
    args: list[str],
    port: int,
    log_path: Path | None,
    detach: bool,
    on_start: Callable[[], None] | None = None,
) -> subprocess.Popen:
    out = log_path.open("ab") if log_path is not None else subprocess.DEVNULL
    try:
        proc = subprocess.Popen(
            args, stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT,
            start_new_session=detach, preexec_fn=on_start,
        )  # fmt: skip
    except OSError as exc:
        raise ViewerError(f"cannot start the Rerun viewer {args[0]}: {exc}") from None
    finally:
        if log_path is not None:
            out.close()  # type: ignore[union-attr]
    _wait_listening(proc, port)
    return proc


def has_display() -> bool:
    """Whether a native window can open here (X11 or Wayland)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
