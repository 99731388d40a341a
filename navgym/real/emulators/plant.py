"""What the emulated wheels drive: a body moving through a World, seen by the emulated lidar.

:class:`KinematicPlant` wraps :class:`navgym.envs.kinematic.KinematicBackend` (the same kinematic
fake the sim envs use), so the emulated robot moves through a world with its collision handling.
:class:`FixedScanPlant` holds one scan and only tracks the pose by dead reckoning (driver tests).
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from navgym.envs.backend import Twist


class Plant(Protocol):
    def advance(self, cmd: Twist, duration_s: float) -> None: ...

    @property
    def pose(self) -> NDArray[np.float64]: ...

    def scan(self) -> tuple[NDArray[np.float32], NDArray[np.bool_]]: ...


class FixedScanPlant:
    """Exact unicycle integration of the pose; the lidar always sees ``ranges_m`` (0.0 = no return)."""

    def __init__(
        self, ranges_m: NDArray[np.floating[Any]] | None = None, start: tuple[float, float, float] = (0, 0, 0)
    ):
        r = np.full(360, 1.5) if ranges_m is None else np.asarray(ranges_m, dtype=np.float64)
        if r.shape != (360,):
            raise ValueError(f"ranges_m must have shape (360,), got {r.shape}")
        self._scan = r.astype(np.float32)
        self._pose = np.asarray(start, dtype=np.float64).copy()

    def advance(self, cmd: Twist, duration_s: float) -> None:
        x, y, th = self._pose
        v, w, dt = cmd.v_mps, cmd.omega_radps, duration_s
        if abs(w) < 1e-9:
            x, y = x + v * dt * math.cos(th), y + v * dt * math.sin(th)
        else:  # exact arc
            x += v / w * (math.sin(th + w * dt) - math.sin(th))
            y -= v / w * (math.cos(th + w * dt) - math.cos(th))
        self._pose = np.array([x, y, th + w * dt])

    @property
    def pose(self) -> NDArray[np.float64]:
        return self._pose.copy()

    def scan(self) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
        return self._scan.copy(), self._scan > 0


class KinematicPlant:
    """The robot moves through ``world`` under :class:`KinematicBackend` (scans from its lidar model)."""

    def __init__(
        self, world: Any, *, start: tuple[float, float, float] | None = None, lidar: Any = None, seed: int = 0
    ):
        from navgym.envs.kinematic import KinematicBackend
        from navgym.envs.sensor_models import LidarConfig, OdometryNoiseConfig

        self.world = world
        self._backend = KinematicBackend(
            world,
            lidar=lidar if lidar is not None else LidarConfig(),
            odometry=OdometryNoiseConfig(enabled=False),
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
