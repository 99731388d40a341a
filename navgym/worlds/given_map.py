"""The map an agent may be given in advance: a world's static geometry as an occupancy grid (pure numpy).

A scenario family with ``map given`` hands its agents this grid (Nav2's static layer from a map server):
:meth:`World.raster` cells at ``resolution_m`` (thin cylinders marked in every cell they touch), 100 where
occupied and 0 where free, everything observed, in the world frame the SLAM wrapper's map also uses.
Moving obstacles (the crowd's pedestrians) are not part of it.
"""

from __future__ import annotations

import math

import numpy as np

from navgym.slam.grid import OccupancyGrid
from navgym.worlds.world import World

__all__ = ["GIVEN_MAP_RESOLUTION_M", "given_map"]

GIVEN_MAP_RESOLUTION_M = 0.05  # the SLAM wrapper's default grid cell


def given_map(world: World, resolution_m: float = GIVEN_MAP_RESOLUTION_M) -> OccupancyGrid:
    """``world``'s static occupancy as a fully observed grid (100 occupied, 0 free) covering its bounds plus one
    cell. ValueError for a ``resolution_m`` that is not finite and > 0."""
    if isinstance(resolution_m, bool) or not isinstance(resolution_m, int | float) or not math.isfinite(resolution_m):
        raise ValueError(f"resolution_m must be a finite number > 0, got {resolution_m!r}")
    if resolution_m <= 0:
        raise ValueError(f"resolution_m must be > 0, got {resolution_m!r}")
    occ, origin = world.raster(float(resolution_m))
    return OccupancyGrid.from_array(np.asarray(occ, dtype=bool), float(resolution_m), origin)
