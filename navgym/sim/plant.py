"""A plant that moves through a simulated World: the emulated robot's wheels drive the kinematic fake.

:class:`KinematicPlant` wraps :class:`navgym.sim.kinematic.KinematicBackend` (the same kinematic fake
the sim envs use), so an emulated robot moves through a world with its collision handling and its lidar
feeds the LDS-01 emulator. It satisfies :class:`navgym.real.emulators.plant.Plant`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from navgym.robot.backend import Twist
from navgym.robot.sensor_models import LidarConfig, OdometryNoiseConfig
from navgym.sim.kinematic import KinematicBackend

__all__ = ["KinematicPlant"]


class KinematicPlant:
    """The robot moves through ``world`` under :class:`KinematicBackend` (scans from its lidar model)."""

    def __init__(
        self, world: Any, *, start: tuple[float, float, float] | None = None, lidar: Any = None, seed: int = 0
    ):
        self.world = world
        self._backend = KinematicBackend(
            world,
            lidar=lidar if lidar is not None else LidarConfig(),
            odometry=OdometryNoiseConfig(enabled=False),
            sensing="ideal",  # the device emulators model what the wire carries; the plant stays exact
            control_period_s=0.02,
        )
        start = tuple(world.default_start) if start is None else start
        self._frame = self._backend.reset(seed=seed, options={"start": start, "world": world})

    def advance(self, cmd: Twist, duration_s: float) -> None:
        self._frame = self._backend.step(cmd, duration_s)

    @property
    def pose(self) -> NDArray[np.float64]:
        p = self._frame.pose_true
        if p is None:
            raise RuntimeError("the kinematic backend returned no ground truth pose")
        return np.asarray(p, dtype=np.float64).copy()

    @property
    def ticks(self) -> NDArray[np.int64]:
        """True wheel angles as encoder counts (the backend's encoder model runs without noise)."""
        return np.asarray(self._frame.ticks, dtype=np.int64).copy()

    @property
    def collision(self) -> bool:
        return bool(self._frame.collision)

    def scan(self) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
        return self._frame.scan.copy(), self._frame.valid.copy()

    def close(self) -> None:
        self._backend.close()
