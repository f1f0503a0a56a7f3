"""``synform ros2``: the fleet's live face to a ROS 2 graph over the same Zenoh router, in
rmw_zenoh's wire format (docs/ros2.md)."""

from __future__ import annotations

from pathlib import Path

import click

from synform.cli.common import err_console
from synform.cli.runtime_common import client_options, runtime_errors, setup_logging
from synform.runtime.connect import join_fleet, process_overlay
from synform.runtime.realtime import die_with_parent, stop_on_signals

domain_option = click.option(
    "--domain",
    type=click.IntRange(0, 232),
    default=0,
    show_default=True,
    help="ROS_DOMAIN_ID of the ROS 2 graph (the first chunk of every rmw_zenoh key).",
)


@click.group("ros2")
def ros2() -> None:
    """Meet a ROS 2 graph (rmw_zenoh) on the fleet's router."""


@ros2.command("bridge")
@client_options
@domain_option
@runtime_errors
def bridge(
    endpoint: str, fleet: str, connect_timeout_s: float, secrets_dir: Path | None, domain: int
) -> None:
    """Republish the fleet as ROS 2 topics: /<robot>/odom, cmd_vel, plan,
    formation_error, local_clock, /tf and /clock (true time), until SIGINT/SIGTERM."""
    from synform.ros2.bridge import NODE_NAME, Bridge  # rosbags loads only here

    die_with_parent()
    setup_logging("ros2-bridge")
    stop = stop_on_signals()
    joined = join_fleet(
        endpoint, fleet, connect_timeout_s, stop, process_overlay(secrets_dir, "monitor")
    )
    if joined is None:
        return
    bus, scn, _ = joined
    with bus:
        br = Bridge(bus, scn, domain)
        err_console.print(
            f"synform ros2 bridge: {scn.name} as ROS 2 node /{NODE_NAME} (domain {domain})",
            highlight=False,
        )
        br.run(stop)
    err_console.print(f"synform ros2 bridge: {br.summary()}", highlight=False, soft_wrap=True)


@ros2.command("world")
@client_options
@domain_option
@click.option(
    "--mocap",
    is_flag=True,
    help="Poses from /<robot>/pose (geometry_msgs/PoseStamped) instead of /<robot>/odom.",
)
@runtime_errors
def world(
    endpoint: str,
    fleet: str,
    connect_timeout_s: float,
    secrets_dir: Path | None,
    domain: int,
    mocap: bool,
) -> None:
    """Take the world's role for ROS 2 robots: poses from their odometry (or motion
    capture), agents' commands to their /<robot>/cmd_vel, for the scenario's duration."""
    from synform.ros2.ros_world import NODE_NAME, RosWorld  # rosbags loads only here

    die_with_parent()
    setup_logging("ros2-world")
    stop = stop_on_signals()
    overlay = process_overlay(secrets_dir, "world")
    joined = join_fleet(endpoint, fleet, connect_timeout_s, stop, overlay)
    if joined is None:
        return
    bus, scn, _ = joined
    with bus:
        rw = RosWorld(bus, scn, domain, mocap)
        err_console.print(
            f"synform ros2 world: {scn.name} as ROS 2 node /{NODE_NAME} (domain {domain})",
            highlight=False,
        )
        rw.run(stop)
    drops = dict(rw.drops.counts)
    err_console.print(
        f"synform ros2 world: {rw.forwarded} commands forwarded, drops {drops}", highlight=False
    )
