"""Exact grid traversal of line segments (Amanatides & Woo 1987), vectorised over many segments.

A segment from s to e visits the cell containing s, then one new cell each time it crosses a
vertical grid line (a column step) or a horizontal one (a row step): 1 + |dcol| + |drow| cells in
all, which is exactly the set the DDA walks. Instead of walking, we compute every crossing
directly: the k-th vertical line crossed by segment b is at x = col0 + 1 + k (or col0 - k going
left) in cell units, its parameter t = (x - sx) / dx, and the cell entered is
(floor(y(t+)), col0 +- (k+1)). All crossings of all segments form one ragged array built with
``np.repeat``: no Python loop over beams or cells. At an exact corner the x and y crossings both
give the diagonal cell (one diagonal step), as a DDA that breaks ties by stepping both axes.
"""

from __future__ import annotations

from collections.abc import Iterator

import numba
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["mark_scan_cells", "traverse_segment_reference", "traverse_segments"]

_NUDGE = 1e-9  # parameter offset that puts the crossing point just inside the entered cell


def _axis_crossings(
    g0: FloatArray,
    g1: FloatArray,
    o0: FloatArray,
    o1: FloatArray,
    c0: IntArray,
    c1: IntArray,
    r0: IntArray,
    r1: IntArray,
) -> tuple[IntArray, IntArray, IntArray]:
    """Cells entered at the crossings of lines of constant first coordinate (cell units).

    g0/g1: first coordinate of start/end; o0/o1: the other coordinate; c0/c1: start/end index
    along the first axis, r0/r1 along the other. Returns (segment id, index along first axis,
    index along the other axis) of every entered cell.
    """
    n = np.abs(c1 - c0)
    total = int(n.sum())
    if total == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, empty
    seg = np.repeat(np.arange(len(n)), n)
    k = np.arange(total) - np.repeat(np.cumsum(n) - n, n)  # 0..n_b-1 within each segment
    step = np.sign(c1 - c0)[seg]
    c_start = c0[seg]
    line = np.where(step > 0, c_start + 1 + k, c_start - k).astype(np.float64)  # grid line crossed
    t = (line - g0[seg]) / (g1 - g0)[seg]  # eq. of the segment: p(t) = s + t (e - s), t in [0, 1]
    other = o0[seg] + (t + _NUDGE) * (o1 - o0)[seg]
    lo = np.minimum(r0, r1)[seg]
    hi = np.maximum(r0, r1)[seg]
    other_idx = np.clip(np.floor(other).astype(np.int64), lo, hi)  # monotone between the end cells
    return seg, c_start + step * (k + 1), other_idx


def traverse_segments(
    start_xy: FloatArray, end_xy: FloatArray, origin_xy: tuple[float, float], resolution_m: float
) -> tuple[IntArray, IntArray, IntArray]:
    """Every cell each segment passes through, start and end cells included (cells may repeat).

    ``start_xy``, ``end_xy``: (B, 2) world points; cell (row, col) covers
    [origin + col * res, origin + (col + 1) * res) in x and likewise in y. Returns flat arrays
    (segment id, row, col) with 1 + |drow| + |dcol| entries per segment (minus nothing: exact corner
    passes yield a repeated diagonal cell). Indices are NOT bounds-checked; callers mask them.
    Coordinates must be finite and within ~1e15 cells of the origin.
    """
    s = (np.asarray(start_xy, dtype=np.float64) - np.asarray(origin_xy)) / resolution_m
    e = (np.asarray(end_xy, dtype=np.float64) - np.asarray(origin_xy)) / resolution_m
    cs = np.floor(s).astype(np.int64)  # (B, 2) as (col, row)
    ce = np.floor(e).astype(np.int64)
    b = np.arange(len(s))
    sx, sy = s[:, 0], s[:, 1]
    ex, ey = e[:, 0], e[:, 1]
    seg_x, col_x, row_x = _axis_crossings(sx, ex, sy, ey, cs[:, 0], ce[:, 0], cs[:, 1], ce[:, 1])
    seg_y, row_y, col_y = _axis_crossings(sy, ey, sx, ex, cs[:, 1], ce[:, 1], cs[:, 0], ce[:, 0])
    seg = np.concatenate([b, seg_x, seg_y])
    row = np.concatenate([cs[:, 1], row_x, row_y])
    col = np.concatenate([cs[:, 0], col_x, col_y])
    return seg, row, col


