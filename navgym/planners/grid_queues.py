"""The FIFO open sets of the plain-grid searches (no cost gradient), used by ``navgym.planners.grid_kernels``:
when the increase of the key from a node to a pushed neighbour takes only a few values, one FIFO queue per
value replaces the heap. Nodes leave in nondecreasing key, so each queue receives nondecreasing keys and the
smallest head is the exact minimum.

- Dijkstra (h = 0, Algorithm 4 / eq. 5.3): two values, res and sqrt(2) res: ``_two_fifo``.
- A* with the octile heuristic (Algorithm 2 / eq. 5.1): f(m) - f(n) = step + h(m) - h(n) takes six values
  (a + b sqrt 2) res: ``_astar_fifos``, six queues as linked lists over the slot arrays, ties between heads
  to the larger g.

Also what every search kernel of the planners shares: the status codes and cell states, the neighbour
offsets, the settle step of a popped node, the octile distance and the binary heap on (f, -g).
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import TypeAlias

import numba
import numpy as np
from numpy.typing import NDArray

_SQRT2 = math.sqrt(2.0)


class SearchStatus(IntEnum):
    """How a search ended (the kernels return the int; the Python side wraps it)."""

    FOUND = 0
    EXHAUSTED = 1  # the open set ran empty: no path
    BUDGET = 2  # max_expansions reached
    OVERFLOW = 3  # a queue hit its bound (rerun with queue_factor=8, which cannot overflow)


FOUND, EXHAUSTED, BUDGET, OVERFLOW = (int(s) for s in SearchStatus)  # plain ints inside the kernels
CLOSED, BLOCKED = -1.0, -2.0  # g of closed / blocked cells: below every g, so `ng < g[m]` rejects both
SKIP, EXPAND = -1, -2  # ``_settle`` outcomes besides FOUND / BUDGET
F8: TypeAlias = NDArray[np.float64]  # the kernels' flat arrays
I4: TypeAlias = NDArray[np.int32]
# (wp, start, goal, res, max_expansions): padded row width, start and goal node ids, cell size [m], budget (0: none)
Task = tuple[int, int, int, float, int]


@numba.njit(cache=True, nogil=True, boundscheck=False, inline="always")
def _neighbours(wp: int) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """(offset, d_r, d_c) of the 8 neighbours on a padded grid of row width ``wp``; 4..7 are diagonal, and a
    diagonal step n -> m passes the side cells n + d_c and m - d_c."""
    off = np.array((wp, -wp, 1, -1, wp + 1, wp - 1, -wp + 1, -wp - 1))
    d_r = np.array((1, -1, 0, 0, 1, 1, -1, -1))
    d_c = np.array((0, 0, 1, -1, 1, -1, 1, -1))
    return off, d_r, d_c


@numba.njit(cache=True, nogil=True, boundscheck=False, inline="always")
def _settle(
    gs: NDArray[np.float64], gn: float, n: int, goal: int, expanded: int, max_expansions: int
) -> tuple[int, int]:
    """A popped entry (g ``gn``, node ``n``): (SKIP, expanded) for a stale or closed one (lazy deletion), else
    counted and (FOUND at the goal | BUDGET at ``max_expansions`` > 0 | EXPAND with n now CLOSED, expanded)."""
    if gn != gs[n]:
        return SKIP, expanded
    expanded += 1
    if n == goal:
        return FOUND, expanded
    if max_expansions > 0 and expanded >= max_expansions:
        return BUDGET, expanded
    gs[n] = CLOSED
    return EXPAND, expanded


@numba.njit(cache=True, nogil=True, boundscheck=False, inline="always")
def _heap_push(hf: NDArray, hg: NDArray, hn: NDArray, size: int, f: float, g: float, n: int) -> int:
    """Insert (f, g, n) into the heap of ``size`` rows ordered by (f, -g); returns the new size."""
    j = size
    while j > 0:
        p = (j - 1) >> 1
        if f < hf[p] or (f == hf[p] and g > hg[p]):
            hf[j], hg[j], hn[j] = hf[p], hg[p], hn[p]
            j = p
        else:
            break
    hf[j], hg[j], hn[j] = f, g, n
    return size + 1


@numba.njit(cache=True, nogil=True, boundscheck=False, inline="always")
def _heap_sift_last(hf: NDArray, hg: NDArray, hn: NDArray, size: int) -> None:
    """Move row ``size`` (the old last row) to the top of a heap of ``size`` >= 1 rows and sift it down."""
    lf, lg, ln = hf[size], hg[size], hn[size]
    i = 0
    while True:
        a = 2 * i + 1
        if a >= size:
            break
        b = a + 1
        if b < size and (hf[b] < hf[a] or (hf[b] == hf[a] and hg[b] > hg[a])):
            a = b
        if hf[a] < lf or (hf[a] == lf and hg[a] > lg):
            hf[i], hg[i], hn[i] = hf[a], hg[a], hn[a]
            i = a
        else:
            break
    hf[i], hg[i], hn[i] = lf, lg, ln


@numba.njit(cache=True, nogil=True, boundscheck=False, inline="always")
def _heap_pop(hf: NDArray, hg: NDArray, hn: NDArray, size: int) -> tuple[float, int, int]:
    """Remove the lowest (f, -g) row of a heap of ``size`` >= 1 rows (the last row sifted down from the
    top); returns its (g, n) and the new size."""
    g, n = hg[0], hn[0]
    size -= 1
    if size > 0:
        _heap_sift_last(hf, hg, hn, size)
    return g, n, size


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _two_fifo(gs: F8, parent: I4, qg: F8, qn: I4, sg: F8, sn: I4, task: Task) -> tuple[int, float, int]:
    """Dijkstra on two step lengths (h = 0, no gradient): FIFO (qg, qn) for orthogonal arrivals, (sg, sn)
    for diagonal ones; the smaller head is the exact minimum of g. Returns (status, cost, expanded)."""
    wp, start, goal, res, max_expansions = task
    off, _, d_c = _neighbours(wp)
    step_d = _SQRT2 * res
    cap, scap = qg.shape[0], sg.shape[0]
    qg[0], qn[0] = 0.0, start
    a_head, a_tail, b_head, b_tail = 0, 1, 0, 0
    expanded = 0
    while a_head < a_tail or b_head < b_tail:
        if b_head == b_tail or (a_head < a_tail and qg[a_head] <= sg[b_head]):
            gn, n = qg[a_head], qn[a_head]
            a_head += 1
        else:
            gn, n = sg[b_head], sn[b_head]
            b_head += 1
        state, expanded = _settle(gs, gn, n, goal, expanded, max_expansions)
        if state == SKIP:
            continue
        if state != EXPAND:
            return state, (gn if state == FOUND else np.inf), expanded
        if a_tail + 4 > cap or b_tail + 4 > scap:
            return OVERFLOW, np.inf, expanded
        ng = gn + res  # tentative g = g(n) + step (Algorithm 4), orthogonal steps
        for k in range(4):
            m = n + off[k]
            if ng < gs[m]:
                gs[m], parent[m] = ng, n
                qg[a_tail], qn[a_tail] = ng, m
                a_tail += 1
        ng = gn + step_d
        for k in range(4, 8):
            m = n + off[k]
            if ng < gs[m] and gs[m - d_c[k]] >= CLOSED and gs[n + d_c[k]] >= CLOSED:  # no corner cutting
                gs[m], parent[m] = ng, n
                sg[b_tail], sn[b_tail] = ng, m
                b_tail += 1
    return EXHAUSTED, np.inf, expanded


@numba.njit(cache=True, nogil=True, boundscheck=False, inline="always")
def _octile_ab(dr: int, dc: int) -> tuple[int, int]:
    """Octile h / res as integers (a, b) with h = res (a + b sqrt 2): a = max - min, b = min of |dr|, |dc|."""
    x, y = abs(dr), abs(dc)
    if x < y:
        x, y = y, x
    return x - y, y


@numba.njit(cache=True, nogil=True, boundscheck=False, inline="always")
def _octile_len(res: float, dr: int, dc: int) -> float:
    """Octile distance res (a + b sqrt 2) of the offset (dr, dc) cells (h of eq. 5.1 on the plain grid)."""
    a, b = _octile_ab(dr, dc)
    return res * (a + b * _SQRT2)


# f(m) - f(n) = step + h(m) - h(n) on a plain grid with the octile h takes six values (a + b sqrt 2) res:
# (0, 0), (2, -1), (-2, 2), (0, 1), (2, 0), (0, 2); row (da + 2), column (db + 1) -> FIFO index
_DELTA_CLASS = np.array(
    ((-1, -1, -1, 2), (-1, -1, -1, -1), (-1, 0, 3, 5), (-1, -1, -1, -1), (1, 4, -1, -1)), dtype=np.int64
)
_DELTA_AB = np.array(((0, 0), (2, -1), (-2, 2), (0, 1), (2, 0), (0, 2)), dtype=np.int64)


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _astar_fifos(gs: F8, parent: I4, sf: F8, sg: F8, sn: I4, snext: I4, task: Task) -> tuple[int, float, int]:
    """A* on the plain grid (two step lengths, octile h, eq. 5.1) with six FIFO queues instead of a heap: the
    increase f(m) - f(n) of a push takes one of six values, so a node popped in nondecreasing f sends each
    queue nondecreasing keys f(n) + delta_k, and the smallest head (ties: larger g) is the exact minimum of
    (f, -g) over the queues' heads. Queues are linked lists over the slot arrays. Returns (status, cost,
    expanded)."""
    wp, start, goal, res, max_expansions = task
    off, d_r, d_c = _neighbours(wp)
    step_d = _SQRT2 * res
    delta = np.empty(6)
    for k in range(6):
        delta[k] = res * (_DELTA_AB[k, 0] + _DELTA_AB[k, 1] * _SQRT2)
    qhead = np.full(6, -1, dtype=np.int64)
    qtail = np.full(6, -1, dtype=np.int64)
    hf = np.full(6, np.inf)  # the heads' (f, g), kept here: the scan below touches no slot memory
    hg = np.full(6, -np.inf)
    cap = sf.shape[0]
    gr, gc = goal // wp, goal % wp
    sr, sc = start // wp, start % wp
    sf[0], sg[0], sn[0], snext[0] = _octile_len(res, sr - gr, sc - gc), 0.0, start, -1
    qhead[0] = qtail[0] = 0
    hf[0], hg[0] = sf[0], 0.0
    n_slots = 1
    expanded = 0
    while True:
        best, bf, bg = -1, np.inf, 0.0
        for k in range(6):
            if hf[k] < bf or (hf[k] == bf and hg[k] > bg):
                best, bf, bg = k, hf[k], hg[k]
        if best < 0:
            return EXHAUSTED, np.inf, expanded
        e = qhead[best]
        nx = snext[e]
        qhead[best] = nx
        if nx < 0:
            qtail[best] = -1
            hf[best], hg[best] = np.inf, -np.inf  # an empty queue never wins the scan
        else:
            hf[best], hg[best] = sf[nx], sg[nx]
        gn, n = sg[e], sn[e]
        state, expanded = _settle(gs, gn, n, goal, expanded, max_expansions)
        if state == SKIP:
            continue
        if state != EXPAND:
            return state, (gn if state == FOUND else np.inf), expanded
        r, c = n // wp, n % wp
        an, bn = _octile_ab(r - gr, c - gc)
        for k in range(8):  # Algorithm 2 line 14: each 8-connected neighbour
            m = n + off[k]
            ng = gn + (res if k < 4 else step_d)  # tentative g (line 15)
            if not ng < gs[m]:
                continue  # blocked, closed, or no better
            if k >= 4 and not (gs[m - d_c[k]] >= CLOSED and gs[n + d_c[k]] >= CLOSED):
                continue  # no corner cutting: both orthogonal cells beside a diagonal step must be free
            gs[m], parent[m] = ng, n
            am, bm = _octile_ab(r + d_r[k] - gr, c + d_c[k] - gc)
            if k < 4:
                q = _DELTA_CLASS[am - an + 1 + 2, bm - bn + 1]
            else:
                q = _DELTA_CLASS[am - an + 2, bm - bn + 1 + 1]
            if n_slots == cap:
                return OVERFLOW, np.inf, expanded
            fm = bf + delta[q]
            sf[n_slots], sg[n_slots], sn[n_slots], snext[n_slots] = fm, ng, m, -1
            if qtail[q] >= 0:
                snext[qtail[q]] = n_slots
            else:
                qhead[q] = n_slots
                hf[q], hg[q] = fm, ng
            qtail[q] = n_slots
            n_slots += 1
