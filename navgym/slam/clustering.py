"""Scan validation, polar -> Cartesian points and clustering for landmark extraction (section 4.2).

:func:`validate_scan` is shared with the occupancy-grid update. The clustering and silhouette rules
(documented in :mod:`navgym.slam.landmarks`) are numba kernels (``*_nb``);
:func:`silhouette_clusters_nb` is the one :func:`navgym.slam.landmarks.extract_landmarks` calls.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

from navgym.constants import LIDAR_BEAMS
from navgym.robot.description import LidarGeometry
from navgym.slam.types import FloatArray

__all__ = [
    "cluster_bounds_nb",
    "is_closed",
    "is_closed_nb",
    "is_silhouette_nb",
    "scan_is_closed",
    "scan_points",
    "silhouette_clusters_nb",
    "validate_scan",
]

IntArray = NDArray[np.int64]


def validate_scan(
    ranges: NDArray[np.floating] | list[float],
    valid: NDArray[np.bool_] | NDArray[np.integer] | list[bool],
    angles_rad: NDArray[np.floating] | list[float] | None,
    *,
    lidar: LidarGeometry | None = None,
) -> tuple[FloatArray, NDArray[np.bool_], FloatArray]:
    """Shape checks shared by landmark extraction and the grid update.

    Returns (ranges float64, returned mask, angles) where ``returned = valid & finite & range > 0``.
    With ``lidar`` (instead of ``angles_rad``) the angles are the scanner's (``angle_min_rad + i *
    angle_increment_rad``) and a reading outside [range_min_m, range_max_m] is no return, as
    ``sensor_msgs/LaserScan`` defines it. Raises ValueError for non-1-D or mismatched shapes, an empty
    scan, non-finite angles, a scan whose length is not ``lidar.beams``, both ``angles_rad`` and
    ``lidar``, and a scan whose length is not ``LIDAR_BEAMS`` (360) when neither is given.
    """
    r = np.asarray(ranges, dtype=np.float64)
    v = np.asarray(valid)
    if r.ndim != 1 or r.size == 0:
        raise ValueError(f"ranges must be a non-empty 1-D array, got shape {r.shape}")
    if v.shape != r.shape:
        raise ValueError(f"valid must have the shape of ranges {r.shape}, got {v.shape}")
    if v.dtype != np.bool_:
        if not (np.issubdtype(v.dtype, np.integer) or np.issubdtype(v.dtype, np.floating)):
            raise ValueError(f"valid must be bool or 0/1 integers, got dtype {v.dtype}")
        v = v != 0
    if lidar is not None:
        if angles_rad is not None:
            raise ValueError("give angles_rad or lidar (whose angles they are), not both")
        if r.size != lidar.beams:
            raise ValueError(f"the lidar has {lidar.beams} beams, got a scan of {r.size}")
        a: FloatArray = lidar.angles_rad
    elif angles_rad is None:
        if r.size != LIDAR_BEAMS:
            raise ValueError(
                f"a scan of {r.size} beams needs angles_rad or a lidar geometry (the default is {LIDAR_BEAMS} beams "
                "at i degrees)"
            )
        a = np.arange(r.size, dtype=np.float64) * (2.0 * np.pi / r.size)
    else:
        a = np.asarray(angles_rad, dtype=np.float64)
        if a.shape != r.shape or not np.all(np.isfinite(a)):
            raise ValueError(f"angles_rad must be finite with the shape of ranges {r.shape}, got {a.shape}")
    with np.errstate(invalid="ignore"):
        returned = v & np.isfinite(r) & (r > 0)
        if lidar is not None:
            returned &= (r >= lidar.range_min_m) & (r <= lidar.range_max_m)
    return r, returned, a


def scan_points(ranges: FloatArray, angles_rad: FloatArray) -> FloatArray:
    """Polar -> Cartesian in the scan frame: (B, 2)."""
    return np.stack([ranges * np.cos(angles_rad), ranges * np.sin(angles_rad)], axis=1)


@numba.njit(cache=True, nogil=True)
def is_closed_nb(angles: FloatArray) -> bool:
    """True if beam 0 follows beam B-1 by about one beam spacing (a full 360-degree scan)."""
    if angles.size < 3:
        return False
    step = np.median(np.diff(angles))
    if step <= 0:
        return False
    gap = np.mod(angles[0] - angles[-1], 2.0 * np.pi)
    return abs(gap - step) < 0.5 * step


def is_closed(angles: FloatArray) -> bool:
    """True if beam 0 follows beam B-1 by about one beam spacing (a full 360-degree scan)."""
    return bool(is_closed_nb(np.ascontiguousarray(angles, dtype=np.float64)))


def scan_is_closed(angles: FloatArray, lidar: LidarGeometry | None) -> bool:
    """Whether beam 0 neighbours beam B-1: the scanner's own geometry when known (``full_circle``: B beams
    spaced 2 pi / B), else inferred from the angles (:func:`is_closed`). Only a closed scan merges clusters
    across its ends or looks past an end for a silhouette; a 240-degree scan never wraps."""
    return lidar.full_circle if lidar is not None else is_closed(angles)


@numba.njit(cache=True, nogil=True)
def cluster_bounds_nb(
    pts: FloatArray,
    rng: FloatArray,
    idx: IntArray,
    n_beams: int,
    closed: bool,
    threshold_m: float,
    threshold_per_m: float,
    max_gap_beams: int,
    min_points: int,
) -> tuple[IntArray, IntArray, IntArray]:
    """(order, starts, ends): cluster k is ``order[starts[k]:ends[k]]`` (indices into ``pts``, ordered
    along the scan); only clusters with >= ``min_points`` points are returned.

    Consecutive points i, i+1 break if |p_{i+1} - p_i| >= threshold_m + threshold_per_m * min(r_i, r_{i+1})
    or more than ``max_gap_beams`` beams lie between them; a closed scan merges the last cluster into
    the first under the same rule.
    """
    n = pts.shape[0]
    starts = np.empty(n + 1, dtype=np.int64)
    ns = 0
    if n > 0:
        starts[0] = 0
        ns = 1
    for i in range(n - 1):
        dx, dy = pts[i + 1, 0] - pts[i, 0], pts[i + 1, 1] - pts[i, 1]
        thr = threshold_m + threshold_per_m * min(rng[i], rng[i + 1])
        if np.sqrt(dx * dx + dy * dy) >= thr or idx[i + 1] - idx[i] - 1 > max_gap_beams:
            starts[ns] = i + 1
            ns += 1
    order = np.arange(n)
    if closed and ns > 1:
        wrap_gap = idx[0] + n_beams - idx[n - 1] - 1
        thr = threshold_m + threshold_per_m * min(rng[0], rng[n - 1])
        dx, dy = pts[0, 0] - pts[n - 1, 0], pts[0, 1] - pts[n - 1, 1]
        if wrap_gap <= max_gap_beams and np.sqrt(dx * dx + dy * dy) < thr:
            # wrap-around merge: the last cluster continues into the first one
            s_last = starts[ns - 1]
            shift = n - s_last
            order = np.concatenate((np.arange(s_last, n), np.arange(0, s_last)))
            for k in range(1, ns - 1):
                starts[k] += shift
            ns -= 1
    starts[ns] = n
    keep = 0
    out_s = np.empty(ns, dtype=np.int64)
    out_e = np.empty(ns, dtype=np.int64)
    for k in range(ns):
        if starts[k + 1] - starts[k] >= min_points:
            out_s[keep], out_e[keep] = starts[k], starts[k + 1]
            keep += 1
    return order, out_s[:keep], out_e[:keep]


@numba.njit(cache=True, nogil=True)
def is_silhouette_nb(
    r: FloatArray,
    returned: NDArray[np.bool_],
    first: int,
    last: int,
    closed: bool,
    margin_m: float,
    sigma_r: FloatArray,
) -> bool:
    """Both cluster ends are depth discontinuities: the beam just outside sees no return, or a range
    differing from the edge point's by more than the margin (background behind, or an occluder in
    front). A free-standing pillar always is; a piece of wall that the noise split off its neighbours
    is not (its neighbours lie at about the same range), nor is a clipped end of a non-closed scan.
    """
    b = r.size
    for side in range(2):
        edge = first if side == 0 else last
        nb = first - 1 if side == 0 else last + 1
        if not closed and (nb < 0 or nb >= b):
            return False
        nb %= b
        # margin + 3 sigma of the difference of two noisy ranges (sigma_r: the range noise of each beam)
        margin = margin_m + 3.0 * np.sqrt(2.0) * sigma_r[edge]
        if returned[nb] and abs(r[nb] - r[edge]) <= margin:
            return False
    return True


@numba.njit(cache=True, nogil=True)
def silhouette_clusters_nb(
    pts: FloatArray,
    rng: FloatArray,
    idx: IntArray,
    r: FloatArray,
    returned: NDArray[np.bool_],
    closed: bool,
    threshold_m: float,
    threshold_per_m: float,
    max_gap_beams: int,
    min_points: int,
    margin_m: float,
    sigma_r: FloatArray,
) -> tuple[IntArray, IntArray, IntArray]:
    """(order, starts, ends) as :func:`cluster_bounds_nb` for the clusters that are silhouettes.

    ``pts`` (N, 2) / ``rng`` (N,) the points and ranges of the beams ``idx`` of the scan ``r`` (B,),
    ``returned`` (B,) which beams have a point, ``closed`` whether beam 0 follows beam B-1
    (:func:`scan_is_closed`), ``sigma_r`` (B,) each beam's 1-sigma range noise.
    """
    order, starts, ends = cluster_bounds_nb(
        pts, rng, idx, r.size, closed, threshold_m, threshold_per_m, max_gap_beams, min_points
    )
    keep = np.zeros(starts.size, dtype=np.bool_)
    for k in range(starts.size):
        first, last = idx[order[starts[k]]], idx[order[ends[k] - 1]]
        keep[k] = is_silhouette_nb(r, returned, first, last, closed, margin_m, sigma_r)
    return order, starts[keep], ends[keep]
