"""replay_source: a TurtleBot3 bag goes through the live pipeline, other logs through scan matching; reports."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

from navgym.eval.replay import replay_source, write_replay_report
from navgym.eval.ros_export import RosbagRecorder
from navgym.geometry import se2_compose, se2_inverse
from navgym.replay import read_log
from navgym.replay.rosbag import read_rosbag
from navgym.slam.map_io import load_map
from tests.replay.test_roundtrip import _drive

REALDATA = Path(__file__).resolve().parents[2].parent / "shared" / "realdata"


def _export(path: Path, n: int = 100) -> np.ndarray:
    _world, frames = _drive(n)
    with RosbagRecorder(path) as rec:
        for f in frames:
            rec.add_step(
                f.stamp_s, scan=f.scan, odom_pose=(0, 0, 0), slam_pose=(0, 0, 0), true_pose=f.pose_true,
                wheel_ticks=f.ticks, imu_yaw_rate_radps=f.imu_yaw_rate_radps,
            )  # fmt: skip
    return np.array([f.pose_true for f in frames])


def test_a_turtlebot3_bag_replays_through_the_live_pipeline_and_exports(tmp_path: Path) -> None:
    truth = _export(tmp_path / "run")
    log = read_rosbag(tmp_path / "run", joint_states_topic="/joint_states", imu_topic="/imu")
    result = replay_source(log, mcap=tmp_path / "replayed")
    assert result.pipeline.startswith("EKF-SLAM")
    rel = np.array([se2_compose(se2_inverse(truth[0]), p) for p in truth])  # truth seen from the start
    err = np.hypot(*(result.slam_poses[:, :2] - rel[:, :2]).T)
    assert err.max() < 0.10 and np.ptp(rel[:, 0]) > 1.0
    back = read_rosbag(tmp_path / "replayed")
    assert len(back.scans) == len(log.scans)
    summary = write_replay_report(tmp_path / "report", log, result)
    assert summary["pipeline"] == result.pipeline and summary["scans"] == len(log.scans)
    for name in ("trajectories.png", "map.png", "map.yaml", "map.pgm", "slam.tum", "odometry.tum", "summary.json"):
        assert (tmp_path / "report" / name).stat().st_size > 0
    assert load_map(tmp_path / "report" / "map.yaml").shape == result.grid.shape
    assert json.loads((tmp_path / "report" / "summary.json").read_text())["speedup"] > 0


@pytest.mark.skipif(not REALDATA.is_dir(), reason="../shared/realdata is not on this machine")
def test_a_real_log_replays_through_scan_matching_faster_than_it_was_recorded() -> None:
    log = read_log(REALDATA / "cmu_wean" / "robotdata4.log")  # 600 scans, 64 s, 180-degree laser
    result = replay_source(log)
    assert result.pipeline.startswith("scan-matching")
    assert result.speedup > 1.0  # the >= 10x figure is measured in make bench, not asserted here
    assert result.n_fused > 0.8 * len(log.scans)


def test_rate_is_validated() -> None:
    log = read_log(REALDATA / "cmu_wean" / "robotdata4.log") if REALDATA.is_dir() else None
    if log is None:
        pytest.skip("../shared/realdata is not on this machine")
    with pytest.raises(ValueError, match="rate must be a finite multiple of real time"):
        replay_source(log, rate=-1.0)
    assert math.isfinite(log.duration_s)
