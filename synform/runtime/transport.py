"""The one module that speaks Zenoh: sessions, publishers, subscribers, queries, liveliness.

Everything else in synform sees plain Python: key expressions are ``str``, payloads are
``bytes``, callbacks are ``(key, payload) -> None``. Endpoints are explicit and multicast
scouting is off everywhere (containers and most networks carry no multicast); the router
opens with ``scouting.delay: 0`` (without it opening takes 0.5 s instead of a few ms,
docs/architecture.md, "Zenoh"). Zenoh's own timestamps are never exposed: skewed time
travels in payloads.

Callbacks run on Zenoh's threads: keep them short (decode, enqueue, return).
"""

from __future__ import annotations

import contextlib
import json
import os
import random
import re
import socket
import threading
import time
from collections.abc import Callable, Collection
from typing import Any

import zenoh

from synform.security.credentials import merge_config

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
# tcp/<host>:<port>, udp/..., quic/..., tls/... ; host may be a bracketed IPv6 address.
_ENDPOINT = re.compile(r"^(tcp|udp|tls|quic|ws)/(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(\d{1,5})$")

CLIENT_OPEN_TIMEOUT_MS = 2000
UNDECLARE_RETRY_S = 0.001  # a subscription's running callback returns within microseconds
Callback = Callable[[str, bytes], None]
AttachedCallback = Callable[[str, bytes, bytes | None], None]  # (key, payload, attachment)
Refused = Callable[[str], str | None]  # endpoint -> why its router refused us, or None
QueryHandler = Callable[[str, str], list[tuple[str, bytes]]]  # (key, parameters) -> replies
# (key, parameters, the query) -> replies now, or None: the handler kept the query
HoldingHandler = Callable[[str, str, "HeldQuery"], list[tuple[str, bytes]] | None]
RequestHandler = Callable[[bytes], bytes]  # request payload -> the one reply
AliveCallback = Callable[[str, bool], None]  # (token key, alive?)

_log_ready = False


PORT_RANGE_ENV = "SYNFORM_PORT_RANGE"  # "LO-HI": where free ports are picked (else the kernel)


def _port_range() -> tuple[int, int] | None:
    raw = os.environ.get(PORT_RANGE_ENV)
    if not raw:
        return None
    try:
        lo, hi = (int(x) for x in raw.split("-"))
    except ValueError:
        raise TransportError(f"{PORT_RANGE_ENV}: {raw!r} is not LO-HI") from None
    if not 1 <= lo <= hi <= 65535:
        raise TransportError(f"{PORT_RANGE_ENV}: {raw!r} is not a range of TCP ports")
    return lo, hi


def free_ports(n: int, host: str = "127.0.0.1", avoid: Collection[int] = ()) -> list[int]:
    """``n`` distinct TCP ports on ``host`` that are free right now, none of ``avoid``
    (ports already chosen for a router that has not bound them yet): the kernel's choice, or
    random ones within ``$SYNFORM_PORT_RANGE``. A port is free until someone binds it, so
    pickers that run at once (parallel test workers) each get a range of their own."""
    span = _port_range()
    socks: list[socket.socket] = []  # held bound until all are chosen: each one differs
    chosen: list[int] = []
    try:
        if span is None:
            while len(chosen) < n:
                socks.append(socket.socket())
                socks[-1].bind((host, 0))
                if (port := socks[-1].getsockname()[1]) not in avoid:
                    chosen.append(port)
        else:
            ports = [p for p in range(span[0], span[1] + 1) if p not in avoid]
            random.shuffle(ports)
            for port in ports:
                if len(chosen) == n:
                    break
                sock = socket.socket()
                try:
                    sock.bind((host, port))
                except OSError:  # taken: try the next
                    sock.close()
                    continue
                socks.append(sock)
                chosen.append(port)
            if len(chosen) < n:
                raise TransportError(f"{PORT_RANGE_ENV}: fewer than {n} free ports in {span}")
        return chosen
    finally:
        for sock in socks:
            sock.close()


