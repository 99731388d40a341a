"""Wide-window scan-to-submap matching and loop closure (navgym.slam.submap_match / loop_closure)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navgym.robot.description import LidarGeometry
from navgym.slam.grid import GridConfig, OccupancyGrid
from navgym.slam.loop_closure import LoopClosureSettings
from navgym.slam.scan_match import MatchMap, ScanMatchConfig, match_scan, scan_points
from navgym.slam.submap_match import match_submap, pooled_grid
from navgym.worlds import make_world

LIDAR = LidarGeometry(360, 0.0, math.radians(1.0), 0.12, 3.5, 0.2)


def _scan(world: object, pose: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    r = world.ray_cast(pose[:2], pose[2] + LIDAR.angles_rad, LIDAR.range_max_m)  # type: ignore[attr-defined]
    ok = np.isfinite(r) & (r >= LIDAR.range_min_m)
    return np.where(ok, r + rng.normal(0, 0.01, r.shape), 0.0), ok


def _submap(world: object, poses: list[np.ndarray], rng: np.random.Generator) -> OccupancyGrid:
    g = OccupancyGrid(6.0, 6.0, 0.05, (-3.0, -3.0), GridConfig(max_range_m=3.5, no_return_clear_m=0.0))
    for p in poses:
        r, v = _scan(world, p, rng)
        g.update(p, r, v, LIDAR.angles_rad, (0.0, 0.0))
    return g


def test_pooled_grid_takes_the_max_of_observed_cells() -> None:
    g = OccupancyGrid(0.3, 0.2, 0.1, (0.0, 0.0))
    g.log_odds[:] = np.array([[-1.0, 2.0, -3.0], [-1.0, -1.0, 5.0]])
    g.observed[:] = np.array([[True, True, True], [True, False, False]])
    c = pooled_grid(g, 2)
    assert c.resolution_m == pytest.approx(0.2)
    assert c.log_odds.shape == (1, 2)
    np.testing.assert_allclose(c.log_odds, [[2.0, -3.0]])  # the unobserved 5.0 does not count
    np.testing.assert_array_equal(c.observed, [[True, True]])
    with pytest.raises(ValueError, match="factor must be an int >= 1"):
        pooled_grid(g, 0)


def test_submap_match_recovers_an_offset_beyond_the_front_end_window() -> None:
    world = make_world("turtlebot3_world-nopillars")
    rng = np.random.default_rng(3)
    sub = _submap(world, [np.array([0.0, 0.0, 0.0]), np.array([0.3, 0.2, 0.5]), np.array([-0.4, 0.1, -1.0])], rng)
    true = np.array([0.2, -0.3, 0.3])
    r, v = _scan(world, true, rng)
    pts = scan_points(r, v, LIDAR.angles_rad, sensor_offset_xy=(0.0, 0.0), min_range_m=0.12, max_range_m=3.5)
    offset = np.array([0.6, -0.45, math.radians(9.0)])
    prior = true + offset
    cfg = ScanMatchConfig(sigma_m=0.05, window_xy_m=0.3, window_theta_rad=math.radians(8.0))
    res = match_submap(sub, pts, prior, cfg, window_xy_m=1.0, window_theta_rad=math.radians(12.0))
    assert res.fine.ok, res.fine.reason
    assert np.hypot(*(res.fine.pose[:2] - true[:2])) < 0.03
    assert abs(res.fine.pose[2] - true[2]) < math.radians(0.7)
    # the front-end's own window cannot reach it from the same prior
    near = match_scan(MatchMap(sub, cfg), pts, prior)
    assert not near.ok or np.hypot(*(near.pose[:2] - true[:2])) > 0.2


def test_submap_match_validates_its_window() -> None:
    g = OccupancyGrid(1.0, 1.0, 0.05)
    with pytest.raises(ValueError, match="window_theta_rad"):
        match_submap(g, np.zeros((40, 2)), np.zeros(3), ScanMatchConfig(), window_xy_m=1.0, window_theta_rad=4.0)
    with pytest.raises(ValueError, match="window_xy_m"):
        match_submap(g, np.zeros((40, 2)), np.zeros(3), ScanMatchConfig(), window_xy_m=-1.0, window_theta_rad=0.1)


def test_loop_closure_settings_are_validated() -> None:
    with pytest.raises(ValueError, match="search_m must be finite and > 0"):
        LoopClosureSettings(search_m=0.0)
    with pytest.raises(ValueError, match="min_inlier_fraction"):
        LoopClosureSettings(min_inlier_fraction=1.5)
    with pytest.raises(ValueError, match="submap_size must be an int >= 1"):
        LoopClosureSettings(submap_size=0)
    with pytest.raises(ValueError, match="min_age_s"):
        LoopClosureSettings(min_age_s=-1.0)


def test_loop_closure_keeps_a_two_lap_tour_on_the_truth() -> None:
    """Two laps with every turn over-read by 10 % in a room the front-end already holds (its scan-to-map match
    sees the whole room: online ATE 2.7 cm): the second lap closes loops, and the graph's trajectory of every
    scan stays on the truth (within 1 cm of the online ATE; measured 3.0 vs 2.7 cm). Without loop closure
    there is no graph (the filter alone). The gain from closing loops shows on the real logs
    (tests/replay/test_scan_slam_real.py)."""
    from navgym.geometry import wrap_angle
    from navgym.slam.scan_slam import ScanSlam, ScanSlamSettings
    from tests.slam.test_scan_slam import LIDAR as TOUR_LIDAR
    from tests.slam.test_scan_slam import OFFSET_X, _ate, _odometry, _tour
    from tests.slam.test_scan_slam import _scan as tour_scan

    world = make_world("turtlebot3_world-nopillars")
    true = _tour()
    odom = _odometry(true, 0.10)
    out = {}
    for lc in (LoopClosureSettings(min_age_s=15.0), None):
        rng = np.random.default_rng(1)
        slam = ScanSlam(TOUR_LIDAR, OFFSET_X, (-3.0, -3.0, 3.0, 3.0), ScanSlamSettings(loop_closure=lc))
        slam.reset(true[0], odom[0])
        online = np.array(
            [
                slam.step(po, *tour_scan(world, pt, rng), 0.2 * i).pose
                for i, (pt, po) in enumerate(zip(true, odom, strict=True))
            ]
        )
        out[lc is None] = (slam, online)
    slam, online = out[False]
    assert slam.closer is not None and slam.closer.n_closures >= 1
    traj = slam.trajectory()
    assert traj is not None and traj.shape == true.shape
    assert _ate(traj, true) < 0.05
    assert np.max(np.abs(wrap_angle(traj[:, 2] - true[:, 2]))) < math.radians(3.0)
    assert _ate(traj, true) <= _ate(online, true) + 0.01
    filt, _ = out[True]
    assert filt.closer is None and filt.trajectory() is None
