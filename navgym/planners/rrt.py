"""RRT (Algorithm 3, eq. 5.2), RRT* and RRT-Connect on the costmap, with goal bias and shortcut smoothing.

Samples are uniform over the free area (a free cell drawn uniformly, then a uniform point inside it), from a
Generator seeded per call, so a seed fixes the path. The whole loop (sampling, nearest neighbour, steer,
edge checks cell by cell on the costmap, RRT* rewiring, RRT-Connect's two trees) is compiled in
``navgym.planners.rrt_kernels``; ``navgym.planners.rrt_reference`` is the plain-Python version the tests
compare it with (same seed, same tree). Once an RRT node lands within ``goal_tolerance_m`` of the goal, the
goal is connected exactly (that edge is checked too); RRT-Connect grows a second tree from the goal instead.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from navgym.planners.base import BudgetExhaustedError, NoPathError, PlanResult, check_endpoints, endpoint_xy
from navgym.planners.costmap import Costmap, CostmapCache, as_costmap
from navgym.planners.paths import path_length
from navgym.planners.rrt_kernels import rrt_connect_grow, rrt_grow, shortcut_kernel
from navgym.slam.grid import OccupancyGrid

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class RRTConfig:
    step_m: float = 0.25  # epsilon in eq. 5.2
    goal_tolerance_m: float = 0.25
    max_iterations: int = 20_000
    goal_bias: float = 0.05  # probability that q_rand is the goal (RRT, RRT*; RRT-Connect ignores it)
    smooth: bool = True
    seed: int = 0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.step_m) and self.step_m > 0):
            raise ValueError(f"step_m must be finite and > 0, got {self.step_m}")
        if not (np.isfinite(self.goal_tolerance_m) and self.goal_tolerance_m > 0):
            raise ValueError(f"goal_tolerance_m must be finite and > 0, got {self.goal_tolerance_m}")
        if self.max_iterations < 1:
            raise ValueError(f"max_iterations must be >= 1, got {self.max_iterations}")
        if not 0.0 <= self.goal_bias < 1.0:
            raise ValueError(f"goal_bias must be in [0, 1), got {self.goal_bias}")


def shortcut(cm: Costmap, path: FloatArray) -> FloatArray:
    """Greedy shortcut smoothing: from each kept vertex jump to the farthest later vertex in free sight."""
    p = np.ascontiguousarray(path, dtype=np.float64)
    return shortcut_kernel(cm.free, p, cm.origin_xy[0], cm.origin_xy[1], cm.resolution_m)  # type: ignore[no-any-return]


def chain_to_root(parent: NDArray[np.int64], i: int) -> list[int]:
    """Node indices from ``i`` up to the root (parent -1)."""
    chain = [int(i)]
    while parent[chain[-1]] >= 0:
        chain.append(int(parent[chain[-1]]))
    return chain


class RRTPlanner:
    """Rapidly-exploring random tree (Algorithm 3). ``expanded`` counts the tree's nodes (with the goal)."""

    name = "RRT"
    rewire_radius_m: float = 0.0  # RRT*: > 0 turns on choose-parent and rewiring
    refine_iterations: int = 0  # RRT*: iterations to keep improving after the first solution

    def __init__(
        self,
        step_m: float = 0.25,
        goal_tolerance_m: float = 0.25,
        max_iterations: int = 20_000,
        goal_bias: float = 0.05,
        smooth: bool = True,
        seed: int = 0,
    ) -> None:
        self.config = RRTConfig(step_m, goal_tolerance_m, max_iterations, goal_bias, smooth, seed)
        self._cache = CostmapCache()
        self._aux: tuple[Costmap, NDArray[np.int64], NDArray[np.int32]] | None = None

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_cache"], state["_aux"] = None, None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._cache = CostmapCache()

    def costmap(self, grid: OccupancyGrid | Costmap) -> Costmap:
        """The costmap ``plan`` searches for ``grid``: a Costmap itself, a grid's default costmap (cached)."""
        return as_costmap(grid, self._cache)

    def free_cells(self, cm: Costmap) -> tuple[NDArray[np.int64], NDArray[np.int32]]:
        """(flat indices of the free cells, 4-connected labels of the free space), cached per costmap."""
        if self._aux is None or self._aux[0] is not cm:
            # 4-connected labels: a segment can only pass between cells sharing an edge (corner crossings
            # need all four cells free), so different labels mean no collision-free polyline exists.
            labels, _ = ndimage.label(cm.free)
            self._aux = (cm, np.flatnonzero(cm.free), labels)
        return self._aux[1], self._aux[2]

    def _prepare(
        self, grid: OccupancyGrid | Costmap, start: Any, goal: Any, rng: np.random.Generator | None
    ) -> tuple[Costmap, FloatArray, FloatArray, str, tuple]:
        """(costmap, start xy, goal xy, "from ... to ..." for messages, the kernels' leading arguments (free,
        free_idx, rng, (ox, oy, res), start, goal)); ``rng`` None: ``default_rng(config.seed)``. Raises as
        ``check_endpoints``, and NoPathError when start and goal are in different free regions."""
        s_xy, g_xy = endpoint_xy(start, "start"), endpoint_xy(goal, "goal")
        cm = self.costmap(grid)
        (sr, sc), (gr, gc) = check_endpoints(cm, s_xy, g_xy)
        free_idx, labels = self.free_cells(cm)
        where = f"from ({s_xy[0]:.3f}, {s_xy[1]:.3f}) to ({g_xy[0]:.3f}, {g_xy[1]:.3f})"
        if labels[sr, sc] != labels[gr, gc]:
            raise NoPathError(f"{self.name}: no path {where}: start and goal are in different free regions")
        free = cm.free if cm.free.flags.c_contiguous else np.ascontiguousarray(cm.free)
        rng = rng if rng is not None else np.random.default_rng(self.config.seed)
        args = (
            free,
            free_idx,
            rng,
            (cm.origin_xy[0], cm.origin_xy[1], cm.resolution_m),
            (float(s_xy[0]), float(s_xy[1])),
            (float(g_xy[0]), float(g_xy[1])),
        )
        return cm, s_xy, g_xy, where, args

    def _result(self, cm: Costmap, raw: FloatArray, expanded: int, t0: float) -> PlanResult:
        raw_cost = path_length(raw)
        path = shortcut(cm, raw) if self.config.smooth else raw
        return PlanResult(
            path=path,
            cost_m=path_length(path),
            expanded=int(expanded),
            time_s=time.perf_counter() - t0,
            raw_path=raw,
            raw_cost_m=raw_cost,
        )

    def plan(
        self, grid: OccupancyGrid | Costmap, start: Any, goal: Any, rng: np.random.Generator | None = None
    ) -> PlanResult:
        """Plan with ``default_rng(seed)`` (same seed, same path) unless a Generator is passed."""
        t0 = time.perf_counter()
        cm, s_xy, g_xy, where, args = self._prepare(grid, start, goal, rng)
        raw, expanded = self._grow(cm, s_xy, g_xy, where, args)
        return self._result(cm, raw, expanded, t0)

    def _grow(self, cm: Costmap, s_xy: FloatArray, g_xy: FloatArray, where: str, args: tuple) -> tuple[FloatArray, int]:
        """(raw path start..goal, nodes counted as expanded) from the kernel; ``_prepare``'s outputs in."""
        cfg = self.config
        cap = cfg.max_iterations + 1
        nodes, parent, cost = np.empty((cap, 2)), np.empty(cap, dtype=np.int64), np.empty(cap)
        links = np.empty(cap, dtype=np.int64)
        n, n_links, _ = rrt_grow(  # type: ignore[call-arg] # numba Dispatcher
            *args,
            (
                cfg.step_m,
                cfg.goal_tolerance_m,
                cfg.max_iterations,
                cfg.goal_bias,
                self.refine_iterations,
                self.rewire_radius_m,
            ),
            max(cfg.step_m, cm.resolution_m),
            nodes,
            parent,
            cost,
            links,
        )
        if n_links == 0:
            raise BudgetExhaustedError(f"{self.name}: max_iterations={cfg.max_iterations} reached {where} ({n} nodes)")
        ln = links[:n_links]
        to_goal = cost[ln] + np.sqrt(((nodes[ln] - g_xy) ** 2).sum(axis=1))
        last = int(ln[int(np.argmin(to_goal))])  # cheapest goal link (the first one for plain RRT)
        raw = np.vstack([nodes[chain_to_root(parent, last)[::-1]], g_xy])  # reconstruct path (line 10)
        raw[0] = s_xy
        return raw, n + 1


