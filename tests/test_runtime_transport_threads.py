"""A client session receives on one Zenoh thread, and leaves no runtime setting behind.

Each case runs a client in its own process (Zenoh builds its runtime once per process, at
its first session), sends one sample to itself through a router in this test's process and
then lists its own threads (waiting for the expected number: Tokio's workers name
themselves when they first run, which on a loaded machine can come after the sample).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from synform.runtime.transport import Bus, free_endpoint

pytestmark = pytest.mark.realtime
LIGHT = True  # a router and a process or two, no fleet: no lane (conftest)

CLIENT = """
import json, os, sys, threading, time
from pathlib import Path
from synform.runtime.transport import Bus
bus = Bus.client([sys.argv[1]], timeout_s=20)
got = threading.Event()
bus.subscribe("t/echo", lambda key, payload: got.set())
pub = bus.publisher("t/echo")
while not got.is_set():  # the first put may precede the router's knowledge of the subscriber
    pub.put(b"x")
    got.wait(0.05)
def rx_threads():
    names = [(t / "comm").read_text().strip() for t in Path("/proc/self/task").iterdir()]
    return sorted(n for n in names if n.startswith("rx-"))
deadline = time.monotonic() + 20  # worker threads name themselves once they run
while len(rx_threads()) < int(sys.argv[2]) and time.monotonic() < deadline:
    time.sleep(0.05)
print(json.dumps({"rx": rx_threads(), "env": os.environ.get("ZENOH_RUNTIME")}))
os._exit(0)
"""


def _client_threads(endpoint: str, env: dict[str, str], expected: int) -> dict:
    """The client's receiving threads, once ``expected`` have started (or after 20 s)."""
    out = subprocess.run(
        [sys.executable, "-c", CLIENT, endpoint, str(expected)], env=env, capture_output=True,
        text=True,
        timeout=60, check=True,
    )  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def router():
    endpoint = free_endpoint()
    with Bus.router([endpoint]):
        yield endpoint


def test_a_client_receives_on_one_thread_and_its_children_inherit_no_setting(router):
    env = {k: v for k, v in os.environ.items() if k != "ZENOH_RUNTIME"}
    seen = _client_threads(router, env, 1)
    assert seen["rx"] == ["rx-0"]
    assert seen["env"] is None


def test_a_runtime_setting_of_the_users_own_wins(router):
    env = {**os.environ, "ZENOH_RUNTIME": "(rx: (worker_threads: 3))"}
    seen = _client_threads(router, env, 3)
    assert len(seen["rx"]) >= 3
    assert seen["env"] == "(rx: (worker_threads: 3))"
