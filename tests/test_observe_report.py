"""`synform report` draws every figure and index.html from a run folder, or says what is wrong."""

from __future__ import annotations

import html
import json
import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from matplotlib.image import imread

from synform.cli.main import cli
from synform.observe.report.build import build_report
from synform.observe.report.figures import FIGURES, render
from synform.observe.report.run_data import load_run
from synform.observe.run_folder import write_run
from synform.scenario.loading import load_scenario, resolve_scenario, scenario_from_dict
from synform.sim.simulator import simulate


def _write(tmp: Path, scn_name: str | None, duration_s: float, raw: dict | None = None) -> Path:
    scn = (
        scenario_from_dict(raw)
        if raw is not None
        else load_scenario(resolve_scenario(scn_name), [])
    )
    res = simulate(scn, duration_s=duration_s)
    write_run(tmp, scn, res.metrics, res.ticks, res.samples, res.events)
    return tmp


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    # 10 s of §4.3: five robots, syn points for f1 and f3 (seed 1).
    return _write(tmp_path_factory.mktemp("p43"), "paper_4_3", 10.0)


def _ink(png: Path) -> tuple[float, float]:
    """(share of pixels not near-white, share in a saturated colour: data, not axes or text)."""
    img = imread(png)[..., :3]
    assert img.shape[0] > 300 and img.shape[1] > 800, f"{png.name} is {img.shape}"
    ink = float(np.mean(np.any(img < 0.9, axis=-1)))
    colour = float(np.mean(img.max(axis=-1) - img.min(axis=-1) > 0.3))
    return ink, colour


def _not_blank(png: Path) -> None:
    ink, colour = _ink(png)
    # measured on a 10 s §4.3 run: ink 5-23 %, colour 2-19 %; an empty panel has colour 0
    assert ink > 0.02 and colour > 0.01, f"{png.name} looks blank ({ink=:.3f}, {colour=:.3f})"


def test_every_figure_and_the_page_are_written(run_dir: Path) -> None:
    page = build_report(run_dir)
    out = run_dir / "report"
    assert page == out / "index.html"
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert pngs == sorted(f"{s.name}.png" for s in FIGURES)
    for png in pngs:
        _not_blank(out / png)
    html = page.read_text()
    assert sorted(re.findall(r'<img src="([^"]+)"', html)) == pngs
    for rid in ("leader", "f1", "f2", "f3", "f4"):
        assert f"<td>{rid}</td>" in html, f"metrics row for {rid}"
    assert "settle s" in html and "paper_4_3" in html


def test_figures_differ_between_runs_but_not_in_kind(run_dir: Path, tmp_path: Path) -> None:
    other = _write(tmp_path / "p41", "paper_4_1_line", 6.0)
    velocities = next(s for s in FIGURES if s.name == "velocities")
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    a = imread(render(velocities, load_run(run_dir), tmp_path / "a"))
    b = imread(render(velocities, load_run(other), tmp_path / "b"))
    assert a.shape == b.shape, "same look: the same figure size for every run"
    assert not np.array_equal(a, b)


def test_a_lone_robot_still_gets_every_figure(tmp_path: Path) -> None:
    solo = {"name": "solo", "robots": {"r": {"reference": {"v_mps": 0.5, "w_radps": 0.2}}}}
    run = _write(tmp_path / "solo", None, 3.0, raw=solo)
    build_report(run)
    for spec in FIGURES:
        ink, _ = _ink(run / "report" / f"{spec.name}.png")
        assert ink > 0.005, f"{spec.name}: at least axes, title and a 'no data' note"


def test_a_robot_without_ticks_is_drawn_without_it(run_dir: Path, tmp_path: Path) -> None:
    run = tmp_path / "silent"
    run.mkdir()
    for p in run_dir.rglob("*"):
        if p.is_file() and "report" not in p.parts:
            (run / p.relative_to(run_dir)).parent.mkdir(parents=True, exist_ok=True)
            (run / p.relative_to(run_dir)).write_bytes(p.read_bytes())
    f4 = run / "ticks" / "f4.csv"
    f4.write_text(f4.read_text().splitlines()[0] + "\n")  # header only
    build_report(run)
    for spec in FIGURES:
        _not_blank(run / "report" / f"{spec.name}.png")


