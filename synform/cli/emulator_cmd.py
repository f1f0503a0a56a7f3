"""``synform emulator``: the fleet's Zenoh router, delaying every link as the scenario says;
with ``--shard I/N --peer EP ...`` one of N such routers in a mesh, delaying the links into
its own robots (``synform.assembly.shards``)."""

from __future__ import annotations

import logging
import os
from pathlib import Path

import click

from synform import wire
from synform.assembly.shards import ShardError, parse_shard
from synform.cli.common import EXIT_CONFIG, config_errors, fail, load, set_option
from synform.cli.runtime_common import runtime_errors, secrets_option, setup_logging
from synform.runtime.connect import process_overlay
from synform.runtime.emulator_router import STALL_ENV, EmulatorRouter, parse_stall
from synform.runtime.realtime import die_with_parent, stop_on_signals, tune_process
from synform.runtime.transport import DEFAULT_ENDPOINT, Bus, check_endpoint
from synform.security.acl import ROUTER
from synform.security.credentials import check_router_overlay, shard_overlay

log = logging.getLogger("synform.emulator")


@click.command("emulator")
@click.option(
    "--scenario",
    "scenario",
    default=None,
    help="A .toml path or a bundled name (default: default).",
)
@set_option
@click.option(
    "--listen",
    "endpoints",
    multiple=True,
    help=f"Endpoint the router listens on (repeatable; default {DEFAULT_ENDPOINT}); "
    "every other process connects to one of them.",
)
@click.option(
    "--shard",
    default="1/1",
    show_default=True,
    help="I/N: this router is shard I of N emulator routers in a mesh; it delays the links "
    'into its own robots (docs/network.md, "Several emulator routers").',
)
@click.option(
    "--peer",
    "peers",
    multiple=True,
    help="Endpoint of a shard before this one to connect to (repeatable; each pair of "
    "routers is connected from one side).",
)
@secrets_option
@config_errors
@runtime_errors
def emulator(
    scenario: str | None,
    overrides: tuple[str, ...],
    endpoints: tuple[str, ...],
    shard: str,
    peers: tuple[str, ...],
    secrets_dir: Path | None,
) -> None:
    """Run the emulator router for SCENARIO until SIGINT/SIGTERM."""
    try:
        index, count = parse_shard(shard)
    except ShardError as exc:
        fail(str(exc), EXIT_CONFIG)
    tune_process()
    die_with_parent()
    name = wire.emulator_name(index, count)
    setup_logging(name)
    scn = load(scenario, overrides)
    overlay = process_overlay(secrets_dir, ROUTER)
    if overlay is not None:
        assert secrets_dir is not None
        check_router_overlay(scn, overlay, secrets_dir)
        if count > 1:
            overlay = shard_overlay(overlay, index)
    stall = None
    if STALL_ENV in os.environ:
        try:
            stall = parse_stall(os.environ[STALL_ENV])
        except ValueError as exc:
            fail(str(exc), EXIT_CONFIG)
    stop = stop_on_signals()
    listen = [check_endpoint(e) for e in endpoints or (DEFAULT_ENDPOINT,)]
    with Bus.router(listen, overlay, [check_endpoint(e) for e in peers]) as bus:
        router = EmulatorRouter(bus, scn, shard=(index, count), stall=stall)
        log.info(
            "listening on %s%s: fleet %s, %d of %d links, %s",
            ", ".join(listen),
            f" as shard {index}/{count}, peers {', '.join(peers) or 'none'}" if count > 1 else "",
            scn.fleet,
            len(router.faults.owned),
            len(scn.links),
            "no credentials" if overlay is None else f"credentials and ACL from {secrets_dir}",
        )
        final = router.run(stop)
    log.info(
        "stopped: delivery error %s ms, links %s",
        {
            k: v if not isinstance(v, float) else round(v, 3)
            for k, v in final["lateness_ms"].items()
        },
        {
            name: {k: st[k] for k in ("sent", "delivered", "dropped", "duplicated", "corrupted")}
            | final["relay"][name]
            for name, st in final["links"].items()
        },
    )
