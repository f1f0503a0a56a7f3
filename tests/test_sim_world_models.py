"""The world models in the sim: the issue's goals on `default` and the bundled `realistic`
scenario, and the metrics of what each robot measured.

The pose-noise goal was measured over seeds 0-9 (docs/control.md, "An imperfect world");
here run on the two seeds whose worst follower came closest to the 0.03 m bound (4 and 9),
so a change that loses the margin fails here first.
"""

from __future__ import annotations

import csv
import math
import shutil

import numpy as np
import pytest

from synform.observe.report.run_data import load_run
from synform.observe.run_folder import read_ticks, write_run
from synform.scenario.loading import load_scenario, resolve_scenario
from synform.sim.simulator import simulate
from synform.sim_world.records import MEASURED_FIELDS

NOISE = "world.pose_noise={sigma_xy_m=0.01, sigma_theta_rad=0.01}"


def _followers(metrics: dict) -> dict[str, dict]:
    return {k: m for k, m in metrics["robots"].items() if m["leader"] is not None}


@pytest.mark.parametrize("seed", [4, 9])
def test_with_pose_noise_and_the_filter_every_follower_settles_within_3_cm(seed: int) -> None:
    scn = load_scenario(resolve_scenario("default"), [NOISE, 'controller.pose_filter="ekf"'])
    m = simulate(scn, seed=seed).metrics
    for rid, f in _followers(m).items():
        assert f["settle_time_s"] is not None, rid
        assert f["steady_rms_m"] <= 0.03, (rid, f["steady_rms_m"])


def test_realistic_settles_and_reports_the_noise_each_robot_saw() -> None:
    m = simulate(load_scenario(resolve_scenario("realistic"))).metrics
    assert m["all_settled"] and m["collisions"] == 0
    for rid, f in _followers(m).items():
        assert f["steady_rms_m"] <= 0.05, (rid, f["steady_rms_m"])
    for rid, r in m["robots"].items():
        # 3 mm per axis, and a 0.2 m outlier at p = 0.001: RMS² = 2σ² + p·0.04 on average.
        assert 0.003 <= r["pose_error_rms_m"] <= 0.02, rid


def test_the_metrics_report_the_measurement_error_with_its_deviation() -> None:
    # n ticks per robot of |Δxy|² with mean 2σ²: the mean of n χ²₂/2 variables is within
    # 3.89/√n of 1 at 1 − 1e-4 (variance of χ²₂/2 is 1).
    sigma = 0.02
    scn = load_scenario(resolve_scenario("default"), [f"world.pose_noise={{sigma_xy_m={sigma}}}"])
    m = simulate(scn, duration_s=10.0).metrics
    for rid, r in m["robots"].items():
        n = r["ticks"]
        ratio = r["pose_error_rms_m"] ** 2 / (2 * sigma**2)
        assert abs(ratio - 1.0) <= 3.89 / math.sqrt(n), rid
        assert r["heading_error_rms_rad"] == 0.0


def test_models_that_change_nothing_give_the_ideal_worlds_numbers() -> None:
    """The model path (integration, measurement, slip) is the ideal world's physics when
    every effect is zero: the same formation numbers, bit for bit."""
    zero = "world={pose_noise={sigma_xy_m=0.0}, motors={}, slip={}}"
    ideal = simulate(load_scenario(resolve_scenario("default")), duration_s=8.0)
    modelled = simulate(load_scenario(resolve_scenario("default"), [zero]), duration_s=8.0)
    assert modelled.samples.formation_error_m == ideal.samples.formation_error_m


def test_tick_csvs_carry_the_measured_pose_and_older_folders_still_read(tmp_path) -> None:
    scn = load_scenario(resolve_scenario("default"), ["world.pose_noise={sigma_xy_m=0.01}"])
    res = simulate(scn, duration_s=2.0)
    write_run(tmp_path / "new", scn, res.metrics, res.ticks, res.samples, res.events)
    row = read_ticks(tmp_path / "new", "f1")[-1]
    assert float(row["x_meas"]) != float(row["x"])
    # A run folder from before the columns existed: the report reads them as empty.
    old = tmp_path / "old"
    shutil.copytree(tmp_path / "new", old)
    for path in (old / "ticks").glob("*.csv"):
        rows = list(csv.reader(path.open(newline="")))
        with path.open("w", newline="") as fh:
            csv.writer(fh).writerows(r[: -len(MEASURED_FIELDS)] for r in rows)
    data = load_run(old)
    assert np.all(np.isnan(data.ticks["f1"].num["x_meas"]))
