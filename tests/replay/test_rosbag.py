"""Reading bags: an exported run reads back as the same scans and odometry; JointState odometry; errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from navgym.eval.ros_export import RosbagRecorder
from navgym.replay.rosbag import read_rosbag
from navgym.robot.description import BURGER
from navgym.slam.motion import arc_pose

TS = get_typestore(Stores.ROS2_HUMBLE)


def test_an_exported_run_reads_back_as_its_scans_and_odometry(tmp_path: Path) -> None:
    bag = tmp_path / "run"
    rng = np.random.default_rng(0)
    scans, odoms = [], []
    with RosbagRecorder(bag) as rec:
        for k in range(20):
            scan = np.where(rng.random(360) < 0.1, 0.0, rng.uniform(0.2, 3.4, 360)).astype(np.float32)
            odom = np.array([0.05 * k, -0.01 * k, math.remainder(0.2 * k, 2 * math.pi)])
            rec.add_step(0.2 * k, scan=scan, odom_pose=odom, slam_pose=odom)
            scans.append(scan)
            odoms.append(odom)
    log = read_rosbag(bag)
    assert len(log.scans) == 20 and log.laser.beams == 360 and log.odometry == "poses"
    assert log.laser.angle_increment_rad == pytest.approx(math.radians(1.0))
    for s, scan, odom in zip(log.scans, scans, odoms, strict=True):
        np.testing.assert_array_equal(s.ranges_m, scan)
        np.testing.assert_array_equal(s.valid, scan > 0)
        np.testing.assert_allclose(s.odom_pose, odom, atol=1e-9)


def _write_joint_state_bag(
    path: Path,
    stamps: list[float],
    wheel: list[tuple[float, float]],
    scan_t: list[float],
    scan_received: list[float] | None = None,
) -> None:
    """JointState + LaserScan messages; ``scan_received`` are the bag's receive times (default: the stamps)."""
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        js = w.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=TS)
        sc = w.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=TS)

        def header(t: float) -> object:
            sec, nanosec = divmod(round(t * 1e9), 10**9)
            stamp = TS.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)
            return TS.types["std_msgs/msg/Header"](stamp=stamp, frame_id="base_link")

        for t, (ql, qr) in zip(stamps, wheel, strict=True):
            msg = TS.types["sensor_msgs/msg/JointState"](
                header=header(t),
                name=["wheel_right_joint", "wheel_left_joint"],
                position=np.array([qr, ql]),
                velocity=np.zeros(2),
                effort=np.zeros(2),
            )
            w.write(js, round(t * 1e9), TS.serialize_cdr(msg, msg.__msgtype__))
        for t, received in zip(scan_t, scan_received or scan_t, strict=True):
            msg = TS.types["sensor_msgs/msg/LaserScan"](
                header=header(t), angle_min=-math.pi / 2, angle_max=math.pi / 2, angle_increment=math.pi / 179,
                time_increment=0.0, scan_time=0.1, range_min=0.1, range_max=10.0,
                ranges=np.full(180, 2.0, np.float32), intensities=np.zeros(0, np.float32),
            )  # fmt: skip
            w.write(sc, round(received * 1e9), TS.serialize_cdr(msg, msg.__msgtype__))


def test_joint_state_wheel_positions_integrate_through_the_arc(tmp_path: Path) -> None:
    bag = tmp_path / "js"
    wheel = [(0.0, 0.0), (1.0, 1.2), (2.5, 2.4)]
    _write_joint_state_bag(bag, [0.0, 1.0, 2.0], wheel, [1.0, 2.0, 2.5])
    log = read_rosbag(bag)  # no /odom: /joint_states is used
    assert log.odometry == "ticks" and log.laser.beams == 180 and len(log.scans) == 2  # 2.5 s is past the odometry
    x, y, th = arc_pose(0.0, 0.0, 0.0, 1.0, 1.2, BURGER.wheel_radius_m, BURGER.half_track_m)
    np.testing.assert_allclose(log.scans[0].odom_pose, [x, y, th], atol=1e-12)
    x, y, th = arc_pose(x, y, th, 1.5, 1.2, BURGER.wheel_radius_m, BURGER.half_track_m)
    np.testing.assert_allclose(log.scans[1].odom_pose, [x, y, th], atol=1e-12)


def test_missing_topics_and_disorder_are_named(tmp_path: Path) -> None:
    bag = tmp_path / "js"
    _write_joint_state_bag(bag, [0.0, 1.0], [(0.0, 0.0), (1.0, 1.0)], [0.5])
    with pytest.raises(
        ValueError, match=r"no topic '/laser'; topics found: /joint_states \(sensor_msgs/msg/JointState\)"
    ):
        read_rosbag(bag, scan_topic="/laser")
    with pytest.raises(ValueError, match="no topic '/odom'"):
        read_rosbag(bag, odom_topic="/odom")
    with pytest.raises(ValueError, match=r"topic '/scan' is sensor_msgs/msg/LaserScan, expected nav_msgs/msg/Odometry"):
        read_rosbag(bag, odom_topic="/scan")
    bad = tmp_path / "disorder"
    _write_joint_state_bag(bad, [0.0, 1.0], [(0.0, 0.0), (1.0, 1.0)], [0.8, 0.4], [0.8, 0.9])  # stamped backwards
    with pytest.raises(ValueError, match=r"/scan message 1 is stamped 0.400000 s, before message 0"):
        read_rosbag(bad)


def test_read_log_dispatches_a_bag_folder(tmp_path: Path) -> None:
    from navgym.replay import read_log

    bag = tmp_path / "js"
    _write_joint_state_bag(bag, [0.0, 1.0], [(0.0, 0.0), (1.0, 1.0)], [0.5])
    assert read_log(bag).odometry == "ticks"
