"""A map given in advance fused with the live SLAM map (Nav2's static layer under its obstacle layer).

:class:`StaticMapLayer` holds the given ``OccupancyGrid`` (world frame) and turns each revision of the live
grid into one costmap: a cell takes the given map's value where the live map never observed it, and the
larger occupancy of the two where it did, so a static wall stays an obstacle whatever a drifting pose
mapped over it, and an obstacle the lidar sees on the given map's free space is added. Outside the given
map the live map is used as it is.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from navgym.planners.costmap import Costmap, CostmapConfig, build_costmap
from navgym.slam.grid import OccupancyGrid

__all__ = ["StaticMapLayer", "fuse_with_given"]


def fuse_with_given(live: NDArray[np.integer], given: NDArray[np.integer]) -> NDArray[np.int16]:
    """ROS values (H, W) of the live map (-1 never observed) fused with the given map's on the same cells:
    ``given`` where ``live`` is unknown, ``max(live, given)`` elsewhere (-1 only where both are unknown)."""
    lv, gv = np.asarray(live, dtype=np.int16), np.asarray(given, dtype=np.int16)
    if lv.shape != gv.shape:
        raise ValueError(f"live and given maps must have the same shape, got {lv.shape} and {gv.shape}")
    return np.where(lv >= 0, np.maximum(lv, gv), gv).astype(np.int16)


class StaticMapLayer:
    """The given map and its costmaps: :meth:`costmap` returns one per revision of the live grid."""

    def __init__(self, grid: OccupancyGrid) -> None:
        if not isinstance(grid, OccupancyGrid):
            raise TypeError(f"given_map must be an OccupancyGrid or None, got {type(grid).__name__}")
        self.grid = grid
        self._values = grid.to_ros().astype(np.int16)
        self._on: tuple[tuple[Any, ...], NDArray[np.int16]] | None = None  # given values on the live geometry
        self._fused: tuple[tuple[Any, ...], NDArray[np.float64], NDArray[np.bool_], Costmap] | None = None
        self.builds = 0  # costmaps built (one per live-map revision and config)

    def on_grid(self, live: OccupancyGrid) -> NDArray[np.int16]:
        """The given map's ROS values at ``live``'s cell centres (nearest given cell; -1 outside the given map)."""
        key = (live.shape, live.origin_xy, live.resolution_m)
        if self._on is not None and self._on[0] == key:
            return self._on[1]
        h, w = live.shape
        rr, cc = np.mgrid[0:h, 0:w]
        xy = live.cell_to_world(np.stack([rr.ravel(), cc.ravel()], axis=1))
        rc = self.grid.world_to_cell(xy)
        inside = self.grid.in_bounds(rc)
        out = np.full(h * w, -1, dtype=np.int16)
        out[inside] = self._values[rc[inside, 0], rc[inside, 1]]
        vals = out.reshape(h, w)
        self._on = (key, vals)
        return vals

    def costmap(self, live: OccupancyGrid, config: CostmapConfig) -> Costmap:
        """The costmap of ``live`` fused with the given map (:func:`fuse_with_given`), built with ``config``."""
        key = (id(live), live.shape, live.origin_xy, live.resolution_m, config)
        f = self._fused
        if (
            f is not None
            and f[0] == key
            and np.array_equal(f[1], live.log_odds)
            and np.array_equal(f[2], live.observed)
        ):
            return f[3]
        fused = fuse_with_given(live.to_ros(), self.on_grid(live))
        cm = build_costmap(fused, live.resolution_m, live.origin_xy, config)
        self.builds += 1
        self._fused = (key, live.log_odds.copy(), live.observed.copy(), cm)
        return cm
