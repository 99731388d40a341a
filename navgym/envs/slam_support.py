"""The SLAM wrapper's egocentric local map (pure numpy over :mod:`navgym.slam.grid`).

The SLAM itself (dead reckoning, noise settings, the filter, landmark management) is
:class:`navgym.slam.pipeline.SlamPipeline`; NEES and the rank tolerance are in :mod:`navgym.slam.stats`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from navgym.geometry import FloatArray
from navgym.slam.grid import OccupancyGrid

__all__ = ["UNKNOWN_U8", "local_map_patch"]

UNKNOWN_U8 = 128  # local-map value of never-observed cells


def local_map_patch(grid: OccupancyGrid, pose: FloatArray, size: int, resolution_m: float) -> NDArray[np.uint8]:
    """Egocentric (size, size) uint8 patch of occupancy probability x 255 centred on ``pose``.

    Row 0 is ``size/2`` cells ahead of the robot (+x up), column 0 is on its left (+y left); cells never
    observed or outside the grid read 128. Nearest-neighbour samples of the world grid (eq. 4.7).
    """
    k = (size - 1) / 2.0 - np.arange(size)
    xr, yr = np.meshgrid(k * resolution_m, k * resolution_m, indexing="ij")  # (row, col) -> x ahead, y left
    c, s = np.cos(pose[2]), np.sin(pose[2])
    wx = pose[0] + c * xr - s * yr
    wy = pose[1] + s * xr + c * yr
    rc = grid.world_to_cell(np.stack([wx, wy], axis=-1))
    inside = grid.in_bounds(rc)
    r = np.where(inside, rc[..., 0], 0)
    cc = np.where(inside, rc[..., 1], 0)
    p = np.rint(255.0 * grid.probability()[r, cc]).astype(np.uint8)
    return np.where(inside & grid.observed[r, cc], p, UNKNOWN_U8).astype(np.uint8)