def free_endpoints(n: int, host: str = "127.0.0.1") -> list[str]:
    """``n`` ``tcp/`` endpoints on ``host`` with distinct ports, free right now."""
    return [f"tcp/{host}:{port}" for port in free_ports(n, host)]


def free_endpoint(host: str = "127.0.0.1") -> str:
    """A ``tcp/`` endpoint on ``host`` whose port is free right now."""
    return free_endpoints(1, host)[0]


class TransportError(RuntimeError):
    """A session that cannot be opened or an endpoint that cannot be used (one line)."""


class EndpointError(TransportError):
    """An endpoint that is not of the form ``<proto>/<host>:<port>`` (a usage error)."""


class LoginRefused(TransportError):
    """A router answered and refused this session (credentials): retrying cannot help."""


def check_endpoint(endpoint: str) -> str:
    m = _ENDPOINT.match(endpoint)
    if m is None or not 0 < int(m.group(3)) < 65536:
        raise EndpointError(
            f"endpoint {endpoint!r}: expected <proto>/<host>:<port>, e.g. {DEFAULT_ENDPOINT}"
        )
    return endpoint


def _scouting(router: bool) -> dict[str, Any]:
    out: dict[str, Any] = {"multicast": {"enabled": False}, "gossip": {"enabled": False}}
    if router:
        out["delay"] = 0
    return out


# Payloads are plain bytes, never shared-memory buffers: with shared memory on, every
# session runs a watchdog thread costing ~1 ms of CPU a second (0.1 % of a core per
# process, a tenth of a core for a hundred robots).
_NO_SHM = {"shared_memory": {"enabled": False}}


def router_config(listen: list[str], peers: list[str] | None = None) -> dict[str, Any]:
    """A router listening on ``listen`` and connected to the routers at ``peers`` (a mesh:
    Zenoh retries a peer until it answers, and again whenever the link drops). Connect each
    pair of routers from one side only: two that dial each other at once can both drop the
    link (Zenoh's concurrent opening of one session from both ends)."""
    return {
        "mode": "router",
        "listen": {"endpoints": [check_endpoint(e) for e in listen]},
        "connect": {"endpoints": [check_endpoint(e) for e in peers or []]},
        "scouting": _scouting(router=True),
        "transport": dict(_NO_SHM),
    }


def client_config(connect: list[str]) -> dict[str, Any]:
    return {
        "mode": "client",
        "connect": {"endpoints": [check_endpoint(e) for e in connect]},
        "scouting": _scouting(router=False),
        # A router answers its handshake in ms; a port held by something else must not
        # stall each connection attempt for Zenoh's default 10 s.
        "transport": {"unicast": {"open_timeout": CLIENT_OPEN_TIMEOUT_MS}, **_NO_SHM},
    }


# A client's one link to its router is received by one thread: with Zenoh's default of two
# receiving workers, every sample also wakes the second one, which looks for work to steal
# (≈ 20 % more CPU per received sample, docs/architecture.md, "Scaling"). Zenoh reads this
# when a process opens its first session; a ZENOH_RUNTIME of the user's own wins.
CLIENT_RUNTIME = "(rx: (worker_threads: 1))"
_RUNTIME_ENV = "ZENOH_RUNTIME"


def _open_client(cfg: str) -> Any:
    """``zenoh.open`` with :data:`CLIENT_RUNTIME` (unless the environment sets its own), not
    left in the environment for child processes (a router, with a link per process, keeps
    Zenoh's default)."""
    if _RUNTIME_ENV in os.environ:
        return zenoh.open(zenoh.Config.from_json5(cfg))
    os.environ[_RUNTIME_ENV] = CLIENT_RUNTIME
    try:
        return zenoh.open(zenoh.Config.from_json5(cfg))
    finally:
        del os.environ[_RUNTIME_ENV]


def _init_log() -> None:
    global _log_ready
    if not _log_ready:
        # A refused handshake is logged by Zenoh as a multi-line ERROR per attempt; our
        # own one-line diagnosis (``Bus.client``'s ``refused``) replaces it.
        zenoh.init_log_from_env_or("error,zenoh_transport::unicast::establishment=off")
        _log_ready = True


