"""LDS-01 on PyBullet: one ``rayTestBatch`` per scan, then the shared sensor model.

Beams start at the ``base_scan`` origin (SCAN_OFFSET_X_M ahead of base_footprint, SCAN_HEIGHT_M above
the ground, rotated with the body so a tilted robot scans a tilted plane) and are cast with the
obstacles' collision group as their filter mask, so the robot's own housing and the floor never
return. Ray length is ``max_range_m``: as with ``World.ray_cast``, anything beyond reads as no return
(inf), which :func:`~navgym.robot.sensor_models.lidar_measure` turns into 0.0 with valid = False.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from pybullet_utils.bullet_client import BulletClient

from navgym.constants import SCAN_HEIGHT_M, SCAN_OFFSET_X_M
from navgym.robot.sensor_models import LidarConfig, lidar_measure
from navgym.sim.scene import SCENE_GROUP

FloatArray = NDArray[np.float64]

SCAN_ORIGIN_M = np.array([SCAN_OFFSET_X_M, 0.0, SCAN_HEIGHT_M])  # base_scan in base_footprint


class PyBulletLidar:
    """Batched ray caster for one client. ``true_ranges`` gives exact distances (inf = no hit)."""

    def __init__(self, client: BulletClient, config: LidarConfig | None = None) -> None:
        self.client = client
        self.config = config or LidarConfig()
        a = self.config.angles_rad
        self._dirs = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)  # (B, 3) in base_scan
        self._span = self._dirs * self.config.max_range_m

    def rays(self, base_pos: FloatArray, base_rot: FloatArray) -> tuple[FloatArray, FloatArray]:
        """World (from, to) arrays (B, 3) for the base_footprint pose (position, rotation matrix)."""
        origin = base_pos + base_rot @ SCAN_ORIGIN_M
        to = origin + self._span @ base_rot.T
        return np.broadcast_to(origin, to.shape), to

    def true_ranges(self, base_pos: FloatArray, base_rot: FloatArray) -> FloatArray:
        """Exact distance from the scan origin to the first obstacle along each beam (inf = none)."""
        fr, to = self.rays(base_pos, base_rot)
        hits = self.client.rayTestBatch(fr.tolist(), to.tolist(), collisionFilterMask=SCENE_GROUP)
        frac = np.fromiter((h[2] if h[0] >= 0 else np.inf for h in hits), dtype=np.float64, count=len(hits))
        return frac * self.config.max_range_m

    def scan(
        self, base_pos: FloatArray, base_rot: FloatArray, rng: np.random.Generator
    ) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
        """(ranges float32 [m] with 0.0 = no return, valid) as the LDS-01 driver reports them."""
        return lidar_measure(self.true_ranges(base_pos, base_rot), rng, self.config)
