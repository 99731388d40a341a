"""rosbag2/MCAP export read back with rosbags: counts, frames, and map -> odom -> base_footprint = SLAM pose."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from navgym.eval.ros_export import RosbagRecorder
from navgym.geometry import se2_compose, wrap_angle
from navgym.slam.grid import OccupancyGrid

TS = get_typestore(Stores.ROS2_HUMBLE)


def _yaw(q: object) -> float:
    return 2.0 * math.atan2(q.z, q.w)  # type: ignore[attr-defined]


def _run(path: Path, storage: str, steps: int = 25) -> tuple[list[np.ndarray], list[np.ndarray]]:
    rng = np.random.default_rng(3)
    grid = OccupancyGrid.from_array(np.where(rng.random((40, 50)) < 0.1, 100, 0), 0.05, (-1.0, -1.0))
    odoms, slams = [], []
    with RosbagRecorder(path, storage=storage, map_period_s=1.0) as rec:
        for k in range(steps):
            odom = np.array([0.1 * k, 0.02 * k, wrap_angle(0.3 * k)])
            slam = odom + np.array([0.05, -0.03, 0.1 + 0.01 * k])
            odoms.append(odom)
            slams.append(slam)
            rec.add_step(
                0.2 * k,
                scan=np.full(360, 1.5, np.float32),
                odom_pose=odom,
                slam_pose=slam,
                true_pose=odom,
                landmarks=np.array([[1.0, 2.0], [-1.0, 0.5]]),
                landmark_covs=np.array([np.diag([0.04, 0.01]), np.eye(2) * 0.01]),
                grid=grid,
                plan=np.array([[0.0, 0.0], [1.0, 1.0]]) if k < 10 else np.array([[0.0, 0.0], [2.0, 0.0]]),
            )
    return odoms, slams


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_the_bag_reads_back_with_counts_frames_and_the_slam_pose(tmp_path: Path, storage: str) -> None:
    bag = tmp_path / "run"
    _odoms, slams = _run(bag, storage)
    counts: dict[str, int] = {}
    tf: dict[tuple[str, str], list[object]] = {}
    frames = {}
    with Reader(bag) as reader:
        for conn, _t, raw in reader.messages():
            msg = TS.deserialize_cdr(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.msgtype == "tf2_msgs/msg/TFMessage":
                for tr in msg.transforms:
                    tf.setdefault((tr.header.frame_id, tr.child_frame_id), []).append(tr.transform)
            elif hasattr(msg, "header"):
                frames[conn.topic] = msg.header.frame_id
    assert counts == {
        "/tf_static": 1, "/scan": 25, "/odom": 25, "/tf": 25, "/slam_pose": 25, "/ground_truth": 25,
        "/landmarks": 5, "/map": 5, "/plan": 2,
    }  # fmt: skip
    assert frames["/scan"] == "base_scan" and frames["/odom"] == "odom" and frames["/map"] == "map"
    assert set(tf) == {
        ("base_footprint", "base_link"),
        ("base_link", "base_scan"),
        ("map", "odom"),
        ("odom", "base_footprint"),
    }
    scan_tf = tf[("base_link", "base_scan")][0]
    assert (scan_tf.translation.x, scan_tf.translation.z) == pytest.approx((-0.032, 0.172))  # type: ignore[attr-defined]
    for k, slam in enumerate(slams):
        m_o, o_b = tf[("map", "odom")][k], tf[("odom", "base_footprint")][k]
        composed = se2_compose(
            np.array([m_o.translation.x, m_o.translation.y, _yaw(m_o.rotation)]),  # type: ignore[attr-defined]
            np.array([o_b.translation.x, o_b.translation.y, _yaw(o_b.rotation)]),  # type: ignore[attr-defined]
        )
        np.testing.assert_allclose(composed[:2], slam[:2], atol=1e-9)
        assert abs(wrap_angle(composed[2] - slam[2])) < 1e-9


def test_an_exception_leaves_no_partial_bag(tmp_path: Path) -> None:
    bag = tmp_path / "broken"
    with pytest.raises(RuntimeError, match="boom"), RosbagRecorder(bag) as rec:
        rec.add_step(0.0, scan=np.ones(360), odom_pose=(0, 0, 0), slam_pose=(0, 0, 0))
        raise RuntimeError("boom")
    assert not bag.exists()


def test_bad_arguments_are_named(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="storage must be 'mcap' or 'sqlite3'"):
        RosbagRecorder(tmp_path / "a", storage="bag")
    (tmp_path / "exists").mkdir()
    with pytest.raises(ValueError, match="exists"):
        RosbagRecorder(tmp_path / "exists")
    with RosbagRecorder(tmp_path / "b") as rec, pytest.raises(ValueError, match="scan must have 360 ranges"):
        rec.add_step(0.0, scan=np.ones(180), odom_pose=(0, 0, 0), slam_pose=(0, 0, 0))


def test_stamps_carry_into_the_next_second(tmp_path: Path) -> None:
    # 1.9999999999 s must be 2 s + 0 ns (a naive floor + round gives 1 s + 0 ns: time running backwards)
    bag = tmp_path / "carry"
    with RosbagRecorder(bag) as rec:
        for t in (1.8, 2.0 - 1e-10, 2.2):
            rec.add_step(t, scan=np.ones(360), odom_pose=(0, 0, 0), slam_pose=(0, 0, 0))
    with Reader(bag) as reader:
        stamps = [
            (m := TS.deserialize_cdr(raw, c.msgtype)).header.stamp.sec + 1e-9 * m.header.stamp.nanosec
            for c, _t, raw in reader.messages()
            if c.topic == "/scan"
        ]
    np.testing.assert_allclose(stamps, [1.8, 2.0, 2.2], atol=1e-9)


def test_the_env_wrapper_records_a_slam_episode(tmp_path: Path) -> None:
    import gymnasium as gym

    import navgym  # noqa: F401
    from navgym.eval.ros_record import RosbagRecordWrapper

    env = RosbagRecordWrapper(gym.make("EKFNavFast-v0"), tmp_path / "ep")
    _obs, info = env.reset(seed=1)
    slam = [info["pose_est"]]
    for _ in range(10):
        _obs, _r, _term, _trunc, info = env.step(np.array([0.15, 0.3], dtype=np.float32))
        slam.append(info["pose_est"])
    env.close()
    counts: dict[str, int] = {}
    m_o = []
    with Reader(tmp_path / "ep") as reader:
        for conn, _t, raw in reader.messages():
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.topic == "/tf":
                msg = TS.deserialize_cdr(raw, conn.msgtype)
                m_o.append({tr.child_frame_id: tr.transform for tr in msg.transforms})
    assert counts["/scan"] == counts["/odom"] == counts["/ground_truth"] == 11 and counts["/map"] >= 1
    last = m_o[-1]
    composed = se2_compose(
        np.array([last["odom"].translation.x, last["odom"].translation.y, _yaw(last["odom"].rotation)]),
        np.array(
            [
                last["base_footprint"].translation.x,
                last["base_footprint"].translation.y,
                _yaw(last["base_footprint"].rotation),
            ]
        ),
    )
    np.testing.assert_allclose(composed[:2], slam[-1][:2], atol=1e-9)
