"""Set-up shared by the benchmark modules (not a benchmark itself: ``__main__`` runs ``bench_*``)."""

from __future__ import annotations

import numpy as np

from navgym.constants import SCAN_OFFSET_X_M
from navgym.geometry import se2_compose
from navgym.robot.sensor_models import LidarConfig, lidar_measure
from navgym.worlds import World


def random_free_scans(
    world: World, lc: LidarConfig, n: int, rng: np.random.Generator, clearance_m: float = 0.2
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(pose, ranges, valid) of ``n`` LDS-01 scans (``lc``) from poses drawn uniformly over the world's bounds
    and kept where the robot has ``clearance_m`` of free space; each pose draws (x, y) then the heading."""
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    xmin, ymin, xmax, ymax = world.bounds
    out = []
    while len(out) < n:
        xy = rng.uniform([xmin, ymin], [xmax, ymax])
        if not world.is_free(xy, clearance_m):
            continue
        pose = np.array([*xy, rng.uniform(-np.pi, np.pi)])
        sp = se2_compose(pose, np.array([SCAN_OFFSET_X_M, 0.0, 0.0]))  # the scanner's pose (base_scan)
        r, v = lidar_measure(world.ray_cast(sp[:2], sp[2] + lc.angles_rad, lc.max_range_m), rng, lc)
        out.append((pose, r, v))
    return out
