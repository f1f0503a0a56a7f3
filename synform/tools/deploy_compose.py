"""A Docker Compose file for a scenario, generated so that it never drifts from it.

One service per process (``emulator``, ``world``, ``monitor``, ``agent-<robot>``), from the
images of ``deploy/Dockerfile``: the monitor's (with Rerun) and one for everything else.
The emulator is the Zenoh router and listens on ``tcp/0.0.0.0:7447`` inside its
container; every other service connects to it by its service name, ``tcp/emulator:7447``
(explicit endpoints, no multicast scouting: the distributed shell turns scouting off
everywhere). The emulator reads the scenario (a file
mounted from the host, or a name bundled in the image) and serves it; the other processes
fetch it from the emulator, so each robot's clock skew is the scenario's. The compose file
records the scenario's SHA-256, so a stale file is recognisable.

Only the Compose specification's features are used, so docker compose, docker-compose 1.29
and podman-compose read it alike. The file names no project (docker-compose 1.29 rejects a
top-level ``name:`` and podman-compose 1.0.3 ignores it): the header says to pass ``-p``.
Relative paths (the build context, a mounted scenario, a secrets folder) are relative to
the file's own folder, as Compose resolves them. The world runs with ``--require-settle``,
so ``--exit-code-from world`` fails a run whose formation never settled.

With a secrets folder (``synform deploy secrets``), each service mounts only its own
credentials file read-only (the emulator also its user dictionary) under
``SECRETS_MOUNT`` and passes ``--secrets``: a container never sees another process's
password.

The YAML is written here rather than by a YAML library: the document is small (maps and
flow lists of strings), every string is double-quoted with JSON escapes (valid YAML, so
``no``/``1e3``-style values can never be reinterpreted), and comments can name each
robot's clock skew. ``tests/test_tools_deploy_compose.py`` parses the output with PyYAML.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from synform import __version__
from synform.scenario.schema import Scenario
from synform.security.acl import ROUTER, agent_process
from synform.security.credentials import DICTIONARY_FILE, process_file

IMAGE = f"synform:{__version__}"
MONITOR_IMAGE = f"synform-monitor:{__version__}"
MONITOR_TARGET = "monitor"  # the Dockerfile's stage with Rerun
PORT = 7447
ROUTER_SERVICE = "emulator"
ROUTER_ENDPOINT = f"tcp/{ROUTER_SERVICE}:{PORT}"
LISTEN_ENDPOINT = f"tcp/0.0.0.0:{PORT}"
SCENARIO_DIR = "/etc/synform"  # a mounted scenario keeps its file name: its name is the stem
RUNS_MOUNT = "/runs"  # owned by the image's user; `docker compose cp world:/runs .` copies out
RUNS_VOLUME = "runs"
NETWORK = "fleet"
SECRETS_MOUNT = "/run/synform/secrets"
ENVIRONMENT = {"PYTHONUNBUFFERED": "1"}  # log lines reach `docker compose logs` at once
REPO = Path(__file__).resolve().parents[2]
DOCKERFILE = "deploy/Dockerfile"


@dataclass(frozen=True)
class ScenarioSource:
    """Where the emulator's scenario comes from: ``bundled`` (a name inside the image) or
    ``mount`` (a host path, relative to the compose file's folder)."""

    label: str  # what the user named: a bundled name or a path
    sha256: str
    bundled: str | None = None
    mount: str | None = None
    overrides: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        assert (self.bundled is None) != (self.mount is None)


def scenario_source(
    name_or_path: str,
    resolved: Path,
    bundled: bool,
    compose_dir: Path,
    overrides: tuple[str, ...] = (),
) -> ScenarioSource:
    digest = hashlib.sha256(resolved.read_bytes()).hexdigest()
    if bundled:
        return ScenarioSource(name_or_path, digest, bundled=name_or_path, overrides=overrides)
    mount = os.path.relpath(resolved.resolve(), compose_dir.resolve())
    return ScenarioSource(name_or_path, digest, mount=mount, overrides=overrides)


def project_name(scn: Scenario) -> str:
    """Compose project names are lowercase letters, digits, ``-`` and ``_``."""
    return "synform-" + (re.sub(r"[^a-z0-9_-]+", "-", scn.name.lower()).strip("-") or "scenario")


def agent_service(robot: str) -> str:
    return f"agent-{robot}"


def _service(command: list[str], image: str, build: dict[str, Any], **extra: Any) -> dict[str, Any]:
    return {
        "image": image,
        **build,
        "command": command,
        **extra,
        "environment": dict(ENVIRONMENT),
        "init": True,  # a real PID 1 forwards SIGTERM and reaps children
        "networks": [NETWORK],
    }


def bind_source(host_path: str) -> str:
    """A host path as a bind mount's source: Compose reads a relative one that does not
    start with ``.`` as the name of a volume."""
    return host_path if host_path.startswith(("/", ".")) else f"./{host_path}"


def secret_volumes(process: str, secrets_dir: str) -> list[str]:
    """Read-only mounts of ``process``'s own files from the host folder ``secrets_dir``."""
    names = [process_file(Path(), process).as_posix()]
    if process == ROUTER:
        names.append(DICTIONARY_FILE)
    return [f"{bind_source(f'{secrets_dir}/{n}')}:{SECRETS_MOUNT}/{n}:ro" for n in names]


def compose(
    scn: Scenario,
    source: ScenarioSource,
    build_context: str | None,
    secrets_dir: str | None = None,
) -> dict[str, Any]:
    """The compose document (pure). ``build_context``: the source tree, relative to the
    compose file's folder, or ``None`` when the image is built elsewhere; ``secrets_dir``:
    a folder from ``synform deploy secrets``, relative to it, or ``None`` (no logins)."""
    build: dict[str, Any] = {}
    monitor_build: dict[str, Any] = {}
    if build_context is not None:
        build = {"build": {"context": build_context, "dockerfile": DOCKERFILE}}
        monitor_build = {"build": {**build["build"], "target": MONITOR_TARGET}}
    connect = ["--connect", ROUTER_ENDPOINT, "--fleet", scn.fleet]
    client = {"depends_on": [ROUTER_SERVICE]}
    sets = [arg for item in source.overrides for arg in ("--set", item)]
    login = ["--secrets", SECRETS_MOUNT] if secrets_dir is not None else []

    def own(process: str) -> list[str]:
        return secret_volumes(process, secrets_dir) if secrets_dir is not None else []

    def mounts(volumes: list[str]) -> dict[str, Any]:
        return {"volumes": volumes} if volumes else {}

    runs = f"{RUNS_VOLUME}:{RUNS_MOUNT}"
    scenario_arg, scenario_mount = source.bundled, []
    if source.mount is not None:
        scenario_arg = f"{SCENARIO_DIR}/{Path(source.mount).name}"
        scenario_mount = [f"{bind_source(source.mount)}:{scenario_arg}:ro"]
    emulator = _service(
        ["emulator", "--scenario", scenario_arg, *sets, "--listen", LISTEN_ENDPOINT, *login],
        IMAGE,
        build,
        **mounts([*scenario_mount, *own(ROUTER)]),
        ports=[f"127.0.0.1:{PORT}:{PORT}"],
    )
    services: dict[str, Any] = {
        ROUTER_SERVICE: emulator,
        "world": _service(
            ["world", *connect, *login, "--require-settle", "--out", f"{RUNS_MOUNT}/{scn.name}"],
            IMAGE,
            build,
            **client,
            volumes=[runs, *own("world")],
        ),
        "monitor": _service(
            ["monitor", *connect, *login, "--save", f"{RUNS_MOUNT}/{scn.name}.rrd"],
            MONITOR_IMAGE,
            monitor_build,
            **client,
            volumes=[runs, *own("monitor")],
        ),
    }
    for rid in scn.robots:
        services[agent_service(rid)] = _service(
            ["agent", "--robot", rid, *connect, *login],
            IMAGE,
            build,
            **client,
            **mounts(own(agent_process(rid))),
        )
    meta_secrets = {"secrets": secrets_dir} if secrets_dir is not None else {}
    return {
        "x-synform": {
            "project": project_name(scn),
            "scenario": source.label,
            "scenario_sha256": source.sha256,
            "overrides": list(source.overrides),
            "fleet": scn.fleet,
            "robots": list(scn.robots),
            **meta_secrets,
        },
        "services": services,
        "networks": {NETWORK: {}},
        "volumes": {RUNS_VOLUME: {}},
    }


class RelativePathsError(ValueError):
    """A compose file with relative paths but no folder of its own to anchor them."""

    def __init__(self, paths: list[str]) -> None:
        super().__init__(
            f"the compose file's paths ({', '.join(paths)}) are relative to its own folder, "
            "and standard output has none: write it with --out FILE"
        )


def relative_paths(doc: Mapping[str, Any]) -> list[str]:
    """The host paths in ``doc`` that are relative (to the compose file's folder): the
    build contexts and bind-mount sources."""
    out: list[str] = []
    for svc in doc["services"].values():
        context = svc.get("build", {}).get("context")
        if context is not None and not context.startswith("/"):
            out.append(context)
        for volume in svc.get("volumes", []):
            source = volume.split(":")[0]
            if source.startswith(".") and source not in out:
                out.append(source)
    return sorted(set(out))


def comments(scn: Scenario) -> dict[tuple[str, ...], str]:
    """Comment lines above some keys of the document, by key path."""
    out = {
        ("services", ROUTER_SERVICE): (
            f"the Zenoh router, delaying every link; the one port ({PORT}/tcp, host loopback)"
        ),
        ("services", "world"): "true time, physics, ground truth; writes the run folder",
        ("services", "monitor"): "reads only: poses, telemetry, statistics",
    }
    for rid, robot in scn.robots.items():
        c = robot.clock
        steps = f", {len(c.events)} clock events" if c.events else ""
        out[("services", agent_service(rid))] = (
            f"robot {rid}: clock offset {c.offset_s:g} s, drift {c.drift_ppm:g} ppm{steps} "
            f"(the scenario's, fetched from the emulator)"
        )
    return out


_PLAIN_KEY = re.compile(r"^[A-Za-z_][A-Za-z0-9_.-]*$")


def _scalar(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    assert isinstance(v, str), type(v)
    return json.dumps(v, ensure_ascii=False)


def _key(k: str) -> str:
    return k if _PLAIN_KEY.match(k) else json.dumps(k, ensure_ascii=False)


def _emit(
    node: Mapping[str, Any],
    path: tuple[str, ...],
    notes: Mapping[tuple[str, ...], str],
    out: list[str],
) -> None:
    pad = "  " * len(path)
    for k, v in node.items():
        here = (*path, k)
        if here in notes:
            out.append(f"{pad}# {notes[here]}")
        if isinstance(v, Mapping):
            if v:
                out.append(f"{pad}{_key(k)}:")
                _emit(v, here, notes, out)
            else:
                out.append(f"{pad}{_key(k)}: {{}}")
        elif isinstance(v, list):
            out.append(f"{pad}{_key(k)}: [{', '.join(_scalar(x) for x in v)}]")
        else:
            out.append(f"{pad}{_key(k)}: {_scalar(v)}")


def render(doc: Mapping[str, Any], header: list[str], notes: Mapping[tuple[str, ...], str]) -> str:
    out = [f"# {line}" if line else "#" for line in header]
    _emit(doc, (), notes, out)
    return "\n".join(out) + "\n"


def compose_yaml(
    scn: Scenario,
    source: ScenarioSource,
    compose_dir: Path,
    command_line: str,
    secrets_dir: str | None = None,
    folderless: bool = False,
) -> str:
    """The compose file's text for ``scn``, to be written into ``compose_dir``
    (``secrets_dir`` relative to it, as for :func:`compose`). ``folderless``: the text goes
    where no folder anchors relative paths (standard output), so any raises
    :class:`RelativePathsError`."""
    context = None
    if (REPO / DOCKERFILE).is_file():
        context = os.path.relpath(REPO, compose_dir.resolve())
    project = project_name(scn)
    header = [
        f"Generated by `{command_line}`: do not edit, regenerate.",
        f"Scenario {scn.name!r}: {len(scn.robots)} robots, fleet {scn.fleet!r}.",
        "Run it under a project name given with -p (the file names none); relative paths",
        "are relative to this file's folder:",
        f"  docker compose -p {project} -f <this file> up --build --abort-on-container-exit "
        "--exit-code-from world",
        f"  podman-compose -p {project} -f <this file> up --build --abort-on-container-exit "
        "--exit-code-from world",
        f"then `... -p {project} -f <this file> down -v` (podman-compose 1.0.3 leaves the",
        f"network: `podman network rm {project}_{NETWORK}`).",
        "Multi-machine deployments and credentials: docs/deployment.md.",
    ]
    if secrets_dir is not None:
        header[-1:-1] = [
            f"Credentials: each service mounts only its own file from {secrets_dir}/ (made by",
            "`synform deploy secrets`, readable by the image's user, uid 10001).",
        ]
    doc = compose(scn, source, context, secrets_dir)
    relative = relative_paths(doc)
    if folderless and relative:
        raise RelativePathsError(relative)
    return render(doc, header, comments(scn))
