"""Path utilities: length, densify / resample, and exact collision checks of segments on a costmap.

The segment check walks every cell the segment passes through (Amanatides-Woo voxel traversal); where
the segment crosses a cell corner exactly, both side cells count as touched (conservative), which is
the same rule the grid search uses against corner cutting.
"""

from __future__ import annotations

import itertools

import numba
import numpy as np
from numpy.typing import NDArray

from navgym.planners.costmap import Costmap, CostmapCache, CostmapConfig
from navgym.slam.grid import OccupancyGrid

FloatArray = NDArray[np.float64]

_TIE = 1e-9  # relative tolerance on the traversal's crossing parameters for an exact corner crossing


def _as_path(path: object) -> FloatArray:
    p = np.asarray(path, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) == 0 or not np.all(np.isfinite(p)):
        raise ValueError(f"path must be a finite (N>=1, 2) array, got shape {p.shape}")
    return p


def path_length(path: object) -> float:
    """Sum of segment lengths [m] of an (N, 2) polyline."""
    p = _as_path(path)
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))


def densify(path: object, max_step_m: float) -> FloatArray:
    """Insert points so no segment is longer than ``max_step_m``; the original vertices are kept."""
    p = _as_path(path)
    if not (np.isfinite(max_step_m) and max_step_m > 0):
        raise ValueError(f"max_step_m must be finite and > 0, got {max_step_m}")
    out = [p[:1]]
    for a, b in itertools.pairwise(p):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / max_step_m - 1e-12)))
        t = np.arange(1, n + 1)[:, None] / n
        out.append(a + t * (b - a))
    return np.vstack(out)


def resample_path(path: object, spacing_m: float) -> FloatArray:
    """Points every ``spacing_m`` of arc length; the first and last points are the path's own endpoints."""
    p = _as_path(path)
    if not (np.isfinite(spacing_m) and spacing_m > 0):
        raise ValueError(f"spacing_m must be finite and > 0, got {spacing_m}")
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    total = s[-1]
    if total == 0.0:
        return p[[0, -1]].copy()
    n = max(1, int(np.ceil(total / spacing_m - 1e-9)))
    q = np.linspace(0.0, total, n + 1)
    keep = np.concatenate([[True], seg > 0])  # drop repeated points so s is strictly increasing
    out = np.stack([np.interp(q, s[keep], p[keep, 0]), np.interp(q, s[keep], p[keep, 1])], axis=1)
    out[0], out[-1] = p[0], p[-1]
    return out


@numba.njit(cache=True, nogil=True)
def _blocked(free: NDArray[np.bool_], r: int, c: int) -> bool:
    h, w = free.shape
    return r < 0 or r >= h or c < 0 or c >= w or not free[r, c]


@numba.njit(cache=True, nogil=True)
def segment_free_cells(
    free: NDArray[np.bool_], x0: float, y0: float, x1: float, y1: float, ox: float, oy: float, res: float
) -> bool:
    """True if every cell the segment (x0, y0)-(x1, y1) touches is in bounds and free."""
    fx0, fy0 = (x0 - ox) / res, (y0 - oy) / res
    fx1, fy1 = (x1 - ox) / res, (y1 - oy) / res
    c, r = int(np.floor(fx0)), int(np.floor(fy0))
    ce, re = int(np.floor(fx1)), int(np.floor(fy1))
    if _blocked(free, r, c):
        return False
    dx, dy = fx1 - fx0, fy1 - fy0
    sc = 1 if dx > 0 else (-1 if dx < 0 else 0)
    sr = 1 if dy > 0 else (-1 if dy < 0 else 0)
    inf = np.inf
    tmx = ((c + 1 - fx0) / dx if dx > 0 else (c - fx0) / dx) if sc != 0 else inf
    tmy = ((r + 1 - fy0) / dy if dy > 0 else (r - fy0) / dy) if sr != 0 else inf
    tdx = 1.0 / abs(dx) if sc != 0 else inf
    tdy = 1.0 / abs(dy) if sr != 0 else inf
    n = abs(ce - c) + abs(re - r)
    for _ in range(n + 2):
        if r == re and c == ce:
            return True
        if tmx < tmy - _TIE:
            if tmx > 1.0:
                return True
            c += sc
            tmx += tdx
        elif tmy < tmx - _TIE:
            if tmy > 1.0:
                return True
            r += sr
            tmy += tdy
        else:  # exact corner crossing: both side cells are touched
            if tmx > 1.0:
                return True
            if _blocked(free, r, c + sc) or _blocked(free, r + sr, c):
                return False
            c += sc
            r += sr
            tmx += tdx
            tmy += tdy
        if _blocked(free, r, c):
            return False
    return not _blocked(free, re, ce)


@numba.njit(cache=True, nogil=True)
def first_blocked_segment(free: NDArray[np.bool_], pts: FloatArray, ox: float, oy: float, res: float) -> int:
    """Index i of the first segment pts[i]-pts[i+1] touching a blocked cell, or -1 if none (a single
    point checks its own cell)."""
    if len(pts) == 1:
        return -1 if segment_free_cells(free, pts[0, 0], pts[0, 1], pts[0, 0], pts[0, 1], ox, oy, res) else 0
    for i in range(len(pts) - 1):
        if not segment_free_cells(free, pts[i, 0], pts[i, 1], pts[i + 1, 0], pts[i + 1, 1], ox, oy, res):
            return i
    return -1


def path_collides(grid_or_costmap: OccupancyGrid | Costmap, path: object, config: CostmapConfig | None = None) -> bool:
    """True if any segment of ``path`` touches a cell that is not free on the costmap (an OccupancyGrid is
    inflated with ``config``, default robot-radius inflation, unknown blocked)."""
    p = _as_path(path)
    cm = CostmapCache().get(grid_or_costmap, config or CostmapConfig())
    return bool(first_blocked_segment(cm.free, p, cm.origin_xy[0], cm.origin_xy[1], cm.resolution_m) >= 0)
