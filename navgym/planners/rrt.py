"""RRT (Algorithm 3, eq. 5.2) on the inflated costmap, with goal bias and shortcut smoothing.

Samples are uniform over the free area (a free cell drawn uniformly, then a uniform point inside it),
from a Generator seeded per call, so a seed fixes the path. The nearest tree node comes from a
``scipy.spatial.cKDTree`` rebuilt in batches plus a vectorised scan of the nodes added since. Every edge
is checked cell by cell on the inflated grid (``segment_free_cells``). Once a node lands within
``goal_tolerance_m`` of the goal, the goal is connected exactly (that edge is checked too).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage
from scipy.spatial import cKDTree

from navgym.planners.base import BudgetExhaustedError, NoPathError, PlanResult, check_endpoints, endpoint_xy
from navgym.planners.costmap import Costmap, CostmapCache, as_costmap
from navgym.planners.paths import path_length, segment_free_cells
from navgym.slam.grid import OccupancyGrid

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class RRTConfig:
    step_m: float = 0.25  # epsilon in eq. 5.2
    goal_tolerance_m: float = 0.25
    max_iterations: int = 20_000
    goal_bias: float = 0.05  # probability that q_rand is the goal
    smooth: bool = True
    seed: int = 0
    kdtree_batch: int = 128  # rebuild the KD-tree after this many new nodes

    def __post_init__(self) -> None:
        if not (np.isfinite(self.step_m) and self.step_m > 0):
            raise ValueError(f"step_m must be finite and > 0, got {self.step_m}")
        if not (np.isfinite(self.goal_tolerance_m) and self.goal_tolerance_m > 0):
            raise ValueError(f"goal_tolerance_m must be finite and > 0, got {self.goal_tolerance_m}")
        if self.max_iterations < 1:
            raise ValueError(f"max_iterations must be >= 1, got {self.max_iterations}")
        if not 0.0 <= self.goal_bias < 1.0:
            raise ValueError(f"goal_bias must be in [0, 1), got {self.goal_bias}")
        if self.kdtree_batch < 1:
            raise ValueError(f"kdtree_batch must be >= 1, got {self.kdtree_batch}")


def shortcut(cm: Costmap, path: FloatArray) -> FloatArray:
    """Greedy shortcut smoothing: from each kept vertex jump to the farthest later vertex in free sight."""
    ox, oy, res = cm.origin_xy[0], cm.origin_xy[1], cm.resolution_m
    out = [path[0]]
    i, n = 0, len(path)
    while i < n - 1:
        j = n - 1
        while j > i + 1 and not segment_free_cells(
            cm.free, path[i, 0], path[i, 1], path[j, 0], path[j, 1], ox, oy, res
        ):
            j -= 1
        out.append(path[j])
        i = j
    return np.array(out)


class RRTPlanner:
    """Rapidly-exploring random tree (Algorithm 3). ``expanded`` counts the tree's nodes."""

    name = "RRT"

    def __init__(
        self,
        step_m: float = 0.25,
        goal_tolerance_m: float = 0.25,
        max_iterations: int = 20_000,
        goal_bias: float = 0.05,
        smooth: bool = True,
        seed: int = 0,
        *,
        kdtree_batch: int = 128,
    ) -> None:
        self.config = RRTConfig(step_m, goal_tolerance_m, max_iterations, goal_bias, smooth, seed, kdtree_batch)
        self._cache = CostmapCache()
        self._aux: tuple[Costmap, NDArray[np.int64], NDArray[np.int32]] | None = None

    rewire_radius_m: float = 0.0  # RRT*: > 0 turns on choose-parent and rewiring
    refine_iterations: int = 0  # RRT*: iterations to keep improving after the first solution

    def costmap(self, grid: OccupancyGrid | Costmap) -> Costmap:
        """The costmap ``plan`` searches for ``grid``: a Costmap itself, a grid's default costmap (cached)."""
        return as_costmap(grid, self._cache)

    @staticmethod
    def _choose_parent_and_rewire(
        cm: Costmap,
        nodes: FloatArray,
        parent: NDArray[np.int64],
        cost: FloatArray,
        children: list[list[int]],
        n: int,
        r2: float,
    ) -> None:
        """RRT* (Karaman & Frazzoli 2011): give node n the cheapest collision-free parent within the radius,
        then re-parent every neighbour that gets cheaper through n (and shift its subtree's costs)."""
        ox, oy, res = cm.origin_xy[0], cm.origin_xy[1], cm.resolution_m
        q = nodes[n]
        diff = nodes[:n] - q
        d2 = np.einsum("ij,ij->i", diff, diff)
        near = np.flatnonzero(d2 <= r2)
        if len(near) == 0:
            return
        dn = np.sqrt(d2[near])
        for i in np.argsort(cost[near] + dn, kind="stable"):
            j = int(near[i])
            c = cost[j] + dn[i]
            if c >= cost[n]:
                break
            if segment_free_cells(cm.free, nodes[j, 0], nodes[j, 1], q[0], q[1], ox, oy, res):
                parent[n], cost[n] = j, c
                break
        for i in range(len(near)):
            j = int(near[i])
            c = cost[n] + dn[i]
            if j == parent[n] or c >= cost[j] - 1e-12:
                continue
            if not segment_free_cells(cm.free, q[0], q[1], nodes[j, 0], nodes[j, 1], ox, oy, res):
                continue
            children[parent[j]].remove(j)
            parent[j] = n
            children[n].append(j)
            delta = c - cost[j]
            stack = [j]
            while stack:  # the whole subtree of j gets cheaper by delta
                m = stack.pop()
                cost[m] += delta
                stack.extend(children[m])

    def _free_cells(self, cm: Costmap) -> tuple[NDArray[np.int64], NDArray[np.int32]]:
        if self._aux is None or self._aux[0] is not cm:
            # 4-connected labels: a segment can only pass between cells sharing an edge (corner crossings
            # need all four cells free), so different labels mean no collision-free polyline exists.
            labels, _ = ndimage.label(cm.free)
            self._aux = (cm, np.flatnonzero(cm.free), labels)
        return self._aux[1], self._aux[2]

    def plan(
        self, grid: OccupancyGrid | Costmap, start: Any, goal: Any, rng: np.random.Generator | None = None
    ) -> PlanResult:
        """Plan with ``default_rng(seed)`` (same seed, same path) unless a Generator is passed."""
        t0 = time.perf_counter()
        cfg = self.config
        s_xy, g_xy = endpoint_xy(start, "start"), endpoint_xy(goal, "goal")
        cm = self.costmap(grid)
        (sr, sc), (gr, gc) = check_endpoints(cm, s_xy, g_xy)
        free_idx, labels = self._free_cells(cm)
        where = f"from ({s_xy[0]:.3f}, {s_xy[1]:.3f}) to ({g_xy[0]:.3f}, {g_xy[1]:.3f})"
        if labels[sr, sc] != labels[gr, gc]:
            raise NoPathError(f"RRT: no path {where}: start and goal are in different free regions")
        rng = rng if rng is not None else np.random.default_rng(cfg.seed)
        ox, oy, res = cm.origin_xy[0], cm.origin_xy[1], cm.resolution_m
        w = cm.shape[1]
        nodes = np.empty((cfg.max_iterations + 1, 2))
        parent = np.full(cfg.max_iterations + 1, -1, dtype=np.int64)
        cost = np.zeros(cfg.max_iterations + 1)  # cost-to-come along the tree (RRT*)
        children: list[list[int]] = [[]]
        nodes[0] = s_xy  # tree <- initialize tree with (start) (line 2)
        n = 1
        tree, n_tree = None, 0
        goal_links: list[int] = []  # nodes within tolerance whose edge to the goal is free
        stop_at = cfg.max_iterations
        if np.hypot(*(g_xy - s_xy)) < cfg.goal_tolerance_m and segment_free_cells(
            cm.free, s_xy[0], s_xy[1], g_xy[0], g_xy[1], ox, oy, res
        ):
            goal_links, stop_at = [0], 0
        r2 = self.rewire_radius_m**2
        it = 0
        while it < stop_at:
            k = min(512, stop_at - it)
            u_bias = rng.random(k)
            cells = free_idx[rng.integers(len(free_idx), size=k)]
            offs = rng.random((k, 2))
            q_rand_all = np.stack(
                [ox + (cells % w + offs[:, 0]) * res, oy + (cells // w + offs[:, 1]) * res], axis=1
            )  # uniform over the free area (line 4)
            q_rand_all[u_bias < cfg.goal_bias] = g_xy
            for q_rand in q_rand_all:
                it += 1
                if it > stop_at:
                    break
                if n - n_tree >= cfg.kdtree_batch:
                    tree, n_tree = cKDTree(nodes[:n]), n
                # nearest node (line 5): KD-tree over the first n_tree nodes, a scan over the rest
                best, best_d2 = -1, np.inf
                if tree is not None:
                    d, best = tree.query(q_rand)
                    best_d2 = d * d
                if n > n_tree:
                    tail = nodes[n_tree:n] - q_rand
                    d2 = np.einsum("ij,ij->i", tail, tail)
                    j = int(np.argmin(d2))
                    if d2[j] < best_d2:
                        best, best_d2 = n_tree + j, d2[j]
                q_near = nodes[best]
                dist = np.sqrt(best_d2)
                if dist == 0.0:
                    continue
                # steer (line 6, eq. 5.2): q_new = q_near + (q_rand - q_near) / ||q_rand - q_near|| eps
                q_new = q_rand if dist <= cfg.step_m else q_near + (q_rand - q_near) / dist * cfg.step_m
                if not segment_free_cells(cm.free, q_near[0], q_near[1], q_new[0], q_new[1], ox, oy, res):
                    continue  # is_collision (line 7)
                nodes[n], parent[n], cost[n] = q_new, best, cost[best] + np.hypot(*(q_new - q_near))
                children.append([])
                if r2 > 0:
                    self._choose_parent_and_rewire(cm, nodes, parent, cost, children, n, r2)
                children[parent[n]].append(n)  # add node and edge (line 8)
                n += 1
                # within tolerance (line 9): connect to the goal exactly, if that edge is free too
                if np.hypot(q_new[0] - g_xy[0], q_new[1] - g_xy[1]) < cfg.goal_tolerance_m:
                    if segment_free_cells(cm.free, q_new[0], q_new[1], g_xy[0], g_xy[1], ox, oy, res):
                        if not goal_links:
                            stop_at = min(cfg.max_iterations, it + self.refine_iterations)
                        goal_links.append(n - 1)
        if not goal_links:
            raise BudgetExhaustedError(f"RRT: max_iterations={cfg.max_iterations} reached {where} ({n} nodes)")
        last = min(goal_links, key=lambda i: cost[i] + float(np.hypot(*(nodes[i] - g_xy))))
        chain = [last]
        while parent[chain[-1]] >= 0:  # reconstruct path from tree (line 10)
            chain.append(int(parent[chain[-1]]))
        nodes = np.vstack([nodes[:n], g_xy])
        chain.insert(0, n)
        n += 1
        raw = nodes[chain[::-1]].copy()
        raw[0], raw[-1] = s_xy, g_xy
        raw_cost = path_length(raw)
        path = shortcut(cm, raw) if cfg.smooth else raw
        return PlanResult(
            path=path,
            cost_m=path_length(path),
            expanded=n,
            time_s=time.perf_counter() - t0,
            raw_path=raw,
            raw_cost_m=raw_cost,
        )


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
