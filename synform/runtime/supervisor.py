"""Child processes of ``synform up``: spawn, watch, stop -- and never leave one behind.

Each child is a fresh interpreter (``python -m synform.cli.main ...``: spawned, never a
fork of a process with a Zenoh session), in a session and process group of its own, so a
Ctrl-C in the terminal reaches only ``up``, which then stops them in stages
(:meth:`Supervisor.stop_all`): SIGTERM to every group of a stage at once, SIGKILL to what
outlives the stage's grace. The grace follows the stage's own stop times: at least
``GRACE_FLOOR_S``, and ``STRAGGLER_FACTOR`` times the latest exit so far -- load slows
every child of a stage alike, so only a child that stays long after its peers have gone
is killed. Children also ask the kernel for SIGTERM if ``up`` itself dies
(``synform.realtime.die_with_parent``). Output goes to one log file per child; the tail of
a dead child's log is shown with its name.

For ``--chaos``, :meth:`Supervisor.kill` SIGKILLs a child on purpose (its exit is expected)
and :meth:`Supervisor.respawn_later` asks for it to be started again with the same arguments
(appending to its log) by :meth:`Supervisor.service`, on the main thread: the kernel's
parent-death signal fires when the *thread* that started a child ends.
"""

from __future__ import annotations

import contextlib
import os
import queue
import select
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from synform.runtime.realtime import PARENT_ENV

# A stopping agent is bounded by its session close (``agent_process.CLOSE_BOUND_S``); a
# stage's grace is at least ten times the slowest stop time measured (150 agents, docs/
# reliability.md "Teardown") and grows with the stage's own exits.
GRACE_FLOOR_S = 5.0
STRAGGLER_FACTOR = 3.0

EXIT_RUNTIME = 1  # the run itself failed (a router unreachable, a process lost)
# --require-valid: the run finished, but the machine did not keep its timing (docs/validity.md)
EXIT_INVALID = 3


def is_emulator(name: str) -> bool:
    """The emulator, or a shard of a mesh of them (``emulator-<i>``)."""
    return name == "emulator" or name.startswith("emulator-")


@dataclass
class Child:
    name: str
    popen: subprocess.Popen
    log_path: Path
    args: list[str]
    stopping: bool = False  # we asked it to stop: its exit is expected
    chaos_killed: bool = False  # SIGKILLed on purpose by a chaos fault
    stop_s: float | None = None  # from our SIGTERM to its exit
    grace_s: float | None = None  # its stage's grace when the stage ended
    sigkilled: bool = False  # still running when its grace ended

    @property
    def pid(self) -> int:
        return self.popen.pid

    @property
    def returncode(self) -> int | None:
        return self.popen.poll()

    def describe_exit(self) -> str:
        rc = self.popen.returncode
        if rc is None:
            return "is running"
        if rc < 0:
            return f"was killed by {signal.Signals(-rc).name}"
        return f"exited with code {rc}"

    def log_tail(self, lines: int = 8) -> str:
        try:
            text = self.log_path.read_text(errors="replace").splitlines()
        except OSError:
            return ""
        return "\n".join(text[-lines:])


