"""Log-odds occupancy grid (design document sections 4.3-4.4), the map the planners read.

Cells are indexed ``[row, col]`` with row = y and col = x; cell (0, 0) is the lower-left cell and
``origin_xy`` is the world position of its lower-left corner (the ROS ``MapMetaData.origin``
convention). Values export in the ROS convention: int8, -1 unknown, 0..100 occupancy percent.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True, slots=True)
class GridConfig:
    """Inverse sensor model in log-odds (eq. 4.6); ``l_occ_logodds > |l_free_logodds|`` (section 4.3)."""

    l_occ_logodds: float = 0.85
    l_free_logodds: float = -0.4
    l_min_logodds: float = -4.0
    l_max_logodds: float = 4.0
    no_return_clear_m: float = 3.5  # a no-return beam clears free space up to this distance
    max_range_m: float = 3.5

    def __post_init__(self) -> None:
        if not self.l_occ_logodds > 0:
            raise ValueError(f"l_occ_logodds must be > 0, got {self.l_occ_logodds}")
        if not self.l_free_logodds < 0:
            raise ValueError(f"l_free_logodds must be < 0, got {self.l_free_logodds}")
        if not self.l_occ_logodds > abs(self.l_free_logodds):
            raise ValueError(
                f"need l_occ_logodds > |l_free_logodds| (section 4.3), got {self.l_occ_logodds}, "
                f"{self.l_free_logodds}"
            )
        if not self.l_min_logodds < 0 < self.l_max_logodds:
            raise ValueError(f"need l_min < 0 < l_max, got {self.l_min_logodds}, {self.l_max_logodds}")
        if self.no_return_clear_m < 0 or self.max_range_m <= 0:
            raise ValueError(
                f"no_return_clear_m must be >= 0 and max_range_m > 0, got "
                f"{self.no_return_clear_m}, {self.max_range_m}"
            )


class OccupancyGrid:
    """A 2D log-odds grid sized from an extent, origin at the lower-left corner.

    ``log_odds`` (float64, H x W) holds l(m_i) (eq. 4.4), 0 = prior P = 0.5; ``observed`` marks
    cells any beam has touched, so never-seen cells export as unknown (-1).
    """

    def __init__(
        self,
        width_m: float,
        height_m: float,
        resolution_m: float = 0.05,
        origin_xy: tuple[float, float] = (0.0, 0.0),
        config: GridConfig | None = None,
    ) -> None:
        if not (np.isfinite(resolution_m) and resolution_m > 0):
            raise ValueError(f"resolution_m must be finite and > 0, got {resolution_m}")
        if not (np.isfinite(width_m) and np.isfinite(height_m) and width_m > 0 and height_m > 0):
            raise ValueError(f"width_m and height_m must be finite and > 0, got {width_m}, {height_m}")
        if len(origin_xy) != 2 or not np.all(np.isfinite(origin_xy)):
            raise ValueError(f"origin_xy must be a finite (x, y), got {origin_xy!r}")
        self.resolution_m = float(resolution_m)
        self.origin_xy = (float(origin_xy[0]), float(origin_xy[1]))
        self.config = config or GridConfig()
        w = int(np.ceil(width_m / resolution_m - 1e-9))
        h = int(np.ceil(height_m / resolution_m - 1e-9))
        self.log_odds: FloatArray = np.zeros((h, w), dtype=np.float64)
        self.observed: NDArray[np.bool_] = np.zeros((h, w), dtype=bool)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_array(
        cls,
        values: NDArray[np.integer] | list,
        resolution_m: float,
        origin_xy: tuple[float, float] = (0.0, 0.0),
        config: GridConfig | None = None,
    ) -> OccupancyGrid:
        """Build from ROS occupancy values (H x W, row 0 = bottom): -1 unknown, 0..100 percent."""
        v = np.asarray(values)
        if v.ndim != 2 or v.size == 0:
            raise ValueError(f"values must be a non-empty 2D array, got shape {v.shape}")
        if not np.issubdtype(v.dtype, np.integer):
            if not np.all(np.isfinite(v)) or not np.all(v == np.round(v)):
                raise ValueError("values must be integers in {-1, 0..100}")
            v = v.astype(np.int64)
        bad = (v < -1) | (v > 100)
        if np.any(bad):
            raise ValueError(f"values must be in {{-1, 0..100}}, got {np.unique(v[bad])[:5]}")
        h, w = v.shape
        g = cls(w * resolution_m, h * resolution_m, resolution_m, origin_xy, config)
        g.log_odds = np.zeros((h, w))  # exact shape even with float round-off in the extent
        g.observed = v >= 0
        p = np.clip(v.astype(np.float64) / 100.0, 1e-3, 1 - 1e-3)
        lo = np.log(p / (1.0 - p))  # eq. 4.4
        g.log_odds = np.where(g.observed, np.clip(lo, g.config.l_min_logodds, g.config.l_max_logodds), 0.0)
        g.log_odds[(v == 50)] = 0.0
        return g

    def copy(self) -> OccupancyGrid:
        g = OccupancyGrid.__new__(OccupancyGrid)
        g.resolution_m, g.origin_xy, g.config = self.resolution_m, self.origin_xy, self.config
        g.log_odds, g.observed = self.log_odds.copy(), self.observed.copy()
        return g

    # ------------------------------------------------------------------ views
    @property
    def shape(self) -> tuple[int, int]:
        return self.log_odds.shape  # type: ignore[return-value]

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) for matplotlib's ``imshow(..., origin='lower', extent=...)``."""
        h, w = self.shape
        x0, y0 = self.origin_xy
        return (x0, x0 + w * self.resolution_m, y0, y0 + h * self.resolution_m)

    def probability(self) -> FloatArray:
        """P(m_i | z_1:k) = 1 - 1 / (1 + exp(l)) (eq. 4.5)."""
        return 1.0 - 1.0 / (1.0 + np.exp(self.log_odds))

    def to_ros(self) -> NDArray[np.int8]:
        """int8 ROS values: -1 never observed, else round(100 P) in 0..100."""
        out = np.rint(100.0 * self.probability()).astype(np.int8)
        out[~self.observed] = -1
        return out

    # ------------------------------------------------------------------ coordinates
    def world_to_cell(self, xy: FloatArray) -> IntArray:
        """World points (..., 2) -> integer cells (..., 2) as (row, col); may be out of bounds."""
        p = np.asarray(xy, dtype=np.float64)
        col = np.floor((p[..., 0] - self.origin_xy[0]) / self.resolution_m).astype(np.int64)
        row = np.floor((p[..., 1] - self.origin_xy[1]) / self.resolution_m).astype(np.int64)
        return np.stack([row, col], axis=-1)

    def cell_to_world(self, rc: IntArray) -> FloatArray:
        """Cells (..., 2) as (row, col) -> world coordinates (..., 2) of the cell centres."""
        c = np.asarray(rc)
        x = self.origin_xy[0] + (c[..., 1] + 0.5) * self.resolution_m
        y = self.origin_xy[1] + (c[..., 0] + 0.5) * self.resolution_m
        return np.stack([x, y], axis=-1)

    def in_bounds(self, rc: IntArray) -> NDArray[np.bool_]:
        c = np.asarray(rc)
        h, w = self.shape
        return (c[..., 0] >= 0) & (c[..., 0] < h) & (c[..., 1] >= 0) & (c[..., 1] < w)
