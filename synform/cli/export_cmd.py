"""``synform export``: a run folder as a ROS 2 bag (rosbag2 with MCAP storage) or one MCAP
file, for Foxglove, PlotJuggler and ``ros2 bag`` (docs/ros2.md)."""

from __future__ import annotations

import time
from pathlib import Path

import click

from synform.cli.common import console, fail


@click.command("export")
@click.argument("run_dir", type=click.Path(path_type=Path))
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["rosbag2", "mcap"]),
    default="rosbag2",
    help="rosbag2: a bag folder (metadata.yaml + .mcap); mcap: one .mcap file.",
)
@click.option(
    "--out",
    "out",
    type=click.Path(path_type=Path),
    required=True,
    help="The bag folder (rosbag2) or the .mcap file (mcap) to write.",
)
@click.option("--force", is_flag=True, help="Replace --out if it exists.")
def export(run_dir: Path, fmt: str, out: Path, force: bool) -> None:
    """Write RUN_DIR (written by `synform sim --out` or `up`) as ROS 2 messages."""
    # rosbags loads only for this command (the ros2 extra)
    from synform.observe.report.run_data import RunFolderError
    from synform.ros2.bag_export import ExportError, export_mcap, export_rosbag2

    write = export_rosbag2 if fmt == "rosbag2" else export_mcap
    start = time.perf_counter()
    try:
        summary = write(run_dir, out, force=force)
    except (RunFolderError, ExportError) as exc:
        fail(str(exc))
    took_s = time.perf_counter() - start
    topics = sum(1 for n in summary.counts.values() if n)
    console.print(
        f"export: {summary.path} ({fmt}, {summary.total} messages on {topics} topics, "
        f"{took_s:.1f} s)",
        soft_wrap=True,  # one line each, however long the paths: scripts read them
    )
    if not summary.plans:
        console.print(
            f"export: no /<robot>/plan topics: {run_dir} has no plans/ "
            "(only `synform sim --out` writes them)",
            soft_wrap=True,
        )
