"""SlamPipeline, SlamSettings, landmark management and the lost flag; the one statistics module.

Math is checked against independent formulas: the landmark-pair Mahalanobis test against the full
H P H^T product, a merge against the information-weighted fusion of two independent Gaussians,
marginalisation against sub-blocks, NEES against e^T P^-1 e and its chi-square law.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats as sps

from navgym.robot.backend import SensorFrame, Twist
from navgym.robot.sensing import SensingProfile
from navgym.robot.sensor_models import LidarConfig, OdometryNoiseConfig, lds01_range_std_m
from navgym.slam.ekf import EKFSLAM, EKFConfig, UpdateStats
from navgym.slam.landmark_book import LandmarkBook, LostMonitor, relocalise
from navgym.slam.landmarks import LandmarkConfig
from navgym.slam.motion import MotionNoiseConfig
from navgym.slam.pipeline import SlamPipeline
from navgym.slam.settings import SlamSettings, nominal_motion_noise
from navgym.slam.stats import RANK_TOL, chi2_band, is_rank_deficient, nees, pose_nees
from navgym.slam.types import Detection
from tests.slam.synthetic import GRID_3X3, SyntheticRobot, wheel_increments


def _det(pose: np.ndarray, xy: tuple[float, float], sigma: float = 0.02) -> Detection:
    d = np.asarray(xy) - pose[:2]
    z = np.array([math.hypot(*d), math.atan2(d[1], d[0]) - pose[2]])
    return Detection(z, np.diag([sigma**2, sigma**2]))


# ------------------------------------------------------------------------------ statistics
def test_nees_is_the_quadratic_form_and_chi2_distributed() -> None:
    rng = np.random.default_rng(0)
    a = rng.normal(size=(3, 3))
    cov = a @ a.T + 0.1 * np.eye(3)
    e = rng.normal(size=3)
    assert np.isclose(float(nees(e, cov, angle_index=None)), e @ np.linalg.solve(cov, e))
    errs = rng.multivariate_normal(np.zeros(3), cov, size=3000)
    v = nees(errs, cov, angle_index=None)  # one covariance broadcast over many errors
    assert v.shape == (3000,)
    assert sps.kstest(v, sps.chi2(3).cdf).pvalue > 0.01
    lo, hi = chi2_band(3, 3000)
    assert lo < v.mean() < hi


def test_one_convention_for_a_singular_covariance() -> None:
    """Rank-deficient (smallest eigenvalue <= RANK_TOL x largest) gives NaN, everywhere the same."""
    p = np.diag([1.0, 1.0, 0.5 * RANK_TOL])
    assert bool(is_rank_deficient(p)) and np.isnan(nees(np.ones(3), p))
    ok = np.diag([1.0, 1.0, 2.0 * RANK_TOL])
    assert not bool(is_rank_deficient(ok)) and np.isfinite(nees(np.ones(3), ok))
    assert np.isnan(pose_nees(np.zeros(3), np.zeros(3), np.zeros((3, 3))))
    # the heading error is wrapped: 2 pi + 0.1 counts as 0.1
    assert np.isclose(float(pose_nees(np.array([0, 0, 2 * np.pi + 0.1]), np.zeros(3), np.eye(3) * 0.01)), 1.0)


def test_eval_metrics_uses_the_same_functions() -> None:
    from navgym.eval import metrics
    from navgym.slam import stats

    assert metrics.nees is stats.nees and metrics.chi2_band is stats.chi2_band and metrics.ate is stats.ate
    assert metrics.RANK_TOL == stats.RANK_TOL


# ------------------------------------------------------------------------------ the LDS-01 model, once
def test_detector_and_simulator_share_the_lds01_switch_at_half_a_metre() -> None:
    cfg = LandmarkConfig()
    near, far = np.array([0.3, 0.49]), np.array([0.5, 2.0])
    np.testing.assert_allclose(cfg.range_std_m(near), 0.010 / cfg.range_band_sigmas)
    np.testing.assert_allclose(cfg.range_std_m(far), 0.035 * far / cfg.range_band_sigmas)
    sim = LidarConfig()  # the ideal simulator's reading: the band as 3 sigma, same switch
    np.testing.assert_allclose(sim.noise_std(np.r_[near, far]), lds01_range_std_m(np.r_[near, far], 3.0))
    assert float(sim.noise_std(np.array([0.49]))[0]) == pytest.approx(0.010 / 3)


# ------------------------------------------------------------------------------ EKF landmark operations
def _two_landmark_filter() -> EKFSLAM:
    """Known pose (zero covariance): the landmarks are independent of the pose and of each other."""
    slam = EKFSLAM((0.0, 0.0, 0.3), EKFConfig())
    pose = slam.pose
    slam.update_known([_det(pose, (1.0, 0.2), 0.03), _det(pose, (1.05, 0.18), 0.02)], [0, 1])
    return slam


def test_landmark_pair_d2_matches_the_full_jacobian_form() -> None:
    slam = _two_landmark_filter()
    slam.predict_wheels(np.array([0.3, 0.35]))  # correlate them through the pose
    slam.update_known([_det(slam.pose, (1.0, 0.2))], [0])
    x, P = slam.mean, slam.cov
    H = np.zeros((2, x.size))
    H[:, 3:5], H[:, 5:7] = np.eye(2), -np.eye(2)
    d = H @ x
    expect = d @ np.linalg.solve(H @ P @ H.T, d)
    assert np.isclose(slam.landmark_pair_d2(0, 1), expect, rtol=1e-10)
    with pytest.raises(ValueError, match="landmark index"):
        slam.landmark_pair_d2(0, 2)


def test_merge_is_the_information_weighted_fusion() -> None:
    slam = _two_landmark_filter()
    m, c = slam.landmarks, slam.landmark_covs
    assert np.allclose(slam.cov[3:5, 5:7], 0.0)  # independent: the oracle below is exact
    i1, i2 = np.linalg.inv(c[0]), np.linalg.inv(c[1])
    fused_cov = np.linalg.inv(i1 + i2)
    fused = fused_cov @ (i1 @ m[0] + i2 @ m[1])
    slam.merge_landmarks(0, 1)
    assert slam.n_landmarks == 1
    np.testing.assert_allclose(slam.landmarks[0], fused, atol=1e-12)
    np.testing.assert_allclose(slam.landmark_covs[0], fused_cov, atol=1e-15)
    np.testing.assert_allclose(slam.pose, [0.0, 0.0, 0.3])


def test_remove_landmarks_is_marginalisation() -> None:
    slam = EKFSLAM((0.0, 0.0, 0.0), EKFConfig(), np.eye(3) * 1e-4)
    pose = slam.pose
    slam.update_known([_det(pose, p) for p in ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.5))], [10, 11, 12])
    x, P = slam.mean, slam.cov
    slam.remove_landmarks([1])
    keep = [0, 1, 2, 3, 4, 7, 8]
    np.testing.assert_array_equal(slam.mean, x[keep])
    np.testing.assert_array_equal(slam.cov, P[np.ix_(keep, keep)])
    assert slam.known_ids == {10: 0, 12: 1}


def test_new_allowed_false_forbids_a_landmark() -> None:
    slam = EKFSLAM((0.0, 0.0, 0.0))
    st = slam.update([_det(slam.pose, (1.0, 0.0)), _det(slam.pose, (0.0, 1.5))], new_allowed=[True, False])
    assert st.new == 1 and st.rejected == 1 and slam.n_landmarks == 1


# ------------------------------------------------------------------------------ landmark management
def test_synthetic_duplicate_is_merged_and_distinct_pillars_are_not() -> None:
    settings = SlamSettings()
    slam = EKFSLAM((0.0, 0.0, 0.0), EKFConfig(), np.eye(3) * 1e-6)
    book = LandmarkBook(settings)
    pose = slam.pose
    st = slam.update_known([_det(pose, (1.0, 0.0)), _det(pose, (1.01, 0.005)), _det(pose, (0.0, 1.1))], [0, 1, 2])
    book.record(st, 0)
    merged, pruned = book.maintain(slam)
    assert (merged, pruned) == (1, 0) and slam.n_landmarks == 2  # the duplicate of (1, 0) is gone
    assert np.linalg.norm(slam.landmarks - np.array([[1.0, 0.0], [0.0, 1.1]]), axis=1).max() < 0.02
    assert book.hits.tolist() == [2, 1]  # hits add up on merge


def test_tentative_landmarks_confirm_after_repeated_hits_or_are_pruned() -> None:
    settings = SlamSettings(confirm_hits=3, tentative_max_age_steps=4)
    slam = EKFSLAM((0.0, 0.0, 0.0), EKFConfig(), np.eye(3) * 1e-6)
    book = LandmarkBook(settings)
    pruned_at = []
    for k in range(7):
        dets = [_det(slam.pose, (1.0, 0.0))] + ([_det(slam.pose, (0.0, 1.5))] if k == 0 else [])
        n_before = slam.n_landmarks
        book.record(slam.update(dets), n_before)
        _, pruned = book.maintain(slam)
        pruned_at.append(pruned)
        assert bool(book.confirmed[0]) == (k >= 2)  # the third detection confirms it
    # the one-off detection (born in frame 0) is pruned once more than 4 frames have passed, never earlier
    assert pruned_at == [0, 0, 0, 0, 1, 0, 0]
    assert slam.n_landmarks == 1 and book.confirmed.tolist() == [True]


def test_lost_monitor_nis_and_no_update_and_recovery() -> None:
    s = SlamSettings(lost_nis_window=5, lost_after_steps=10, relocalise_steps=2)
    mon = LostMonitor(s)
    expect_hi = sps.chi2.ppf(s.lost_nis_prob, 10) / 5
    assert np.isclose(mon.nis_threshold, expect_hi)
    for _ in range(4):
        assert not mon.observe([2.0], True, gate_d2=9.21)
    assert mon.observe([expect_hi * 5], True, gate_d2=9.21)  # the window mean jumps above the band
    assert mon.lost and mon.reason == "nis" and mon.fixed  # still localising: no search
    assert not mon.observe([1.0], True, gate_d2=9.21) and mon.lost
    mon.observe([1.0], True, gate_d2=9.21)
    assert not mon.lost  # two consistent localising frames
    for _ in range(20):  # no map: nothing to re-localise against, never "lost" for want of updates
        assert not mon.observe([], False, gate_d2=9.21, has_map=False)
    mon.steps_since_localised = 0
    for k in range(10):
        raised = mon.observe([], False, gate_d2=9.21)
        assert raised == (k == 9)
    assert mon.reason == "no_update" and not mon.fixed  # the pose is unknown: search
    for _ in range(3):
        mon.observe([1.0], True, gate_d2=9.21)
    assert mon.lost  # consistent-looking corrections do not clear it before a re-localisation
    mon.fixed = True  # the pipeline applied a re-localisation
    mon.observe([1.0], True, gate_d2=9.21)
    mon.observe([1.0], True, gate_d2=9.21)
    assert not mon.lost


def _dets_from(pose: np.ndarray, pts: np.ndarray) -> list[Detection]:
    return [_det(pose, (float(x), float(y)), 0.01) for x, y in pts]


def test_relocalise_recovers_the_pose_and_refuses_ambiguity() -> None:
    grid = np.array([(x, y) for x in (-1.1, 0.0, 1.1) for y in (-1.1, 0.0, 1.1)])
    true = np.array([0.5, -0.4, 0.6])
    dets = _dets_from(true, grid[[0, 4, 5, 8]])
    guess = true + np.array([0.35, -0.3, 0.25])  # 0.46 m and 14 degrees off
    cov = np.diag([0.3**2, 0.3**2, 0.15**2])
    np.testing.assert_allclose(relocalise(guess, cov, dets, grid), true, atol=1e-9)
    assert relocalise(guess, cov, dets[:2], grid) is None  # two detections: fewer than 3 inliers
    assert relocalise(guess, np.diag([1e-4, 1e-4, 1e-4]), dets, grid) is None  # the estimate rules it out
    row = np.array([(x, 0.0) for x in range(6)], dtype=float)  # a periodic row: shifts by 1 m fit as well
    row_dets = _dets_from(np.array([2.0, -0.5, 0.0]), row[1:4])
    assert relocalise(np.array([2.2, -0.5, 0.0]), np.diag([4.0, 4.0, 0.1]), row_dets, row) is None


# ------------------------------------------------------------------------------ settings
def test_settings_round_trip_through_json_and_reject_unknown_fields() -> None:
    s = SlamSettings.from_mapping(grid_margin_m=1.0, landmark_config={"range_floor_m": 0.003}, noise_model="oracle")
    d = json.loads(json.dumps(s.to_dict()))
    assert SlamSettings.from_mapping(d) == s
    assert s.landmark_config is not None and s.landmark_config.range_floor_m == 0.003
    with pytest.raises(ValueError, match="grid_margin"):
        SlamSettings.from_mapping(grid_margn_m=1.0)
    with pytest.raises(ValueError, match="noise_model"):
        SlamSettings(noise_model="truth")
    with pytest.raises(ValueError, match="range_floorr_m"):
        SlamSettings(landmark_config={"range_floorr_m": 0.0})
    assert SlamSettings().scan_match == "auto"
    assert SlamSettings(scan_match=True).scan_match == "on" and SlamSettings(scan_match=False).scan_match == "off"
    with pytest.raises(ValueError, match=r"scan_match.*'always'"):
        SlamSettings(scan_match="always")


def test_nominal_never_reads_the_simulator_and_oracle_matches_it() -> None:
    harsh = SensingProfile.harsh()
    odo = OdometryNoiseConfig(wheel_scale_std=0.02, slip_std=0.1)
    nominal = SlamSettings().resolve(odo, LidarConfig(noise="gaussian"), harsh)
    assert nominal == SlamSettings().resolve()  # whatever the simulator says
    assert nominal[0].motion_noise == nominal_motion_noise()
    ekf, lm = SlamSettings(noise_model="oracle").resolve(odo, LidarConfig(noise="gaussian"), "ideal")
    assert ekf.motion_noise.wheel_noise_frac == 0.1 and lm.range_noise == "constant"
    ekf, lm = SlamSettings(noise_model="oracle").resolve(odo, LidarConfig(), harsh)
    assert lm.range_band_sigmas == harsh.lidar.precision_band_sigmas  # type: ignore[union-attr]
    assert np.isclose(lm.radius_prior_std_m, harsh.pillar_radius_bound_m / math.sqrt(3))
    o = harsh.odometry
    assert o is not None and np.isclose(ekf.gyro_noise_density, o.imu_noise_std_radps / math.sqrt(200.0))
    assert np.isclose(ekf.gyro_bias_std, o.imu_bias_bound_radps / math.sqrt(3))
    assert nominal[0].gyro_bias_std != ekf.gyro_bias_std  # nominal: one LSB, not the harsh profile's three
    ekf, _ = SlamSettings(noise_model="oracle").resolve(odo, LidarConfig(), "ideal")
    assert ekf.gyro_noise_density == 0.0  # an exact gyro is not fused
    with pytest.raises(ValueError, match="oracle"):
        SlamSettings(noise_model="oracle").resolve()


# ------------------------------------------------------------------------------ the pipeline without gym
def _skewed_frames(n: int, seed: int = 0) -> list[SensorFrame]:
    from navgym.sim.kinematic import KinematicBackend
    from navgym.worlds import turtlebot3_world

    b = KinematicBackend(turtlebot3_world(), sensing="datasheet")
    out = [b.reset(seed=seed, options={"start": (-2.0, -0.5, 0.0)})]
    for k in range(n):
        out.append(b.step(Twist(0.15, 0.4 * math.sin(0.1 * k)), 0.2))
    b.close()
    return out


def test_deskew_removes_the_rotating_scan_skew() -> None:
    """Datasheet sensing (each beam at its own time over the revolution): with de-skew the estimate stays
    within 2 cm on this drive; the same frames without it drift several times more. The filter is fixed
    here (white-noise R with range floors, no consider parameters) so that the test measures the de-skew;
    with the default consider filter the same drive gives 0.024 m with and 0.040 m without de-skew, and
    heading errors of 0.012 and 0.062 rad."""
    frames = _skewed_frames(120)
    fixed = {"ekf_config": EKFConfig(motion_noise=nominal_motion_noise()), "landmark_config": LandmarkConfig()}
    worst = {}
    for mode in ("on", "off"):
        pipe = SlamPipeline(SlamSettings(deskew=mode, scan_match="off", **fixed))
        pipe.reset(frames[0], (-2.0, -0.5, 0.0), bounds=(-2.5, -2.5, 2.5, 2.5))
        worst[mode] = max(np.hypot(*(pipe.step(f).pose[:2] - f.pose_true[:2])) for f in frames[1:])  # type: ignore[index]
    assert worst["on"] < 0.02 and worst["off"] > 3 * worst["on"], worst


def _frames(n: int, seed: int = 0) -> list[SensorFrame]:
    from navgym.sim.kinematic import KinematicBackend
    from navgym.worlds import turtlebot3_world

    b = KinematicBackend(turtlebot3_world(), sensing="ideal")
    out = [b.reset(seed=seed, options={"start": (-2.0, -0.5, 0.0)})]
    for k in range(n):
        out.append(b.step(Twist(0.15, 0.4 * math.sin(0.1 * k)), 0.2))
    b.close()
    return out


def test_pipeline_replays_frames_and_tracks_the_truth() -> None:
    frames = _frames(120)
    pipe = SlamPipeline(SlamSettings(deskew="off"))  # "ideal" frames: every beam cast at the frame's end
    est = pipe.reset(frames[0], (-2.0, -0.5, 0.0), bounds=(-2.5, -2.5, 2.5, 2.5))
    assert est.sources == () and est.n_tentative == est.stats.new > 0 and est.n_confirmed == 0
    err, nees_v = [], []
    for f in frames[1:]:
        est = pipe.step(f)
        assert est.sources[0] == "odometry"
        err.append(np.hypot(*(est.pose[:2] - f.pose_true[:2])))  # type: ignore[index]
        nees_v.append(float(pose_nees(f.pose_true, est.pose, est.pose_cov)))  # type: ignore[arg-type]
    assert "landmarks" in est.sources and not est.lost
    assert max(err) < 0.05 and np.nanmean(nees_v) < 3 * 3.0
    assert len(pipe.landmarks) == est.n_confirmed >= 4
    assert pipe.grid.observed.any()
    d = np.linalg.norm(pipe.landmarks[:, None] - GRID_3X3[None], axis=2).min(axis=1)
    assert d.max() < 0.05  # every confirmed landmark is a true pillar centre


def test_blackout_raises_lost_and_reobservation_does_not_duplicate() -> None:
    """Scans blanked for a long stretch with wrong odometry: lost is raised; on re-observation no
    confirmed duplicate appears near a known pillar."""
    frames = _frames(200, seed=1)
    s = SlamSettings(lost_after_steps=30, deskew="off")
    pipe = SlamPipeline(s)
    pipe.reset(frames[0], (-2.0, -0.5, 0.0), bounds=(-2.5, -2.5, 2.5, 2.5))
    n0 = 0
    lost_seen = False
    extra = np.zeros(2, dtype=np.int64)
    for k, f in enumerate(frames[1:], start=1):
        if 40 <= k < 120:  # blackout, and the encoders overstate the left wheel by 3 %
            extra[0] += round(0.03 * float(f.ticks[0] - frames[k - 1].ticks[0]))
            f = SensorFrame(f.ticks + extra, np.zeros_like(f.scan), np.zeros_like(f.valid), f.stamp_s)
        else:
            f = SensorFrame(f.ticks + extra, f.scan, f.valid, f.stamp_s, pose_true=f.pose_true)
        est = pipe.step(f)
        if k == 39:
            n0 = est.n_confirmed
        lost_seen |= est.lost
    assert lost_seen
    d = np.linalg.norm(pipe.landmarks[:, None] - pipe.landmarks[None], axis=2) + np.eye(len(pipe.landmarks)) * 9
    assert d.min() > 0.5, "two confirmed landmarks on one pillar"
    assert est.n_confirmed >= n0


def test_synthetic_consistency_through_the_book_matches_the_plain_filter() -> None:
    """Landmark management does not change the estimate when nothing is tentative-stale or mergeable:
    the synthetic loop with exact noise gives the same state as EKFSLAM alone."""
    rng = np.random.default_rng(3)
    start = np.array([0.55, 0.0, np.pi / 2])  # a loop of radius 0.55 m around the centre pillar
    robot = SyntheticRobot(start, rng, noise=MotionNoiseConfig(), landmarks=GRID_3X3.copy())
    plain = EKFSLAM(start, EKFConfig())
    managed = EKFSLAM(start, EKFConfig())
    book = LandmarkBook(SlamSettings(tentative_max_age_steps=10_000))
    for _ in range(100):
        dphi = wheel_increments(0.1, 0.1 / 0.55, 0.2)
        robot.move(dphi)
        plain.predict_wheels(dphi)
        managed.predict_wheels(dphi)
        dets, _ = robot.observe()
        plain.update(dets)
        n0 = managed.n_landmarks
        st: UpdateStats = managed.update(dets)
        book.record(st, n0)
        book.maintain(managed)
    np.testing.assert_array_equal(plain.mean, managed.mean)


def test_scan_matching_localises_without_pillars() -> None:
    """No pillars, datasheet sensing, encoders only (the gyro off: with it 30 s of dead reckoning is
    already within 5 mm): landmarks never update the pose; scan-to-grid matching does ("scan_match" in
    the sources) and keeps the estimate well below the encoders' error."""
    from navgym.sim.kinematic import KinematicBackend
    from navgym.worlds import make_world

    b = KinematicBackend(make_world("turtlebot3_world-nopillars"), sensing="datasheet")
    frames = [b.reset(seed=4, options={"start": (-2.0, -0.5, 0.0)})]
    for k in range(150):
        frames.append(b.step(Twist(0.15, 0.5 * math.sin(0.05 * k)), 0.2))
    b.close()
    err = {}
    for sm in (False, True):
        pipe = SlamPipeline(SlamSettings(scan_match=sm, gyro="off"))
        pipe.reset(frames[0], (-2.0, -0.5, 0.0), bounds=(-2.5, -2.5, 2.5, 2.5))
        e, used = [], 0
        for f in frames[1:]:
            est = pipe.step(f)
            used += "scan_match" in est.sources
            assert "landmarks" not in est.sources
            e.append(np.hypot(*(est.pose[:2] - f.pose_true[:2])))  # type: ignore[index]
        err[sm] = float(np.sqrt(np.mean(np.square(e))))
        assert (used > 100) if sm else (used == 0)
    assert err[True] < 0.05 and err[True] < err[False] / 2, err