def _reason(exc: Exception) -> str:
    """Zenoh's error text without its source location."""
    text = (str(exc).splitlines() or ["unable to connect"])[0]
    return text.split(" at /")[0].rstrip(". !") or "unable to connect"


def _payload(sample: Any) -> bytes:
    return sample.payload.to_bytes()


class Querier:
    """A pre-declared query on one key: ``get()`` returns ``[(key, payload), ...]``."""

    def __init__(self, querier: Any) -> None:
        self._q = querier

    def get(self, parameters: str = "") -> list[tuple[str, bytes]]:
        out = []
        for reply in self._q.get(parameters=parameters or None):
            ok = reply.ok
            if ok is not None:
                out.append((str(ok.key_expr), _payload(ok)))
        return out


class HeldQuery:
    """A query answered later: it stays open (its querier waits, up to its own timeout)
    until :meth:`answer`."""

    def __init__(self, query: Any) -> None:
        self._query = query

    def answer(self, replies: list[tuple[str, bytes]]) -> None:
        """Send ``replies`` (none: the querier gets nothing) and close the query."""
        try:
            for rkey, payload in replies:
                self._query.reply(rkey, payload, express=True)
        except zenoh.ZError:
            pass  # the querier is gone, or its session: nobody waits for these
        finally:
            self._query.drop()


class Publisher:
    def __init__(self, pub: Any) -> None:
        self._pub = pub

    def put(self, payload: bytes, attachment: bytes | None = None) -> None:
        """``attachment``: bytes carried beside the payload (rmw_zenoh's sample metadata)."""
        self._pub.put(payload, attachment=attachment)

    def has_subscribers(self) -> bool:
        """Whether a subscriber of its key is known (Zenoh's matching status, kept by the
        session: no round trip). A put while there is none is dropped by Zenoh anyway."""
        return bool(self._pub.matching_status.matching)

    def put_unless_closed(self, payload: bytes) -> bool:
        """:meth:`put` from a callback that may still run while the session closes: False
        (nothing sent) once the publisher is undeclared, or while it is being undeclared
        (RuntimeError "Already mutably borrowed": :meth:`Bus.close` holds it)."""
        try:
            self._pub.put(payload)
        except (zenoh.ZError, RuntimeError):
            return False
        return True


class Subscription:
    """A declared subscriber; :meth:`undeclare` ends it before the session closes."""

    def __init__(self, bus: Bus, sub: Any) -> None:
        self._bus = bus
        self._sub = sub

    def undeclare(self) -> None:
        """Stop receiving (not from inside this subscription's own callback: it waits for a
        running callback to return)."""
        if self._sub not in self._bus._declared:
            return
        while True:
            try:
                self._sub.undeclare()
            except RuntimeError:  # "Already borrowed": its callback runs right now
                time.sleep(UNDECLARE_RETRY_S)
                continue
            except zenoh.ZError:
                pass  # gone with a broken session: nothing left to undeclare
            break
        self._bus._declared.remove(self._sub)


class Inbox:
    """A subscription whose samples wait in Zenoh's own ring buffer until :meth:`drain`:
    no Python thread wakes per sample (for traffic whose arrival time nobody needs). A full
    ring drops its oldest sample, so a flood never blocks Zenoh's receiving thread."""

    def __init__(self, sub: Any) -> None:
        self._sub = sub

    def drain(self) -> list[tuple[str, bytes]]:
        """Every ``(key, payload)`` received since the last call, oldest first."""
        out = []
        while (sample := self._sub.try_recv()) is not None:
            out.append((str(sample.key_expr), _payload(sample)))
        return out


