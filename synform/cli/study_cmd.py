"""``synform study``: Monte Carlo studies in the sim shell (``study sync``: docs/sync.md)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import click
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from synform.cli.common import config_errors, console, fail, file_option, set_option
from synform.observe.run_folder import write_json
from synform.sim.sync_study import MODES, VARIANTS, base_scenario, run_study


def output_options(fn: Callable[..., Any]) -> Callable[..., Any]:
    """``--json``, ``--png`` and ``--quiet``, as every sweep of ``study`` takes them."""
    fn = click.option("--quiet", is_flag=True, help="No progress bar.")(fn)
    fn = file_option("--png", "png_path", "Draw the figure here (a .png).")(fn)
    return file_option("--json", "json_path", "Write the results here.")(fn)


def check_png(png_path: Path | None) -> None:
    """Refuse a ``--png`` that is not a .png path before anything runs."""
    if png_path is not None and png_path.suffix.lower() != ".png":
        fail(f"--png {png_path}: expected a .png path")


def write_outputs(
    res: Mapping,
    json_path: Path | None,
    png_path: Path | None,
    draw: Callable[[Path, Mapping], None],
) -> None:
    """The results as JSON and ``draw``'s figure, where asked for, each path printed."""
    if json_path is not None:
        write_json(json_path, res)
        console.print(f"json: {json_path}")
    if png_path is not None:
        draw(png_path, res)
        console.print(f"png: {png_path}")


