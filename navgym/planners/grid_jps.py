"""A* with jump point search (Harabor & Grastien 2011) for the plain costmap: the same optimal octile costs as
A* over single cells, with most cells skipped instead of pushed.

On a uniform-cost 8-connected grid many optimal paths tie; JPS keeps one canonical order of each (diagonal
moves first, then straight ones) and expands only *jump points*: cells where a canonical optimal path may
have to turn. From an expanded node each remaining direction is scanned ("jumped") until the goal, a blocked
cell, or a cell with a forced neighbour. This is the variant without corner cutting (a diagonal step needs
both orthogonal cells beside it free, the planners' rule), whose rules are:

- straight jump along (0, dc) (or (dr, 0)): stop at m when a side cell m + s is free while the cell behind it,
  m - dc + s, is blocked (m + s is then reachable optimally only through m);
- diagonal jump along (dr, dc): each step needs both side cells free; stop at m when a straight jump from m
  along (0, dc) or (dr, 0) finds a jump point;
- successors of a node reached along a diagonal: (0, dc), (dr, 0) and the diagonal; along (0, dc): (0, dc),
  both perpendicular directions (forced, since corners cannot be cut) and the two diagonals ahead.

g is the octile length between jump points (each link is one straight or diagonal segment), h the octile
distance (consistent), so the first pop of the goal is optimal (the property tests compare the cost with
scipy's csgraph Dijkstra). The open set is a binary heap on (f, -g); ``expanded`` counts jump points.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

from navgym.planners.grid_queues import (
    BLOCKED,
    EXHAUSTED,
    EXPAND,
    F8,
    FOUND,
    I4,
    OVERFLOW,
    SKIP,
    Task,
    _heap_pop,
    _heap_push,
    _octile_len,
    _settle,
)


@numba.njit(cache=True, nogil=True, boundscheck=False, inline="always")
def _walk(gs: NDArray[np.float64], i: int) -> bool:
    return gs[i] > BLOCKED  # free: unvisited (inf), open (g >= 0) or closed (-1)


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _jump_straight(gs: NDArray[np.float64], wp: int, n: int, d: int, side: int, goal: int) -> int:
    """First jump point from n along the straight offset ``d`` (side offset ``side`` is perpendicular), or -1."""
    while True:
        m = n + d
        if not _walk(gs, m):
            return -1
        if m == goal:
            return m
        if (_walk(gs, m + side) and not _walk(gs, m - d + side)) or (
            _walk(gs, m - side) and not _walk(gs, m - d - side)
        ):
            return m  # forced neighbour
        n = m


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _jump(gs: NDArray[np.float64], wp: int, n: int, dr: int, dc: int, goal: int) -> int:
    """First jump point from n in direction (dr, dc) (rows, cols in {-1, 0, 1}), or -1."""
    if dr == 0:
        return _jump_straight(gs, wp, n, dc, wp, goal)
    if dc == 0:
        return _jump_straight(gs, wp, n, dr * wp, 1, goal)
    dv = dr * wp
    while True:
        if not (_walk(gs, n + dc) and _walk(gs, n + dv)):
            return -1  # no corner cutting
        m = n + dv + dc
        if not _walk(gs, m):
            return -1
        if m == goal:
            return m
        if _jump_straight(gs, wp, m, dc, wp, goal) >= 0 or _jump_straight(gs, wp, m, dv, 1, goal) >= 0:
            return m
        n = m


@numba.njit(cache=True, nogil=True, boundscheck=False)
def jps_search(gs: F8, parent: I4, qf: F8, qg: F8, qn: I4, task: Task) -> tuple[int, float, int]:
    """JPS on the padded g array (``grid_kernels`` layout); parents link jump points. Returns (status, cost,
    expanded)."""
    wp, start, goal, res, max_expansions = task
    cap = qg.shape[0]
    gr, gc = goal // wp, goal % wp
    sr, sc = start // wp, start % wp
    dirs = np.empty((8, 2), dtype=np.int64)
    size = 1
    qf[0], qg[0], qn[0] = _octile_len(res, sr - gr, sc - gc), 0.0, start
    parent[start] = -1
    expanded = 0
    while size > 0:
        gn, n, size = _heap_pop(qf, qg, qn, size)  # the lowest (f, -g)
        state, expanded = _settle(gs, gn, n, goal, expanded, max_expansions)
        if state == SKIP:
            continue
        if state != EXPAND:
            return state, (gn if state == FOUND else np.inf), expanded
        r, c = n // wp, n % wp
        k = 0
        p = parent[n]
        if p < 0:  # the start: every direction
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    if dr != 0 or dc != 0:
                        dirs[k, 0], dirs[k, 1] = dr, dc
                        k += 1
        else:
            pr, pc = p // wp, p % wp
            dr = (r > pr) - (r < pr)
            dc = (c > pc) - (c < pc)
            if dr != 0 and dc != 0:  # reached diagonally: both straight parts and the diagonal
                dirs[0, 0], dirs[0, 1] = 0, dc
                dirs[1, 0], dirs[1, 1] = dr, 0
                dirs[2, 0], dirs[2, 1] = dr, dc
                k = 3
            elif dr == 0:  # along a row: ahead, both sides (forced: no corner cutting), both diagonals ahead
                dirs[0, 0], dirs[0, 1] = 0, dc
                dirs[1, 0], dirs[1, 1] = 1, 0
                dirs[2, 0], dirs[2, 1] = -1, 0
                dirs[3, 0], dirs[3, 1] = 1, dc
                dirs[4, 0], dirs[4, 1] = -1, dc
                k = 5
            else:  # along a column
                dirs[0, 0], dirs[0, 1] = dr, 0
                dirs[1, 0], dirs[1, 1] = 0, 1
                dirs[2, 0], dirs[2, 1] = 0, -1
                dirs[3, 0], dirs[3, 1] = dr, 1
                dirs[4, 0], dirs[4, 1] = dr, -1
                k = 5
        for j in range(k):
            m = _jump(gs, wp, n, dirs[j, 0], dirs[j, 1], goal)
            if m < 0:
                continue
            mr, mc = m // wp, m % wp
            ng = gn + _octile_len(res, mr - r, mc - c)  # one straight or diagonal segment
            if not ng < gs[m]:
                continue  # closed or no better
            gs[m], parent[m] = ng, n
            f = ng + _octile_len(res, mr - gr, mc - gc)  # f = g + h (5.1)
            if size == cap:
                return OVERFLOW, np.inf, expanded
            size = _heap_push(qf, qg, qn, size, f, ng, m)
    return EXHAUSTED, np.inf, expanded
