"""The one interface every robot implements: PyBullet sim, kinematic fake, real TurtleBot3.

A backend turns a velocity command into one control period of motion and returns what the robot's
sensors saw (:class:`SensorFrame`). Everything above it (``NavEnv``, the SLAM wrapper, agents) reads
only the frame, so the same code runs in simulation and on the robot.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True, slots=True)
class Twist:
    """Body velocity command: forward speed [m/s] and yaw rate [rad/s] (+ = counter-clockwise)."""

    v_mps: float
    omega_radps: float


@dataclass(frozen=True, slots=True)
class SensorFrame:
    """What the robot reports after one control period.

    ``ticks`` are cumulative wheel encoder counts (left, right), 4096 per revolution, both increasing
    when driving forward. ``scan`` holds 360 ranges [m], beam i at i degrees counter-clockwise from
    the robot's +x axis, 0.0 where the beam had no return (the LDS-01 driver convention); ``valid``
    marks the beams with a return. ``pose_true`` is ground truth (world frame) where the backend has
    it (simulation) and None otherwise; ``collision`` is the backend's own contact judgement (sim:
    contact points; real robot: an obstacle inside the robot radius plus a margin in the scan).
    ``imu_yaw_rate_radps`` is the gyro's mean yaw rate over the control period [rad/s] (+ =
    counter-clockwise; the simulators model its bias and noise, see :mod:`navgym.robot.sensing`), None
    where the backend does not report one. The scan is stamped at the end of its revolution
    (``extras["scan_stamp_s"]``); a rotating lidar measured its beams over the revolution before it
    (the simulators say how long in ``extras["scan_period_s"]``: 0.2 s, or 0.0 for sensing="ideal",
    whose beams are all taken at the stamp).
    """

    ticks: NDArray[np.int64]
    scan: NDArray[np.float32]
    valid: NDArray[np.bool_]
    stamp_s: float
    collision: bool = False
    pose_true: NDArray[np.float64] | None = None
    imu_yaw_rate_radps: float | None = None
    extras: Mapping[str, Any] = field(default_factory=dict)


@runtime_checkable
class RobotBackend(Protocol):
    """Sim, real robot, and a fast kinematic fake: one interface.

    ``has_ground_truth`` says whether frames carry ``pose_true``. ``world`` is the simulated world
    (None on the real robot and a replayed log). ``reset`` places the robot (sim) or re-zeroes odometry
    at the current pose (real robot) and returns the first frame; options: ``start`` (x, y, theta),
    ``world``. ``stop()`` commands zero velocity now (an ended episode must not leave the robot driving).
    """

    has_ground_truth: bool
    world: Any  # navgym.worlds.World in simulation, else None (robot/ does not import worlds/)

    def stop(self) -> None: ...

    def reset(self, *, seed: int | None = None, options: Mapping[str, Any] | None = None) -> SensorFrame: ...

    def step(self, cmd: Twist, duration_s: float) -> SensorFrame: ...

    def close(self) -> None: ...
