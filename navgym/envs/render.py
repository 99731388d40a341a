"""Headless top-down frames of a navigation episode (pure numpy, no GUI, no matplotlib).

World obstacles in dark grey on white, the path so far in blue, the scan endpoints in red, the goal as a
green disc of the goal tolerance, the robot as an orange disc of ROBOT_RADIUS_M with a black heading tick.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from navgym.constants import ROBOT_RADIUS_M
from navgym.worlds import World

FloatArray = NDArray[np.float64]
ImageArray = NDArray[np.uint8]
PointLike = Sequence[float] | FloatArray

FREE_RGB = (255, 255, 255)
OCCUPIED_RGB = (70, 70, 70)
UNKNOWN_RGB = (225, 225, 225)
PATH_RGB = (30, 90, 220)
SCAN_RGB = (220, 30, 30)
GOAL_RGB = (40, 170, 60)
ROBOT_RGB = (245, 150, 30)
HEADING_RGB = (0, 0, 0)


class TopDownRenderer:
    """Draws frames on a fixed canvas: the world's bounds (plus ``margin_m``) when a world is known,
    otherwise a square around ``centre_xy`` of half-size ``half_extent_m`` (real robot)."""

    def __init__(
        self,
        world: World | None,
        resolution_m: float = 0.02,
        *,
        margin_m: float = 0.1,
        centre_xy: PointLike = (0.0, 0.0),
        half_extent_m: float = 4.0,
    ) -> None:
        if not (math.isfinite(resolution_m) and resolution_m > 0):
            raise ValueError(f"resolution_m must be > 0, got {resolution_m}")
        self.resolution_m = float(resolution_m)
        if world is not None:
            xmin, ymin, xmax, ymax = world.bounds
            origin = (xmin - margin_m, ymin - margin_m)
            shape = (
                math.ceil((ymax - ymin + 2 * margin_m) / resolution_m),
                math.ceil((xmax - xmin + 2 * margin_m) / resolution_m),
            )
            occ, _ = world.raster(resolution_m, origin_xy=origin, shape=shape)
            bg = np.empty((*shape, 3), dtype=np.uint8)
            bg[:] = FREE_RGB
            bg[occ] = OCCUPIED_RGB
        else:
            origin = (centre_xy[0] - half_extent_m, centre_xy[1] - half_extent_m)
            n = math.ceil(2 * half_extent_m / resolution_m)
            bg = np.empty((n, n, 3), dtype=np.uint8)
            bg[:] = UNKNOWN_RGB
        self.origin_xy = (float(origin[0]), float(origin[1]))
        self._background = bg[::-1].copy()  # raster row 0 is the bottom; image row 0 is the top

    @property
    def shape(self) -> tuple[int, int, int]:
        return self._background.shape  # type: ignore[return-value]

    def to_pixels(self, xy: FloatArray) -> NDArray[np.int64]:
        """World points (N, 2) -> (row, col) pixel indices (may fall outside the canvas)."""
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        col = np.floor((p[:, 0] - self.origin_xy[0]) / self.resolution_m).astype(np.int64)
        row = self.shape[0] - 1 - np.floor((p[:, 1] - self.origin_xy[1]) / self.resolution_m).astype(np.int64)
        return np.stack([row, col], axis=1)

    def _put(self, img: ImageArray, rc: NDArray[np.int64], rgb: tuple[int, int, int]) -> None:
        h, w = img.shape[:2]
        ok = (rc[:, 0] >= 0) & (rc[:, 0] < h) & (rc[:, 1] >= 0) & (rc[:, 1] < w)
        img[rc[ok, 0], rc[ok, 1]] = rgb

    def _disc(self, img: ImageArray, centre: PointLike, radius_m: float, rgb: tuple[int, int, int]) -> None:
        n = math.ceil(radius_m / self.resolution_m) + 1
        off = np.arange(-n, n + 1) * self.resolution_m
        gx, gy = np.meshgrid(off, off)
        inside = gx**2 + gy**2 <= radius_m**2
        pts = np.stack([centre[0] + gx[inside], centre[1] + gy[inside]], axis=1)
        self._put(img, self.to_pixels(pts), rgb)

    def _polyline(self, img: ImageArray, pts: FloatArray, rgb: tuple[int, int, int]) -> None:
        p = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        if len(p) == 0:
            return
        if len(p) == 1:
            self._put(img, self.to_pixels(p), rgb)
            return
        seg = np.diff(p, axis=0)
        n = np.maximum(np.ceil(np.hypot(seg[:, 0], seg[:, 1]) / (0.5 * self.resolution_m)).astype(np.int64), 1)
        idx = np.repeat(np.arange(len(seg)), n)
        frac = (np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n, n)
        samples = np.vstack([p[idx] + frac[:, None] * seg[idx], p[-1:]])
        self._put(img, self.to_pixels(samples), rgb)

    def render(
        self,
        pose: PointLike | None,
        *,
        path_xy: FloatArray | None = None,
        scan_points_xy: FloatArray | None = None,
        goal_xy: PointLike | None = None,
        goal_tolerance_m: float = 0.2,
    ) -> ImageArray:
        """One uint8 (H, W, 3) frame."""
        img = self._background.copy()
        if goal_xy is not None:
            self._disc(img, goal_xy, goal_tolerance_m, GOAL_RGB)
        if path_xy is not None:
            self._polyline(img, path_xy, PATH_RGB)
        if scan_points_xy is not None and len(scan_points_xy):
            rc = self.to_pixels(scan_points_xy)
            for dr, dc in ((0, 0), (0, 1), (1, 0), (1, 1)):  # 2x2 dots
                self._put(img, rc + np.array([dr, dc]), SCAN_RGB)
        if pose is not None:
            x, y, th = float(pose[0]), float(pose[1]), float(pose[2])
            self._disc(img, (x, y), ROBOT_RADIUS_M, ROBOT_RGB)
            tip = np.array([[x, y], [x + ROBOT_RADIUS_M * math.cos(th), y + ROBOT_RADIUS_M * math.sin(th)]])
            self._polyline(img, tip, HEADING_RGB)
        return img
