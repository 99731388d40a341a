"""Landmark extraction on scanners other than the LDS-01 (issue 12 item 1): any LidarGeometry's beam count,
angle_min, spacing and range window; the wrap-around only where the scan covers the full circle.

Oracles: exact ray-circle intersections for the synthetic pillar, and Monte-Carlo NEES of the detections
against the covariance the extractor reports (two-sided chi-square band)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.stats import chi2

from navgym.constants import LANDMARK_RADIUS_M
from navgym.robot.description import LDS01, LidarGeometry
from navgym.slam.clustering import scan_is_closed, scan_points, silhouette_clusters_nb, validate_scan
from navgym.slam.landmarks import LandmarkConfig, extract_landmarks

R = LANDMARK_RADIUS_M
SIGMA_M = 0.005  # constant range noise of the Monte-Carlo runs
# Hokuyo URG-04LX (the 'mines' log's scanner class): 683 beams of 360/1024 deg from -120 deg, 0.02-5.6 m
HOKUYO = LidarGeometry(683, math.radians(-120.0), math.radians(360.0 / 1024.0), 0.02, 5.6)
SICK_180 = LidarGeometry(180, -math.pi / 2, math.radians(1.0), 0.0, 8.0)  # 180 beams, 1 deg, from -90 deg
LDS01_BEHIND = LidarGeometry(360, -math.pi, math.radians(1.0), 0.12, 3.5)  # its seam behind the robot
EXACT = LandmarkConfig(  # R from the fit alone: constant noise, no floors, no offset
    range_noise="constant",
    range_noise_std_m=SIGMA_M,
    range_floor_m=0.0,
    bearing_floor_rad=0.0,
    range_floor_frac=0.0,
    radius_prior_std_m=0.0,
    sensor_offset_xy=(0.0, 0.0),
)


def _pillar_scan(
    lidar: LidarGeometry, centre: np.ndarray, rng: np.random.Generator | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(ranges, valid) of ``lidar`` at the origin seeing one pillar of radius R at ``centre`` and nothing
    else (0.0 = no return); Gaussian range noise of SIGMA_M when ``rng`` is given."""
    a = lidar.angles_rad
    u = np.stack([np.cos(a), np.sin(a)], axis=1)
    b = u @ centre
    disc = b**2 - (centre @ centre - R**2)
    hit = (disc > 0) & (b > 0)
    r = np.where(hit, b - np.sqrt(np.where(hit, disc, 0.0)), 0.0)
    if rng is not None:
        r = np.where(hit, r + rng.normal(0.0, SIGMA_M, r.size), 0.0)
    return r, hit


def _z(centre: np.ndarray) -> np.ndarray:
    return np.array([np.hypot(*centre), np.arctan2(centre[1], centre[0])])


CASES = [  # (scanner, pillar centre in its frame): one inside the field of view, one next to its edge
    (SICK_180, np.array([1.2, 0.4])),
    (SICK_180, np.array([0.25, -1.5])),  # 80.5 deg right: its edge 4 beams from the first one
    (HOKUYO, np.array([2.0, -0.5])),
    (HOKUYO, np.array([-0.3, 1.0])),  # 106.7 deg left: its edge 13 beams from the last one
]


@pytest.mark.parametrize(("lidar", "centre"), CASES)
def test_a_pillar_is_found_where_it_is_by_any_scanner(lidar: LidarGeometry, centre: np.ndarray) -> None:
    r, hit = _pillar_scan(lidar, centre)
    first, last = np.flatnonzero(hit)[[0, -1]]
    assert first > 0 and last < lidar.beams - 1  # the whole pillar is inside the field of view
    (d,) = extract_landmarks(r, hit, EXACT, lidar=lidar)
    np.testing.assert_allclose(d.z, _z(centre), atol=1e-9)
    assert d.point_count == hit.sum() and d.radius_m == pytest.approx(R, abs=1e-9)
    # the bare angles give the same answer (an open scan is recognised from them too)
    (same,) = extract_landmarks(r, hit, EXACT, angles_rad=lidar.angles_rad)
    np.testing.assert_array_equal(same.z, d.z)
    np.testing.assert_array_equal(same.R, d.R)


@pytest.mark.parametrize(("lidar", "centre"), [CASES[0], CASES[2], (LDS01_BEHIND, np.array([-1.0, 0.8]))])
def test_the_reported_covariance_is_the_spread_of_the_detections(lidar: LidarGeometry, centre: np.ndarray) -> None:
    """Mean NEES of (z - z_true) under each detection's own R within the two-sided 99.9 % band of
    chi2(2M) / M: neither over- nor under-confident, and no bias beyond what R allows."""
    rng = np.random.default_rng(2026)
    z_true = _z(centre)
    nees = []
    for _ in range(400):
        r, hit = _pillar_scan(lidar, centre, rng)
        dets = extract_landmarks(r, hit, EXACT, lidar=lidar)
        assert len(dets) == 1
        e = dets[0].z - z_true
        e[1] = math.remainder(e[1], 2 * math.pi)
        nees.append(float(e @ np.linalg.solve(dets[0].R, e)))
    m = len(nees)
    lo, hi = chi2.ppf([0.0005, 0.9995], 2 * m) / m
    assert lo < np.mean(nees) < hi


