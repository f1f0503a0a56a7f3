"""``synform study sync``: the study is honest (it is the sim shell's loop), reproducible,
and its JSON/table/PNG come out of the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from synform.assembly.links import build_links
from synform.cli.main import cli
from synform.sim import sync_study as ss
from synform.sim.simulator import simulate


@pytest.mark.parametrize("variant", ["steps", "clock_step"])
@pytest.mark.parametrize("mode", ["syn_point", "envelope", "buffer"])
def test_a_trial_reproduces_the_sim_shell_tick_by_tick(variant, mode) -> None:
    """Driving the sync core directly gives exactly ``simulate``'s ground-truth phase."""
    raw = ss.base_scenario(["duration_s=12"])
    scn = ss.trial_scenario(raw, ss.VARIANTS[variant], ss.draw_trial(3, 1), mode)
    trace = ss.run_trial(scn)
    ticks = simulate(scn).ticks["follower"]
    phase = np.array([np.nan if k.phase_error_s is None else k.phase_error_s for k in ticks])
    assert np.allclose([k.t_true_s for k in ticks], trace.t_s, rtol=0.0, atol=1e-12)
    assert np.allclose(phase, trace.phase_s, rtol=0.0, atol=1e-12, equal_nan=True)
    # The sim checks the envelope's claim against the truth as the study does: never outside.
    violations = simulate(scn).metrics["robots"]["follower"]["envelope_bound_violations"]
    assert violations == (0 if mode == "envelope" else None)
    assert not trace.outside.any()


def test_study_json_has_the_issue_shape_and_is_reproducible() -> None:
    raw = ss.base_scenario(["duration_s=8"])
    args = (raw, 3, 11, ("steps", "violations"), ("syn_point", "envelope"))
    res = ss.run_study(*args)
    assert json.dumps(res) == json.dumps(ss.run_study(*args))  # same seed, same numbers
    assert json.dumps(res) != json.dumps(ss.run_study(raw, 3, 12, *args[3:]))
    assert res["theory_syn_point_mean_s"] == pytest.approx(0.1 * 11**2)
    assert res["headline_variant"] == "steps"
    assert res["modes"] == res["variants"]["steps"]["modes"]
    for v in res["variants"].values():
        for mode, m in v["modes"].items():
            for key in ("median_sync_s", "p90_sync_s", "never_fraction", "phase_error_ms_p50"):
                assert key in m
            assert len(m["sync_times_s"]) == 3
            assert ("median_lock_s" in m) is (mode == "envelope")
            assert ("envelope_bound_violations" in m) is (mode == "envelope")
    env = res["variants"]["steps"]["modes"]["envelope"]
    assert env["never_fraction"] == 0.0 and env["median_sync_s"] < 4.0


def test_violation_variant_puts_its_fraction_beyond_the_bound() -> None:
    raw = ss.base_scenario([])
    tr = ss.draw_trial(0, 0)
    scn = ss.trial_scenario(raw, ss.VARIANTS["violations"], tr, "envelope")
    link = next(iter(build_links(scn, scn.seed).values()))
    delays = [link.transmit(0.0, b"")[0][0] for _ in range(20_000)]
    beyond = np.mean(np.asarray(delays) > scn.network.dmax_s)
    assert beyond == pytest.approx(ss.VIOLATION_FRACTION, abs=0.003)
    assert max(delays) <= 2 * scn.network.dmax_s - scn.network.dmin_s + 1e-9


def test_cli_study_sync_writes_table_json_and_png(tmp_path) -> None:
    out, png = tmp_path / "sync.json", tmp_path / "sync.png"
    args = ["study", "sync", "--trials", "2", "--variant", "steps", "--variant", "continuous"]
    args += ["--set", "duration_s=6", "--json", str(out), "--png", str(png), "--quiet"]
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 0, res.output
    assert "sync study" in res.output and "envelope" in res.output
    data = json.loads(out.read_text())
    assert set(data["variants"]) == {"steps", "continuous"}
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    ("override", "field"),
    [("network.dmax_s=-1", "network.dmax_s"), ("sync.max_drift_ppm=x", "sync.max_drift_ppm")],
)
def test_cli_bad_override_is_one_line_and_exit_2(override, field) -> None:
    res = CliRunner().invoke(cli, ["study", "sync", "--trials", "1", "--set", override])
    assert res.exit_code == 2
    assert field in res.output and "Traceback" not in res.output
