"""The TurtleBot3 Burger in PyBullet: URDF loading, wheel velocity control, joint angles, pose.

Wheel commands follow the robot's own chain: the OpenCR firmware clamps cmd_vel
(|v| <= FIRMWARE_MAX_LINEAR_MPS, |omega| <= FIRMWARE_MAX_ANGULAR_RADPS), converts it to wheel speeds
by the inverse kinematics (eq. 3.17-3.18) and each XL430 clamps to its Velocity Limit
(MAX_WHEEL_RADPS). The wheel speed setpoints then ramp at MAX_WHEEL_ACCEL_RADPS2 and drive
PyBullet VELOCITY_CONTROL motors with the XL430's stall torque.

Loading choices (each measured or checked by a test):
* ``URDF_USE_INERTIA_FROM_FILE``: the URDF's CAD inertias, not PyBullet's box estimates;
* ``URDF_USE_IMPLICIT_CYLINDER``: true cylinders for the wheels. PyBullet's default convex-hull
  cylinder adds its 1 mm collision margin to the radius, i.e. a 3 % odometry scale error;
* ``URDF_MERGE_FIXED_LINKS`` (default on): base_link, caster, imu_link and base_scan are merged into
  the root, which leaves a 2-link multibody (~15 % faster per physics step). The merged root's
  friction is set to zero, which makes the caster frictionless as required; its other shapes (the
  chassis box, the lidar housing) only ever touch obstacles, and touching one ends the episode.
  With merging off the caster link alone is made frictionless.
"""

from __future__ import annotations

import importlib.resources
import math
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pybullet as pb
from numpy.typing import NDArray
from pybullet_utils.bullet_client import BulletClient

from navgym.constants import (
    FIRMWARE_MAX_ANGULAR_RADPS,
    FIRMWARE_MAX_LINEAR_MPS,
    HALF_TRACK_M,
    MAX_WHEEL_RADPS,
    WHEEL_RADIUS_M,
    XL430_STALL_TORQUE_NM,
)
from navgym.sim.client import quiet_c_stdout
from navgym.sim.scene import ALL_GROUPS, GROUND_GROUP, ROBOT_GROUP

FloatArray = NDArray[np.float64]

WHEEL_JOINTS = ("wheel_left_joint", "wheel_right_joint")
CASTER_LINK = "caster_back_link"
WHEEL_FRICTION = 1.0  # rubber tyre on a hard floor


@contextmanager
def urdf_path() -> Iterator[Path]:
    """Filesystem path of ``navgym/assets/turtlebot3/burger.urdf`` (importlib.resources)."""
    res = importlib.resources.files("navgym.assets").joinpath("turtlebot3/burger.urdf")
    with importlib.resources.as_file(res) as p:
        yield Path(p)


def twist_to_wheel_speeds(v_mps: float, omega_radps: float) -> FloatArray:
    """(left, right) wheel speeds [rad/s] for a body twist, with the firmware's and XL430's clamps."""
    if not (np.isfinite(v_mps) and np.isfinite(omega_radps)):
        raise ValueError(f"twist must be finite, got v={v_mps}, omega={omega_radps}")
    v = float(np.clip(v_mps, -FIRMWARE_MAX_LINEAR_MPS, FIRMWARE_MAX_LINEAR_MPS))
    w = float(np.clip(omega_radps, -FIRMWARE_MAX_ANGULAR_RADPS, FIRMWARE_MAX_ANGULAR_RADPS))
    phi_l = (v - HALF_TRACK_M * w) / WHEEL_RADIUS_M  # eq. 3.17
    phi_r = (v + HALF_TRACK_M * w) / WHEEL_RADIUS_M  # eq. 3.18
    return np.clip(np.array([phi_l, phi_r]), -MAX_WHEEL_RADPS, MAX_WHEEL_RADPS)


def ramp_toward(current: FloatArray, target: FloatArray, max_delta: float) -> FloatArray:
    """Move ``current`` toward ``target`` by at most ``max_delta`` per component (bounded acceleration)."""
    diff = target - current
    return np.where(np.abs(diff) <= max_delta, target, current + np.sign(diff) * max_delta)


def _quat_to_matrix(q: tuple[float, ...]) -> FloatArray:
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _matrix_to_quat(r: FloatArray) -> list[float]:
    """(x, y, z, w) of a rotation matrix (Shepperd's method, branch on the largest diagonal term)."""
    tr = float(np.trace(r))
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, 0.25 * s]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        q = [0.0, 0.0, 0.0, (r[k, j] - r[j, k]) / s]
        q[i] = 0.25 * s
        q[j] = (r[j, i] + r[i, j]) / s
        q[k] = (r[k, i] + r[i, k]) / s
    return [float(v) for v in q]


