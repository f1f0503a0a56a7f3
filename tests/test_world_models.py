"""The world models produce the statistics they state (sim_world.pose_noise, motors, slip,
disturbances), seeded per robot, and a checkpointed world continues the same streams.

Every bound is derived for its sample size at 1 − 1e-4 (two-sided z = 3.89; the seeds are
fixed, so each test is deterministic anyway):

* the mean of N residuals of deviation σ: |mean − bias| ≤ z·σ·√(k/N), with k = 1 for
  white noise and k = (1 + a)/(1 − a) for a Gauss–Markov process sampled with lag-1
  correlation a (the variance of an AR(1) mean);
* the sample variance: |s²/σ² − 1| ≤ z·√(2k'/N), k' = 1 white, (1 + a²)/(1 − a²) for AR(1);
* the lag-1 autocorrelation: |r₁ − a| ≤ z·√((1 − a²)/N) (Bartlett's formula for AR(1),
  1/N for white noise);
* outliers: a binomial count, |n − Np| ≤ z·√(Np(1 − p)).
"""

from __future__ import annotations

import math

import msgpack
import numpy as np
import pytest

from synform import assembly
from synform.messages import CommandMsg, Sensed
from synform.scenario.loading import load_scenario, resolve_scenario
from synform.sim_world.checkpoint import Checkpointer, restore
from synform.sim_world.disturbances import Disturbance
from synform.sim_world.ground_truth import GroundTruth
from synform.sim_world.motors import MotorParams
from synform.sim_world.pose_noise import PoseNoiseParams
from synform.sim_world.run_spec import RobotSpec, RunSpec
from synform.sim_world.sensing import sense
from synform.sim_world.slip import SlipParams
from synform.sim_world.watchdog import Watchdog
from synform.sim_world.world import World
from synform.sim_world.world_models import RobotWorld

Z = 3.89  # two-sided, 1 − 1e-4
N = 20_000
DT = 0.1


def _world(params: RobotWorld, seed: int = 3, pose=(0.0, 0.0, 0.0)) -> World:
    return World({"r": pose, "s": (5.0, 5.0, 0.0)}, worlds={"r": params, "s": params}, seed=seed)


def _residuals(params: PoseNoiseParams, n: int = N, seed: int = 3) -> np.ndarray:
    """Measured − true of a robot at rest, at n instants δ apart: columns x, y, θ."""
    w = _world(RobotWorld(pose_noise=params), seed)
    return np.array([w.measure("r", k * DT) for k in range(n)])


def _r1(x: np.ndarray) -> float:
    x = x - x.mean()
    return float(np.dot(x[:-1], x[1:]) / np.dot(x, x))


def test_white_pose_noise_has_its_bias_deviation_and_no_correlation() -> None:
    p = PoseNoiseParams(sigma_xy_m=0.02, sigma_theta_rad=0.05, bias_x_m=0.01, bias_y_m=-0.03)
    res = _residuals(p)
    for col, sigma, bias in ((0, 0.02, 0.01), (1, 0.02, -0.03), (2, 0.05, 0.0)):
        x = res[:, col]
        assert abs(x.mean() - bias) <= Z * sigma / math.sqrt(N)
        assert abs(x.var(ddof=1) / sigma**2 - 1.0) <= Z * math.sqrt(2.0 / N)
        assert abs(_r1(x)) <= Z / math.sqrt(N)


def test_gauss_markov_pose_noise_has_its_deviation_and_time_constant() -> None:
    tau, sigma = 0.5, 0.03
    a = math.exp(-DT / tau)
    x = _residuals(PoseNoiseParams(sigma_xy_m=sigma, tau_s=tau))[:, 0]
    assert abs(x.mean()) <= Z * sigma * math.sqrt((1 + a) / (1 - a) / N)
    assert abs(x.var(ddof=1) / sigma**2 - 1.0) <= Z * math.sqrt(2 * (1 + a * a) / (1 - a * a) / N)
    assert abs(_r1(x) - a) <= Z * math.sqrt((1 - a * a) / N)


def test_outliers_come_at_their_rate_and_size() -> None:
    p_out, size = 0.05, 1.0
    res = _residuals(PoseNoiseParams(outlier_p=p_out, outlier_m=size))
    dist = np.hypot(res[:, 0], res[:, 1])
    hits = dist > 0.5
    assert np.allclose(dist[hits], size)
    assert np.all(dist[~hits] == 0.0)
    assert abs(hits.sum() - N * p_out) <= Z * math.sqrt(N * p_out * (1 - p_out))


