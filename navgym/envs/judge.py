"""How NavEnv judges an episode: the one place that decides which pose the goal test and the progress
reward see. Ground truth when the backend reports it (simulation), else the estimate of a registered
:class:`PoseEstimator` (the SLAM wrapper's pipeline), else the env's own dead reckoning of the wheel ticks
(arc odometry, eq. 3.19-3.21)."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from navgym.envs.reward import dead_reckon
from navgym.geometry import as_pose
from navgym.robot.backend import SensorFrame
from navgym.worlds import World

FloatArray = NDArray[np.float64]


@runtime_checkable
class PoseEstimator(Protocol):
    """Localises the robot from the frames NavEnv receives (e.g. the SLAM wrapper's pipeline).

    NavEnv calls ``on_reset`` with the first frame of an episode and ``on_step`` with every later frame,
    before it judges the step; each returns the estimated pose (x, y, theta) in the world frame. Without
    ground truth (real robot) that estimate judges the goal and the progress reward
    (``info["judge"] == judge_name``).
    """

    judge_name: str

    def on_reset(self, frame: SensorFrame, start_pose: FloatArray, world: World | None) -> FloatArray: ...

    def on_step(self, frame: SensorFrame) -> FloatArray: ...


class EpisodeJudge:
    """Tracks the poses an episode can be judged on (the odometry of the ticks from the start pose, the
    estimator's estimate) and picks the judging one per frame."""

    def __init__(self) -> None:
        self.estimator: PoseEstimator | None = None
        self.odom_pose = np.zeros(3)
        self.est_pose: FloatArray | None = None

    def set_estimator(self, estimator: PoseEstimator | None) -> None:
        """Register ``estimator`` (None removes it); its estimate starts at the next ``reset``."""
        if estimator is not None and not isinstance(estimator, PoseEstimator):
            raise ValueError(
                f"estimator must implement PoseEstimator (judge_name, on_reset, on_step), got {estimator!r}"
            )
        self.estimator = estimator
        self.est_pose = None

    def reset(self, frame: SensorFrame, start_pose: FloatArray, world: World | None) -> None:
        """An episode's first frame: odometry restarts at ``start_pose``, the estimator is reset."""
        self.odom_pose = start_pose.copy()
        if self.estimator is not None:
            self.est_pose = as_pose(self.estimator.on_reset(frame, start_pose.copy(), world))

    def step(self, frame: SensorFrame, prev: SensorFrame) -> None:
        """A later frame: dead reckoning of the tick increments since ``prev``, the estimator's update."""
        self.odom_pose = dead_reckon(self.odom_pose, frame.ticks - prev.ticks)
        if self.estimator is not None:
            self.est_pose = as_pose(self.estimator.on_step(frame))

    def pose(self, frame: SensorFrame) -> FloatArray:
        """The pose that judges ``frame``: ground truth, else the estimate, else odometry."""
        if frame.pose_true is not None:
            return np.asarray(frame.pose_true, dtype=np.float64)
        return self.est_pose if self.est_pose is not None else self.odom_pose

    def name(self, frame: SensorFrame) -> str:
        """``info["judge"]`` for ``frame``: "ground_truth", the estimator's ``judge_name`` or "odometry"."""
        if frame.pose_true is not None:
            return "ground_truth"
        return self.estimator.judge_name if self.estimator is not None else "odometry"
