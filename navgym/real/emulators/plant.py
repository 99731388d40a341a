"""What an emulated robot's devices drive: the plant protocol, and a fixed-scan plant for driver tests.

A plant is the physical world behind a device emulator: the wheels move it (:meth:`Plant.advance`), the
lidar sees it (:meth:`Plant.scan`). The emulators in ``navgym.real.emulators`` take one by injection;
a plant that moves through a simulated world lives in ``navgym.sim.plant`` (the test rig builds it).
:class:`FixedScanPlant` holds one scan and only tracks the pose by dead reckoning.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from navgym.constants import HALF_TRACK_M, WHEEL_RADIUS_M
from navgym.robot.backend import Twist
from navgym.slam.motion import arc_pose

__all__ = ["FixedScanPlant", "Plant"]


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
        # the twist as wheel angle increments (inverse of eq. 3.19), then the one arc odometry
        v, w, dt = cmd.v_mps, cmd.omega_radps, duration_s
        dl = (v - w * HALF_TRACK_M) * dt / WHEEL_RADIUS_M
        dr = (v + w * HALF_TRACK_M) * dt / WHEEL_RADIUS_M
        self._pose = np.array(arc_pose(float(self._pose[0]), float(self._pose[1]), float(self._pose[2]), dl, dr))

    @property
    def pose(self) -> NDArray[np.float64]:
        return self._pose.copy()

    def scan(self) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
        return self._scan.copy(), self._scan > 0
