"""A :class:`RobotBackend` over a recorded TurtleBot3 log: the frames a robot sent, replayed in order.

``step`` ignores the command (the log already drove) and returns the next recorded frame; ``done`` says
the log is exhausted (``step`` then raises). Encoder counts come back from the recorded wheel angles
(``/joint_states`` positions / (2 pi / ticks_per_rev), exact for angles a robot recorded from its
encoders), the scan must have the robot's beam count, and there is no ground truth. The real robot's
and the simulators' frames go through the same SLAM pipeline this way.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from navgym.replay.logs import RobotLog
from navgym.robot.backend import SensorFrame, Twist
from navgym.robot.description import BURGER, RobotDescription

__all__ = ["ReplayBackend"]


class ReplayBackend:
    has_ground_truth: bool = False
    world = None

    def __init__(self, log: RobotLog, robot: RobotDescription = BURGER) -> None:
        if log.laser.beams != robot.lidar.beams:
            raise ValueError(
                f"log {log.name!r} has {log.laser.beams} beams; {robot.name}'s lidar has {robot.lidar.beams} "
                "(replay other robots' logs with navgym.eval.replay.replay_log)"
            )
        missing = [i for i, s in enumerate(log.scans) if s.wheel_rad is None]
        if missing:
            raise ValueError(
                f"log {log.name!r} has no wheel angles at scan {missing[0]} (record /joint_states to replay encoders)"
            )
        self.log = log
        self.robot = robot
        self._i = 0

    @property
    def done(self) -> bool:
        return self._i >= len(self.log.scans)

    def _frame(self, i: int) -> SensorFrame:
        s = self.log.scans[i]
        if s.wheel_rad is None:  # checked in __init__; a log is immutable
            raise RuntimeError(f"scan {i} lost its wheel angles")
        ticks = np.rint(np.asarray(s.wheel_rad) / self.robot.rad_per_tick).astype(np.int64)
        return SensorFrame(
            ticks=ticks,
            scan=s.ranges_m.copy(),
            valid=s.valid.copy(),
            stamp_s=s.stamp_s,
            imu_yaw_rate_radps=s.imu_yaw_rate_radps,
            extras={"scan_stamp_s": s.stamp_s, "replay_index": i},
        )

    def reset(self, *, seed: int | None = None, options: Mapping[str, Any] | None = None) -> SensorFrame:
        """Back to the log's first frame (``seed`` is accepted and unused: a log has no randomness)."""
        if options:
            raise ValueError(f"a replayed log takes no reset options, got {sorted(options)}")
        self._i = 1
        return self._frame(0)

    def step(self, cmd: Twist, duration_s: float) -> SensorFrame:
        if self._i == 0:
            raise RuntimeError("call reset() before step()")
        if self.done:
            raise EOFError(f"log {self.log.name!r} ended after {len(self.log.scans)} frames")
        self._i += 1
        return self._frame(self._i - 1)

    def stop(self) -> None:
        """Nothing to stop: the log already drove."""

    def close(self) -> None:
        self._i = len(self.log.scans)