def _fails(args: list[str], *needles: str) -> None:
    res = CliRunner().invoke(cli, ["report", "--quiet", *args])
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    for n in needles:
        assert n in res.output, res.output


def test_missing_or_broken_run_folders_exit_2(run_dir: Path, tmp_path: Path) -> None:
    _fails([str(tmp_path / "nope")], "no such run folder")
    (tmp_path / "empty").mkdir()
    _fails([str(tmp_path / "empty")], "scenario.json", "missing")
    broken = tmp_path / "broken"
    broken.mkdir()
    for name in ("scenario.json", "metrics.json", "world.csv", "events.jsonl"):
        (broken / name).write_bytes((run_dir / name).read_bytes())
    (broken / "ticks").mkdir()
    _fails([str(broken)], "ticks/leader.csv", "missing")
    for rid in ("leader", "f1", "f2", "f3", "f4"):
        (broken / "ticks" / f"{rid}.csv").write_bytes(
            (run_dir / "ticks" / f"{rid}.csv").read_bytes()
        )
    f1 = broken / "ticks" / "f1.csv"
    lines = f1.read_text().splitlines()
    lines[3] = lines[3].replace(lines[3].split(",")[4], "abc", 1)  # column x
    f1.write_text("\n".join(lines) + "\n")
    _fails([str(broken)], "f1.csv line 4", "'x'", "not a number")
    f1.write_bytes((run_dir / "ticks" / "f1.csv").read_bytes())
    (broken / "metrics.json").write_text("{not json")
    _fails([str(broken)], "metrics.json", "not valid JSON")
    (broken / "metrics.json").write_bytes((run_dir / "metrics.json").read_bytes())
    world = (broken / "world.csv").read_text().splitlines()
    (broken / "world.csv").write_text("\n".join([world[0].replace("f2_y", "f2_why"), *world[1:]]))
    _fails([str(broken)], "world.csv", "missing column 'f2_y'")
    (broken / "world.csv").write_bytes((run_dir / "world.csv").read_bytes())
    (broken / "events.jsonl").write_text('{"event": "syn_point"}\n')
    _fails([str(broken)], "events.jsonl line 1", "t_s")
    (broken / "events.jsonl").write_bytes((run_dir / "events.jsonl").read_bytes())
    load_run(broken)  # every file restored: the folder reads again


def test_a_run_that_judged_itself_invalid_is_marked_on_every_page(
    run_dir: Path, tmp_path: Path
) -> None:
    run = tmp_path / "invalid"
    run.mkdir()
    for p in run_dir.rglob("*"):
        if p.is_file() and "report" not in p.parts:
            (run / p.relative_to(run_dir)).parent.mkdir(parents=True, exist_ok=True)
            (run / p.relative_to(run_dir)).write_bytes(p.read_bytes())
    metrics = json.loads((run / "metrics.json").read_text())
    reason = {"what": "emulator delivery p99", "measured": 116.0, "bound": 10.0,
              "from_s": 0.0, "to_s": 2.0}  # fmt: skip
    metrics["validity"] = {"valid": False, "reasons": [reason], "affected_fraction": 0.2,
                           "causes": [], "window_s": 2.0}  # fmt: skip
    (run / "metrics.json").write_text(json.dumps(metrics))
    line = "run INVALID over 20 % of it: emulator delivery p99 116 ms > 10 ms (0–2 s)"
    data = load_run(run)
    for spec in FIGURES:
        title = spec.draw(data)._suptitle.get_text()
        assert line in title.replace("\n", " "), spec.name
    assert html.escape(line) in build_report(run).read_text()
    valid = load_run(run_dir)  # a sim run has no validity section: no mark
    assert "INVALID" not in FIGURES[0].draw(valid)._suptitle.get_text()
