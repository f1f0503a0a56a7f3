"""OS plumbing shared by the real-time process shells (agent, world, emulator, up).

Precise waiting: Linux lets a thread's timers fire up to its *timer slack* late (50 µs by
default), so a plain ``time.sleep`` wakes tens of µs late. With the
slack at 1 ns, sleeping to within ``SPIN_S`` of the target and finishing with ``sleep(0)``
(which releases the GIL, so Zenoh callbacks keep running) wakes within a few µs.

Lifecycle: SIGINT/SIGTERM set a stop event (loops finish their step and clean up); a
child of ``synform up`` asks the kernel for SIGTERM when its parent dies, so even a
killed ``up`` leaves no orphans. A process whose work is done leaves through
:func:`exit_now`: the interpreter's own teardown (a full garbage collection of every
module's objects) is CPU work that a hundred processes stopping together on a few cores
would queue for, seconds each, for nothing.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import resource
import signal
import sys
import threading
import time
from collections.abc import Callable
from typing import NoReturn

SPIN_S = 200e-6  # the last stretch before a deadline is spent yielding, not sleeping


GIL_SWITCH_S = 0.0005  # a waiting thread gets the GIL within this (CPython default 5 ms)


PARENT_ENV = "SYNFORM_PARENT_PID"  # set by `synform up` for its children


_PR_SET_PDEATHSIG = 1


_PR_SET_TIMERSLACK = 29


def _prctl(option: int, value: int) -> None:
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):  # not fatal, only less precise
            ctypes.CDLL(None, use_errno=True).prctl(option, value, 0, 0, 0)


def tune_process() -> None:
    """Call first thing in a real-time process, before any thread starts (threads inherit
    the timer slack of the thread that creates them)."""
    sys.setswitchinterval(GIL_SWITCH_S)
    _prctl(_PR_SET_TIMERSLACK, 1)


def sleep_until(
    target_s: float, clock: Callable[[], float] = time.monotonic, spin_s: float = SPIN_S
) -> float:
    """Wait until ``clock() >= target_s``; returns the clock reading at wake-up.

    ``spin_s = 0`` sleeps all the way (no yielding loop): a few tens of µs later, for no
    CPU, which is what a machine running a hundred robot processes needs.
    """
    now = clock()
    rest = target_s - now - spin_s
    if rest > 0:
        time.sleep(rest)
        now = clock()
    while now < target_s:
        time.sleep(0 if spin_s > 0 else target_s - now)
        now = clock()
    return now


def stop_on_signals() -> threading.Event:
    """An event set by SIGINT or SIGTERM (call from the main thread).

    The event is set by a watcher thread woken through ``signal.set_wakeup_fd``, never by
    the Python-level handler: that handler runs in the main thread between bytecodes, and
    an ``Event.set`` there deadlocks when the main thread already holds the event's lock
    (two signals in a row, e.g. SIGTERM from ``up`` and the parent-death signal).
    """
    stop = threading.Event()
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)
    signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)

    def ignore(signum: int, frame: object) -> None:
        """The wake-up byte is written by the C handler; nothing to do here."""

    signal.signal(signal.SIGINT, ignore)
    signal.signal(signal.SIGTERM, ignore)

    def watch() -> None:
        while not os.read(read_fd, 64):
            pass
        stop.set()

    threading.Thread(target=watch, name="stop-signals", daemon=True).start()
    return stop


def parent_death_signal() -> None:
    """SIGTERM this process when its parent dies (for ``Popen(preexec_fn=...)``)."""
    _prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


def die_with_parent() -> None:
    """If started by ``synform up``: SIGTERM this process when ``up`` dies, however it dies."""
    want = os.environ.get(PARENT_ENV)
    if not want:
        return
    _prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    if str(os.getppid()) != want:  # the parent died before the request took effect
        os.kill(os.getpid(), signal.SIGTERM)


def usage() -> tuple[float, float]:
    """(CPU seconds used so far, peak RSS in MB) of this process."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime, r.ru_maxrss / 1024.0


def exit_now(code: int = 0) -> NoReturn:
    """End this process at once with ``code``: logs and standard streams flushed, no
    interpreter teardown (call once every resource that needs closing is closed)."""
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):  # a closed or broken stream: nothing to flush
            stream.flush()
    os._exit(code)
