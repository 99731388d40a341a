"""Compile the planning kernels before anything is timed.

The grid-search, costmap and path kernels are numba functions cached on disk; after an install or an edit
of their module the first call compiles them (about 30 s cold on two cores). A planning call that paid for
that compile would report seconds instead of milliseconds, so every evaluation that reports plan times
calls :func:`warm_up_kernels` first: it runs one real :class:`~navgym.agents.PlannerAgent` step per planner
on a small synthetic map, through the agent's public API only, so exactly the kernels (and argument types)
of the timed calls are compiled. It says so once per process in the log ("compiling kernels, once").
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterable
from typing import Any

import numpy as np

log = logging.getLogger(__name__)

__all__ = ["warm_up_kernels"]

_WARM: set[str] = set()  # planners whose kernels this process has compiled (or loaded from the cache)


class _MapOnlyEnv:
    """The two wrapper attributes a PlannerAgent reads: the live map and the goal."""

    def __init__(self, grid: Any, goal_xy: np.ndarray) -> None:
        self.occupancy_grid = grid
        self.goal_xy = goal_xy

    def get_wrapper_attr(self, name: str) -> Any:
        if name in ("occupancy_grid", "goal_xy"):
            return getattr(self, name)
        raise AttributeError(name)


def warm_up_kernels(planners: Iterable[str] = ("astar", "dijkstra", "rrt")) -> float:
    """Compile (or load from numba's cache) what a :class:`PlannerAgent` with each of ``planners`` runs when
    it plans; a planner already warmed in this process is skipped. Returns the seconds it took."""
    from navgym.agents.planner_agent import PlannerAgent
    from navgym.slam.grid import OccupancyGrid

    todo = [p for p in dict.fromkeys(planners) if p not in _WARM]
    if not todo:
        return 0.0
    if not _WARM:
        log.info("compiling kernels, once (up to ~30 s after an install or an update; cached afterwards)")
    t0 = time.perf_counter()
    cells = np.zeros((40, 40), dtype=np.int16)  # 2 m x 2 m of free space with one block and an unknown strip
    cells[15:25, 15:25] = 100
    cells[:, 36:] = -1
    grid = OccupancyGrid.from_array(cells, 0.05)
    obs = {
        "pose": np.array([0.3, 0.3, 0.0], dtype=np.float32),
        "scan": np.zeros(360, dtype=np.float32),
        "valid": np.zeros(360, dtype=np.int8),
    }
    for name in todo:
        agent = PlannerAgent(name)
        agent.reset(_MapOnlyEnv(grid, np.array([1.9, 1.7])), obs, {})
        agent.act(obs)  # plans on the known map and through the unknown strip
        _WARM.add(name)
    dt = time.perf_counter() - t0
    log.debug("planning kernels %s ready in %.1f s", todo, dt)
    return dt
