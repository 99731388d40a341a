"""KinematicBackend: the analytic ray caster against World, the motion against the diff-drive equations,
collisions against World.clearance, sensors against the shared error models."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from navgym.constants import (
    FIRMWARE_MAX_ANGULAR_RADPS,
    FIRMWARE_MAX_LINEAR_MPS,
    HALF_TRACK_M,
    MAX_WHEEL_ACCEL_RADPS2,
    MAX_WHEEL_RADPS,
    ROBOT_RADIUS_M,
    SCAN_OFFSET_X_M,
    TICK_TO_RAD,
    WHEEL_RADIUS_M,
)
from navgym.robot.backend import Twist
from navgym.robot.sensor_models import LidarConfig, OdometryNoiseConfig
from navgym.sim.fast_raycast import FastRayCaster
from navgym.sim.kinematic import KinematicBackend
from navgym.worlds import World, make_world, stage_world, turtlebot3_world

NO_ODOM_NOISE = OdometryNoiseConfig(enabled=False)
EXACT_LIDAR = LidarConfig(noise="none", resolution_m=0.0)

WORLDS = ["turtlebot3_world", "stage", "random-3"]


def _random_points(world: World, rng: np.random.Generator, n: int) -> np.ndarray:
    lo, hi = np.array(world.bounds[:2]), np.array(world.bounds[2:])
    return rng.uniform(lo, hi, size=(n, 2))


# ------------------------------------------------------------------------------ ray caster
def test_ray_cast_equals_world_bitwise_for_segments() -> None:
    # Walls and blocks only: the same float64 formulas, so the same bits (culling removes no minimum).
    w = turtlebot3_world()
    walls = World("walls", w.polygons, np.zeros((0, 3)), w.bounds)
    caster = FastRayCaster(walls)
    rng = np.random.default_rng(0)
    for o in _random_points(walls, rng, 100):
        ang = rng.uniform(-np.pi, np.pi, size=360)
        for max_range in (0.5, 3.5, 20.0):
            np.testing.assert_array_equal(caster.ray_cast(o, ang, max_range), walls.ray_cast(o, ang, max_range))


@pytest.mark.parametrize("name", WORLDS)
def test_ray_cast_matches_world_ray_cast(name: str) -> None:
    # With cylinders the reference takes b = d . c through BLAS; the results agree to rounding.
    w = make_world(name)
    caster = FastRayCaster(w)
    rng = np.random.default_rng(1)
    for o in _random_points(w, rng, 150):  # includes origins inside obstacles
        ang = np.arange(360) * np.pi / 180 + rng.uniform(-np.pi, np.pi)
        for max_range in (1.0, 3.5, 20.0):
            ref = w.ray_cast(o, ang, max_range)
            got = caster.ray_cast(o, ang, max_range)
            np.testing.assert_array_equal(np.isfinite(got), np.isfinite(ref))
            f = np.isfinite(ref)
            np.testing.assert_allclose(got[f], ref[f], rtol=0, atol=1e-11)


@pytest.mark.parametrize("name", WORLDS)
def test_clearance_matches_world_clearance(name: str) -> None:
    w = make_world(name)
    caster = FastRayCaster(w)
    pts = _random_points(w, np.random.default_rng(2), 400)
    ref = w.clearance(pts)
    got = np.array([caster.clearance(p) for p in pts])
    assert np.any(ref < 0) and np.any(ref > 0)  # both inside and outside obstacles are exercised
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)


# ------------------------------------------------------------------------------ motion
def _backend(world: World | None = None, **kw: object) -> KinematicBackend:
    return KinematicBackend(
        world or stage_world(), lidar=kw.pop("lidar", EXACT_LIDAR), odometry=NO_ODOM_NOISE, sensing="ideal", **kw
    )  # type: ignore[arg-type]


def _wheel_rate(target: float, t: np.ndarray | float) -> np.ndarray | float:
    """Rate of a wheel starting at rest, ramping at MAX_WHEEL_ACCEL_RADPS2 to ``target``."""
    return np.sign(target) * np.minimum(MAX_WHEEL_ACCEL_RADPS2 * np.asarray(t), abs(target))


def _reference_pose(start: tuple[float, float, float], tl: float, tr: float, t_end: float) -> np.ndarray:
    """Independent integration of the body ODE x' = v cos th, y' = v sin th, th' = w (eq. 3.19)."""

    def f(t: float, s: np.ndarray) -> list[float]:
        wl, wr = _wheel_rate(tl, t), _wheel_rate(tr, t)
        v = WHEEL_RADIUS_M * (wl + wr) / 2
        w = WHEEL_RADIUS_M * (wr - wl) / (2 * HALF_TRACK_M)
        return [v * math.cos(s[2]), v * math.sin(s[2]), w]

    ramp_end = max(abs(tl), abs(tr)) / MAX_WHEEL_ACCEL_RADPS2
    sol = solve_ivp(f, (0, t_end), list(start), rtol=1e-12, atol=1e-13, max_step=ramp_end / 50)
    return sol.y[:, -1]


