"""The planner interface (Nav2's ``createPlan`` shape): one ``plan`` call, one result type, typed failures."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from navgym.geometry import as_pose

if TYPE_CHECKING:
    from navgym.planners.costmap import Costmap
    from navgym.slam.grid import OccupancyGrid

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class PlanResult:
    """A plan in world coordinates.

    ``path`` is (N, 2) world xy [m] with ``path[0]`` exactly the start and ``path[-1]`` exactly the goal.
    ``cost_m``: for the grid planners the optimal cost on the 8-connected cell-centre graph (the value
    A*/Dijkstra minimise; pure metres when the cost gradient is off), for RRT the length of ``path``.
    ``expanded``: nodes expanded (grid search) or tree nodes grown (RRT). ``raw_path``/``raw_cost_m``: the
    RRT tree path before shortcut smoothing (None for the grid planners).
    """

    path: FloatArray
    cost_m: float
    expanded: int
    time_s: float
    raw_path: FloatArray | None = None
    raw_cost_m: float | None = None


class PlanningError(Exception):
    """Base class of every planning failure (Nav2's PlannerException family)."""


class StartOccupiedError(PlanningError):
    """The start lies in an obstacle, the inflated margin around one, or (by default) unknown space."""


class GoalOccupiedError(PlanningError):
    """The goal lies in an obstacle, the inflated margin around one, or (by default) unknown space."""


class OutOfMapError(PlanningError):
    """The start or the goal lies outside the map."""


class NoPathError(PlanningError):
    """No collision-free path connects start and goal on this map."""


class BudgetExhaustedError(PlanningError):
    """The iteration / expansion budget ran out before a path was found."""


@runtime_checkable
class Planner(Protocol):
    """Nav2's split: a planner only searches. ``plan`` takes the Costmap to search (inflation, unknown handling
    and cost gradient are its ``CostmapConfig``); an OccupancyGrid stands for its default costmap
    (``costmap_from_grid(grid)``: robot-radius inflation, unknown blocked). Planner constructors take search
    parameters only."""

    def plan(self, grid: OccupancyGrid | Costmap, start: Any, goal: Any) -> PlanResult: ...


def endpoint_xy(p: Any, what: str) -> FloatArray:
    """(x, y) or (x, y, theta) -> (2,) float; ValueError naming ``what`` otherwise."""
    try:
        return as_pose(p)[:2].copy()
    except ValueError as e:
        raise ValueError(f"{what} must be a finite (x, y) or (x, y, theta), got {p!r}") from e


def check_endpoints(cm: Costmap, start_xy: FloatArray, goal_xy: FloatArray) -> tuple[tuple[int, int], tuple[int, int]]:
    """Cells (row, col) of start and goal; raises OutOfMapError / StartOccupiedError / GoalOccupiedError."""
    cells = []
    for xy, what, err in ((start_xy, "start", StartOccupiedError), (goal_xy, "goal", GoalOccupiedError)):
        rc = cm.world_to_cell(xy)
        r, c = int(rc[0]), int(rc[1])
        if not cm.in_bounds(rc):
            xmin, xmax, ymin, ymax = cm.extent_m
            raise OutOfMapError(
                f"{what} ({xy[0]:.3f}, {xy[1]:.3f}) is outside the map x in [{xmin:.3f}, {xmax:.3f}), "
                f"y in [{ymin:.3f}, {ymax:.3f})"
            )
        if not cm.free[r, c]:
            raise err(
                f"{what} ({xy[0]:.3f}, {xy[1]:.3f}) is in a blocked cell (row {r}, col {c}): {cm.why_blocked(r, c)}"
            )
        cells.append((r, c))
    return cells[0], cells[1]


_COSTMAP_KEYS = {
    "occupied_threshold",
    "unknown_traversable",
    "inflation_radius_m",
    "inflate_unknown",
    "gradient_radius_m",
    "cost_scaling_per_m",
    "gradient_weight",
}
_REGISTRY = {
    "astar": "AStarPlanner",
    "dijkstra": "DijkstraPlanner",
    "rrt": "RRTPlanner",
    "rrtstar": "RRTStarPlanner",
    "rrtconnect": "RRTConnectPlanner",
}


def make_planner(name: str, **kw: Any) -> Planner:
    """``"astar"``, ``"dijkstra"``, ``"rrt"``, ``"rrtstar"`` or ``"rrtconnect"`` -> a planner built with ``**kw``."""
    key = name.lower().replace("*", "star").replace("-", "").replace("_", "")
    if key not in _REGISTRY:
        raise ValueError(f"unknown planner {name!r}; choose one of {sorted(_REGISTRY)}")
    costmap_keys = sorted(set(kw) & _COSTMAP_KEYS)
    if costmap_keys:
        raise TypeError(
            f"planners take search parameters only; {costmap_keys} belong to the costmap: pass "
            f"build_costmap(..., CostmapConfig({costmap_keys[0]}=...)) to plan()"
        )
    import navgym.planners as pkg

    return getattr(pkg, _REGISTRY[key])(**kw)  # type: ignore[no-any-return]
