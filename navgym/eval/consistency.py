"""Self-consistency of a trajectory over a real log that has no ground truth (leave-one-out map residual).

For every scan, its points are registered at the trajectory's pose and compared with the map built from
the *other* scans: the residual is the distance from each point to the nearest cell that at least
``min_scans`` other scans saw as occupied. "Other" leaves out every scan within ``window_s`` of the scan
(not only the scan itself): consecutive scans agree with each other whatever the drift, so the map it is
held against comes from earlier and later passes through the same place, which is where drift shows.
Poses that agree with each other give crisp, single walls and a small residual; drifting odometry doubles
walls and the residual grows. Distances are capped at ``cap_m`` and the per-scan mean of the capped
distances is averaged over the scans. Pure numpy + scipy's KD-tree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from navgym.geometry import transform_points

__all__ = ["ConsistencyResult", "leave_one_out_residual", "mean_map_entropy", "scan_points_world"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class ConsistencyResult:
    mean_m: float  # mean over scans of each scan's mean capped distance
    median_m: float  # median over scans
    per_scan_m: FloatArray
    cell_m: float
    min_scans: int
    cap_m: float


def scan_points_world(
    pose: FloatArray, ranges_m: FloatArray, valid: NDArray[np.bool_], angles_rad: FloatArray, offset_x_m: float
) -> FloatArray:
    """(K, 2) world points of one scan's valid beams: laser ``offset_x_m`` ahead of the pose (eq. 4.7)."""
    r = np.asarray(ranges_m, dtype=np.float64)[valid]
    a = np.asarray(angles_rad, dtype=np.float64)[valid]
    return transform_points(
        np.asarray(pose, dtype=np.float64), np.column_stack([offset_x_m + r * np.cos(a), r * np.sin(a)])
    )


def leave_one_out_residual(
    points: list[FloatArray],
    stamps_s: FloatArray | None = None,
    *,
    window_s: float = 30.0,
    cell_m: float = 0.05,
    min_scans: int = 2,
    cap_m: float = 1.0,
    k: int = 16,
    unmatched: str = "cap",
) -> ConsistencyResult:
    """The leave-one-out residual of scans already registered in the world (``points[i]`` is scan i's (K, 2)).

    A cell is occupied for scan i when at least ``min_scans`` scans further than ``window_s`` from scan i in
    time (``stamps_s``; without stamps only scan i itself is left out) put a point in it; each of scan i's
    points scores its distance to the nearest such cell centre, capped at ``cap_m``. Scans whose whole view
    no other pass saw within the cap (nothing to compare with) are left out of the means."""
    if not points:
        raise ValueError("need at least one scan")
    if not (cell_m > 0 and cap_m > 0 and min_scans >= 1 and k >= 1):
        raise ValueError(f"need cell_m > 0, cap_m > 0, min_scans >= 1, k >= 1; got {cell_m}, {cap_m}, {min_scans}, {k}")
    cells_per_scan = [np.unique(np.floor(p / cell_m).astype(np.int64), axis=0) for p in points]
    every = np.concatenate([c for c in cells_per_scan if len(c)])
    uniq, count = np.unique(every, axis=0, return_counts=True)  # count = how many scans saw the cell
    tree = cKDTree((uniq + 0.5) * cell_m)
    index = {tuple(c): i for i, c in enumerate(uniq)}
    members = [np.fromiter((index[tuple(c)] for c in cs), dtype=np.int64, count=len(cs)) for cs in cells_per_scan]
    t = np.arange(len(points), dtype=np.float64) if stamps_s is None else np.asarray(stamps_s, dtype=np.float64)
    if t.shape != (len(points),) or np.any(np.diff(t) < 0):
        raise ValueError(f"stamps_s must be {len(points)} non-decreasing times, got shape {t.shape}")
    w = 0.0 if stamps_s is None else float(window_s)
    lo_i = np.searchsorted(t, t - w, side="left")
    hi_i = np.searchsorted(t, t + w, side="right")
    window = np.zeros_like(count)  # how many scans inside the current window saw each cell
    a = b = 0  # the window holds scans a .. b-1
    per_scan = np.full(len(points), np.nan)
    for i, pts in enumerate(points):
        while b < hi_i[i]:
            window[members[b]] += 1
            b += 1
        while a < lo_i[i]:
            window[members[a]] -= 1
            a += 1
        if len(pts) == 0:
            continue
        others = count - window  # leave scan i and its time neighbours out
        kk = min(k, len(uniq))
        dist, idx = tree.query(pts, k=kk, distance_upper_bound=cap_m)
        dist, idx = np.atleast_2d(dist), np.atleast_2d(idx)
        if kk == 1:
            dist, idx = dist.T, idx.T
        found = idx < len(uniq)
        ok = np.zeros_like(found)
        ok[found] = others[idx[found]] >= min_scans
        d = np.where(ok, dist, np.inf).min(axis=1)
        seen = np.isfinite(d)
        if np.any(seen):  # some other pass saw this scan's surroundings
            per_scan[i] = float(np.mean(np.minimum(d, cap_m) if unmatched == "cap" else d[seen]))
    scored = per_scan[np.isfinite(per_scan)]
    if scored.size == 0:
        raise ValueError(
            f"no scan's points fall near scans more than window_s = {window_s} s away (a log shorter than the "
            "window, or one that never revisits a place, has nothing to hold itself against)"
        )
    return ConsistencyResult(float(scored.mean()), float(np.median(scored)), per_scan, cell_m, min_scans, cap_m)


def mean_map_entropy(points: FloatArray, *, radius_m: float = 0.3, min_neighbours: int = 5, stride: int = 4) -> float:
    """Mean map entropy of a registered point cloud (Razlaw et al., ECMR 2015): for every ``stride``-th point,
    h = 0.5 ln det(2 pi e Sigma) of the points within ``radius_m``; the mean over points. Lower is crisper
    (one wall drawn once, not smeared by drift). Compare trajectories over the same scans only."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if not (radius_m > 0 and min_neighbours >= 3 and stride >= 1):
        raise ValueError(
            f"need radius_m > 0, min_neighbours >= 3, stride >= 1; got {radius_m}, {min_neighbours}, {stride}"
        )
    tree = cKDTree(p)
    h = []
    for idx in tree.query_ball_point(p[::stride], radius_m):
        if len(idx) < min_neighbours:
            continue
        det = float(np.linalg.det(2.0 * np.pi * np.e * np.cov(p[idx].T)))
        if det > 0:
            h.append(0.5 * math.log(det))
    if not h:
        raise ValueError("no point has enough neighbours for an entropy")
    return float(np.mean(h))
