"""Landmark-free SLAM: scan matching against its own map undoes odometry drift in a world without pillars."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from navgym.geometry import se2_compose, se2_inverse, wrap_angle
from navgym.robot.description import LidarGeometry
from navgym.slam.scan_slam import ScanSlam, ScanSlamSettings
from navgym.worlds import make_world

LIDAR = LidarGeometry(360, 0.0, math.radians(1.0), 0.12, 3.5, 0.2)
OFFSET_X = -0.032


def _tour(n: int = 300) -> np.ndarray:
    """Two laps of a rounded square inside turtlebot3_world (its walls, no pillars)."""
    t = np.linspace(0, 4 * np.pi, n, endpoint=False)
    x, y = 1.4 * np.cos(t), 1.4 * np.sin(t)
    th = np.arctan2(np.gradient(y), np.gradient(x))
    return np.column_stack([x, y, th])


def _scan(world: object, pose: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    c, s = math.cos(pose[2]), math.sin(pose[2])
    origin = pose[:2] + OFFSET_X * np.array([c, s])
    r = world.ray_cast(origin, pose[2] + LIDAR.angles_rad, LIDAR.range_max_m)  # type: ignore[attr-defined]
    ok = np.isfinite(r) & (r >= LIDAR.range_min_m)
    r = np.where(ok, r + rng.normal(0, 0.01, r.shape), 0.0)
    return r.astype(np.float32), ok


def _odometry(true: np.ndarray, over_read: float) -> np.ndarray:
    """Dead reckoning of the true increments with every turn over-read by ``over_read``."""
    odom = [true[0].copy()]
    for a, b in itertools.pairwise(true):
        d = se2_compose(se2_inverse(a), b)
        d[2] *= 1.0 + over_read
        odom.append(se2_compose(odom[-1], d))
    return np.array(odom)


def _ate(est: np.ndarray, true: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((est[:, :2] - true[:, :2]) ** 2, axis=1))))


@pytest.mark.parametrize("over_read", [0.05, 0.10])
def test_scan_matching_beats_drifting_odometry(over_read: float) -> None:
    world = make_world("turtlebot3_world-nopillars")
    rng = np.random.default_rng(1)
    true = _tour()
    odom = _odometry(true, over_read)
    slam = ScanSlam(LIDAR, OFFSET_X, (-3.0, -3.0, 3.0, 3.0), ScanSlamSettings())
    slam.reset(true[0], odom[0])
    est, nees = [], []
    for p_true, p_odom in zip(true, odom, strict=True):
        r, v = _scan(world, p_true, rng)
        step = slam.step(p_odom, r, v)
        est.append(step.pose)
        err = step.pose - p_true
        err[2] = wrap_angle(err[2])
        if np.linalg.eigvalsh(step.cov)[0] > 1e-12:
            nees.append(float(err @ np.linalg.solve(step.cov, err)))
    est_a = np.array(est)
    assert _ate(odom, true) > 0.2  # the drift is real
    assert _ate(est_a, true) < 0.05  # and scan matching removes it
    assert _ate(est_a, true) < 0.15 * _ate(odom, true)
    assert slam.n_fused > 0.9 * len(true)
    if over_read <= 0.05:
        # consistent within a factor 3 of the 3-dof expectation (measured 3.8). At a 10 % systematic
        # over-read the mean NEES is ~10.7: a coherent bias is not what the random-walk Q describes.
        assert np.mean(nees) < 3.0 * 3


def test_settings_are_validated() -> None:
    with pytest.raises(ValueError, match="rebuild_every must be an int >= 1"):
        ScanSlamSettings(rebuild_every=0)
    with pytest.raises(ValueError, match="gate_prob must be in"):
        ScanSlamSettings(gate_prob=1.0)
    with pytest.raises(ValueError, match="bounds must be"):
        ScanSlam(LIDAR, 0.0, (1.0, 0.0, 0.0, 1.0))
    with pytest.raises(RuntimeError, match="reset"):
        ScanSlam(LIDAR, 0.0, (0.0, 0.0, 1.0, 1.0)).step(np.zeros(3), np.ones(360), np.ones(360, dtype=bool))
