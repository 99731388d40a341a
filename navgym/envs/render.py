"""Headless top-down frames of a navigation episode (pure numpy, no GUI, no matplotlib).

World obstacles in dark grey on white, the path so far in blue, the scan endpoints in red, the goal as a
green disc of the goal tolerance, the robot as an orange disc of ROBOT_RADIUS_M with a black heading tick.
:meth:`TopDownRenderer.render_belief` draws what a SLAM agent believes instead: the SLAM occupancy grid
as the background, the estimated pose with its 3-sigma position ellipse, the landmarks with theirs, and
(in simulation, for comparison) the true pose as a grey ring.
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
LANDMARK_RGB = (20, 140, 60)
ELLIPSE_RGB = (150, 60, 200)
TRUTH_RGB = (120, 120, 120)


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

    def _ellipse(self, img: ImageArray, mean: PointLike, cov: FloatArray, rgb: tuple[int, int, int]) -> None:
        """The 3-sigma ellipse of a (2, 2) position covariance, as an outline."""
        c = np.asarray(cov, dtype=np.float64)[:2, :2]
        vals, vecs = np.linalg.eigh(0.5 * (c + c.T))
        if not np.all(np.isfinite(vals)):
            return
        t = np.linspace(0.0, 2.0 * math.pi, 97)
        circle = np.stack([np.cos(t), np.sin(t)], axis=1) * 3.0 * np.sqrt(np.maximum(vals, 0.0))
        self._polyline(img, np.asarray(mean, dtype=np.float64)[:2] + circle @ vecs.T, rgb)

    def render_belief(
        self,
        grid: object,
        pose: PointLike,
        pose_cov: FloatArray,
        *,
        landmarks: FloatArray | None = None,
        landmark_covs: FloatArray | None = None,
        true_pose: PointLike | None = None,
        path_xy: FloatArray | None = None,
        goal_xy: PointLike | None = None,
        goal_tolerance_m: float = 0.2,
    ) -> ImageArray:
        """One uint8 (H, W, 3) frame of the agent's belief: ``grid`` (an OccupancyGrid: occupied dark,
        free white, never observed light grey) sampled at every pixel centre, the estimate ``pose`` with
        its covariance, the landmarks (M, 2) with (M, 2, 2) covariances, and the truth if given."""
        h, w = self.shape[:2]
        rows, cols = np.mgrid[0:h, 0:w]
        xy = np.stack(
            [
                self.origin_xy[0] + (cols.ravel() + 0.5) * self.resolution_m,
                self.origin_xy[1] + (h - 1 - rows.ravel() + 0.5) * self.resolution_m,
            ],
            axis=1,
        )
        rc = grid.world_to_cell(xy)  # type: ignore[attr-defined]
        inside = grid.in_bounds(rc)  # type: ignore[attr-defined]
        ros = grid.to_ros()  # type: ignore[attr-defined]
        v = np.full(len(xy), -1, dtype=np.int16)
        v[inside] = ros[rc[inside, 0], rc[inside, 1]]
        img = np.empty((h * w, 3), dtype=np.uint8)
        img[:] = UNKNOWN_RGB  # outside the grid or never observed: unknown, never drawn as free
        known = v >= 0
        shade = (255 - np.clip(v[known], 0, 100) * (255 - OCCUPIED_RGB[0]) // 100).astype(np.uint8)
        img[known] = shade[:, None]
        img = img.reshape(h, w, 3)
        if goal_xy is not None:
            self._disc(img, goal_xy, goal_tolerance_m, GOAL_RGB)
        if path_xy is not None:
            self._polyline(img, path_xy, PATH_RGB)
        if landmarks is not None:
            lm = np.asarray(landmarks, dtype=np.float64).reshape(-1, 2)
            for i, m in enumerate(lm):
                for arm in (np.array([2 * self.resolution_m, 0.0]), np.array([0.0, 2 * self.resolution_m])):
                    self._polyline(img, np.stack([m - arm, m + arm]), LANDMARK_RGB)  # a cross
                if landmark_covs is not None:
                    self._ellipse(img, m, np.asarray(landmark_covs)[i], LANDMARK_RGB)
        if true_pose is not None:
            t = np.linspace(0.0, 2.0 * math.pi, 73)
            ring = np.stack([np.cos(t), np.sin(t)], axis=1) * ROBOT_RADIUS_M + np.asarray(true_pose, np.float64)[:2]
            self._polyline(img, ring, TRUTH_RGB)
        x, y, th = float(pose[0]), float(pose[1]), float(pose[2])
        self._disc(img, (x, y), ROBOT_RADIUS_M, ROBOT_RGB)
        tip = np.array([[x, y], [x + ROBOT_RADIUS_M * math.cos(th), y + ROBOT_RADIUS_M * math.sin(th)]])
        self._polyline(img, tip, HEADING_RGB)
        self._ellipse(img, (x, y), pose_cov, ELLIPSE_RGB)
        return img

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
