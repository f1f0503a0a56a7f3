"""``synform sim``: the scenario in virtual time, in one process."""

from __future__ import annotations

from pathlib import Path

import click
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

from synform.cli.common import (
    config_errors,
    console,
    err_console,
    fail,
    file_option,
    load,
    metrics_json_option,
    run_dir_option,
    set_option,
)
from synform.observe.run_folder import write_json, write_run
from synform.observe.summary import chaos_table, links_table, summary_table
from synform.scenario.chaos_plan import ChaosError, load_plan
from synform.sim.simulator import simulate


@click.command("sim")
@click.argument("scenario", required=False)
@click.option(
    "--seed", type=int, default=None, help="Seed for every random draw (default: the scenario's)."
)
@click.option(
    "--duration",
    "duration_s",
    type=click.FloatRange(min=0, min_open=True),
    default=None,
    help="Virtual seconds to run (default: the scenario's duration_s).",
)
@set_option
@metrics_json_option
@run_dir_option
@file_option(
    "--record",
    "record_path",
    "Write a Rerun recording (.rrd) of the run here (docs/monitoring.md).",
)
@file_option(
    "--chaos",
    "chaos_path",
    "A chaos plan (TOML, the format of up --chaos, plus pose faults): kills and restarts, "
    "pose outages, clock faults, garbage floods, injected in virtual time "
    "(docs/reliability.md).",
)
@click.option("--quiet", is_flag=True, help="No progress bar.")
@config_errors
def sim(
    scenario: str | None,
    seed: int | None,
    duration_s: float | None,
    overrides: tuple[str, ...],
    json_path: Path | None,
    out_dir: Path | None,
    record_path: Path | None,
    chaos_path: Path | None,
    quiet: bool,
) -> None:
    """Run SCENARIO (a .toml path or a bundled name; default: default) in virtual time."""
    scn = load(scenario, overrides)
    total = duration_s or scn.duration_s
    plan = None
    if chaos_path is not None:
        try:  # faults must lie within the run as it will be
            plan = load_plan(chaos_path, scn.model_copy(update={"duration_s": total}), shell="sim")
        except ChaosError as exc:
            fail(f"--chaos: {exc}")
    with _progress("sim", quiet) as bar:
        task = bar.add_task(scn.name, total=total)
        result = simulate(
            scn,
            seed=seed,
            duration_s=duration_s,
            progress=lambda t: bar.update(task, completed=t),
            plan=plan,
            keep_plans=out_dir is not None,  # only a run folder stores them
        )
    metrics = result.metrics
    for rid, tb in result.plugin_tracebacks.items():  # each robot's first, once: it stopped
        err_console.print(f"{rid}: a plugin raised; safe stop (plugin_errors)\n{tb}", markup=False)
    for rid, tb in result.world_model_tracebacks.items():
        err_console.print(
            f"{rid}: its world model raised; stopped (world_model_errors)\n{tb}", markup=False
        )
    console.print(summary_table(metrics))
    links = links_table(metrics["links"])
    if links is not None:
        console.print(links)
    if "chaos" in metrics:
        console.print(chaos_table(metrics["chaos"]))
    if json_path is not None:
        write_json(json_path, metrics)
    if out_dir is not None:
        write_run(out_dir, scn, metrics, result.ticks, result.samples, result.events, result.plans)
        if result.plugin_tracebacks:
            (out_dir / "plugin_errors.log").write_text("".join(result.plugin_tracebacks.values()))
        if result.world_model_tracebacks:
            (out_dir / "world_model_errors.log").write_text(
                "".join(
                    f"{r}'s world model: {tb}" for r, tb in result.world_model_tracebacks.items()
                )
            )
        console.print(f"run folder: {out_dir}")
    if record_path is not None:
        from synform.observe.recording import (
            record_run,  # rerun loads only when a recording is asked
        )

        with _progress("record", quiet) as bar:
            task = bar.add_task(record_path.name, total=result.duration_s)
            dropped = record_run(
                record_path,
                scn,
                result.ticks,
                result.samples,
                result.events,
                progress=lambda t: bar.update(task, completed=t),
            )
        note = f" ({dropped} records dropped: non-finite values)" if dropped else ""
        console.print(f"recording: {record_path}{note}")


def _progress(verb: str, quiet: bool) -> Progress:
    """A transient bar over virtual seconds."""
    return Progress(
        TextColumn(f"[bold]{verb}[/] {{task.description}}"),
        BarColumn(),
        TextColumn("{task.completed:.0f}/{task.total:.0f} s"),
        TimeRemainingColumn(),
        console=console,
        disable=quiet,
        transient=True,
    )
