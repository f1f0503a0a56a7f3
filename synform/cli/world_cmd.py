"""``synform world``: true time, physics and ground truth for the fleet at ENDPOINT."""

from __future__ import annotations

from pathlib import Path

import click

from synform.cli.common import (
    config_errors,
    console,
    fail,
    file_option,
    metrics_json_option,
    run_dir_option,
)
from synform.cli.runtime_common import EXIT_RUNTIME, client_options, runtime_errors, setup_logging
from synform.observe.run_folder import CHECKPOINT, write_json, write_run
from synform.observe.summary import goal_failures, summary_table
from synform.runtime.connect import join_fleet, process_overlay
from synform.runtime.realtime import die_with_parent, stop_on_signals, tune_process
from synform.runtime.supervisor import EXIT_INVALID
from synform.runtime.world_process import WorldProcess
from synform.scenario.loading import scenario_from_dict
from synform.sim_world.checkpoint import CheckpointError
from synform.sim_world.validity import verdict_line


@click.command("world")
@client_options
@metrics_json_option
@run_dir_option
@click.option(
    "--duration",
    "duration_s",
    type=click.FloatRange(min=0, min_open=True),
    default=None,
    help="Seconds of true time to run (default: the served scenario's duration_s).",
)
@click.option(
    "--await",
    "awaited",
    multiple=True,
    type=click.Choice(["monitor"]),
    help="Also wait for this process's liveliness token before T = 0 (repeatable).",
)
@file_option(
    "--checkpoint",
    "checkpoint_path",
    f"Checkpoint the run here (and a journal beside it, .log) and resume it from here if "
    f"it exists (default: RUN_DIR/{CHECKPOINT} with --out, else none).",
)
@click.option(
    "--require-settle",
    is_flag=True,
    help="Exit 1 (after writing the metrics) unless every follower settled and no robot "
    "was lost during the run: a deployment's exit code then says whether it met its goal.",
)
@click.option(
    "--require-valid",
    is_flag=True,
    help="Exit 3 (after writing the metrics) if the run was invalid: the machine did not "
    "keep its timing (docs/validity.md); checked before --require-settle.",
)
@config_errors
@runtime_errors
def world(
    endpoint: str,
    fleet: str,
    connect_timeout_s: float,
    secrets_dir: Path | None,
    json_path: Path | None,
    out_dir: Path | None,
    awaited: tuple[str, ...],
    require_settle: bool,
    require_valid: bool,
    duration_s: float | None,
    checkpoint_path: Path | None,
) -> None:
    """Own true time for the scenario the emulator serves: start when every robot is alive,
    stop after its duration_s, print the summary and write the metrics. With a checkpoint
    file that exists, continue the run it holds instead (docs/reliability.md)."""
    tune_process()
    die_with_parent()
    setup_logging("world")
    overlay = process_overlay(secrets_dir, "world")
    stop = stop_on_signals()
    joined = join_fleet(endpoint, fleet, connect_timeout_s, stop, overlay)
    if joined is None:
        return  # stopped before the fleet was reached
    bus, scn, emulator_pid = joined
    if duration_s is not None:  # validated again: fault windows must fit the new length
        scn = scenario_from_dict({**scn.model_dump(mode="json"), "duration_s": duration_s})
    if checkpoint_path is None and out_dir is not None:
        checkpoint_path = out_dir / CHECKPOINT
    with bus:
        try:
            proc = WorldProcess(bus, scn, emulator_pid, awaited, checkpoint_path)
        except CheckpointError as exc:
            fail(f"--checkpoint: {exc} (delete it to start a new run)")
        rec = proc.run(stop)
        if rec is None:  # stopped before the end: a clean stop, but no metrics of a part
            return
        metrics = proc.metrics(rec)
    console.print(summary_table(metrics))
    validity = metrics["validity"]
    console.print(verdict_line(validity, len(metrics["robots"])), highlight=False)
    if json_path is not None:
        write_json(json_path, metrics)
    if out_dir is not None:
        write_run(out_dir, scn, metrics, rec.ticks, rec.samples, rec.events)
    if proc.files is not None:  # the run is complete: nothing left to resume
        proc.files.remove()
    if require_valid and not validity["valid"]:
        fail("--require-valid: the run was invalid (docs/validity.md)", EXIT_INVALID)
    failures = goal_failures(metrics, rec.events) if require_settle else []
    if failures:
        fail(f"--require-settle: the run missed its goal: {'; '.join(failures)}", EXIT_RUNTIME)
