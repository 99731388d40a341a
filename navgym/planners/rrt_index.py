"""The RRT trees' nearest-neighbour index (Algorithm 3 line 5), compiled for ``navgym.planners.rrt_kernels``.

Nodes are kept in a bucket grid of square bins (side ``bin_m``) over the costmap: ``head[bin]`` is the last
node put in the bin and ``nxt[node]`` the one before it (-1 ends the list). A query searches ring by ring
around its bin; ring k is the last one needed once the best squared distance is below (k bin_m)^2, since
every node beyond it is at least that far. While the tree is small (fewer nodes than the bins of the next
ring) a linear scan is cheaper and is used instead. Ties go to the lowest node index, as a linear argmin does.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = ["Bins", "_bin_of", "_insert", "nearest", "new_bins"]


# the bins' geometry: (origin x, origin y, bin side bin_m, 1 / bin_m, bin columns, bin rows)
Bins = tuple[float, float, float, float, int, int]


@numba.njit(cache=True, nogil=True)
def _bin_of(x: float, y: float, bins: Bins) -> tuple[int, int]:
    """(column, row) of the bin holding (x, y), clamped to the grid of bins."""
    ox, oy, _, inv_bin, nbx, nby = bins
    bx = int((x - ox) * inv_bin)
    by = int((y - oy) * inv_bin)
    return min(max(bx, 0), nbx - 1), min(max(by, 0), nby - 1)


@numba.njit(cache=True, nogil=True, inline="always")
def _bin_counts(free: NDArray[np.bool_], res: float, bin_m: float) -> tuple[int, int]:
    """(columns, rows) of the square bins of side ``bin_m`` covering the grid ``free`` of cell size ``res``."""
    h, w = free.shape
    return max(math.ceil(w * res / bin_m), 1), max(math.ceil(h * res / bin_m), 1)


@numba.njit(cache=True, nogil=True)
def new_bins(
    free: NDArray[np.bool_], grid: tuple[float, float, float], bin_m: float, cap: int
) -> tuple[Bins, NDArray[np.int32], NDArray[np.int32]]:
    """An empty index for up to ``cap`` nodes over the grid ``free`` (``grid`` = (ox, oy, cell size)): (its
    ``Bins``, ``head`` all -1, ``nxt``)."""
    ox, oy, res = grid
    nbx, nby = _bin_counts(free, res, bin_m)
    bins = (ox, oy, bin_m, 1.0 / bin_m, nbx, nby)
    return bins, np.full(nbx * nby, -1, dtype=np.int32), np.empty(cap, dtype=np.int32)


@numba.njit(cache=True, nogil=True)
def _insert(nodes: NDArray[np.float64], i: int, head: NDArray[np.int32], nxt: NDArray[np.int32], bins: Bins) -> None:
    """Put node ``i`` at the front of its bin's list."""
    bx, by = _bin_of(nodes[i, 0], nodes[i, 1], bins)
    b = by * bins[4] + bx
    nxt[i] = head[b]
    head[b] = i


@numba.njit(cache=True, nogil=True)
def nearest(
    nodes: NDArray[np.float64],
    n: int,
    qx: float,
    qy: float,
    head: NDArray[np.int32],
    nxt: NDArray[np.int32],
    bins: Bins,
) -> tuple[int, float]:
    """(index, squared distance) of the node nearest to q among the first ``n`` (lowest index on ties)."""
    bin_m, nbx, nby = bins[2], bins[4], bins[5]
    best, bd2 = -1, np.inf
    bx, by = _bin_of(qx, qy, bins)
    k = 0
    kmax = max(nbx, nby)
    while True:
        if (2 * k + 1) * (2 * k + 1) > n:  # a linear scan is cheaper than the rest of the rings
            best, bd2 = -1, np.inf
            for i in range(n):
                dx, dy = nodes[i, 0] - qx, nodes[i, 1] - qy
                d2 = dx * dx + dy * dy
                if d2 < bd2:
                    best, bd2 = i, d2
            return best, bd2
        for yy in range(by - k, by + k + 1):
            if yy < 0 or yy >= nby:
                continue
            edge = yy == by - k or yy == by + k
            step = 1 if edge else 2 * k
            xx = bx - k
            while xx <= bx + k:
                if 0 <= xx < nbx:
                    i = head[yy * nbx + xx]
                    while i >= 0:
                        dx, dy = nodes[i, 0] - qx, nodes[i, 1] - qy
                        d2 = dx * dx + dy * dy
                        if d2 < bd2 or (d2 == bd2 and i < best):
                            best, bd2 = i, d2
                        i = nxt[i]
                if step == 0:
                    break
                xx += step
        if best >= 0 and bd2 < (k * bin_m) ** 2:
            return best, bd2
        if k > kmax:
            return best, bd2
        k += 1