def test_auto_scan_match_runs_only_where_landmarks_do_not_localise() -> None:
    """ "auto" (the default): with pillars in view (>= 2 associations a step) no scan match is fused; the
    same drive with the pillars removed is localised by scan matching on most steps."""
    from navgym.sim.kinematic import KinematicBackend
    from navgym.worlds import make_world

    used = {}
    for world in ("turtlebot3_world", "turtlebot3_world-nopillars"):
        b = KinematicBackend(make_world(world), sensing="datasheet")
        pipe = SlamPipeline(SlamSettings())
        pipe.reset(b.reset(seed=4, options={"start": (-2.0, -0.5, 0.0)}), (-2.0, -0.5, 0.0), (-2.5, -2.5, 2.5, 2.5))
        n = 0
        for k in range(60):
            est = pipe.step(b.step(Twist(0.15, 0.5 * math.sin(0.05 * k)), 0.2))
            matched = "scan_match" in est.sources
            if est.n_confirmed:  # once the map has a landmark: never on top of a landmark update
                assert not (matched and est.stats.associated >= 1)
            n += matched
        b.close()
        used[world] = n
    assert used["turtlebot3_world"] < 10 and used["turtlebot3_world-nopillars"] > 40, used


def test_relocalise_without_prior_needs_a_unique_alignment() -> None:
    """Lost too long for the estimate to be a prior: on the symmetric 3 x 3 pillar grid every alignment
    has a rotated twin that explains as many detections, so none is taken (the robot stays lost); an
    asymmetric map has one, found from a guess metres and radians away."""
    true = np.array([0.3, -0.4, 0.7])
    far_guess, cov = np.array([-1.5, 1.0, -2.0]), np.diag([0.01, 0.01, 0.01])
    assert relocalise(far_guess, cov, _dets_from(true, GRID_3X3), GRID_3X3, use_prior=False) is None
    odd = np.array([[0.0, 0.0], [1.3, 0.2], [-0.4, 1.7], [0.9, -1.2]])
    hyp = relocalise(far_guess, cov, _dets_from(true, odd), odd, use_prior=False)
    assert hyp is not None
    np.testing.assert_allclose(hyp, true, atol=1e-9)
    assert relocalise(far_guess, cov, _dets_from(true, odd), odd) is None  # the prior rules it out


def test_relocalise_refuses_a_shift_that_only_a_partial_map_prefers() -> None:
    """The map lacks the x = 1.1 column; from the true pose one of three detections is of an unmapped
    pillar (2 inliers), while the pose shifted by one spacing puts all three on mapped ones (3 inliers).
    Near the true pose, that shift must not be taken."""
    grid = np.array([(x, y) for x in (-1.1, 0.0, 1.1) for y in (-1.1, 0.0, 1.1)])
    mapped = grid[grid[:, 0] < 1.0]
    true = np.array([0.45, 0.5, 0.1])
    dets = _dets_from(true, np.array([(0.0, 0.0), (0.0, 1.1), (1.1, 0.0)]))
    cov = np.diag([0.25**2, 0.25**2, 0.1**2])
    assert relocalise(true + np.array([0.05, -0.05, 0.02]), cov, dets, mapped) is None
    # with the full map the true pose explains all three and is recovered
    np.testing.assert_allclose(relocalise(true + np.array([0.05, -0.05, 0.02]), cov, dets, grid), true, atol=1e-9)
