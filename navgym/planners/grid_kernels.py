"""The compiled search behind A* and Dijkstra (``navgym.planners.grid_search``): one numba kernel, two
heuristics (Algorithm 2 / eq. 5.1 and Algorithm 4 / eq. 5.3).

8-connected grid, step cost ``res`` (orthogonal) or ``sqrt(2) res`` (diagonal), times ``1 + w (p_a + p_b) /
2`` when the costmap's cost gradient is on; a diagonal step is allowed only if both orthogonal cells beside it
are free (no corner cutting). A* on a plain costmap uses the octile heuristic h(n) = res (max(|dr|, |dc|) +
(sqrt 2 - 1) min(|dr|, |dc|)) (the exact cost on an empty grid: admissible and consistent, and tighter than
the Euclidean one, which expanded 1.6x more cells on the random benchmark map). With the cost gradient it
keeps the Euclidean h = res ||n - goal||: octile f values repeat along the major axis, so most pushes landed
in the current bucket's heap and the heap search got 3-5x slower on the S-maze. Dijkstra is the same search
with h = 0. The inner loop is compiled with numba and works on flat arrays over the grid padded with one
blocked cell per side (no bounds test per neighbour), int32 node ids and parents, and one g array that also
encodes the cell state (BLOCKED = -2 on blocked cells, CLOSED = -1 once expanded), so ``ng < g[m]`` alone
rejects a neighbour that is blocked, closed or not improved, and the corner rule reads ``g >= CLOSED`` (free)
of the two side cells. The arrays live in a ``Workspace`` that a planner reuses across calls.

The open set pops the exact minimum of (f, -g) (ties on f broken toward larger g), with lazy deletion:
- h = 0 and no gradient (Dijkstra on two step lengths): two FIFO queues, one per step length. Nodes leave
  in nondecreasing g, so each queue receives nondecreasing keys g + step and the smaller head is the
  exact minimum.
- octile h and no gradient (A*): by default jump point search (``navgym.planners.grid_jps``: a heap over
  jump points only, 3-15x faster than Dijkstra on the S-mazes); with ``jump_points=False`` A* over single
  cells, where the increase f(m) - f(n) of a push takes one of six values, so six FIFO queues (linked lists
  over the slot arrays) replace the heap by the same argument, ties between heads to the larger g. Both
  FIFO kernels are in ``navgym.planners.grid_queues``.
- otherwise (the cost gradient on): a bucket queue over f with a binary heap for the current bucket.
  Bucket b holds the entries with floor(f / delta) = b; a push whose bucket is at most the current one goes
  into the heap, later ones into their bucket's list, moved into the heap when the heap runs dry. Every heap
  entry then has f < (cur + 1) delta <= every bucketed f, so the heap top is the global minimum whatever delta is (delta
  only sets the speed). A push lands at most (max step + sqrt(2) res) / delta buckets ahead (h is
  consistent: h(m) <= h(n) + ||m - n|| res), so a ring of a few thousand buckets suffices.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
from numpy.typing import NDArray

from navgym.planners.base import GoalOccupiedError, OutOfMapError, StartOccupiedError
from navgym.planners.grid_jps import jps_search
from navgym.planners.grid_queues import (
    _SQRT2,
    BLOCKED,
    BUDGET,
    CLOSED,
    EXHAUSTED,
    EXPAND,
    FOUND,
    OVERFLOW,
    SKIP,
    SearchStatus,
    _astar_fifos,
    _heap_push,
    _heap_sift_last,
    _neighbours,
    _settle,
    _two_fifo,
)

__all__ = ["BLOCKED", "BUDGET", "CLOSED", "EXHAUSTED", "FOUND", "OVERFLOW", "SearchStatus", "Workspace", "grid_search"]


RING_BUCKETS = 1 << 14  # largest bucket ring; delta grows past it for very large step costs
BUCKETS_PER_CELL_H = 1024.0  # delta = res / this with the heuristic (A*): ~1 entry per bucket
BUCKETS_PER_CELL_G = 64.0  # delta = res / this with h = 0 and the gradient: a wider g front per unit of cost


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _best_first(
    arrays: SearchArrays,
    pp: NDArray[np.float64] | None,
    wp: int,
    start: int,
    goal: int,
    res: float,
    use_heuristic: bool,
    weight: float,
    pmax: float,
    max_expansions: int,
) -> tuple[int, float, int]:
    """A* (octile h) or Dijkstra (h = 0) with the gradient (``pp`` None compiles the plain-step version):
    bucket queue over f, heap (qf, qg, qn) for the current bucket, list slots (sf, sg, sn, snext) for
    later buckets, ring heads ``head``. Returns (status, cost, expanded)."""
    gs, _, parent, qf, qg, qn, sf, sg, sn, snext, head = arrays
    off, d_r, d_c = _neighbours(wp)
    step_d = _SQRT2 * res
    cap, scap = qg.shape[0], sg.shape[0]
    span = step_d * (1.0 + weight * pmax) + (step_d if use_heuristic else 0.0)  # largest bucket lead of a push
    delta = max(res / (BUCKETS_PER_CELL_H if use_heuristic else BUCKETS_PER_CELL_G), span / (head.shape[0] - 4))
    n_ring = 16
    while n_ring < span / delta + 4:
        n_ring *= 2
    mask, inv_delta = n_ring - 1, 1.0 / delta
    for i in range(n_ring):
        head[i] = -1
    gr, gc = goal // wp, goal % wp
    sr, sc = start // wp, start % wp
    f0 = res * math.sqrt((sr - gr) ** 2 + (sc - gc) ** 2) if use_heuristic else 0.0  # f = g + h (5.1)
    cur = int(f0 * inv_delta)
    size = _heap_push(qf, qg, qn, 0, f0, 0.0, start)
    pending, n_slots = 0, 0
    expanded = 0
    while True:
        if size == 0:  # move the next nonempty bucket into the heap
            if pending == 0:
                return EXHAUSTED, np.inf, expanded
            cur += 1
            while head[cur & mask] < 0:
                cur += 1
            e = head[cur & mask]
            head[cur & mask] = -1
            while e >= 0:
                if size == cap:
                    return OVERFLOW, np.inf, expanded
                size = _heap_push(qf, qg, qn, size, sf[e], sg[e], sn[e])
                pending -= 1
                e = snext[e]
        # pop the lowest (f, -g) (Algorithm 2 line 10): the top read here, the sift shared with _heap_pop; through
        # _heap_pop's (g, n, size) return this loop ran 1.4-1.8x slower (A* / Dijkstra with the gradient, 384 S-maze)
        gn, n = qg[0], qn[0]
        size -= 1
        if size > 0:
            _heap_sift_last(qf, qg, qn, size)
        state, expanded = _settle(gs, gn, n, goal, expanded, max_expansions)
        if state == SKIP:
            continue
        if state != EXPAND:
            return state, (gn if state == FOUND else np.inf), expanded
        r, c = n // wp, n % wp
        for k in range(8):  # Algorithm 2 line 14: each 8-connected neighbour
            m = n + off[k]
            step = res if k < 4 else step_d
            if pp is not None:  # resolved at compile time
                step *= 1.0 + weight * 0.5 * (pp[n] + pp[m])
            ng = gn + step  # tentative g (line 15)
            if not ng < gs[m]:
                continue  # blocked, closed, or no better
            if k >= 4 and not (gs[m - d_c[k]] >= CLOSED and gs[n + d_c[k]] >= CLOSED):
                continue  # no corner cutting: both orthogonal cells beside a diagonal step must be free
            gs[m], parent[m] = ng, n
            f = ng
            if use_heuristic:
                dr, dc = r + d_r[k] - gr, c + d_c[k] - gc
                f += res * math.sqrt(dr * dr + dc * dc)  # f = g + h (5.1), Euclidean: see the module docstring
            bucket = int(f * inv_delta)
            if bucket > cur:
                if n_slots == scap or bucket - cur >= n_ring:
                    return OVERFLOW, np.inf, expanded
                sf[n_slots], sg[n_slots], sn[n_slots] = f, ng, m
                snext[n_slots] = head[bucket & mask]
                head[bucket & mask] = n_slots
                n_slots += 1
                pending += 1
            else:
                if size == cap:
                    return OVERFLOW, np.inf, expanded
                size = _heap_push(qf, qg, qn, size, f, ng, m)


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _pad_penalty(
    penalty: NDArray[np.float64] | None, pp: NDArray[np.float64], wp: int, weight: float
) -> tuple[NDArray[np.float64] | None, float, float]:
    """(pp, weight, max p): ``penalty`` copied into the padded ``pp`` (0 on the border), the weight and the
    largest p; without a penalty (None, 0, 0), so ``_best_first`` compiles its plain-step version."""
    if penalty is None:  # resolved at compile time
        return None, 0.0, 0.0
    h_, w_ = penalty.shape
    pmax = 0.0
    for i in range(pp.shape[0]):
        pp[i] = 0.0
    for r in range(h_):
        base = (r + 1) * wp + 1
        for c in range(w_):
            pp[base + c] = penalty[r, c]
            pmax = max(pmax, penalty[r, c])
    return pp, weight, pmax


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _search(
    free: NDArray[np.bool_], penalty: NDArray[np.float64] | None, query: SearchQuery, arrays: SearchArrays
) -> tuple[int, float, int, NDArray[np.int64]]:
    """Pad the grid into the workspace ``arrays``, run the search with its open set, reconstruct the cells;
    ``query`` as ``search_inputs`` returns it (cells already checked: no bounds test here)."""
    weight, sr, sc, gr, gc, res, use_heuristic, max_expansions, jump_points = query
    gs, pp, parent, _, qg, qn, _, sg, sn, _, _ = arrays
    h_, w_ = free.shape
    wp = w_ + 2
    n_cells = (h_ + 2) * wp
    for i in range(wp):  # g: BLOCKED on the padded border and blocked cells, inf on free cells
        gs[i] = gs[n_cells - 1 - i] = BLOCKED
    for r in range(h_):
        base = (r + 1) * wp
        gs[base] = gs[base + wp - 1] = BLOCKED
        for c in range(w_):
            gs[base + 1 + c] = np.inf if free[r, c] else BLOCKED
    start, goal = (sr + 1) * wp + sc + 1, (gr + 1) * wp + gc + 1
    gs[start] = 0.0
    task = (wp, start, goal, res, max_expansions)
    if penalty is None and not use_heuristic:
        status, cost, expanded = _two_fifo(gs, parent, qg, qn, sg, sn, task)
    elif penalty is None and jump_points:
        qf = arrays.heap_f
        status, cost, expanded = jps_search(gs, parent, qf, qg, qn, task)
    elif penalty is None:
        sf, snext = arrays.slot_f, arrays.slot_next
        status, cost, expanded = _astar_fifos(gs, parent, sf, sg, sn, snext, task)
    else:
        pen, w, pmax = _pad_penalty(penalty, pp, wp, weight)
        status, cost, expanded = _best_first(arrays, pen, wp, start, goal, res, use_heuristic, w, pmax, max_expansions)
    if status != FOUND:
        return status, np.inf, expanded, np.zeros((0, 2), dtype=np.int64)
    k = 1
    n = goal
    while n != start:  # parents are neighbours, or jump points joined by one straight / diagonal segment (JPS)
        p = parent[n]
        k += max(abs(n // wp - p // wp), abs(n % wp - p % wp))
        n = p
    cells = np.empty((k, 2), dtype=np.int64)
    n = goal
    r, c = n // wp, n % wp
    i = k - 1
    cells[i, 0], cells[i, 1] = r - 1, c - 1
    while n != start:  # reconstruct path (line 12), every cell of each segment
        p = parent[n]
        pr, pc = p // wp, p % wp
        sr_, sc_ = (pr > r) - (pr < r), (pc > c) - (pc < c)
        while r != pr or c != pc:
            r, c = r + sr_, c + sc_
            i -= 1
            cells[i, 0], cells[i, 1] = r - 1, c - 1
        n = p
    return FOUND, cost, expanded, cells


class SearchArrays(NamedTuple):
    """The flat work arrays of one search (numba takes the named tuple as it is). Grid arrays are over the
    padded grid ((H + 2) (W + 2) cells); queue arrays hold ``cap`` entries."""

    g: NDArray[np.float64]  # g (CLOSED / BLOCKED on closed / blocked cells)
    penalty: NDArray[np.float64]  # padded penalty
    parent: NDArray[np.int32]
    heap_f: NDArray[np.float64]
    heap_g: NDArray[np.float64]  # also the orthogonal FIFO's g
    heap_n: NDArray[np.int32]  # also the orthogonal FIFO's nodes
    slot_f: NDArray[np.float64]  # bucket slots
    slot_g: NDArray[np.float64]  # also the diagonal FIFO's g
    slot_n: NDArray[np.int32]  # also the diagonal FIFO's nodes
    slot_next: NDArray[np.int32]
    ring_head: NDArray[np.int32]  # bucket ring heads


class SearchQuery(NamedTuple):
    """The scalar inputs of one search (cells are (row, col) on the unpadded grid)."""

    weight: float
    sr: int
    sc: int
    gr: int
    gc: int
    res: float
    use_heuristic: bool
    max_expansions: int  # 0: no budget
    jump_points: bool  # plain-costmap A* by jump point search (else the six-FIFO A* over single cells)


class SearchOutcome(NamedTuple):
    status: SearchStatus
    cost: float
    expanded: int
    cells: NDArray[np.int64]  # (K, 2) start..goal; (0, 2) unless FOUND


class Workspace:
    """Flat work arrays for one grid shape and queue bound, reused across calls (allocating and first
    touching ~10 MB per call was a visible share of a 384 x 384 search). Queues hold ``queue_factor`` entries
    per padded cell; 8 cannot overflow, since a node is pushed at most once per neighbour."""

    def __init__(self, shape: tuple[int, int], queue_factor: int) -> None:
        n = (shape[0] + 2) * (shape[1] + 2)
        cap = max(queue_factor, 0) * n + 1
        self.shape, self.queue_factor = (int(shape[0]), int(shape[1])), queue_factor
        f8, i4 = np.float64, np.int32
        self.arrays = SearchArrays(
            np.empty(n, f8),
            np.empty(n, f8),
            np.empty(n, i4),
            np.empty(cap, f8),
            np.empty(cap, f8),
            np.empty(cap, i4),
            np.empty(cap, f8),
            np.empty(cap, f8),
            np.empty(cap, i4),
            np.empty(cap, i4),
            np.empty(RING_BUCKETS, i4),
        )

    def run(self, free: NDArray[np.bool_], penalty: NDArray[np.float64] | None, query: SearchQuery) -> SearchOutcome:
        """``_search`` on these arrays; ``free``/``penalty``/``query`` as ``search_inputs`` returns them (which
        checks the cells: the kernel itself does no bounds test)."""
        if free.shape != self.shape:
            raise ValueError(f"free has shape {free.shape}, this workspace is for {self.shape}")
        status, cost, expanded, cells = _search(free, penalty, query, self.arrays)
        return SearchOutcome(SearchStatus(status), float(cost), int(expanded), cells)


def _check_cell(free: NDArray[np.bool_], r: int, c: int, what: str) -> None:
    h, w = free.shape
    if not (0 <= r < h and 0 <= c < w):
        raise OutOfMapError(f"{what} cell (row {r}, col {c}) is outside the grid of {h} x {w} cells")
    if not free[r, c]:
        err = StartOccupiedError if what == "start" else GoalOccupiedError
        raise err(f"{what} cell (row {r}, col {c}) is not free")


def search_inputs(
    free: NDArray,
    penalty: NDArray | None,
    weight: float,
    cells: tuple[int, int, int, int],
    res: float,
    use_h: bool,
    max_exp: int,
    jump_points: bool = True,
) -> tuple[NDArray[np.bool_], NDArray[np.float64] | None, SearchQuery]:
    """Checked arguments with one compiled signature per penalty mode (None: no gradient). Raises
    OutOfMapError for a start/goal cell outside ``free`` (the kernel indexes without bounds tests),
    Start/GoalOccupiedError for a blocked one, ValueError for a bad grid, resolution or budget."""
    free = free if free.dtype == np.bool_ and free.flags.c_contiguous else np.ascontiguousarray(free, dtype=np.bool_)
    if free.ndim != 2 or free.size == 0:
        raise ValueError(f"free must be a non-empty 2D array, got shape {free.shape}")
    if not (math.isfinite(res) and res > 0):
        raise ValueError(f"res must be finite and > 0, got {res}")
    if int(max_exp) < 0:
        raise ValueError(f"max_expansions must be >= 0 (0: no budget), got {max_exp}")
    if penalty is None or penalty.shape != free.shape or not weight > 0:
        penalty = None
    elif not (penalty.dtype == np.float64 and penalty.flags.c_contiguous):
        penalty = np.ascontiguousarray(penalty, dtype=np.float64)
    sr, sc, gr, gc = (int(v) for v in cells)
    _check_cell(free, sr, sc, "start")
    _check_cell(free, gr, gc, "goal")
    query = SearchQuery(float(weight), sr, sc, gr, gc, float(res), bool(use_h), int(max_exp), bool(jump_points))
    return free, penalty, query


def grid_search(
    free: NDArray[np.bool_],
    penalty: NDArray[np.float64] | None,
    weight: float,
    sr: int,
    sc: int,
    gr: int,
    gc: int,
    res: float,
    use_heuristic: bool,
    max_expansions: int,
    queue_factor: int = 2,
    jump_points: bool = True,
) -> SearchOutcome:
    """(status, cost, expanded, cells (K, 2) start..goal) on a fresh workspace; status a SearchStatus
    (OVERFLOW: call again with ``queue_factor=8``, a bound that cannot overflow). ``penalty`` (H, W) >= 0
    (the costmap's p in [0, 1]), or None / (0, 0) for none; ``max_expansions`` 0 for no budget. Cells are
    checked first (OutOfMapError, Start/GoalOccupiedError), as ``search_inputs`` does."""
    f, p, query = search_inputs(
        free, penalty, weight, (sr, sc, gr, gc), res, use_heuristic, max_expansions, jump_points
    )
    if p is not None and not (math.isfinite(weight) and np.all(np.isfinite(p)) and p.min() >= 0):
        raise ValueError(f"penalty must be finite and >= 0 and weight finite, got weight {weight}, min {p.min()}")
    return Workspace(f.shape, queue_factor).run(f, p, query)