class Bus:
    """One Zenoh session and everything declared on it (undeclared again by :meth:`close`)."""

    def __init__(self, session: Any) -> None:
        self._s = session
        self._declared: list[Any] = []
        self._closing = False

    # -- opening ----------------------------------------------------------------------------

    @classmethod
    def router(
        cls,
        listen: list[str],
        overlay: dict[str, Any] | None = None,
        peers: list[str] | None = None,
    ) -> Bus:
        """A router session listening on ``listen`` (the emulator is the fleet's router),
        connected to the routers at ``peers``; ``overlay`` is merged into its config
        (credentials and access control)."""
        _init_log()
        cfg = json.dumps(merge_config(router_config(listen, peers), overlay or {}))
        try:
            return cls(zenoh.open(zenoh.Config.from_json5(cfg)))
        except zenoh.ZError as exc:
            raise TransportError(f"cannot listen on {', '.join(listen)}: {_reason(exc)}") from None

    @classmethod
    def client(
        cls,
        connect: list[str],
        timeout_s: float = 30.0,
        give_up: Callable[[], bool] = lambda: False,
        overlay: dict[str, Any] | None = None,
        refused: Refused | None = None,
    ) -> Bus:
        """A client session; retries until the router answers, ``timeout_s`` passes or
        ``give_up()`` says so. ``overlay`` is merged into the config (credentials).

        Zenoh reports a refused login exactly like an absent router ("Unable to connect"),
        so after an attempt that failed at once (a handshake that got no answer takes the
        open timeout) ``refused(endpoint)`` may tell that a router answered and refused
        us; two such attempts in a row (one could meet a router still starting) end the
        retry with :class:`LoginRefused`."""
        _init_log()
        cfg = json.dumps(merge_config(client_config(connect), overlay or {}))
        deadline = time.monotonic() + timeout_s
        refusals = 0
        while True:
            started = time.monotonic()
            try:
                return cls(_open_client(cfg))
            except zenoh.ZError as exc:
                quick = time.monotonic() - started < CLIENT_OPEN_TIMEOUT_MS / 2000
                why = [refused(e) for e in connect] if refused is not None and quick else []
                refusals = refusals + 1 if why and all(why) else 0
                if refusals >= 2:
                    raise LoginRefused(str(why[0])) from None
                if time.monotonic() >= deadline or give_up():
                    raise TransportError(
                        f"cannot reach a router at {', '.join(connect)} within {timeout_s:g} s "
                        f"({_reason(exc)})"
                    ) from None
            time.sleep(0.05)

    def close(self) -> None:
        """Undeclare everything, then close the session (once: later calls return)."""
        if self._closing:
            return
        self._closing = True
        for d in reversed(self._declared):
            # Already gone with a broken session: nothing left to clean up. RuntimeError
            # ("Already borrowed"): its callback is running right now; the session's close
            # below undeclares it all the same.
            with contextlib.suppress(zenoh.ZError, RuntimeError):
                d.undeclare()
        self._declared.clear()
        self._s.close()

    def close_within(self, timeout_s: float) -> bool:
        """:meth:`close`, waiting for it at most ``timeout_s``; whether it finished. A close
        that has not (a router that stopped answering) is abandoned to the process's exit."""
        closer = threading.Thread(target=self.close, name="bus-close", daemon=True)
        closer.start()
        closer.join(timeout_s)
        return not closer.is_alive()

    def __enter__(self) -> Bus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _keep(self, obj: Any) -> Any:
        self._declared.append(obj)
        return obj

    # -- pub/sub ----------------------------------------------------------------------------

    def publisher(self, key: str, express: bool = True, droppable: bool = False) -> Publisher:
        """``express`` sends each put at once instead of batching (lower latency).

        Control traffic blocks briefly when Zenoh's queue is congested instead of being
        dropped (Zenoh's default for puts): losing a message is the emulator's decision,
        never the transport's. ``droppable`` is for monitor-only traffic and for replies
        whose loss the receiver counts (a delivered pose: ``pose_timeouts``).
        """
        cc = zenoh.CongestionControl.DROP if droppable else zenoh.CongestionControl.BLOCK
        return Publisher(
            self._keep(self._s.declare_publisher(key, express=express, congestion_control=cc))
        )

    def put(self, key: str, payload: bytes) -> None:
        """One put, sent at once and never dropped (it blocks briefly while Zenoh's queue
        is congested): for the rare message that must arrive on a key whose declared
        publisher is droppable (the world's first round of poses)."""
        self._s.put(key, payload, congestion_control=zenoh.CongestionControl.BLOCK, express=True)

    def subscribe(self, key: str, callback: Callback) -> Subscription:
        def on_sample(sample: Any) -> None:
            callback(str(sample.key_expr), _payload(sample))

        return Subscription(self, self._keep(self._s.declare_subscriber(key, on_sample)))

    def subscribe_attached(self, key: str, callback: AttachedCallback) -> Subscription:
        """:meth:`subscribe`, the callback also getting the sample's attachment (or None)."""

        def on_sample(sample: Any) -> None:
            att = sample.attachment
            callback(
                str(sample.key_expr), _payload(sample), None if att is None else att.to_bytes()
            )

        return Subscription(self, self._keep(self._s.declare_subscriber(key, on_sample)))

    def session_id(self) -> str:
        """This session's Zenoh id, as Zenoh prints it (lowercase hex)."""
        return str(self._s.info.zid())

    def inbox(self, key: str, capacity: int) -> Inbox:
        """Subscribe ``key`` into a ring of the ``capacity`` newest samples, read by polling."""
        sub = self._s.declare_subscriber(key, zenoh.handlers.RingChannel(capacity))
        return Inbox(self._keep(sub))

    # -- queries ----------------------------------------------------------------------------

    def queryable(self, key: str, handler: QueryHandler) -> None:
        """Serve ``key``: ``handler(query key, parameters)`` returns the replies to send.

        Replies carry the replier's concrete key (otherwise consolidation
        merges replies from different processes).
        """

        def on_query(query: Any) -> None:
            for rkey, payload in handler(str(query.key_expr), str(query.parameters)):
                query.reply(rkey, payload, express=True)

        self._keep(self._s.declare_queryable(key, on_query))

    def holding_queryable(self, key: str, handler: HoldingHandler) -> None:
        """Serve ``key`` where an answer may have to wait for an event:
        ``handler(query key, parameters, held)`` returns the replies to send now, or None
        once it has kept ``held`` to :meth:`HeldQuery.answer` later."""

        def on_query(query: Any) -> None:
            replies = handler(str(query.key_expr), str(query.parameters), HeldQuery(query))
            for rkey, payload in replies or ():
                query.reply(rkey, payload, express=True)

        self._keep(self._s.declare_queryable(key, on_query))

    def responder(self, key: str, handler: RequestHandler) -> None:
        """Serve requests on the concrete ``key``: ``handler(query payload)`` (``b""`` when
        the query carries none) returns the one reply, sent on ``key``."""

        def on_query(query: Any) -> None:
            p = query.payload
            query.reply(key, handler(b"" if p is None else p.to_bytes()), express=True)

        self._keep(self._s.declare_queryable(key, on_query))

    def querier(self, key: str, timeout_s: float) -> Querier:
        """Queries sent at once (``express``): they sit on a control loop's critical path."""
        return Querier(self._keep(self._s.declare_querier(key, timeout=timeout_s, express=True)))

    def get(
        self, selector: str, timeout_s: float, payload: bytes | None = None
    ) -> list[tuple[str, bytes]]:
        """Replies to one query (``payload``: the request a :meth:`responder` gets) from
        every queryable that matches, unmerged: each shard of an emulator mesh answers on
        the same key."""
        out = []
        replies = self._s.get(
            selector, timeout=timeout_s, payload=payload, target=zenoh.QueryTarget.ALL,
            consolidation=zenoh.ConsolidationMode.NONE,
        )  # fmt: skip
        for reply in replies:
            ok = reply.ok
            if ok is not None:
                out.append((str(ok.key_expr), _payload(ok)))
        return out

    # -- liveliness -------------------------------------------------------------------------

    def token(self, key: str) -> None:
        """Declare this process alive on ``key`` until the session closes (or it dies)."""
        self._keep(self._s.liveliness().declare_token(key))

    def watch_alive(self, key: str, callback: AliveCallback) -> None:
        """``callback(token key, alive)`` for tokens matching ``key``, current ones first."""

        def on_sample(sample: Any) -> None:
            callback(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

        self._keep(self._s.liveliness().declare_subscriber(key, on_sample, history=True))
