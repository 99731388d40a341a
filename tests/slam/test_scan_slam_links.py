"""The keyframe link's covariance comes from the front-end: its relative-pose covariance in the edge's frame
(against a Monte-Carlo oracle of the edge error); along a featureless corridor it is wider along the corridor
than across it, where the stated isotropic model is round."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navgym.geometry import se2_compose, se2_inverse
from navgym.robot.description import LidarGeometry
from navgym.slam.loop_closure import LoopCloser, LoopClosureSettings
from navgym.slam.pose_graph import edge_error
from navgym.slam.scan_match import ScanMatchConfig
from navgym.slam.scan_slam import ScanSlam, ScanSlamSettings

LIDAR = LidarGeometry(360, -math.pi, math.radians(1.0), 0.05, 6.0, 0.1)


def test_link_information_is_the_edge_errors_covariance() -> None:
    """Sample the new keyframe's pose from N(pose, rel_cov) (world axes) with the old keyframe fixed: the
    sample covariance of the edge error e_ij (Grisetti et al. eq. 30) equals inv(info) minus the floors."""
    s = LoopClosureSettings(link_from_front_end=True)
    closer = LoopCloser(LIDAR, 0.0, 6.0, 0.05, ScanMatchConfig(), s)
    xi = np.array([0.3, -0.2, 0.4])
    xj = np.array([0.9, 0.5, 1.9])  # heading 1.9 rad: the rotation matters
    z = se2_compose(se2_inverse(xi), xj)
    a = np.array([[0.03, 0.0, 0.0], [0.012, 0.01, 0.0], [0.002, -0.001, 0.01]])
    rel_cov = a @ a.T
    info = closer._link_info(z, rel_cov, float(xj[2]))
    floor = np.diag([s.odo_floor_m**2, s.odo_floor_m**2, s.odo_floor_rad**2])
    rng = np.random.default_rng(0)
    e = np.array([edge_error(xi, xj + d, z) for d in rng.multivariate_normal(np.zeros(3), rel_cov, 20000)])
    np.testing.assert_allclose(np.cov(e.T), np.linalg.inv(info) - floor, atol=3e-5)
    # without the front-end's covariance (or with the option off) the stated model is used
    np.testing.assert_allclose(closer._link_info(z, None, float(xj[2])), closer._odo_info(z))
    off = LoopCloser(LIDAR, 0.0, 6.0, 0.05, ScanMatchConfig(), LoopClosureSettings(link_from_front_end=False))
    np.testing.assert_allclose(off._link_info(z, rel_cov, float(xj[2])), off._odo_info(z))


def _corridor_scan(pose: np.ndarray, half_width: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Ranges to two endless walls y = +-half_width (exact): nothing along the corridor to match on."""
    a = pose[2] + LIDAR.angles_rad
    sn = np.sin(a)
    with np.errstate(divide="ignore"):
        r = np.where(sn > 0, (half_width - pose[1]) / sn, (-half_width - pose[1]) / sn)
    ok = np.isfinite(r) & (r > 0) & (r < LIDAR.range_max_m)
    return np.where(ok, r, 0.0).astype(np.float32), ok


def _link_stds(settings: LoopClosureSettings) -> np.ndarray:
    slam = ScanSlam(LIDAR, 0.0, (-2.0, -3.0, 12.0, 3.0), ScanSlamSettings(loop_closure=settings))
    true = np.column_stack([np.linspace(0.0, 6.0, 121), np.zeros(121), np.zeros(121)])
    slam.reset(true[0], true[0])
    for i, p in enumerate(true):
        slam.step(p, *_corridor_scan(p), 0.1 * i)
    assert slam.closer is not None
    edges = [e for e in slam.closer.graph.edges if e.kind == "odometry"]
    assert len(edges) >= 10
    floor = np.diag([settings.odo_floor_m**2, settings.odo_floor_m**2, settings.odo_floor_rad**2])
    if not settings.link_from_front_end:
        floor[:] = 0.0  # the stated model has its floor inside the sigma, not added to the variance
    return np.array([np.sqrt(np.diag(np.linalg.inv(e.info) - floor)) for e in edges[3:]])  # after the map exists


def test_corridor_links_are_weak_along_the_corridor_only() -> None:
    derived = _link_stds(LoopClosureSettings(link_from_front_end=True))
    # along (x) about twice across (y): the odometry's along-track error (twice its cross-track one) grows
    # between keyframes, and the matches, which fix only y here, are no tighter than it over one 0.3 m link
    # (their covariance carries the 3 cm map floor). Measured 15 vs 7.5 mm.
    assert np.all(derived[:, 0] > 1.7 * derived[:, 1])
    stated = _link_stds(LoopClosureSettings(link_from_front_end=False))
    np.testing.assert_allclose(stated[:, 0], stated[:, 1])  # the stated model is round


def test_rel_cov_is_checked() -> None:
    closer = LoopCloser(LIDAR, 0.0, 6.0, 0.05, ScanMatchConfig())
    r, v = _corridor_scan(np.zeros(3))
    with pytest.raises(ValueError, match="rel_cov must be a finite"):
        closer.add_scan(np.zeros(3), 0.0, r, v, np.full((3, 3), np.nan))