class TurtleBot3:
    """One Burger in one client. ``body_id``; ``wheel_joint_ids`` (left, right)."""

    def __init__(
        self,
        client: BulletClient,
        pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
        *,
        merge_fixed_links: bool = True,
        wheel_torque_nm: float = XL430_STALL_TORQUE_NM,
    ) -> None:
        self.client = client
        self.wheel_torque_nm = wheel_torque_nm
        flags = pb.URDF_USE_INERTIA_FROM_FILE | pb.URDF_USE_IMPLICIT_CYLINDER
        if merge_fixed_links:
            flags |= pb.URDF_MERGE_FIXED_LINKS
        x, y, theta = pose
        with urdf_path() as p, quiet_c_stdout():
            self.body_id = client.loadURDF(
                str(p), [x, y, 0.0], client.getQuaternionFromEuler([0.0, 0.0, theta]), flags=flags
            )
        joints = {}
        links = {}
        for j in range(client.getNumJoints(self.body_id)):
            info = client.getJointInfo(self.body_id, j)
            joints[info[1].decode()] = j
            links[info[12].decode()] = j
        self.joint_ids = joints
        self.link_ids = links
        self.wheel_joint_ids = [joints[n] for n in WHEEL_JOINTS]
        caster = links.get(CASTER_LINK, -1)  # merged into the root (-1) when merging
        client.changeDynamics(self.body_id, caster, lateralFriction=0.0, rollingFriction=0.0, spinningFriction=0.0)
        for j in self.wheel_joint_ids:
            client.changeDynamics(
                self.body_id, j, lateralFriction=WHEEL_FRICTION, rollingFriction=0.0, spinningFriction=0.0
            )
        for link in range(-1, client.getNumJoints(self.body_id)):
            # wheels (spheres of the wheel radius, see the URDF) touch only the ground
            mask = GROUND_GROUP if link in self.wheel_joint_ids else ALL_GROUPS
            client.setCollisionFilterGroupMask(self.body_id, link, ROBOT_GROUP, mask)
        # the root's inertial frame (what PyBullet reports) relative to the base_footprint frame
        dyn = client.getDynamicsInfo(self.body_id, -1)
        self._inertial_pos = np.asarray(dyn[3], dtype=np.float64)
        self._inertial_rot = _quat_to_matrix(dyn[4])
        self._wheel_cmd = np.zeros(2)
        self.set_wheel_speeds(self._wheel_cmd)

    # ------------------------------------------------------------------ state
    def base_frame(self) -> tuple[FloatArray, FloatArray]:
        """World position (3,) and rotation (3, 3) of base_footprint."""
        pos, orn = self.client.getBasePositionAndOrientation(self.body_id)
        r_com = _quat_to_matrix(orn)
        r = r_com @ self._inertial_rot.T
        return np.asarray(pos) - r @ self._inertial_pos, r

    def pose2d(self) -> FloatArray:
        """(x, y, yaw) of base_footprint in the world."""
        p, r = self.base_frame()
        return np.array([p[0], p[1], np.arctan2(r[1, 0], r[0, 0])])

    def wheel_angles(self) -> FloatArray:
        """Joint angles (left, right) [rad], cumulative; both increase when driving forward."""
        states = self.client.getJointStates(self.body_id, self.wheel_joint_ids)
        return np.array([states[0][0], states[1][0]])

    def wheel_rates(self) -> FloatArray:
        states = self.client.getJointStates(self.body_id, self.wheel_joint_ids)
        return np.array([states[0][1], states[1][1]])

    @property
    def wheel_command(self) -> FloatArray:
        """The wheel speed setpoints [rad/s] currently given to the motors."""
        return self._wheel_cmd.copy()

    def teleport(self, x: float, y: float, theta: float) -> None:
        """Put base_footprint at (x, y, 0) with yaw ``theta``, at rest (wheel angles kept)."""
        c, s = math.cos(theta), math.sin(theta)
        r = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        com = np.array([x, y, 0.0]) + r @ self._inertial_pos
        orn = _matrix_to_quat(r @ self._inertial_rot)
        self.client.resetBasePositionAndOrientation(self.body_id, com.tolist(), orn)
        self.client.resetBaseVelocity(self.body_id, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
        for j, a in zip(self.wheel_joint_ids, self.wheel_angles(), strict=True):
            self.client.resetJointState(self.body_id, j, float(a), 0.0)

    # ------------------------------------------------------------------ control
    def set_wheel_speeds(self, speeds_radps: FloatArray) -> None:
        """VELOCITY_CONTROL setpoints (left, right) with the XL430's torque."""
        self._wheel_cmd = np.asarray(speeds_radps, dtype=np.float64).copy()
        self.client.setJointMotorControlArray(
            self.body_id,
            self.wheel_joint_ids,
            pb.VELOCITY_CONTROL,
            targetVelocities=self._wheel_cmd.tolist(),
            forces=[self.wheel_torque_nm, self.wheel_torque_nm],
        )
