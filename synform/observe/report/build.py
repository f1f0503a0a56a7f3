"""Run folder -> figures + index.html (the shell of ``synform report``)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from synform.observe.report.figures import FIGURES, FigureSpec, render
from synform.observe.report.page import write_index
from synform.observe.report.run_data import RunData, load_run


def write_report(
    run: RunData, out_dir: Path, progress: Callable[[str], None] | None = None
) -> Path:
    """Write every figure and ``index.html`` into ``out_dir``; returns the page's path.

    ``progress`` is called with each figure's name once it is written.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    done: list[tuple[FigureSpec, Path]] = []
    for spec in FIGURES:
        done.append((spec, render(spec, run, out_dir)))
        if progress is not None:
            progress(spec.name)
    return write_index(run, done, out_dir)


def build_report(run_dir: Path, out_dir: Path | None = None) -> Path:
    """:func:`write_report` for a run folder (default output: RUN_DIR/report).

    Raises :class:`~synform.report.run_data.RunFolderError` for a bad run folder.
    """
    return write_report(load_run(run_dir), out_dir if out_dir is not None else run_dir / "report")
