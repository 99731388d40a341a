"""SE(2) helpers and the grids' raster-cell convention, shared by every package (pure numpy)."""

from __future__ import annotations

from typing import TYPE_CHECKING, TypeAlias

import numpy as np
from numpy.typing import NDArray

FloatArray: TypeAlias = NDArray[np.float64]
Pose2D: TypeAlias = FloatArray  # (3,) x [m], y [m], theta [rad]


def wrap_angle(a: float | FloatArray) -> float | FloatArray:
    """Wrap angles to (-pi, pi]."""
    w = np.pi - np.mod(np.pi - np.asarray(a, dtype=np.float64), 2.0 * np.pi)
    return float(w) if np.ndim(w) == 0 else w


def as_pose(p: object) -> Pose2D:
    """(x, y) or (x, y, theta) -> float64 (3,); raises ValueError otherwise."""
    a = np.asarray(p, dtype=np.float64).reshape(-1)
    if a.shape == (2,):
        a = np.array([a[0], a[1], 0.0])
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"pose must be finite (x, y) or (x, y, theta), got {p!r}")
    return a


def se2_compose(a: Pose2D, b: Pose2D) -> Pose2D:
    """a (+) b: pose b expressed in frame a, returned in a's parent frame."""
    c, s = np.cos(a[2]), np.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], wrap_angle(a[2] + b[2])])


def se2_inverse(a: Pose2D) -> Pose2D:
    c, s = np.cos(a[2]), np.sin(a[2])
    return np.array([-c * a[0] - s * a[1], s * a[0] - c * a[1], wrap_angle(-a[2])])


def transform_points(pose: Pose2D, pts: FloatArray) -> FloatArray:
    """Body-frame points (N, 2) -> world frame (eq. 4.7: p_map = R(theta) p_robot + t)."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    rot = np.array([[c, -s], [s, c]])
    return np.asarray(pts, dtype=np.float64) @ rot.T + pose[:2]


class RasterFrame:
    """The raster-cell convention of the grids (occupancy grid, costmap): row = y, col = x, row 0 at the
    bottom, cell (r, c) covering [x0 + c res, x0 + (c + 1) res) x [y0 + r res, y0 + (r + 1) res). A mixin: the
    class provides ``shape`` (H, W), ``origin_xy`` (x0, y0) [m] and ``resolution_m``."""

    __slots__ = ()
    origin_xy: tuple[float, float]
    resolution_m: float

    if TYPE_CHECKING:

        @property
        def shape(self) -> tuple[int, int]: ...

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) for matplotlib's ``imshow(..., origin='lower', extent=...)``."""
        h, w = self.shape
        x0, y0 = self.origin_xy
        return (x0, x0 + w * self.resolution_m, y0, y0 + h * self.resolution_m)

    def world_to_cell(self, xy: FloatArray) -> NDArray[np.int64]:
        """World points (..., 2) -> integer cells (..., 2) as (row, col); may be out of bounds."""
        p = np.asarray(xy, dtype=np.float64)
        col = np.floor((p[..., 0] - self.origin_xy[0]) / self.resolution_m).astype(np.int64)
        row = np.floor((p[..., 1] - self.origin_xy[1]) / self.resolution_m).astype(np.int64)
        return np.stack([row, col], axis=-1)

    def cell_to_world(self, rc: NDArray[np.integer]) -> FloatArray:
        """Cells (..., 2) as (row, col) -> world coordinates (..., 2) of the cell centres."""
        c = np.asarray(rc)
        x = self.origin_xy[0] + (c[..., 1] + 0.5) * self.resolution_m
        y = self.origin_xy[1] + (c[..., 0] + 0.5) * self.resolution_m
        return np.stack([x, y], axis=-1)

    def in_bounds(self, rc: NDArray[np.integer]) -> NDArray[np.bool_]:
        """True for the cells (..., 2) inside the (H, W) raster."""
        c = np.asarray(rc)
        h, w = self.shape
        return (c[..., 0] >= 0) & (c[..., 0] < h) & (c[..., 1] >= 0) & (c[..., 1] < w)
