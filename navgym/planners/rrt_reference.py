"""Plain-Python RRT / RRT* / RRT-Connect: the reference the compiled loops (``navgym.planners.rrt_kernels``)
are tested against. Same draws from the Generator in the same order, a linear nearest-neighbour scan (lowest
index on ties), the same float expressions, so for one seed it grows the same tree. Slow (a Python loop per
sample); for tests and teaching only."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from navgym.planners.costmap import Costmap
from navgym.planners.paths import segment_free_cells

FloatArray = NDArray[np.float64]


def _sample(
    rng: np.random.Generator, free_idx: NDArray[np.int64], w: int, cm: Costmap, goal_bias: float, g: FloatArray
):
    if goal_bias > 0.0 and rng.random() < goal_bias:
        return float(g[0]), float(g[1])
    n = len(free_idx)
    k = min(int(rng.random() * n), n - 1)
    cell = int(free_idx[k])
    ox, oy, res = cm.origin_xy[0], cm.origin_xy[1], cm.resolution_m
    x = ox + (cell % w + rng.random()) * res
    y = oy + (cell // w + rng.random()) * res
    return x, y


def _nearest(nodes: list[tuple[float, float]], qx: float, qy: float) -> tuple[int, float]:
    best, bd2 = -1, math.inf
    for i, (x, y) in enumerate(nodes):
        dx, dy = x - qx, y - qy
        d2 = dx * dx + dy * dy
        if d2 < bd2:
            best, bd2 = i, d2
    return best, bd2


def _steer(qn: tuple[float, float], qx: float, qy: float, d2: float, step: float) -> tuple[float, float]:
    dist = math.sqrt(d2)  # eq. 5.2
    if dist <= step:
        return qx, qy
    return qn[0] + (qx - qn[0]) / dist * step, qn[1] + (qy - qn[1]) / dist * step


def _free(cm: Costmap, a: tuple[float, float], b: tuple[float, float]) -> bool:
    return bool(segment_free_cells(cm.free, a[0], a[1], b[0], b[1], cm.origin_xy[0], cm.origin_xy[1], cm.resolution_m))


def rrt_reference(
    cm: Costmap,
    start: FloatArray,
    goal: FloatArray,
    rng: np.random.Generator,
    *,
    step_m: float,
    goal_tolerance_m: float,
    max_iterations: int,
    goal_bias: float,
    rewire_radius_m: float = 0.0,
    refine_iterations: int = 0,
) -> tuple[FloatArray, NDArray[np.int64], FloatArray, list[int]]:
    """(nodes, parent, cost, goal links) of the tree ``rrt_grow`` builds for the same inputs."""
    free_idx = np.flatnonzero(cm.free)
    w = cm.shape[1]
    s, g = (float(start[0]), float(start[1])), (float(goal[0]), float(goal[1]))
    nodes, parent, cost = [s], [-1], [0.0]
    children: list[list[int]] = [[]]
    links: list[int] = []
    if math.sqrt((g[0] - s[0]) ** 2 + (g[1] - s[1]) ** 2) < goal_tolerance_m and _free(cm, s, g):
        return np.array(nodes), np.array(parent), np.array(cost), [0]
    r2 = rewire_radius_m * rewire_radius_m
    stop_at, it = max_iterations, 0
    while it < stop_at:
        it += 1
        qx, qy = _sample(rng, free_idx, w, cm, goal_bias, goal)
        best, d2 = _nearest(nodes, qx, qy)
        if d2 == 0.0:
            continue
        qn = nodes[best]
        q = _steer(qn, qx, qy, d2, step_m)
        if not _free(cm, qn, q):
            continue
        n = len(nodes)
        ex, ey = q[0] - qn[0], q[1] - qn[1]
        par, c_n = best, cost[best] + math.sqrt(ex * ex + ey * ey)
        if r2 > 0.0:
            near = []
            for i, (x, y) in enumerate(nodes):
                ddx, ddy = x - q[0], y - q[1]
                dd = ddx * ddx + ddy * ddy
                if dd <= r2:
                    near.append((i, math.sqrt(dd)))
            for i, d in sorted(near, key=lambda t: cost[t[0]] + t[1]):  # stable: index order on ties
                if cost[i] + d >= c_n:
                    break
                if _free(cm, nodes[i], q):
                    par, c_n = i, cost[i] + d
                    break
        nodes.append(q)
        parent.append(par)
        cost.append(c_n)
        children.append([])
        children[par].append(n)
        if r2 > 0.0:
            for i, d in near:
                c = cost[n] + d
                if i == parent[n] or c >= cost[i] - 1e-12:
                    continue
                if not _free(cm, q, nodes[i]):
                    continue
                children[parent[i]].remove(i)
                parent[i] = n
                children[n].append(i)
                delta = c - cost[i]
                stack = [i]
                while stack:
                    m = stack.pop()
                    cost[m] += delta
                    stack.extend(children[m])
        gdx, gdy = q[0] - g[0], q[1] - g[1]
        if math.sqrt(gdx * gdx + gdy * gdy) < goal_tolerance_m and _free(cm, q, g):
            if not links:
                stop_at = min(max_iterations, it + refine_iterations)
            links.append(n)
    return np.array(nodes), np.array(parent, dtype=np.int64), np.array(cost), links


def _extend(cm: Costmap, nodes: list, parent: list, qx: float, qy: float, step: float) -> int:
    """0 trapped, 1 advanced, 2 reached (as ``rrt_kernels``)."""
    best, d2 = _nearest(nodes, qx, qy)
    if d2 == 0.0:
        return 2
    qn = nodes[best]
    q = _steer(qn, qx, qy, d2, step)
    if not _free(cm, qn, q):
        return 0
    nodes.append(q)
    parent.append(best)
    return 2 if q == (qx, qy) else 1


def rrt_connect_reference(
    cm: Costmap, start: FloatArray, goal: FloatArray, rng: np.random.Generator, *, step_m: float, max_iterations: int
) -> tuple[list, list, list, list, int, int] | None:
    """(nodes a, parent a, nodes b, parent b, meeting index in a, in b) as ``rrt_connect_grow``, or None."""
    free_idx = np.flatnonzero(cm.free)
    w = cm.shape[1]
    s, g = (float(start[0]), float(start[1])), (float(goal[0]), float(goal[1]))
    na, pa, nb, pb = [s], [-1], [g], [-1]
    if _free(cm, s, g) and (g[0] - s[0]) ** 2 + (g[1] - s[1]) ** 2 <= step_m * step_m:
        return [s, g], [-1, 0], nb, pb, 1, 0
    trees = [(na, pa), (nb, pb)]
    a_is_start = True
    for _ in range(max_iterations):
        qx, qy = _sample(rng, free_idx, w, cm, 0.0, goal)
        (ta, tpa), (tb, tpb) = trees if a_is_start else trees[::-1]
        n0 = len(ta)
        _extend(cm, ta, tpa, qx, qy, step_m)
        if len(ta) > n0:
            tx, ty = ta[-1]
            st = 1
            while st == 1:
                st = _extend(cm, tb, tpb, tx, ty, step_m)
            if st == 2:
                j = _nearest(tb, tx, ty)[0]
                return (na, pa, nb, pb, len(ta) - 1, j) if a_is_start else (na, pa, nb, pb, j, len(ta) - 1)
        a_is_start = not a_is_start
    return None