@pytest.mark.parametrize(("v", "w"), [(0.15, 0.0), (0.1, 0.8), (0.05, -1.5), (0.0, 2.0), (-0.1, 0.3)])
def test_motion_matches_diff_drive_ode_with_acceleration_limit(v: float, w: float) -> None:
    tl, tr = (v - HALF_TRACK_M * w) / WHEEL_RADIUS_M, (v + HALF_TRACK_M * w) / WHEEL_RADIUS_M  # eq. 3.17-3.18
    ref = _reference_pose((0.3, -0.2, 0.4), tl, tr, 2.0)
    errs = []
    for substep_s in (0.02, 0.01):
        b = _backend(substep_s=substep_s)
        b.reset(seed=0, options={"start": (0.3, -0.2, 0.4)})
        for _ in range(10):  # 2 s, from rest
            b.step(Twist(v, w), 0.2)
        got = b.pose
        assert abs(math.remainder(got[2] - ref[2], 2 * math.pi)) < 1e-9
        errs.append(float(np.hypot(*(got[:2] - ref[:2]))))
    # the only approximation is a constant twist within each integration piece while a wheel accelerates:
    # small, and second order in the piece length (halving it divides the error by ~4)
    assert errs[0] < 1e-6
    if errs[0] > 1e-10:  # turning while accelerating; otherwise both are at the reference's precision
        assert errs[1] < errs[0] / 3


def test_steady_state_follows_the_exact_arc() -> None:
    # Once the wheels are at speed the motion is the closed-form arc of eq. 3.21, step after step.
    v, w = 0.12, 0.7
    b = _backend()
    b.reset(seed=0, options={"start": (-1.0, 0.0, 0.0)})
    b.step(Twist(v, w), 0.2)  # ramp is over after 0.05 s
    x0, y0, th0 = b.pose
    for _ in range(25):
        b.step(Twist(v, w), 0.2)
    dt = 25 * 0.2
    ref = (
        x0 + v / w * (math.sin(th0 + w * dt) - math.sin(th0)),
        y0 + v / w * (-math.cos(th0 + w * dt) + math.cos(th0)),
    )
    assert np.allclose(b.pose[:2], ref, atol=1e-12)
    assert abs(math.remainder(b.pose[2] - (th0 + w * dt), 2 * math.pi)) < 1e-12


