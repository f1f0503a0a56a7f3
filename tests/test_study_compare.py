"""``synform study compare``: a small grid end to end (results, aggregates against a hand
computation, the same results.json from a parallel run, resume after a killed run, a
changed study, a failing cell), the study file's errors, and the paper study's smallest
version (docs/studies.md)."""

from __future__ import annotations

import json
import shlex
import signal
import subprocess
import sys
import time
from importlib import resources
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner
from scipy import stats

from synform.cli.main import cli
from synform.scenario.schema import Scenario
from synform.sim.simulator import SimResult
from synform.study import cells as cells_mod
from synform.study.compare import run_compare
from synform.study.spec import StudyError, load_study

REPO = Path(__file__).resolve().parents[1]

PAIR = """
name = "pair"
duration_s = 12.0
period_s = 0.1
seed = 3
settle_threshold_m = 0.2
[network]
dmin_s = 0.0
dmax_s = 0.5
delay = { dist = "uniform_steps", min_steps = 0, max_steps = 5 }
[robots.leader]
reference = { v_mps = 1.0, w_radps = 0.0 }
[robots.f1]
leader = "leader"
rho_m = 1.0
phi_deg = 0.0
pose = { x_m = -2.0, y_m = 0.5 }
delay_mode = "buffer"
"""

STUDY = """
name = "small"
scenarios = ["pair.toml"]
seeds = 3
baseline = "buffer"
metrics = ["steady_rms_m", "settle_time_s", "all_settled"]
[[variants]]
name = "buffer"
[[variants]]
name = "naive"
set = ["robots.f1.delay_mode=naive"]
"""


def _write(folder: Path, study: str = STUDY) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "pair.toml").write_text(PAIR)
    (folder / "study.toml").write_text(study)
    return folder / "study.toml"


def _untimed(res: dict, folder: Path) -> str:
    """results.json without its timing, the study's folder (in replay commands) named."""
    text = json.dumps({k: v for k, v in res.items() if k != "timing"})
    return text.replace(str(folder), "FOLDER")


