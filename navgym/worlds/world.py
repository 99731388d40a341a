"""Worlds as data: convex polygon obstacles (walls, blocks) and cylinders (landmarks).

Pure numpy, no pybullet: the kinematic backend, the analytic ray caster, ground-truth rasters
for map scoring and optimal path lengths all read these, and ``navgym.sim.scene`` builds the same
data into PyBullet.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def _ccw(poly: FloatArray) -> FloatArray:
    p = np.asarray(poly, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 3:
        raise ValueError(f"polygon must be (K>=3, 2), got shape {p.shape}")
    x, y = p[:, 0], p[:, 1]
    area2 = float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    return p if area2 > 0 else p[::-1].copy()


@dataclass(frozen=True)
class World:
    """A flat indoor world.

    ``polygons`` are convex, counter-clockwise (K, 2) vertex arrays of solid obstacles, extruded to
    ``wall_height_m``; ``cylinders`` is (C, 3) of (x, y, radius), extruded to ``cylinder_height_m``.
    ``bounds`` = (xmin, ymin, xmax, ymax) encloses everything. ``default_start`` is (x, y, theta).
    """

    name: str
    polygons: tuple[FloatArray, ...]
    cylinders: FloatArray
    bounds: tuple[float, float, float, float]
    default_start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    wall_height_m: float = 0.5
    cylinder_height_m: float = 0.5
    segments: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        polys = tuple(_ccw(p) for p in self.polygons)
        object.__setattr__(self, "polygons", polys)
        cyl = np.asarray(self.cylinders, dtype=np.float64).reshape(-1, 3)
        if np.any(cyl[:, 2] <= 0):
            raise ValueError(f"cylinder radii must be > 0, got {cyl[:, 2]}")
        object.__setattr__(self, "cylinders", cyl)
        segs = [np.hstack([p, np.roll(p, -1, axis=0)]) for p in polys]
        object.__setattr__(self, "segments", np.vstack(segs) if segs else np.zeros((0, 4)))

    # ------------------------------------------------------------------ queries
    def ray_cast(self, origin_xy: Sequence[float], angles_rad: FloatArray, max_range_m: float) -> FloatArray:
        """Exact distance along each ray to the first obstacle surface; inf beyond ``max_range_m``."""
        o = np.asarray(origin_xy, dtype=np.float64)
        ang = np.asarray(angles_rad, dtype=np.float64).reshape(-1)
        d = np.stack([np.cos(ang), np.sin(ang)], axis=1)  # (B, 2)
        best = np.full(ang.shape, np.inf)
        if len(self.segments):
            a = self.segments[:, :2]
            e = self.segments[:, 2:] - a  # (M, 2)
            denom = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]  # (B, M)
            ao = a - o  # (M, 2)
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (ao[None, :, 0] * e[None, :, 1] - ao[None, :, 1] * e[None, :, 0]) / denom
                s = (ao[None, :, 0] * d[:, None, 1] - ao[None, :, 1] * d[:, None, 0]) / denom
            ok = (np.abs(denom) > 1e-12) & (t >= 0) & (s >= 0) & (s <= 1)
            best = np.minimum(best, np.where(ok, t, np.inf).min(axis=1))
        if len(self.cylinders):
            c = self.cylinders[:, :2] - o  # (C, 2)
            r = self.cylinders[:, 2]
            b = d @ c.T  # (B, C): projection of centre on ray
            cc = np.sum(c * c, axis=1) - r * r  # (C,)
            disc = b * b - cc[None, :]
            with np.errstate(invalid="ignore"):
                sq = np.sqrt(disc)
            t1 = b - sq
            t2 = b + sq
            t = np.where(t1 >= 0, t1, np.where(t2 >= 0, t2, np.inf))
            t = np.where(disc >= 0, t, np.inf)
            best = np.minimum(best, t.min(axis=1))
        return np.where(best <= max_range_m, best, np.inf)

    def contains(self, xy: FloatArray) -> NDArray[np.bool_]:
        """True for points (N, 2) inside any obstacle."""
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        inside = np.zeros(len(p), dtype=bool)
        for poly in self.polygons:
            a = poly
            e = np.roll(poly, -1, axis=0) - poly
            cross = e[None, :, 0] * (p[:, None, 1] - a[None, :, 1]) - e[None, :, 1] * (p[:, None, 0] - a[None, :, 0])
            inside |= np.all(cross >= 0, axis=1)
        if len(self.cylinders):
            dc = np.linalg.norm(p[:, None, :] - self.cylinders[None, :, :2], axis=2)
            inside |= np.any(dc <= self.cylinders[None, :, 2], axis=1)
        return inside

    def clearance(self, xy: FloatArray) -> FloatArray:
        """Distance [m] from points (N, 2) to the nearest obstacle surface (negative inside one)."""
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        dist = np.full(len(p), np.inf)
        if len(self.segments):
            a = self.segments[:, :2]
            e = self.segments[:, 2:] - a
            ee = np.maximum(np.sum(e * e, axis=1), 1e-18)
            ap = p[:, None, :] - a[None, :, :]
            t = np.clip(np.sum(ap * e[None], axis=2) / ee[None], 0.0, 1.0)
            q = a[None] + t[..., None] * e[None]
            dist = np.minimum(dist, np.linalg.norm(p[:, None, :] - q, axis=2).min(axis=1))
        if len(self.cylinders):
            dc = np.linalg.norm(p[:, None, :] - self.cylinders[None, :, :2], axis=2) - self.cylinders[None, :, 2]
            dist = np.minimum(dist, np.abs(dc).min(axis=1))
        return np.where(self.contains(p), -dist, dist)

    def raster(
        self,
        resolution_m: float,
        origin_xy: Sequence[float] | None = None,
        shape: tuple[int, int] | None = None,
    ) -> tuple[NDArray[np.bool_], tuple[float, float]]:
        """Ground-truth occupancy (rows = y, cols = x, row 0 at the bottom) of cell centres.

        A cylinder thinner than half a cell diagonal (a 1-1.5 cm table leg on a 5 cm raster) can hold no
        cell centre at all and would vanish from the raster; every cell its disc touches is marked instead,
        so a costmap built on the raster inflates it like any obstacle. Thicker cylinders and polygons are
        sampled at cell centres only.

        Returns (occupied[H, W], origin_xy). Defaults cover ``bounds`` plus one cell.
        """
        if resolution_m <= 0:
            raise ValueError(f"resolution_m must be > 0, got {resolution_m}")
        xmin, ymin, xmax, ymax = self.bounds
        if origin_xy is None:
            origin_xy = (xmin - resolution_m, ymin - resolution_m)
        if shape is None:
            shape = (
                int(np.ceil((ymax - origin_xy[1]) / resolution_m)) + 1,
                int(np.ceil((xmax - origin_xy[0]) / resolution_m)) + 1,
            )
        h, w = shape
        xs = origin_xy[0] + (np.arange(w) + 0.5) * resolution_m
        ys = origin_xy[1] + (np.arange(h) + 0.5) * resolution_m
        gx, gy = np.meshgrid(xs, ys)
        occ = self.contains(np.stack([gx.ravel(), gy.ravel()], axis=1)).reshape(h, w)
        thin = self.cylinders[self.cylinders[:, 2] < resolution_m * np.sqrt(0.5)]
        for cx, cy, r in thin:  # cells whose square meets the disc: nearest point of the square within r
            c0, c1 = np.floor((np.array([cx - r, cx + r]) - origin_xy[0]) / resolution_m).astype(int)
            r0, r1 = np.floor((np.array([cy - r, cy + r]) - origin_xy[1]) / resolution_m).astype(int)
            c0, r0, c1, r1 = max(c0, 0), max(r0, 0), min(c1, w - 1), min(r1, h - 1)
            if c0 > c1 or r0 > r1:
                continue
            x_lo = origin_xy[0] + np.arange(c0, c1 + 1) * resolution_m
            y_lo = origin_xy[1] + np.arange(r0, r1 + 1) * resolution_m
            dx = np.clip(cx, x_lo, x_lo + resolution_m) - cx
            dy = np.clip(cy, y_lo, y_lo + resolution_m) - cy
            occ[r0 : r1 + 1, c0 : c1 + 1] |= dy[:, None] ** 2 + dx[None, :] ** 2 <= r * r
        return occ, (float(origin_xy[0]), float(origin_xy[1]))

    def is_free(self, xy: Sequence[float], margin_m: float) -> bool:
        """A disc of radius ``margin_m`` at ``xy`` touches no obstacle and lies inside ``bounds``."""
        x, y = float(xy[0]), float(xy[1])
        xmin, ymin, xmax, ymax = self.bounds
        if not (xmin + margin_m <= x <= xmax - margin_m and ymin + margin_m <= y <= ymax - margin_m):
            return False
        return bool(self.clearance(np.array([[x, y]]))[0] > margin_m)
