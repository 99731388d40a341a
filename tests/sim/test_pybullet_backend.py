"""PyBulletBackend: physics against kinematics, encoders, collisions, isolation, determinism, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navgym.constants import (
    FIRMWARE_MAX_LINEAR_MPS,
    HALF_TRACK_M,
    MAX_WHEEL_ACCEL_RADPS2,
    MAX_WHEEL_RADPS,
    TICKS_PER_REV,
    WHEEL_RADIUS_M,
)
from navgym.robot.backend import RobotBackend, SensorFrame, Twist
from navgym.robot.sensor_models import LidarConfig, OdometryNoiseConfig
from navgym.sim.backend import PyBulletBackend
from navgym.sim.robot import ramp_toward, twist_to_wheel_speeds
from navgym.worlds import stage_world, turtlebot3_world

EXACT = {"lidar": LidarConfig(noise="none"), "odometry": OdometryNoiseConfig(enabled=False), "sensing": "ideal"}
DT = 1.0 / 240.0


@pytest.fixture
def exact_backend() -> PyBulletBackend:
    b = PyBulletBackend(stage_world(), **EXACT)
    yield b
    b.close()


def _reference_pose(start: np.ndarray, target: np.ndarray, n_steps: int) -> np.ndarray:
    """Exact diff-drive pose for the commanded wheel-speed profile: setpoints ramp from rest at
    MAX_WHEEL_ACCEL_RADPS2 per physics step, each step integrated as a constant-twist arc (eq. 3.19, 3.21)."""
    x, y, th = start
    w = np.zeros(2)
    for _ in range(n_steps):
        w = ramp_toward(w, target, MAX_WHEEL_ACCEL_RADPS2 * DT)
        ds = WHEEL_RADIUS_M * (w[0] + w[1]) / 2.0 * DT  # eq. 3.19
        dth = WHEEL_RADIUS_M * (w[1] - w[0]) / (2.0 * HALF_TRACK_M) * DT
        x += ds * math.cos(th + dth / 2.0)
        y += ds * math.sin(th + dth / 2.0)
        th += dth
    return np.array([x, y, th])


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def test_is_a_robot_backend(exact_backend: PyBulletBackend) -> None:
    assert isinstance(exact_backend, RobotBackend)
    frame = exact_backend.reset(seed=0)
    assert isinstance(frame, SensorFrame)
    assert frame.ticks.dtype == np.int64 and frame.ticks.shape == (2,)
    assert frame.scan.dtype == np.float32 and frame.scan.shape == (360,)
    assert frame.stamp_s == 0.0 and not frame.collision
    np.testing.assert_allclose(frame.pose_true, stage_world().default_start, atol=1e-4)


@pytest.mark.parametrize(("v", "omega"), [(0.1, 0.3), (0.15, -0.5), (0.05, 1.0)])
def test_fixed_twist_for_10_s_follows_the_exact_arc(exact_backend: PyBulletBackend, v: float, omega: float) -> None:
    start = np.array([0.0, 0.0, 0.3])
    exact_backend.reset(seed=0, options={"start": tuple(start)})
    for _ in range(50):
        frame = exact_backend.step(Twist(v, omega), 0.2)
    assert not frame.collision
    ref = _reference_pose(start, twist_to_wheel_speeds(v, omega), 50 * 48)
    assert frame.pose_true is not None
    assert np.hypot(*(frame.pose_true[:2] - ref[:2])) < 0.03  # a few cm
    assert abs(_wrap(frame.pose_true[2] - ref[2])) < math.radians(2.0)  # a few degrees
    assert frame.stamp_s == pytest.approx(10.0)


def test_straight_run_ticks_equal_distance_over_circumference(exact_backend: PyBulletBackend) -> None:
    f0 = exact_backend.reset(seed=0, options={"start": (-1.5, 0.0, 0.0)})
    for _ in range(40):  # 8 s at 0.2 m/s: 1.6 m
        f = exact_backend.step(Twist(0.2, 0.0))
    assert f.pose_true is not None and f0.pose_true is not None
    dist = float(np.hypot(*(f.pose_true[:2] - f0.pose_true[:2])))
    expected = dist / (2 * math.pi * WHEEL_RADIUS_M) * TICKS_PER_REV
    # contact compliance under the 1 kg robot makes the rolling radius 0.1 % smaller than 0.033 m
    for t in f.ticks - f0.ticks:
        assert t == pytest.approx(expected, rel=2e-3)
    assert abs(int(f.ticks[0]) - int(f.ticks[1])) <= 0.002 * expected  # no differential slip
    assert abs(f.pose_true[1]) < 0.005 and abs(f.pose_true[2]) < math.radians(0.5)


def test_commands_clamped_and_acceleration_bounded(exact_backend: PyBulletBackend) -> None:
    exact_backend.reset(seed=0)
    exact_backend.step(Twist(1.0, 0.0), 4 * DT)  # 4 physics steps of full throttle
    rates = exact_backend.robot.wheel_rates()
    bound = 4 * MAX_WHEEL_ACCEL_RADPS2 * DT
    assert np.all(rates <= bound * 1.02) and np.all(rates > 0.5 * bound)
    exact_backend.step(Twist(1.0, 0.0), 1.0)
    np.testing.assert_allclose(exact_backend.robot.wheel_rates(), MAX_WHEEL_RADPS, rtol=5e-3)


def test_twist_to_wheel_speeds_inverts_forward_kinematics() -> None:
    for v, w in [(0.1, 0.5), (-0.05, -1.0), (0.0, 0.3), (0.2, 0.0)]:
        phi = twist_to_wheel_speeds(v, w)
        assert WHEEL_RADIUS_M * (phi[0] + phi[1]) / 2 == pytest.approx(v)  # eq. 3.19, v_bx
        assert WHEEL_RADIUS_M * (phi[1] - phi[0]) / (2 * HALF_TRACK_M) == pytest.approx(w)  # omega_b
    fast = twist_to_wheel_speeds(1.0, 10.0)  # firmware clamps, then the XL430 limit per wheel
    assert np.all(np.abs(fast) <= MAX_WHEEL_RADPS)
    assert twist_to_wheel_speeds(0.3, 0.0)[0] == pytest.approx(
        min(FIRMWARE_MAX_LINEAR_MPS / WHEEL_RADIUS_M, MAX_WHEEL_RADPS)
    )
    with pytest.raises(ValueError, match="finite"):
        twist_to_wheel_speeds(float("nan"), 0.0)


def test_collision_with_wall_is_reported_and_not_passed(exact_backend: PyBulletBackend) -> None:
    exact_backend.reset(seed=0, options={"start": (1.5, 0.0, 0.0)})  # wall face at x = 2.35
    hit = False
    for _ in range(40):
        f = exact_backend.step(Twist(0.2, 0.0))
        assert f.pose_true is not None
        assert f.pose_true[0] < 2.35 - 0.03  # the chassis front is 0.038 m ahead of base_footprint
        hit = hit or f.collision
    assert hit


def _rollout(b: PyBulletBackend, seed: int, cmds: list[Twist]) -> list[SensorFrame]:
    frames = [b.reset(seed=seed, options={"start": (0.0, 0.0, 0.0)})]
    frames += [b.step(c) for c in cmds]
    return frames


def _assert_same(a: list[SensorFrame], b: list[SensorFrame]) -> None:
    for fa, fb in zip(a, b, strict=True):
        np.testing.assert_array_equal(fa.ticks, fb.ticks)
        np.testing.assert_array_equal(fa.scan, fb.scan)
        np.testing.assert_array_equal(fa.pose_true, fb.pose_true)
        assert fa.collision == fb.collision and fa.stamp_s == fb.stamp_s


CMDS = [Twist(0.2, 0.8), Twist(0.1, -1.5), Twist(-0.05, 0.0), Twist(0.22, 2.8)] * 3


def test_same_seed_same_rollout_and_different_seed_differs() -> None:
    b = PyBulletBackend(stage_world())
    try:
        first = _rollout(b, 7, CMDS)
        b.step(Twist(0.1, 0.1))  # leave the engine in another state
        _assert_same(first, _rollout(b, 7, CMDS))
        other = _rollout(b, 8, CMDS)
        assert not np.array_equal(first[-1].scan, other[-1].scan)
    finally:
        b.close()


def test_two_backends_in_one_process_do_not_interfere() -> None:
    solo = PyBulletBackend(stage_world())
    ref = _rollout(solo, 3, CMDS)
    solo.close()
    a = PyBulletBackend(stage_world())
    b = PyBulletBackend(turtlebot3_world())
    try:
        assert a.client_id != b.client_id
        fa = [a.reset(seed=3, options={"start": (0.0, 0.0, 0.0)})]
        b.reset(seed=5)
        for c in CMDS:  # interleaved, with different commands in b
            fa.append(a.step(c))
            b.step(Twist(-c.v_mps, -c.omega_radps))
        _assert_same(ref, fa)
        b.close()
        a.step(Twist(0.1, 0.0))  # closing b leaves a running
    finally:
        a.close()
        b.close()


def test_close_is_idempotent_and_final() -> None:
    b = PyBulletBackend(stage_world())
    b.reset(seed=0)
    b.close()
    b.close()
    with pytest.raises(RuntimeError, match="closed"):
        b.step(Twist(0.0, 0.0))


@pytest.mark.parametrize("period", [0.203, 0.0, -0.2, float("nan")])
def test_bad_control_period_raises(period: float) -> None:
    with pytest.raises(ValueError, match="control_period_s"):
        PyBulletBackend(stage_world(), control_period_s=period)


def test_other_physics_rates_and_bad_durations(exact_backend: PyBulletBackend) -> None:
    b = PyBulletBackend(stage_world(), physics_hz=100.0, control_period_s=0.1)
    try:
        b.reset(seed=0)
        assert b.step(Twist(0.1, 0.0)).stamp_s == pytest.approx(0.1)
    finally:
        b.close()
    exact_backend.reset(seed=0)
    with pytest.raises(ValueError, match="integer multiple"):
        exact_backend.step(Twist(0.1, 0.0), 0.01)


def test_ground_truth_can_be_disabled(exact_backend: PyBulletBackend) -> None:
    exact_backend.set_ground_truth_enabled(False)
    assert exact_backend.reset(seed=0).pose_true is None
    assert exact_backend.step(Twist(0.1, 0.0)).pose_true is None
    exact_backend.set_ground_truth_enabled(True)
    assert exact_backend.step(Twist(0.1, 0.0)).pose_true is not None


def test_world_change_in_reset_rebuilds_the_scene(exact_backend: PyBulletBackend) -> None:
    tb3 = turtlebot3_world()
    exact_backend.reset(seed=0, options={"world": tb3, "start": (-2.0, -0.5, 0.0)})
    assert exact_backend.world is tb3
    origin = exact_backend.scan_origin()
    ref = tb3.ray_cast(origin[:2], LidarConfig().angles_rad, 3.5)
    got = exact_backend.true_ranges()
    np.testing.assert_array_equal(np.isfinite(got), np.isfinite(ref))
    ok = np.isfinite(ref)
    np.testing.assert_allclose(got[ok], ref[ok], atol=1e-3)


def test_reset_rejects_bad_options(exact_backend: PyBulletBackend) -> None:
    with pytest.raises(ValueError, match="unknown reset options"):
        exact_backend.reset(options={"goal": (0, 0)})
    with pytest.raises(ValueError, match="from an obstacle"):
        exact_backend.reset(options={"start": (1.0, 1.0, 0.0)})  # on a cylinder
    with pytest.raises(ValueError, match="finite"):
        exact_backend.reset(options={"start": (0.0, float("nan"), 0.0)})
    fresh = PyBulletBackend(stage_world())
    try:
        with pytest.raises(RuntimeError, match="reset"):
            fresh.step(Twist(0.0, 0.0))
    finally:
        fresh.close()


def test_failed_construction_disconnects_the_client(monkeypatch: pytest.MonkeyPatch) -> None:
    import pybullet as pb

    from navgym.sim import backend as backend_module

    clients: list[int] = []
    real_connect = backend_module.connect

    def spy_connect(gui: bool = False) -> object:
        client = real_connect(gui)
        clients.append(client._client)
        return client

    def failing_build_scene(*args: object, **kwargs: object) -> None:
        raise RuntimeError("simulated scene failure")

    monkeypatch.setattr(backend_module, "connect", spy_connect)
    monkeypatch.setattr(backend_module, "build_scene", failing_build_scene)
    with pytest.raises(RuntimeError, match="simulated scene failure") as excinfo:
        PyBulletBackend(stage_world())
    (cid,) = clients
    # excinfo's traceback keeps the half-built backend alive, so its __del__ has not run: __init__ disconnected
    assert excinfo.traceback and not pb.isConnected(physicsClientId=cid)
    assert pb.getConnectionInfo(physicsClientId=cid)["isConnected"] == 0
