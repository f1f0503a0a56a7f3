"""``synform agent``: one robot as its own process, on its own skewed clock."""

from __future__ import annotations

from pathlib import Path

import click

from synform import assembly
from synform.agents.clock import SkewedClock
from synform.cli.common import config_errors, fail
from synform.cli.runtime_common import client_options, runtime_errors, setup_logging
from synform.runtime.agent_process import AgentProcess, close_session
from synform.runtime.connect import join_fleet, process_overlay
from synform.runtime.realtime import die_with_parent, exit_now, stop_on_signals, tune_process
from synform.security.acl import agent_process


@click.command("agent")
@click.option(
    "--robot", "rid", required=True, help="The robot id (a key of the scenario's robots)."
)
@client_options
@click.option(
    "--clock-offset",
    "offset_s",
    type=click.FloatRange(-1e6, 1e6),
    default=None,
    help="Wall-clock offset [s] (default: the scenario's).",
)
@click.option(
    "--clock-drift-ppm",
    "drift_ppm",
    type=click.FloatRange(-1e5, 1e5),
    default=None,
    help="Oscillator drift [ppm] (default: the scenario's).",
)
@config_errors
@runtime_errors
def agent(
    rid: str,
    endpoint: str,
    fleet: str,
    connect_timeout_s: float,
    secrets_dir: Path | None,
    offset_s: float | None,
    drift_ppm: float | None,
) -> None:
    """Run robot ROBOT of the scenario the emulator at ENDPOINT serves, until stopped."""
    tune_process()
    die_with_parent()
    setup_logging(f"agent.{rid}")
    overlay = process_overlay(secrets_dir, agent_process(rid))
    stop = stop_on_signals()
    joined = join_fleet(endpoint, fleet, connect_timeout_s, stop, overlay)
    if joined is None:
        return  # stopped before the fleet was reached
    bus, scn, _ = joined
    with bus:
        if rid not in scn.robots:
            fail(f"--robot {rid!r}: not in scenario {scn.name!r} (robots: {', '.join(scn.robots)})")
        assembly.check_plugins(scn)  # its plugins resolved and built here too (exit 2)
        base = assembly.robot_clock(scn, rid)
        clock = SkewedClock(
            base.offset_s if offset_s is None else offset_s,
            base.drift_ppm if drift_ppm is None else drift_ppm,
            base.events,
        )
        AgentProcess(bus, scn, rid, clock).run(stop)
        close_session(bus, rid)
    exit_now(0)
