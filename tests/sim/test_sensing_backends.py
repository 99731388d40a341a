"""Sensing profiles inside both simulated backends: 'ideal' is the previous behaviour exactly, a scan taken
while turning is the analytic per-beam-pose scan (and the shared deskew undoes it), drawn pillar radii
reach the lidar, and the kinematic and PyBullet backends draw the same errors from the same model."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest
from scipy import stats

from navgym.constants import HALF_TRACK_M, SCAN_OFFSET_X_M, TICK_TO_RAD, WHEEL_RADIUS_M
from navgym.robot.backend import RobotBackend, Twist
from navgym.robot.sensing import LidarErrors, SensingProfile
from navgym.robot.sensor_models import EncoderModel, LidarConfig, OdometryNoiseConfig, lidar_measure
from navgym.sim.factory import make_backend
from navgym.sim.kinematic import KinematicBackend, clamp_command
from navgym.slam import deskew
from navgym.slam.motion import arc_pose
from navgym.worlds import World, turtlebot3_world
from tests.envs.helpers import pybullet_skip_reason, requires_pybullet

BACKENDS = ["kinematic", pytest.param("pybullet", marks=requires_pybullet)]
START = (-2.0, -0.5, 0.0)
B = 360
ANGLES = np.arange(B) * (2 * math.pi / B)
# noise-free lidar whose only effect is the rotation (mixed pixels off, no quantisation)
SKEW_ONLY = SensingProfile(
    "skew-only",
    lidar=LidarErrors(
        0.0,
        0.0,
        precision_band_sigmas=1e12,
        dropout_prob=0.0,
        dropout_far_prob=0.0,
        mixed_jump_m=1e9,
        mixed_none_prob=0.0,
    ),
)
EXACT = LidarConfig(resolution_m=0.0)


def _beam_times(t_end: float) -> np.ndarray:
    """The oracle: LDS-01 device sample n = 359 - i is taken at t_end - T + (n + 0.5) T / 360."""
    return t_end - 0.2 + (359 - np.arange(B) + 0.5) * 0.2 / B


def _cast_from_poses(world: World, poses: np.ndarray) -> np.ndarray:
    out = np.empty(len(poses))
    for i, (x, y, th) in enumerate(poses):
        o = (x + SCAN_OFFSET_X_M * math.cos(th), y + SCAN_OFFSET_X_M * math.sin(th))
        out[i] = world.ray_cast(o, np.array([th + ANGLES[i]]), 3.5)[0]
    return out


@pytest.fixture(params=BACKENDS)
def name(request: pytest.FixtureRequest) -> str:
    return str(request.param)


def _make(name: str, **kw: object) -> RobotBackend:
    return make_backend(name, kw.pop("world", turtlebot3_world()), **kw)  # type: ignore[arg-type]


@pytest.fixture
def closing() -> Iterator[list[RobotBackend]]:
    made: list[RobotBackend] = []
    yield made
    for b in made:
        b.close()


# ------------------------------------------------------------------------------ ideal == before
def test_ideal_is_the_previous_models_with_the_previous_draws(name: str, closing: list[RobotBackend]) -> None:
    lid, odo = LidarConfig(), OdometryNoiseConfig()
    b = _make(name, lidar=lid, odometry=odo, sensing="ideal")
    closing.append(b)
    ref_rng = np.random.default_rng(11)
    enc = EncoderModel(odo)

    def angles() -> np.ndarray:
        return b.wheel_angles_rad if isinstance(b, KinematicBackend) else b.robot.wheel_angles()  # type: ignore[attr-defined]

    f = b.reset(seed=11, options={"start": START})
    np.testing.assert_array_equal(f.ticks, enc.reset(angles(), ref_rng))
    scan, valid = lidar_measure(b.true_ranges(), ref_rng, lid)  # type: ignore[attr-defined]
    np.testing.assert_array_equal(f.scan, scan)
    for cmd in [Twist(0.2, 0.8), Twist(0.1, -1.5), Twist(0.15, 0.0)] * 3:
        f = b.step(cmd, 0.2)
        np.testing.assert_array_equal(f.ticks, enc.update(angles(), ref_rng))
        scan, valid = lidar_measure(b.true_ranges(), ref_rng, lid)  # type: ignore[attr-defined]
        np.testing.assert_array_equal(f.scan, scan)
        np.testing.assert_array_equal(f.valid, valid)
    assert b.sensing_truth.profile == "ideal"  # type: ignore[attr-defined]


# ------------------------------------------------------------------------------ rotation skew
def test_kinematic_scan_while_turning_is_the_analytic_per_beam_scan(closing: list[RobotBackend]) -> None:
    w = turtlebot3_world()
    b = KinematicBackend(w, lidar=EXACT, sensing=SKEW_ONLY)
    closing.append(b)
    cmd = Twist(0.1, 1.5)
    b.reset(seed=0, options={"start": START})
    for _ in range(2):  # the wheels reach their rates within the first period
        prev = b.step(cmd, 0.2)
    f = b.step(cmd, 0.2)
    wl, wr = clamp_command(cmd.v_mps, cmd.omega_radps)
    p0 = prev.pose_true
    poses = np.array([arc_pose(*p0, wl * (t - prev.stamp_s), wr * (t - prev.stamp_s)) for t in _beam_times(f.stamp_s)])
    ref = _cast_from_poses(w, poses)
    ok = np.isfinite(ref)
    np.testing.assert_array_equal(f.valid, ok)
    np.testing.assert_allclose(f.scan[ok], ref[ok], rtol=2e-7, atol=1e-6)  # float32 of the exact ranges
    still = _cast_from_poses(w, np.broadcast_to(f.pose_true, (B, 3)))
    both = ok & np.isfinite(still)
    assert np.max(np.abs(f.scan[both] - still[both])) > 0.05  # the skew is not negligible when turning
    assert f.extras["scan_stamp_s"] == f.stamp_s


@requires_pybullet
def test_pybullet_scan_while_turning_follows_the_per_beam_poses(closing: list[RobotBackend]) -> None:
    w = turtlebot3_world()
    b = make_backend("pybullet", w, lidar=EXACT, sensing=SKEW_ONLY)
    closing.append(b)
    cmd = Twist(0.1, 1.5)
    b.reset(seed=0, options={"start": START})
    for _ in range(2):
        prev = b.step(cmd, 0.2)
    f = b.step(cmd, 0.2)
    # constant twist from the pose at the period's start to the pose at its end
    p0, p1 = prev.pose_true, f.pose_true
    dth = math.remainder(p1[2] - p0[2], 2 * math.pi)
    frac = (_beam_times(f.stamp_s) - prev.stamp_s) / 0.2
    c, s = math.cos(p0[2]), math.sin(p0[2])
    bx, by = c * (p1[0] - p0[0]) + s * (p1[1] - p0[1]), -s * (p1[0] - p0[0]) + c * (p1[1] - p0[1])
    ds = math.copysign(math.hypot(bx, by), bx) * (0.5 * dth) / math.sin(0.5 * dth)  # arc length (eq. 3.21)
    dl, dr = (ds - dth * HALF_TRACK_M) / WHEEL_RADIUS_M, (ds + dth * HALF_TRACK_M) / WHEEL_RADIUS_M  # eq. 3.19
    poses = np.array([arc_pose(*p0, fi * dl, fi * dr) for fi in frac])
    ref = _cast_from_poses(w, poses)
    ok = np.isfinite(ref) & f.valid
    err = np.abs(f.scan[ok] - ref[ok])
    assert np.median(err) < 2e-3 and np.percentile(err, 95) < 1e-2
    still = _cast_from_poses(w, np.broadcast_to(p1, (B, 3)))
    both = ok & np.isfinite(still)
    assert np.percentile(np.abs(f.scan[both] - still[both]), 95) > 3 * np.percentile(err, 95)


def test_the_shared_deskew_puts_a_turning_scan_back_on_the_walls(closing: list[RobotBackend]) -> None:
    w = turtlebot3_world()
    b = KinematicBackend(w, lidar=EXACT, sensing=SKEW_ONLY)
    closing.append(b)
    cmd = Twist(0.15, -1.2)
    b.reset(seed=0, options={"start": START})
    prev = b.step(cmd, 0.2)
    prev = b.step(cmd, 0.2)
    f = b.step(cmd, 0.2)
    wl, wr = clamp_command(cmd.v_mps, cmd.omega_radps)
    stamps = prev.stamp_s + np.linspace(0.0, 0.2, 401)  # odometry at 2 kHz over the revolution
    poses = np.array([arc_pose(*prev.pose_true, wl * (t - prev.stamp_s), wr * (t - prev.stamp_s)) for t in stamps])
    t_beam = deskew.beam_times(f.stamp_s, B, 0.2)
    pts, ok = deskew.deskew_points(f.scan, f.valid, t_beam, stamps, poses, f.stamp_s)
    ref = f.pose_true
    c, s = math.cos(ref[2]), math.sin(ref[2])
    world_pts = np.stack([ref[0] + c * pts[ok, 0] - s * pts[ok, 1], ref[1] + s * pts[ok, 0] + c * pts[ok, 1]], axis=1)
    assert ok.sum() > 200
    assert np.max(np.abs(w.clearance(world_pts))) < 2e-4  # on a surface, up to the linear pose interpolation
    raw, ok_raw = deskew.deskew_points(f.scan, f.valid, np.full(B, f.stamp_s), stamps, poses, f.stamp_s)
    raw_w = np.stack(
        [ref[0] + c * raw[ok_raw, 0] - s * raw[ok_raw, 1], ref[1] + s * raw[ok_raw, 0] + c * raw[ok_raw, 1]], 1
    )
    assert np.max(np.abs(w.clearance(raw_w))) > 0.02  # without deskew the walls are smeared


# ------------------------------------------------------------------------------ pillars
PILLARS_ONLY = SensingProfile(
    "pillars-only",
    lidar=LidarErrors(
        0.0,
        0.0,
        precision_band_sigmas=1e12,
        dropout_prob=0.0,
        dropout_far_prob=0.0,
        mixed_jump_m=1e9,
        mixed_none_prob=0.0,
        rotation_skew=False,
    ),
    pillar_radius_bound_m=0.03,
)


@pytest.mark.parametrize("pose", [(-2.0, -0.5, 0.0), (0.55, 0.55, 2.0), (-0.55, 0.6, -0.7), (1.6, -0.4, -2.5)])
def test_drawn_pillar_radii_are_what_the_lidar_sees(
    name: str, pose: tuple[float, float, float], closing: list[RobotBackend]
) -> None:
    w = turtlebot3_world()
    b = _make(name, world=w, lidar=EXACT, sensing=PILLARS_ONLY)
    closing.append(b)
    f = b.reset(seed=3, options={"start": pose})
    truth = b.sensing_truth  # type: ignore[attr-defined]
    assert np.all(np.abs(truth.pillar_radii_m - 0.15) <= 0.03) and np.ptp(truth.pillar_radii_m) > 0.01
    true_world = b.world_true  # type: ignore[attr-defined]
    np.testing.assert_array_equal(true_world.cylinders[:, 2], truth.pillar_radii_m)
    origin = b.scan_origin()[:2]  # type: ignore[attr-defined]
    ref = true_world.ray_cast(origin, f.pose_true[2] + ANGLES, 3.5)
    nominal = w.ray_cast(origin, f.pose_true[2] + ANGLES, 3.5)
    ok = np.isfinite(ref)
    np.testing.assert_array_equal(f.valid, ok)
    tol = 1e-6 if name == "kinematic" else 1.5e-3  # PyBullet: a tilted robot and a 192-gon mesh
    np.testing.assert_allclose(f.scan[ok], ref[ok], atol=tol)
    np.testing.assert_allclose(b.true_ranges()[ok], ref[ok], atol=tol)  # type: ignore[attr-defined]
    both = ok & np.isfinite(nominal)
    assert np.max(np.abs(f.scan[both] - nominal[both])) > 0.005  # and not the nominal pillars


# ------------------------------------------------------------------------------ same draws, same model
def test_same_seed_same_draws_and_both_backends_draw_alike(closing: list[RobotBackend]) -> None:
    def run(name: str, seed: int) -> tuple[dict, list]:
        b = _make(name)
        closing.append(b)
        frames = [b.reset(seed=seed, options={"start": START})]
        frames += [b.step(Twist(0.1, 0.4), 0.2) for _ in range(5)]
        return b.sensing_truth.as_dict(), frames  # type: ignore[attr-defined]

    ta, fa = run("kinematic", 7)
    tb, fb = run("kinematic", 7)
    tc, fc = run("kinematic", 8)
    assert ta == tb and ta != tc
    for x, y in zip(fa, fb, strict=True):
        np.testing.assert_array_equal(x.scan, y.scan)
        np.testing.assert_array_equal(x.ticks, y.ticks)
        assert x.imu_yaw_rate_radps == y.imu_yaw_rate_radps
    assert not np.array_equal(fa[-1].scan, fc[-1].scan)
    if pybullet_skip_reason() is not None:  # no pybullet: the cross-backend half is skipped
        return
    tp, _ = run("pybullet", 7)
    assert tp == ta  # the episode's errors are drawn first, from the same seeded stream


@requires_pybullet
def test_kinematic_and_pybullet_scans_have_the_same_error_statistics(closing: list[RobotBackend]) -> None:
    w = turtlebot3_world()
    z: dict[str, list[np.ndarray]] = {"kinematic": [], "pybullet": []}
    drops: dict[str, list[float]] = {"kinematic": [], "pybullet": []}
    for name in z:
        b = _make(name, world=w)
        closing.append(b)
        for seed in range(25):
            f = b.reset(seed=seed, options={"start": START})
            t = b.sensing_truth  # type: ignore[attr-defined]
            true = b.world_true.ray_cast(b.scan_origin()[:2], f.pose_true[2] + ANGLES, 3.5)  # type: ignore[attr-defined]
            nxt, prv = np.roll(true, -1), np.roll(true, 1)
            with np.errstate(invalid="ignore"):
                smooth = np.isfinite(true) & (np.abs(true - nxt) < 0.04) & (np.abs(true - prv) < 0.04)  # no mixed pixel
            ok = smooth & f.valid
            errors = SensingProfile.datasheet().lidar
            std = np.hypot(errors.precision_std_m(true[ok]), 0.001 / math.sqrt(12))  # type: ignore[union-attr]
            z[name].append((f.scan[ok] - (t.range_scale * true[ok] + t.range_offset_m)) / std)
            inside = smooth & (true < 2.4)
            drops[name].append(float(np.mean(~f.valid[inside])))
    zk, zp = np.concatenate(z["kinematic"]), np.concatenate(z["pybullet"])
    assert zk.size > 4000 and zp.size > 4000
    assert stats.ks_2samp(zk, zp).pvalue > 1e-3
    for zz in (zk, zp):
        assert abs(zz.mean()) < 0.1 and abs(zz.std() - 1.0) < 0.1
    assert abs(np.mean(drops["kinematic"]) - 0.02) < 0.01 and abs(np.mean(drops["pybullet"]) - 0.02) < 0.01


def test_odometry_errors_reach_the_ticks_and_the_gyro(name: str, closing: list[RobotBackend]) -> None:
    w = World("empty", (), np.zeros((0, 3)), (-50.0, -50.0, 50.0, 50.0))
    b = _make(name, world=w, sensing="harsh")
    closing.append(b)
    f = b.reset(seed=2, options={"start": (0.0, 0.0, 0.0)})
    t = b.sensing_truth  # type: ignore[attr-defined]

    def angles() -> np.ndarray:
        return b.wheel_angles_rad if isinstance(b, KinematicBackend) else b.robot.wheel_angles()  # type: ignore[attr-defined]

    a0, k0 = angles(), f.ticks.copy()
    gyro, dyaw = [], []
    prev = f
    for _ in range(40):
        f = b.step(Twist(0.2, 0.3), 0.2)
        gyro.append(f.imu_yaw_rate_radps)
        dyaw.append(math.remainder(f.pose_true[2] - prev.pose_true[2], 2 * math.pi) / 0.2)
        prev = f
    true = angles() - a0
    rep = (f.ticks - k0) * TICK_TO_RAD
    mean, half = 0.5 * (true[0] + true[1]), 0.5 * (true[1] - true[0])
    expect = np.array([mean - t.track_scale * half, mean + t.track_scale * half]) / np.array(t.wheel_radius_scale)
    slip = 0.05 / math.sqrt(40)  # harsh slip <= 5 % per 0.2 s step, independent steps
    np.testing.assert_allclose(rep / expect, 1.0, atol=4 * slip)
    assert np.max(np.abs(rep / true - 1.0)) > 0.004  # the episode's wheel/track errors are there
    bias = np.mean(np.array(gyro) - np.array(dyaw))
    assert abs(bias - t.imu_bias_radps) < 4 * 1e-3 / math.sqrt(40 * 40)


def test_profile_arguments_fail_closed(name: str) -> None:
    with pytest.raises(ValueError, match="sensing must be one of"):
        _make(name, sensing="lab")
    with pytest.raises(ValueError, match="sensing='ideal'"):
        _make(name, lidar=LidarConfig(noise="none"))  # the default profile would ignore it


def test_frames_carry_the_truth_marked_as_ground_truth(name: str, closing: list[RobotBackend]) -> None:
    b = _make(name, sensing="datasheet")
    closing.append(b)
    f = b.reset(seed=4, options={"start": START})
    assert f.extras["ground_truth_sensing"] is b.sensing_truth  # type: ignore[attr-defined]
    assert b.sensing_truth.profile == "datasheet" and b.sensing_truth.range_scale != 1.0  # type: ignore[attr-defined]
    f = b.step(Twist(0.1, 0.0), 0.2)
    assert f.extras["scan_stamp_s"] == f.stamp_s and isinstance(f.imu_yaw_rate_radps, float)
    assert f.extras["scan_period_s"] == 0.2
    ideal = _make(name, sensing="ideal")
    closing.append(ideal)
    assert ideal.reset(seed=0, options={"start": START}).extras["scan_period_s"] == 0.0


def test_a_kinematic_start_must_clear_the_drawn_pillars() -> None:
    # 0.256 m from the pillar at the origin: clear of its nominal 0.15 m radius by 0.106 m >= ROBOT_RADIUS_M
    b = KinematicBackend(turtlebot3_world(), sensing="harsh")
    outcomes = []
    for seed in range(30):
        try:
            b.reset(seed=seed, options={"start": (0.0, 0.256, 0.0)})
            outcomes.append(b.sensing_truth.pillar_radii_m[4] <= 0.151)
        except ValueError as e:
            assert "drawn radii" in str(e)
            outcomes.append(False)
            with pytest.raises(RuntimeError, match="before reset"):
                b.step(Twist(0.0, 0.0), 0.2)
    assert any(outcomes) and not all(outcomes)