@pytest.mark.parametrize(
    ("cmd", "expect_v", "expect_w"),
    [
        # |v| above the firmware clamp: v = min(0.2108, r * MAX_WHEEL_RADPS) = r * MAX_WHEEL_RADPS
        (Twist(1.0, 0.0), min(FIRMWARE_MAX_LINEAR_MPS, WHEEL_RADIUS_M * MAX_WHEEL_RADPS), 0.0),
        # |omega| above the clamp: wheels at +-d*2.635/r = 6.39 > 6.355 rad/s, clamped per wheel
        (Twist(0.0, -10.0), 0.0, -min(FIRMWARE_MAX_ANGULAR_RADPS, WHEEL_RADIUS_M * MAX_WHEEL_RADPS / HALF_TRACK_M)),
    ],
)
def test_command_is_clamped_like_the_firmware(cmd: Twist, expect_v: float, expect_w: float) -> None:
    b = _backend()
    b.reset(seed=0, options={"start": (0.0, -1.6, 0.0)})
    b.step(cmd, 0.2)
    p0 = b.pose
    b.step(cmd, 0.2)
    p1 = b.pose
    assert np.hypot(*(p1[:2] - p0[:2])) / 0.2 == pytest.approx(abs(expect_v), abs=1e-9)
    assert math.remainder(p1[2] - p0[2], 2 * math.pi) / 0.2 == pytest.approx(expect_w, abs=1e-9)


def test_ticks_over_a_straight_run_equal_distance_over_circumference() -> None:
    b = _backend()
    f0 = b.reset(seed=0, options={"start": (-1.5, -1.6, 0.0)})
    for _ in range(10):
        f = b.step(Twist(0.2, 0.0), 0.2)
    dist = np.hypot(*(b.pose[:2] - np.array([-1.5, -1.6])))
    expect = dist / (2 * math.pi * WHEEL_RADIUS_M) * 4096
    assert np.all(np.abs((f.ticks - f0.ticks) - expect) <= 1.0)


def test_encoder_error_model_is_the_shared_one() -> None:
    # With slip noise the ticks differ from the true angle, by the EncoderModel's statistics.
    b = KinematicBackend(
        stage_world(), odometry=OdometryNoiseConfig(wheel_scale_std=0.0, slip_std=0.05), sensing="ideal"
    )
    f = b.reset(seed=4, options={"start": (-1.5, -1.6, 0.0)})
    errs = []
    for _ in range(40):
        a0 = b.wheel_angles_rad  # true wheel angles
        t0 = f.ticks
        f = b.step(Twist(0.2, 0.0), 0.2)
        true_inc = b.wheel_angles_rad - a0
        errs.append((f.ticks - t0) * TICK_TO_RAD / true_inc - 1.0)
    errs_arr = np.array(errs[2:]).ravel()  # after the ramp: increments of ~1.2 rad, tick rounding < 0.2 %
    assert abs(np.std(errs_arr) - 0.05) < 0.02
    assert abs(np.mean(errs_arr)) < 0.03


# ------------------------------------------------------------------------------ collisions
def test_collision_stops_at_contact() -> None:
    w = stage_world()  # wall inner face at x = 2.35
    b = _backend(w)
    b.reset(seed=0, options={"start": (1.9, 0.0, 0.0)})
    hit = None
    for k in range(30):
        f = b.step(Twist(0.2, 0.0), 0.2)
        assert w.clearance(b.pose[None, :2])[0] >= ROBOT_RADIUS_M - 1e-12  # never inside the robot radius
        if f.collision:
            hit = k
            break
    assert hit is not None
    assert b.pose[0] == pytest.approx(2.35 - ROBOT_RADIUS_M, abs=1e-4)
    # pushing on does not move it; backing off frees it
    f = b.step(Twist(0.2, 0.0), 0.2)
    assert f.collision and b.pose[0] == pytest.approx(2.35 - ROBOT_RADIUS_M, abs=1e-4)
    f = b.step(Twist(-0.1, 0.0), 0.2)
    assert not f.collision and b.pose[0] < 2.35 - ROBOT_RADIUS_M - 0.005


def test_start_inside_an_obstacle_is_rejected() -> None:
    b = _backend(turtlebot3_world())
    with pytest.raises(ValueError, match="obstacle"):
        b.reset(seed=0, options={"start": (0.05, 0.0, 0.0)})  # pillar at the origin


