"""Where in each cell of an occupancy grid the scans' end points fell (sub-cell wall positions for the
scan matcher, :mod:`navgym.slam.scan_match`)."""

from __future__ import annotations

import numpy as np

from navgym.geometry import FloatArray, RasterFrame
from navgym.slam.grid import OccupancyGrid

__all__ = ["HitMeans"]


class HitMeans(RasterFrame):
    """Where in each cell of a grid the scan end points fell: their running sum and count per cell.

    A grid holds a wall as whole occupied cells, so a distance measured to occupied cell centres puts each
    wall up to half a cell (2.5 cm on a 5 cm grid) from where the scans saw it, the same offset for every
    point on that wall: a bias, not noise. Measured on turtlebot3_world without its pillars (ideal lidar,
    grid mapped from the true poses, 20 scans matched from perturbed priors): mean pose error (-1.8, 0.1)
    cm against cell centres, (-0.9, -0.5) cm against the cells' mean end points, (0.2, -0.3) cm against the
    true walls. :class:`MatchMap` measures to the mean end point of the nearest occupied cell."""

    def __init__(self, grid: OccupancyGrid) -> None:
        self.origin_xy = (float(grid.origin_xy[0]), float(grid.origin_xy[1]))
        self.resolution_m = float(grid.resolution_m)
        self.count: FloatArray = np.zeros(grid.log_odds.shape)
        self.sum_xy: FloatArray = np.zeros((*self.count.shape, 2))

    @property
    def shape(self) -> tuple[int, int]:
        h, w = self.count.shape
        return h, w

    def fits(self, grid: OccupancyGrid) -> bool:
        """Whether this accumulator covers ``grid``'s cells (same shape, origin and resolution)."""
        return (
            grid.log_odds.shape == self.shape
            and (float(grid.origin_xy[0]), float(grid.origin_xy[1])) == self.origin_xy
            and float(grid.resolution_m) == self.resolution_m
        )

    def clear(self) -> None:
        self.sum_xy[:] = 0.0
        self.count[:] = 0.0

    def add(self, points_world: FloatArray) -> None:
        """Count map-frame end points (N, 2) in their cells (points outside the grid are left out)."""
        p = np.asarray(points_world, dtype=np.float64).reshape(-1, 2)
        p = p[np.all(np.isfinite(p), axis=1)]
        rc = self.world_to_cell(p)
        k = self.in_bounds(rc)
        flat = rc[k, 0] * self.shape[1] + rc[k, 1]
        np.add.at(self.count.reshape(-1), flat, 1.0)  # O(points), not O(cells)
        sums = self.sum_xy.reshape(-1, 2)
        np.add.at(sums[:, 0], flat, p[k, 0])
        np.add.at(sums[:, 1], flat, p[k, 1])
