"""Path planners on the occupancy grid (design document chapter 5): A*, Dijkstra, RRT behind one
``plan(costmap_or_grid, start, goal) -> PlanResult`` call, with typed failures. Costmaps inflate, planners
search (Nav2's split): see ``navgym.planners.costmap``. Pure numpy/scipy/numba."""

from navgym.planners.base import (
    BudgetExhaustedError,
    GoalOccupiedError,
    NoPathError,
    OutOfMapError,
    Planner,
    PlanningError,
    PlanResult,
    StartOccupiedError,
    make_planner,
)
from navgym.planners.costmap import (
    Costmap,
    CostmapCache,
    CostmapConfig,
    as_costmap,
    build_costmap,
    costmap_from_grid,
)
from navgym.planners.grid_search import AStarPlanner, DijkstraPlanner
from navgym.planners.paths import densify, path_collides, path_length, resample_path
from navgym.planners.rrt import RRTConfig, RRTConnectPlanner, RRTPlanner, RRTStarPlanner

__all__ = [
    "AStarPlanner",
    "BudgetExhaustedError",
    "Costmap",
    "CostmapCache",
    "CostmapConfig",
    "DijkstraPlanner",
    "GoalOccupiedError",
    "NoPathError",
    "OutOfMapError",
    "PlanResult",
    "Planner",
    "PlanningError",
    "RRTConfig",
    "RRTConnectPlanner",
    "RRTPlanner",
    "RRTStarPlanner",
    "StartOccupiedError",
    "as_costmap",
    "build_costmap",
    "costmap_from_grid",
    "densify",
    "make_planner",
    "path_collides",
    "path_length",
    "resample_path",
]
