"""``synform report``: figures like the paper's and an index.html from a run folder."""

from __future__ import annotations

from pathlib import Path

import click
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

from synform.cli.common import console, fail, folder_option


@click.command("report")
@click.argument("run_dir", type=click.Path(path_type=Path))
@folder_option(
    "--out",
    "out_dir",
    "Where the PNGs and index.html go (default: RUN_DIR/report).",
)
@click.option("--quiet", is_flag=True, help="No progress bar.")
def report(run_dir: Path, out_dir: Path | None, quiet: bool) -> None:
    """Draw RUN_DIR (written by `synform sim --out`) as PNG figures plus an index.html."""
    # matplotlib loads only for this command
    from synform.observe.report.build import write_report
    from synform.observe.report.figures import FIGURES
    from synform.observe.report.run_data import RunFolderError, load_run

    try:
        run = load_run(run_dir)
    except RunFolderError as exc:
        fail(str(exc))
    with Progress(
        TextColumn("[bold]report[/] {task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        console=console,
        disable=quiet,
        transient=True,
    ) as bar:
        task = bar.add_task(str(run_dir), total=len(FIGURES))
        page = write_report(
            run,
            out_dir if out_dir is not None else run_dir / "report",
            progress=lambda name: bar.update(task, advance=1, description=name),
        )
    console.print(f"report: {page}")
