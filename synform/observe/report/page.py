"""index.html: the run's metrics table, its scenario in brief, and every figure (no scripts)."""

from __future__ import annotations

import html
import json
from collections.abc import Sequence
from pathlib import Path

from synform.observe.report.figures import FigureSpec
from synform.observe.report.run_data import RunData
from synform.observe.summary import COLUMNS, caption, invalid_banner, summary_rows, title

CSS = """
body { font-family: system-ui, sans-serif; margin: 2rem auto; max-width: 1120px;
       color: #222; line-height: 1.4; padding: 0 1rem; }
h1 { font-size: 1.4rem; margin-bottom: 0.2rem; }
.sub { color: #555; margin-top: 0; }
table { border-collapse: collapse; font-size: 0.85rem; margin: 0.6rem 0; }
th, td { border-bottom: 1px solid #ddd; padding: 0.25rem 0.6rem; white-space: nowrap; }
th { background: #f4f4f4; text-align: left; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
figure { margin: 1.6rem 0; }
figure img { max-width: 100%; border: 1px solid #eee; }
figcaption { color: #444; font-size: 0.9rem; }
nav a { margin-right: 0.8rem; }
details { margin: 0.8rem 0; }
.invalid { color: #b00000; font-weight: bold; border: 2px solid #b00000; padding: 0.4rem; }
pre { background: #f7f7f7; padding: 0.6rem; overflow-x: auto; font-size: 0.8rem; }
"""


def _e(x: object) -> str:
    return html.escape(str(x))


def _metrics_table(metrics: dict) -> str:
    head = "<tr><th>robot</th>" + "".join(f"<th>{_e(h)}</th>" for h, _, _ in COLUMNS) + "</tr>"
    body = []
    for row in summary_rows(metrics):
        cells = [f"<td>{_e(row[0])}</td>"]
        for (_, _, left), v in zip(COLUMNS, row[1:], strict=True):
            cells.append(f"<td>{_e(v)}</td>" if left else f'<td class="num">{_e(v)}</td>')
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table>{head}{''.join(body)}</table>"


def _banner(metrics: dict) -> str:
    """A run that judged itself invalid says so at the top (docs/validity.md)."""
    text = invalid_banner(metrics)
    return "" if text is None else f'<p class="invalid">{_e(text)}</p>\n'


def _scenario_table(run: RunData) -> str:
    scn = run.scenario
    net = scn.network
    rows = [
        ("period δ", f"{scn.period_s:g} s"),
        ("delay bound [D, D̄]", f"[{net.dmin_s:g}, {net.dmax_s:g}] s"),
        ("horizon N", f"{scn.controller.horizon} (+{scn.controller.extrapolation_steps} extrap.)"),
        ("reference", f"{scn.controller.reference}; past the extrapolation: "
                      f"{scn.controller.stop}"),
        ("links", ", ".join(f"{a}→{b}" for a, b in scn.links) or "-"),
        ("events", f"{len(run.events)} (syn points: "
                   f"{sum(1 for e in run.events if e.get('event') == 'syn_point')})"),
    ]  # fmt: skip
    return (
        "<table>"
        + "".join(f"<tr><th>{_e(k)}</th><td>{_e(v)}</td></tr>" for k, v in rows)
        + ("</table>")
    )


def write_index(run: RunData, figures: Sequence[tuple[FigureSpec, Path]], out_dir: Path) -> Path:
    """Write ``out_dir/index.html`` showing ``figures`` (paths inside ``out_dir``)."""
    m = run.metrics
    nav = " ".join(f'<a href="#{_e(s.name)}">{_e(s.title)}</a>' for s, _ in figures)
    figs = "".join(
        f'<figure id="{_e(s.name)}"><img src="{_e(p.relative_to(out_dir).as_posix())}" '
        f'alt="{_e(s.title)}"><figcaption><b>{_e(s.title)}.</b> '
        f"{_e((s.draw.__doc__ or '').strip())} Like {_e(s.source)}.</figcaption></figure>"
        for s, p in figures
    )
    events = "\n".join(json.dumps(e) for e in run.events) or "(none)"
    doc = f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8">
<title>{_e(title(m))}</title><style>{CSS}</style></head>
<body>
<h1>{_e(title(m))}</h1>
{_banner(m)}<p class="sub">{_e(run.scenario.description or "")} — {_e(caption(m))}.
Run folder: <code>{_e(run.run_dir)}</code></p>
<h2>Metrics</h2>
{_metrics_table(m)}
<p class="sub">Definitions: docs/metrics.md. Per-message delays are not part of the run
folder, so no delay figure is drawn.</p>
<h2>Scenario</h2>
{_scenario_table(run)}
<h2>Figures</h2>
<nav>{nav}</nav>
{figs}
<details><summary>events.jsonl</summary><pre>{_e(events)}</pre></details>
</body></html>
"""
    path = out_dir / "index.html"
    path.write_text(doc)
    return path
