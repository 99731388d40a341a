"""Write a run as a rosbag2 (MCAP by default, or sqlite3) that RViz, Foxglove and ``ros2 bag`` open.

Topics, in REP-105 frames (``map`` -> ``odom`` -> ``base_footprint`` -> ``base_link`` -> ``base_scan``):

| topic | type | content |
|---|---|---|
| ``/scan`` | sensor_msgs/LaserScan | the lidar in ``base_scan`` (0.0 = no return, as the LDS-01 driver publishes) |
| ``/odom`` | nav_msgs/Odometry | dead reckoning, ``odom`` -> ``base_footprint`` |
| ``/tf`` | tf2_msgs/TFMessage | ``map -> odom`` (SLAM correction: slam (+) odom^-1), ``odom -> base_footprint`` |
| ``/tf_static`` | tf2_msgs/TFMessage | ``base_footprint -> base_link -> base_scan`` (URDF numbers) |
| ``/slam_pose`` | geometry_msgs/PoseWithCovarianceStamped | the SLAM pose and its covariance in ``map`` |
| ``/map`` | nav_msgs/OccupancyGrid | the SLAM grid, at most every ``map_period_s`` |
| ``/landmarks`` | visualization_msgs/MarkerArray | DELETEALL, then each landmark a cylinder + 2-sigma ellipse; at |
| | | most every ``map_period_s``, and whenever the number of landmarks changes |
| ``/goal`` | geometry_msgs/PoseStamped | the navigation goal in ``map``, when it changes |
| ``/plan`` | nav_msgs/Path | the current global plan, when it changes |
| ``/ground_truth`` | nav_msgs/Odometry | true pose in ``map`` (simulation only) |
| ``/joint_states`` | sensor_msgs/JointState | wheel angles [rad] from the encoder counts (what a replay integrates) |
| ``/imu`` | sensor_msgs/Imu | the gyro's yaw rate, where the robot has one |

Fail closed: the bag is written under a hidden temporary name next to ``path`` and renamed to ``path``
only by :meth:`RosbagRecorder.close` after the writer has finished (metadata written); an exception
inside the ``with`` block, or :meth:`RosbagRecorder.abort`, deletes it. A bag at ``path`` is therefore
always complete. Stamps must not run backwards (``ValueError``). The env wrapper that fills a recorder
from ``info`` is :class:`navgym.eval.ros_record.RosbagRecordWrapper`.

Serialisation uses the ``rosbags`` package (pure Python, no ROS install), with ROS 2 Humble message
definitions embedded in the file.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import shutil
import uuid
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from navgym.eval.ros_messages import RosMessages
from navgym.geometry import se2_compose, se2_inverse
from navgym.robot.description import BURGER, LidarGeometry, RobotDescription

log = logging.getLogger(__name__)

__all__ = ["TOPICS", "RosbagRecorder"]

FloatArray = NDArray[np.float64]
TOPICS = (
    "/scan", "/odom", "/tf", "/tf_static", "/slam_pose", "/map", "/landmarks", "/goal", "/plan", "/ground_truth",
    "/joint_states", "/imu",
)  # fmt: skip


def _require_rosbags() -> Any:
    try:
        import rosbags.rosbag2 as rosbag2
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:  # pragma: no cover - the ros extra is missing
        raise RuntimeError("writing rosbag2/MCAP needs the ros extra: pip install 'navgym[ros]'") from exc
    return rosbag2, get_typestore(Stores.ROS2_HUMBLE)


class RosbagRecorder:
    """Collects one run step by step and writes it as a rosbag2 at ``path`` (a folder, as ``ros2 bag``
    makes). Use as a context manager: on a clean exit the bag is finished and appears at ``path``; on an
    exception the partial bag is deleted, never left as if whole."""

    def __init__(
        self,
        path: str | Path,
        *,
        storage: str = "mcap",
        robot: RobotDescription = BURGER,
        lidar: LidarGeometry | None = None,
        lidar_x_m: float | None = None,
        map_period_s: float = 1.0,
    ) -> None:
        if storage not in ("mcap", "sqlite3"):
            raise ValueError(f"storage must be 'mcap' or 'sqlite3', got {storage!r}")
        if not (math.isfinite(map_period_s) and map_period_s >= 0):
            raise ValueError(f"map_period_s must be finite and >= 0, got {map_period_s}")
        self.path = Path(path)
        if self.path.exists():
            raise ValueError(f"{self.path} exists; rosbag2 writes a new folder (choose another path)")
        if not self.path.name:
            raise ValueError(f"{path!r} has no folder name for the bag")
        rosbag2, ts = _require_rosbags()
        self._msg = RosMessages(ts)
        # <parent>/.<name>.partial-<random>/<name>: the inner folder keeps the bag's name (the storage file
        # inside is named after it), and is renamed to <parent>/<name> only once complete
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp_root = self.path.parent / f".{self.path.name}.partial-{os.getpid()}-{uuid.uuid4().hex[:8]}"
        self._tmp_root.mkdir()
        plugin = rosbag2.StoragePlugin.MCAP if storage == "mcap" else rosbag2.StoragePlugin.SQLITE3
        self._writer: Any = rosbag2.Writer(self._tmp_root / self.path.name, version=9, storage_plugin=plugin)
        try:
            self._writer.open()
        except BaseException:
            shutil.rmtree(self._tmp_root, ignore_errors=True)
            raise
        if lidar is not None or lidar_x_m is not None:  # another robot's scanner (a replayed log)
            robot = dataclasses.replace(
                robot,
                lidar=lidar if lidar is not None else robot.lidar,
                lidar_x_m=robot.lidar_x_m if lidar_x_m is None else float(lidar_x_m),
            )
        self.robot = robot
        self._map_period_ns = round(float(map_period_s) * 1e9)
        self._last_map_ns: int | None = None
        self._last_landmarks: tuple[int, int] | None = None  # (stamp [ns], count) of the last /landmarks
        self._last_plan: FloatArray | None = None
        self._last_goal: FloatArray | None = None
        self._conns: dict[str, Any] = {}
        self._static_written = False
        self.last_stamp_s: float | None = None
        self.complete = False  # True once close() has renamed the finished bag to ``path``
        self.counts = dict.fromkeys(TOPICS, 0)

    @property
    def partial_path(self) -> Path:
        """Where the bag is written until :meth:`close` renames it to :attr:`path`."""
        return self._tmp_root / self.path.name

    def _write(self, topic: str, msgtype: str, t_s: float, msg: Any) -> None:
        if topic not in self._conns:
            self._conns[topic] = self._writer.add_connection(topic, msgtype, typestore=self._msg.ts)
        self._writer.write(self._conns[topic], round(t_s * 1e9), self._msg.ts.serialize_cdr(msg, msgtype))
        self.counts[topic] += 1

    # ------------------------------------------------------------------ public API
    def add_step(
        self,
        stamp_s: float,
        *,
        scan: NDArray[np.floating[Any]],
        odom_pose: Sequence[float],
        slam_pose: Sequence[float],
        slam_cov: NDArray[np.floating[Any]] | None = None,
        true_pose: Sequence[float] | None = None,
        landmarks: NDArray[np.floating[Any]] | None = None,
        landmark_covs: NDArray[np.floating[Any]] | None = None,
        grid: Any = None,
        plan: NDArray[np.floating[Any]] | None = None,
        goal: Sequence[float] | None = None,
        wheel_ticks: NDArray[np.integer[Any]] | None = None,
        imu_yaw_rate_radps: float | None = None,
    ) -> None:
        """One step: the scan, both poses (odometry frame and SLAM/map frame) and the SLAM covariance (3x3),
        optionally the truth, the landmarks (N, 2) with (N, 2, 2) covariances, the grid (an OccupancyGrid),
        the plan (K, 2), the goal (x, y[, yaw]), the cumulative encoder counts (left, right) and the gyro's
        yaw rate. ``stamp_s`` must be finite and no earlier than the previous step's."""
        if self._writer is None:
            raise ValueError(f"the bag {self.path} is closed; add_step needs an open recorder")
        t = float(stamp_s)
        if not math.isfinite(t) or t < 0:
            raise ValueError(f"stamp_s must be finite and >= 0, got {stamp_s!r}")
        if self.last_stamp_s is not None and t < self.last_stamp_s:
            raise ValueError(f"stamp_s must not run backwards: {t} s after {self.last_stamp_s} s")
        odom = np.asarray(odom_pose, dtype=np.float64).reshape(3)
        slam = np.asarray(slam_pose, dtype=np.float64).reshape(3)
        lid = self.robot.lidar
        r = np.asarray(scan, dtype=np.float32).reshape(-1)
        if r.shape != (lid.beams,):
            raise ValueError(f"scan must have {lid.beams} ranges for {self.robot.name}'s lidar, got {r.shape}")
        if not (np.all(np.isfinite(odom)) and np.all(np.isfinite(slam))):
            raise ValueError(f"poses must be finite, got odom {odom} and slam {slam}")
        m = self._msg
        if not self._static_written:
            self._write_static(t)
        self.last_stamp_s = t
        self._write("/scan", "sensor_msgs/msg/LaserScan", t, m.laser_scan(t, lid, r))
        self._write("/odom", "nav_msgs/msg/Odometry", t, m.odometry(t, "odom", odom))
        map_to_odom = se2_compose(slam, se2_inverse(odom))  # T_map_odom = T_map_base (+) T_base_odom
        tfs = [m.tf(t, "map", "odom", *map(float, map_to_odom)), m.tf(t, "odom", "base_footprint", *map(float, odom))]
        self._write("/tf", "tf2_msgs/msg/TFMessage", t, m.tf_message(tfs))
        self._write(
            "/slam_pose", "geometry_msgs/msg/PoseWithCovarianceStamped", t, m.pose_cov_stamped(t, "map", slam, slam_cov)
        )
        if wheel_ticks is not None:
            q = np.asarray(wheel_ticks, dtype=np.float64).reshape(2) * self.robot.rad_per_tick
            self._write("/joint_states", "sensor_msgs/msg/JointState", t, m.joint_state(t, q))
        if imu_yaw_rate_radps is not None:
            self._write("/imu", "sensor_msgs/msg/Imu", t, m.imu(t, float(imu_yaw_rate_radps)))
        if true_pose is not None:
            truth = np.asarray(true_pose, dtype=np.float64).reshape(3)
            self._write("/ground_truth", "nav_msgs/msg/Odometry", t, m.odometry(t, "map", truth))
        t_ns = round(t * 1e9)  # the rate rules in the bag's integer nanoseconds: 0.2 s x 5 is 1 s, not 0.99...
        if landmarks is not None:  # the markers cost more than the rest of a step: at the map's rate
            lm = np.asarray(landmarks, dtype=np.float64).reshape(-1, 2)
            last = self._last_landmarks
            if last is None or len(lm) != last[1] or t_ns - last[0] >= self._map_period_ns:
                msg = m.landmark_markers(t, lm, landmark_covs)
                self._write("/landmarks", "visualization_msgs/msg/MarkerArray", t, msg)
                self._last_landmarks = (t_ns, len(lm))
        if grid is not None and (self._last_map_ns is None or t_ns - self._last_map_ns >= self._map_period_ns):
            self._write("/map", "nav_msgs/msg/OccupancyGrid", t, m.occupancy_grid(t, grid))
            self._last_map_ns = t_ns
        if goal is not None:
            g = np.asarray(goal, dtype=np.float64).reshape(-1)
            if g.shape not in ((2,), (3,)) or not np.all(np.isfinite(g)):
                raise ValueError(f"goal must be a finite (x, y) or (x, y, yaw), got {goal!r}")
            if self._last_goal is None or not np.array_equal(g, self._last_goal):
                yaw = float(g[2]) if g.size == 3 else 0.0
                self._write("/goal", "geometry_msgs/msg/PoseStamped", t, m.pose_stamped(t, "map", g[0], g[1], yaw))
                self._last_goal = g.copy()
        if plan is not None:
            p = np.asarray(plan, dtype=np.float64).reshape(-1, 2)
            if self._last_plan is None or p.shape != self._last_plan.shape or not np.array_equal(p, self._last_plan):
                self._write("/plan", "nav_msgs/msg/Path", t, m.path(t, p))
                self._last_plan = p.copy()

    def _write_static(self, t: float) -> None:
        d, m = self.robot, self._msg
        tfs = [
            m.tf(t, "base_footprint", "base_link", 0.0, 0.0, 0.0, d.base_link_z_m),
            m.tf(t, "base_link", "base_scan", d.lidar_x_m, 0.0, 0.0, d.lidar_z_m - d.base_link_z_m),
        ]
        self._write("/tf_static", "tf2_msgs/msg/TFMessage", t, m.tf_message(tfs))
        self._static_written = True

    def close(self) -> None:
        """Finish the bag (writes its metadata) and rename it to :attr:`path`; idempotent. Raises
        FileExistsError (and deletes the finished bag) if something appeared at ``path`` meanwhile."""
        if self._writer is None:
            return
        writer, self._writer = self._writer, None
        try:
            writer.close()
            if self.path.exists():
                raise FileExistsError(f"{self.path} appeared while the bag was being written; not overwriting it")
            os.rename(self.partial_path, self.path)
        except BaseException:
            shutil.rmtree(self._tmp_root, ignore_errors=True)
            raise
        self._tmp_root.rmdir()
        self.complete = True
        log.info("rosbag2 written to %s (%s)", self.path, ", ".join(f"{k} {v}" for k, v in self.counts.items() if v))

    def abort(self) -> None:
        """Close the writer and delete the partial bag (nothing is left at ``path`` or the temporary name)."""
        if self.complete:
            return
        writer, self._writer = self._writer, None
        try:
            if writer is not None:
                writer.close()
        finally:
            shutil.rmtree(self._tmp_root, ignore_errors=True)
            log.warning("rosbag2 %s not written: the run did not finish", self.path)

    def __enter__(self) -> RosbagRecorder:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