def progress_bar(label: str, quiet: bool) -> Progress:
    """A transient bar with done/total and the time remaining (``quiet``: none); ``label``
    starts bold and closes the bold itself."""
    return Progress(
        TextColumn(f"[bold]{label}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        console=console,
        disable=quiet,
        transient=True,
    )


@click.group("study")
def study() -> None:
    """Monte Carlo studies over seeds, in virtual time."""


def _f(v: object, fmt: str = "{:.2f}") -> str:
    return "-" if v is None else fmt.format(v)


def _theory(res: Mapping, variant: str, mode: str) -> str:
    if mode != "syn_point" or "theory_syn_point_mean_s" not in res:
        return ""
    if variant == "steps":
        return (
            f"δK²={res['theory_syn_point_mean_s']:.1f} p50 {res['theory_syn_point_median_s']:.1f}"
            f" p90 {res['theory_syn_point_p90_s']:.1f} never "
            f"{res['theory_syn_point_never_fraction']:.0%}"
        )
    if variant in ("continuous", "drift"):
        return (
            f"6δ(K−1)²={res['theory_syn_point_continuous_mean_s']:.0f} never "
            f"{res['theory_syn_point_continuous_never_fraction']:.0%}"
        )
    return ""


def study_table(res: Mapping) -> Table:
    t = Table(
        title=f"sync study: {res['trials']} trials from seed {res['seed']}, "
        f"{res['duration_s']:g} s, δ = {res['period_s']:g} s, "
        f"D..D̄ = {res['dmin_steps']}..{res['dmax_steps']} (K = {res['K']})"
    )
    for col in (
        "variant",
        "mode",
        "sync p50 s",
        "sync p90 s",
        "never",
        "lock p50 s",
        f"phase ms p50/p90 (≥{res['phase_from_s']:g} s)",
        "outage s p90/max",
        "unrecov.",
        "wrong lock s",
        "bound viol.",
        "theory: syn points (s)",
    ):
        t.add_column(col, justify="left" if col in ("variant", "mode") else "right")
    for vname, v in res["variants"].items():
        for mode, m in v["modes"].items():
            t.add_row(
                vname,
                mode,
                _f(m["median_sync_s"]),
                _f(m["p90_sync_s"]),
                _f(m["never_fraction"], "{:.0%}"),
                _f(m.get("median_lock_s")),
                f"{_f(m['phase_error_ms_p50'], '{:.1f}')}/{_f(m['phase_error_ms_p90'], '{:.1f}')}",
                f"{_f(m['max_outage_s_p90'], '{:.1f}')}/{_f(m['max_outage_s_max'], '{:.1f}')}",
                _f(m["unrecovered_fraction"], "{:.0%}"),
                _f(m.get("wrong_lock_s_max"), "{:.1f}"),
                _f(m.get("envelope_bound_violations"), "{:d}"),
                _theory(res, vname, mode),
            )
        t.add_section()
    t.caption = (
        "sync: start of a sustained alignment, |phase error| < δ (ground truth) for 5 s; "
        "never: trials not so aligned in the run; lock: envelope claims its bounds are "
        "narrower than δ; outage: longest misaligned stretch after sync; wrong lock: "
        "longest claimed lock with |phase| ≥ δ or the truth outside the claimed bounds; "
        "bound viol.: instants with the truth outside the claimed bounds, locked or not "
        "(0 expected)"
    )
    return t


def write_png(path: Path, res: Mapping) -> None:
    """Histograms of the time to first alignment, one panel per variant."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(res["variants"])
    fig, axes = plt.subplots(len(names), 1, figsize=(8, 2.4 * len(names)), squeeze=False)
    bins = [i * res["duration_s"] / 60 for i in range(61)]
    for ax, vname in zip(axes[:, 0], names, strict=True):
        for mode, m in res["variants"][vname]["modes"].items():
            times = [s for s in m["sync_times_s"] if s is not None]
            never = m["never_fraction"]
            ax.hist(times, bins=bins, alpha=0.6, label=f"{mode} (never {never:.0%})")
        if "theory_syn_point_mean_s" in res and vname == "steps":
            ax.axvline(res["theory_syn_point_mean_s"], color="k", ls="--", lw=1, label="δK²")
        ax.set_title(f"{vname}: {res['variants'][vname]['description']}", fontsize=9)
        ax.set_ylabel("trials")
        ax.legend(fontsize=8)
    axes[-1, 0].set_xlabel("time to first alignment |phase| < δ (s)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


@study.command("sync")
@click.option("--trials", type=click.IntRange(1, 100_000), default=100, show_default=True)
@click.option("--seed", type=click.IntRange(0, 2**32 - 1), default=0, show_default=True)
@click.option(
    "--variant",
    "variants",
    multiple=True,
    type=click.Choice(list(VARIANTS)),
    help="Run only these variants (repeatable; default: all).",
)
@click.option(
    "--mode",
    "modes",
    multiple=True,
    type=click.Choice(list(MODES)),
    help="Run only these delay modes (repeatable; default: all).",
)
@set_option
@output_options
@config_errors
def sync(
    trials: int,
    seed: int,
    variants: tuple[str, ...],
    modes: tuple[str, ...],
    overrides: tuple[str, ...],
    json_path: Path | None,
    png_path: Path | None,
    quiet: bool,
) -> None:
    """Time to alignment and phase error per delay mode, over seeds (leader + follower).

    --set acts on the study's two-robot scenario (period_s, duration_s, network.dmin_s,
    network.dmax_s, controller.horizon, sync.max_drift_ppm, ...); each variant then sets
    the delays and clocks.
    """
    raw = base_scenario(overrides)
    variants = variants or tuple(VARIANTS)
    modes = modes or MODES
    check_png(png_path)
    with progress_bar("study sync[/]", quiet) as bar:
        task = bar.add_task("trials", total=trials * len(variants) * len(modes))
        res = run_study(raw, trials, seed, variants, modes, progress=lambda: bar.advance(task))
    console.print(study_table(res))
    write_outputs(res, json_path, png_path, write_png)


@study.command("compare")
@click.argument("study_file", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="The study's folder: cells/, results.json, .md, .csv, figures, index.html.",
)
@click.option(
    "--jobs",
    type=click.IntRange(min=1),
    default=None,
    help="Cells simulated in parallel processes (default: one per usable CPU).",
)
@click.option("--resume", is_flag=True, help="Reuse the cells already recorded in --out.")
@click.option("--no-figures", is_flag=True, help="Write no figures (no matplotlib needed).")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def compare(
    study_file: Path, out_dir: Path, jobs: int | None, resume: bool, no_figures: bool, quiet: bool
) -> None:
    """Run STUDY_FILE's grid (scenarios × variants × seeds, docs/studies.md) in virtual time
    and compare every variant with the baseline over the same seeds."""
    from synform.study.compare import compare_table, run_compare
    from synform.study.spec import StudyError

    try:
        with progress_bar("study compare[/] cells", quiet) as bar:
            task = bar.add_task("cells", total=None)

            def progress(done: int, total: int) -> None:
                if bar.tasks[0].total is None:  # reused cells do not count for the ETA
                    bar.reset(task, total=total, completed=done)
                bar.update(task, completed=done)

            res = run_compare(study_file, out_dir, jobs, resume, not no_figures, progress)
    except StudyError as exc:
        fail(str(exc))
    except KeyboardInterrupt:
        fail(f"interrupted: the cells done are in {out_dir / 'cells'}; --resume goes on", 130)
    for table in compare_table(res):
        console.print(table)
    t = res["timing"]
    console.print(
        f"{t['cells']} cells ({t['cells_run']} run, {t['cells_reused']} reused) in "
        f"{t['wall_s']:.0f} s; results: {out_dir / 'results.md'}",
        highlight=False,
    )


def robustness_table(res: Mapping) -> Table:
    t = Table(
        title=f"robustness of {res['scenario']}: {res['param']} over seeds "
        f"{', '.join(map(str, res['seeds']))}"
    )
    for col in ("variant", res["param"], "settled", "settle s", "steady m", "max after m"):
        t.add_column(col, justify="left" if col == "variant" else "right")
    for col in ("collisions", "unconv.", "fallbacks", "brakes"):
        t.add_column(col, justify="right")
    for vname, values in res["results"].items():
        for value, c in values.items():
            n = c["counters"]
            t.add_row(
                vname,
                value,
                "yes" if c["all_settled"] else "NO",
                _f(c["settle_time_s"], "{:.1f}"),
                _f(c["steady_rms_m"], "{:.3f}"),
                _f(c["max_error_after_settle_m"], "{:.3f}"),
                str(c["collisions"]),
                str(n["solver_unconverged"]),
                str(n["solver_fallbacks"]),
                str(n["solver_brakes"]),
            )
        t.add_section()
    t.caption = (
        "worst follower, worst seed: settled = every follower of every seed settled; "
        "max after = largest error after first settling; counters summed over robots and seeds"
    )
    return t


def write_robustness_png(path: Path, res: Mapping) -> None:
    """Worst steady RMS and settle time against the swept value, one curve per variant."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (rms, settle) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for vname, values in res["results"].items():
        xs = list(values)
        rms.plot(
            xs, [c["steady_rms_m"] or float("nan") for c in values.values()], "o-", label=vname
        )
        settle.plot(xs, [c["settle_time_s"] or float("nan") for c in values.values()], "o-")
    rms.set_ylabel("worst steady RMS (m)")
    rms.set_yscale("log")
    rms.legend(fontsize=8)
    settle.set_ylabel("worst settle time (s)")
    settle.set_xlabel(f"{res['param']} (missing: some follower never settled)")
    fig.suptitle(f"{res['scenario']}", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


@study.command("robustness")
@click.argument("scenario")
@click.option("--param", "key", required=True, help="The scenario key swept (a --set path).")
@click.option(
    "--values", required=True, help="Comma-separated TOML values of --param, e.g. 5,10,20."
)
@click.option("--seeds", type=click.IntRange(1, 1000), default=2, show_default=True,
              help="Runs per value: seeds 1..N.")  # fmt: skip
@click.option(
    "--variant",
    "variant_texts",
    multiple=True,
    metavar="NAME=SET[,SET]",
    help="A curve of its own: NAME and the --set group it adds (repeatable).",
)
@click.option("--jobs", type=click.IntRange(min=1), default=1, show_default=True,
              help="Runs simulated in parallel processes.")  # fmt: skip
@set_option
@output_options
@config_errors
def robustness(
    scenario: str,
    key: str,
    values: str,
    seeds: int,
    variant_texts: tuple[str, ...],
    jobs: int,
    overrides: tuple[str, ...],
    json_path: Path | None,
    png_path: Path | None,
    quiet: bool,
) -> None:
    """Sweep one scenario key of SCENARIO over values and seeds (docs/control.md)."""
    from synform.sim.robustness import parse_variant, run_study, split_top_level

    check_png(png_path)
    swept = split_top_level(values)
    if not swept:
        fail("--values: expected at least one value")
    try:
        variants = dict(parse_variant(v) for v in variant_texts) or None
    except ValueError as exc:
        fail(str(exc))
    runs = len(swept) * seeds * (len(variants) if variants else 1)
    with progress_bar("study robustness[/]", quiet) as bar:
        task = bar.add_task("runs", total=runs)
        res = run_study(
            scenario, key, swept, range(1, seeds + 1), overrides, variants, jobs,
            progress=lambda: bar.advance(task),
        )  # fmt: skip
    console.print(robustness_table(res))
    write_outputs(res, json_path, png_path, write_robustness_png)
