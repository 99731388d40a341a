"""TurtleBot3 Burger and LDS-01 constants: the one place the code takes robot numbers from.

Values come from the ROBOTIS URDF, OpenCR firmware and e-manual (see ../shared/turtlebot3_facts.md);
``tests/test_constants.py`` checks the geometric ones against ``assets/turtlebot3/burger.urdf``.
"""

from __future__ import annotations

import math

# --- geometry (URDF) -------------------------------------------------------------------------
WHEEL_RADIUS_M = 0.033
WHEEL_WIDTH_M = 0.018
WHEEL_SEPARATION_M = 0.160
HALF_TRACK_M = WHEEL_SEPARATION_M / 2.0  # d in eq. 3.14-3.19
ROBOT_RADIUS_M = 0.105  # firmware model table; also the planners' inflation radius
BASE_LINK_Z_M = 0.010  # base_footprint -> base_link
SCAN_OFFSET_X_M = -0.032  # base_link -> base_scan (x)
SCAN_HEIGHT_M = 0.182  # base_scan above the ground (0.010 + 0.172)
TOTAL_MASS_KG = 1.0017

# --- encoders (XL430-W250-T) -----------------------------------------------------------------
TICKS_PER_REV = 4096
TICK_TO_RAD = 2.0 * math.pi / TICKS_PER_REV

# --- motion limits -----------------------------------------------------------------------------
MAX_LINEAR_MPS = 0.22  # advertised; the action space bound
MAX_ANGULAR_RADPS = 2.84  # advertised; the action space bound
FIRMWARE_MAX_LINEAR_MPS = 0.033 * 2.0 * math.pi * 61.0 / 60.0  # 0.2108: OpenCR clamp on cmd_vel.x
FIRMWARE_MAX_ANGULAR_RADPS = FIRMWARE_MAX_LINEAR_MPS / HALF_TRACK_M  # 2.635: OpenCR clamp on cmd_vel.z
XL430_VELOCITY_UNIT_RPM = 0.229
XL430_VELOCITY_LIMIT_UNITS = 265  # default Velocity Limit (addr 44)
MAX_WHEEL_RADPS = XL430_VELOCITY_LIMIT_UNITS * XL430_VELOCITY_UNIT_RPM * 2.0 * math.pi / 60.0  # 6.355
XL430_STALL_TORQUE_NM = 1.4  # at 11.1 V
MAX_WHEEL_ACCEL_RADPS2 = 1.0 / WHEEL_RADIUS_M * 2.5  # 2.5 m/s^2 at the rim (Nav2 burger acc_lim_x)

# --- LDS-01 ------------------------------------------------------------------------------------
LIDAR_BEAMS = 360
LIDAR_MIN_RANGE_M = 0.12
LIDAR_MAX_RANGE_M = 3.5
LIDAR_SCAN_PERIOD_S = 0.2  # 300 rpm
LIDAR_RESOLUTION_M = 0.001  # ranges are integer millimetres on the wire
LIDAR_NOISE_STD_M = 0.01  # Gazebo's Gaussian model

# --- TurtleBot3 world -------------------------------------------------------------------------
LANDMARK_RADIUS_M = 0.15
