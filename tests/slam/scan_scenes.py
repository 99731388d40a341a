"""Synthetic scenes for the scan-matcher tests and benchmark: maps whose walls run along cell centres, and
scans ray-cast in closed form against the same walls (so the map has no discretisation error)."""

from __future__ import annotations

import math

import numpy as np

from navgym.constants import SCAN_OFFSET_X_M
from navgym.slam.grid import OccupancyGrid

RES = 0.05


def centre(origin: float, k: int) -> float:
    """World coordinate of the centre of cell index k."""
    return origin + (k + 0.5) * RES


def _segments_to_cells(values: np.ndarray, origin: tuple[float, float], segs: list[tuple[float, ...]]) -> None:
    for x0, y0, x1, y1 in segs:
        n = round(max(abs(x1 - x0), abs(y1 - y0)) / RES) + 1
        for t in np.linspace(0.0, 1.0, n):
            c = math.floor((x0 + t * (x1 - x0) - origin[0]) / RES)
            r = math.floor((y0 + t * (y1 - y0) - origin[1]) / RES)
            values[r, c] = 100


def room_scene(size_cells: tuple[int, int] = (120, 100)) -> tuple[OccupancyGrid, list[tuple[float, ...]]]:
    """A 6 x 5 m grid: a room with walls 10 cells in from the edges and a square box inside (outlines on
    cell centres), free inside the room, unknown outside it and inside the box."""
    w, h = size_cells
    origin = (-w * RES / 2, -h * RES / 2)
    x0, x1 = centre(origin[0], 10), centre(origin[0], w - 11)
    y0, y1 = centre(origin[1], 10), centre(origin[1], h - 11)
    bx0, bx1 = centre(origin[0], w // 2 + 10), centre(origin[0], w // 2 + 16)
    by0, by1 = centre(origin[1], h // 2 + 8), centre(origin[1], h // 2 + 14)
    segs = [
        (x0, y0, x1, y0),
        (x1, y0, x1, y1),
        (x1, y1, x0, y1),
        (x0, y1, x0, y0),
        (bx0, by0, bx1, by0),
        (bx1, by0, bx1, by1),
        (bx1, by1, bx0, by1),
        (bx0, by1, bx0, by0),
    ]
    values = np.full((h, w), -1, dtype=np.int64)
    values[10 : h - 10, 10 : w - 10] = 0
    values[h // 2 + 8 : h // 2 + 15, w // 2 + 10 : w // 2 + 17] = -1
    _segments_to_cells(values, origin, segs)
    return OccupancyGrid.from_array(values, RES, origin), segs


def corridor_scene() -> tuple[OccupancyGrid, list[tuple[float, ...]]]:
    """A 1 m wide, 20 m long corridor along x (walls on cell centres), far longer than the lidar's reach."""
    w, h = 400, 40
    origin = (-10.0, -1.0)
    ya, yb = centre(origin[1], 10), centre(origin[1], 30)
    segs = [(-9.9, ya, 9.9, ya), (-9.9, yb, 9.9, yb)]
    values = np.full((h, w), -1, dtype=np.int64)
    values[10:31, :] = 0
    _segments_to_cells(values, origin, segs)
    return OccupancyGrid.from_array(values, RES, origin), segs


def cast(
    pose: np.ndarray,
    segs: list[tuple[float, ...]],
    n_beams: int = 360,
    max_range_m: float = 3.5,
    noise_m: float = 0.0,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """Robot-frame end points (M, 2) of the beams that hit a segment within range, from the sensor at the
    LDS-01 offset; each end point perturbed by isotropic N(0, noise_m^2) (the matcher's sensor model)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    o = pose[:2] + np.array([c * SCAN_OFFSET_X_M, s * SCAN_OFFSET_X_M])
    alpha = np.arange(n_beams) * (2 * math.pi / n_beams)
    u = np.stack([np.cos(pose[2] + alpha), np.sin(pose[2] + alpha)], 1)
    best = np.full(n_beams, np.inf)
    for x0, y0, x1, y1 in segs:
        e = np.array([x1 - x0, y1 - y0])
        den = u[:, 0] * (-e[1]) - u[:, 1] * (-e[0])
        with np.errstate(divide="ignore", invalid="ignore"):
            dx, dy = x0 - o[0], y0 - o[1]
            t = (dx * (-e[1]) - dy * (-e[0])) / den  # o + t u = p0 + q e
            q = (u[:, 0] * dy - u[:, 1] * dx) / den
        hit = (np.abs(den) > 1e-12) & (t > 1e-9) & (q >= 0) & (q <= 1)
        best = np.where(hit & (t < best), t, best)
    keep = best <= max_range_m
    pts = SCAN_OFFSET_X_M * np.array([1.0, 0.0]) + best[keep, None] * np.stack(
        [np.cos(alpha[keep]), np.sin(alpha[keep])], 1
    )
    if noise_m > 0:
        if rng is None:
            raise ValueError("noise needs an rng")
        pts = pts + rng.normal(0.0, noise_m, pts.shape)
    return pts
