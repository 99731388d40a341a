"""Sensing profiles as pure models: each error term against its stated distribution, the scan timing
against the real driver's convention, the pose track against the exact arc."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import stats

from navgym.constants import FIRMWARE_MAX_ANGULAR_RADPS, HALF_TRACK_M, MAX_WHEEL_ACCEL_RADPS2, TICK_TO_RAD
from navgym.robot.sensing import (
    LidarErrors,
    OdometryErrors,
    SensingProfile,
    SensingTruth,
    check_compatible,
    draw_truth,
    resolve_sensing,
)
from navgym.robot.sensing_models import (
    PoseTrack,
    SimulatedSensors,
    WheelOdometry,
    beam_times,
    imu_yaw_rate,
    measure_scan,
    mixed_pixels,
)
from navgym.robot.sensor_models import LidarConfig, OdometryNoiseConfig
from navgym.slam import deskew
from navgym.slam.motion import arc_pose

NOMINAL_RADII = np.full(9, 0.15)


# ------------------------------------------------------------------------------ profiles
def test_names_resolve_and_bad_values_fail_closed() -> None:
    assert resolve_sensing("ideal").is_ideal
    assert resolve_sensing("datasheet").name == "datasheet" and not resolve_sensing("datasheet").is_ideal
    p = SensingProfile.harsh()
    assert resolve_sensing(p) is p
    with pytest.raises(ValueError, match="'lab'"):
        resolve_sensing("lab")
    with pytest.raises(ValueError, match="range_scale_bound"):
        dataclasses.replace(SensingProfile.datasheet().lidar, range_scale_bound=-0.1)  # type: ignore[type-var]
    with pytest.raises(ValueError, match="dropout_prob"):
        dataclasses.replace(SensingProfile.datasheet().lidar, dropout_prob=0.9, dropout_far_prob=0.2)  # type: ignore[type-var]
    with pytest.raises(ValueError, match="slip_std"):
        dataclasses.replace(SensingProfile.datasheet().odometry, slip_std=float("nan"))  # type: ignore[type-var]
    with pytest.raises(ValueError, match="pillar_radius_bound_m"):
        SensingProfile("x", pillar_radius_bound_m=0.2)


def test_a_noise_model_the_profile_would_ignore_is_refused() -> None:
    ds = SensingProfile.datasheet()
    check_compatible(ds, LidarConfig(), OdometryNoiseConfig())  # the defaults are fine
    check_compatible(SensingProfile.ideal(), LidarConfig(noise="none"), OdometryNoiseConfig(enabled=False))
    with pytest.raises(ValueError, match=r"lidar\.noise='none'.*sensing='ideal'"):
        check_compatible(ds, LidarConfig(noise="none"), OdometryNoiseConfig())
    with pytest.raises(ValueError, match=r"lidar\.dropout_prob"):
        check_compatible(ds, LidarConfig(dropout_prob=0.1), OdometryNoiseConfig())
    with pytest.raises(ValueError, match=r"odometry=.*sensing='ideal'"):
        check_compatible(ds, LidarConfig(), OdometryNoiseConfig(enabled=False))


# ------------------------------------------------------------------------------ per-episode draws
@pytest.mark.parametrize(
    ("name", "scale", "offset", "wheel", "track", "pillar"),
    [("datasheet", 0.01, 0.010, 0.01, 0.01, 0.005), ("harsh", 0.03, 0.015, 0.02, 0.02, 0.010)],
)
def test_episode_draws_are_uniform_in_their_bands(
    name: str, scale: float, offset: float, wheel: float, track: float, pillar: float
) -> None:
    p = resolve_sensing(name)
    draws = [draw_truth(p, np.random.default_rng(s), NOMINAL_RADII) for s in range(400)]
    cols = {
        "scale": (np.array([d.range_scale - 1.0 for d in draws]), scale),
        "offset": (np.array([d.range_offset_m for d in draws]), offset),
        "wheel": (np.array([d.wheel_radius_scale for d in draws]).ravel() - 1.0, wheel),
        "track": (np.array([d.track_scale - 1.0 for d in draws]), track),
        "pillar": (np.concatenate([d.pillar_radii_m for d in draws]) - 0.15, pillar),
        "imu": (np.array([d.imu_bias_radps for d in draws]), p.odometry.imu_bias_bound_radps),  # type: ignore[union-attr]
    }
    for key, (x, b) in cols.items():
        assert np.all(np.abs(x) <= b), key  # inside the band
        assert stats.kstest(x, stats.uniform(-b, 2 * b).cdf).pvalue > 1e-3, key  # and filling it uniformly


def test_same_seed_same_draws_and_ideal_draws_nothing() -> None:
    ds = SensingProfile.datasheet()
    a = draw_truth(ds, np.random.default_rng(5), NOMINAL_RADII)
    b = draw_truth(ds, np.random.default_rng(5), NOMINAL_RADII)
    c = draw_truth(ds, np.random.default_rng(6), NOMINAL_RADII)
    assert a.as_dict() == b.as_dict() and a.as_dict() != c.as_dict()
    rng = np.random.default_rng(5)
    ideal = draw_truth(SensingProfile.ideal(), rng, NOMINAL_RADII)
    assert rng.random() == np.random.default_rng(5).random()  # the stream is untouched
    np.testing.assert_array_equal(ideal.pillar_radii_m, NOMINAL_RADII)
    assert (ideal.range_scale, ideal.range_offset_m, ideal.track_scale) == (1.0, 0.0, 1.0)


# ------------------------------------------------------------------------------ scan timing
def test_beam_times_follow_the_real_drivers_convention() -> None:
    t = beam_times(10.0, 360)
    np.testing.assert_allclose(t, deskew.beam_times(10.0, 360, 0.2), rtol=0, atol=1e-12)
    # device sample n = 359 - i at stamp - T + (n + 0.5) T / 360: beam 359 first, beam 0 last
    assert t[359] == pytest.approx(10.0 - 0.2 + 0.5 * 0.2 / 360) and t[0] == pytest.approx(10.0 - 0.5 * 0.2 / 360)
    assert np.all(np.diff(t) < 0)


def test_pose_track_is_the_exact_arc_between_samples() -> None:
    pose0 = (0.3, -0.2, 3.0)  # the arc crosses theta = pi
    dl, dr = 0.4, 2.2  # wheel increments over one segment of 0.2 s
    x1 = arc_pose(*pose0, dl, dr)
    tr = PoseTrack()
    tr.reset(1.0, np.array(pose0))
    tr.extend(np.array([1.2]), np.array([x1]))
    f = np.linspace(0.0, 1.0, 11)
    got = tr.at(1.0 + 0.2 * f)
    ref = np.array([arc_pose(*pose0, fi * dl, fi * dr) for fi in f])
    np.testing.assert_allclose(got[:, :2], ref[:, :2], atol=1e-12)
    np.testing.assert_allclose(np.cos(got[:, 2] - ref[:, 2]), 1.0, atol=1e-12)
    # straight line and turning in place are the limits of the same formula
    for d in ((0.5, 0.5), (-0.7, 0.7)):
        tr.reset(0.0, np.zeros(3))
        tr.extend(np.array([0.2]), np.array([arc_pose(0.0, 0.0, 0.0, *d)]))
        np.testing.assert_allclose(
            tr.at(np.array([0.05]))[0], arc_pose(0.0, 0.0, 0.0, 0.25 * d[0], 0.25 * d[1]), atol=1e-12
        )
    # clamped outside the track; old samples are dropped past keep_s
    np.testing.assert_allclose(
        tr.at(np.array([-5.0, 5.0])), [[0, 0, 0], list(arc_pose(0.0, 0.0, 0.0, -0.7, 0.7))], atol=1e-12
    )
    tr.extend(np.arange(1, 20) * 0.2 + 0.2, np.zeros((19, 3)))
    assert tr.times[0] >= tr.times[-1] - tr.keep_s - 0.2


# ------------------------------------------------------------------------------ lidar
NO_MIX = {"mixed_jump_m": 100.0}


def _errors(**kw: float) -> LidarErrors:
    base = dict(
        range_scale_bound=0.01,
        range_offset_bound_m=0.01,
        precision_band_sigmas=2.0,
        dropout_prob=0.02,
        dropout_far_prob=0.1,
    )
    base.update(kw)
    return LidarErrors(**base)  # type: ignore[arg-type]


def test_scan_bias_and_precision_are_the_stated_gaussian() -> None:
    cfg = LidarConfig(resolution_m=0.0)
    e = _errors(dropout_prob=0.0, dropout_far_prob=0.0, **NO_MIX)
    truth = SensingTruth("t", range_scale=1.008, range_offset_m=-0.007)
    true = np.concatenate([np.full(180, 0.3), np.full(180, 2.0)])  # both sides of the 0.5 m switch
    rng = np.random.default_rng(0)
    z = []
    for _ in range(60):
        scan, valid = measure_scan(true, rng, cfg, e, truth)
        assert valid.all()
        expect = 1.008 * true - 0.007
        z.append((scan - expect) / e.precision_std_m(true))
    zz = np.concatenate(z)
    assert e.precision_std_m(np.array([0.3]))[0] == pytest.approx(0.005)  # +-10 mm as 2 sigma
    assert e.precision_std_m(np.array([2.0]))[0] == pytest.approx(0.035)  # +-3.5 % of 2 m as 2 sigma
    n = zz.size
    assert abs(zz.mean()) < 4.0 / math.sqrt(n)  # the bias is exactly scale * r + offset
    assert stats.chi2.ppf(1e-4, n) < float(np.sum(zz**2)) < stats.chi2.ppf(1 - 1e-4, n)


def test_dropouts_are_random_and_rise_beyond_2_5_m() -> None:
    cfg = LidarConfig()
    e = _errors(precision_band_sigmas=1e6, **NO_MIX)
    truth = SensingTruth("t")
    for r, p in ((1.0, 0.02), (2.5, 0.02), (3.0, 0.02 + 0.1 * 0.5), (3.45, 0.02 + 0.1 * 0.95)):
        rng = np.random.default_rng(1)
        n_drop = sum(int((~measure_scan(np.full(360, r), rng, cfg, e, truth)[1]).sum()) for _ in range(100))
        n = 36000
        lo, hi = stats.binom.ppf([1e-4, 1 - 1e-4], n, p)
        assert lo <= n_drop <= hi, (r, n_drop / n, p)


def test_mixed_pixels_lie_between_the_two_surfaces_or_read_none() -> None:
    e = _errors(mixed_none_prob=0.3)
    r = np.full(360, 1.0)
    r[100:120] = 2.0  # edges between beams 99|100 and 119|120
    r[200:210] = np.inf  # an edge to no surface
    u = np.zeros((3, 360))
    u[0, 99], u[1, 99], u[2, 99] = 0.2, 0.6, 0.9  # beam 99 straddles, 30 % of its sweep on the far wall
    u[0, 119], u[2, 119] = 0.7, 0.1  # beam 120 straddles and reads no return
    u[0, 199], u[2, 199] = 0.2, 0.9  # beam 199 straddles the open side: keeps its range
    u[2, [209]] = 0.9
    out = mixed_pixels(r, u, e)
    assert out[99] == pytest.approx(1.0 + 0.3 * 1.0)
    assert out[120] == np.inf
    assert out[199] == 1.0
    changed = np.flatnonzero(out != r)
    assert set(changed) == {99, 120}
    # statistically: a straddling beam is either side with p = 1/2, moved U(0, 1/2) of the gap, none w.p. 0.3
    rng = np.random.default_rng(2)
    vals = []
    for _ in range(2000):
        o = mixed_pixels(r, rng.random((3, 360)), e)
        vals.append((o[99], o[100]))
    v = np.array(vals)
    near_moved = (v[:, 0] != 1.0) & np.isfinite(v[:, 0])
    far_moved = (v[:, 1] != 2.0) & np.isfinite(v[:, 1])
    none = ~np.isfinite(v).all(axis=1)
    assert not np.any(near_moved & far_moved)  # only one of the two beams straddles
    assert abs(none.mean() - 0.3) < 0.04 and abs(near_moved.mean() - 0.35) < 0.04
    assert stats.kstest(v[near_moved, 0] - 1.0, stats.uniform(0, 0.5).cdf).pvalue > 1e-3
    assert stats.kstest(2.0 - v[far_moved, 1], stats.uniform(0, 0.5).cdf).pvalue > 1e-3


def test_measure_scan_draws_a_fixed_count_whatever_the_geometry() -> None:
    cfg, e, truth = LidarConfig(), _errors(), SensingTruth("t")
    a, b = np.random.default_rng(3), np.random.default_rng(3)
    measure_scan(np.full(360, 1.0), a, cfg, e, truth)
    edgy = np.where(np.arange(360) % 2 == 0, 0.5, np.inf)
    measure_scan(edgy, b, cfg, e, truth)
    assert a.random() == b.random()


# ------------------------------------------------------------------------------ odometry and IMU
ODO = OdometryErrors(
    wheel_radius_bound=0.01,
    track_bound=0.01,
    slip_std=0.0,
    slip_std_per_accel=0.0,
    slip_std_per_turn=0.0,
    imu_bias_bound_radps=0.001,
    imu_noise_std_radps=2e-4,
)


def test_wheel_radius_and_track_errors_are_exact_without_slip() -> None:
    truth = SensingTruth("t", wheel_radius_scale=(1.01, 0.992), track_scale=1.013)
    w = WheelOdometry(ODO)
    w.reset(np.zeros(2), truth)
    true = np.array([30.0, 50.0])  # rad
    ticks = w.update(true, 0.2, np.random.default_rng(0))
    rep = ticks * TICK_TO_RAD
    mean, half = 40.0, 10.0
    np.testing.assert_allclose(rep, [(mean - 1.013 * half) / 1.01, (mean + 1.013 * half) / 0.992], atol=TICK_TO_RAD)
    # odometry with the nominal geometry turns track_scale times the true rotation (equal wheel radii)
    w2 = WheelOdometry(ODO)
    w2.reset(np.zeros(2), SensingTruth("t", track_scale=1.013))
    d = w2.update(np.array([-20.0, 20.0]), 0.2, np.random.default_rng(0)) * TICK_TO_RAD
    assert (d[1] - d[0]) / 40.0 == pytest.approx(1.013, abs=2 * TICK_TO_RAD / 40.0)


def test_slip_grows_with_wheel_acceleration_and_turning() -> None:
    e = dataclasses.replace(ODO, slip_std=0.015, slip_std_per_accel=0.01, slip_std_per_turn=0.01)
    w = WheelOdometry(e)
    w.reset(np.zeros(2), SensingTruth("t"))
    a0 = 5.0 / 0.2 / MAX_WHEEL_ACCEL_RADPS2  # 0 -> 5 rad/s in 0.2 s
    assert w.slip_std(1.0, 1.0, 0.2) == pytest.approx((0.015 + 0.01 * a0, 0.015 + 0.01 * a0))
    w._last_rate = (-45.0, -45.0)  # a reversal far beyond the wheel's acceleration: the term is capped at 1
    assert w.slip_std(1.0, 1.0, 0.2) == pytest.approx((0.025, 0.025))
    w._last_rate = (5.0, 5.0)
    assert w.slip_std(1.0, 1.0, 0.2) == pytest.approx((0.015, 0.015))  # steady and straight: the base
    w._last_rate = (-5.0, 5.0)
    yaw = 0.033 * 10.0 / (2 * HALF_TRACK_M)
    turn = 0.01 * min(yaw / FIRMWARE_MAX_ANGULAR_RADPS, 1.0)
    assert w.slip_std(-1.0, 1.0, 0.2) == pytest.approx((0.015 + turn, 0.015 + turn))
    accel = min(1.0 / 0.2 / MAX_WHEEL_ACCEL_RADPS2, 1.0)
    w._last_rate = (4.0, 5.0)
    assert w.slip_std(1.0, 1.0, 0.2)[0] == pytest.approx(0.015 + 0.01 * accel)
    w._last_rate = (5.0, 5.0)
    assert w.slip_std(0.5, 0.5, 0.1)[0] == pytest.approx(0.015 * math.sqrt(2.0))  # per 0.2 s: drift ~ sqrt(time)
    # the realised slip has that std: 10 rad per wheel over 2 s at a steady 5 rad/s
    ratios = []
    rng = np.random.default_rng(4)
    for _ in range(3000):
        w.reset(np.zeros(2), SensingTruth("t"))
        w._last_rate = (5.0, 5.0)
        ratios.append(w.update(np.array([10.0, 10.0]), 2.0, rng) * TICK_TO_RAD / 10.0)
    r = np.array(ratios).ravel() - 1.0
    expect = 0.015 * math.sqrt(0.2 / 2.0)
    assert abs(r.std() - expect) < 0.05 * expect and abs(r.mean()) < 4 * expect / math.sqrt(r.size)


def test_imu_yaw_rate_has_its_bias_and_averaged_noise() -> None:
    truth = SensingTruth("t", imu_bias_radps=7e-4)
    rng = np.random.default_rng(5)
    x = np.array([imu_yaw_rate(0.1, 0.2, rng, ODO, truth) for _ in range(4000)]) - 0.5
    sigma = 2e-4 / math.sqrt(0.2 * 200)
    assert abs(x.mean() - 7e-4) < 4 * sigma / math.sqrt(x.size)
    assert abs(x.std() - sigma) < 0.05 * sigma
    assert imu_yaw_rate(0.1, 0.2, rng, None, truth) == pytest.approx(0.5)  # ideal: the true rate


def test_simulated_sensors_ideal_uses_the_old_models_in_the_old_order() -> None:
    from navgym.robot.sensor_models import EncoderModel, lidar_measure

    lid, odo = LidarConfig(), OdometryNoiseConfig()
    s = SimulatedSensors("ideal", lid, odo)
    a, b = np.random.default_rng(9), np.random.default_rng(9)
    t0 = s.reset(a, NOMINAL_RADII, 0.0, np.zeros(3), np.zeros(2))
    enc = EncoderModel(odo)
    np.testing.assert_array_equal(t0, enc.reset(np.zeros(2), b))
    true = np.linspace(0.2, 3.4, 360)
    for k in range(1, 4):
        ticks, _ = s.step_odometry(np.array([k * 1.0, k * 1.3]), 0.1, 0.2, a)
        np.testing.assert_array_equal(ticks, enc.update(np.array([k * 1.0, k * 1.3]), b))
        sa, va = s.scan(true, a)
        sb, vb = lidar_measure(true, b, lid)
        np.testing.assert_array_equal(sa, sb)
        np.testing.assert_array_equal(va, vb)
    assert s.beam_poses(1.0) is None
