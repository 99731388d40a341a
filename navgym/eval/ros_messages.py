"""ROS 2 message construction for :mod:`navgym.eval.ros_export`: one object that turns poses, scans, grids,
landmarks and paths into ``rosbags`` message instances (ROS 2 Humble definitions). No file I/O here: the
recorder owns the bag, this module only builds messages.

Poses are SE(2) ``(x, y, yaw)``; a yaw becomes the quaternion ``(0, 0, sin(yaw/2), cos(yaw/2))``. A 3x3
``(x, y, yaw)`` covariance goes into rows/columns 0, 1 and 5 of the 6x6 row-major ``(x, y, z, roll, pitch,
yaw)`` matrix of ``geometry_msgs/PoseWithCovariance``; the other entries stay 0.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from navgym.robot.description import LidarGeometry

__all__ = ["RosMessages", "cov_se2_to_ros"]

FloatArray = NDArray[np.float64]
SE2_IN_6D = (0, 1, 5)  # x, y, yaw among (x, y, z, roll, pitch, yaw)


def cov_se2_to_ros(cov: NDArray[np.floating[Any]] | None) -> FloatArray:
    """The 36-element row-major 6x6 covariance holding the 3x3 ``(x, y, yaw)`` block ``cov`` (zeros for None)."""
    c = np.zeros((6, 6))
    if cov is not None:
        m = np.asarray(cov, dtype=np.float64)
        if m.shape != (3, 3) or not np.all(np.isfinite(m)):
            raise ValueError(f"a pose covariance must be a finite (3, 3) array, got shape {m.shape}")
        c[np.ix_(SE2_IN_6D, SE2_IN_6D)] = m
    return c.reshape(36)


class RosMessages:
    """Message factories over a ``rosbags`` typestore (``ts``): ``m(msgtype, **fields)`` and one method per
    composite message the recorder writes."""

    def __init__(self, typestore: Any) -> None:
        self.ts = typestore

    def m(self, msgtype: str, /, **kw: Any) -> Any:
        return self.ts.types[msgtype](**kw)

    # ------------------------------------------------------------------ building blocks
    def stamp(self, t_s: float) -> Any:
        sec, nanosec = divmod(round(t_s * 1e9), 10**9)  # carry: 1.9999999999 s is 2 s 0 ns, not 1 s 0 ns
        return self.m("builtin_interfaces/msg/Time", sec=int(sec), nanosec=int(nanosec))

    def header(self, t_s: float, frame: str) -> Any:
        return self.m("std_msgs/msg/Header", stamp=self.stamp(t_s), frame_id=frame)

    def quat(self, yaw: float) -> Any:
        return self.m("geometry_msgs/msg/Quaternion", x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))

    def vec3(self, x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Any:
        return self.m("geometry_msgs/msg/Vector3", x=x, y=y, z=z)

    def pose(self, x: float, y: float, yaw: float, z: float = 0.0) -> Any:
        return self.m(
            "geometry_msgs/msg/Pose",
            position=self.m("geometry_msgs/msg/Point", x=x, y=y, z=z),
            orientation=self.quat(yaw),
        )

    def color(self, r: float, g: float, b: float, a: float) -> Any:
        return self.m("std_msgs/msg/ColorRGBA", r=r, g=g, b=b, a=a)

    # ------------------------------------------------------------------ messages
    def tf(self, t_s: float, parent: str, child: str, x: float, y: float, yaw: float, z: float = 0.0) -> Any:
        tr = self.m("geometry_msgs/msg/Transform", translation=self.vec3(x, y, z), rotation=self.quat(yaw))
        return self.m(
            "geometry_msgs/msg/TransformStamped", header=self.header(t_s, parent), child_frame_id=child, transform=tr
        )

    def tf_message(self, transforms: list[Any]) -> Any:
        return self.m("tf2_msgs/msg/TFMessage", transforms=transforms)

    def laser_scan(self, t_s: float, lid: LidarGeometry, ranges: NDArray[np.float32]) -> Any:
        return self.m(
            "sensor_msgs/msg/LaserScan",
            header=self.header(t_s, "base_scan"),
            angle_min=lid.angle_min_rad,
            angle_max=lid.angle_min_rad + lid.fov_rad,
            angle_increment=lid.angle_increment_rad,
            time_increment=lid.scan_period_s / lid.beams,
            scan_time=lid.scan_period_s,
            range_min=lid.range_min_m,
            range_max=lid.range_max_m,
            ranges=ranges,
            intensities=np.zeros(0, dtype=np.float32),
        )

    def pose_with_cov(self, pose: FloatArray, cov: NDArray[np.floating[Any]] | None) -> Any:
        return self.m(
            "geometry_msgs/msg/PoseWithCovariance", pose=self.pose(*map(float, pose)), covariance=cov_se2_to_ros(cov)
        )

    def odometry(self, t_s: float, frame: str, pose: FloatArray, cov: NDArray[np.floating[Any]] | None = None) -> Any:
        zero = self.vec3()
        twc = self.m(
            "geometry_msgs/msg/TwistWithCovariance",
            twist=self.m("geometry_msgs/msg/Twist", linear=zero, angular=zero),
            covariance=np.zeros(36),
        )
        return self.m(
            "nav_msgs/msg/Odometry",
            header=self.header(t_s, frame),
            child_frame_id="base_footprint",
            pose=self.pose_with_cov(pose, cov),
            twist=twc,
        )

    def pose_cov_stamped(self, t_s: float, frame: str, pose: FloatArray, cov: NDArray[np.floating[Any]] | None) -> Any:
        return self.m(
            "geometry_msgs/msg/PoseWithCovarianceStamped",
            header=self.header(t_s, frame),
            pose=self.pose_with_cov(pose, cov),
        )

    def pose_stamped(self, t_s: float, frame: str, x: float, y: float, yaw: float) -> Any:
        return self.m("geometry_msgs/msg/PoseStamped", header=self.header(t_s, frame), pose=self.pose(x, y, yaw))

    def joint_state(self, t_s: float, wheel_rad: FloatArray) -> Any:
        return self.m(
            "sensor_msgs/msg/JointState",
            header=self.header(t_s, "base_link"),
            name=["wheel_left_joint", "wheel_right_joint"],
            position=np.asarray(wheel_rad, dtype=np.float64),
            velocity=np.zeros(0),
            effort=np.zeros(0),
        )

    def imu(self, t_s: float, yaw_rate: float) -> Any:
        unknown = np.zeros(9)
        unknown[0] = -1.0  # REP-145: -1 in the first element = this field is not provided
        return self.m(
            "sensor_msgs/msg/Imu",
            header=self.header(t_s, "imu_link"),
            orientation=self.m("geometry_msgs/msg/Quaternion", x=0.0, y=0.0, z=0.0, w=1.0),
            orientation_covariance=unknown,
            angular_velocity=self.vec3(z=yaw_rate),
            angular_velocity_covariance=np.zeros(9),
            linear_acceleration=self.vec3(),
            linear_acceleration_covariance=unknown.copy(),
        )

    def marker(
        self, t_s: float, ns: str, i: int, pose: Any, scale: tuple[float, float, float], color: Any, action: str = "ADD"
    ) -> Any:
        mk = self.ts.types["visualization_msgs/msg/Marker"]
        fields = {
            "header": self.header(t_s, "map"),
            "ns": ns,
            "id": i,
            "type": mk.CYLINDER,
            "action": getattr(mk, action),
            "pose": pose,
            "scale": self.vec3(*scale),
            "color": color,
            "lifetime": self.m("builtin_interfaces/msg/Duration", sec=0, nanosec=0),
            "frame_locked": False,
            "points": [],
            "colors": [],
            "text": "",
            "mesh_resource": "",
            "mesh_use_embedded_materials": False,
        }
        extra = {  # fields newer message definitions carry
            "texture_resource": "",
            "texture": lambda: self.m(
                "sensor_msgs/msg/CompressedImage", header=self.header(t_s, ""), format="", data=np.zeros(0, np.uint8)
            ),
            "uv_coordinates": [],
            "mesh_file": lambda: self.m("visualization_msgs/msg/MeshFile", filename="", data=np.zeros(0, np.uint8)),
        }
        names = set(mk.__dataclass_fields__)
        for k, v in extra.items():
            if k in names:
                fields[k] = v() if callable(v) else v
        return mk(**fields)

    def landmark_markers(
        self, t_s: float, lm: FloatArray, covs: NDArray[np.floating[Any]] | None
    ) -> Any:  # visualization_msgs/MarkerArray
        """A DELETEALL first (a new episode's map may hold fewer landmarks than the last message showed),
        then per landmark a cylinder and, with ``covs``, its 2-sigma covariance ellipse (a flat cylinder
        whose x axis is the major axis)."""
        clear = self.marker(t_s, "", 0, self.pose(0.0, 0.0, 0.0), (1.0, 1.0, 1.0), self.color(0, 0, 0, 0), "DELETEALL")
        markers = [clear]
        for i, (x, y) in enumerate(lm):
            body = self.pose(float(x), float(y), 0.0, 0.25)
            markers.append(self.marker(t_s, "landmarks", i, body, (0.1, 0.1, 0.5), self.color(0.1, 0.4, 0.9, 0.9)))
            if covs is not None:
                c = np.asarray(covs[i], dtype=np.float64)
                vals, vecs = np.linalg.eigh(0.5 * (c + c.T))
                yaw = math.atan2(vecs[1, 1], vecs[0, 1])  # the major axis
                sx, sy = (2.0 * 2.0 * math.sqrt(max(v, 0.0)) for v in (vals[1], vals[0]))  # 2-sigma diameters
                flat = self.pose(float(x), float(y), yaw, 0.01)
                scale = (max(sx, 1e-3), max(sy, 1e-3), 0.01)
                markers.append(self.marker(t_s, "landmark_covariance", i, flat, scale, self.color(1.0, 0.5, 0.0, 0.5)))
        return self.m("visualization_msgs/msg/MarkerArray", markers=markers)

    def occupancy_grid(self, t_s: float, grid: Any) -> Any:
        h, w = grid.shape
        info = self.m(
            "nav_msgs/msg/MapMetaData",
            map_load_time=self.stamp(t_s),
            resolution=float(grid.resolution_m),
            width=int(w),
            height=int(h),
            origin=self.pose(float(grid.origin_xy[0]), float(grid.origin_xy[1]), 0.0),
        )
        data = np.asarray(grid.to_ros(), dtype=np.int8).reshape(-1)  # row-major from the origin (row 0 = bottom)
        return self.m("nav_msgs/msg/OccupancyGrid", header=self.header(t_s, "map"), info=info, data=data)

    def path(self, t_s: float, plan: FloatArray) -> Any:
        poses = []
        yaw = 0.0
        for k, (x, y) in enumerate(plan):
            if k + 1 < len(plan):  # face along the path; the last pose keeps the last segment's heading
                yaw = math.atan2(plan[k + 1][1] - y, plan[k + 1][0] - x)
            poses.append(self.pose_stamped(t_s, "map", float(x), float(y), yaw))
        return self.m("nav_msgs/msg/Path", header=self.header(t_s, "map"), poses=poses)
