"""A run folder's ``plans/<robot>.csv``: every trajectory each robot published in the sim,
read back bit for bit, kept only when asked, and checked on reading (docs/run_folder.md)."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import numpy as np
import pytest

from synform.observe.report.run_data import RunFolderError, load_run
from synform.observe.run_folder import write_run
from synform.scenario.loading import load_scenario, resolve_scenario
from synform.sim.simulator import SimResult, simulate
from synform.sim_world.records import PLAN_FIELDS


@pytest.fixture(scope="module")
def kept() -> SimResult:
    return simulate(load_scenario(resolve_scenario("default"), []), duration_s=3.0, keep_plans=True)


@pytest.fixture(scope="module")
def run_dir(kept: SimResult, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("plans") / "run"
    write_run(out, kept.scenario, kept.metrics, kept.ticks, kept.samples, kept.events, kept.plans)
    return out


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def test_keeping_plans_changes_nothing_else_and_is_off_by_default(kept: SimResult) -> None:
    plain = simulate(kept.scenario, duration_s=3.0)
    assert plain.plans is None
    for rid, rows in kept.ticks.items():
        assert [(r.t_true_s, r.x, r.y, r.v_cmd) for r in rows] == [
            (r.t_true_s, r.x, r.y, r.v_cmd) for r in plain.ticks[rid]
        ]
    assert kept.samples.t_s == plain.samples.t_s


def test_every_instant_publishes_one_plan_that_starts_at_the_robot(kept: SimResult) -> None:
    assert kept.plans is not None and set(kept.plans) == set(kept.ticks)
    horizon = kept.scenario.controller.horizon
    for rid, plans in kept.plans.items():
        ticks = kept.ticks[rid]
        assert [p.seq for p in plans] == [r.step for r in ticks] == list(range(len(ticks)))
        for p, tick in zip(plans, ticks, strict=True):
            assert (p.t_true_s, p.t_local_s) == (tick.t_true_s, tick.t_local_s)
            assert p.traj.shape[1] == 5 and p.traj.shape[0] >= horizon
            assert (p.traj[0, 0], p.traj[0, 1]) == (tick.x, tick.y)  # no pose noise here


def test_the_csv_reads_back_bit_for_bit(kept: SimResult, run_dir: Path) -> None:
    assert kept.plans is not None
    for rid, plans in kept.plans.items():
        path = run_dir / "plans" / f"{rid}.csv"
        assert path.read_text().splitlines()[0] == ",".join(PLAN_FIELDS)
        rows = _rows(path)
        expected = [
            (p.t_true_s, p.t_local_s, p.seq, k, *p.traj[k].tolist())
            for p in plans
            for k in range(len(p.traj))
        ]
        assert len(rows) == len(expected)
        for row, want in zip(rows, expected, strict=True):
            got = tuple(int(row[c]) if c in ("seq", "k") else float(row[c]) for c in PLAN_FIELDS)
            assert got == want
        cols = load_run(run_dir).plans[rid]  # type: ignore[index]
        assert np.array_equal(cols["x"], np.array([w[4] for w in expected]))


def test_a_folder_without_plans_reads_as_none(run_dir: Path, tmp_path: Path) -> None:
    bare = tmp_path / "run"
    shutil.copytree(run_dir, bare, ignore=shutil.ignore_patterns("plans"))
    assert load_run(bare).plans is None


@pytest.mark.parametrize(
    ("field", "value", "problem"),
    [
        ("k", "2", " line 3: column 'k' does not continue its plan"),
        ("seq", "7", " line 3: column 'k' does not continue its plan"),
        ("x", "nan", ": column 'x' must be a finite number on every row"),
        ("y", "far", " line 3: column 'y': 'far' is not a number"),
    ],
)
def test_a_broken_plans_file_is_named_in_one_line(
    run_dir: Path, tmp_path: Path, field: str, value: str, problem: str
) -> None:
    broken = tmp_path / "run"
    shutil.copytree(run_dir, broken)
    path = broken / "plans" / "f1.csv"
    rows = _rows(path)
    rows[1][field] = value  # line 3: the plan's second row
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, PLAN_FIELDS)
        w.writeheader()
        w.writerows(rows)
    with pytest.raises(RunFolderError) as err:
        load_run(broken)
    assert str(err.value) == f"{path}{problem}"
