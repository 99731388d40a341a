"""The planner agent's local obstacle layer, as Nav2's local costmap: the current scan's returns near the
robot, marked (and inflated) into the costmap the agent plans on, and a check of the path ahead against
them. Obstacles the map does not hold (a box moved since mapping, a walking person) are then avoided from
the scan alone, without waiting for the map to learn them.

Also the agent's scan and costmap helpers (:func:`scan_points`, :func:`nearest_free_cell`,
:func:`path_blocked`). Pure numpy over the agent's :class:`~navgym.planners.costmap.Costmap` (split from
``planner_agent.py``, which re-exports the helpers).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from navgym.constants import SCAN_OFFSET_X_M
from navgym.planners import path_collides
from navgym.planners.costmap import Costmap

FloatArray = NDArray[np.float64]

__all__ = [
    "local_points",
    "mark_points",
    "nearest_free_cell",
    "path_ahead",
    "path_blocked",
    "path_gap_m",
    "scan_points",
]


def scan_points(scan: FloatArray, valid: NDArray[np.bool_]) -> FloatArray:
    """Valid returns as (K, 2) points in the robot (base_footprint) frame; beam i at i * 360 / B degrees."""
    r = np.asarray(scan, dtype=np.float64).reshape(-1)
    ok = np.asarray(valid).reshape(-1).astype(bool) & np.isfinite(r) & (r > 0)
    a = np.arange(len(r)) * (2.0 * np.pi / len(r))
    return np.stack([r[ok] * np.cos(a[ok]) + SCAN_OFFSET_X_M, r[ok] * np.sin(a[ok])], axis=1)


def nearest_free_cell(cm: Costmap, xy: FloatArray, radius_m: float) -> FloatArray | None:
    """World centre of the free costmap cell nearest to ``xy`` within ``radius_m`` (None if none)."""
    rc = cm.world_to_cell(np.asarray(xy, dtype=np.float64)[:2])
    k = math.ceil(radius_m / cm.resolution_m)
    h, w = cm.shape
    r0, r1 = max(int(rc[0]) - k, 0), min(int(rc[0]) + k + 1, h)
    c0, c1 = max(int(rc[1]) - k, 0), min(int(rc[1]) + k + 1, w)
    if r0 >= r1 or c0 >= c1:
        return None
    rows, cols = np.nonzero(cm.free[r0:r1, c0:c1])
    if len(rows) == 0:
        return None
    centres = cm.cell_to_world(np.stack([rows + r0, cols + c0], axis=1))
    d = np.linalg.norm(centres - np.asarray(xy, dtype=np.float64)[:2], axis=1)
    i = int(np.argmin(d))
    return centres[i] if d[i] <= radius_m else None


def path_blocked(cm: Costmap, path: FloatArray, skip_m: float = 0.0) -> bool:
    """True when the path after its first ``skip_m`` metres crosses a cell that is not free on ``cm``."""
    p = np.asarray(path, dtype=np.float64)
    if len(p) < 2:
        return False
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    if s[-1] <= skip_m:
        return False
    k = int(np.searchsorted(s, skip_m, side="right"))  # first vertex beyond skip_m
    cut = np.array([np.interp(skip_m, s, p[:, 0]), np.interp(skip_m, s, p[:, 1])])
    rest = np.vstack([cut, p[k:]])
    return path_collides(cm, rest) if len(rest) >= 2 else False


def local_points(pose: FloatArray, pts_robot: FloatArray, horizon_m: float) -> FloatArray:
    """Scan returns (K, 2) in the robot frame -> world points (M, 2) of those within ``horizon_m`` of the
    robot centre: p_world = R(theta) p_robot + (x, y)."""
    p = np.asarray(pts_robot, dtype=np.float64).reshape(-1, 2)
    near = p[np.hypot(p[:, 0], p[:, 1]) <= horizon_m]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.column_stack([pose[0] + c * near[:, 0] - s * near[:, 1], pose[1] + s * near[:, 0] + c * near[:, 1]])


def mark_points(cm: Costmap, pts_xy: FloatArray, radius_m: float) -> Costmap:
    """``cm`` with every cell whose centre is within ``radius_m`` of a point blocked (not free) and the
    points' own cells occupied: the scan layer over the static layer, inflated like it. Points off the
    costmap mark the cells of their disc that are on it. ``cm`` itself is not changed."""
    p = np.asarray(pts_xy, dtype=np.float64).reshape(-1, 2)
    if len(p) == 0:
        return cm
    res = cm.resolution_m
    k = math.ceil(radius_m / res) + 1
    ii, jj = np.mgrid[-k : k + 1, -k : k + 1]
    h, w = cm.shape
    rc = cm.world_to_cell(p)  # (M, 2) row, col
    centre = cm.cell_to_world(rc[:, None, :] + np.stack([ii.ravel(), jj.ravel()], axis=1)[None, :, :])  # (M, K, 2)
    cells = rc[:, None, :] + np.stack([ii.ravel(), jj.ravel()], axis=1)[None, :, :]
    near = np.hypot(centre[..., 0] - p[:, None, 0], centre[..., 1] - p[:, None, 1]) <= radius_m
    ok = near & (cells[..., 0] >= 0) & (cells[..., 0] < h) & (cells[..., 1] >= 0) & (cells[..., 1] < w)
    free = cm.free.copy()
    free[cells[ok][:, 0], cells[ok][:, 1]] = False
    obstacle = cm.obstacle.copy()
    own = cm.in_bounds(rc)
    obstacle[rc[own, 0], rc[own, 1]] = True
    return dataclasses.replace(cm, free=free, obstacle=obstacle)


def path_ahead(pose_xy: FloatArray, path: FloatArray, length_m: float, step_m: float = 0.05) -> FloatArray:
    """Points every ``step_m`` along the polyline from ``pose_xy`` through ``path`` (the rest of the plan),
    cut at ``length_m`` of arc length: the stretch the robot will drive next."""
    poly = np.vstack([np.asarray(pose_xy, dtype=np.float64)[None, :2], np.asarray(path, dtype=np.float64)[:, :2]])
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(poly, axis=0).T))])
    end = min(float(length_m), float(s[-1]))
    q = np.append(np.arange(0.0, end, step_m), end)
    return np.column_stack([np.interp(q, s, poly[:, 0]), np.interp(q, s, poly[:, 1])])


def path_gap_m(points_xy: FloatArray, obstacles_xy: FloatArray) -> float:
    """Smallest distance [m] between the sampled path ``points_xy`` (N, 2) and the obstacle points (M, 2);
    inf without obstacles."""
    a = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    b = np.asarray(obstacles_xy, dtype=np.float64).reshape(-1, 2)
    if len(a) == 0 or len(b) == 0:
        return math.inf
    d = np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1])
    return float(d.min())
