"""A robot description: the numbers the SLAM path needs, instead of TurtleBot3 constants baked into it.

Wheel radius, track, encoder resolution, where the lidar sits on the base, and the lidar's geometry the
way ``sensor_msgs/LaserScan`` states it (angle_min, angle_increment, beam count, range_min/range_max).
The TurtleBot3 Burger, Waffle and Waffle Pi are presets from ROBOTIS's published numbers; a recorded log
(``navgym.replay``) brings its own. Pure data: no physics, no I/O.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from navgym import constants as c
from navgym.checks import check_fields, finite_number, finite_positive

__all__ = ["BURGER", "PRESETS", "WAFFLE", "WAFFLE_PI", "LidarGeometry", "RobotDescription", "robot_preset"]


@dataclass(frozen=True, slots=True)
class LidarGeometry:
    """A planar scanner as ``sensor_msgs/LaserScan`` describes it: beam i points at
    ``angle_min_rad + i * angle_increment_rad`` (counter-clockwise, in the scanner frame); readings outside
    [range_min_m, range_max_m] are no return. ``scan_period_s`` is one revolution (0 for a scanner whose
    beams are simultaneous or unknown)."""

    beams: int
    angle_min_rad: float
    angle_increment_rad: float
    range_min_m: float
    range_max_m: float
    scan_period_s: float = 0.0

    def __post_init__(self) -> None:
        if not (isinstance(self.beams, int) and not isinstance(self.beams, bool) and self.beams > 0):
            raise ValueError(f"beams must be a positive int, got {self.beams!r}")
        names = ("angle_min_rad", "angle_increment_rad", "range_min_m", "range_max_m", "scan_period_s")
        check_fields(self, names, finite_number, "a finite number")
        if not (self.angle_increment_rad > 0 and self.angle_increment_rad * (self.beams - 1) < 2 * math.pi + 1e-9):
            raise ValueError(
                "need 0 < angle_increment_rad and beams * increment <= 2 pi, "
                f"got {self.beams} x {self.angle_increment_rad}"
            )
        if not (0 <= self.range_min_m < self.range_max_m) or self.scan_period_s < 0:
            raise ValueError(
                f"need 0 <= range_min_m < range_max_m and scan_period_s >= 0, got "
                f"{self.range_min_m}, {self.range_max_m}, {self.scan_period_s}"
            )

    @property
    def angles_rad(self) -> NDArray[np.float64]:
        return self.angle_min_rad + self.angle_increment_rad * np.arange(self.beams, dtype=np.float64)

    @property
    def fov_rad(self) -> float:
        return self.angle_increment_rad * (self.beams - 1)

    @property
    def full_circle(self) -> bool:
        """True when the beams wrap around (the last beam neighbours the first, as on the LDS-01)."""
        return math.isclose(self.angle_increment_rad * self.beams, 2 * math.pi, rel_tol=1e-6)


@dataclass(frozen=True, slots=True)
class RobotDescription:
    """A differential-drive robot with one planar lidar. ``lidar_x_m`` / ``lidar_z_m`` place the scanner
    frame relative to the odometry reference point (``base_footprint``) on the robot's axis."""

    name: str
    wheel_radius_m: float
    wheel_separation_m: float
    ticks_per_rev: int
    robot_radius_m: float
    lidar: LidarGeometry
    lidar_x_m: float = 0.0
    lidar_z_m: float = 0.0
    base_link_z_m: float = 0.0

    def __post_init__(self) -> None:
        check_fields(
            self, ("wheel_radius_m", "wheel_separation_m", "robot_radius_m"), finite_positive, "a finite number > 0"
        )
        if not (isinstance(self.ticks_per_rev, int) and self.ticks_per_rev > 0):
            raise ValueError(f"ticks_per_rev must be a positive int, got {self.ticks_per_rev!r}")
        check_fields(self, ("lidar_x_m", "lidar_z_m", "base_link_z_m"), math.isfinite, "finite")

    @property
    def half_track_m(self) -> float:
        return 0.5 * self.wheel_separation_m

    @property
    def rad_per_tick(self) -> float:
        return 2.0 * math.pi / self.ticks_per_rev


# LDS-01 (e-manual; hls_lfcd_lds_driver publishes angle_min 0, increment 1 deg, 0.12-3.5 m, 300 rpm).
LDS01 = LidarGeometry(
    beams=c.LIDAR_BEAMS,
    angle_min_rad=0.0,
    angle_increment_rad=2.0 * math.pi / c.LIDAR_BEAMS,
    range_min_m=c.LIDAR_MIN_RANGE_M,
    range_max_m=c.LIDAR_MAX_RANGE_M,
    scan_period_s=c.LIDAR_SCAN_PERIOD_S,
)
# Burger: the URDF numbers of navgym.constants (checked against assets/turtlebot3/burger.urdf by a test).
BURGER = RobotDescription(
    name="burger",
    wheel_radius_m=c.WHEEL_RADIUS_M,
    wheel_separation_m=c.WHEEL_SEPARATION_M,
    ticks_per_rev=c.TICKS_PER_REV,
    robot_radius_m=c.ROBOT_RADIUS_M,
    lidar=LDS01,
    lidar_x_m=c.SCAN_OFFSET_X_M,
    lidar_z_m=c.SCAN_HEIGHT_M,
    base_link_z_m=c.BASE_LINK_Z_M,
)
# Waffle / Waffle Pi: ROBOTIS's OpenCR firmware headers (wheel radius 0.033 m, separation 0.287 m, robot
# radius 0.220 m) and turtlebot3_waffle(_pi).urdf (scan_joint at (-0.064, 0, 0.122) on base_link, base_link
# 0.010 m above base_footprint); XM430 encoders have 4096 ticks per revolution like the Burger's XL430.
WAFFLE = RobotDescription(
    name="waffle",
    wheel_radius_m=0.033,
    wheel_separation_m=0.287,
    ticks_per_rev=4096,
    robot_radius_m=0.220,
    lidar=LDS01,
    lidar_x_m=-0.064,
    lidar_z_m=0.010 + 0.122,
    base_link_z_m=0.010,
)
WAFFLE_PI = dataclasses.replace(WAFFLE, name="waffle_pi")  # the same base, wheels and LDS-01 mounting
PRESETS = {d.name: d for d in (BURGER, WAFFLE, WAFFLE_PI)}


def robot_preset(name: str) -> RobotDescription:
    """A preset by name ("burger", "waffle", "waffle_pi"); ValueError naming the choices otherwise."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown robot {name!r}; presets: {sorted(PRESETS)}") from None
