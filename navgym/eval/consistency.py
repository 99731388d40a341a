"""Self-consistency of a trajectory over a real log that has no ground truth (leave-one-out map residual).

For every scan, its points are registered at the trajectory's pose and compared with the occupancy map built
from the *other* scans: the residual is the exact distance from each point to the nearest cell centre that
map holds occupied. "Other" leaves out every scan within ``window_s`` of the scan (not only the scan itself):
consecutive scans agree with each other whatever the drift, so the map it is held against comes from earlier
and later passes through the same place, which is where drift shows. Distances are capped at ``cap_m`` and
the per-scan mean of the capped distances is averaged over the scans.

"Occupied" is the counting model of occupancy mapping (a cell's reflection probability is hits / (hits +
pass-throughs), a majority vote of the scans that observed it): a cell is occupied when at least
``min_scans`` other scans ended a beam in it and more other scans ended a beam in it than passed one through
it. The free-space half (``origins_xy``) is what keeps the metric honest under
smear: drifting poses paint walls all over a room, and a point-to-nearest-hit distance then gets *smaller*
as the smear gets denser (a room smeared by a 10 % turn over-read scores 0.05 m, the true poses 0.03 m); the
other passes' beams cross the misplaced walls, so those are free in the counting map and the residual grows
with the drift (0.40 m there). Poses that agree give single walls and a small residual; drift doubles walls
(each point scores the offset to the other pass's wall) or smears them (free space where a wall was drawn).
Where no occupied cell lies within the cap, a point counts (at the cap) only if the other scans observed its
cell: on a short log most of a scan's view was seen by no pass more than ``window_s`` away (Mines exp1: 66 % of
the SLAM points), and scoring those at the cap adds the same constant to every trajectory's residual, which
measures the route's coverage and pulls any ratio of two residuals towards 1. A wall drawn where the others
saw free space still scores the cap. Exact nearest cell, not the nearest k of a KD-tree: the nearest cells of
a point are mostly its own pass's, which do not count, so a truncated query scores the cap when another pass's
wall is 0.3 m away.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree  # map entropy's neighbourhoods

from navgym.geometry import transform_points
from navgym.slam.raycast import mark_scan_cells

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
    origins_xy: FloatArray | None = None,
    window_s: float = 30.0,
    cell_m: float = 0.05,
    min_scans: int = 2,
    cap_m: float = 1.0,
    unmatched: str = "observed",
) -> ConsistencyResult:
    """The leave-one-out residual of scans already registered in the world (``points[i]`` is scan i's (K, 2)).

    "Other" scans of scan i are those further than ``window_s`` from it in time (``stamps_s``; without stamps
    only scan i itself is left out). A cell is occupied for scan i when at least ``min_scans`` other scans put a
    point in it and, with ``origins_xy`` (each scan's sensor position, (N, 2)), more other scans hit it than
    looked through it (each beam frees the cells it crosses from the sensor to its point). Each of scan i's
    points scores its exact distance to the nearest such cell centre, capped at ``cap_m``. A point with no
    occupied cell within the cap: ``unmatched="observed"`` (the default) scores the cap where the other scans
    observed its cell (they saw free space where it puts a wall) and is left out where they never observed it
    (nothing to compare with: that is the route's coverage, not the poses' consistency; without ``origins_xy``
    nothing is known to be observed, and such points score the cap); ``"cap"`` scores the cap for all of them;
    ``"skip"`` leaves all of them out. Scans with no point within the cap of an occupied cell are left out of
    the means."""
    if not points:
        raise ValueError("need at least one scan")
    if not (cell_m > 0 and cap_m > 0 and min_scans >= 1):
        raise ValueError(f"need cell_m > 0, cap_m > 0, min_scans >= 1; got {cell_m}, {cap_m}, {min_scans}")
    if unmatched not in ("cap", "skip", "observed"):
        raise ValueError(f"unmatched must be 'cap', 'skip' or 'observed', got {unmatched!r}")
    pts_all = [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in points]
    t = np.arange(len(pts_all), dtype=np.float64) if stamps_s is None else np.asarray(stamps_s, dtype=np.float64)
    if t.shape != (len(pts_all),) or np.any(np.diff(t) < 0):
        raise ValueError(f"stamps_s must be {len(pts_all)} non-decreasing times, got shape {t.shape}")
    org = None
    if origins_xy is not None:
        org = np.asarray(origins_xy, dtype=np.float64)
        if org.shape != (len(pts_all), 2) or not np.all(np.isfinite(org)):
            raise ValueError(f"origins_xy must be {len(pts_all)} finite (x, y) sensor positions, got shape {org.shape}")
    nonempty = [p for p in pts_all if len(p)]
    if not nonempty or not all(np.all(np.isfinite(p)) for p in nonempty):
        raise ValueError("points must hold at least one point, all finite")
    every = np.vstack(nonempty if org is None else [*nonempty, org])
    lo_c = np.floor(every.min(axis=0) / cell_m).astype(np.int64) - 1
    w_cells, h_cells = (int(v) for v in np.floor(every.max(axis=0) / cell_m).astype(np.int64) + 2 - lo_c)
    origin = (float(lo_c[0] * cell_m), float(lo_c[1] * cell_m))

    def cells_of(p: FloatArray) -> NDArray[np.int64]:
        c = np.floor(p / cell_m).astype(np.int64) - lo_c
        return np.unique(c[:, 1] * w_cells + c[:, 0])

    hits = [cells_of(p) for p in pts_all]  # flat cell index = row * w + col
    frees: list[NDArray[np.int64]] = []
    if org is not None:
        for p, o, hc in zip(pts_all, org, hits, strict=True):
            free = np.zeros(0, dtype=np.int64)
            if len(p):
                free, _ = mark_scan_cells(
                    np.broadcast_to(o, p.shape), p, np.ones(len(p), dtype=bool), origin, cell_m, (h_cells, w_cells)
                )
            frees.append(np.setdiff1d(free, hc))  # unique; a cell this scan hit is not also seen through by it
    n = h_cells * w_cells
    hit_n = np.bincount(np.concatenate(hits), minlength=n)  # how many scans hit each cell ...
    free_n = np.zeros(n, dtype=np.int64)  # ... and how many saw through it
    if frees:
        free_n = np.bincount(np.concatenate(frees), minlength=n)
    w = 0.0 if stamps_s is None else float(window_s)
    lo_i = np.searchsorted(t, t - w, side="left")
    hi_i = np.searchsorted(t, t + w, side="right")
    a = b = 0  # the window holds scans a .. b-1; its counts are taken out of hit_n / free_n while it does
    per_scan = np.full(len(pts_all), np.nan)
    reach = math.ceil(cap_m / cell_m) + 1
    for i, pts in enumerate(pts_all):
        while b < hi_i[i]:
            hit_n[hits[b]] -= 1
            if frees:
                free_n[frees[b]] -= 1
            b += 1
        while a < lo_i[i]:
            hit_n[hits[a]] += 1
            if frees:
                free_n[frees[a]] += 1
            a += 1
        if len(pts) == 0:
            continue
        u = (pts - np.asarray(origin)) / cell_m  # cell units
        d = _nearest_occupied_nb(hit_n, free_n, h_cells, w_cells, u, min_scans, reach, cap_m / cell_m) * cell_m
        seen = np.isfinite(d)
        if unmatched == "observed" and frees:
            c = np.floor(u).astype(np.int64)
            f = c[:, 1] * w_cells + c[:, 0]
            use = seen | (hit_n[f] + free_n[f] > 0)  # no wall near, but the others saw this cell: it counts
        else:
            use = seen if unmatched == "skip" else np.ones(len(d), dtype=bool)
        if np.any(seen):  # some other pass saw this scan's surroundings
            per_scan[i] = float(np.mean(np.minimum(d[use], cap_m)))
    scored = per_scan[np.isfinite(per_scan)]
    if scored.size == 0:
        raise ValueError(
            f"no scan's points fall near scans more than window_s = {window_s} s away (a log shorter than the "
            "window, or one that never revisits a place, has nothing to hold itself against)"
        )
    return ConsistencyResult(float(scored.mean()), float(np.median(scored)), per_scan, cell_m, min_scans, cap_m)


@numba.njit(cache=True)
def _nearest_occupied_nb(
    hit_n: NDArray[np.int64],
    free_n: NDArray[np.int64],
    h: int,
    w: int,
    u: FloatArray,
    min_scans: int,
    reach: int,
    cap: float,
) -> FloatArray:  # pragma: no cover - compiled; checked against a brute-force KD-tree oracle in the tests
    """Per point (cell units ``u``), the distance [cells] to the nearest occupied cell centre (hit_n >= min_scans
    and hit_n > free_n), inf if none is closer than ``cap``: square rings outwards from the point's cell, until
    the ring's nearest possible centre (r - 0.5 cells away: the point lies inside its cell) is beyond the best."""
    out = np.full(u.shape[0], np.inf)
    for p in range(u.shape[0]):
        x, y = u[p, 0], u[p, 1]
        cx, cy = math.floor(x), math.floor(y)  # numba: int
        best2 = cap * cap
        found = False
        for r in range(reach + 1):
            lb = r - 0.5
            if r > 0 and lb * lb >= best2:
                break
            for dy in range(-r, r + 1):
                row = cy + dy
                if row < 0 or row >= h:
                    continue
                step = 1 if (dy == -r or dy == r) else 2 * r  # the ring only: full rows top and bottom
                for dx in range(-r, r + 1, max(step, 1)):
                    col = cx + dx
                    if col < 0 or col >= w:
                        continue
                    f = row * w + col
                    k = hit_n[f]
                    if k >= min_scans and k > free_n[f]:
                        ex, ey = col + 0.5 - x, row + 0.5 - y
                        d2 = ex * ex + ey * ey
                        if d2 < best2:
                            best2, found = d2, True
        if found:
            out[p] = math.sqrt(best2)
    return out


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