class RRTStarPlanner(RRTPlanner):
    """RRT* (an extra beyond Algorithm 3): RRT's sampling, nearest and steer (so the node set matches RRT's
    for the same seed) plus choose-parent and rewiring within ``rewire_radius_m``, then
    ``refine_iterations`` more iterations after the first solution."""

    name = "RRT*"

    def __init__(self, *args: Any, rewire_radius_m: float = 0.5, refine_iterations: int = 2000, **kw: Any) -> None:
        super().__init__(*args, **kw)
        if not (np.isfinite(rewire_radius_m) and rewire_radius_m > 0):
            raise ValueError(f"rewire_radius_m must be finite and > 0, got {rewire_radius_m}")
        if refine_iterations < 0:
            raise ValueError(f"refine_iterations must be >= 0, got {refine_iterations}")
        self.rewire_radius_m = float(rewire_radius_m)
        self.refine_iterations = int(refine_iterations)


class RRTConnectPlanner(RRTPlanner):
    """RRT-Connect (Kuffner & LaValle 2000): a tree from the start and one from the goal, each iteration
    extends one toward a uniform free sample and connects the other toward the new node (step ``step_m``
    per extend); ``goal_bias`` and ``goal_tolerance_m`` are unused (the trees meet exactly).
    ``max_iterations`` bounds the samples; ``expanded`` counts the nodes of both trees."""

    name = "RRT-Connect"

    def _grow(self, cm: Costmap, s_xy: FloatArray, g_xy: FloatArray, where: str, args: tuple) -> tuple[FloatArray, int]:
        cfg = self.config
        h, w = cm.shape
        cap = 2 * cfg.max_iterations + math.ceil(math.hypot(h, w) * cm.resolution_m / cfg.step_m) + 8
        na_, pa = np.empty((cap, 2)), np.empty(cap, dtype=np.int64)
        nb_, pb = np.empty((cap, 2)), np.empty(cap, dtype=np.int64)
        found, na, nb, ja, jb = rrt_connect_grow(  # type: ignore[call-arg] # numba Dispatcher
            *args,
            cfg.step_m,
            cfg.max_iterations,
            max(cfg.step_m, cm.resolution_m),
            na_,
            pa,
            nb_,
            pb,
        )
        if not found:
            raise BudgetExhaustedError(
                f"{self.name}: max_iterations={cfg.max_iterations} reached {where} ({na + nb} nodes)"
            )
        raw = connect_path(na_, pa, ja, nb_, pb, jb)
        raw[0], raw[-1] = s_xy, g_xy
        return raw, na + nb


def connect_path(
    nodes_a: FloatArray, parent_a: NDArray[np.int64], ja: int, nodes_b: FloatArray, parent_b: NDArray[np.int64], jb: int
) -> FloatArray:
    """Start tree root .. meeting node, then the goal tree from the meeting node (same point, once) to its root."""
    a = nodes_a[chain_to_root(parent_a, ja)[::-1]]
    b = nodes_b[chain_to_root(parent_b, jb)[1:]]
    return np.vstack([a, b]) if len(b) else a.copy()