class Supervisor:
    def __init__(self, logs_dir: Path) -> None:
        self.logs_dir = logs_dir
        self.children: dict[str, Child] = {}
        self.first_failure: Child | None = None  # the first child found ended on its own
        self._respawns: queue.SimpleQueue[str] = queue.SimpleQueue()
        self._stopped: list[Child] = []  # in the order they were stopped

    def spawn(self, name: str, args: list[str], append: bool = False) -> Child:
        self.logs_dir.mkdir(parents=True, exist_ok=True)
        log_path = self.logs_dir / f"{name}.log"
        env = {**os.environ, PARENT_ENV: str(os.getpid())}
        with log_path.open("ab" if append else "wb") as log:
            popen = subprocess.Popen(
                [sys.executable, "-m", "synform.cli.main", *args],
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
                env=env,
                start_new_session=True,
            )
        child = Child(name, popen, log_path, args)
        self.children[name] = child
        return child

    def kill(self, name: str) -> None:
        """SIGKILL ``name`` on purpose (a chaos fault) and reap it."""
        c = self.children[name]
        c.stopping = c.chaos_killed = True
        with contextlib.suppress(ProcessLookupError):
            os.killpg(c.pid, signal.SIGKILL)
        c.popen.wait()

    def respawn_later(self, name: str) -> None:
        """Have the next :meth:`service` start ``name`` again (any thread may ask)."""
        self._respawns.put(name)

    def service(self) -> None:
        """Start what :meth:`respawn_later` asked for (call from the main thread)."""
        while not self._respawns.empty():
            name = self._respawns.get()
            self.spawn(name, self.children[name].args, append=True)

    def pids(self) -> dict[str, int]:
        return {name: c.pid for name, c in self.children.items()}

    def unexpected_exit(self) -> Child | None:
        """A child that ended without being asked to (the first one found, remembered)."""
        if self.first_failure is None:
            for c in self.children.values():
                if not c.stopping and c.returncode is not None:
                    self.first_failure = c
                    break
        return self.first_failure

    def stop(self, names: list[str]) -> None:
        """One stage: SIGTERM ``names`` together, wait, SIGKILL what outlives the grace;
        reap all and record each one's stop time (SIGTERM to exit, seen through a pidfd
        the moment it exits)."""
        group = [self.children[n] for n in names if n in self.children]
        self._stopped += group
        waiting: dict[int, Child] = {}
        sent = time.monotonic()
        for c in group:
            c.stopping = True
            if c.returncode is None:
                waiting[os.pidfd_open(c.pid)] = c
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(c.pid, signal.SIGTERM)
        poller = select.poll()
        for fd in waiting:
            poller.register(fd, select.POLLIN)
        grace_s = GRACE_FLOOR_S
        while waiting and (left_s := sent + grace_s - time.monotonic()) > 0:
            for fd, _ in poller.poll(1e3 * left_s):
                c = waiting.pop(fd)
                c.stop_s = time.monotonic() - sent
                grace_s = max(grace_s, STRAGGLER_FACTOR * c.stop_s)
                poller.unregister(fd)
                os.close(fd)
                c.popen.wait()
        for fd, c in waiting.items():
            with contextlib.suppress(ProcessLookupError):
                os.killpg(c.pid, signal.SIGKILL)
            c.popen.wait()
            c.stop_s = time.monotonic() - sent
            c.sigkilled = True
            os.close(fd)
        for c in group:
            c.grace_s = grace_s

    def stop_all(self) -> None:
        """Agents first (their last commands still reach a live world, whose watchdog then
        brakes their robots), then the world and the monitor together (the monitor has seen
        every agent's last report), the emulator (every shard) last: it is the router every
        other process's last messages and session close go through."""
        self.stop(
            [n for n in self.children if n not in ("world", "monitor") and not is_emulator(n)]
        )
        self.stop(["world", "monitor"])
        self.stop([n for n in self.children if is_emulator(n)])

    def teardown(self, role: Callable[[str], str]) -> dict[str, Any]:
        """Every stopped child's stop time and exit, and each ``role(name)``'s distribution."""
        procs = {
            c.name: {
                "stop_s": c.stop_s,
                "grace_s": c.grace_s,
                "sigkilled": c.sigkilled,
                "returncode": c.returncode,
            }
            for c in self._stopped
            if c.stop_s is not None
        }
        roles: dict[str, dict[str, Any]] = {}
        for n, p in procs.items():
            r = roles.setdefault(role(n), {"stop_s": [], "sigkilled": []})
            r["stop_s"].append(p["stop_s"])
            if p["sigkilled"]:
                r["sigkilled"].append(n)
        for r in roles.values():
            t = np.asarray(r.pop("stop_s"))
            p50, p99 = np.percentile(t, [50, 99])
            r.update(n=int(t.size), p50_s=float(p50), p99_s=float(p99), max_s=float(t.max()))
        return {"roles": roles, "processes": procs}
