"""`synform up` leaves no process behind: on SIGINT, on SIGTERM, when one agent dies (it
is reported by name and the rest stop cleanly), when up itself is SIGKILLed, and when
nothing can start. A process lost before the world finished fails the run; one that needs
SIGKILL after the world finished is a warning (the run's data is complete). An agent
stopped while the world still runs sends its safe stop as its last command."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest
from runtime_procs import Lines, synform

from synform.runtime.transport import free_endpoint

LONG_RUN_S = 38  # about how long this module runs: the longest start first (conftest)

UP_S = 60.0  # start-up (imports, solver builds) on a busy 2-core machine


def _start_up(
    procs, *extra: str, duration_s: float = 30.0
) -> tuple[subprocess.Popen, Lines, dict[str, int]]:
    up = procs.start(
        synform("up", "default", "--duration", str(duration_s), "--listen", free_endpoint(),
                "--quiet", *extra)
    )  # fmt: skip
    err = Lines(up.stderr)
    line = err.wait_for("all processes up", UP_S)
    pids = {n: int(p) for n, p in re.findall(r"(\w+) (\d+)", line.split("(", 1)[1])}
    assert set(pids) == {"emulator", "world", "leader", "f1", "f2", "f3", "f4"}
    return up, err, pids


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_stop_signal_stops_every_process(procs, sig: int, code: int) -> None:
    up, err, _ = _start_up(procs)
    up.send_signal(sig)
    assert up.wait(timeout=30) == code
    text = err.finish()
    assert procs.leftovers() == []
    assert "Traceback" not in text and "killed" not in text and "exited" not in text, text


def test_a_dead_agent_is_named_and_the_rest_stop_cleanly(procs) -> None:
    up, err, pids = _start_up(procs)
    os.kill(pids["f2"], signal.SIGKILL)
    assert up.wait(timeout=30) == 1
    text = err.finish()
    assert f"f2 (pid {pids['f2']}) was killed by SIGKILL" in text
    assert "stopping every other process" in text
    others = [n for n in pids if n != "f2"]
    assert not any(f"{n} (pid" in text for n in others), text  # all others stopped with 0
    assert procs.leftovers() == []


def test_a_child_killed_after_the_run_finished_is_a_warning(procs, tmp_path: Path) -> None:
    metrics = tmp_path / "m.json"
    up, err, pids = _start_up(procs, "--json", str(metrics), duration_s=3.0)
    os.kill(pids["f3"], signal.SIGSTOP)  # deaf to SIGTERM: only SIGKILL ends it
    # A frozen agent holds the run up until the router drops its session (Zenoh's lease).
    assert up.wait(timeout=3 * UP_S) == 0
    text = err.finish()
    assert f"warning: f3 (pid {pids['f3']}) needed SIGKILL" in text, text
    assert "the run had finished, its metrics are complete" in text
    teardown = json.loads(metrics.read_text())["teardown"]
    assert teardown["roles"]["agent"]["sigkilled"] == ["f3"]
    f3 = teardown["processes"].pop("f3")
    assert f3["sigkilled"] and f3["stop_s"] >= f3["grace_s"] > 0
    assert all(p["returncode"] == 0 for p in teardown["processes"].values()), teardown
    assert procs.leftovers() == []


def test_children_die_with_a_killed_up(procs) -> None:
    up, _, _ = _start_up(procs)
    up.kill()
    up.wait(timeout=10)
    assert procs.leftovers(wait_s=15.0) == []


def test_a_busy_port_is_reported_and_nothing_is_left(procs) -> None:
    ep = free_endpoint()
    host, port = ep.removeprefix("tcp/").split(":")
    with socket.socket() as s:
        s.bind((host, int(port)))
        s.listen()
        up = procs.start(synform("up", "default", "--listen", ep, "--quiet"))
        _, err = up.communicate(timeout=UP_S)
    assert up.returncode == 1
    assert "emulator (pid" in err and "cannot listen on" in err
    assert procs.leftovers() == []


def test_a_bad_scenario_starts_nothing(procs) -> None:
    up = procs.start(synform("up", "default", "--set", "robots.f1.rho_m=-1"))
    _, err = up.communicate(timeout=30)
    assert up.returncode == 2
    assert err.count("\n") == 1 and "robots.f1.rho_m" in err
    assert procs.leftovers() == []


def test_an_agent_stopped_during_the_run_sends_its_safe_stop_last(procs, tmp_path: Path) -> None:
    up = procs.start(
        synform("up", "default", "--duration", "60", "--listen", free_endpoint(), "--quiet",
                "--out", str(tmp_path / "run"))
    )  # fmt: skip
    err = Lines(up.stderr)
    err.wait_for("all processes up", UP_S)
    deadline = time.monotonic() + UP_S
    for rid in ("leader", "f1", "f2", "f3", "f4"):  # every agent past its first pose
        log = tmp_path / "run" / "logs" / f"{rid}.log"
        while "running (epoch" not in log.read_text():
            assert time.monotonic() < deadline, log.read_text()
            time.sleep(0.05)
    up.send_signal(signal.SIGTERM)
    assert up.wait(timeout=60) == 143
    assert "warning" not in err.finish()
    for rid in ("leader", "f1", "f2", "f3", "f4"):
        text = (tmp_path / "run" / "logs" / f"{rid}.log").read_text()
        assert "last command (safe stop)" in text and "session closed in" in text, text
    assert procs.leftovers() == []