def _dda_cells(sx: float, sy: float, ex: float, ey: float) -> Iterator[tuple[int, int, bool]]:
    """Scalar Amanatides-Woo walk from (sx, sy) to (ex, ey) in cell units: yields (row, col, is end cell) of
    every cell visited, start first, at most 1 + |dcol| + |drow| of them; ties step both axes, as
    :func:`traverse_segments`. Plain Python here (the reference), compiled as ``_dda_cells_nb`` for the kernel."""
    col, row = int(np.floor(sx)), int(np.floor(sy))
    col_end, row_end = int(np.floor(ex)), int(np.floor(ey))
    dx, dy = ex - sx, ey - sy
    step_x = 1 if dx > 0 else -1
    step_y = 1 if dy > 0 else -1
    t_max_x = ((col + (1 if step_x > 0 else 0)) - sx) / dx if dx != 0 else np.inf  # t of the next vertical line
    t_max_y = ((row + (1 if step_y > 0 else 0)) - sy) / dy if dy != 0 else np.inf
    t_delta_x = abs(1.0 / dx) if dx != 0 else np.inf
    t_delta_y = abs(1.0 / dy) if dy != 0 else np.inf
    n_steps = abs(col_end - col) + abs(row_end - row)
    for k in range(n_steps + 1):
        is_end = row == row_end and col == col_end
        yield row, col, is_end
        if is_end or k == n_steps:
            return
        if t_max_x < t_max_y:
            col += step_x
            t_max_x += t_delta_x
        elif t_max_y < t_max_x:
            row += step_y
            t_max_y += t_delta_y
        else:  # exact corner: diagonal step
            col += step_x
            row += step_y
            t_max_x += t_delta_x
            t_max_y += t_delta_y


# Not cached on disk: numba cannot use a generator loaded from its cache in a function it then compiles
# (KeyError in get_generator_impl). With two test workers on a cold cache one of them loaded the other's
# cached generator and failed compiling the kernel below; the kernel itself stays cached.
_dda_cells_nb = numba.njit(_dda_cells)


def traverse_segment_reference(
    start_xy: tuple[float, float], end_xy: tuple[float, float], origin_xy: tuple[float, float], resolution_m: float
) -> list[tuple[int, int]]:
    """Scalar Amanatides-Woo walk for one segment, in visiting order: the reference for tests and
    the baseline for benchmarks (ties step both axes, as :func:`traverse_segments`)."""
    sx, sy = (start_xy[0] - origin_xy[0]) / resolution_m, (start_xy[1] - origin_xy[1]) / resolution_m
    ex, ey = (end_xy[0] - origin_xy[0]) / resolution_m, (end_xy[1] - origin_xy[1]) / resolution_m
    return [(row, col) for row, col, _ in _dda_cells(sx, sy, ex, ey)]


@numba.njit(cache=True)
def _mark_scan_cells_kernel(
    start: FloatArray, end: FloatArray, hit: NDArray[np.bool_], h: int, w: int, mark: NDArray[np.int8], out: IntArray
) -> int:  # pragma: no cover - compiled; checked against traverse_segments in the tests
    n_out = 0
    for b in range(start.shape[0]):
        for row, col, is_end in _dda_cells_nb(start[b, 0], start[b, 1], end[b, 0], end[b, 1]):
            if 0 <= row < h and 0 <= col < w:
                f = row * w + col
                mark[f] |= 2 if (is_end and hit[b]) else 1
                out[n_out] = f
                n_out += 1
    return n_out


def mark_scan_cells(
    start_xy: FloatArray,
    end_xy: FloatArray,
    hit: NDArray[np.bool_],
    origin_xy: tuple[float, float],
    resolution_m: float,
    shape: tuple[int, int],
) -> tuple[IntArray, IntArray]:
    """(free, occupied) flat cell indices of one scan, compiled DDA walk (numba) per beam.

    Same cell sets and the same rules as the numpy path in ``OccupancyGrid.update`` with
    :func:`traverse_segments`: end cells of ``hit`` beams are occupied and never free; all other
    traversed in-grid cells are free; indices may repeat. About 10x faster than the numpy path.
    """
    s = (np.asarray(start_xy, dtype=np.float64) - np.asarray(origin_xy)) / resolution_m
    e = (np.asarray(end_xy, dtype=np.float64) - np.asarray(origin_xy)) / resolution_m
    h, w = shape
    cap = int(np.sum(np.abs(np.floor(e) - np.floor(s)))) + len(s)
    out = np.empty(cap, dtype=np.int64)
    mark = np.zeros(h * w, dtype=np.int8)
    n = _mark_scan_cells_kernel(
        np.ascontiguousarray(s), np.ascontiguousarray(e), np.ascontiguousarray(hit), h, w, mark, out
    )
    idx = out[:n]
    m = mark[idx]
    return idx[m == 1], idx[(m & 2) != 0]
