"""Read a recorded ROS run (rosbag2 sqlite3 or MCAP, or a ROS 1 ``.bag``) into a :class:`RobotLog`.

What ``ros2 bag record /scan /odom /imu /joint_states /tf`` gives on a TurtleBot3: ``sensor_msgs/LaserScan``
on a chosen topic, the wheel motion from ``nav_msgs/Odometry`` (poses) or ``sensor_msgs/JointState``
(wheel positions [rad], integrated through the one arc odometry with a :class:`RobotDescription`), and
optionally ``sensor_msgs/Imu`` (its yaw rate is kept per scan). The odometry pose at each scan is
interpolated between the odometry messages around the scan's stamp (theta on the shortest arc); scans
before the first or after the last odometry message are dropped, not extrapolated. Read with the
``rosbags`` package (pure Python, no ROS install; the ``ros`` extra).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from navgym.replay.logs import LogScan, RobotLog
from navgym.robot.description import BURGER, LidarGeometry, RobotDescription
from navgym.slam.motion import arc_pose, wrap_scalar

__all__ = ["read_rosbag"]

FloatArray = NDArray[np.float64]


def _stamp(header: Any) -> float:
    return float(header.stamp.sec) + 1e-9 * float(header.stamp.nanosec)


def _yaw(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _interp_poses(stamps: FloatArray, poses: FloatArray, t: FloatArray) -> FloatArray:
    th = poses[0, 2] + np.concatenate([[0.0], np.cumsum([wrap_scalar(d) for d in np.diff(poses[:, 2])])])
    out = np.stack([np.interp(t, stamps, poses[:, 0]), np.interp(t, stamps, poses[:, 1]), np.interp(t, stamps, th)], 1)
    out[:, 2] = [wrap_scalar(a) for a in out[:, 2]]
    return out


def _check_order(stamps: list[float], topic: str, path: Path) -> None:
    d = np.diff(np.asarray(stamps))
    bad = np.flatnonzero(d < 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise ValueError(
            f"{path}: {topic} message {i} is stamped {stamps[i]:.6f} s, before message {i - 1} at {stamps[i - 1]:.6f} s"
        )


def read_rosbag(
    path: str | Path,
    *,
    scan_topic: str = "/scan",
    odom_topic: str | None = None,
    joint_states_topic: str | None = None,
    imu_topic: str | None = None,
    robot: RobotDescription = BURGER,
    wheel_joints: tuple[str, str] = ("wheel_left_joint", "wheel_right_joint"),
) -> RobotLog:
    """The bag's scans with the odometry pose at each; odometry from ``odom_topic`` (nav_msgs/Odometry) or,
    when only ``joint_states_topic`` is given, from the wheel joint positions. With neither, ``/odom`` is
    used if present, else ``/joint_states``. ValueError naming the topics the bag holds when a requested
    one is missing or has the wrong type, and for messages out of time order."""
    try:
        from rosbags.highlevel import AnyReader
    except ImportError as exc:  # pragma: no cover - the ros extra is missing
        raise RuntimeError("reading bags needs the ros extra: pip install 'navgym[ros]'") from exc
    p = Path(path)
    if not p.exists():
        raise ValueError(f"bag {str(p)!r} does not exist")
    with AnyReader([p]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        found = ", ".join(f"{t} ({m})" for t, m in sorted(types.items())) or "none"

        def need(topic: str, msgtype: str) -> list[Any]:
            if topic not in types:
                raise ValueError(f"{p}: no topic {topic!r}; topics found: {found}")
            if types[topic] != msgtype:
                raise ValueError(f"{p}: topic {topic!r} is {types[topic]}, expected {msgtype}")
            return [c for c in reader.connections if c.topic == topic]

        if odom_topic is None and joint_states_topic is None:
            if "/odom" in types:
                odom_topic = "/odom"
            elif "/joint_states" in types:
                joint_states_topic = "/joint_states"
            else:
                raise ValueError(f"{p}: no odometry: give odom_topic or joint_states_topic; topics found: {found}")
        scans: list[tuple[float, Any]] = []
        for c, _t, raw in reader.messages(connections=need(scan_topic, "sensor_msgs/msg/LaserScan")):
            msg = reader.deserialize(raw, c.msgtype)
            scans.append((_stamp(msg.header), msg))
        if not scans:
            raise ValueError(f"{p}: topic {scan_topic!r} holds no messages")
        _check_order([s for s, _m in scans], scan_topic, p)
        od_t: list[float] = []
        od_p: list[FloatArray] = []
        od_q: list[FloatArray] = []  # wheel angles, when the odometry comes from joint states
        if odom_topic is not None:
            for c, _t, raw in reader.messages(connections=need(odom_topic, "nav_msgs/msg/Odometry")):
                m = reader.deserialize(raw, c.msgtype)
                pp = m.pose.pose
                od_t.append(_stamp(m.header))
                od_p.append(np.array([pp.position.x, pp.position.y, _yaw(pp.orientation)]))
            _check_order(od_t, odom_topic, p)
            kind = "poses"
        elif joint_states_topic is not None:
            pose = np.zeros(3)
            prev: FloatArray | None = None
            for c, _t, raw in reader.messages(connections=need(joint_states_topic, "sensor_msgs/msg/JointState")):
                m = reader.deserialize(raw, c.msgtype)
                names = list(m.name)
                try:
                    q = np.array([m.position[names.index(j)] for j in wheel_joints], dtype=np.float64)
                except ValueError:
                    raise ValueError(
                        f"{p}: {joint_states_topic} has joints {names}, expected {list(wheel_joints)}"
                    ) from None
                t = _stamp(m.header)
                if od_t and t < od_t[-1]:
                    _check_order([*od_t, t], joint_states_topic, p)
                if prev is not None:
                    dl, dr = q - prev
                    x, y, th = arc_pose(pose[0], pose[1], pose[2], dl, dr, robot.wheel_radius_m, robot.half_track_m)
                    pose = np.array([x, y, wrap_scalar(th)])
                prev = q
                od_t.append(t)
                od_p.append(pose.copy())
                od_q.append(q)
            kind = "ticks"
        if len(od_t) < 2:
            raise ValueError(f"{p}: need at least 2 odometry messages, got {len(od_t)}")
        imu_t: list[float] = []
        imu_w: list[float] = []
        if imu_topic is not None:
            for c, _t, raw in reader.messages(connections=need(imu_topic, "sensor_msgs/msg/Imu")):
                m = reader.deserialize(raw, c.msgtype)
                imu_t.append(_stamp(m.header))
                imu_w.append(float(m.angular_velocity.z))
            _check_order(imu_t, imu_topic, p)
    first = scans[0][1]
    geom = LidarGeometry(
        beams=len(first.ranges),
        angle_min_rad=float(first.angle_min),
        angle_increment_rad=float(first.angle_increment),
        range_min_m=float(first.range_min),
        range_max_m=float(first.range_max),
        scan_period_s=float(first.scan_time),
    )
    ot, op = np.asarray(od_t), np.asarray(od_p)
    keep = [(t, m) for t, m in scans if ot[0] <= t <= ot[-1]]
    if not keep:
        raise ValueError(f"{p}: no scan lies within the odometry's time span [{ot[0]:.3f}, {ot[-1]:.3f}] s")
    times = np.array([t for t, _m in keep])
    poses = _interp_poses(ot, op, times)
    wheels: list[FloatArray | None] = [None] * len(keep)
    if od_q:
        q = np.asarray(od_q)
        wheels = list(np.stack([np.interp(times, ot, q[:, 0]), np.interp(times, ot, q[:, 1])], 1))
    gyro: list[float | None] = [None] * len(keep)
    if imu_t:  # the latest gyro reading at or before each scan
        idx = np.searchsorted(np.asarray(imu_t), times, side="right") - 1
        gyro = [imu_w[i] if i >= 0 else None for i in idx]
    out = []
    for (t, m), pose, wheel, w in zip(keep, poses, wheels, gyro, strict=True):
        r = np.asarray(m.ranges, dtype=np.float64)
        if r.shape != (geom.beams,):
            raise ValueError(f"{p}: a scan at {t:.3f} s has {r.size} ranges, the first had {geom.beams}")
        ok = np.isfinite(r) & (r >= geom.range_min_m) & (r <= geom.range_max_m)
        out.append(LogScan(t, np.where(ok, r, 0.0).astype(np.float32), ok, pose, wheel, w))
    laser_x = robot.lidar_x_m
    return RobotLog(p.name, geom, laser_x, tuple(out), kind)
