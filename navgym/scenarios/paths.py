"""Geometry checks the generators share: the robot's configuration space on a world's raster, geodesic
distances from a start (to pick goals by path length), the shortest path length, and line of sight.

The shortest length is measured as the episode runner measures it (``navgym.eval.episode``): Dijkstra
(design document Algorithm 4) on the ground-truth raster inflated by the robot radius, then line-of-sight
shortcutting, so a scenario's "10-30 m" is the same figure SPL divides by.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from navgym.constants import ROBOT_RADIUS_M
from navgym.planners import Costmap, CostmapConfig, DijkstraPlanner, PlanningError, build_costmap, path_length
from navgym.planners.rrt import shortcut
from navgym.worlds.world import FloatArray, World

RESOLUTION_M = 0.05  # raster cell of every check (the runner's shortest-path resolution)


def world_costmap(
    world: World, resolution_m: float = RESOLUTION_M, inflation_radius_m: float = ROBOT_RADIUS_M
) -> Costmap:
    """The world's ground-truth raster as a costmap inflated by ``inflation_radius_m`` (lethal only)."""
    occ, origin = world.raster(resolution_m)
    return build_costmap(
        np.where(occ, 100, 0), resolution_m, origin, CostmapConfig(inflation_radius_m=inflation_radius_m)
    )


def _cell(cm: Costmap, xy: Sequence[float] | FloatArray) -> tuple[int, int]:
    r, c = (int(v) for v in cm.world_to_cell(np.asarray(xy, dtype=np.float64)[:2]))
    return r, c


def geodesic_from(cm: Costmap, start_xy: Sequence[float] | FloatArray) -> NDArray[np.float64]:
    """(H, W) 8-connected path length [m] from ``start_xy`` through free cells (inf where unreachable).

    Diagonal steps need both side cells free (no corner cutting). The 8-connected length overstates the
    any-angle one by at most 1 / cos(22.5 deg) - 1 = 8.2 %, so use it to pick candidates and confirm with
    :func:`shortest_path_m`."""
    free = cm.free
    h, w = free.shape
    r0, c0 = _cell(cm, start_xy)
    out = np.full((h, w), np.inf)
    if not (0 <= r0 < h and 0 <= c0 < w and free[r0, c0]):
        return out
    idx = np.arange(h * w).reshape(h, w)
    rows, cols, vals = [], [], []
    res = cm.resolution_m
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        lo, hi = max(0, -dc), w - max(0, dc)  # source columns; targets are (r + dr, c + dc)
        ok = free[: h - dr, lo:hi] & free[dr:, lo + dc : hi + dc]
        if dr and dc:  # both side cells free: (r + dr, c) and (r, c + dc)
            ok &= free[dr:, lo:hi] & free[: h - dr, lo + dc : hi + dc]
        rows.append(idx[: h - dr, lo:hi][ok])
        cols.append(idx[dr:, lo + dc : hi + dc][ok])
        vals.append(np.full(int(ok.sum()), res * math.hypot(dr, dc)))
    n = h * w
    graph = coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)).tocsr()
    dist = dijkstra(graph, directed=False, indices=int(idx[r0, c0]))
    return np.asarray(dist, dtype=np.float64).reshape(h, w)


def shortest_path_m(
    cm: Costmap, start_xy: Sequence[float] | FloatArray, goal_xy: Sequence[float] | FloatArray
) -> float:
    """Shortest collision-free length [m] (Dijkstra then shortcutting on ``cm``); NaN when blocked or unreachable."""
    try:
        res = DijkstraPlanner().plan(cm, np.asarray(start_xy)[:2], np.asarray(goal_xy)[:2])
    except PlanningError:
        return math.nan
    return float(min(res.cost_m, path_length(shortcut(cm, res.path))))


def line_of_sight(world: World, a_xy: Sequence[float] | FloatArray, b_xy: Sequence[float] | FloatArray) -> bool:
    """True when the straight segment a -> b crosses no obstacle (an exact ray cast on the world)."""
    a = np.asarray(a_xy, dtype=np.float64)[:2]
    b = np.asarray(b_xy, dtype=np.float64)[:2]
    d = float(np.hypot(*(b - a)))
    if d == 0.0:
        return True
    hit = world.ray_cast((float(a[0]), float(a[1])), np.array([math.atan2(b[1] - a[1], b[0] - a[0])]), d)
    return not bool(np.isfinite(hit[0]))


def segment_clearance_m(world: World, a_xy: FloatArray, b_xy: FloatArray, step_m: float = 0.05) -> float:
    """Smallest obstacle clearance [m] of points every ``step_m`` along the segment a -> b."""
    a, b = np.asarray(a_xy, dtype=np.float64)[:2], np.asarray(b_xy, dtype=np.float64)[:2]
    n = max(2, math.ceil(float(np.hypot(*(b - a))) / step_m) + 1)
    pts = a[None, :] + np.linspace(0.0, 1.0, n)[:, None] * (b - a)[None, :]
    return float(world.clearance(pts).min())
