"""Write a run as a rosbag2 (MCAP by default, or sqlite3) that RViz, Foxglove and ``ros2 bag`` open.

Topics, in REP-105 frames (``map`` -> ``odom`` -> ``base_footprint`` -> ``base_link`` -> ``base_scan``):

| topic | type | content |
|---|---|---|
| ``/scan`` | sensor_msgs/LaserScan | the lidar in ``base_scan`` (0.0 = no return, as the LDS-01 driver publishes) |
| ``/odom`` | nav_msgs/Odometry | dead reckoning, ``odom`` -> ``base_footprint`` |
| ``/tf`` | tf2_msgs/TFMessage | ``map -> odom`` (SLAM correction: slam (+) odom^-1), ``odom -> base_footprint`` |
| ``/tf_static`` | tf2_msgs/TFMessage | ``base_footprint -> base_link -> base_scan`` (URDF numbers) |
| ``/map`` | nav_msgs/OccupancyGrid | the SLAM grid, at most every ``map_period_s`` |
| ``/landmarks`` | visualization_msgs/MarkerArray | each landmark a cylinder plus its 2-sigma covariance ellipse |
| ``/plan`` | nav_msgs/Path | the current global plan, when it changes |
| ``/ground_truth`` | nav_msgs/Odometry | true pose in ``map`` (simulation only) |
| ``/joint_states`` | sensor_msgs/JointState | wheel angles [rad] from the encoder counts (what a replay integrates) |
| ``/imu`` | sensor_msgs/Imu | the gyro's yaw rate, where the robot has one |

Serialisation uses the ``rosbags`` package (pure Python, no ROS install), with ROS 2 Humble message
definitions embedded in the file.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from navgym.geometry import se2_compose, se2_inverse
from navgym.robot.description import BURGER, LidarGeometry, RobotDescription

__all__ = ["TOPICS", "RosbagRecorder"]

FloatArray = NDArray[np.float64]
TOPICS = (
    "/scan", "/odom", "/tf", "/tf_static", "/map", "/landmarks", "/plan", "/ground_truth", "/joint_states", "/imu",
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
    makes). Use as a context manager; on an exception the partial bag is removed, never left as if whole."""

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
        rosbag2, self._ts = _require_rosbags()
        plugin = rosbag2.StoragePlugin.MCAP if storage == "mcap" else rosbag2.StoragePlugin.SQLITE3
        self._writer = rosbag2.Writer(self.path, version=9, storage_plugin=plugin)
        self._writer.open()
        if lidar is not None or lidar_x_m is not None:  # another robot's scanner (a replayed log)
            robot = dataclasses.replace(
                robot,
                lidar=lidar if lidar is not None else robot.lidar,
                lidar_x_m=robot.lidar_x_m if lidar_x_m is None else float(lidar_x_m),
            )
        self._robot = robot
        self._map_period_s = float(map_period_s)
        self._last_map_s = -math.inf
        self._last_plan: FloatArray | None = None
        self._conns: dict[str, Any] = {}
        self._static_written = False
        self.counts = dict.fromkeys(TOPICS, 0)

    # ------------------------------------------------------------------ message helpers
    def _m(self, msgtype: str, /, **kw: Any) -> Any:
        return self._ts.types[msgtype](**kw)

    def _stamp(self, t_s: float) -> Any:
        sec, nanosec = divmod(round(t_s * 1e9), 10**9)  # carry: 1.9999999999 s is 2 s 0 ns, not 1 s 0 ns
        return self._m("builtin_interfaces/msg/Time", sec=int(sec), nanosec=int(nanosec))

    def _header(self, t_s: float, frame: str) -> Any:
        return self._m("std_msgs/msg/Header", stamp=self._stamp(t_s), frame_id=frame)

    def _quat(self, yaw: float) -> Any:
        return self._m("geometry_msgs/msg/Quaternion", x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))

    def _pose(self, x: float, y: float, yaw: float, z: float = 0.0) -> Any:
        return self._m(
            "geometry_msgs/msg/Pose",
            position=self._m("geometry_msgs/msg/Point", x=x, y=y, z=z),
            orientation=self._quat(yaw),
        )

    def _tf(self, t_s: float, parent: str, child: str, x: float, y: float, yaw: float, z: float = 0.0) -> Any:
        tr = self._m(
            "geometry_msgs/msg/Transform",
            translation=self._m("geometry_msgs/msg/Vector3", x=x, y=y, z=z),
            rotation=self._quat(yaw),
        )
        return self._m(
            "geometry_msgs/msg/TransformStamped", header=self._header(t_s, parent), child_frame_id=child, transform=tr
        )

    def _write(self, topic: str, msgtype: str, t_s: float, msg: Any) -> None:
        if topic not in self._conns:
            self._conns[topic] = self._writer.add_connection(topic, msgtype, typestore=self._ts)
        self._writer.write(self._conns[topic], round(t_s * 1e9), self._ts.serialize_cdr(msg, msgtype))
        self.counts[topic] += 1

    def _odometry(self, t_s: float, frame: str, pose: FloatArray, cov: FloatArray | None = None) -> Any:
        c = np.zeros(36)
        if cov is not None:  # (x, y, yaw) block into the 6x6 (x, y, z, roll, pitch, yaw) row-major matrix
            idx = [0, 1, 5]
            for i, a in enumerate(idx):
                for j, b in enumerate(idx):
                    c[a * 6 + b] = cov[i, j]
        pwc = self._m("geometry_msgs/msg/PoseWithCovariance", pose=self._pose(*map(float, pose)), covariance=c)
        zero = self._m("geometry_msgs/msg/Vector3", x=0.0, y=0.0, z=0.0)
        twc = self._m(
            "geometry_msgs/msg/TwistWithCovariance",
            twist=self._m("geometry_msgs/msg/Twist", linear=zero, angular=zero),
            covariance=np.zeros(36),
        )
        return self._m(
            "nav_msgs/msg/Odometry",
            header=self._header(t_s, frame),
            child_frame_id="base_footprint",
            pose=pwc,
            twist=twc,
        )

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
        wheel_ticks: NDArray[np.integer[Any]] | None = None,
        imu_yaw_rate_radps: float | None = None,
    ) -> None:
        """One step: the scan, both poses (odometry frame and SLAM/map frame), optionally the truth, the
        landmarks (N, 2) with (N, 2, 2) covariances, the grid (an OccupancyGrid), the plan (K, 2), the
        cumulative encoder counts (left, right) and the gyro's yaw rate."""
        t = float(stamp_s)
        if not math.isfinite(t):
            raise ValueError(f"stamp_s must be finite, got {stamp_s!r}")
        odom = np.asarray(odom_pose, dtype=np.float64).reshape(3)
        slam = np.asarray(slam_pose, dtype=np.float64).reshape(3)
        if not self._static_written:
            self._write_static(t)
        lid = self._robot.lidar
        r = np.asarray(scan, dtype=np.float32).reshape(-1)
        if r.shape != (lid.beams,):
            raise ValueError(f"scan must have {lid.beams} ranges for {self._robot.name}'s lidar, got {r.shape}")
        self._write(
            "/scan",
            "sensor_msgs/msg/LaserScan",
            t,
            self._m(
                "sensor_msgs/msg/LaserScan",
                header=self._header(t, "base_scan"),
                angle_min=lid.angle_min_rad,
                angle_max=lid.angle_min_rad + lid.fov_rad,
                angle_increment=lid.angle_increment_rad,
                time_increment=lid.scan_period_s / lid.beams,
                scan_time=lid.scan_period_s,
                range_min=lid.range_min_m,
                range_max=lid.range_max_m,
                ranges=r,
                intensities=np.zeros(0, dtype=np.float32),
            ),
        )
        self._write("/odom", "nav_msgs/msg/Odometry", t, self._odometry(t, "odom", odom))
        map_to_odom = se2_compose(slam, se2_inverse(odom))  # T_map_odom = T_map_base (+) T_base_odom
        tfs = [
            self._tf(t, "map", "odom", *map(float, map_to_odom)),
            self._tf(t, "odom", "base_footprint", *map(float, odom)),
        ]
        self._write("/tf", "tf2_msgs/msg/TFMessage", t, self._m("tf2_msgs/msg/TFMessage", transforms=tfs))
        if wheel_ticks is not None:
            q = np.asarray(wheel_ticks, dtype=np.float64).reshape(2) * self._robot.rad_per_tick
            js = self._m(
                "sensor_msgs/msg/JointState",
                header=self._header(t, "base_link"),
                name=["wheel_left_joint", "wheel_right_joint"],
                position=q,
                velocity=np.zeros(0),
                effort=np.zeros(0),
            )
            self._write("/joint_states", "sensor_msgs/msg/JointState", t, js)
        if imu_yaw_rate_radps is not None:
            self._write("/imu", "sensor_msgs/msg/Imu", t, self._imu(t, float(imu_yaw_rate_radps)))
        if true_pose is not None:
            truth = np.asarray(true_pose, dtype=np.float64).reshape(3)
            self._write("/ground_truth", "nav_msgs/msg/Odometry", t, self._odometry(t, "map", truth))
        if landmarks is not None:
            self._write_landmarks(t, np.asarray(landmarks, dtype=np.float64).reshape(-1, 2), landmark_covs)
        if grid is not None and t - self._last_map_s >= self._map_period_s:
            self._write_map(t, grid)
            self._last_map_s = t
        if plan is not None:
            p = np.asarray(plan, dtype=np.float64).reshape(-1, 2)
            if self._last_plan is None or p.shape != self._last_plan.shape or not np.array_equal(p, self._last_plan):
                self._write_plan(t, p)
                self._last_plan = p.copy()

    def _imu(self, t: float, yaw_rate: float) -> Any:
        v0 = self._m("geometry_msgs/msg/Vector3", x=0.0, y=0.0, z=0.0)
        unknown = np.zeros(9)
        unknown[0] = -1.0  # REP-145: -1 in the first element = this field is not provided
        return self._m(
            "sensor_msgs/msg/Imu",
            header=self._header(t, "imu_link"),
            orientation=self._m("geometry_msgs/msg/Quaternion", x=0.0, y=0.0, z=0.0, w=1.0),
            orientation_covariance=unknown,
            angular_velocity=self._m("geometry_msgs/msg/Vector3", x=0.0, y=0.0, z=yaw_rate),
            angular_velocity_covariance=np.zeros(9),
            linear_acceleration=v0,
            linear_acceleration_covariance=unknown.copy(),
        )

    def _write_static(self, t: float) -> None:
        d = self._robot
        tfs = [
            self._tf(t, "base_footprint", "base_link", 0.0, 0.0, 0.0, d.base_link_z_m),
            self._tf(t, "base_link", "base_scan", d.lidar_x_m, 0.0, 0.0, d.lidar_z_m - d.base_link_z_m),
        ]
        self._write("/tf_static", "tf2_msgs/msg/TFMessage", t, self._m("tf2_msgs/msg/TFMessage", transforms=tfs))
        self._static_written = True

    def _color(self, r: float, g: float, b: float, a: float) -> Any:
        return self._m("std_msgs/msg/ColorRGBA", r=r, g=g, b=b, a=a)

    def _marker(self, t: float, ns: str, i: int, pose: Any, scale: tuple[float, float, float], color: Any) -> Any:
        mk = self._ts.types["visualization_msgs/msg/Marker"]
        fields = {
            "header": self._header(t, "map"),
            "ns": ns,
            "id": i,
            "type": mk.CYLINDER,
            "action": mk.ADD,
            "pose": pose,
            "scale": self._m("geometry_msgs/msg/Vector3", x=scale[0], y=scale[1], z=scale[2]),
            "color": color,
            "lifetime": self._m("builtin_interfaces/msg/Duration", sec=0, nanosec=0),
            "frame_locked": False,
            "points": [],
            "colors": [],
            "text": "",
            "mesh_resource": "",
            "mesh_use_embedded_materials": False,
        }
        extra = {  # fields newer message definitions carry
            "texture_resource": "",
            "texture": lambda: self._m(
                "sensor_msgs/msg/CompressedImage", header=self._header(t, ""), format="", data=np.zeros(0, np.uint8)
            ),
            "uv_coordinates": [],
            "mesh_file": lambda: self._m("visualization_msgs/msg/MeshFile", filename="", data=np.zeros(0, np.uint8)),
        }
        names = set(mk.__dataclass_fields__)
        for k, v in extra.items():
            if k in names:
                fields[k] = v() if callable(v) else v
        return mk(**fields)

    def _write_landmarks(self, t: float, lm: FloatArray, covs: Any) -> None:
        markers = []
        for i, (x, y) in enumerate(lm):
            markers.append(
                self._marker(
                    t, "landmarks", i, self._pose(x, y, 0.0, 0.25), (0.1, 0.1, 0.5), self._color(0.1, 0.4, 0.9, 0.9)
                )
            )
            if covs is not None:
                vals, vecs = np.linalg.eigh(0.5 * (covs[i] + covs[i].T))
                yaw = math.atan2(vecs[1, 1], vecs[0, 1])  # the major axis
                sx, sy = (2.0 * 2.0 * math.sqrt(max(v, 0.0)) for v in (vals[1], vals[0]))  # 2-sigma diameters
                markers.append(
                    self._marker(
                        t,
                        "landmark_covariance",
                        i,
                        self._pose(x, y, yaw, 0.01),
                        (max(sx, 1e-3), max(sy, 1e-3), 0.01),
                        self._color(1.0, 0.5, 0.0, 0.5),
                    )
                )
        self._write(
            "/landmarks",
            "visualization_msgs/msg/MarkerArray",
            t,
            self._m("visualization_msgs/msg/MarkerArray", markers=markers),
        )

    def _write_map(self, t: float, grid: Any) -> None:
        h, w = grid.shape
        info = self._m(
            "nav_msgs/msg/MapMetaData",
            map_load_time=self._stamp(t),
            resolution=float(grid.resolution_m),
            width=int(w),
            height=int(h),
            origin=self._pose(float(grid.origin_xy[0]), float(grid.origin_xy[1]), 0.0),
        )
        data = np.asarray(grid.to_ros(), dtype=np.int8).reshape(-1)  # row-major from the origin (row 0 = bottom)
        self._write(
            "/map",
            "nav_msgs/msg/OccupancyGrid",
            t,
            self._m("nav_msgs/msg/OccupancyGrid", header=self._header(t, "map"), info=info, data=data),
        )

    def _write_plan(self, t: float, plan: FloatArray) -> None:
        poses = []
        yaw = 0.0
        for k, (x, y) in enumerate(plan):
            if k + 1 < len(plan):  # face along the path; the last pose keeps the last segment's heading
                yaw = math.atan2(plan[k + 1][1] - y, plan[k + 1][0] - x)
            poses.append(
                self._m(
                    "geometry_msgs/msg/PoseStamped",
                    header=self._header(t, "map"),
                    pose=self._pose(float(x), float(y), yaw),
                )
            )
        self._write(
            "/plan", "nav_msgs/msg/Path", t, self._m("nav_msgs/msg/Path", header=self._header(t, "map"), poses=poses)
        )

    def close(self) -> None:
        """Finish the bag (writes its metadata); idempotent."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def abort(self) -> None:
        """Close and delete the partial bag."""
        import shutil

        try:
            self.close()
        finally:
            shutil.rmtree(self.path, ignore_errors=True)

    def __enter__(self) -> RosbagRecorder:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


class RosbagRecordWrapper(gym.Wrapper):  # type: ignore[type-arg]
    """Records every step of an EKF-SLAM env (``EKFNav-v0`` and friends) into a :class:`RosbagRecorder`:
    the scan as the filter used it, odometry and SLAM poses from ``info``, the truth where the simulator
    has it, the confirmed landmarks with covariances, the grid, and the agent's plan if one is set with
    :meth:`set_plan`. Reads only ``info`` and the wrapper's public attributes. ``close()`` finishes the bag."""

    def __init__(self, env: gym.Env, path: str | Path, **recorder_kw: Any) -> None:  # type: ignore[type-arg]
        super().__init__(env)
        self.recorder = RosbagRecorder(path, **recorder_kw)
        self._plan: FloatArray | None = None

    def set_plan(self, path_xy: FloatArray | None) -> None:
        self._plan = None if path_xy is None else np.asarray(path_xy, dtype=np.float64).reshape(-1, 2)

    def _record(self, info: dict[str, Any]) -> None:
        pipe = self.env.get_wrapper_attr("pipeline")
        scan = pipe.last_scan
        if scan is None:
            return
        self.recorder.add_step(
            float(info["stamp_s"]),
            scan=np.where(scan[1], scan[0], 0.0),
            odom_pose=info["pose_odom"],
            slam_pose=info["pose_est"],
            slam_cov=info["pose_est_cov"],
            true_pose=info.get("pose_true"),
            landmarks=self.env.get_wrapper_attr("landmarks"),
            landmark_covs=self.env.get_wrapper_attr("landmark_covs"),
            grid=self.env.get_wrapper_attr("occupancy_grid"),
            plan=self._plan,
        )

    def reset(self, **kw: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kw)
        self._record(info)
        return obs, info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._record(info)
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        try:
            self.recorder.close()
        finally:
            super().close()