def test_the_range_window_is_the_scanners() -> None:
    far = np.array([4.5, 0.8])  # beyond the LDS-01's 3.5 m, inside the Hokuyo's 5.6 m
    r, hit = _pillar_scan(HOKUYO, far)
    (d,) = extract_landmarks(r, hit, EXACT, lidar=HOKUYO)
    np.testing.assert_allclose(d.z, _z(far), atol=1e-9)
    assert extract_landmarks(r, hit, EXACT, angles_rad=HOKUYO.angles_rad) == []  # bare angles: the 3.5 m default
    assert extract_landmarks(r, hit, dataclasses.replace(EXACT, max_range_m=4.0), lidar=HOKUYO) == []
    # a reading below range_min (the Hokuyo's error codes are 0.001-0.019 m) is no point: one such beam
    # inside the pillar is a single dropped beam, not a split
    near = np.array([1.5, 0.2])
    r, hit = _pillar_scan(HOKUYO, near)
    idx = np.flatnonzero(hit)
    bad = r.copy()
    bad[idx[len(idx) // 2]] = 0.015
    (d,) = extract_landmarks(bad, hit, EXACT, lidar=HOKUYO)
    assert d.point_count == idx.size - 1
    np.testing.assert_allclose(d.z, _z(near), atol=1e-9)
    split = extract_landmarks(bad, hit, EXACT, angles_rad=HOKUYO.angles_rad)  # 0.015 m is a point here
    assert all(s.point_count < idx.size - 1 for s in split)


# ------------------------------------------------------------------------------------------ the seam
def _clusters(r: np.ndarray, hit: np.ndarray, lidar: LidarGeometry, closed: bool) -> list[np.ndarray]:
    """The silhouette clusters (beam indices) of the scan, with the closure given explicitly."""
    _r, returned, angles = validate_scan(r, hit, None, lidar=lidar)
    idx = np.flatnonzero(returned)
    pts = scan_points(r[idx], angles[idx])
    c = EXACT
    order, starts, ends = silhouette_clusters_nb(
        pts, r[idx], idx, r, returned, closed, c.cluster_threshold_m, c.cluster_threshold_per_m,
        c.max_gap_beams, c.min_points, c.silhouette_margin_m, np.full(r.size, SIGMA_M),
    )  # fmt: skip
    return [idx[order[s:e]] for s, e in zip(starts, ends, strict=True)]


def test_which_scanners_wrap_around() -> None:
    assert scan_is_closed(LDS01.angles_rad, LDS01) and scan_is_closed(LDS01_BEHIND.angles_rad, LDS01_BEHIND)
    for open_scan in (HOKUYO, SICK_180, LidarGeometry(359, 0.0, math.radians(1.0), 0.1, 4.0)):
        assert not scan_is_closed(open_scan.angles_rad, open_scan)
        assert not scan_is_closed(open_scan.angles_rad, None)  # the angles alone say the same


@pytest.mark.parametrize("lidar", [LDS01, LDS01_BEHIND])
def test_a_pillar_on_the_seam_of_a_full_circle_scan_is_one_cluster(lidar: LidarGeometry) -> None:
    seam = lidar.angle_min_rad  # beam 0 looks here and beam B-1 one step before it
    centre = 1.2 * np.array([math.cos(seam), math.sin(seam)])
    r, hit = _pillar_scan(lidar, centre)
    assert hit[0] and hit[-1]  # it really straddles the seam
    (cluster,) = _clusters(r, hit, lidar, closed=True)
    assert sorted(cluster) == list(np.flatnonzero(hit))
    (d,) = extract_landmarks(r, hit, EXACT, lidar=lidar)
    assert d.point_count == hit.sum()
    np.testing.assert_allclose(d.z[0], 1.2, atol=1e-9)
    assert abs(math.remainder(d.z[1] - seam, 2 * math.pi)) < 1e-9


def test_nothing_wraps_on_a_240_degree_scanner() -> None:
    """A Hokuyo turned so that its first beam looks straight ahead: a pillar there is cut by the end of the
    field of view. Clipped, it has no silhouette on that side and gives nothing; only a scanner that
    wraps would look at beam 682 (120 degrees away, no return) and take the clipped arc for a pillar."""
    front = dataclasses.replace(HOKUYO, angle_min_rad=0.0)
    r, hit = _pillar_scan(front, np.array([1.2, 0.0]))
    assert hit[0] and not hit[-1]  # cut at beam 0, nothing near the other end
    assert extract_landmarks(r, hit, EXACT, lidar=front) == []
    assert _clusters(r, hit, front, closed=False) == []
    (wrapped,) = _clusters(r, hit, front, closed=True)  # what a wrap-around would (wrongly) accept
    assert wrapped[0] == 0
    # a pillar fully inside the same field of view is found
    inside = 1.2 * np.array([math.cos(1.0), math.sin(1.0)])
    r, hit = _pillar_scan(front, inside)
    (d,) = extract_landmarks(r, hit, EXACT, lidar=front)
    np.testing.assert_allclose(d.z, _z(inside), atol=1e-9)


def test_bad_geometry_input_is_named() -> None:
    r, hit = _pillar_scan(SICK_180, np.array([1.0, 0.0]))
    with pytest.raises(ValueError, match="the lidar has 683 beams, got a scan of 180"):
        extract_landmarks(r, hit, lidar=HOKUYO)
    with pytest.raises(ValueError, match="angles_rad or lidar"):
        extract_landmarks(r, hit, angles_rad=SICK_180.angles_rad, lidar=SICK_180)
    with pytest.raises(ValueError, match="needs angles_rad or a lidar geometry"):
        extract_landmarks(r, hit)
    with pytest.raises(ValueError, match="max_range_m must be finite and > 0 or None"):
        LandmarkConfig(max_range_m=0.0)