def test_a_measurement_is_one_per_instant_and_streams_are_per_robot_and_seed() -> None:
    p = PoseNoiseParams(sigma_xy_m=0.01)
    w = _world(RobotWorld(pose_noise=p))
    assert w.measure("r", 0.3) == w.measure("r", 0.3)  # asked twice: the same pose
    a = _residuals(p, 50, seed=3)
    assert np.array_equal(a, _residuals(p, 50, seed=3))
    assert not np.array_equal(a, _residuals(p, 50, seed=4))
    other = _world(RobotWorld(pose_noise=p))
    rs = [other.measure("r", 0.1 * k) for k in range(5)]
    ss = [other.measure("s", 0.1 * k) for k in range(5)]
    assert rs != [(x - 5.0, y - 5.0, th) for x, y, th in ss]


@pytest.mark.parametrize("delay_s", [0.0, 0.2])
def test_the_motors_lag_step_response_is_first_order_after_the_delay(delay_s: float) -> None:
    tau = 0.3
    w = _world(RobotWorld(motors=MotorParams(tau_v_s=tau, tau_w_s=tau, delay_s=delay_s)))
    w.apply("r", 0.0, (1.0, 0.0))
    for t in (0.05, 0.1, 0.19, 0.3, 0.7, 1.5, 3.0):
        te = max(t - delay_s, 0.0)
        assert w.velocity_at("r", t)[0] == pytest.approx(1.0 - math.exp(-te / tau), abs=1e-12)
        # x is the integral of the velocity: te − τ(1 − e^{−te/τ})
        x_expected = te - tau * (1.0 - math.exp(-te / tau))
        assert w.pose_at("r", t)[0] == pytest.approx(x_expected, abs=1e-9)
    assert w.command("r") == (1.0, 0.0)  # what was commanded, not what the motors reached


def test_slip_perturbs_each_command_by_its_stated_fraction() -> None:
    sigma, n = 0.1, 5_000
    w = _world(RobotWorld(slip=SlipParams(sigma_v_frac=sigma)))
    factors = []
    for k in range(n):
        x0 = w.pose_at("r", k * DT)[0]
        w.apply("r", k * DT, (1.0, 0.0))
        factors.append((w.pose_at("r", (k + 1) * DT)[0] - x0) / DT)
    f = np.array(factors)
    assert abs(f.mean() - 1.0) <= Z * sigma / math.sqrt(n)
    assert abs(f.var(ddof=1) / sigma**2 - 1.0) <= Z * math.sqrt(2.0 / n)


def test_a_disturbance_drifts_a_robot_only_in_its_window_and_disc() -> None:
    gust = Disturbance(0.2, -0.1, from_s=1.0, to_s=3.0, disc=(0.0, 0.0, 1.0))
    w = _world(RobotWorld(disturbances=(gust,)))
    assert w.pose_at("r", 1.0)[:2] == (0.0, 0.0)
    x, y, _ = w.pose_at("r", 4.0)
    assert (x, y) == pytest.approx((0.4, -0.2), abs=1e-12)
    assert w.pose_at("s", 4.0)[:2] == (5.0, 5.0)  # outside the disc


def test_a_world_restored_from_its_state_continues_motion_and_streams() -> None:
    params = RobotWorld(
        pose_noise=PoseNoiseParams(sigma_xy_m=0.02, tau_s=0.4, outlier_p=0.1, outlier_m=0.5),
        motors=MotorParams(tau_v_s=0.2, tau_w_s=0.1, delay_s=0.15),
        slip=SlipParams(0.05, 0.05),
        disturbances=(Disturbance(0.1, 0.0, 0.5, 2.0),),
    )
    a = _world(params)
    for k in range(8):
        a.apply("r", k * DT, (1.0, 0.2))
        a.measure("r", k * DT)
    b = World.from_state(a.state(), {"r": params, "s": params})
    for k in range(8, 30):
        for w in (a, b):
            w.apply("r", k * DT, (0.8, -0.1))
        assert a.measure("r", k * DT) == b.measure("r", k * DT)
        assert a.velocity_at("r", k * DT + 0.05) == b.velocity_at("r", k * DT + 0.05)


