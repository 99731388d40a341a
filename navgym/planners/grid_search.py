"""A* (Algorithm 2, eq. 5.1) and Dijkstra (Algorithm 4, eq. 5.3): one search, two heuristics.

8-connected grid, step cost ``res`` (orthogonal) or ``sqrt(2) res`` (diagonal), times
``1 + w (p_a + p_b) / 2`` when the costmap's cost gradient is on; a diagonal step is allowed only if
both orthogonal cells beside it are free (no corner cutting). A* uses the Euclidean heuristic
h(n) = res ||n - goal|| (admissible and consistent, since every step costs at least its length);
Dijkstra is the same loop with h = 0. The inner loop is compiled with numba: a binary heap with lazy
deletion, ties on f broken toward larger g.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from navgym.constants import ROBOT_RADIUS_M
from navgym.planners.base import (
    BudgetExhaustedError,
    NoPathError,
    PlanResult,
    check_endpoints,
    endpoint_xy,
)
from navgym.planners.costmap import Costmap, CostmapCache, CostmapConfig
from navgym.slam.grid import OccupancyGrid

_SQRT2 = math.sqrt(2.0)
FOUND, EXHAUSTED, BUDGET, OVERFLOW = 0, 1, 2, 3


@numba.njit(cache=True, nogil=True, boundscheck=False)
def grid_search(
    free: NDArray[np.bool_],
    penalty: NDArray[np.float64],
    weight: float,
    sr: int,
    sc: int,
    gr: int,
    gc: int,
    res: float,
    use_heuristic: bool,
    max_expansions: int,
    queue_factor: int = 2,
) -> tuple[int, float, int, NDArray[np.int64]]:
    """(status, cost, expanded, cells (K, 2) start..goal). status: 0 found, 1 open set empty, 2 budget,
    3 queue overflow (call again with ``queue_factor=8``, a bound that cannot overflow).

    ``penalty`` is (H, W) or (0, 0) for none. The open set is a binary heap of (f, g, node) rows with lazy
    deletion, ties on f broken toward larger g. With h = 0 and no penalty (Dijkstra on two step lengths)
    the same loop uses two FIFO queues instead, one per step length: nodes leave in nondecreasing g, so
    each queue receives nondecreasing keys g + step and the smaller head is the exact minimum.
    """
    h_, w_ = free.shape
    wp = w_ + 2  # work on a copy padded with one blocked cell per side: no bounds checks per neighbour
    fr = np.zeros((h_ + 2) * wp, dtype=np.bool_)
    for r in range(h_):
        for c in range(w_):
            fr[(r + 1) * wp + c + 1] = free[r, c]
    has_pen = penalty.shape[0] == h_ and penalty.shape[1] == w_ and weight > 0.0
    fifo = not use_heuristic and not has_pen
    n_cells = (h_ + 2) * wp
    g = np.full(n_cells, np.inf)
    parent = np.full(n_cells, -1, dtype=np.int64)
    closed = np.zeros(n_cells, dtype=np.bool_)
    off = (wp, -wp, 1, -1, wp + 1, wp - 1, -wp + 1, -wp - 1)  # 8 neighbours; 4..7 are diagonal
    d_r = (1, -1, 0, 0, 1, 1, -1, -1)
    d_c = (0, 0, 1, -1, 1, -1, 1, -1)
    step_d = _SQRT2 * res
    start, goal = (sr + 1) * wp + sc + 1, (gr + 1) * wp + gc + 1
    g[start] = 0.0
    # queues are sized once (no array is rebound inside the loop, which keeps numba's refcounting out of it)
    cap = queue_factor * n_cells + 1 if not fifo else 1  # each node is pushed at most 8 times
    heap = np.empty((cap, 3))  # rows (f, g, node)
    heap[0, 0] = res * math.sqrt((sr - gr) ** 2 + (sc - gc) ** 2) if use_heuristic else 0.0  # f = g + h (5.1)
    heap[0, 1], heap[0, 2] = 0.0, start
    size = 1
    qcap = (queue_factor * n_cells) // 2 + 1 if fifo else 1  # each node enters each queue <= 4 times
    qa, qb = np.empty((qcap, 2)), np.empty((qcap, 2))  # rows (g, node): orthogonal / diagonal arrivals
    a_head, a_tail, b_head, b_tail = 0, 0, 0, 0
    if fifo:
        qa[0, 0], qa[0, 1], a_tail, size = 0.0, start, 1, 0
    expanded = 0
    status = EXHAUSTED
    while size > 0 or a_head < a_tail or b_head < b_tail:
        if fifo:  # the smaller head of the two sorted queues
            if b_head >= b_tail or (a_head < a_tail and qa[a_head, 0] <= qb[b_head, 0]):
                gn, n = qa[a_head, 0], int(qa[a_head, 1])
                a_head += 1
            else:
                gn, n = qb[b_head, 0], int(qb[b_head, 1])
                b_head += 1
        else:  # pop the lowest f (Algorithm 2 line 10), then sift the last row down
            gn, n = heap[0, 1], int(heap[0, 2])
            size -= 1
            lf, lg, ln = heap[size, 0], heap[size, 1], heap[size, 2]
            i = 0
            while True:
                a = 2 * i + 1
                if a >= size:
                    break
                b = a + 1
                if b < size and (heap[b, 0] < heap[a, 0] or (heap[b, 0] == heap[a, 0] and heap[b, 1] > heap[a, 1])):
                    a = b
                if heap[a, 0] < lf or (heap[a, 0] == lf and heap[a, 1] > lg):
                    heap[i, 0], heap[i, 1], heap[i, 2] = heap[a, 0], heap[a, 1], heap[a, 2]
                    i = a
                else:
                    break
            heap[i, 0], heap[i, 1], heap[i, 2] = lf, lg, ln
        if closed[n] or gn > g[n]:
            continue  # stale entry (lazy deletion)
        closed[n] = True
        expanded += 1
        if n == goal:
            status = FOUND
            break
        if max_expansions > 0 and expanded >= max_expansions:
            status = BUDGET
            break
        r, c = n // wp, n % wp
        for k in range(8):  # Algorithm 2 line 14: each 8-connected neighbour
            m = n + off[k]
            if not fr[m]:
                continue
            if k >= 4:
                if not (fr[n + off[k] - d_c[k]] and fr[n + d_c[k]]):
                    continue  # no corner cutting: both orthogonal cells beside a diagonal step must be free
                step = step_d
            else:
                step = res
            if has_pen:
                step *= 1.0 + weight * 0.5 * (penalty[r - 1, c - 1] + penalty[r - 1 + d_r[k], c - 1 + d_c[k]])
            ng = gn + step  # tentative g (line 15)
            if ng >= g[m]:
                continue
            g[m] = ng
            parent[m] = n
            if fifo:
                if a_tail == qcap or b_tail == qcap:
                    return OVERFLOW, np.inf, expanded, np.zeros((0, 2), dtype=np.int64)
                if k >= 4:
                    qb[b_tail, 0], qb[b_tail, 1] = ng, m
                    b_tail += 1
                else:
                    qa[a_tail, 0], qa[a_tail, 1] = ng, m
                    a_tail += 1
                continue
            f = ng
            if use_heuristic:
                dr, dc = r + d_r[k] - gr - 1, c + d_c[k] - gc - 1
                f += res * math.sqrt(dr * dr + dc * dc)
            if size == cap:
                return OVERFLOW, np.inf, expanded, np.zeros((0, 2), dtype=np.int64)
            j = size
            size += 1
            while j > 0:  # sift up
                p = (j - 1) >> 1
                if f < heap[p, 0] or (f == heap[p, 0] and ng > heap[p, 1]):
                    heap[j, 0], heap[j, 1], heap[j, 2] = heap[p, 0], heap[p, 1], heap[p, 2]
                    j = p
                else:
                    break
            heap[j, 0], heap[j, 1], heap[j, 2] = f, ng, m
    if status != FOUND:
        return status, np.inf, expanded, np.zeros((0, 2), dtype=np.int64)
    k = 1
    n = goal
    while n != start:
        n = parent[n]
        k += 1
    cells = np.empty((k, 2), dtype=np.int64)
    n = goal
    for i in range(k - 1, -1, -1):  # reconstruct path (line 12)
        cells[i, 0], cells[i, 1] = n // wp - 1, n % wp - 1
        n = parent[n]
    return FOUND, g[goal], expanded, cells


class _GridSearchPlanner:
    """Shared shell of A* and Dijkstra; ``use_heuristic`` is the only difference."""

    use_heuristic: bool = True
    name: str = "grid"

    def __init__(
        self,
        inflation_radius_m: float = ROBOT_RADIUS_M,
        unknown_traversable: bool = False,
        *,
        gradient_radius_m: float = 0.0,
        cost_scaling_per_m: float = 3.0,
        gradient_weight: float = 1.0,
        occupied_threshold: int = 50,
        inflate_unknown: bool = False,
        max_expansions: int | None = None,
    ) -> None:
        self.costmap_config = CostmapConfig(
            occupied_threshold=occupied_threshold,
            unknown_traversable=unknown_traversable,
            inflation_radius_m=inflation_radius_m,
            inflate_unknown=inflate_unknown,
            gradient_radius_m=gradient_radius_m,
            cost_scaling_per_m=cost_scaling_per_m,
            gradient_weight=gradient_weight,
        )
        if max_expansions is not None and max_expansions < 1:
            raise ValueError(f"max_expansions must be None or >= 1, got {max_expansions}")
        self.max_expansions = max_expansions
        self._cache = CostmapCache()

    def costmap(self, grid: OccupancyGrid | Costmap) -> Costmap:
        """The (cached) costmap this planner searches for ``grid``."""
        return self._cache.get(grid, self.costmap_config)

    def plan(self, grid: OccupancyGrid | Costmap, start: Any, goal: Any) -> PlanResult:
        t0 = time.perf_counter()
        s_xy, g_xy = endpoint_xy(start, "start"), endpoint_xy(goal, "goal")
        cm = self.costmap(grid)
        (sr, sc), (gr, gc) = check_endpoints(cm, s_xy, g_xy)
        pen = cm.penalty if cm.penalty is not None else np.zeros((0, 0))
        free = np.ascontiguousarray(cm.free, dtype=np.bool_)  # one compiled signature for every caller
        pen = np.ascontiguousarray(pen, dtype=np.float64)
        args = (free, pen, float(cm.config.gradient_weight), sr, sc, gr, gc, cm.resolution_m, self.use_heuristic)
        status, cost, expanded, cells = grid_search(*args, self.max_expansions or 0, 2)
        if status == OVERFLOW:
            status, cost, expanded, cells = grid_search(*args, self.max_expansions or 0, 8)
        where = f"from ({s_xy[0]:.3f}, {s_xy[1]:.3f}) to ({g_xy[0]:.3f}, {g_xy[1]:.3f})"
        if status == BUDGET:
            raise BudgetExhaustedError(f"{self.name}: max_expansions={self.max_expansions} reached {where}")
        if status != FOUND:
            raise NoPathError(f"{self.name}: no path {where} ({expanded} cells reachable)")
        path = cm.cell_to_world(cells)
        if len(path) == 1:
            path = np.vstack([path, path])
        path[0], path[-1] = s_xy, g_xy  # exact endpoints; the first/last moves stay in free 2x2 blocks
        return PlanResult(path=path, cost_m=float(cost), expanded=int(expanded), time_s=time.perf_counter() - t0)


class AStarPlanner(_GridSearchPlanner):
    """A* on the inflated costmap (Algorithm 2): f(n) = g(n) + h(n), Euclidean h (eq. 5.1)."""

    use_heuristic = True
    name = "A*"


class DijkstraPlanner(_GridSearchPlanner):
    """Dijkstra on the inflated costmap (Algorithm 4): the same search with f(n) = g(n) (eq. 5.3)."""

    use_heuristic = False
    name = "Dijkstra"
