"""Helpers for tests that start real processes over a real router on loopback.

Every process a test starts carries a unique environment marker, so the test can prove
that none is left behind (and kill any that is, so one failure never leaks into the next).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

from synform.observe.summary import invalid_banner

MARK_ENV = "SYNFORM_TEST_MARK"
WAIT_S = 60.0  # how long a test waits for a condition that normally holds within seconds


def synform(*args: str) -> list[str]:
    return [sys.executable, "-m", "synform.cli.main", *args]


def run_verdict(metrics: dict) -> str:
    """A run's own verdict (docs/validity.md), for a failure's message: on a loaded machine
    it names what the machine broke instead of leaving a tolerance to explain itself."""
    return invalid_banner(metrics) or "run valid"


def marked_pids(mark: str) -> list[int]:
    """Live processes whose environment carries ``mark`` (zombies excluded)."""
    needle = f"{MARK_ENV}={mark}".encode()
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == os.getpid():
            continue
        try:
            if needle in (d / "environ").read_bytes().split(b"\0"):
                state = (d / "stat").read_text().rsplit(")", 1)[1].split()[0]
                if state != "Z":
                    out.append(int(d.name))
        except OSError:
            continue  # gone, or not ours to read
    return out


class Procs:
    """Start marked processes; :meth:`cleanup` kills whatever is left."""

    def __init__(self) -> None:
        self.mark = uuid.uuid4().hex
        self.env = {**os.environ, MARK_ENV: self.mark, "PYTHONUNBUFFERED": "1"}
        self.started: list[subprocess.Popen] = []

    def start(self, args: list[str], **kw) -> subprocess.Popen:
        kw.setdefault("stdout", subprocess.PIPE)
        kw.setdefault("stderr", subprocess.PIPE)
        kw.setdefault("env", self.env)  # a test's own env must extend self.env (the mark)
        p = subprocess.Popen(args, text=True, **kw)
        self.started.append(p)
        return p

    def leftovers(self, wait_s: float = 3.0) -> list[int]:
        """Marked processes still alive after up to ``wait_s``."""
        deadline = time.monotonic() + wait_s
        while (pids := marked_pids(self.mark)) and time.monotonic() < deadline:
            time.sleep(0.1)
        return pids

    def cleanup(self) -> str:
        """Kill every process left; what they wrote that nobody read (stdout and stderr
        not consumed by the test), each under its command line, for a failure's report."""
        for p in self.started:
            if p.poll() is None:
                p.kill()
        for pid in marked_pids(self.mark):  # their children too: they may hold the pipes
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        logs = []
        for p in self.started:
            p.wait()
            for name, f in (("stdout", p.stdout), ("stderr", p.stderr)):
                if f is None or f.closed:
                    continue
                reader = getattr(f, "lines_reader", None)
                text = reader.finish() if reader is not None else _drain(f)
                if text.strip():
                    logs.append(f"--- {' '.join(map(str, p.args))} ({name})\n{text}")
        self.started = []
        return "\n".join(logs)


def _drain(stream, timeout_s: float = 5.0) -> str:
    """The rest of a dead process's pipe, then closed; a pipe still held open by a
    process that is not ours is left to a daemon thread after ``timeout_s``."""
    got: list[str] = []
    reader = threading.Thread(target=lambda: got.append(stream.read()), daemon=True)
    reader.start()
    reader.join(timeout_s)
    if reader.is_alive():
        return f"(not read: the pipe was still open after {timeout_s} s)"
    stream.close()
    return got[0]


def run_to_end(args: list[str], timeout_s: float = 300.0) -> tuple[int, str, list[int]]:
    """Run ``args`` (one whole run, e.g. ``synform up``) to its end: (exit code, stderr,
    its processes still alive after it), every one of them killed afterwards."""
    p = Procs()
    proc = p.start(args)
    try:
        _, err = proc.communicate(timeout=timeout_s)
        leftovers = p.leftovers()
    finally:
        p.cleanup()
    return proc.returncode, err, leftovers


def put_paced(publisher, payloads: list[bytes], every_s: float) -> list[float]:
    """Put ``payloads`` one every ``every_s`` (on schedule, not after each other's drift);
    the monotonic time each one left at."""
    sent_at = []
    next_s = time.monotonic()
    for payload in payloads:
        next_s += every_s
        time.sleep(max(0.0, next_s - time.monotonic()))
        sent_at.append(time.monotonic())
        publisher.put(payload)
    return sent_at


class Lines:
    """All lines of a text stream, collected by a background thread."""

    def __init__(self, stream) -> None:
        self.lines: list[str] = []
        stream.lines_reader = self  # what it read goes into a failure's report (Procs)
        self._cond = threading.Condition()
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream) -> None:
        for line in stream:
            with self._cond:
                self.lines.append(line)
                self._cond.notify_all()

    def wait_for(self, needle: str, timeout_s: float) -> str:
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                for line in self.lines:
                    if needle in line:
                        return line
                rest = deadline - time.monotonic()
                if rest <= 0:
                    raise AssertionError(
                        f"no line with {needle!r} within {timeout_s} s; got:\n{self.text()}"
                    )
                self._cond.wait(rest)

    def text(self) -> str:
        return "".join(self.lines)

    def finish(self, timeout_s: float = 5.0) -> str:
        self._thread.join(timeout_s)
        return self.text()


def wait_until(
    cond, what: str = "condition", timeout_s: float = WAIT_S, poll_s: float = 0.01
) -> None:
    """Until ``cond()`` holds; fails naming ``what`` after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < deadline, f"no {what} within {timeout_s} s"
        time.sleep(poll_s)


def wait_for_emulator(bus, fleet: str = "demo", timeout_s: float = WAIT_S) -> None:
    """Until the emulator answers a query on its stats key.

    Also a barrier for this session's declarations: they travel on the same link as the
    query, in order, and the emulator lives in the router, so when its answer arrives the
    router holds every subscriber declared before the call.
    """
    from synform import wire

    # each query waits up to 1 s for an answer itself: no pause between them
    wait_until(lambda: bus.get(wire.key_emulator_stats(fleet), 1.0), "emulator answer",
               timeout_s, poll_s=0.0)  # fmt: skip