@pytest.fixture(scope="module")
def fresh(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    """The small grid run once, in this process, one cell at a time."""
    root = tmp_path_factory.mktemp("fresh")
    study = _write(root)
    return root / "out", run_compare(study, root / "out", jobs=1)


def test_every_cell_is_recorded_with_its_metrics(fresh: tuple[Path, dict]) -> None:
    out, res = fresh
    (comp,) = res["comparisons"]
    assert [(c["variant"], c["seed"]) for c in comp["cells"]] == [
        (v, s) for v in ("buffer", "naive") for s in (1, 2, 3)
    ]
    assert all(c["status"] == "ok" for c in comp["cells"])
    for c in comp["cells"]:
        rec = json.loads((out / "cells" / f"{c['key']}.json").read_text())
        m = rec["metrics"]
        assert m["seed"] == c["seed"]
        assert m["robots"]["f1"]["delay_mode"] == c["variant"]
        assert c["values"]["steady_rms_m.max"] == m["robots"]["f1"]["steady_rms_m"]
        assert c["values"]["all_settled"] == float(m["all_settled"])
    assert comp["columns"] == [
        "steady_rms_m.max", "steady_rms_m.mean", "settle_time_s.max", "settle_time_s.mean",
        "all_settled",
    ]  # fmt: skip
    assert len(set(comp["scenario_hashes"]["pair.toml"].values())) == 2
    assert res["synform"] and comp["seeds"] == [1, 2, 3]
    csv_rows = (out / "results.csv").read_text().splitlines()
    assert len(csv_rows) == 1 + 6
    md = (out / "results.md").read_text()
    assert "| steady_rms_m.max |" in md and "naive − buffer" in md
    html = (out / "index.html").read_text()
    assert "figures/small_pair-toml_metrics.png" in html
    assert "figures/small_pair-toml_error.png" in html
    assert (out / "figures" / "small_pair-toml_metrics.png").stat().st_size > 0


def test_aggregates_match_a_hand_computation(fresh: tuple[Path, dict]) -> None:
    out, res = fresh
    (comp,) = res["comparisons"]

    def rms(variant: str) -> list[float]:
        keys = [c["key"] for c in comp["cells"] if c["variant"] == variant]
        recs = [json.loads((out / "cells" / f"{k}.json").read_text()) for k in keys]
        return [r["metrics"]["robots"]["f1"]["steady_rms_m"] for r in recs]

    base, naive = rms("buffer"), rms("naive")
    agg = comp["aggregates"]["pair.toml"]["naive"]["steady_rms_m.mean"]
    mean = sum(naive) / 3
    half = stats.t.ppf(0.975, 2) * stats.tstd(naive) / 3**0.5
    assert agg["n"] == 3 and agg["missing"] == 0
    assert agg["mean"] == pytest.approx(mean, rel=1e-12)
    assert agg["median"] == sorted(naive)[1]
    assert agg["min"] == min(naive) and agg["max"] == max(naive)
    assert agg["ci95"] == pytest.approx([mean - half, mean + half], rel=1e-9, abs=1e-12)
    d = [n - b for n, b in zip(naive, base, strict=True)]
    diff = comp["paired"]["pair.toml"]["naive"]["steady_rms_m.mean"]
    dm = sum(d) / 3
    dhalf = stats.t.ppf(0.975, 2) * stats.tstd(d) / 3**0.5
    assert diff["seeds"] == [1, 2, 3]
    assert diff["mean"] == pytest.approx(dm, rel=1e-12)
    assert diff["ci95"] == pytest.approx([dm - dhalf, dm + dhalf], rel=1e-9, abs=1e-12)
    nonzero = [x for x in d if x != 0]
    want = stats.wilcoxon(nonzero).pvalue if nonzero else None
    assert diff["wilcoxon_p"] == (pytest.approx(want) if nonzero else None)
    # The naive follower lags its slot on the curve: its steady error is the larger.
    assert min(naive) > max(base)


def test_a_parallel_run_writes_the_same_results(fresh: tuple[Path, dict], tmp_path: Path) -> None:
    out, res = fresh
    again = run_compare(_write(tmp_path), tmp_path / "out", jobs=2)
    assert again["timing"]["jobs"] == 2
    assert _untimed(again, tmp_path) == _untimed(res, out.parent)


def test_the_command_prints_the_table_and_reuses_every_recorded_cell(
    fresh: tuple[Path, dict],
) -> None:
    out, res = fresh
    args = ["study", "compare", str(out.parent / "study.toml"), "--out", str(out), "--resume"]
    r = CliRunner().invoke(cli, [*args, "--quiet", "--no-figures"])
    assert r.exit_code == 0, r.output
    assert "naive − buffer" in r.output and "steady_rms_m.max" in r.output
    assert "6 cells (0 run, 6 reused)" in r.output
    again = json.loads((out / "results.json").read_text())
    assert _untimed(again, out.parent) == _untimed(res, out.parent)


def _cell_files(out: Path) -> set[str]:
    return {p.name for p in (out / "cells").glob("*.json")} if (out / "cells").exists() else set()


def test_resume_after_a_killed_run_reruns_only_the_missing_cells(
    fresh: tuple[Path, dict], tmp_path: Path
) -> None:
    fresh_out, res = fresh
    study, out = _write(tmp_path), tmp_path / "out"
    cmd = [sys.executable, "-m", "synform", "study", "compare", str(study), "--out", str(out),
           "--jobs", "1", "--quiet", "--no-figures"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 300  # a 12 s cell takes about a second of CPU
    while not _cell_files(out) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read() if proc.stderr else ""
    kept = _cell_files(out)
    assert 1 <= len(kept) <= 6 and not (out / "results.json").exists()
    resumed = run_compare(study, out, jobs=1, resume=True, figures=False)
    assert resumed["timing"]["cells_reused"] == len(kept)
    assert resumed["timing"]["cells_run"] == 6 - len(kept)
    assert _untimed(resumed, tmp_path) == _untimed(res, fresh_out.parent)


def test_a_changed_study_reruns_only_the_cells_it_changed(
    fresh: tuple[Path, dict], tmp_path: Path
) -> None:
    study, out = _write(tmp_path), tmp_path / "out"
    run_compare(study, out, jobs=1, figures=False)
    study.write_text(STUDY.replace("delay_mode=naive", "delay_mode=syn_point"))
    res = run_compare(study, out, jobs=1, resume=True, figures=False)
    assert (res["timing"]["cells_reused"], res["timing"]["cells_run"]) == (3, 3)
    assert {c["variant"] for c in res["comparisons"][0]["cells"]} == {"buffer", "naive"}


def test_a_failing_cell_is_recorded_and_the_study_goes_on(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real = cells_mod.simulate

    def simulate(scn: Scenario, seed: int, **kw: Any) -> SimResult:
        if seed == 2 and scn.robots["f1"].delay_mode == "naive":
            raise FloatingPointError("solver diverged")
        return real(scn, seed=seed, **kw)

    monkeypatch.setattr(cells_mod, "simulate", simulate)
    study, out = _write(tmp_path), tmp_path / "out"
    res = run_compare(study, out, jobs=1, figures=False)
    (comp,) = res["comparisons"]
    (bad,) = [c for c in comp["cells"] if c["status"] != "ok"]
    assert (bad["variant"], bad["seed"]) == ("naive", 2) and comp["failed"] == 1
    assert bad["error"].startswith("FloatingPointError: solver diverged at ")
    assert bad["values"]["steady_rms_m.max"] is None
    agg = comp["aggregates"]["pair.toml"]["naive"]["steady_rms_m.max"]
    assert (agg["n"], agg["missing"]) == (2, 1)
    assert comp["paired"]["pair.toml"]["naive"]["steady_rms_m.max"]["seeds"] == [1, 3]
    assert "replay: `synform sim" in (out / "results.md").read_text()
    # The replay command reproduces a cell: an ok one, the same way.
    ok = next(c for c in comp["cells"] if c["variant"] == "naive" and c["seed"] == 3)
    args = [*shlex.split(ok["replay"])[1:], "--quiet", "--json", str(tmp_path / "m.json")]
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 0, r.output
    m = json.loads((tmp_path / "m.json").read_text())
    assert m["robots"]["f1"]["steady_rms_m"] == ok["values"]["steady_rms_m.max"]


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (("robots.f1.delay_mode=naive", "robots.f9.delay_mode=naive"),
         "variant naive: set robots.f9.delay_mode: scenario pair.toml has no robots.f9"),
        (("robots.f1.delay_mode=naive", "controller.horizonn=3"),
         "variant naive: set controller.horizonn: scenario pair.toml has no controller.horizonn"),
        (("robots.f1.delay_mode=naive", "robots.f1.delay_mode=bogus"),
         "variant naive on pair.toml: robots.f1.delay_mode: "),
        (('baseline = "buffer"', 'baseline = "nope"'), "baseline: 'nope' is not a variant"),
        (("seeds = 3", "seeds = 0"), "seeds"),
        (("seeds = 3", "seedz = 3"), "seedz: "),
        (('"pair.toml"', '"missing.toml"'), "scenarios: "),
    ],
)  # fmt: skip
def test_a_bad_study_is_an_error_naming_the_field_before_anything_runs(
    tmp_path: Path, edit: tuple[str, str], message: str
) -> None:
    study = _write(tmp_path, STUDY.replace(*edit))
    with pytest.raises(StudyError, match=None) as exc:
        load_study(study)
    assert message in str(exc.value)
    r = CliRunner().invoke(cli, ["study", "compare", str(study), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and not (tmp_path / "o").exists()


def test_a_metric_no_run_has_stops_the_study_at_the_first_cell(tmp_path: Path) -> None:
    study = _write(tmp_path, STUDY.replace('"all_settled"', '"steady_rsm_m"'))
    with pytest.raises(StudyError, match="metrics: steady_rsm_m is neither"):
        run_compare(study, tmp_path / "out", jobs=1, figures=False)
    assert len(_cell_files(tmp_path / "out")) == 0


def test_the_paper_study_in_its_smallest_version(tmp_path: Path) -> None:
    """configs/studies/paper.toml with one seed and 6 s runs: every comparison runs on
    its scenarios, and a cell two comparisons share runs once."""
    text = (REPO / "configs" / "studies" / "paper.toml").read_text()
    small = tmp_path / "paper.toml"
    small.write_text(text.replace("seeds = 20", "seeds = [1]\nduration_s = 6.0", 1))
    res = run_compare(small, tmp_path / "out", jobs=1, figures=False)
    names = [c["name"] for c in res["comparisons"]]
    assert names == [
        "alg1_vs_io_linearization", "alg2_vs_naive", "alg3_vs_alg2", "envelope_vs_syn_point",
        "slot_vs_paper_reference",
    ]  # fmt: skip
    # 14 cells listed, two of them twice: Alg. 3 on §4.3 (alg3_vs_alg2, envelope_vs_syn_point)
    # and Alg. 1 with eq. 5's reference on the §4.1 circle (alg1, slot_vs_paper_reference).
    assert res["timing"]["cells"] == 12
    for comp in res["comparisons"]:
        assert comp["failed"] == 0, comp["cells"]
        for scn in comp["scenarios"]:
            for v in comp["variants"]:
                agg = comp["aggregates"][scn][v["name"]]["max_abs_dv_dt.max"]
                assert agg["n"] == 1 and agg["mean"] > 0
    # Each method ran where it was meant to: the robots' own record says so.
    by = {c["name"]: c for c in res["comparisons"]}
    io = next(c for c in by["alg1_vs_io_linearization"]["cells"]
              if c["variant"] == "io_linearization")  # fmt: skip
    m = json.loads((tmp_path / "out" / "cells" / f"{io['key']}.json").read_text())["metrics"]
    assert {m["robots"][f]["controller"] for f in ("f1", "f2")} == {"io_linearization"}


def test_the_bundled_paper_study_loads_with_at_least_20_seeds() -> None:
    path = Path(str(resources.files("synform.configs") / "studies" / "paper.toml"))
    study = load_study(path)
    assert all(len(c.seeds) >= 20 for c in study.comparisons)


def test_without_matplotlib_it_names_the_extra_before_any_cell_runs(tmp_path: Path) -> None:
    code = (
        "import sys; sys.modules['matplotlib'] = None\n"
        "from synform.cli.main import main\n"
        "sys.argv = ['synform', *sys.argv[1:]]; main()"
    )
    study = _write(tmp_path)
    args = [
        sys.executable,
        "-c",
        code,
        "study",
        "compare",
        str(study),
        "--out",
        str(tmp_path / "o"),
    ]
    res = subprocess.run(args, capture_output=True, text=True, timeout=120, check=False)
    assert res.returncode == 1 and "pip install 'synform[report]'" in res.stderr
    assert not (tmp_path / "o").exists()
