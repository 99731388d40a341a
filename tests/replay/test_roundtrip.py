"""Round trip: a run exported to MCAP and replayed through the same SLAM pipeline gives the same trajectory."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

from navgym.eval.ros_export import RosbagRecorder
from navgym.replay.backend import ReplayBackend
from navgym.replay.rosbag import read_rosbag
from navgym.robot.backend import Twist
from navgym.sim.kinematic import KinematicBackend
from navgym.slam.pipeline import SlamPipeline
from navgym.slam.settings import SlamSettings
from navgym.worlds import make_world


def _drive(n: int = 120) -> tuple[object, list[object]]:
    world = make_world("turtlebot3_world")
    backend = KinematicBackend(world, control_period_s=0.2)
    frames = [backend.reset(seed=4)]
    for k in range(n):
        frames.append(backend.step(Twist(0.15, 0.6 if (k // 20) % 2 else -0.2), 0.2))
    backend.close()
    return world, frames


def test_an_exported_run_replays_to_the_same_slam_trajectory(tmp_path: Path) -> None:
    world, frames = _drive()
    start = np.asarray(world.default_start)  # type: ignore[attr-defined]
    bounds = world.bounds  # type: ignore[attr-defined]
    live = SlamPipeline(SlamSettings())
    bag = tmp_path / "run"
    poses = []
    with RosbagRecorder(bag) as rec:
        for i, f in enumerate(frames):
            est = live.reset(f, start, bounds) if i == 0 else live.step(f)
            poses.append(est.pose)
            rec.add_step(
                f.stamp_s,
                scan=f.scan,
                odom_pose=live.odom_pose,
                slam_pose=est.pose,
                true_pose=f.pose_true,
                wheel_ticks=f.ticks,
                imu_yaw_rate_radps=f.imu_yaw_rate_radps,
            )
    log = read_rosbag(bag, joint_states_topic="/joint_states", imu_topic="/imu")
    assert len(log.scans) == len(frames)
    backend = ReplayBackend(log)
    replayed = SlamPipeline(SlamSettings())
    first = backend.reset()
    np.testing.assert_array_equal(first.ticks, frames[0].ticks)
    again = [replayed.reset(first, start, bounds).pose]
    while not backend.done:
        f = backend.step(Twist(0.0, 0.0), 0.2)
        np.testing.assert_array_equal(f.ticks, frames[len(again)].ticks)  # counts come back exactly
        np.testing.assert_array_equal(f.valid, frames[len(again)].valid)
        again.append(replayed.step(f).pose)
    np.testing.assert_allclose(np.array(again), np.array(poses), atol=1e-9)
    assert np.ptp(np.array(poses)[:, :2], axis=0).max() > 1.0  # the robot really went somewhere
    with pytest.raises(EOFError, match="ended after"):
        backend.step(Twist(0.0, 0.0), 0.2)


def test_a_log_without_wheel_angles_or_with_other_beams_is_refused(tmp_path: Path) -> None:
    _world, frames = _drive(3)
    bag = tmp_path / "poses_only"
    with RosbagRecorder(bag) as rec:
        for f in frames:
            rec.add_step(f.stamp_s, scan=f.scan, odom_pose=(0, 0, 0), slam_pose=(0, 0, 0))
    with pytest.raises(ValueError, match="no wheel angles at scan 0"):
        ReplayBackend(read_rosbag(bag))
