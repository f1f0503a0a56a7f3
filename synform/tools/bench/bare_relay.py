"""A bare Zenoh relay: the floor under ``bench emulator``'s end-to-end figure.

``python -m synform.tools.bench.bare_relay ENDPOINT IN_KEY OUT_KEY...``: a router-mode
Zenoh session (the emulator's own router configuration) listening on ENDPOINT that
republishes every sample of IN_KEY on each OUT_KEY from its subscriber callback: no
synform code on the data path, no delay, no scheduler. Prints ``ready`` once declared and
runs until its stdin closes. What a client measures through it is Zenoh's Python path on
this machine, two hops; what the emulator adds is the difference.
"""

from __future__ import annotations

import json
import sys
from typing import Any

import zenoh

from synform.runtime.transport import router_config

READY = "ready"


def main(argv: list[str]) -> int:
    if len(argv) < 3:
        print("usage: bare_relay ENDPOINT IN_KEY OUT_KEY...", file=sys.stderr)
        return 2
    endpoint, key_in, keys_out = argv[0], argv[1], argv[2:]
    cfg = zenoh.Config.from_json5(json.dumps(router_config([endpoint])))
    with zenoh.open(cfg) as session:
        block = zenoh.CongestionControl.BLOCK  # as the emulator's rx publishers
        pubs = [session.declare_publisher(k, express=True, congestion_control=block)
                for k in keys_out]  # fmt: skip

        def relay(sample: Any) -> None:
            data = sample.payload.to_bytes()
            for pub in pubs:
                pub.put(data)

        session.declare_subscriber(key_in, relay)
        print(READY, flush=True)
        sys.stdin.read()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
