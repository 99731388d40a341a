"""A* (Algorithm 2, eq. 5.1) and Dijkstra (Algorithm 4, eq. 5.3): one search, two heuristics.

8-connected grid, step cost ``res`` (orthogonal) or ``sqrt(2) res`` (diagonal), times
``1 + w (p_a + p_b) / 2`` when the costmap's cost gradient is on; a diagonal step is allowed only if
both orthogonal cells beside it are free (no corner cutting). A* uses the octile heuristic
h(n) = res (max(|dr|, |dc|) + (sqrt 2 - 1) min(|dr|, |dc|)) on a plain costmap, the Euclidean one with the
cost gradient (both consistent); Dijkstra is the same search with h = 0.
This module is the planner shell (endpoint checks, costmap cache, typed errors, world coordinates); the
compiled search and its open sets are in ``navgym.planners.grid_kernels``.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from navgym.planners.base import (
    BudgetExhaustedError,
    NoPathError,
    PlanResult,
    check_endpoints,
    endpoint_xy,
)
from navgym.planners.costmap import Costmap, CostmapCache, as_costmap
from navgym.planners.grid_kernels import (
    BUDGET,
    EXHAUSTED,
    FOUND,
    OVERFLOW,
    SearchOutcome,
    SearchQuery,
    SearchStatus,
    Workspace,
    grid_search,
    search_inputs,
)
from navgym.slam.grid import OccupancyGrid

__all__ = [
    "BUDGET",
    "EXHAUSTED",
    "FOUND",
    "OVERFLOW",
    "AStarPlanner",
    "DijkstraPlanner",
    "SearchStatus",
    "grid_search",
]


class _GridSearchPlanner:
    """Shared shell of A* and Dijkstra; ``use_heuristic`` is the only difference. Search parameters only:
    inflation, unknown handling and the cost gradient belong to the costmap it is given (an OccupancyGrid
    means the default costmap, see ``navgym.planners.costmap``). The planner keeps its workspace for the
    last grid shape; a call made while another thread holds it uses a fresh one."""

    use_heuristic: bool = True
    name: str = "grid"
    queue_factor: int = 2  # first queue bound (entries per cell); an overflow reruns with 8, which cannot

    jump_points: bool = False

    def __init__(self, *, max_expansions: int | None = None) -> None:
        if max_expansions is not None and max_expansions < 1:
            raise ValueError(f"max_expansions must be None or >= 1, got {max_expansions}")
        self.max_expansions = max_expansions
        self._cache = CostmapCache()
        self._ws: Workspace | None = None
        self._ws_lock = threading.Lock()

    def __getstate__(self) -> dict[str, Any]:  # picklable: the caches, the workspace and the lock stay behind
        state = self.__dict__.copy()
        state["_cache"], state["_ws"], state["_ws_lock"] = None, None, None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._cache, self._ws_lock = CostmapCache(), threading.Lock()

    def costmap(self, grid: OccupancyGrid | Costmap) -> Costmap:
        """The costmap ``plan`` searches for ``grid``: a Costmap itself, a grid's default costmap (cached)."""
        return as_costmap(grid, self._cache)

    def _search(self, free: NDArray[np.bool_], pen: NDArray[np.float64] | None, scalars: SearchQuery) -> SearchOutcome:
        owned = self._ws_lock.acquire(blocking=False)
        try:
            ws = self._ws if owned else None
            if ws is None or ws.shape != free.shape:
                ws = Workspace(free.shape, self.queue_factor)
            out = ws.run(free, pen, scalars)
            if out.status == SearchStatus.OVERFLOW and ws.queue_factor < 8:
                ws = Workspace(free.shape, 8)
                out = ws.run(free, pen, scalars)
            if owned:
                self._ws = ws
            if out.status != SearchStatus.OVERFLOW:
                return out
        finally:
            if owned:
                self._ws_lock.release()
        raise RuntimeError(f"{self.name}: open set overflowed its proven bound")  # unreachable by construction

    def plan(self, grid: OccupancyGrid | Costmap, start: Any, goal: Any) -> PlanResult:
        t0 = time.perf_counter()
        s_xy, g_xy = endpoint_xy(start, "start"), endpoint_xy(goal, "goal")
        cm = self.costmap(grid)
        (sr, sc), (gr, gc) = check_endpoints(cm, s_xy, g_xy)
        free, pen, scalars = search_inputs(
            cm.free,
            cm.penalty,
            cm.config.gradient_weight,  # the costmap's own step-cost weight
            (sr, sc, gr, gc),
            cm.resolution_m,
            self.use_heuristic,
            self.max_expansions or 0,
            self.jump_points,
        )
        status, cost, expanded, cells = self._search(free, pen, scalars)
        where = f"from ({s_xy[0]:.3f}, {s_xy[1]:.3f}) to ({g_xy[0]:.3f}, {g_xy[1]:.3f})"
        if status == SearchStatus.BUDGET:
            raise BudgetExhaustedError(f"{self.name}: max_expansions={self.max_expansions} reached {where}")
        if status != SearchStatus.FOUND:
            raise NoPathError(f"{self.name}: no path {where} ({expanded} cells reachable)")
        path = cm.cell_to_world(cells)
        if len(path) == 1:
            path = np.vstack([path, path])
        path[0], path[-1] = s_xy, g_xy  # exact endpoints; the first/last moves stay in free 2x2 blocks
        return PlanResult(path=path, cost_m=float(cost), expanded=int(expanded), time_s=time.perf_counter() - t0)


class AStarPlanner(_GridSearchPlanner):
    """A* on the costmap (Algorithm 2): f(n) = g(n) + h(n) (eq. 5.1), octile h (Euclidean with the gradient).
    On a plain costmap it searches by jump points unless ``jump_points=False``: the same optimal cost,
    ``expanded`` then counts jump points. With a cost gradient the step costs differ per cell, so jump points
    do not apply and it searches cells whatever ``jump_points`` says (as documented here)."""

    use_heuristic = True
    name = "A*"

    def __init__(self, *, max_expansions: int | None = None, jump_points: bool = True) -> None:
        super().__init__(max_expansions=max_expansions)
        self.jump_points = bool(jump_points)


class DijkstraPlanner(_GridSearchPlanner):
    """Dijkstra on the inflated costmap (Algorithm 4): the same search with f(n) = g(n) (eq. 5.3)."""

    use_heuristic = False
    name = "Dijkstra"
