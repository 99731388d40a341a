"""Record an EKF-SLAM env's steps into a rosbag2 (:class:`RosbagRecordWrapper`), for ``--mcap`` on
``navgym demo`` and ``navgym navigate``.

The wrapper reads only ``info`` and public wrapper attributes (``pipeline``, ``landmarks``,
``landmark_covs``, ``occupancy_grid``, ``goal``), plus the plans of the agent it is told to follow. Several
episodes go into one bag one after another: when a reset restarts the env's clock, later stamps are shifted
so the bag's time keeps running forward (``episode_gap_s`` between the last message of one episode and the
first of the next).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from navgym.agents.base import PlanningAgent
from navgym.eval.ros_export import RosbagRecorder
from navgym.geometry import FloatArray

__all__ = ["RosbagRecordWrapper", "latest_plan"]


def latest_plan(agent: PlanningAgent) -> FloatArray | None:
    """The path of ``agent``'s most recent successful planning call (None before the first)."""
    for p in reversed(agent.plans):
        if p.path is not None:
            return np.asarray(p.path, dtype=np.float64)
    return None


class RosbagRecordWrapper(gym.Wrapper):  # type: ignore[type-arg]
    """Records every reset and step of an EKF-SLAM env (``EKFNav-v0`` and friends): the scan as the filter
    used it, odometry and SLAM poses (with covariance) from ``info``, the truth where the simulator has it,
    the confirmed landmarks with covariances, the grid, the goal, and the plan (:meth:`set_plan`, or the
    latest plan of an agent given to :meth:`follow`).

    Either ``path`` (the wrapper owns a new :class:`RosbagRecorder`, finished by ``close()``) or
    ``recorder`` (owned by the caller, who finishes or aborts it: ``close()`` then leaves it alone, so a
    run that errors and closes its env never passes a partial bag off as complete)."""

    def __init__(
        self,
        env: gym.Env,  # type: ignore[type-arg]
        path: str | Path | None = None,
        *,
        recorder: RosbagRecorder | None = None,
        episode_gap_s: float = 1.0,
        **recorder_kw: Any,
    ) -> None:
        if (path is None) == (recorder is None):
            raise ValueError("give exactly one of path (a new bag) and recorder (an open RosbagRecorder)")
        if recorder is not None and recorder_kw:
            raise ValueError(f"recorder options {sorted(recorder_kw)} apply only with path (a new bag)")
        if not (np.isfinite(episode_gap_s) and episode_gap_s > 0):
            raise ValueError(f"episode_gap_s must be finite and > 0, got {episode_gap_s}")
        super().__init__(env)
        self._owns = recorder is None
        self.recorder = RosbagRecorder(path, **recorder_kw) if recorder is None else recorder  # type: ignore[arg-type]
        self._gap_s = float(episode_gap_s)
        self._offset_s = 0.0
        self._plan: FloatArray | None = None
        self._plan_source: Callable[[], FloatArray | None] | None = None

    def set_plan(self, path_xy: FloatArray | None) -> None:
        """A fixed plan to record from now on (None: none); replaces any agent given to :meth:`follow`."""
        self._plan_source = None
        self._plan = None if path_xy is None else np.asarray(path_xy, dtype=np.float64).reshape(-1, 2)

    def follow(self, agent: PlanningAgent | None) -> None:
        """Record ``agent``'s latest plan at every step (None: stop)."""
        self._plan = None
        self._plan_source = None if agent is None else (lambda: latest_plan(agent))

    def _record(self, info: dict[str, Any], *, reset: bool) -> None:
        pipe = self.env.get_wrapper_attr("pipeline")
        scan = pipe.last_scan
        if scan is None:
            return
        t = float(info["stamp_s"])
        last = self.recorder.last_stamp_s
        if reset and last is not None and t + self._offset_s <= last:  # the env's clock restarted
            self._offset_s = last + self._gap_s - t
        plan = self._plan_source() if self._plan_source is not None else self._plan
        self.recorder.add_step(
            t + self._offset_s,
            scan=np.where(scan[1], scan[0], 0.0),
            odom_pose=info["pose_odom"],
            slam_pose=info["pose_est"],
            slam_cov=info["pose_est_cov"],
            true_pose=info.get("pose_true"),
            landmarks=self.env.get_wrapper_attr("landmarks"),
            landmark_covs=self.env.get_wrapper_attr("landmark_covs"),
            grid=self.env.get_wrapper_attr("occupancy_grid"),
            plan=plan,
            goal=self.env.get_wrapper_attr("goal"),
        )

    def reset(self, **kw: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kw)
        self._record(info, reset=True)
        return obs, info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._record(info, reset=False)
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        try:
            if self._owns:
                self.recorder.close()
        finally:
            super().close()