# ------------------------------------------------------------------------------ lidar
def _truth_ranges(world: World, pose: np.ndarray, cfg: LidarConfig) -> np.ndarray:
    c, s = math.cos(pose[2]), math.sin(pose[2])
    origin = pose[:2] + SCAN_OFFSET_X_M * np.array([c, s])  # pose (+) (SCAN_OFFSET_X_M, 0)
    return world.ray_cast(origin, pose[2] + cfg.angles_rad, cfg.max_range_m)


def test_exact_scan_equals_world_ray_cast_from_base_scan() -> None:
    w = turtlebot3_world()
    b = _backend(w, lidar=EXACT_LIDAR)
    for pose in [(-2.0, -0.5, 0.0), (0.55, 0.55, 2.0), (1.6, -0.4, -2.5)]:
        f = b.reset(seed=0, options={"start": pose})
        ref = _truth_ranges(w, np.array(pose), EXACT_LIDAR)
        ok = np.isfinite(ref) & (ref >= EXACT_LIDAR.min_range_m)
        np.testing.assert_array_equal(f.valid, ok)
        np.testing.assert_allclose(f.scan[ok], ref[ok], rtol=1e-6)  # float32 output
        assert np.all(f.scan[~f.valid] == 0.0)
        assert (~ok).any() and ok.any()


def test_noisy_scan_is_ground_truth_within_noise() -> None:
    w = turtlebot3_world()
    cfg = LidarConfig()  # LDS-01 datasheet noise, millimetre quantisation
    b = KinematicBackend(w, lidar=cfg, odometry=NO_ODOM_NOISE, sensing="ideal")
    z = []
    for seed in range(20):
        pose = np.array([-2.0, -0.5, 0.1 * seed])
        f = b.reset(seed=seed, options={"start": tuple(pose)})
        ref = _truth_ranges(w, pose, cfg)
        assert np.all(f.scan[~f.valid] == 0.0)
        assert not np.any(f.valid & ~np.isfinite(ref))  # beams beyond 3.5 m never return
        v = f.valid
        z.append((f.scan[v] - ref[v]) / np.hypot(cfg.noise_std(ref[v]), cfg.resolution_m / math.sqrt(12)))
    zz = np.concatenate(z)
    assert len(zz) > 2000
    assert abs(np.mean(zz)) < 0.1 and abs(np.std(zz) - 1.0) < 0.1  # standardised residuals ~ N(0, 1)


# ------------------------------------------------------------------------------ protocol details
def test_same_seed_same_frames_and_ground_truth_toggle() -> None:
    def run(seed: int) -> list:
        b = KinematicBackend(turtlebot3_world())
        frames = [b.reset(seed=seed)]
        frames += [b.step(Twist(0.1, 0.3), 0.2) for _ in range(10)]
        return frames

    a, c = run(7), run(7)
    for fa, fc in zip(a, c, strict=True):
        np.testing.assert_array_equal(fa.ticks, fc.ticks)
        np.testing.assert_array_equal(fa.scan, fc.scan)
        np.testing.assert_array_equal(fa.pose_true, fc.pose_true)
    assert not np.array_equal(run(8)[-1].scan, a[-1].scan)
    b = KinematicBackend(turtlebot3_world())
    b.set_ground_truth_enabled(False)
    assert b.reset(seed=0).pose_true is None and b.step(Twist(0.1, 0.0), 0.2).pose_true is None


def test_reset_switches_world_and_validates() -> None:
    b = KinematicBackend(turtlebot3_world())
    with pytest.raises(RuntimeError):
        b.step(Twist(0.1, 0.0), 0.2)
    f = b.reset(seed=0, options={"world": stage_world(), "start": (2.0, 2.0, 0.0)})
    assert b.world.name == "stage" and np.allclose(f.pose_true, (2.0, 2.0, 0.0))
    with pytest.raises(ValueError, match="unknown reset options"):
        b.reset(options={"goal": (0, 0)})
    with pytest.raises(ValueError, match="finite"):
        b.step(Twist(float("nan"), 0.0), 0.2)
    with pytest.raises(ValueError, match="control_period_s"):
        KinematicBackend(turtlebot3_world(), control_period_s=0.0)
