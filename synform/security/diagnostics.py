"""Why a connection failed: Zenoh reports a refused login only as "Unable to connect", so
:func:`diagnose_connect` tells a refused login from an unreachable router.
"""

from __future__ import annotations

import socket
from typing import Literal, NamedTuple


class ConnectDiagnosis(NamedTuple):
    """Why a client session could not be opened: ``kind`` is one of ``unreachable`` (no
    router listens), ``no_answer`` (packets dropped), ``refused`` (a router answered but
    refused the session: credentials), ``unknown`` (cannot tell for this protocol)."""

    kind: Literal["unreachable", "no_answer", "refused", "unknown"]
    message: str


def diagnose_connect(endpoint: str, user: str | None, timeout_s: float = 1.0) -> ConnectDiagnosis:
    """Tell apart, after Zenoh's bare "Unable to connect": no router at ``endpoint``, or a
    router that refused this login. Opens (and closes) one TCP connection."""
    proto, _, address = endpoint.partition("/")
    host, _, port = address.rpartition(":")
    host = host.strip("[]")
    if proto not in ("tcp", "tls") or not host or not port.isdigit():
        return ConnectDiagnosis("unknown", f"cannot reach a Zenoh router at {endpoint}")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            pass
    except socket.gaierror as exc:
        return ConnectDiagnosis(
            "unreachable", f"{endpoint}: cannot resolve {host!r} ({exc.strerror})"
        )
    except TimeoutError:
        return ConnectDiagnosis(
            "no_answer",
            f"{endpoint} did not answer within {timeout_s:g} s "
            f"(host down, or a firewall drops {port}/tcp)",
        )
    except OSError as exc:
        return ConnectDiagnosis(
            "unreachable", f"no Zenoh router is listening at {endpoint} ({exc.strerror or exc})"
        )
    tls = ", or a TLS certificate it does not accept" if proto == "tls" else ""
    if user is None:
        return ConnectDiagnosis(
            "refused",
            f"the router at {endpoint} refused the session: it requires credentials{tls} "
            f"(give this process its file from `synform deploy secrets`)",
        )
    return ConnectDiagnosis(
        "refused",
        f"the router at {endpoint} refused the session of user {user!r}: wrong password, a "
        f"user its dictionary does not know, or a router running without credentials{tls} "
        f"(every process must use files from the same `synform deploy secrets` run)",
    )
