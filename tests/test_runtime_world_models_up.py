"""`synform up` applies the same world models as the sim: the residuals measured − true in
the real-time world's tick CSVs have the configured pose noise.

The bound. Per axis the residuals of n instants (every robot's, white noise of deviation
σ) have a sample variance with |s²/σ² − 1| ≤ z·√(2/(n − 1)); six such checks (mean and
variance of x, y, θ) together hold at 1 − 1e-4 with z = 4.3 (two-sided 1.7e-5 each). In
the real-time world a row's true pose is taken when the command arrives, a trip of a few
ms after the instant the measured pose is for; at v_max = 2 m/s a trip of 10 ms adds at
most (2 m/s × 0.01 s)² = 4e-4 m² to a sample — 1 % of σ² for σ = 0.2 m, added to the
bound (a rare longer trip under load moves a few samples by more, which the variance's
margin of ±27 % at n = 400 absorbs). A row whose instant had no delivered pose has
no measured pose (empty cells) and is left out. The mean: |mean| ≤ z·σ/√n + 0.02 m.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from runtime_procs import synform

from synform.observe.run_folder import read_ticks
from synform.runtime.transport import free_endpoint

pytestmark = pytest.mark.realtime
LONG_RUN_S = 40  # about how long this module runs (conftest orders the longest first)

SIGMA_XY, SIGMA_TH = 0.2, 0.2
Z = 4.3  # six checks at 1.7e-5 each: 1 − 1e-4 together
MOTION_M = 2.0 * 0.01  # v_max × the world's worst command trip counted here


def test_the_real_time_world_measures_poses_with_the_configured_noise(
    procs, tmp_path: Path
) -> None:
    noise = f"world.pose_noise={{sigma_xy_m={SIGMA_XY}, sigma_theta_rad={SIGMA_TH}}}"
    up = procs.start(
        synform("up", "default", "--duration", "8", "--set", noise, "--listen",
                free_endpoint(), "--json", str(tmp_path / "m.json"), "--out",
                str(tmp_path / "run"), "--quiet")
    )  # fmt: skip
    _, stderr = up.communicate(timeout=180)
    assert up.returncode == 0, stderr
    metrics = json.loads((tmp_path / "m.json").read_text())
    dx, dy, dth = [], [], []
    for rid in metrics["robots"]:
        for row in read_ticks(tmp_path / "run", rid):
            if row["x_meas"] == "":
                continue
            dx.append(float(row["x_meas"]) - float(row["x"]))
            dy.append(float(row["y_meas"]) - float(row["y"]))
            dth.append(math.remainder(float(row["theta_meas"]) - float(row["theta"]), math.tau))
    n = len(dx)
    assert n >= 200, n  # 5 robots × 80 instants, most of them with a delivered pose
    for res, sigma, slack in ((dx, SIGMA_XY, MOTION_M), (dy, SIGMA_XY, MOTION_M),
                              (dth, SIGMA_TH, 2.0 * 0.01)):  # fmt: skip
        r = np.asarray(res)
        assert abs(r.mean()) <= Z * sigma / math.sqrt(n) + slack
        ratio = r.var(ddof=1) / sigma**2
        assert abs(ratio - 1.0) <= Z * math.sqrt(2.0 / (n - 1)) + (slack / sigma) ** 2 + 0.01
    for rid, m in metrics["robots"].items():  # the metrics report what each robot saw
        assert m["pose_error_rms_m"] == pytest.approx(SIGMA_XY * math.sqrt(2), rel=0.5), rid
