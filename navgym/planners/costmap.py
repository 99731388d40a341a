"""The costmap the planners search: obstacles (occupancy >= 50, section 5.1), unknown space, and inflation.

Nav2's split: the costmap layer inflates, the planners only search. Every planner's ``plan`` takes a
:class:`Costmap` (built here with its :class:`CostmapConfig`), or an ``OccupancyGrid``, which then means the
*default* costmap, ``costmap_from_grid(grid, CostmapConfig())`` (robot-radius inflation, unknown blocked):
any other inflation, unknown handling or cost gradient is chosen by building the costmap explicitly.
Occupancy values that are NaN count as unknown (never free).

Inflation follows Nav2's inflation layer: a Euclidean distance transform (``scipy.ndimage``) of the
obstacle cells gives each cell's clearance ``d``; cells with ``d <= inflation_radius_m`` (the robot
radius, 0.105 m) are blocked, so a path of cell centres keeps the robot disc off every obstacle cell
centre. For small radii without a gradient the same blocked set comes from dilating the obstacles by the
disc of offsets with ``||offset|| res <= r`` (identical by construction; a numba stamp from the obstacle
edge cells, ~20x faster than the transform on a 384 x 384 map).
Optionally a cost gradient ``p(d) = exp(-k (d - r))`` on ``r < d <= r + gradient_radius_m``
(Nav2's ``cost_scaling_factor`` k) makes the grid search prefer clearance.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from navgym.constants import ROBOT_RADIUS_M
from navgym.geometry import RasterFrame
from navgym.slam.grid import OccupancyGrid

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True, slots=True)
class CostmapConfig:
    """How occupancy values become traversable cells and step costs.

    ``unknown_traversable=False`` (the default) blocks never-observed cells for safety; set it True to
    plan through unknown space when exploring. ``inflate_unknown`` also inflates around unknown cells.
    ``gradient_radius_m > 0`` turns on the cost gradient: a step of length ``l`` between cells a, b costs
    ``l (1 + gradient_weight (p_a + p_b) / 2)``.
    """

    occupied_threshold: int = 50
    unknown_traversable: bool = False
    inflation_radius_m: float = ROBOT_RADIUS_M
    inflate_unknown: bool = False
    gradient_radius_m: float = 0.0
    cost_scaling_per_m: float = 3.0
    gradient_weight: float = 1.0

    def __post_init__(self) -> None:
        if not 0 < self.occupied_threshold <= 100:
            raise ValueError(f"occupied_threshold must be in (0, 100], got {self.occupied_threshold}")
        for name in ("inflation_radius_m", "gradient_radius_m", "cost_scaling_per_m", "gradient_weight"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v}")


@dataclass(frozen=True, slots=True, eq=False)
class Costmap(RasterFrame):
    """Planner view of an occupancy grid (same cell convention, ``RasterFrame``: row = y, col = x, row 0 at
    the bottom; ``extent_m``, ``world_to_cell``, ``cell_to_world``, ``in_bounds`` from there).

    ``free`` (H, W) marks traversable cells; ``dist_m`` is each cell centre's distance to the nearest
    obstacle cell centre (inf without obstacles; None when the distance transform was not needed);
    ``penalty`` (H, W) in [0, 1] is the gradient term p(d) (None when off).
    """

    free: BoolArray
    obstacle: BoolArray
    unknown: BoolArray
    dist_m: FloatArray | None
    penalty: FloatArray | None
    resolution_m: float
    origin_xy: tuple[float, float]
    config: CostmapConfig

    @property
    def shape(self) -> tuple[int, int]:
        return self.free.shape  # type: ignore[return-value]

    def why_blocked(self, r: int, c: int) -> str:
        if self.obstacle[r, c]:
            return f"occupied (occupancy >= {self.config.occupied_threshold})"
        if self.unknown[r, c] and not self.config.unknown_traversable:
            return "unknown space (unknown_traversable=False)"
        d = "" if self.dist_m is None else f" (clearance {float(self.dist_m[r, c]):.3f} m)"
        return f"within inflation_radius_m={self.config.inflation_radius_m} of an obstacle{d}"


_DILATE_MAX_CELLS = 4.0  # radius up to which a disc dilation beats the full distance transform


def _disk_offsets(radius_m: float, resolution_m: float) -> NDArray[np.int64]:
    """Cell offsets (K, 2) whose centre distance is <= radius_m, computed as ``EDT * res <= r`` is, so that
    dilating by them blocks exactly the cells the thresholded distance transform would."""
    k = int(np.floor(radius_m / resolution_m + 1e-9)) + 1
    ii, jj = np.mgrid[-k : k + 1, -k : k + 1]
    inside = np.sqrt(ii * ii + jj * jj) * resolution_m <= radius_m
    return np.stack([ii[inside], jj[inside]], axis=1).astype(np.int64)


@numba.njit(cache=True, nogil=True)
def _dilate(src: BoolArray, offsets: NDArray[np.int64]) -> BoolArray:
    """``src`` dilated by the disc ``offsets`` (K, 2), stamped from edge cells only: the nearest obstacle
    cell of any free cell has a non-obstacle 4-neighbour (a step towards the free cell is closer)."""
    h, w = src.shape
    out = src.copy()
    for r in range(h):
        for c in range(w):
            if not src[r, c]:
                continue
            inner = (r == 0 or src[r - 1, c]) and (r == h - 1 or src[r + 1, c])
            if inner and (c == 0 or src[r, c - 1]) and (c == w - 1 or src[r, c + 1]):
                continue
            for k in range(offsets.shape[0]):
                rr, cc = r + offsets[k, 0], c + offsets[k, 1]
                if 0 <= rr < h and 0 <= cc < w:
                    out[rr, cc] = True
    return out


def build_costmap(
    values: NDArray[np.integer],
    resolution_m: float,
    origin_xy: tuple[float, float] = (0.0, 0.0),
    config: CostmapConfig | None = None,
) -> Costmap:
    """ROS occupancy values (H, W) in {-1, 0..100} -> Costmap; negative or NaN values are unknown."""
    cfg = config or CostmapConfig()
    v = np.asarray(values)
    if v.ndim != 2 or v.size == 0:
        raise ValueError(f"values must be a non-empty 2D array, got shape {v.shape}")
    if not (np.isfinite(resolution_m) and resolution_m > 0):
        raise ValueError(f"resolution_m must be finite and > 0, got {resolution_m}")
    if v.dtype == np.bool_ or not (np.issubdtype(v.dtype, np.integer) or np.issubdtype(v.dtype, np.floating)):
        raise ValueError(f"values must be integer or float occupancy in {{-1, 0..100}}, got dtype {v.dtype}")
    if np.issubdtype(v.dtype, np.floating):
        nan = np.isnan(v)  # NaN compares False both ways: without this it would be free
        unknown = (v < 0) | nan
        obstacle = (v >= cfg.occupied_threshold) & ~nan
    else:
        unknown = v < 0
        obstacle = v >= cfg.occupied_threshold
    free = ~obstacle
    if not cfg.unknown_traversable:
        free &= ~unknown
    dist = penalty = None
    src = obstacle | unknown if cfg.inflate_unknown else obstacle
    r_cells = cfg.inflation_radius_m / resolution_m
    if cfg.gradient_radius_m > 0 or r_cells > _DILATE_MAX_CELLS:
        if src.any():
            dist = ndimage.distance_transform_edt(~src) * resolution_m
        else:
            dist = np.full(v.shape, np.inf)
        if cfg.inflation_radius_m > 0:
            free &= dist > cfg.inflation_radius_m
        if cfg.gradient_radius_m > 0:
            excess = dist - cfg.inflation_radius_m
            band = (excess > 0) & (excess <= cfg.gradient_radius_m)
            penalty = np.zeros(v.shape)
            penalty[band] = np.exp(-cfg.cost_scaling_per_m * excess[band])  # Nav2 inflation decay
    elif cfg.inflation_radius_m > 0 and src.any():
        free &= ~_dilate(np.ascontiguousarray(src), _disk_offsets(cfg.inflation_radius_m, resolution_m))
    return Costmap(free, obstacle, unknown, dist, penalty, float(resolution_m), tuple(origin_xy), cfg)  # type: ignore[arg-type]


def costmap_from_grid(grid: OccupancyGrid, config: CostmapConfig | None = None) -> Costmap:
    """The costmap of an occupancy grid (``config`` None: the default, robot-radius inflation)."""
    if not isinstance(grid, OccupancyGrid):
        raise TypeError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
    return build_costmap(grid.to_ros(), grid.resolution_m, grid.origin_xy, config)


class CostmapCache:
    """Reuses the costmap while the same grid object keeps the same cells, i.e. one costmap per map
    revision. ``OccupancyGrid`` has no update counter, and callers also write ``log_odds`` in place, so the
    revision is recognised by array equality with a snapshot (~0.2 ms on 384 x 384, far cheaper than
    re-inflating). Holds the grid only by weak reference."""

    def __init__(self) -> None:
        self._ref: weakref.ReferenceType[OccupancyGrid] | None = None
        self._key: tuple[FloatArray, BoolArray, float, tuple[float, float]] | None = None
        self._cm: Costmap | None = None
        self.hits = 0

    def get(self, grid: OccupancyGrid | Costmap, config: CostmapConfig) -> Costmap:
        if isinstance(grid, Costmap):
            return grid
        if not isinstance(grid, OccupancyGrid):
            raise TypeError(f"grid must be an OccupancyGrid or a Costmap, got {type(grid).__name__}")
        k = self._key
        if (
            self._cm is not None
            and k is not None
            and self._ref is not None
            and self._ref() is grid
            and self._cm.config == config
            and k[2] == grid.resolution_m
            and k[3] == grid.origin_xy
            and k[0].shape == grid.log_odds.shape
            and np.array_equal(k[0], grid.log_odds)
            and np.array_equal(k[1], grid.observed)
        ):
            self.hits += 1
            return self._cm
        self._cm = costmap_from_grid(grid, config)
        self._ref = weakref.ref(grid)
        self._key = (grid.log_odds.copy(), grid.observed.copy(), grid.resolution_m, grid.origin_xy)
        return self._cm


DEFAULT_COSTMAP_CONFIG = CostmapConfig()


def as_costmap(grid_or_costmap: OccupancyGrid | Costmap, cache: CostmapCache | None = None) -> Costmap:
    """What a planner searches: a Costmap as it is, an OccupancyGrid as its default costmap (the rule in the
    module docstring), through ``cache`` when given; TypeError for anything else."""
    if isinstance(grid_or_costmap, Costmap):
        return grid_or_costmap
    if not isinstance(grid_or_costmap, OccupancyGrid):
        raise TypeError(
            f"a planner searches a Costmap (build_costmap / costmap_from_grid) or an OccupancyGrid, "
            f"got {type(grid_or_costmap).__name__}"
        )
    if cache is None:
        return costmap_from_grid(grid_or_costmap, DEFAULT_COSTMAP_CONFIG)
    return cache.get(grid_or_costmap, DEFAULT_COSTMAP_CONFIG)
