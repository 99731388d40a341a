"""Compiled loops behind RRT, RRT* and RRT-Connect (``navgym.planners.rrt``): sampling, nearest neighbour,
steer / extend and the edge checks run in numba with no Python per sample.

- Sampling (Algorithm 3 line 4): with probability ``goal_bias`` the goal, else a free cell drawn uniformly
  (``free_idx[floor(u n)]``) and a uniform point inside it, i.e. uniform over the free area. Every draw is
  ``rng.random()`` on the caller's ``np.random.Generator`` (numba shares its state), so the Python reference
  (``navgym.planners.rrt_reference``) consuming the same draws grows the same tree for the same seed.
- Nearest neighbour (line 5): the trees' bucket grid of square bins in ``navgym.planners.rrt_index``.
- Steer (line 6, eq. 5.2): q_new = q_near + (q_rand - q_near) / ||q_rand - q_near|| eps, or q_rand when it is
  within eps; the edge is checked cell by cell on the costmap (``segment_free_cells``, line 7).
- RRT* (Karaman & Frazzoli 2011): the cheapest collision-free parent within ``rewire_radius_m``, then every
  neighbour that gets cheaper through the new node is re-parented (its subtree's costs shifted), children kept
  in doubly linked sibling lists.
- RRT-Connect (Kuffner & LaValle 2000): two trees, extend one toward the sample, then connect (repeated
  extends) the other toward the new node; the trees swap roles every iteration.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from navgym.planners.paths import segment_free_cells
from navgym.planners.rrt_index import Bins, _bin_of, _insert, nearest, new_bins

__all__ = ["ADVANCED", "REACHED", "TRAPPED", "_insert", "nearest", "rrt_connect_grow", "rrt_grow", "sample_free"]

TRAPPED, ADVANCED, REACHED = 0, 1, 2  # RRT-Connect extend outcomes


@numba.njit(cache=True, nogil=True)
def sample_free(
    rng: np.random.Generator,
    free_idx: NDArray[np.int64],
    w: int,
    ox: float,
    oy: float,
    res: float,
    goal_bias: float,
    gx: float,
    gy: float,
) -> tuple[float, float]:
    """q_rand: the goal with probability ``goal_bias`` (one draw, skipped when 0), else uniform over the free
    area (three draws: cell, x and y inside it)."""
    if goal_bias > 0.0 and rng.random() < goal_bias:
        return gx, gy
    n = free_idx.shape[0]
    k = int(rng.random() * n)
    if k >= n:
        k = n - 1
    cell = free_idx[k]
    x = ox + (cell % w + rng.random()) * res
    y = oy + (cell // w + rng.random()) * res
    return x, y


@numba.njit(cache=True, nogil=True)
def _steer(qnx: float, qny: float, qrx: float, qry: float, d2: float, step: float) -> tuple[float, float]:
    """Eq. 5.2: one step of length ``step`` from q_near toward q_rand (q_rand itself when closer)."""
    dist = math.sqrt(d2)
    if dist <= step:
        return qrx, qry
    return qnx + (qrx - qnx) / dist * step, qny + (qry - qny) / dist * step


@numba.njit(cache=True, nogil=True)
def _link_child(first: NDArray[np.int32], nsib: NDArray[np.int32], psib: NDArray[np.int32], p: int, c: int) -> None:
    nsib[c] = first[p]
    psib[c] = -1
    if first[p] >= 0:
        psib[first[p]] = c
    first[p] = c


@numba.njit(cache=True, nogil=True)
def _unlink_child(first: NDArray[np.int32], nsib: NDArray[np.int32], psib: NDArray[np.int32], p: int, c: int) -> None:
    if psib[c] >= 0:
        nsib[psib[c]] = nsib[c]
    else:
        first[p] = nsib[c]
    if nsib[c] >= 0:
        psib[nsib[c]] = psib[c]


@numba.njit(cache=True, nogil=True)
def rrt_grow(
    free: NDArray[np.bool_],
    free_idx: NDArray[np.int64],
    rng: np.random.Generator,
    grid: tuple[float, float, float],
    start: tuple[float, float],
    goal: tuple[float, float],
    params: tuple[float, float, int, float, int, float],
    bin_m: float,
    nodes: NDArray[np.float64],
    parent: NDArray[np.int64],
    cost: NDArray[np.float64],
    links: NDArray[np.int64],
) -> tuple[int, int, int]:
    """Grow an RRT (RRT* when ``rewire_r`` > 0) from ``start``. ``params`` = (step, goal tolerance,
    max_iterations, goal_bias, refine_iterations, rewire_r); ``grid`` = (ox, oy, res). Fills ``nodes``,
    ``parent``, ``cost`` and the goal links (nodes within tolerance with a free edge to the goal, in order).
    Returns (nodes, goal links, iterations)."""
    ox, oy, res = grid
    step, tol, max_it, goal_bias, refine, rewire_r = params
    w = free.shape[1]
    gx, gy = goal
    cap = nodes.shape[0]
    bins, head, nxt = new_bins(free, grid, bin_m, cap)
    inv_bin, nbx, nby = bins[3], bins[4], bins[5]
    first = np.full(cap, -1, dtype=np.int32)
    nsib = np.empty(cap, dtype=np.int32)
    psib = np.empty(cap, dtype=np.int32)
    stack = np.empty(cap, dtype=np.int32)
    near = np.empty(cap, dtype=np.int32)
    near_d = np.empty(cap)
    r2 = rewire_r * rewire_r
    nodes[0, 0], nodes[0, 1] = start
    parent[0], cost[0] = -1, 0.0
    _insert(nodes, 0, head, nxt, bins)
    n, n_links = 1, 0
    stop_at = max_it
    dx0, dy0 = gx - start[0], gy - start[1]
    if math.sqrt(dx0 * dx0 + dy0 * dy0) < tol and segment_free_cells(free, start[0], start[1], gx, gy, ox, oy, res):
        links[0] = 0
        return 1, 1, 0
    it = 0
    while it < stop_at:
        it += 1
        qrx, qry = sample_free(rng, free_idx, w, ox, oy, res, goal_bias, gx, gy)
        # _steer_free written out: through it this loop ran ~5% slower (RRT, 384 S-maze, min of 41)
        best, d2 = nearest(nodes, n, qrx, qry, head, nxt, bins)
        if d2 == 0.0:
            continue
        qnx, qny = nodes[best, 0], nodes[best, 1]
        x, y = _steer(qnx, qny, qrx, qry, d2, step)
        if not segment_free_cells(free, qnx, qny, x, y, ox, oy, res):
            continue  # is_collision (line 7)
        nodes[n, 0], nodes[n, 1] = x, y
        parent[n] = best
        ex, ey = x - qnx, y - qny
        cost[n] = cost[best] + math.sqrt(ex * ex + ey * ey)
        if r2 > 0.0:
            # neighbours within the radius (bins around the node), in index order as the reference scans
            m = 0
            kr = math.ceil(rewire_r * inv_bin)
            bx, by = _bin_of(x, y, bins)
            for yy in range(max(by - kr, 0), min(by + kr + 1, nby)):
                for xx in range(max(bx - kr, 0), min(bx + kr + 1, nbx)):
                    i = head[yy * nbx + xx]
                    while i >= 0:
                        ddx, ddy = nodes[i, 0] - x, nodes[i, 1] - y
                        dd = ddx * ddx + ddy * ddy
                        if dd <= r2:
                            near[m], near_d[m] = i, math.sqrt(dd)
                            m += 1
                        i = nxt[i]
            order = np.argsort(near[:m])
            idx = near[:m][order]
            dist = near_d[:m][order]
            if m > 0:
                # choose parent: cheapest cost + distance first (stable on index), first free edge wins
                tot = np.empty(m)
                for j in range(m):
                    tot[j] = cost[idx[j]] + dist[j]
                for j in np.argsort(tot, kind="mergesort"):
                    if tot[j] >= cost[n]:
                        break
                    p = idx[j]
                    if segment_free_cells(free, nodes[p, 0], nodes[p, 1], x, y, ox, oy, res):
                        parent[n], cost[n] = p, tot[j]
                        break
            _link_child(first, nsib, psib, parent[n], n)
            for j in range(m):
                q = idx[j]
                c = cost[n] + dist[j]
                if q == parent[n] or c >= cost[q] - 1e-12:
                    continue
                if not segment_free_cells(free, x, y, nodes[q, 0], nodes[q, 1], ox, oy, res):
                    continue
                _unlink_child(first, nsib, psib, parent[q], q)
                parent[q] = n
                _link_child(first, nsib, psib, n, q)
                delta = c - cost[q]
                top = 0
                stack[0] = q
                top = 1
                while top > 0:  # the whole subtree of q gets cheaper by delta
                    top -= 1
                    u = stack[top]
                    cost[u] += delta
                    v = first[u]
                    while v >= 0:
                        stack[top] = v
                        top += 1
                        v = nsib[v]
        _insert(nodes, n, head, nxt, bins)  # add node and edge (line 8)
        n += 1
        gdx, gdy = x - gx, y - gy
        if math.sqrt(gdx * gdx + gdy * gdy) < tol and segment_free_cells(free, x, y, gx, gy, ox, oy, res):
            if n_links == 0:
                stop_at = min(max_it, it + refine)
            links[n_links] = n - 1
            n_links += 1
    return n, n_links, it


_AT_NODE, _BLOCKED = -1, -2  # ``_steer_free`` without a new point: q is a node already / the edge is blocked


@numba.njit(cache=True, nogil=True, inline="always")
def _steer_free(
    free: NDArray[np.bool_],
    grid: tuple[float, float, float],
    nodes: NDArray[np.float64],
    n: int,
    head: NDArray[np.int32],
    nxt: NDArray[np.int32],
    bins: Bins,
    qx: float,
    qy: float,
    step: float,
) -> tuple[int, float, float]:
    """Lines 5-7 of Algorithm 3 toward q on a tree of ``n`` nodes: (q_near's index, q_new) with q_new by eq. 5.2
    and a free edge from q_near; (_AT_NODE, q) when q is a node already, (_BLOCKED, q_new) when the edge is
    not free (is_collision)."""
    ox, oy, res = grid
    best, d2 = nearest(nodes, n, qx, qy, head, nxt, bins)
    if d2 == 0.0:
        return _AT_NODE, qx, qy
    qnx, qny = nodes[best, 0], nodes[best, 1]
    x, y = _steer(qnx, qny, qx, qy, d2, step)
    if not segment_free_cells(free, qnx, qny, x, y, ox, oy, res):
        return _BLOCKED, x, y
    return best, x, y


@numba.njit(cache=True, nogil=True)
def _extend(
    free: NDArray[np.bool_],
    grid: tuple[float, float, float],
    nodes: NDArray[np.float64],
    parent: NDArray[np.int64],
    n: int,
    head: NDArray[np.int32],
    nxt: NDArray[np.int32],
    bins: Bins,
    qx: float,
    qy: float,
    step: float,
) -> tuple[int, int]:
    """One RRT-Connect extend of a tree of ``n`` nodes toward q: (outcome, new node count)."""
    best, x, y = _steer_free(free, grid, nodes, n, head, nxt, bins, qx, qy, step)
    if best < 0:
        return (REACHED if best == _AT_NODE else TRAPPED), n
    nodes[n, 0], nodes[n, 1] = x, y
    parent[n] = best
    _insert(nodes, n, head, nxt, bins)
    return (REACHED if x == qx and y == qy else ADVANCED), n + 1


@numba.njit(cache=True, nogil=True)
def rrt_connect_grow(
    free: NDArray[np.bool_],
    free_idx: NDArray[np.int64],
    rng: np.random.Generator,
    grid: tuple[float, float, float],
    start: tuple[float, float],
    goal: tuple[float, float],
    step: float,
    max_it: int,
    bin_m: float,
    nodes_a: NDArray[np.float64],
    parent_a: NDArray[np.int64],
    nodes_b: NDArray[np.float64],
    parent_b: NDArray[np.int64],
) -> tuple[int, int, int, int, int]:
    """RRT-Connect: tree a from ``start``, tree b from ``goal``. Returns (found, nodes in a, nodes in b, the
    meeting node's index in a, in b); the meeting nodes are at the same point."""
    ox, oy, res = grid
    w = free.shape[1]
    cap = nodes_a.shape[0]
    bins, head_a, nxt_a = new_bins(free, grid, bin_m, cap)
    _, head_b, nxt_b = new_bins(free, grid, bin_m, cap)
    nodes_a[0, 0], nodes_a[0, 1] = start
    nodes_b[0, 0], nodes_b[0, 1] = goal
    parent_a[0] = parent_b[0] = -1
    _insert(nodes_a, 0, head_a, nxt_a, bins)
    _insert(nodes_b, 0, head_b, nxt_b, bins)
    na, nb = 1, 1
    if segment_free_cells(free, start[0], start[1], goal[0], goal[1], ox, oy, res):
        dx, dy = goal[0] - start[0], goal[1] - start[1]
        if dx * dx + dy * dy <= step * step:
            parent_b[0] = -1
            nodes_a[1, 0], nodes_a[1, 1] = goal
            parent_a[1] = 0
            return 1, 2, 1, 1, 0
    a_is_start = True
    for _ in range(max_it):
        qx, qy = sample_free(rng, free_idx, w, ox, oy, res, 0.0, 0.0, 0.0)
        if a_is_start:
            st, na2 = _extend(free, grid, nodes_a, parent_a, na, head_a, nxt_a, bins, qx, qy, step)
            grew = na2 > na
            na = na2
            if grew:  # connect tree b toward the new node
                tx, ty = nodes_a[na - 1, 0], nodes_a[na - 1, 1]
                st = ADVANCED
                while st == ADVANCED and nb < cap:
                    st, nb = _extend(free, grid, nodes_b, parent_b, nb, head_b, nxt_b, bins, tx, ty, step)
                if st == REACHED:
                    jb, _ = nearest(nodes_b, nb, tx, ty, head_b, nxt_b, bins)
                    return 1, na, nb, na - 1, jb
        else:
            st, nb2 = _extend(free, grid, nodes_b, parent_b, nb, head_b, nxt_b, bins, qx, qy, step)
            grew = nb2 > nb
            nb = nb2
            if grew:
                tx, ty = nodes_b[nb - 1, 0], nodes_b[nb - 1, 1]
                st = ADVANCED
                while st == ADVANCED and na < cap:
                    st, na = _extend(free, grid, nodes_a, parent_a, na, head_a, nxt_a, bins, tx, ty, step)
                if st == REACHED:
                    ja, _ = nearest(nodes_a, na, tx, ty, head_a, nxt_a, bins)
                    return 1, na, nb, ja, nb - 1
        if na >= cap - 1 or nb >= cap - 1:
            break
        a_is_start = not a_is_start
    return 0, na, nb, -1, -1


@numba.njit(cache=True, nogil=True)
def shortcut_kernel(free: NDArray[np.bool_], path: NDArray[np.float64], ox: float, oy: float, res: float) -> NDArray:
    """Greedy shortcut smoothing: from each kept vertex jump to the farthest later vertex in free sight."""
    n = path.shape[0]
    keep = np.empty(n, dtype=np.int64)
    keep[0] = 0
    k = 1
    i = 0
    while i < n - 1:
        j = n - 1
        while j > i + 1 and not segment_free_cells(free, path[i, 0], path[i, 1], path[j, 0], path[j, 1], ox, oy, res):
            j -= 1
        keep[k] = j
        k += 1
        i = j
    out = np.empty((k, 2))
    for m in range(k):
        out[m, 0], out[m, 1] = path[keep[m], 0], path[keep[m], 1]
    return out