def test_an_ideal_world_keeps_the_exact_arc_and_its_state_format() -> None:
    w = World({"r": (0.0, 0.0, 0.0)}, worlds={"r": RobotWorld()}, seed=1)
    w.apply("r", 0.0, (1.0, 0.5))
    assert w.pose_at("r", 1.0) == pytest.approx((2 * math.sin(0.5), 2 * (1 - math.cos(0.5)), 0.5))
    assert w.measure("r", 1.0) == w.pose_at("r", 1.0)
    assert len(w.state()["r"]) == 6


def test_the_range_sensor_places_what_it_sees_through_the_measured_pose() -> None:
    noise = RobotWorld(pose_noise=PoseNoiseParams(sigma_xy_m=0.05, sigma_theta_rad=0.1))
    robots = {
        "r": RobotSpec((0.0, 0.0, 0.3), world=noise),
        "s": RobotSpec((1.5, 0.5, 1.0), leader="r", rho_m=1.0),
    }
    spec = RunSpec("t", DT, 10.0, robots, seed=5)
    w = spec.new_world()
    w.apply("s", 0.0, (1.0, 0.0))
    (seen,) = sense(spec, w, "r", 0.5)
    true_r, true_s = w.pose_at("r", 0.5), w.pose_at("s", 0.5)
    mx, my, mth = w.measure("r", 0.5)
    # In the robot's own (believed) frame the other robot is where it truly is.
    d = mth - true_r[2]
    rel_true = np.array(true_s[:2]) - np.array(true_r[:2])
    rot = np.array([[math.cos(d), -math.sin(d)], [math.sin(d), math.cos(d)]])
    assert np.allclose(np.array([seen.x_m - mx, seen.y_m - my]), rot @ rel_true)
    assert math.hypot(seen.vx_mps, seen.vy_mps) == pytest.approx(1.0)
    assert isinstance(seen, Sensed)


def test_a_checkpointed_ground_truth_resumes_the_models_streams() -> None:
    """Through the world process's checkpoint (msgpack, as written to disk): a restored
    world measures, slips and lags exactly as one that never stopped."""
    world = (
        "world={pose_noise={sigma_xy_m=0.01, sigma_theta_rad=0.01, tau_s=0.3, outlier_p=0.05,"
        " outlier_m=0.3}, motors={tau_v_s=0.2, tau_w_s=0.2, delay_s=0.05},"
        " slip={sigma_v_frac=0.05, sigma_w_frac=0.05}}"
    )
    spec = assembly.run_spec(load_scenario(resolve_scenario("chaos_trio"), [world]))
    robots = tuple(spec.order())

    def drive(gt: GroundTruth, k0: int, k1: int) -> list:
        out = []
        for k in range(k0, k1):
            t = k * DT
            for i, rid in enumerate(robots):
                tc = t + 0.01 * (i + 1)
                assert gt.command(CommandMsg(rid, 1, k, 0.5 + 0.1 * i, 0.2, DT), tc) is None
                out.append((gt.measured(rid, t + DT), gt.world.velocity_at(rid, t + DT)))
        return out

    gt = GroundTruth(spec)
    drive(gt, 0, 20)
    chunk_fn, head = Checkpointer("s").take(gt, Watchdog(robots, DT), {})

    def wire(obj: object) -> object:
        return msgpack.unpackb(msgpack.packb(obj, use_bin_type=True), raw=False)

    back = restore(spec, wire(head), [wire(chunk_fn())], "s").gt
    assert drive(back, 20, 40) == drive(gt, 20, 40)


def test_a_pose_delivered_ahead_is_where_the_lagging_robot_will_be() -> None:

    motors = "world.motors={tau_v_s=0.3, tau_w_s=0.3, delay_s=0.05}"
    gt = GroundTruth(assembly.run_spec(load_scenario(resolve_scenario("chaos_trio"), [motors])))
    for k in range(10):
        gt.command(CommandMsg("f1", 1, k, 1.0, 0.5, DT), k * DT + 0.002)
        ahead = gt.pose_ahead("f1", (k + 1) * DT)
        v_ahead = gt.world.velocity_at("f1", (k + 1) * DT)
        assert gt.pose("f1", (k + 1) * DT) == ahead
        assert v_ahead != (1.0, 0.5) and v_ahead == gt.world.velocity_at("f1", (k + 1) * DT)
