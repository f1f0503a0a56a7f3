"""A client session receives on one Zenoh thread, and leaves no runtime setting behind.

Each case runs a client in its own process (Zenoh builds its runtime once per process, at
its first session), sends one sample to itself through a router in this test's process and
then lists its own threads.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from synform.runtime.transport import Bus, free_endpoint

pytestmark = pytest.mark.realtime

CLIENT = """
import json, os, sys, threading
from pathlib import Path
from synform.runtime.transport import Bus
bus = Bus.client([sys.argv[1]], timeout_s=20)
got = threading.Event()
bus.subscribe("t/echo", lambda key, payload: got.set())
pub = bus.publisher("t/echo")
while not got.is_set():  # the first put may precede the router's knowledge of the subscriber
    pub.put(b"x")
    got.wait(0.05)
names = [(t / "comm").read_text().strip() for t in Path("/proc/self/task").iterdir()]
print(json.dumps({"rx": sorted(n for n in names if n.startswith("rx-")),
                  "env": os.environ.get("ZENOH_RUNTIME")}))
os._exit(0)
"""


def _client_threads(endpoint: str, env: dict[str, str]) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", CLIENT, endpoint], env=env, capture_output=True, text=True,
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
    seen = _client_threads(router, env)
    assert seen["rx"] == ["rx-0"]
    assert seen["env"] is None


def test_a_runtime_setting_of_the_users_own_wins(router):
    seen = _client_threads(router, {**os.environ, "ZENOH_RUNTIME": "(rx: (worker_threads: 3))"})
    assert len(seen["rx"]) >= 3
    assert seen["env"] == "(rx: (worker_threads: 3))"
