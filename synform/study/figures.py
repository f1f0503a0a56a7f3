"""A study's figures and ``index.html`` (matplotlib: the ``report`` extra).

Per comparison and scenario: a strip plot per metric column (every seed a dot, the mean
and its 95 % interval a bar) across variants, and an overlay of one seed's worst-follower
formation error per variant (the comparison's first seed).
"""

from __future__ import annotations

import html
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

FIGURES = "figures"
PANELS_PER_ROW = 4


def _strip(path: Path, comp: Mapping[str, Any], scenario: str) -> None:
    cols = comp["columns"]
    names = [v["name"] for v in comp["variants"]]
    ncols = min(len(cols), PANELS_PER_ROW)
    nrows = -(-len(cols) // ncols)
    width = 1.0 + 1.1 * len(names)
    fig, grid = plt.subplots(nrows, ncols, figsize=(width * ncols, 3.0 * nrows), squeeze=False)
    axes = list(grid.flat)
    for ax in axes[len(cols) :]:
        ax.set_visible(False)
    cells = [c for c in comp["cells"] if c["scenario"] == scenario]
    for ax, col in zip(axes, cols, strict=False):
        for i, name in enumerate(names):
            ys = [c["values"][col] for c in cells if c["variant"] == name]
            ys = [y for y in ys if y is not None]
            n = max(len(ys), 1)
            xs = [i + 0.25 * ((k + 0.5) / n - 0.5) for k in range(len(ys))]
            ax.scatter(xs, ys, s=10, alpha=0.6)
            agg = comp["aggregates"][scenario][name][col]
            if agg["ci95"] is not None:
                lo, hi = agg["ci95"]
                ax.errorbar([i + 0.3], [agg["mean"]], yerr=[[agg["mean"] - lo], [hi - agg["mean"]]],
                            fmt="k_", capsize=3)  # fmt: skip
        if all(c["values"][col] is None for c in cells):
            ax.text(0.5, 0.5, "no values", ha="center", transform=ax.transAxes, fontsize=8)
        ax.set_xlim(-0.5, len(names) - 0.5)
        ax.set_xticks(range(len(names)), names, rotation=30, fontsize=8)
        ax.set_title(col, fontsize=9)
    fig.suptitle(f"{comp['name']}: {scenario}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _overlay(
    path: Path, comp: Mapping[str, Any], scenario: str, records: Mapping[str, Mapping]
) -> bool:
    seed = comp["seeds"][0]
    fig, ax = plt.subplots(figsize=(7, 3.2))
    drawn = False
    for c in comp["cells"]:
        if c["scenario"] != scenario or c["seed"] != seed:
            continue
        series = records[c["key"]].get("series")
        if not series or not series["formation_error_m"]:
            continue
        errs = list(series["formation_error_m"].values())
        worst = [max(e[k] for e in errs) for k in range(len(series["t_s"]))]
        ax.plot(series["t_s"], worst, lw=1, label=c["variant"])
        drawn = True
    if drawn:
        ax.set_xlabel("true time (s)")
        ax.set_ylabel("worst follower's error (m)")
        ax.set_yscale("log")  # a zero error (none in practice) is left out
        ax.set_title(f"{comp['name']}: {scenario}, seed {seed}", fontsize=10)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(path, dpi=100)
    plt.close(fig)
    return drawn


def _slug(*parts: str) -> str:
    return "_".join("".join(ch if ch.isalnum() or ch in "-_" else "-" for ch in p) for p in parts)


def write_figures(out_dir: Path, res: Mapping[str, Any], records: Mapping[str, Mapping]) -> None:
    """``DIR/figures/*.png`` and ``DIR/index.html`` (the tables of results.md, then the
    figures, per comparison)."""
    from synform.study.results import table

    fig_dir = out_dir / FIGURES
    fig_dir.mkdir(parents=True, exist_ok=True)
    body = [f"<h1>Study {html.escape(res['study'])}</h1>",
            f"<p>{html.escape(res['description'])}</p>",
            '<p><a href="results.md">results.md</a> · <a href="results.json">results.json</a>'
            ' · <a href="results.csv">results.csv</a></p>']  # fmt: skip
    for comp in res["comparisons"]:
        body.append(
            f"<h2>{html.escape(comp['name'])}</h2><p>{html.escape(comp['description'])}</p>"
        )
        for scn in comp["scenarios"]:
            body.append(f"<h3>{html.escape(scn)}</h3><table border=1 cellpadding=3>")
            head, rows = table(comp, scn)
            body.append("<tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr>")
            for row in rows:
                body.append("<tr>" + "".join(f"<td>{html.escape(x)}</td>" for x in row) + "</tr>")
            body.append("</table>")
            strip = f"{_slug(comp['name'], scn)}_metrics.png"
            _strip(fig_dir / strip, comp, scn)
            body.append(f'<p><img src="{FIGURES}/{strip}"></p>')
            over = f"{_slug(comp['name'], scn)}_error.png"
            if _overlay(fig_dir / over, comp, scn, records):
                body.append(f'<p><img src="{FIGURES}/{over}"></p>')
        failed = [c for c in comp["cells"] if c["status"] != "ok"]
        if failed:
            body.append("<p>Failed cells:</p><ul>")
            body += [f"<li>{html.escape(c['scenario'])} {html.escape(c['variant'])} seed "
                     f"{c['seed']}: {html.escape(c['error'])}<br><code>"
                     f"{html.escape(c['replay'])}</code></li>" for c in failed]  # fmt: skip
            body.append("</ul>")
    page = "<!doctype html><meta charset=utf-8><title>{}</title>\n{}\n".format(
        html.escape(res["study"]), "\n".join(body)
    )
    (out_dir / "index.html").write_text(page)
