"""Log-odds occupancy grid (design document sections 4.3-4.4), the map the planners read.

Cells are indexed ``[row, col]`` with row = y and col = x; cell (0, 0) is the lower-left cell and
``origin_xy`` is the world position of its lower-left corner (the ROS ``MapMetaData.origin``
convention). Values export in the ROS convention: int8, -1 unknown, 0..100 occupancy percent.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from navgym.constants import SCAN_OFFSET_X_M
from navgym.geometry import RasterFrame
from navgym.slam.landmarks import validate_scan
from navgym.slam.raycast import mark_scan_cells, traverse_segments

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True, slots=True)
class GridConfig:
    """Inverse sensor model in log-odds (eq. 4.6); ``l_occ_logodds > |l_free_logodds|`` (section 4.3).

    ``traversal``: "numba" walks each beam with a compiled DDA (fast), "numpy" computes all grid
    crossings of the scan at once (pure numpy, the reference); both give identical maps.
    """

    l_occ_logodds: float = 0.85
    l_free_logodds: float = -0.4
    l_min_logodds: float = -4.0
    l_max_logodds: float = 4.0
    # A no-return beam clears free space up to this distance. 0 by default (fail closed, as Nav2's obstacle
    # layer with inf_is_valid: false): a real LDS-01 also reads no return on dark or glancing surfaces and on
    # dropouts, and clearing 3.5 m along those erased walls (measured, datasheet sensing, 3-minute kinematic
    # tours, seeds 0/1: occupied IoU 0.47/0.48 with 3.5 m, 0.69/0.78 with 0, same ATE).
    no_return_clear_m: float = 0.0
    max_range_m: float = 3.5
    traversal: Literal["numba", "numpy"] = "numba"

    def __post_init__(self) -> None:
        if self.traversal not in ("numba", "numpy"):
            raise ValueError(f"traversal must be 'numba' or 'numpy', got {self.traversal!r}")
        if not self.l_occ_logodds > 0:
            raise ValueError(f"l_occ_logodds must be > 0, got {self.l_occ_logodds}")
        if not self.l_free_logodds < 0:
            raise ValueError(f"l_free_logodds must be < 0, got {self.l_free_logodds}")
        if not self.l_occ_logodds > abs(self.l_free_logodds):
            raise ValueError(
                f"need l_occ_logodds > |l_free_logodds| (section 4.3), got {self.l_occ_logodds}, {self.l_free_logodds}"
            )
        if not self.l_min_logodds < 0 < self.l_max_logodds:
            raise ValueError(f"need l_min < 0 < l_max, got {self.l_min_logodds}, {self.l_max_logodds}")
        if self.no_return_clear_m < 0 or self.max_range_m <= 0:
            raise ValueError(
                f"no_return_clear_m must be >= 0 and max_range_m > 0, got {self.no_return_clear_m}, {self.max_range_m}"
            )


class OccupancyGrid(RasterFrame):
    """A 2D log-odds grid sized from an extent, origin at the lower-left corner (cell coordinates:
    ``extent_m``, ``world_to_cell``, ``cell_to_world``, ``in_bounds`` from ``geometry.RasterFrame``).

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
        values: NDArray[np.integer] | NDArray[np.floating] | NDArray[np.bool_] | list,
        resolution_m: float,
        origin_xy: tuple[float, float] = (0.0, 0.0),
        config: GridConfig | None = None,
    ) -> OccupancyGrid:
        """Build from ROS occupancy values (H x W, row 0 = bottom): -1 unknown, 0..100 percent.

        A boolean array is an obstacle mask: True is occupied (100), False free (0); it is never read
        as the numbers 1 and 0 (1 % occupancy would be free space to every planner). Float arrays may
        mark unknown cells with NaN (read as -1, never as free); other floats must be whole numbers.
        Raises ValueError naming the bad values for anything else (complex, strings, +-inf, 101, -2).
        """
        v = np.asarray(values)
        if v.ndim != 2 or v.size == 0:
            raise ValueError(f"values must be a non-empty 2D array, got shape {v.shape}")
        if v.dtype == np.bool_:
            v = np.where(v, 100, 0).astype(np.int64)
        elif np.issubdtype(v.dtype, np.floating):
            unknown = np.isnan(v)
            known = v[~unknown]
            bad_f = ~np.isfinite(known) | (known != np.round(known))
            if np.any(bad_f):
                raise ValueError(
                    f"float values must be whole numbers in {{-1, 0..100}} or NaN (unknown), "
                    f"got {np.unique(known[bad_f])[:5]}"
                )
            v = np.where(unknown, -1.0, v).astype(np.int64)
        elif not np.issubdtype(v.dtype, np.integer):
            raise ValueError(f"values must be a bool mask or integer/float occupancy percentages, got dtype {v.dtype}")
        bad = (v < -1) | (v > 100)
        if np.any(bad):
            raise ValueError(f"values must be in {{-1, 0..100}}, got {np.unique(v[bad])[:5]}")
        v = v.astype(np.int64)
        h, w = v.shape
        g = cls(w * resolution_m, h * resolution_m, resolution_m, origin_xy, config)
        g.log_odds = np.zeros((h, w))  # exact shape even with float round-off in the extent
        g.observed = v >= 0
        p = np.clip(v.astype(np.float64) / 100.0, 1e-3, 1 - 1e-3)
        lo = np.log(p / (1.0 - p))  # eq. 4.4
        g.log_odds = np.where(g.observed, np.clip(lo, g.config.l_min_logodds, g.config.l_max_logodds), 0.0)
        g.log_odds[(v == 50)] = 0.0
        return g

    def window(self, center_xy: tuple[float, float], half_size_m: float) -> OccupancyGrid:
        """The cells within ``half_size_m`` (a square) of ``center_xy``, clipped to the grid, as a new grid
        with copies of the log-odds and observed mask (what a local scan match needs, without the whole map)."""
        if not (np.isfinite(half_size_m) and half_size_m > 0):
            raise ValueError(f"half_size_m must be finite and > 0, got {half_size_m}")
        h, w = self.shape
        r0, c0 = self.world_to_cell(np.asarray(center_xy, dtype=np.float64) - half_size_m)
        r1, c1 = self.world_to_cell(np.asarray(center_xy, dtype=np.float64) + half_size_m) + 1
        r0, c0, r1, c1 = max(int(r0), 0), max(int(c0), 0), min(int(r1), h), min(int(c1), w)
        if r0 >= r1 or c0 >= c1:
            raise ValueError(f"window around {tuple(center_xy)} with half size {half_size_m} m misses the grid")
        out = OccupancyGrid(1.0, 1.0, self.resolution_m, (0.0, 0.0), self.config)
        out.origin_xy = (self.origin_xy[0] + c0 * self.resolution_m, self.origin_xy[1] + r0 * self.resolution_m)
        out.log_odds = self.log_odds[r0:r1, c0:c1].copy()
        out.observed = self.observed[r0:r1, c0:c1].copy()
        return out

    def copy(self) -> OccupancyGrid:
        g = OccupancyGrid.__new__(OccupancyGrid)
        g.resolution_m, g.origin_xy, g.config = self.resolution_m, self.origin_xy, self.config
        g.log_odds, g.observed = self.log_odds.copy(), self.observed.copy()
        return g

    # ------------------------------------------------------------------ views
    @property
    def shape(self) -> tuple[int, int]:
        return self.log_odds.shape  # type: ignore[return-value]

    def probability(self) -> FloatArray:
        """P(m_i | z_1:k) = 1 - 1 / (1 + exp(l)) (eq. 4.5)."""
        return 1.0 - 1.0 / (1.0 + np.exp(self.log_odds))

    def to_ros(self) -> NDArray[np.int8]:
        """int8 ROS values: -1 never observed, else round(100 P) in 0..100.

        A cell saturated at the clamp (l <= l_min or l >= l_max) exports as 0 or 100 (as certain
        as the model gets), so ``from_array(v).to_ros()`` returns {-1, 0, 100} maps unchanged. A NaN
        log-odds exports as unknown (-1): NaN casts to int8 as an arbitrary value, often 0 = free.
        """
        lo = self.log_odds
        nan = np.isnan(lo)
        with np.errstate(over="ignore"):  # exp overflows to inf for huge l: P = 1, as it should
            out = np.rint(100.0 * np.where(nan, 0.5, self.probability())).astype(np.int8)
        out[lo <= self.config.l_min_logodds] = 0
        out[lo >= self.config.l_max_logodds] = 100
        out[~self.observed | nan] = -1  # a NaN cell (corrupted or written by hand) is unknown, never free
        return out

    # ------------------------------------------------------------------ mapping
    def update(
        self,
        pose: FloatArray | tuple[float, float, float],
        ranges: NDArray[np.floating] | list[float],
        valid: NDArray[np.bool_] | NDArray[np.integer] | list[bool],
        angles_rad: NDArray[np.floating] | list[float] | None = None,
        sensor_offset_xy: tuple[float, float] = (SCAN_OFFSET_X_M, 0.0),
    ) -> None:
        """Integrate one scan taken at robot ``pose`` (x, y, theta) by the inverse sensor model.

        Each beam is traced from the sensor position pose (+) sensor_offset_xy (eq. 4.7) by an exact
        grid traversal. Per beam, with ``returned = valid & finite & range > 0``:

        - returned and range <= max_range_m: cells crossed are free, the end cell occupied;
        - returned beyond max_range_m: free up to max_range_m, nothing occupied;
        - not returned (valid False, 0.0, +inf): free up to no_return_clear_m, nothing occupied;
        - NaN or negative range: ignored (a corrupt reading carries no information).

        Each cell gets at most one l_free and one l_occ per scan however many beams touch it, and an
        end cell is never also freed by the same scan; then l = clamp(l + l_inv - l_0) with l_0 = 0
        (eq. 4.6). Parts of beams outside the grid are dropped. Raises ValueError for a non-finite
        pose or offset and for the scan shapes :func:`~navgym.slam.landmarks.validate_scan` rejects.
        """
        p = np.asarray(pose, dtype=np.float64)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"pose must be a finite (x, y, theta), got {pose!r}")
        off = np.asarray(sensor_offset_xy, dtype=np.float64)
        if off.shape != (2,) or not np.all(np.isfinite(off)):
            raise ValueError(f"sensor_offset_xy must be a finite (x, y), got {sensor_offset_xy!r}")
        r, returned, angles = validate_scan(ranges, valid, angles_rad)
        cfg = self.config
        with np.errstate(invalid="ignore"):
            corrupt = np.isnan(r) | (r < 0)
        hit = returned & (r <= cfg.max_range_m)
        length = np.where(returned, np.minimum(r, cfg.max_range_m), cfg.no_return_clear_m)
        trace = ~corrupt & (length > 0)
        if not np.any(trace):
            return
        c, s = np.cos(p[2]), np.sin(p[2])
        sensor = p[:2] + np.array([c * off[0] - s * off[1], s * off[0] + c * off[1]])  # eq. 4.7
        # a sensor farther from the grid than the longest beam touches nothing (and keeps indices small)
        x0, x1, y0, y1 = self.extent_m
        reach = float(length[trace].max())
        if not (x0 - reach <= sensor[0] <= x1 + reach and y0 - reach <= sensor[1] <= y1 + reach):
            return
        ang = p[2] + angles[trace]
        end = sensor + length[trace, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        start = np.broadcast_to(sensor, end.shape)
        if cfg.traversal == "numba":
            free_flat, occ_flat = mark_scan_cells(start, end, hit[trace], self.origin_xy, self.resolution_m, self.shape)
        else:
            free_flat, occ_flat = self._scan_cells_numpy(start, end, hit[trace])
        if not (self.log_odds.flags.c_contiguous and self.observed.flags.c_contiguous):
            self.log_odds = np.ascontiguousarray(self.log_odds, dtype=np.float64)
            self.observed = np.ascontiguousarray(self.observed, dtype=bool)
        lo = self.log_odds.reshape(-1)  # views (C-contiguous): writes go to the grid
        obs = self.observed.reshape(-1)
        # fancy-index assignment with repeated indices writes the same value: one update per cell
        lo[free_flat] = np.clip(lo[free_flat] + cfg.l_free_logodds, cfg.l_min_logodds, cfg.l_max_logodds)
        lo[occ_flat] = np.clip(lo[occ_flat] + cfg.l_occ_logodds, cfg.l_min_logodds, cfg.l_max_logodds)
        obs[free_flat] = True
        obs[occ_flat] = True

    def _scan_cells_numpy(
        self, start: FloatArray, end: FloatArray, hit: NDArray[np.bool_]
    ) -> tuple[IntArray, IntArray]:
        """(free, occupied) flat indices of one scan's beams, all crossings at once (numpy)."""
        _, rows, cols = traverse_segments(start, end, self.origin_xy, self.resolution_m)
        h, w = self.shape
        inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)  # out-of-grid parts dropped
        free_flat = rows[inside] * w + cols[inside]
        end_rc = self.world_to_cell(end[hit])
        end_in = self.in_bounds(end_rc)
        occ_flat = end_rc[end_in, 0] * w + end_rc[end_in, 1]
        is_occ = np.zeros(h * w, dtype=bool)
        is_occ[occ_flat] = True
        return free_flat[~is_occ[free_flat]], occ_flat  # an end cell is not also freed by this scan
