"""Start/goal sampling by shortest path length, shared by the families.

A start is drawn among cells at least ``START_GOAL_MARGIN_M`` from every obstacle (where ``start_ok``
allows), the geodesic field from it picks goal candidates whose 8-connected length could fall in range
(where ``goal_ok`` allows), and the drawn goal is kept only when its shortest path length (Dijkstra +
shortcutting with the robot's inflation, :func:`navgym.scenarios.paths.shortest_path_m`) is in range.
Start and goal are also checked against the exact geometry (:meth:`World.clearance` >= ``EXACT_MARGIN_M``,
the robot's radius that NavEnv demands at reset), so a raster that misses an obstacle cannot hand the env
a start it refuses.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from navgym.constants import ROBOT_RADIUS_M
from navgym.planners import Costmap, CostmapConfig, build_costmap
from navgym.scenarios.paths import geodesic_from, shortest_path_m, world_costmap
from navgym.worlds.world import FloatArray, World

START_GOAL_MARGIN_M = ROBOT_RADIUS_M + 0.1  # start and goal cells keep 0.1 m beyond the footprint
EXACT_MARGIN_M = ROBOT_RADIUS_M  # exact clearance of start and goal (NavEnv refuses a start below it)
_OCTILE_OVERSTATEMENT = 1.0 / np.cos(np.pi / 8)  # 8-connected length <= 1.082 x any-angle length

CellFilter = Callable[[FloatArray], NDArray[np.bool_]]  # cell centres (N, 2) -> allowed (N,)
GoalFilter = Callable[[FloatArray, FloatArray], NDArray[np.bool_]]  # (start (3,), goal centres (N, 2)) -> (N,)


@dataclass(frozen=True, slots=True)
class Sampled:
    start: FloatArray  # (x, y, theta)
    goal: FloatArray  # (x, y)
    path_length_m: float


def sample_start_goal(
    world: World,
    rng: np.random.Generator,
    path_range_m: tuple[float, float],
    *,
    start_ok: CellFilter | None = None,
    goal_ok: GoalFilter | None = None,
    tries: int = 12,
    costmap: Costmap | None = None,
) -> Sampled | None:
    """A start and goal whose shortest path length lies in ``path_range_m``; None after ``tries`` starts."""
    lo, hi = path_range_m
    if not (0.0 <= lo < hi):
        raise ValueError(f"path_range_m must be (lo, hi) with 0 <= lo < hi, got {path_range_m}")
    cm = costmap if costmap is not None else world_costmap(world)
    # start/goal cells: the same obstacle raster inflated by the larger margin (no second rasterisation)
    margin = build_costmap(
        np.where(cm.obstacle, 100, 0),
        cm.resolution_m,
        cm.origin_xy,
        CostmapConfig(inflation_radius_m=START_GOAL_MARGIN_M),
    ).free
    cells = np.argwhere(margin & cm.free)
    xy = cm.cell_to_world(cells)
    xmin, ymin, xmax, ymax = world.bounds  # the raster reaches a cell or two past the bounds
    inside = (xy[:, 0] >= xmin) & (xy[:, 0] <= xmax) & (xy[:, 1] >= ymin) & (xy[:, 1] <= ymax)
    cells, xy = cells[inside], xy[inside]
    if len(cells) == 0:
        return None
    starts = np.ones(len(cells), dtype=bool) if start_ok is None else start_ok(xy)
    start_idx = np.flatnonzero(starts)
    exact_ok: dict[int, bool] = {}  # candidate index -> exact clearance >= EXACT_MARGIN_M (checked lazily)

    def clear(k: int) -> bool:
        if k not in exact_ok:
            exact_ok[k] = bool(world.clearance(xy[k][None, :])[0] >= EXACT_MARGIN_M)
        return exact_ok[k]

    if len(start_idx) == 0:
        return None
    for _ in range(tries):
        i = int(start_idx[rng.integers(len(start_idx))])
        start = np.array([xy[i, 0], xy[i, 1], rng.uniform(-np.pi, np.pi)])
        if not clear(i):  # the raster missed an obstacle within the robot's radius: draw another start
            continue
        geo = geodesic_from(cm, start[:2])[cells[:, 0], cells[:, 1]]
        cand = (geo >= lo) & (geo <= hi * _OCTILE_OVERSTATEMENT)
        if goal_ok is not None and cand.any():
            cand[cand] = goal_ok(start, xy[cand])
        idx = np.flatnonzero(cand)
        for _g in range(4):
            if len(idx) == 0:
                break
            j = int(idx[rng.integers(len(idx))])
            if not clear(j):
                continue
            length = shortest_path_m(cm, start[:2], xy[j])
            if lo <= length <= hi:
                return Sampled(start, xy[j].copy(), float(length))
    return None
